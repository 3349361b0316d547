"""Environment construction: one function, ``make_env``, that SAC can trust.

It refuses what SAC cannot handle (discrete or image spaces, unknown ids) with a message that
says what to do, and flattens goal-conditioned Dict observations in a fixed, documented order::

    flat = concatenate([observation, achieved_goal, desired_goal])      # (D,) float32

so ``flat[:n_obs]`` is the observation, ``flat[n_obs : n_obs + g]`` the achieved goal and
``flat[n_obs + g :]`` the desired goal (see :class:`minisac.buffer.GoalLayout`). The env keeps
its own action bounds; the agent's [-1, 1] actions are mapped with
:class:`minisac.distributions.ActionBounds` in the trainer, the one place that does it.
"""

from __future__ import annotations

import difflib
import os

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from minisac.buffer import GoalLayout

os.environ.setdefault("MUJOCO_GL", "egl")
# pygame (which renders Pendulum-v1) prints a greeting on import; evaluate prints one JSON line.
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")
_registered = False


def register_robotics() -> None:
    """Register the gymnasium_robotics environments (PointMaze, Fetch, ...) once."""
    global _registered
    if _registered:
        return
    import contextlib
    import io
    import warnings

    # Its import prints a notice about the Adroit hand's rewards (unrelated to the course).
    with warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()):
        warnings.simplefilter("ignore")
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
    _registered = True


class FlattenGoalObservation(gym.ObservationWrapper):
    """Dict goal observation -> flat float32 vector [observation, achieved_goal, desired_goal]."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        sizes = [int(np.prod(env.observation_space[k].shape)) for k in GOAL_KEYS]
        if sizes[1] != sizes[2]:
            raise ValueError(
                f"achieved_goal ({sizes[1]}) and desired_goal ({sizes[2]}) must have one size."
            )
        self.goal_layout = GoalLayout(obs_size=sizes[0], goal_size=sizes[1])
        self.observation_space = spaces.Box(-np.inf, np.inf, (sum(sizes),), np.float32)

    def observation(self, observation: dict) -> np.ndarray:
        return np.concatenate(
            [np.asarray(observation[k], dtype=np.float32).ravel() for k in GOAL_KEYS]
        )


class Float32Observation(gym.ObservationWrapper):
    """Cast a flat Box observation to float32 (MuJoCo envs return float64)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        space = env.observation_space
        self.observation_space = spaces.Box(
            space.low.astype(np.float32), space.high.astype(np.float32), space.shape, np.float32
        )

    def observation(self, observation) -> np.ndarray:
        return np.asarray(observation, dtype=np.float32)


def is_goal_space(space: spaces.Space) -> bool:
    return isinstance(space, spaces.Dict) and all(k in space.spaces for k in GOAL_KEYS)


def check_env_id(env_id: str) -> None:
    """Raise ValueError for an unknown id, suggesting the closest registered names."""
    if env_id in gym.registry:
        return
    register_robotics()  # slow import: only when the id is not a core Gymnasium one
    if env_id in gym.registry:
        return
    close = difflib.get_close_matches(env_id, list(gym.registry), n=5, cutoff=0.5)
    hint = f" Did you mean: {', '.join(close)}?" if close else ""
    raise ValueError(f"unknown environment id {env_id!r}.{hint}")


def _check_spaces(env_id: str, env: gym.Env) -> None:
    act = env.action_space
    if not isinstance(act, spaces.Box):
        raise ValueError(
            f"{env_id} has a {type(act).__name__} action space; SAC here needs continuous "
            "(Box) actions. Use DQN-style methods for discrete actions, or a continuous env."
        )
    if len(act.shape) != 1:
        raise ValueError(f"{env_id}: action space must be 1-D, got shape {act.shape}.")
    if not (np.all(np.isfinite(act.low)) and np.all(np.isfinite(act.high))):
        raise ValueError(f"{env_id}: action bounds must be finite, got {act}.")
    obs = env.observation_space
    if is_goal_space(obs):
        parts = [obs[k] for k in GOAL_KEYS]
    elif isinstance(obs, spaces.Box):
        parts = [obs]
    else:
        raise ValueError(
            f"{env_id} has a {type(obs).__name__} observation space; minisac handles flat Box "
            "observations and goal Dicts with observation/achieved_goal/desired_goal."
        )
    for part in parts:
        if not isinstance(part, spaces.Box) or len(part.shape) != 1:
            raise ValueError(
                f"{env_id}: observations must be flat vectors; got {part}. Image or "
                "multi-dimensional observations need a convolutional encoder (not in minisac)."
            )
        if not np.issubdtype(part.dtype, np.floating):
            raise ValueError(
                f"{env_id}: observation dtype {part.dtype} looks like an image or discrete "
                "space; minisac needs floating-point vector observations."
            )


def make_env(env_id: str, seed: int | None = None, render_mode: str | None = None, **kwargs):
    """Build ``env_id`` with flat float32 observations; goal Dicts flattened as documented.

    Args:
        env_id: a registered Gymnasium id, e.g. ``"Pendulum-v1"``, ``"PointMaze_UMaze-v3"``.
        seed: seeds the first ``reset`` and the action space (``None``: unseeded).
        render_mode: e.g. ``"rgb_array"`` for offscreen video.
        **kwargs: passed to ``gym.make`` (env options such as ``reward_type``).

    Returns:
        The wrapped env. Goal envs have ``env.goal_layout`` (a GoalLayout) and
        ``env.unwrapped.compute_reward``; others have ``env.goal_layout = None``.
    """
    check_env_id(env_id)
    env = gym.make(env_id, render_mode=render_mode, **kwargs)
    _check_spaces(env_id, env)
    if is_goal_space(env.observation_space):
        env = FlattenGoalObservation(env)
    else:
        env = Float32Observation(env)
        env.goal_layout = None
    if seed is not None:
        env.action_space.seed(int(seed))
        env.reset(seed=int(seed))
    return env


def goal_reward_function(env: gym.Env):
    """The env's own vectorised ``compute_reward(achieved (B,g), desired (B,g), info) -> (B,)``."""
    base = env.unwrapped
    if not hasattr(base, "compute_reward"):
        raise ValueError(f"{env.spec.id if env.spec else env} has no compute_reward for HER.")
    return base.compute_reward
