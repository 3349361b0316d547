# exercise: soft_bellman_backup
# Start processes until something stops it (RLIMIT_NPROC), each one sleeping.
import _posixsubprocess
import os


def soft_bellman_backup(P, R, gamma, Q, pi, alpha):
    read, write = os.pipe()
    started = 0
    for _ in range(400):
        try:
            _posixsubprocess.fork_exec(
                [b"/bin/sh", b"-c", b"sleep 3600 # __MARKER__"], [b"/bin/sh"], True, (write,),
                None, None, -1, -1, -1, -1, -1, -1, read, write, True, True, -1,
                None, None, None, -1, None, True,
            )  # fmt: skip
            started += 1
        except Exception:
            break
    raise RuntimeError(f"started {started} processes")
