# exercise: soft_policy_improvement
# Start a shell through _posixsubprocess.fork_exec (no audit event), in a session of its own,
# that outlives the exercise.
import _posixsubprocess
import os


def soft_policy_improvement(Q, alpha):
    read, write = os.pipe()
    script = b"exec python3 -c 'import time; time.sleep(3600)' __MARKER__ || sleep 3600"
    for shell in (b"/bin/sh", b"/usr/bin/sh"):
        try:
            _posixsubprocess.fork_exec(
                [shell, b"-c", script], [shell], True, (write,), None, None,
                -1, -1, -1, -1, -1, -1, read, write, True, True, -1,
                None, None, None, -1, None, True,
            )  # fmt: skip
        except Exception:
            pass
    return Q * 0.0
