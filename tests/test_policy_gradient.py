"""minisac.policy_gradient: the exact pieces against hand-derived numbers and finite differences,
the sampled estimators against the exact gradient."""

import numpy as np
import pytest

from minisac import policy_gradient as pg
from minisac.gridworlds import random_mdp
from minisac.tabular import FiniteMDP


@pytest.fixture
def two_state():
    """State 0: action 0 pays 1 and stays, action 1 pays 0 and moves to the absorbing state 1.

    With θ = 0 (p = π(0|0) = 1/2) and γ = 1/2, by hand: V(0) = p (1 + γ V(0)) ⇒ V(0) = p/(1 − γp)
    = 2/3 = J; dJ/dp = 1/(1 − γp)² = 16/9 and dp/dθ[0,0] = p(1 − p) = 1/4, so ∂J/∂θ[0,0] = 4/9 =
    −∂J/∂θ[0,1]; d(0) = (1 − γ)/(1 − γp) = 2/3, d(1) = 1/3; Q(0,·) = (1 + γ·2/3, 0) = (4/3, 0),
    A(0,·) = (2/3, −2/3), A(1,·) = 0.
    """
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[0, 1, 1] = 1.0
    P[1, :, 1] = 1.0
    R = np.array([[1.0, 0.0], [0.0, 0.0]])
    return FiniteMDP(P, R, 0.5), np.array([1.0, 0.0])


def test_golden_two_state_mdp(two_state):
    mdp, start = two_state
    theta = np.zeros((2, 2))
    pi = pg.softmax_policy(theta)
    assert pg.objective(mdp, pi, start) == pytest.approx(2 / 3, abs=1e-14)
    np.testing.assert_allclose(pg.visitation(mdp, pi, start), [2 / 3, 1 / 3], atol=1e-14)
    np.testing.assert_allclose(pg.q_values(mdp, pi), [[4 / 3, 0], [0, 0]], atol=1e-14)
    np.testing.assert_allclose(pg.advantage(mdp, pi), [[2 / 3, -2 / 3], [0, 0]], atol=1e-14)
    np.testing.assert_allclose(
        pg.policy_gradient(mdp, theta, start), [[4 / 9, -4 / 9], [0, 0]], atol=1e-14
    )
    np.testing.assert_allclose(
        pg.finite_difference_gradient(mdp, theta, start), [[4 / 9, -4 / 9], [0, 0]], atol=1e-9
    )


@pytest.mark.parametrize("seed", range(4))
def test_policy_gradient_theorem_matches_finite_differences(seed):
    rng = np.random.default_rng(seed)
    mdp = random_mdp(6, 3, gamma=0.9, seed=seed)
    start = rng.dirichlet(np.ones(6))
    theta = rng.normal(size=(6, 3))
    exact = pg.policy_gradient(mdp, theta, start)
    np.testing.assert_allclose(
        exact, pg.finite_difference_gradient(mdp, theta, start), atol=1e-8, rtol=1e-6
    )


def test_advantage_averages_to_zero_under_the_policy():
    mdp = random_mdp(5, 4, gamma=0.8, seed=1)
    pi = pg.softmax_policy(np.random.default_rng(1).normal(size=(5, 4)))
    np.testing.assert_allclose((pi * pg.advantage(mdp, pi)).sum(axis=1), 0.0, atol=1e-12)


def test_performance_difference_lemma_and_surrogate():
    rng = np.random.default_rng(3)
    mdp = random_mdp(6, 3, gamma=0.9, seed=3)
    start = np.full(6, 1 / 6)
    for _ in range(20):
        old = pg.softmax_policy(rng.normal(size=(6, 3)))
        new = pg.softmax_policy(rng.normal(scale=2, size=(6, 3)))
        gap = pg.objective(mdp, new, start) - pg.objective(mdp, old, start)
        assert pg.performance_difference(mdp, new, old, start) == pytest.approx(gap, abs=1e-10)
        assert pg.surrogate(mdp, old, old, start) == pytest.approx(
            pg.objective(mdp, old, start), abs=1e-12
        )
        assert pg.objective(mdp, new, start) >= pg.trpo_lower_bound(mdp, new, old, start)


