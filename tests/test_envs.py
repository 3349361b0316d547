"""make_env: refusals with helpful messages, goal flattening order, float32 observations."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from minisac.envs import make_env


class ImageObsEnv(gym.Env):
    observation_space = spaces.Box(0, 255, (8, 8, 3), np.uint8)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, render_mode=None):
        self.render_mode = render_mode


if "MinisacImageObs-v0" not in gym.registry:
    gym.register("MinisacImageObs-v0", entry_point=ImageObsEnv)


def test_unknown_id_suggests_close_names():
    with pytest.raises(ValueError, match="unknown environment id.*Pendulum-v1"):
        make_env("Pendulum-v2")
    with pytest.raises(ValueError, match="PointMaze_UMaze-v3"):
        make_env("PointMaze_Umaze-v3")


def test_discrete_actions_are_refused():
    with pytest.raises(ValueError, match="Discrete action space"):
        make_env("CartPole-v1")


def test_image_observations_are_refused():
    with pytest.raises(ValueError, match="flat vectors"):
        make_env("MinisacImageObs-v0")


def test_goal_observation_is_flattened_observation_achieved_desired():
    env = make_env("PointMaze_UMaze-v3", seed=0)
    raw, _ = env.unwrapped.reset(seed=3)
    flat, _ = env.reset(seed=3)
    assert flat.dtype == np.float32 and flat.shape == (8,)
    expected = np.concatenate([raw["observation"], raw["achieved_goal"], raw["desired_goal"]])
    np.testing.assert_allclose(flat, expected, rtol=1e-6)
    layout = env.goal_layout
    assert (layout.obs_size, layout.goal_size) == (4, 2)
    np.testing.assert_allclose(flat[layout.desired], raw["desired_goal"], rtol=1e-6)


def test_box_env_gets_float32_and_no_goal_layout():
    env = make_env("Pendulum-v1", seed=0)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.goal_layout is None
    assert env.observation_space.dtype == np.float32
