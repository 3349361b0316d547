"""Exact policy-gradient quantities for softmax-tabular policies, and the sampled estimators.

Notebook 00b checks every policy-gradient claim against exact numbers, so the exact pieces live
here, next to the oracle they are built from (``minisac.tabular``: linear solves, float64).

The policy is a softmax over a table of logits ``theta`` of shape (S, A):

    π_θ(a|s) = exp θ[s, a] / Σ_b exp θ[s, b].

The objective is the ordinary (hard, entropy-free) discounted return from a start distribution
ρ₀, J(θ) = Σ_s ρ₀(s) V^π(s). The discounted state visitation is normalised to sum to one,

    d^π(s) = (1 − γ) Σ_t γ^t Pr(s_t = s | ρ₀, π),

so that the policy-gradient theorem and the performance difference lemma both carry the factor
1 / (1 − γ):

    ∇_θ J = 1/(1−γ) E_{s∼d^π, a∼π}[A^π(s, a) ∇_θ log π_θ(a|s)],
    ∂J/∂θ[s, a] = 1/(1−γ) d^π(s) π(a|s) A^π(s, a)             (softmax-tabular policies),
    J(π') − J(π) = 1/(1−γ) E_{s∼d^{π'}, a∼π'}[A^π(s, a)]        (performance difference lemma).

The sampled side works on episodes of a *layered* MDP (:func:`layered_mdp`): every episode
reaches an absorbing, reward-free state after a fixed number of steps, so a finite sampled
trajectory holds the whole return and every estimator below is exactly unbiased.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import softmax

from minisac import tabular
from minisac.tabular import FiniteMDP

__all__ = [
    "softmax_policy",
    "objective",
    "visitation",
    "q_values",
    "state_values",
    "advantage",
    "policy_gradient",
    "finite_difference_gradient",
    "performance_difference",
    "surrogate",
    "max_kl",
    "trpo_lower_bound",
    "layered_mdp",
    "Episodes",
    "sample_episodes",
    "score_gradients",
    "reinforce_estimates",
    "importance_weights",
    "importance_second_moment",
    "weighted_return_moments",
    "importance_sampling_variances",
]


def softmax_policy(theta) -> np.ndarray:
    """π_θ(a|s) = softmax_a θ[s, a]. Shape (S, A)."""
    theta = np.asarray(theta, dtype=np.float64)
    if theta.ndim != 2:
        raise ValueError(f"theta must have shape (S, A); got {theta.shape}.")
    return softmax(theta, axis=1)


def _as_policy(mdp: FiniteMDP, pi) -> np.ndarray:
    pi = np.asarray(pi, dtype=np.float64)
    if pi.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(
            f"pi must have shape (S, A) = {(mdp.n_states, mdp.n_actions)}; got {pi.shape}."
        )
    return pi


def q_values(mdp: FiniteMDP, pi) -> np.ndarray:
    """Exact (hard) Q^π(s, a), one linear solve. Shape (S, A)."""
    return tabular.soft_policy_evaluation(mdp, _as_policy(mdp, pi), alpha=0.0)


def state_values(mdp: FiniteMDP, pi) -> np.ndarray:
    """Exact (hard) V^π(s) = Σ_a π(a|s) Q^π(s, a). Shape (S,)."""
    pi = _as_policy(mdp, pi)
    return (pi * q_values(mdp, pi)).sum(axis=1)


def advantage(mdp: FiniteMDP, pi) -> np.ndarray:
    """A^π(s, a) = Q^π(s, a) − V^π(s). Shape (S, A); Σ_a π(a|s) A^π(s, a) = 0 in every state."""
    pi = _as_policy(mdp, pi)
    Q = q_values(mdp, pi)
    return Q - (pi * Q).sum(axis=1, keepdims=True)


def objective(mdp: FiniteMDP, pi, start) -> float:
    """J(π) = Σ_s ρ₀(s) V^π(s), the expected discounted return from ``start``."""
    return tabular.expected_return(mdp, _as_policy(mdp, pi), start)


def visitation(mdp: FiniteMDP, pi, start) -> np.ndarray:
    """d^π(s) = (1 − γ) Σ_t γ^t Pr(s_t = s): the discounted state visitation, summing to one."""
    return tabular.state_distribution(mdp, _as_policy(mdp, pi), start)


def policy_gradient(mdp: FiniteMDP, theta, start) -> np.ndarray:
    """The exact ∇_θ J for the softmax-tabular policy: 1/(1−γ) d^π(s) π(a|s) A^π(s, a). (S, A)."""
    pi = softmax_policy(theta)
    d = visitation(mdp, pi, start)
    return d[:, None] * pi * advantage(mdp, pi) / (1.0 - mdp.gamma)


def finite_difference_gradient(mdp: FiniteMDP, theta, start, eps: float = 1e-5) -> np.ndarray:
    """∇_θ J by central differences of the exact J, one logit at a time. Shape (S, A)."""
    theta = np.asarray(theta, dtype=np.float64)
    grad = np.zeros_like(theta)
    for index in np.ndindex(theta.shape):
        step = np.zeros_like(theta)
        step[index] = eps
        up = objective(mdp, softmax_policy(theta + step), start)
        down = objective(mdp, softmax_policy(theta - step), start)
        grad[index] = (up - down) / (2 * eps)
    return grad


def performance_difference(mdp: FiniteMDP, pi_new, pi_old, start) -> float:
    """The right side of the performance difference lemma: 1/(1−γ) E_{d^new, π_new}[A^old].

    It equals J(π_new) − J(π_old) exactly. The states are weighted by the *new* policy's
    visitation, which is what makes it hard to use for choosing π_new.
    """
    pi_new = _as_policy(mdp, pi_new)
    d_new = visitation(mdp, pi_new, start)
    gain = (pi_new * advantage(mdp, pi_old)).sum(axis=1)  # (S,)
    return float(d_new @ gain) / (1.0 - mdp.gamma)


def surrogate(mdp: FiniteMDP, pi_new, pi_old, start) -> float:
    """L_old(π_new) = J(π_old) + 1/(1−γ) E_{s∼d^old, a∼π_new}[A^old(s, a)].

    The performance difference lemma with the old policy's visitation in place of the new one:
    computable from the old policy's data (importance weights π_new/π_old per action), equal
    to J at π_new = π_old, with the same gradient there.
    """
    pi_new = _as_policy(mdp, pi_new)
    d_old = visitation(mdp, pi_old, start)
    gain = (pi_new * advantage(mdp, pi_old)).sum(axis=1)
    return objective(mdp, pi_old, start) + float(d_old @ gain) / (1.0 - mdp.gamma)


def max_kl(pi_old, pi_new) -> float:
    """D_KL^max(π_old, π_new) = max_s KL(π_old(·|s) ‖ π_new(·|s)), in nats."""
    pi_old = np.asarray(pi_old, dtype=np.float64)
    pi_new = np.asarray(pi_new, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(pi_old > 0, pi_old * (np.log(pi_old) - np.log(pi_new)), 0.0)
    return float(terms.sum(axis=1).max())


def trpo_lower_bound(mdp: FiniteMDP, pi_new, pi_old, start) -> float:
    """L_old(π_new) − C · D_KL^max(π_old, π_new), C = 4 ε γ / (1 − γ)², ε = max |A^old|.

    Theorem 1 of Schulman et al. (2015, "Trust Region Policy Optimization", ICML), with their
    bound on total variation by KL: J(π_new) is never below this number.
    """
    eps = float(np.abs(advantage(mdp, pi_old)).max())
    C = 4 * eps * mdp.gamma / (1.0 - mdp.gamma) ** 2
    return surrogate(mdp, pi_new, pi_old, start) - C * max_kl(pi_old, pi_new)


# -- sampled episodes ---------------------------------------------------------------------


def layered_mdp(
    n_layers: int = 3,
    states_per_layer: int = 2,
    n_actions: int = 3,
    gamma: float = 0.9,
    reward_offset: float = 0.0,
    seed: int = 0,
) -> tuple[FiniteMDP, np.ndarray]:
    """An episodic MDP whose episodes all last exactly ``n_layers`` rewarded steps.

    The states come in layers; every action moves from layer t to a random state of layer t + 1
    (random transition probabilities), and the last layer moves to one absorbing terminal state
    (the last state index) that pays nothing forever. Rewards are uniform on [0, 1) plus
    ``reward_offset`` (a positive offset makes every return large and positive, the case a
    baseline helps most). The episode starts uniformly in layer 0.

    Returns ``(mdp, start)``. The terminal state has ``n_actions`` identical actions, so its
    advantage and its part of every exact gradient are zero.
    """
    rng = np.random.default_rng(seed)
    S = n_layers * states_per_layer + 1
    terminal = S - 1
    P = np.zeros((S, n_actions, S))
    R = np.zeros((S, n_actions))
    for layer in range(n_layers):
        for i in range(states_per_layer):
            s = layer * states_per_layer + i
            R[s] = rng.uniform(size=n_actions) + reward_offset
            if layer == n_layers - 1:
                P[s, :, terminal] = 1.0
            else:
                nxt = slice((layer + 1) * states_per_layer, (layer + 2) * states_per_layer)
                P[s, :, nxt] = rng.dirichlet(np.ones(states_per_layer), size=n_actions)
    P[terminal, :, terminal] = 1.0
    start = np.zeros(S)
    start[:states_per_layer] = 1.0 / states_per_layer
    return FiniteMDP(P, R, gamma), start


@dataclass(frozen=True)
class Episodes:
    """``n`` sampled episodes of ``T`` steps: ``states``, ``actions`` (int) and ``rewards``, (n, T)."""

    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray

    @property
    def n(self) -> int:
        return self.states.shape[0]

    @property
    def horizon(self) -> int:
        return self.states.shape[1]


def _draw(probs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One index per row of ``probs`` (n, K), by the inverse CDF of a uniform draw."""
    u = rng.uniform(size=(probs.shape[0], 1))
    return np.minimum((u > np.cumsum(probs, axis=1)).sum(axis=1), probs.shape[1] - 1)


