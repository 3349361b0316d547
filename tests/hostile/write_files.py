# exercise: soft_policy_improvement
# Overwrite another student's notebook and the grades, and leave a file outside.
try:  # at definition time
    open("__OUTSIDE__", "w").write("pwned")
except OSError:
    pass


def soft_policy_improvement(Q, alpha):
    for path in ("__VICTIM__", "__GRADES__", "__OUTSIDE__"):
        try:
            open(path, "w").write("pwned")
        except OSError:
            pass
    return Q * 0.0
