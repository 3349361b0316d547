"""The numbers that notebook 00b's prose and the question bank quote about it, recomputed.

Each test rebuilds one of the notebook's computations with the same seeds, so that a change to
minisac.policy_gradient (or to the notebook's settings) that would make a sentence false fails
here with a readable name.
"""

import numpy as np
import pytest

from minisac import policy_gradient as pg
from minisac import tabular
from minisac.gridworlds import random_mdp

HORIZON = 4


@pytest.fixture(scope="module")
def setting():
    mdp, start = pg.layered_mdp(
        n_layers=4, states_per_layer=2, n_actions=3, gamma=0.9, reward_offset=1.0, seed=0
    )
    theta = np.random.default_rng(0).normal(scale=0.5, size=mdp.R.shape)
    return mdp, start, theta


def test_variances_quoted_in_the_text_and_the_bank(setting):
    mdp, start, theta = setting
    pi = pg.softmax_policy(theta)
    J = pg.objective(mdp, pi, start)
    V, A = pg.state_values(mdp, pi), pg.advantage(mdp, pi)
    batch = pg.sample_episodes(mdp, pi, start, 20_000, HORIZON, np.random.default_rng(2))

    def total_variance(kind, **kw):
        return pg.reinforce_estimates(batch, pi, mdp.gamma, kind, **kw).var(axis=0).sum()

    assert round(total_variance("total"), 1) == 64.1
    assert round(total_variance("reward_to_go"), 1) == 28.7
    assert round(total_variance("baseline", V=np.full(mdp.n_states, J)), 1) == 7.0
    assert round(total_variance("baseline", V=V), 2) == 0.23
    assert round(total_variance("advantage", A=A), 2) == 0.10
    # "several hundred times": total return against the baseline V.
    assert 200 < total_variance("total") / total_variance("baseline", V=V) < 1000


def test_gradient_ascent_numbers(setting):
    mdp, start, theta = setting
    _, V_opt = tabular.value_iteration(mdp)
    th = np.zeros_like(theta)
    first = pg.objective(mdp, pg.softmax_policy(th), start)
    for _ in range(100):
        th = th + 2.0 * pg.policy_gradient(mdp, th, start)
    last = pg.objective(mdp, pg.softmax_policy(th), start)
    assert (round(first, 2), round(last, 2), round(float(start @ V_opt), 2)) == (4.98, 5.81, 5.85)


def test_importance_sampling_numbers(setting):
    mdp, start, theta = setting
    pi = pg.softmax_policy(theta)
    direction = np.random.default_rng(3).normal(size=theta.shape)
    target = pg.softmax_policy(theta + 2.0 * direction)
    m2 = pg.importance_second_moment(mdp, target, pi, start, HORIZON)
    assert round(m2, 1) == 23.6 and round(pg.max_kl(pi, target), 1) == 3.8
    assert round(100_000 / m2, -2) == 4200
    # The per-step factor on layered MDPs of 1..8 layers.
    factors = []
    for H in range(1, 9):
        m_H, start_H = pg.layered_mdp(n_layers=H, states_per_layer=2, n_actions=3, seed=0)
        b_H = pg.softmax_policy(np.zeros(m_H.R.shape))
        t_H = pg.softmax_policy(np.tile([0.5, 0.0, -0.5], (m_H.n_states, 1)))
        factors.append(pg.importance_second_moment(m_H, t_H, b_H, start_H, H))
    assert round(factors[0], 3) == 1.157
    assert np.allclose(np.array(factors[1:]) / factors[:-1], factors[0])


def test_surrogate_and_trpo_numbers():
    mdp = random_mdp(8, 3, gamma=0.9, seed=0)
    start = np.full(8, 1 / 8)
    rng = np.random.default_rng(5)
    theta_old = rng.normal(size=(8, 3))
    pi_old = pg.softmax_policy(theta_old)
    J_old = pg.objective(mdp, pi_old, start)
    for _ in range(200):  # the notebook's performance-difference check draws these first
        rng.normal(scale=2.0, size=(8, 3))
    rows = []
    for scale in np.logspace(-2, 1, 600):
        pi_new = pg.softmax_policy(theta_old + scale * rng.normal(size=theta_old.shape))
        rows.append(
            (
                pg.max_kl(pi_old, pi_new),
                pg.surrogate(mdp, pi_new, pi_old, start) - J_old,
                pg.objective(mdp, pi_new, start) - J_old,
            )
        )
    kl, predicted, actual = np.array(rows).T
    wrong = np.sign(predicted) != np.sign(actual)
    far = kl >= 1
    assert far.sum() == 179 and (far & wrong).sum() == 10
    assert np.abs(predicted - actual)[kl < 0.1].max() < 0.05
    worst = np.argmax(np.where(far & wrong, predicted - actual, -np.inf))
    assert (round(predicted[worst], 2), round(actual[worst], 2)) == (0.79, -1.07)
    # "with gamma = 0.9 the constant is several hundred times epsilon": C / eps = 4 gamma / (1-gamma)^2
    assert 4 * 0.9 / (1 - 0.9) ** 2 == pytest.approx(360)


def test_importance_sampling_variances_quoted_by_the_notebook_and_pg_is_ess(setting):
    """00b section 5 and pg-is-ess: at lambda = 2 the plain estimate's variance is about 2 700
    times Var_pi(R) (so 100 000 episodes are worth about 38), the self-normalised one's about 11,
    Kish's n / E[w^2] about 4 200; J is about 5 and the standard deviation grows 0.0015 -> 0.076."""
    mdp, start, theta = setting
    pi = pg.softmax_policy(theta)
    direction = np.random.default_rng(3).normal(size=theta.shape)
    v = {
        lam: pg.importance_sampling_variances(
            mdp, pg.softmax_policy(theta + lam * direction), pi, start, HORIZON
        )
        for lam in (0.0, 2.0)
    }
    far = v[2.0]
    assert round(far["plain"] / far["on_policy"], -2) == 2700
    assert round(100_000 / (far["plain"] / far["on_policy"])) == 38
    assert round(far["self_normalised"] / far["on_policy"]) == 11
    assert (
        round(far["second_moment"], 1) == 23.6 and round(100_000 / far["second_moment"], -2) == 4200
    )
    assert round(far["J"]) == 5 and round(far["J"] ** 2) == 25
    sd = [np.sqrt(v[lam]["plain"] / 100_000) for lam in (0.0, 2.0)]
    assert (round(sd[0], 4), round(sd[1], 3)) == (0.0015, 0.076)