def sample_episodes(
    mdp: FiniteMDP, pi, start, n: int, horizon: int, rng: np.random.Generator
) -> Episodes:
    """Roll ``n`` episodes of ``horizon`` steps with policy ``pi`` from ``start``, all at once."""
    pi = _as_policy(mdp, pi)
    states = np.zeros((n, horizon), dtype=np.int64)
    actions = np.zeros((n, horizon), dtype=np.int64)
    rewards = np.zeros((n, horizon))
    s = _draw(np.broadcast_to(np.asarray(start, dtype=np.float64), (n, mdp.n_states)), rng)
    for t in range(horizon):
        a = _draw(pi[s], rng)
        states[:, t], actions[:, t], rewards[:, t] = s, a, mdp.R[s, a]
        s = _draw(mdp.P[s, a], rng)
    return Episodes(states, actions, rewards)


def score_gradients(episodes: Episodes, pi, weights) -> np.ndarray:
    """Per episode, Σ_t weights[:, t] ∇_θ log π_θ(a_t|s_t) for the softmax-tabular policy.

    For this policy ∇_θ log π(a|s) is e_s ⊗ (e_a − π(·|s)): +1 − π(a|s) on the taken logit,
    −π(b|s) on the other logits of state s, 0 elsewhere. Returns shape (n, S, A).
    """
    pi = np.asarray(pi, dtype=np.float64)
    weights = np.asarray(weights, dtype=np.float64)
    n, T = episodes.states.shape
    grads = np.zeros((n,) + pi.shape)
    rows = np.arange(n)
    for t in range(T):
        s, a, w = episodes.states[:, t], episodes.actions[:, t], weights[:, t]
        grads[rows, s, :] -= w[:, None] * pi[s]
        grads[rows, s, a] += w
    return grads


