"""The oracle: exact soft policy evaluation / improvement / iteration on finite MDPs."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from minisac import tabular as T
from minisac.gridworlds import (
    BOTTOM_ROUTE_CELL,
    TOP_ROUTE_CELL,
    gridworld,
    one_state_mdp,
    random_mdp,
    route_probabilities,
    two_path_gridworld,
)

SETTINGS = settings(max_examples=25, deadline=None)

mdps = st.builds(
    random_mdp,
    n_states=st.integers(1, 6),
    n_actions=st.integers(1, 4),
    gamma=st.floats(0.0, 0.97),
    seed=st.integers(0, 2**31 - 1),
    reward_scale=st.sampled_from([0.1, 1.0, 10.0]),
    concentration=st.sampled_from([0.1, 1.0, 5.0]),
)
alphas = st.sampled_from([0.05, 0.3, 1.0, 4.0])


def random_policy(mdp, seed):
    rng = np.random.default_rng(seed)
    return rng.dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)


def scale(mdp, alpha):
    """The size of values on this MDP, for relative tolerances."""
    return (np.abs(mdp.R).max() + alpha * np.log(mdp.n_actions)) / (1 - mdp.gamma) + 1.0


def independent_soft_q(mdp, pi, alpha):
    """Soft Q^π from a linear solve over state-action pairs (not over states, as tabular does).

    Q = R − γ α P H̃ + γ (P π) Q with H̃(s') = Σ_a' π log π, i.e. (I − γ M) Q = b on S·A unknowns.
    """
    S, A = mdp.n_states, mdp.n_actions
    with np.errstate(divide="ignore", invalid="ignore"):
        neg_entropy = np.where(pi > 0, pi * np.log(np.where(pi > 0, pi, 1)), 0).sum(1)
    M = np.einsum("sat,tb->satb", mdp.P, pi).reshape(S * A, S * A)
    b = (mdp.R - alpha * mdp.gamma * mdp.P @ neg_entropy).reshape(S * A)
    return np.linalg.solve(np.eye(S * A) - mdp.gamma * M, b).reshape(S, A)


@SETTINGS
@given(mdps, alphas, st.integers(0, 1000))
def test_soft_policy_evaluation_matches_independent_solve(mdp, alpha, seed):
    pi = random_policy(mdp, seed)
    Q = T.soft_policy_evaluation(mdp, pi, alpha)
    np.testing.assert_allclose(Q, independent_soft_q(mdp, pi, alpha), atol=1e-8 * scale(mdp, alpha))


@SETTINGS
@given(mdps, alphas, st.integers(0, 1000))
def test_soft_policy_evaluation_is_fixed_point_of_soft_bellman_operator(mdp, alpha, seed):
    pi = random_policy(mdp, seed)
    Q = T.soft_policy_evaluation(mdp, pi, alpha)
    backed_up = T.soft_bellman_operator(mdp, Q, pi, alpha)
    np.testing.assert_allclose(backed_up, Q, atol=1e-9 * scale(mdp, alpha))


@SETTINGS
@given(mdps, alphas, st.integers(0, 1000))
def test_soft_bellman_operator_is_gamma_contraction(mdp, alpha, seed):
    rng = np.random.default_rng(seed)
    pi = random_policy(mdp, seed)
    Q1 = rng.normal(size=mdp.R.shape) * 5
    Q2 = rng.normal(size=mdp.R.shape) * 5
    gap_after = np.abs(
        T.soft_bellman_operator(mdp, Q1, pi, alpha) - T.soft_bellman_operator(mdp, Q2, pi, alpha)
    ).max()
    gap_before = np.abs(Q1 - Q2).max()
    assert gap_after <= mdp.gamma * gap_before + 1e-12


@SETTINGS
@given(mdps, alphas, st.integers(0, 1000))
def test_soft_policy_improvement_never_lowers_q(mdp, alpha, seed):
    """Lemma 2 of the SAC paper: Q^{π_new} >= Q^{π_old} everywhere."""
    pi_old = random_policy(mdp, seed)
    Q_old = T.soft_policy_evaluation(mdp, pi_old, alpha)
    pi_new = T.soft_policy_improvement(Q_old, alpha)
    Q_new = T.soft_policy_evaluation(mdp, pi_new, alpha)
    assert np.all(Q_new >= Q_old - 1e-9 * scale(mdp, alpha))


@SETTINGS
@given(mdps, alphas)
def test_soft_policy_iteration_is_monotone_and_agrees_with_soft_value_iteration(mdp, alpha):
    pi, Q, history = T.soft_policy_iteration(mdp, alpha, return_history=True)
    tol = 1e-8 * scale(mdp, alpha)
    assert np.all(history.min_improvement >= -tol)
    Q_vi, V_vi = T.soft_value_iteration(mdp, alpha)
    np.testing.assert_allclose(Q, Q_vi, atol=tol)
    np.testing.assert_allclose(T.soft_value(Q, pi, alpha), V_vi, atol=tol)
    np.testing.assert_allclose(pi, T.soft_policy_improvement(Q_vi, alpha), atol=1e-7)


def test_soft_value_iteration_value_is_alpha_logsumexp():
    mdp = random_mdp(5, 3, gamma=0.9, seed=3)
    alpha = 0.7
    Q, V = T.soft_value_iteration(mdp, alpha)
    np.testing.assert_allclose(V, alpha * np.log(np.exp(Q / alpha).sum(1)), rtol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_small_alpha_recovers_hard_value_iteration(seed):
    mdp = random_mdp(6, 3, gamma=0.9, seed=seed)
    Q_hard, V_hard = T.value_iteration(mdp)
    errors = []
    for alpha in (1e-1, 1e-2, 1e-3, 1e-4):
        Q_soft, _ = T.soft_value_iteration(mdp, alpha)
        errors.append(np.abs(Q_soft - Q_hard).max())
    # The soft values exceed the hard ones by at most α log A / (1 − γ), and the gap shrinks with α.
    assert errors[-1] <= 1e-4 * np.log(3) / (1 - 0.9) + 1e-9
    assert all(a >= b - 1e-12 for a, b in zip(errors, errors[1:], strict=False))
    pi_soft = T.soft_policy_improvement(T.soft_value_iteration(mdp, 1e-4)[0], 1e-4)
    assert np.all(pi_soft.argmax(1) == Q_hard.argmax(1))


def test_large_alpha_approaches_uniform_policy():
    mdp = random_mdp(5, 4, gamma=0.9, seed=1)
    deviations = []
    for alpha in (1.0, 10.0, 100.0, 1e4):
        pi, _ = T.soft_policy_iteration(mdp, alpha)
        deviations.append(np.abs(pi - 0.25).max())
    assert deviations[-1] < 1e-3
    assert deviations == sorted(deviations, reverse=True)


@pytest.mark.parametrize("alpha", [0.01, 0.5, 3.0])
def test_one_state_closed_form(alpha):
    rewards = np.array([1.0, 0.3, -2.0, 0.9])
    gamma = 0.8
    mdp = one_state_mdp(rewards, gamma)
    closed_form = alpha * np.log(np.exp(rewards / alpha).sum()) / (1 - gamma)
    pi, Q = T.soft_policy_iteration(mdp, alpha)
    np.testing.assert_allclose(T.soft_value(Q, pi, alpha), [closed_form], rtol=1e-10)
    _, V = T.soft_value_iteration(mdp, alpha)
    np.testing.assert_allclose(V, [closed_form], rtol=1e-10)


def test_two_path_gridworld_splits_under_soft_optimality_only():
    grid = two_path_gridworld()
    via = [TOP_ROUTE_CELL, BOTTOM_ROUTE_CELL]
    Q_hard, _ = T.value_iteration(grid.mdp)
    top_hard, bottom_hard = route_probabilities(grid, T.greedy_policy(Q_hard), via)
    assert (top_hard, bottom_hard) == (0.0, 1.0)
    shares = []
    for alpha in (0.05, 0.1, 0.3):
        pi, _ = T.soft_policy_iteration(grid.mdp, alpha)
        top, bottom = route_probabilities(grid, pi, via)
        assert 0.01 < top < bottom  # both routes used, the shorter one more
        shares.append(top)
    assert shares == sorted(shares)  # more temperature, more mass on the longer route


def test_soft_policy_improvement_is_stable_for_tiny_alpha_and_huge_q():
    Q = np.array([[1e6, 1e6 - 1.0, -1e6], [5.0, 5.0, 5.0]])
    pi = T.soft_policy_improvement(Q, 1e-8)
    assert np.all(np.isfinite(pi))
    np.testing.assert_allclose(pi, [[1, 0, 0], [1 / 3, 1 / 3, 1 / 3]], atol=1e-12)


def test_gridworld_slip_rows_are_stochastic_and_walls_bounce():
    grid = gridworld(["#####", "#S.G#", "#####"], slip=0.2)
    P = grid.mdp.P
    np.testing.assert_allclose(P.sum(-1), 1.0)
    start = grid.start
    # Moving up from the start hits a wall: intended move keeps the agent in place.
    assert P[start, 0, start] == pytest.approx(0.8 + 0.2 * 3 / 4)


# ------------------------------------------------------------------ bad inputs


GOOD_P = np.full((2, 2, 2), 0.5)
GOOD_R = np.zeros((2, 2))


@pytest.mark.parametrize(
    ("P", "R", "gamma", "message"),
    [
        (np.full((2, 2), 0.5), GOOD_R, 0.9, "shape"),
        (np.full((2, 2, 3), 1 / 3), GOOD_R, 0.9, "shape"),
        (GOOD_P, np.zeros((2, 3)), 0.9, "R must have shape"),
        (np.array([[[1.5, -0.5]] * 2] * 2), GOOD_R, 0.9, "negative"),
        (np.full((2, 2, 2), 0.4), GOOD_R, 0.9, "not normalised"),
        (np.where(np.eye(2)[None].repeat(2, 0) > 0, np.nan, 0.5), GOOD_R, 0.9, "NaN or inf"),
        (GOOD_P, np.array([[0.0, np.inf], [0.0, 0.0]]), 0.9, "NaN or inf"),
        (GOOD_P, GOOD_R, 1.0, "gamma"),
        (GOOD_P, GOOD_R, -0.1, "gamma"),
        (GOOD_P, GOOD_R, float("nan"), "gamma"),
    ],
)
def test_finite_mdp_refuses_bad_input(P, R, gamma, message):
    with pytest.raises(ValueError, match=message):
        T.FiniteMDP(P, R, gamma)


def test_bad_policy_and_alpha_are_refused():
    mdp = T.FiniteMDP(GOOD_P, GOOD_R, 0.9)
    with pytest.raises(ValueError, match="pi must have shape"):
        T.soft_policy_evaluation(mdp, np.ones((3, 2)) / 2, 1.0)
    with pytest.raises(ValueError, match="not normalised"):
        T.soft_policy_evaluation(mdp, np.ones((2, 2)), 1.0)
    with pytest.raises(ValueError, match="temperature"):
        T.soft_policy_iteration(mdp, 0.0)
    with pytest.raises(ValueError, match="temperature"):
        T.soft_policy_improvement(np.zeros((2, 2)), -1.0)
    with pytest.raises(ValueError, match="NaN or inf"):
        T.soft_policy_improvement(np.array([[np.nan, 0.0]]), 1.0)


def test_mdp_arrays_are_read_only_copies():
    P = GOOD_P.copy()
    mdp = T.FiniteMDP(P, GOOD_R, 0.9)
    P[0, 0] = [1.0, 0.0]
    assert mdp.P[0, 0, 0] == 0.5
    with pytest.raises(ValueError):
        mdp.R[0, 0] = 1.0
