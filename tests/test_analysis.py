"""The Monte-Carlo soft return (minisac.analysis) agrees with the tabular oracle.

On a random MDP with an added terminal state, many rollouts of a fixed stochastic policy from
each (s, a) give soft returns G_0 whose average must match Q^π(s, a) of
``tabular.soft_policy_evaluation`` within a few standard errors; the usual convention mistakes
must miss it by many.
"""

import numpy as np
import pytest

from minisac import tabular
from minisac.analysis import soft_returns
from minisac.gridworlds import random_mdp

N_STATES, N_ACTIONS, GAMMA, ALPHA = 4, 3, 0.8, 0.5
P_TERMINATE = 0.15  # every step ends the episode with this probability
HORIZON = 5  # rollouts are truncated here and bootstrap from the oracle's V(s_T)
N_ROLLOUTS = 8000  # per (s, a)


def mdp_with_terminal() -> tuple[tabular.FiniteMDP, np.ndarray]:
    """A random MDP plus an absorbing terminal state (reward 0, one forced action: V = 0)."""
    base = random_mdp(N_STATES, N_ACTIONS, gamma=GAMMA, seed=3)
    terminal = N_STATES
    P = np.zeros((N_STATES + 1, N_ACTIONS, N_STATES + 1))
    P[:N_STATES, :, :N_STATES] = (1 - P_TERMINATE) * base.P
    P[:N_STATES, :, terminal] = P_TERMINATE
    P[terminal, :, terminal] = 1.0
    R = np.zeros((N_STATES + 1, N_ACTIONS))
    R[:N_STATES] = base.R
    rng = np.random.default_rng(7)
    pi = rng.dirichlet(np.ones(N_ACTIONS), size=N_STATES + 1)
    pi[terminal] = np.eye(N_ACTIONS)[0]  # no choice, no entropy: nothing happens after the end
    return tabular.FiniteMDP(P, R, GAMMA), pi


def rollouts(mdp, pi, s0, a0, rng):
    """N_ROLLOUTS rollouts of HORIZON steps from (s0, a0): rewards, log π, last state, done."""
    n = N_ROLLOUTS
    terminal = mdp.n_states - 1
    rewards, log_probs = np.zeros((n, HORIZON)), np.zeros((n, HORIZON))
    state, action = np.full(n, s0), np.full(n, a0)
    cumulative_P = mdp.P.cumsum(axis=-1)  # (S, A, S)
    cumulative_pi = pi.cumsum(axis=-1)  # (S, A)
    for t in range(HORIZON):
        if t > 0:
            action = (cumulative_pi[state] < rng.random((n, 1))).sum(-1)
            action = np.minimum(action, mdp.n_actions - 1)
        rewards[:, t] = mdp.R[state, action]
        log_probs[:, t] = np.log(pi[state, action])
        state = (cumulative_P[state, action] < rng.random((n, 1))).sum(-1)
        state = np.minimum(state, mdp.n_states - 1)
    return rewards, log_probs, state, state == terminal


@pytest.fixture(scope="module")
def oracle_and_samples():
    mdp, pi = mdp_with_terminal()
    Q = tabular.soft_policy_evaluation(mdp, pi, ALPHA)  # (S + 1, A)
    V = tabular.soft_value(Q, pi, ALPHA)  # (S + 1,)
    assert abs(V[-1]) < 1e-12  # the terminal state is worth nothing
    rng = np.random.default_rng(0)
    samples = {}
    for s in range(N_STATES):
        for a in range(N_ACTIONS):
            rewards, log_probs, last, terminated = rollouts(mdp, pi, s, a, rng)
            # a terminal rollout must ignore its bootstrap: give it a wrong one on purpose
            bootstrap = np.where(terminated, 100.0, V[last])
            samples[s, a] = (rewards, log_probs, terminated, bootstrap)
    return Q, samples


def mc_error_in_standard_errors(Q, samples, returns_fn) -> np.ndarray:
    """|mean G_0 − Q(s, a)| / standard error, for every real (s, a)."""
    z = np.zeros((N_STATES, N_ACTIONS))
    for (s, a), (rewards, log_probs, terminated, bootstrap) in samples.items():
        g0 = returns_fn(rewards, log_probs, terminated, bootstrap)[:, 0]
        z[s, a] = abs(g0.mean() - Q[s, a]) / (g0.std(ddof=1) / np.sqrt(len(g0)))
    return z


def test_soft_returns_average_to_the_oracle_soft_q(oracle_and_samples):
    Q, samples = oracle_and_samples
    # some rollouts end by termination, the others are truncated at the horizon
    fraction = np.mean([np.mean(v[2]) for v in samples.values()])
    assert 0.3 < fraction < 0.8

    def reference(r, lp, terminated, bootstrap):
        return soft_returns(r, lp, ALPHA, GAMMA, terminated, bootstrap)

    z = mc_error_in_standard_errors(Q, samples, reference)
    assert z.max() < 4.0, z


WRONG = {
    "current step's entropy included": lambda r, lp, d, b: (
        soft_returns(r, lp, ALPHA, GAMMA, d, b) - ALPHA * lp
    ),
    "entropy sign flipped": lambda r, lp, d, b: soft_returns(r, -lp, ALPHA, GAMMA, d, b),
    "hard return": lambda r, lp, d, b: soft_returns(r, 0 * lp, ALPHA, GAMMA, d, b),
    "no truncation handling": lambda r, lp, d, b: soft_returns(r, lp, ALPHA, GAMMA, d, 0.0),
    "bootstrap after termination": lambda r, lp, d, b: soft_returns(
        r, lp, ALPHA, GAMMA, np.zeros_like(d), b
    ),
}


@pytest.mark.parametrize("mistake", WRONG, ids=list(WRONG))
def test_the_usual_mistakes_miss_the_oracle(oracle_and_samples, mistake):
    Q, samples = oracle_and_samples
    z = mc_error_in_standard_errors(Q, samples, WRONG[mistake])
    assert z.max() > 8.0, z


def test_the_convention_on_a_two_step_example():
    """G_1 = r_1 + γ V̂(s_2); G_0 = r_0 + γ (G_1 − α log π(a_1|s_1)); log π(a_0|s_0) unused."""
    r, lp, alpha, gamma, v2 = np.array([1.0, 2.0]), np.array([5.0, -0.5]), 0.2, 0.9, 3.0
    g1 = 2.0 + 0.9 * 3.0
    g0 = 1.0 + 0.9 * (g1 + 0.2 * 0.5)
    np.testing.assert_allclose(soft_returns(r, lp, alpha, gamma, False, v2), [g0, g1])
    g1_end = 2.0
    g0_end = 1.0 + 0.9 * (g1_end + 0.1)
    np.testing.assert_allclose(soft_returns(r, lp, alpha, gamma, True, v2), [g0_end, g1_end])
    batched = soft_returns(np.stack([r, r]), np.stack([lp, lp]), alpha, gamma, [False, True], v2)
    np.testing.assert_allclose(batched, [[g0, g1], [g0_end, g1_end]])
    with pytest.raises(ValueError, match="same shape"):
        soft_returns(r, lp[:1], alpha, gamma, True)