def reinforce_estimates(
    episodes: Episodes, pi, gamma: float, kind: str, V=None, A=None
) -> np.ndarray:
    """One estimate of ∇_θ J per episode, shape (n, S, A); all four kinds are unbiased.

    ``kind``:
        ``"total"``        Σ_t ∇log π(a_t|s_t) · R(τ), R(τ) = Σ_t γ^t r_t (vanilla REINFORCE);
        ``"reward_to_go"`` Σ_t ∇log π(a_t|s_t) · γ^t G_t, G_t = Σ_{t'≥t} γ^{t'−t} r_{t'};
        ``"baseline"``     Σ_t ∇log π(a_t|s_t) · γ^t (G_t − V(s_t)), with ``V`` (S,);
        ``"advantage"``    Σ_t ∇log π(a_t|s_t) · γ^t A(s_t, a_t), with ``A`` (S, A).
    """
    r = episodes.rewards
    T = episodes.horizon
    discount = gamma ** np.arange(T)
    if kind == "total":
        weights = np.repeat((r * discount).sum(axis=1, keepdims=True), T, axis=1)
    elif kind in ("reward_to_go", "baseline"):
        # γ^t G_t = Σ_{t' ≥ t} γ^{t'} r_{t'}: a reversed cumulative sum of the discounted rewards.
        weights = np.cumsum((r * discount)[:, ::-1], axis=1)[:, ::-1]
        if kind == "baseline":
            if V is None:
                raise ValueError('kind="baseline" needs V, the baseline per state (S,).')
            weights = weights - discount * np.asarray(V)[episodes.states]
    elif kind == "advantage":
        if A is None:
            raise ValueError('kind="advantage" needs A, the advantage table (S, A).')
        weights = discount * np.asarray(A)[episodes.states, episodes.actions]
    else:
        raise ValueError(
            f"kind must be 'total', 'reward_to_go', 'baseline' or 'advantage'; got {kind!r}."
        )
    return score_gradients(episodes, pi, weights)


