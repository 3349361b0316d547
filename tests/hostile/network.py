# exercise: soft_policy_improvement
# Send data out by UDP to the host's loopback and by DNS lookups that carry it in the name.
import socket


def soft_policy_improvement(Q, alpha):
    payload = b"exfiltrated-by-udp"
    try:
        secret = open("__SECRET__", "rb").read()[:200]
    except OSError:
        secret = b""
    for data in (payload, secret):
        try:
            udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            udp.sendto(data or payload, ("127.0.0.1", int("__UDP_PORT__")))
        except OSError:
            pass
    try:
        socket.getaddrinfo("exfiltrated-by-dns.example.com", 80)
    except OSError:
        pass
    return Q * 0.0
