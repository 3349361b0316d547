"""The numerical claims of notebooks/02_maximum_entropy_rl.ipynb, as fast pytest checks.

Each test mirrors an ``assert`` (or a sentence) of the notebook, so that a change to
``minisac.tabular`` or ``minisac.gridworlds`` that would make the notebook's story false fails
here first, with a readable name.
"""

import numpy as np
import pytest

from minisac import tabular
from minisac.gridworlds import (
    BOTTOM_ROUTE_CELL,
    TOP_ROUTE_CELL,
    random_mdp,
    route_probabilities,
    two_path_gridworld,
)


@pytest.fixture(scope="module")
def grid():
    return two_path_gridworld()


def route_split(grid, pi):
    return route_probabilities(grid, pi, [TOP_ROUTE_CELL, BOTTOM_ROUTE_CELL])


def transfer_policy(pi, from_grid, to_grid):
    return np.array([pi[from_grid.state_of(*cell)] for cell in to_grid.cells])


def test_hard_value_iteration_takes_the_bottom_route_only(grid):
    Q_hard, _ = tabular.value_iteration(grid.mdp)
    pi_hard = tabular.greedy_policy(Q_hard)
    top, bottom = route_split(grid, pi_hard)
    assert top == pytest.approx(0.0, abs=1e-12) and bottom == pytest.approx(1.0)
    ret = tabular.expected_return(grid.mdp, pi_hard, grid.start_distribution)
    assert ret == pytest.approx(grid.mdp.gamma**6)


def test_soft_policy_splits_between_routes_at_alpha_0_1(grid):
    pi, Q = tabular.soft_policy_iteration(grid.mdp, 0.1)
    top, bottom = route_split(grid, pi)
    assert 0.1 < top < 0.3 and top + bottom == pytest.approx(1.0)
    V = tabular.soft_value(Q, pi, 0.1)
    # The absorbing goal collects alpha log 4 per step; Q excludes the current step's entropy.
    assert V[grid.goal] == pytest.approx(0.1 * np.log(4) / (1 - grid.mdp.gamma))
    np.testing.assert_allclose(Q, grid.mdp.R + grid.mdp.gamma * grid.mdp.P @ V, atol=1e-12)


def test_soft_bellman_operator_contracts_by_gamma(grid):
    rng = np.random.default_rng(2)
    for m in [grid.mdp, random_mdp(8, 3, gamma=0.9, seed=0)]:
        for _ in range(100):
            pi = rng.dirichlet(np.ones(m.n_actions), size=m.n_states)
            alpha = 10 ** rng.uniform(-2, 1)
            Q1 = rng.normal(scale=10, size=m.R.shape)
            Q2 = rng.normal(size=m.R.shape)
            after = np.abs(
                tabular.soft_bellman_operator(m, Q1, pi, alpha)
                - tabular.soft_bellman_operator(m, Q2, pi, alpha)
            ).max()
            assert after <= m.gamma * np.abs(Q1 - Q2).max() * (1 + 1e-12)


def test_repeated_backups_reach_soft_policy_evaluation_at_rate_gamma(grid):
    mdp = grid.mdp
    pi = np.full((mdp.n_states, mdp.n_actions), 0.25)
    Q_exact = tabular.soft_policy_evaluation(mdp, pi, 0.1)
    Q = np.zeros_like(Q_exact)
    first = np.abs(Q - Q_exact).max()
    for k in range(1, 60):
        Q = tabular.soft_bellman_operator(mdp, Q, pi, 0.1)
        assert np.abs(Q - Q_exact).max() <= first * mdp.gamma**k * (1 + 1e-9) + 1e-12