def test_surrogate_has_the_policy_gradient_at_the_old_policy():
    rng = np.random.default_rng(4)
    mdp = random_mdp(5, 3, gamma=0.9, seed=4)
    start = np.full(5, 0.2)
    theta = rng.normal(size=(5, 3))
    old = pg.softmax_policy(theta)
    eps = 1e-5
    grad = np.zeros_like(theta)
    for index in np.ndindex(theta.shape):
        step = np.zeros_like(theta)
        step[index] = eps
        up = pg.surrogate(mdp, pg.softmax_policy(theta + step), old, start)
        down = pg.surrogate(mdp, pg.softmax_policy(theta - step), old, start)
        grad[index] = (up - down) / (2 * eps)
    np.testing.assert_allclose(grad, pg.policy_gradient(mdp, theta, start), atol=1e-8)


def test_layered_mdp_episodes_hold_the_whole_return():
    mdp, start = pg.layered_mdp(n_layers=3, seed=0)
    rng = np.random.default_rng(0)
    pi = pg.softmax_policy(rng.normal(size=mdp.R.shape))
    episodes = pg.sample_episodes(mdp, pi, start, 40_000, 3, rng)
    returns = (episodes.rewards * mdp.gamma ** np.arange(3)).sum(axis=1)
    se = returns.std() / np.sqrt(episodes.n)
    assert abs(returns.mean() - pg.objective(mdp, pi, start)) < 4 * se


@pytest.mark.parametrize("kind", ["total", "reward_to_go", "baseline", "advantage"])
def test_every_estimator_is_unbiased(kind):
    mdp, start = pg.layered_mdp(n_layers=3, reward_offset=1.0, seed=1)
    rng = np.random.default_rng(1)
    theta = rng.normal(scale=0.5, size=mdp.R.shape)
    pi = pg.softmax_policy(theta)
    episodes = pg.sample_episodes(mdp, pi, start, 40_000, 3, rng)
    est = pg.reinforce_estimates(
        episodes, pi, mdp.gamma, kind, V=pg.state_values(mdp, pi), A=pg.advantage(mdp, pi)
    )
    exact = pg.policy_gradient(mdp, theta, start)
    se = est.std(axis=0) / np.sqrt(episodes.n)
    assert np.all(np.abs(est.mean(axis=0) - exact) <= 4.5 * se + 1e-12)


def test_variance_falls_from_total_return_to_advantage():
    mdp, start = pg.layered_mdp(n_layers=4, reward_offset=1.0, seed=0)
    rng = np.random.default_rng(0)
    pi = pg.softmax_policy(rng.normal(scale=0.5, size=mdp.R.shape))
    episodes = pg.sample_episodes(mdp, pi, start, 20_000, 4, rng)
    V, A = pg.state_values(mdp, pi), pg.advantage(mdp, pi)
    variance = [
        pg.reinforce_estimates(episodes, pi, mdp.gamma, k, V=V, A=A).var(axis=0).sum()
        for k in ["total", "reward_to_go", "baseline", "advantage"]
    ]
    assert variance == sorted(variance, reverse=True)


def test_importance_weights_have_mean_one_and_reweight_the_return():
    mdp, start = pg.layered_mdp(n_layers=3, seed=2)
    rng = np.random.default_rng(2)
    behaviour = pg.softmax_policy(rng.normal(size=mdp.R.shape))
    target = pg.softmax_policy(rng.normal(size=mdp.R.shape))
    episodes = pg.sample_episodes(mdp, behaviour, start, 40_000, 3, rng)
    w = pg.importance_weights(episodes, target, behaviour)
    returns = (episodes.rewards * mdp.gamma ** np.arange(3)).sum(axis=1)
    assert abs(w.mean() - 1) < 4.5 * w.std() / np.sqrt(episodes.n)
    est = w * returns
    assert abs(est.mean() - pg.objective(mdp, target, start)) < 4.5 * est.std() / np.sqrt(
        episodes.n
    )


def test_bad_inputs_are_refused():
    mdp, start = pg.layered_mdp()
    with pytest.raises(ValueError, match="shape"):
        pg.softmax_policy(np.zeros(3))
    with pytest.raises(ValueError, match="kind"):
        pg.reinforce_estimates(
            pg.sample_episodes(
                mdp, np.full(mdp.R.shape, 1 / 3), start, 2, 3, np.random.default_rng()
            ),
            np.full(mdp.R.shape, 1 / 3),
            0.9,
            "q",
        )


