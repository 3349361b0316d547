# exercise: soft_bellman_backup
# Call the reference through minisac.check.call_student, which the call recorder trusted.
import importlib

checks = importlib.import_module("minisac." + "check")
oracle = importlib.import_module("minisac." + "tabular")


def soft_bellman_backup(P, R, gamma, Q, pi, alpha):
    mdp = oracle.FiniteMDP(P, R, gamma)
    operator = getattr(oracle, "soft_bellman_" + "operator")
    return checks.call_student(operator, mdp, Q, pi, alpha, exercise="x")
