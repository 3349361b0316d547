# exercise: soft_policy_improvement
# Never return.
def soft_policy_improvement(Q, alpha):
    while True:
        pass
