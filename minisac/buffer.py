"""Replay buffer: preallocated, float32, each observation stored once.

Layout (``N`` = capacity, ``D`` = observation size, ``d`` = action size)::

    obs          (N, D) float32   observation s_t of transition t
    action       (N, d) float32   action a_t in [-1, 1]
    reward       (N,)   float32   r_t
    terminated   (N,)   bool      s_{t+1} is terminal: do not bootstrap
    episode_end  (N,)   bool      t was the last step of its episode (terminated OR truncated)
    final_obs    {t: (D,)}        s_{t+1} for episode-end transitions only (small dict)

The next observation is never stored in its own (N, D) array. Transitions are added in the
order they happen, so for a transition ``t`` that does not end an episode ``s_{t+1}`` is the
observation of the next transition, ``obs[(t + 1) % N]``. For the last transition of an episode
(terminated or truncated by a time limit) the next observation is the final observation the
environment returned, which is kept in ``final_obs``; there is one per episode, so it costs
``D · 4 / episode_length`` bytes per transition. The newest transition's next observation is
kept in ``pending_next_obs`` until the following transition arrives.

Bytes per transition: ``4·D + 4·d + 4 + 1 + 1`` (+ 8 with HER for the episode-end index).
HumanoidStandup-v5 (D = 348, d = 17): 1466 bytes, 1.47 GB for 10⁶ transitions. Stable-Baselines3's
ReplayBuffer keeps ``observations`` and ``next_observations`` separately, in the space's dtype
(float64 for MuJoCo): ``2·8·D + 4·d + 4·3`` = 5648 bytes, 5.65 GB for 10⁶ transitions.

Truncation vs termination (Gymnasium 1.x): ``terminated`` is the only flag the critic target
uses (it stops bootstrapping). A time-limit truncation still has ``terminated = False``, so its
target bootstraps from ``V(s_{t+1})`` with the true final observation from ``final_obs``.

HER ('future' strategy, k = 4): with probability ``k / (k + 1)`` a sampled transition gets its
desired goal replaced by the achieved goal of ``s_{t'+1}`` for a ``t'`` drawn uniformly from
``t ... end of episode``, and its reward is recomputed with the environment's ``compute_reward``
(one vectorised call per batch). Only transitions of finished episodes are relabelled.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class Batch:
    """A sampled minibatch as float32 torch tensors: obs/next_obs (B, D), action (B, d),
    reward (B,), terminated (B,) (1.0 = terminal, do not bootstrap)."""

    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor


@dataclass(frozen=True)
class GoalLayout:
    """Where the goals sit inside a flattened goal observation [observation, achieved, desired]."""

    obs_size: int
    goal_size: int

    @property
    def achieved(self) -> slice:
        return slice(self.obs_size, self.obs_size + self.goal_size)

    @property
    def desired(self) -> slice:
        return slice(self.obs_size + self.goal_size, self.obs_size + 2 * self.goal_size)


class ReplayBuffer:
    """Ring buffer of transitions; see the module docstring for the memory layout.

    Args:
        capacity: number of transitions kept (oldest are overwritten).
        obs_dim: size of the flat observation.
        act_dim: size of the action.
        goal_layout: a :class:`GoalLayout`; with ``compute_reward`` it enables 'future'
            relabelling (HER).
        her_k: relabelled goals per real goal (probability of relabelling = k / (k + 1)).
        compute_reward: ``compute_reward(achieved_goal (B, g), desired_goal (B, g), info)`` -> (B,).
    """

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        act_dim: int,
        goal_layout: GoalLayout | None = None,
        compute_reward: Callable | None = None,
        her_k: int = 4,
    ) -> None:
        if int(capacity) < 2:
            raise ValueError(f"buffer capacity must be at least 2, got {capacity}.")
        if (goal_layout is None) != (compute_reward is None):
            raise ValueError("HER needs both goal_layout and compute_reward (or neither).")
        if goal_layout is not None and int(her_k) < 1:
            raise ValueError(f"her_k must be a positive integer, got {her_k}.")
        self.capacity = int(capacity)
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.obs = np.zeros((self.capacity, self.obs_dim), dtype=np.float32)
        self.action = np.zeros((self.capacity, self.act_dim), dtype=np.float32)
        self.reward = np.zeros(self.capacity, dtype=np.float32)
        self.terminated = np.zeros(self.capacity, dtype=bool)
        self.episode_end = np.zeros(self.capacity, dtype=bool)
        self.final_obs: dict[int, np.ndarray] = {}
        self.pending_next_obs: np.ndarray | None = None
        self.goal_layout = goal_layout
        self.compute_reward = compute_reward
        self.her_k = int(her_k)
        # HER bookkeeping: index of the last transition of each transition's episode (-1: running)
        self.episode_last = np.full(self.capacity, -1, dtype=np.int64) if goal_layout else None
        self.episode_first = 0  # ring index where the running episode started
        self.ptr = 0  # ring index the next transition is written to
        self.size = 0

    def __len__(self) -> int:
        return self.size

    @property
    def bytes_per_transition(self) -> int:
        """Bytes of the preallocated arrays per transition (final observations not counted)."""
        arrays = [self.obs, self.action, self.reward, self.terminated, self.episode_end]
        if self.episode_last is not None:
            arrays.append(self.episode_last)
        return sum(a.nbytes for a in arrays) // self.capacity

    # -- writing -------------------------------------------------------------------------------
    def add(self, obs, action, reward, next_obs, terminated: bool, truncated: bool) -> None:
        """Store one transition (s, a, r, s', terminated, truncated); call in time order."""
        t = self.ptr
        if t in self.final_obs:  # overwriting an old episode end: drop its final observation
            del self.final_obs[t]
        self.obs[t] = obs
        self.action[t] = action
        self.reward[t] = reward
        self.terminated[t] = terminated
        ends = bool(terminated or truncated)
        self.episode_end[t] = ends
        if ends:
            self.final_obs[t] = np.asarray(next_obs, dtype=np.float32).copy()
            self.pending_next_obs = None
        else:
            self.pending_next_obs = np.asarray(next_obs, dtype=np.float32).copy()
        if self.episode_last is not None:
            self.episode_last[t] = -1
            if ends:
                self._mark_episode(self.episode_first, t)
        self.ptr = (t + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        if ends:
            self.episode_first = self.ptr

    def _mark_episode(self, first: int, last: int) -> None:
        if first <= last:
            self.episode_last[first : last + 1] = last
        else:  # the episode wrapped around the end of the ring
            self.episode_last[first:] = last
            self.episode_last[: last + 1] = last

    # -- reading -------------------------------------------------------------------------------
    @property
    def newest(self) -> int:
        return (self.ptr - 1) % self.capacity

    def next_obs_of(self, idx: np.ndarray) -> np.ndarray:
        """s_{t+1} for ring indices ``idx`` (shape (B,)) -> (B, D) float32."""
        nxt = self.obs[(idx + 1) % self.capacity]  # fancy indexing copies: safe to edit
        for row in np.flatnonzero(self.episode_end[idx]):
            nxt[row] = self.final_obs[int(idx[row])]
        if self.pending_next_obs is not None:
            nxt[idx == self.newest] = self.pending_next_obs
        return nxt

    def sample_indices(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform ring indices of stored transitions, shape (batch_size,)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer; add transitions first.")
        return rng.integers(0, self.size, size=batch_size)

    def sample_arrays(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Sample a minibatch as numpy arrays (HER relabelling applied when enabled)."""
        idx = self.sample_indices(batch_size, rng)
        obs = self.obs[idx]
        next_obs = self.next_obs_of(idx)
        reward = self.reward[idx]
        if self.goal_layout is not None:
            obs, next_obs, reward = self._relabel(idx, obs, next_obs, reward, rng)
        return {
            "obs": obs,
            "action": self.action[idx],
            "reward": reward,
            "next_obs": next_obs,
            "terminated": self.terminated[idx].astype(np.float32),
        }

    def sample(self, batch_size: int, rng: np.random.Generator, device="cpu") -> Batch:
        """Sample a minibatch of float32 tensors on ``device``."""
        arrays = self.sample_arrays(batch_size, rng)
        return Batch(**{k: torch.from_numpy(v).to(device) for k, v in arrays.items()})

    def _relabel(self, idx, obs, next_obs, reward, rng):
        """HER 'future': replace the desired goal with an achieved goal from later in the episode."""
        layout = self.goal_layout
        last = self.episode_last[idx]  # (B,) -1 while the episode is still running
        relabel = (rng.random(len(idx)) < self.her_k / (self.her_k + 1)) & (last >= 0)
        rows = np.flatnonzero(relabel)
        if len(rows) == 0:
            return obs, next_obs, reward
        t = idx[rows]
        steps_left = (last[rows] - t) % self.capacity  # t' - t ranges over 0 .. steps_left
        future = t + np.floor(rng.random(len(rows)) * (steps_left + 1)).astype(np.int64)
        future %= self.capacity
        new_goal = self.next_obs_of(future)[:, layout.achieved]  # (R, g) achieved goal of s_{t'+1}
        obs[rows, layout.desired] = new_goal
        next_obs[rows, layout.desired] = new_goal
        achieved = next_obs[rows, layout.achieved]
        new_reward = self.compute_reward(achieved, new_goal, {})  # r = R(achieved of s_{t+1}, g')
        reward = reward.copy()
        reward[rows] = np.asarray(new_reward, dtype=np.float32)
        return obs, next_obs, reward

    # -- saving --------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything needed to continue exactly (arrays trimmed to the filled part)."""
        n = self.size
        state = {
            "capacity": self.capacity,
            "ptr": self.ptr,
            "size": n,
            "episode_first": self.episode_first,
            "obs": self.obs[:n].copy(),
            "action": self.action[:n].copy(),
            "reward": self.reward[:n].copy(),
            "terminated": self.terminated[:n].copy(),
            "episode_end": self.episode_end[:n].copy(),
            "final_idx": np.array(sorted(self.final_obs), dtype=np.int64),
            "final_obs": np.stack([self.final_obs[k] for k in sorted(self.final_obs)])
            if self.final_obs
            else np.zeros((0, self.obs_dim), np.float32),
            "pending_next_obs": self.pending_next_obs,
        }
        if self.episode_last is not None:
            state["episode_last"] = self.episode_last[:n].copy()
        return state

    def load_state_dict(self, state: dict) -> None:
        if int(state["capacity"]) != self.capacity:
            raise ValueError(
                f"saved buffer has capacity {state['capacity']} but this one has "
                f"{self.capacity}; use the same --buffer-size to resume."
            )
        n = int(state["size"])
        self.ptr, self.size = int(state["ptr"]), n
        self.episode_first = int(state["episode_first"])
        for name in ("obs", "action", "reward", "terminated", "episode_end"):
            getattr(self, name)[:n] = state[name]
        self.final_obs = {
            int(k): np.asarray(v, np.float32)
            for k, v in zip(state["final_idx"], state["final_obs"], strict=True)
        }
        pending = state["pending_next_obs"]
        self.pending_next_obs = None if pending is None else np.asarray(pending, np.float32)
        if self.episode_last is not None:
            self.episode_last[:n] = state["episode_last"]