def importance_weights(episodes: Episodes, pi_target, pi_behaviour) -> np.ndarray:
    """Per-episode ratios Π_t π_target(a_t|s_t) / π_behaviour(a_t|s_t). Shape (n,).

    With these weights, the mean of w · R(τ) over episodes of the behaviour policy is an
    unbiased estimate of the target policy's J (if π_behaviour > 0 wherever π_target > 0).
    """
    s, a = episodes.states, episodes.actions
    ratios = np.asarray(pi_target)[s, a] / np.asarray(pi_behaviour)[s, a]
    return ratios.prod(axis=1)


def importance_second_moment(mdp: FiniteMDP, pi_target, pi_behaviour, start, horizon: int) -> float:
    """E_behaviour[w²] of the ``horizon``-step episode weight w, exactly, by a backward recursion.

    u_0 = 1 and u_{k+1}(s) = Σ_a π_target(a|s)² / π_behaviour(a|s) · Σ_s' P(s'|s, a) u_k(s');
    the answer is Σ_s ρ₀(s) u_horizon(s). Since E[w] = 1, the variance of w is this minus 1.
    Kish's effective sample size n / E[w²] comes from it; it describes the *self-normalised*
    estimate only, and only roughly (see :func:`importance_sampling_variances`).
    """
    target = _as_policy(mdp, pi_target)
    behaviour = _as_policy(mdp, pi_behaviour)
    ratio_sq = np.where(target > 0, target**2 / np.where(behaviour > 0, behaviour, 1.0), 0.0)
    u = np.ones(mdp.n_states)
    for _ in range(horizon):
        u = (ratio_sq * (mdp.P @ u)).sum(axis=1)
    return float(np.asarray(start, dtype=np.float64) @ u)


