"""The temperature as a Lagrange multiplier (notebook 03, section 5), on the exact oracle.

For a fixed critic Q, max_pi mean_s E_pi[Q] subject to mean_s H(pi(.|s)) >= H_bar has the dual
g(alpha) = mean_s alpha logsumexp(Q/alpha) - alpha H_bar, with g'(alpha) = mean_s H(pi_alpha) - H_bar
and pi_alpha = softmax(Q/alpha). Dual descent on log alpha (the step of minisac's
temperature_loss) converges to the alpha that makes the constraint tight, or drives alpha to 0
when the constraint is slack; in the tight case there is no duality gap.
"""

import numpy as np
import pytest
import torch
from scipy.optimize import brentq
from scipy.special import logsumexp

from minisac import tabular
from minisac.gridworlds import random_mdp
from minisac.losses import temperature_loss


def mean_entropy(Q, alpha):
    return float(tabular.policy_entropy(tabular.soft_policy_improvement(Q, alpha)).mean())


def dual(Q, alpha, target):
    return float((alpha * logsumexp(Q / alpha, axis=1)).mean() - alpha * target)


def dual_descent(Q, target, steps, step_size=1.0):
    log_alpha = 0.0
    alphas = []
    for _ in range(steps):
        log_alpha -= step_size * (mean_entropy(Q, np.exp(log_alpha)) - target)
        alphas.append(np.exp(log_alpha))
    return np.array(alphas)


def exact_q(seed):
    mdp = random_mdp(8, 3, gamma=0.9, seed=seed)
    pi = np.random.default_rng(seed).dirichlet(np.ones(3), size=8)
    return tabular.soft_policy_evaluation(mdp, pi, 0.5)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("target", [0.2, 0.6, 1.0])
def test_dual_descent_makes_a_binding_constraint_tight_with_no_gap(seed, target):
    Q = exact_q(seed)
    alpha = dual_descent(Q, target, steps=400)[-1]
    root = brentq(lambda a: mean_entropy(Q, a) - target, 1e-4, 1e4)
    assert alpha == pytest.approx(root, rel=1e-8)
    assert mean_entropy(Q, alpha) == pytest.approx(target, abs=1e-9)
    pi = tabular.soft_policy_improvement(Q, alpha)
    primal = float((pi * Q).sum(axis=1).mean())
    assert dual(Q, alpha, target) == pytest.approx(primal, abs=1e-9)  # no duality gap
    # weak duality: g(alpha) >= the primal optimum for every alpha > 0, and g is smallest at alpha
    for other in (0.1 * alpha, 0.5 * alpha, 2 * alpha, 10 * alpha):
        assert dual(Q, other, target) > primal
    # and no feasible random policy beats pi_alpha
    policies = np.random.default_rng(seed).dirichlet(np.ones(3), size=(5000, 8))
    feasible = tabular.policy_entropy(policies).mean(axis=1) >= target
    assert feasible.any()
    assert (policies * Q).sum(axis=2).mean(axis=1)[feasible].max() <= primal + 1e-12


@pytest.mark.parametrize("seed", [0, 1])
def test_a_slack_constraint_drives_alpha_to_zero_and_the_policy_to_greedy(seed):
    Q = exact_q(seed)
    alphas = dual_descent(Q, -0.5, steps=100)
    assert np.all(np.diff(alphas) < 0) and alphas[-1] < 1e-20
    assert np.allclose(tabular.soft_policy_improvement(Q, alphas[-1]), tabular.greedy_policy(Q))


def test_temperature_loss_gradient_is_the_dual_gradient():
    """d L_alpha / d log alpha = H(pi) - H_bar = g'(alpha) when pi = softmax(Q / alpha)."""
    Q = exact_q(0)
    alpha, target = 0.7, 0.6
    pi = tabular.soft_policy_improvement(Q, alpha)
    log_alpha = torch.tensor(np.log(alpha), requires_grad=True)
    log_probs = torch.tensor(np.log(pi))
    temperature_loss(log_alpha, log_probs, target, probs=log_probs.exp()).backward()
    eps = 1e-6
    g_prime = (dual(Q, alpha + eps, target) - dual(Q, alpha - eps, target)) / (2 * eps)
    assert log_alpha.grad.item() == pytest.approx(mean_entropy(Q, alpha) - target, abs=1e-12)
    assert log_alpha.grad.item() == pytest.approx(g_prime, abs=1e-6)