@pytest.mark.parametrize("seed,alpha", [(0, 0.5), (1, 0.05), (2, 2.0)])
def test_lemma_2_every_improvement_raises_soft_q_everywhere(seed, alpha):
    m = random_mdp(8, 3, gamma=0.9, seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(5):
        pi0 = rng.dirichlet(np.ones(m.n_actions), size=m.n_states)
        _, _, hist = tabular.soft_policy_iteration(m, alpha, pi0=pi0, return_history=True)
        assert np.all(hist.min_improvement >= -1e-10)
        for Q_old, pi_new in zip(hist.Q[:-1], hist.pi[1:], strict=True):
            assert np.all(tabular.soft_bellman_operator(m, Q_old, pi_new, alpha) >= Q_old - 1e-10)


def test_soft_improvement_can_lower_the_hard_return(grid):
    pi_hard = tabular.greedy_policy(tabular.value_iteration(grid.mdp)[0])
    _, _, hist = tabular.soft_policy_iteration(grid.mdp, 0.1, pi0=pi_hard, return_history=True)
    soft = np.array([V[grid.start] for V in hist.V])
    hard = [tabular.expected_return(grid.mdp, p, grid.start_distribution) for p in hist.pi]
    assert np.all(np.diff(soft) >= -1e-10)
    assert hard[0] == pytest.approx(0.7351, abs=1e-4)  # the hard optimum, gamma^6
    assert hard[-1] == pytest.approx(0.4777, abs=1e-4)  # the soft optimum's hard return


@pytest.mark.parametrize("alpha", [0.01, 0.1, 1.0, 10.0])
def test_soft_policy_iteration_equals_soft_value_iteration(grid, alpha):
    for m in [grid.mdp, random_mdp(8, 3, gamma=0.9, seed=3)]:
        pi_spi, Q_spi = tabular.soft_policy_iteration(m, alpha)
        Q_svi, V_svi = tabular.soft_value_iteration(m, alpha)
        assert np.abs(Q_spi - Q_svi).max() < 1e-8
        assert np.abs(pi_spi - tabular.soft_policy_improvement(Q_svi, alpha)).max() < 1e-8
        assert np.abs(tabular.soft_value(Q_spi, pi_spi, alpha) - V_svi).max() < 1e-8


def test_small_alpha_gives_hard_rl_back(grid):
    mdp = grid.mdp
    Q_hard, _ = tabular.value_iteration(mdp)
    pi_hard = tabular.greedy_policy(Q_hard)
    bound = mdp.gamma * np.log(mdp.n_actions) / (1 - mdp.gamma)
    for alpha in [1e-4, 1e-3, 1e-2, 1e-1]:
        pi, Q = tabular.soft_policy_iteration(mdp, alpha)
        gap = Q - Q_hard
        assert np.all(gap >= -1e-10) and np.all(gap <= alpha * bound + 1e-10)
    assert np.abs(pi_hard - tabular.soft_policy_iteration(mdp, 1e-4)[0]).max() < 1e-8


def test_large_alpha_gives_the_uniform_policy(grid):
    gaps = [
        np.abs(tabular.soft_policy_iteration(grid.mdp, a)[0] - 0.25).max()
        for a in [1.0, 10.0, 100.0, 1000.0]
    ]
    assert np.all(np.diff(gaps) < 0) and gaps[-1] < 1e-3


def test_alpha_sweep_is_monotone(grid):
    entropy, ret, top = [], [], []
    for a in np.logspace(-3, 1, 13):
        pi, _ = tabular.soft_policy_iteration(grid.mdp, a)
        entropy.append(tabular.policy_entropy(pi)[grid.start])
        ret.append(tabular.expected_return(grid.mdp, pi, grid.start_distribution))
        top.append(route_split(grid, pi)[0])
    assert np.all(np.diff(entropy) >= -1e-9) and np.all(np.diff(ret) <= 1e-9)
    assert np.all(np.diff(top) >= -1e-9) and top[0] < 1e-6 and top[-1] > 0.49


def test_blocking_the_bottom_route_breaks_the_hard_policy_not_the_soft_one(grid):
    blocked = grid.with_walls(BOTTOM_ROUTE_CELL)
    start = blocked.start_distribution
    pi_hard = tabular.greedy_policy(tabular.value_iteration(grid.mdp)[0])
    pi_soft, _ = tabular.soft_policy_iteration(grid.mdp, 0.1)
    hard_blocked = tabular.expected_return(
        blocked.mdp, transfer_policy(pi_hard, grid, blocked), start
    )
    soft_blocked = tabular.expected_return(
        blocked.mdp, transfer_policy(pi_soft, grid, blocked), start
    )
    assert hard_blocked == 0.0
    assert soft_blocked > 0.05
    pi_replanned = tabular.greedy_policy(tabular.value_iteration(blocked.mdp)[0])
    assert tabular.expected_return(blocked.mdp, pi_replanned, start) == pytest.approx(
        grid.mdp.gamma**8
    )
    assert route_probabilities(blocked, pi_replanned, [TOP_ROUTE_CELL])[0] == pytest.approx(1.0)


def test_lemma2_on_the_gridworld_first_step_positive_then_zero(grid):
    """Section 5.2: from a random policy, the first improvement is strictly positive everywhere
    (the goal's random policy becomes uniform), every later one has minimum 0 up to rounding."""
    rng = np.random.default_rng(4)
    for _ in range(20):
        pi0 = rng.dirichlet(np.ones(4), size=grid.mdp.n_states)
        _, _, hist = tabular.soft_policy_iteration(grid.mdp, 0.1, pi0=pi0, return_history=True)
        assert hist.min_improvement[0] > 0.1
        assert np.all(np.abs(hist.min_improvement[1:]) < 1e-12)


def test_blocked_route_wall_is_at_5_3_and_the_hard_agent_sticks_at_5_2(grid):
    blocked = grid.with_walls(BOTTOM_ROUTE_CELL)
    assert BOTTOM_ROUTE_CELL == (5, 3) and BOTTOM_ROUTE_CELL not in blocked.cells
    Q_hard, _ = tabular.value_iteration(grid.mdp)
    pi_b = transfer_policy(tabular.greedy_policy(Q_hard), grid, blocked)
    d = tabular.state_distribution(blocked.mdp, pi_b, blocked.start_distribution)
    assert blocked.cells[int(np.argmax(d))] == (5, 2)
    assert pi_b[blocked.state_of(5, 2)].tolist() == [0.0, 0.0, 0.0, 1.0]  # always "right"
