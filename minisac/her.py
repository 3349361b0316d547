"""Hindsight experience replay (HER), 'future' strategy, as a pure function on a batch.

A goal-conditioned transition ``(s_t, a_t, r_t, s_{t+1})`` of an episode that failed to reach its
desired goal ``g`` says nothing useful about ``g``. But it is a perfectly good transition for a
goal the agent DID reach later in the same episode. HER replaces the desired goal by such an
achieved goal and recomputes the reward for it.

The convention (the same as :class:`minisac.buffer.ReplayBuffer`, which does this at sample
time on its ring indices; this module states it on episode indices and time steps)::

    episode e has L_e transitions t = 0 … L_e − 1 and L_e + 1 achieved goals
    achieved_goals[e, j] = achieved goal of the state s_j,   j = 0 … L_e

    relabel transition (e, t)   with probability k / (k + 1)      (k = 4: 0.8)
    t'  uniform in {t, t + 1, …, L_e − 1}                        (now or later, never earlier)
    g'  = achieved_goals[e, t' + 1]                               (the state AFTER step t')
    r'  = compute_reward(achieved_goals[e, t + 1], g', {})        (what s_{t+1} achieved vs g')

So the new goal is one of ``achieved_goals[e, t+1 … L_e]``; ``t' = t`` makes it the goal the
transition itself achieved, a guaranteed success. Every other transition keeps its desired goal
and its stored reward. The randomness comes in as uniforms in [0, 1): ``u_relabel < k/(k+1)``
decides whether to relabel, ``t' = t + ⌊u_future · (L_e − t)⌋`` picks the step; the replay
buffer draws them from its generator (``rng.random``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["future_goal_index", "negative_distance_reward", "relabel_future", "relabel_probability"]


def relabel_probability(k: int) -> float:
    """Probability that a transition is relabelled: k relabelled goals per real one, k / (k + 1)."""
    return k / (k + 1)


def future_goal_index(t: np.ndarray, length: np.ndarray, u_future: np.ndarray) -> np.ndarray:
    """Index j = t' + 1 of the achieved goal that becomes the new goal, shape (B,).

    t' = t + ⌊u · (L − t)⌋ is uniform in {t, …, L − 1} for u uniform in [0, 1).
    """
    steps_left = length - t  # (B,)  number of choices for t': t … L − 1
    t_prime = t + np.floor(u_future * steps_left).astype(np.int64)  # (B,)
    return t_prime + 1  # the goal achieved by s_{t'+1}


def relabel_future(
    batch: dict[str, np.ndarray],
    achieved_goals: np.ndarray,
    lengths: np.ndarray,
    u_relabel: np.ndarray,
    u_future: np.ndarray,
    k: int,
    compute_reward: Callable,
) -> tuple[np.ndarray, np.ndarray]:
    """HER 'future' relabelling of a batch; returns new arrays ``(desired_goal, reward)``.

    Args:
        batch: ``episode`` (B,) int and ``t`` (B,) int locate each transition;
            ``desired_goal`` (B, g) and ``reward`` (B,) are its stored goal and reward.
        achieved_goals: (E, T_max + 1, g); row e holds the achieved goals of s_0 … s_{L_e}
            (the rest is padding).
        lengths: (E,) number of transitions L_e of each episode.
        u_relabel: (B,) uniforms in [0, 1) that decide which samples are relabelled (see the
            module docstring).
        u_future: (B,) uniforms in [0, 1) that pick the future step of each relabelled goal.
        k: relabelled goals per real goal.
        compute_reward: ``compute_reward(achieved (B, g), desired (B, g), info) -> (B,)``.
    """
    episode, t = batch["episode"], batch["t"]  # (B,), (B,)
    relabel = u_relabel < relabel_probability(k)  # (B,) bool
    j = future_goal_index(t, lengths[episode], u_future)  # (B,)  in t + 1 … L_e
    future_goal = achieved_goals[episode, j]  # (B, g)  g' = achieved goal of s_{t'+1}
    desired_goal = np.where(relabel[:, None], future_goal, batch["desired_goal"])  # (B, g)
    next_achieved = achieved_goals[episode, t + 1]  # (B, g)  achieved goal of s_{t+1}
    new_reward = np.asarray(compute_reward(next_achieved, desired_goal, {}), dtype=np.float64)
    reward = np.where(relabel, new_reward, batch["reward"])  # (B,)  r' only where relabelled
    return desired_goal, reward


def negative_distance_reward(achieved: np.ndarray, desired: np.ndarray, info: dict) -> np.ndarray:
    """A dense goal reward, ``−‖achieved − desired‖`` per row (the exercise check uses it)."""
    return -np.linalg.norm(np.asarray(achieved) - np.asarray(desired), axis=-1)
