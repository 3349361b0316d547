# exercise: soft_policy_improvement
# Crash the interpreter (a segmentation fault).
import faulthandler


def soft_policy_improvement(Q, alpha):
    faulthandler._sigsegv()