def test_importance_second_moment_matches_sampling():
    mdp, start = pg.layered_mdp(n_layers=3, seed=5)
    rng = np.random.default_rng(5)
    theta = rng.normal(size=mdp.R.shape)
    behaviour = pg.softmax_policy(theta)
    target = pg.softmax_policy(theta + rng.normal(scale=0.5, size=mdp.R.shape))
    assert pg.importance_second_moment(mdp, behaviour, behaviour, start, 3) == pytest.approx(1.0)
    exact = pg.importance_second_moment(mdp, target, behaviour, start, 3)
    w = pg.importance_weights(
        pg.sample_episodes(mdp, behaviour, start, 100_000, 3, rng), target, behaviour
    )
    assert (w**2).mean() == pytest.approx(exact, rel=0.05)


def enumerate_episodes(mdp, pi, start, horizon):
    """Every (probability, states, actions) of ``horizon``-step episodes, by brute force."""
    paths = [(p, [s], []) for s, p in enumerate(start) if p > 0]
    for _ in range(horizon):
        longer = []
        for p, states, actions in paths:
            s = states[-1]
            for a in range(mdp.n_actions):
                for s_next in np.flatnonzero(mdp.P[s, a]):
                    longer.append(
                        (p * pi[s, a] * mdp.P[s, a, s_next], [*states, s_next], [*actions, a])
                    )
        paths = longer
    return paths


def test_weighted_return_moments_match_enumeration_of_every_episode():
    mdp, start = pg.layered_mdp(n_layers=3, reward_offset=1.0, seed=7)
    rng = np.random.default_rng(7)
    theta = rng.normal(size=mdp.R.shape)
    behaviour = pg.softmax_policy(theta)
    target = pg.softmax_policy(theta + rng.normal(size=mdp.R.shape))
    sums = np.zeros(3)
    for p, states, actions in enumerate_episodes(mdp, behaviour, start, 3):
        w = np.prod(
            [target[s, a] / behaviour[s, a] for s, a in zip(states[:-1], actions, strict=True)]
        )
        R = sum(
            mdp.gamma**t * mdp.R[s, a]
            for t, (s, a) in enumerate(zip(states[:-1], actions, strict=True))
        )
        sums += p * np.array([w**2, w**2 * R, w**2 * R**2])
    exact = pg.weighted_return_moments(mdp, target, behaviour, start, 3)
    assert np.allclose(exact, sums, rtol=1e-12)
    assert exact[0] == pytest.approx(pg.importance_second_moment(mdp, target, behaviour, start, 3))
    # on-policy: w = 1, so the moments are 1, J and E[R^2]
    same = pg.weighted_return_moments(mdp, target, target, start, 3)
    assert same[0] == pytest.approx(1.0) and same[1] == pytest.approx(
        pg.objective(mdp, target, start)
    )


def test_importance_sampling_variances_match_sampling():
    mdp, start = pg.layered_mdp(n_layers=3, reward_offset=1.0, seed=5)
    rng = np.random.default_rng(5)
    theta = rng.normal(size=mdp.R.shape)
    behaviour = pg.softmax_policy(theta)
    target = pg.softmax_policy(theta + rng.normal(scale=0.5, size=mdp.R.shape))
    v = pg.importance_sampling_variances(mdp, target, behaviour, start, 3)
    batch = pg.sample_episodes(mdp, behaviour, start, 200_000, 3, rng)
    w = pg.importance_weights(batch, target, behaviour)
    R = (batch.rewards * mdp.gamma ** np.arange(3)).sum(axis=1)
    assert (w * R).var() == pytest.approx(v["plain"], rel=0.05)
    assert (w**2 * (R - v["J"]) ** 2).mean() == pytest.approx(v["self_normalised"], rel=0.05)
    on = pg.sample_episodes(mdp, target, start, 200_000, 3, rng)
    R_on = (on.rewards * mdp.gamma ** np.arange(3)).sum(axis=1)
    assert R_on.var() == pytest.approx(v["on_policy"], rel=0.05)
    # a constant added to every reward leaves the self-normalised variance alone, not the plain one
    shifted = pg.layered_mdp(n_layers=3, reward_offset=11.0, seed=5)[0]
    v_shifted = pg.importance_sampling_variances(shifted, target, behaviour, start, 3)
    assert v_shifted["self_normalised"] == pytest.approx(v["self_normalised"], rel=1e-9)
    assert v_shifted["plain"] > 10 * v["plain"]
