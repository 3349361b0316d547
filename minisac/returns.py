"""The Monte-Carlo soft return of a rollout: a sample of Q^π(s_t, a_t) for every step.

It is unbiased when the rollout ends in a true termination, or when the bootstrap V̂(s_T) of a
truncated one is itself unbiased; otherwise it carries the bootstrap's error, discounted.

Convention (the same as :mod:`minisac.tabular` and :mod:`minisac.losses`, Haarnoja et al. 2018):
the soft Q-value leaves out the entropy of the CURRENT step,

    Q^π(s, a) = r(s, a) + γ E_{s'}[V^π(s')],      V^π(s) = E_{a~π}[Q^π(s, a) − α log π(a|s)].

One rollout ``s_0, a_0, r_0, s_1, a_1, r_1, …, s_T`` (actions from π) gives ``G_t`` by the
backward recursion

    G_{T−1} = r_{T−1} + γ (1 − terminated) V̂(s_T)        (V̂(s_T): the ``bootstrap``)
    G_t     = r_t + γ [G_{t+1} − α log π(a_{t+1}|s_{t+1})]  for t < T − 1.

A core module (numpy only): :mod:`minisac.analysis` uses it to measure a critic's bias, and the
check of sheet 04's ``soft_returns`` exercise compares with it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["soft_returns"]


def soft_returns(
    rewards,
    log_probs,
    alpha: float,
    gamma: float,
    terminated_last,
    bootstrap=0.0,
) -> np.ndarray:
    """Monte-Carlo soft returns ``G_t``, estimates of ``Q^π(s_t, a_t)``, for every step t.

    Args:
        rewards: ``(..., T)`` rewards r_t of one rollout (or a batch of rollouts, leading dims).
        log_probs: ``(..., T)`` log π(a_t|s_t) of the actions taken (``log_probs[..., 0]`` is
            not used: Q(s_0, a_0) does not include the first step's entropy).
        alpha: temperature α ≥ 0.
        gamma: discount γ in [0, 1].
        terminated_last: ``(...)`` bool, True when the state after the last step is terminal.
        bootstrap: ``(...)`` or a number, V̂(s_T) for rollouts that did NOT terminate
            (truncated by a time limit); ignored where ``terminated_last`` is True.

    Returns:
        ``(..., T)`` float64 array of G_t, with ``G_t = r_t + γ (G_{t+1} − α log π(a_{t+1}|s_{t+1}))``.
    """
    rewards = np.asarray(rewards, dtype=np.float64)  # (..., T)
    log_probs = np.asarray(log_probs, dtype=np.float64)  # (..., T)
    if rewards.shape != log_probs.shape or rewards.ndim == 0 or rewards.shape[-1] == 0:
        raise ValueError(
            "rewards and log_probs must have the same shape (..., T) with T >= 1; got "
            f"{rewards.shape} and {log_probs.shape}."
        )
    batch_shape = rewards.shape[:-1]
    terminated_last = np.broadcast_to(np.asarray(terminated_last, dtype=bool), batch_shape)
    bootstrap = np.broadcast_to(np.asarray(bootstrap, dtype=np.float64), batch_shape)

    returns = np.empty_like(rewards)  # (..., T)
    next_value = np.where(terminated_last, 0.0, bootstrap)  # (...)  V̂(s_T), 0 after termination
    for t in reversed(range(rewards.shape[-1])):
        returns[..., t] = rewards[..., t] + gamma * next_value  # G_t = r_t + γ V̂(s_{t+1})
        next_value = returns[..., t] - alpha * log_probs[..., t]  # V̂(s_t) = G_t − α log π(a_t|s_t)
    return returns