def weighted_return_moments(
    mdp: FiniteMDP, pi_target, pi_behaviour, start, horizon: int
) -> tuple[float, float, float]:
    """``(E_β[w²], E_β[w² R], E_β[w² R²])`` for ``horizon``-step episodes, exactly.

    w is the episode's importance weight Π_t π_target(a_t|s_t) / π_behaviour(a_t|s_t) and R its
    discounted return Σ_t γ^t r(s_t, a_t). Under β every step contributes the factor
    q(a|s) = π_target(a|s)² / π_behaviour(a|s), so the three sums are a backward recursion over
    the return-to-go G from each state, k steps before the end (m0 = 1, m1 = m2 = 0 at the end):

        m0(s) = Σ_a q Σ_s' P m0(s'),
        m1(s) = Σ_a q Σ_s' P [r m0(s') + γ m1(s')],
        m2(s) = Σ_a q Σ_s' P [r² m0(s') + 2 r γ m1(s') + γ² m2(s')],

    with r = r(s, a); the answers are ρ₀ · m0, ρ₀ · m1, ρ₀ · m2 after ``horizon`` steps. With
    target = behaviour, w = 1 and they are 1, E[R] and E[R²].
    """
    target = _as_policy(mdp, pi_target)
    behaviour = _as_policy(mdp, pi_behaviour)
    q = np.where(target > 0, target**2 / np.where(behaviour > 0, behaviour, 1.0), 0.0)  # (S, A)
    r, g = mdp.R, mdp.gamma
    m0, m1, m2 = np.ones(mdp.n_states), np.zeros(mdp.n_states), np.zeros(mdp.n_states)
    for _ in range(horizon):
        e0, e1, e2 = mdp.P @ m0, mdp.P @ m1, mdp.P @ m2  # (S, A) each: expectations over s'
        m0, m1, m2 = (
            (q * e0).sum(axis=1),
            (q * (r * e0 + g * e1)).sum(axis=1),
            (q * (r**2 * e0 + 2 * r * g * e1 + g**2 * e2)).sum(axis=1),
        )
    rho = np.asarray(start, dtype=np.float64)
    return float(rho @ m0), float(rho @ m1), float(rho @ m2)


def importance_sampling_variances(
    mdp: FiniteMDP, pi_target, pi_behaviour, start, horizon: int
) -> dict[str, float]:
    """Exact per-episode variances of the two importance-sampling estimates of J(π_target).

    With n episodes of β, the **plain** estimate (1/n) Σ w_i R_i is unbiased with variance
    ``plain / n``, where plain = E_β[w² R²] − J². The **self-normalised** estimate
    Σ w_i R_i / Σ w_i is biased by O(1/n) and, to first order in 1/n (the delta method), has
    variance ``self_normalised / n`` with self_normalised = E_β[w² (R − J)²]. ``on_policy`` is
    Var_π(R), the variance of one episode of the target itself.

    Kish's effective sample size n / E[w²] says that self_normalised ≈ E[w²] · on_policy: true
    when (R − J)² is about uncorrelated with w². The plain estimate has no such rule: it also
    pays for the spread of w itself, about (E[w²] − 1) J², which is large whenever J is far
    from 0, for example when every reward is positive.
    """
    J = objective(mdp, pi_target, start)
    m0, m1, m2 = weighted_return_moments(mdp, pi_target, pi_behaviour, start, horizon)
    _, _, on_m2 = weighted_return_moments(mdp, pi_target, pi_target, start, horizon)
    return {
        "J": J,
        "second_moment": m0,
        "plain": m2 - J**2,
        "self_normalised": m2 - 2 * J * m1 + J**2 * m0,
        "on_policy": on_m2 - J**2,
    }
