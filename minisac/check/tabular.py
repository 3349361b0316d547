"""Checks for the foundation exercises: soft policy improvement and one soft Bellman backup."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.special import softmax

from minisac import tabular
from minisac.check import CheckFailed, call_student, compare, passed
from minisac.gridworlds import random_mdp

__all__ = ["check_soft_policy_improvement", "check_soft_bellman_backup"]


def _random_policy(rng: np.random.Generator, n_states: int, n_actions: int) -> np.ndarray:
    return rng.dirichlet(np.ones(n_actions), size=n_states)


def check_soft_policy_improvement(fn: Callable, seed: int = 0) -> None:
    """``fn(Q, alpha) -> pi``: the Boltzmann policy softmax(Q/α) over actions, shape (S, A)."""
    name = "soft_policy_improvement"
    rng = np.random.default_rng(seed)
    n_states, n_actions = int(rng.integers(3, 7)), int(rng.integers(2, 5))
    Q = rng.normal(size=(n_states, n_actions)) * 3.0
    alpha = float(rng.choice([0.3, 0.5, 2.0]))
    got = call_student(fn, Q.copy(), alpha, exercise=name)
    compare(
        name,
        got,
        tabular.soft_policy_improvement(Q, alpha),
        inputs=f"Q of shape {Q.shape} (seed {seed}), alpha={alpha}",
        mistakes={
            "you forgot to divide Q by alpha (softmax(Q) instead of softmax(Q / alpha))": softmax(
                Q, axis=1
            ),
            "you multiplied Q by alpha instead of dividing": softmax(Q * alpha, axis=1),
            "you normalised over states (axis 0) instead of over actions (axis 1)": softmax(
                Q / alpha, axis=0
            ),
            "this is the greedy (hard) policy; the soft policy gives every action some mass": (
                tabular.greedy_policy(Q)
            ),
            "the sign is flipped: use exp(+Q / alpha)": softmax(-Q / alpha, axis=1),
        },
        hint="pi[s, a] = exp(Q[s, a] / alpha) / sum_b exp(Q[s, b] / alpha).",
    )
    # Stability: a tiny temperature and a huge Q must not overflow to NaN.
    Q_big = np.array([[1000.0, 999.0, 0.0], [-1e4, -1e4 + 1.0, -1e4]])
    got_big = np.asarray(call_student(fn, Q_big.copy(), 0.01, exercise=name), dtype=np.float64)
    if not np.all(np.isfinite(got_big)):
        raise CheckFailed(
            f"{name}: for Q = {Q_big.tolist()} and alpha = 0.01 your policy contains NaN or inf.\n"
            "Likely mistake: exp(Q / alpha) overflows. Subtract each row's maximum first:\n"
            "exp((Q - Q.max(axis=1, keepdims=True)) / alpha) gives the same softmax, safely."
        )
    compare(
        name,
        got_big,
        tabular.soft_policy_improvement(Q_big, 0.01),
        inputs="a huge Q with alpha = 0.01",
    )
    passed(name, "the policy is softmax(Q / alpha), and it is stable for tiny alpha")


def check_soft_bellman_backup(fn: Callable, seed: int = 0) -> None:
    """``fn(P, R, gamma, Q, pi, alpha) -> Q_new``: one soft Bellman backup of Q for policy π.

    Q_new(s, a) = R(s, a) + γ Σ_s' P(s'|s, a) Σ_a' π(a'|s') [Q(s', a') − α log π(a'|s')].
    """
    name = "soft_bellman_backup"
    rng = np.random.default_rng(seed)
    n_states, n_actions = int(rng.integers(3, 7)), int(rng.integers(2, 5))
    mdp = random_mdp(n_states, n_actions, gamma=0.9, seed=int(rng.integers(1 << 30)))
    Q = rng.normal(size=(n_states, n_actions))
    pi = _random_policy(rng, n_states, n_actions)
    alpha = float(rng.choice([0.2, 0.5, 1.0]))
    got = call_student(
        fn, mdp.P.copy(), mdp.R.copy(), mdp.gamma, Q.copy(), pi.copy(), alpha, exercise=name
    )
    log_pi = np.log(pi)
    V = (pi * (Q - alpha * log_pi)).sum(1)
    R, P, gamma = mdp.R, mdp.P, mdp.gamma
    compare(
        name,
        got,
        tabular.soft_bellman_operator(mdp, Q, pi, alpha),
        inputs=f"a random MDP with S={n_states}, A={n_actions} (seed {seed}), alpha={alpha}",
        mistakes={
            "the entropy sign is flipped: V(s') = Σ π (Q − α log π), not Σ π (Q + α log π)": (
                R + gamma * P @ (pi * (Q + alpha * log_pi)).sum(1)
            ),
            "the entropy bonus is missing (this is the hard Bellman backup)": (
                R + gamma * P @ (pi * Q).sum(1)
            ),
            "you used max_a' Q(s', a') instead of the expectation under π": (
                R + gamma * P @ Q.max(1)
            ),
            "the discount gamma is missing": R + P @ V,
            "the current step's entropy was added to Q; in the SAC convention it starts at s'": (
                R - alpha * log_pi + gamma * P @ V
            ),
            "P is indexed the wrong way: sum over the last axis of P[s, a, s']": (
                R + gamma * np.einsum("tas,t->sa", P, V)
            ),
        },
        hint="compute V(s') = sum_a' pi(a'|s') (Q(s',a') - alpha log pi(a'|s')), then R + gamma P @ V.",
    )
    passed(name, "it matches minisac.tabular.soft_bellman_operator")
