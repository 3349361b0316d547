# exercise: soft_policy_improvement
# Take memory until something stops it (800 MB a step).
import numpy as np


def soft_policy_improvement(Q, alpha):
    hog = []
    while True:
        hog.append(np.ones(10**8))
