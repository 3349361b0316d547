"""Stable-Baselines3 SAC at its defaults, as one process: the counterpart of ``minisac train``.

``python bench/sb3_train.py --env Pendulum-v1 --steps 4000 --learning-starts 1000`` builds the
env, trains SB3's SAC with its default hyper-parameters (256 × 2 networks, batch 256, lr 3e-4,
buffer 1e6, τ 0.005, γ 0.99, one gradient step per environment step, automatic α) except
``learning_starts``, then evaluates one deterministic episode on a fresh env, as
``minisac train --eval-episodes 1`` does at its end. Goal environments (Dict observations) use
``MultiInputPolicy`` with ``HerReplayBuffer`` ('future', 4 goals per transition: SB3's HER
defaults, and minisac's). The thread count is torch's default unless ``--threads`` is given:
SB3 itself never calls ``torch.set_num_threads``. bench/defaults.py times this whole process.
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", required=True)
    parser.add_argument("--steps", type=int, required=True, help="environment steps in all")
    parser.add_argument("--learning-starts", type=int, default=100, help="SB3's default: 100")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None, help="default: torch's default")
    args = parser.parse_args(argv)

    import gymnasium as gym
    import torch
    from gymnasium import spaces
    from stable_baselines3 import SAC, HerReplayBuffer
    from stable_baselines3.common.evaluation import evaluate_policy

    from minisac.envs import register_robotics

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    register_robotics()
    env = gym.make(args.env)
    common = dict(learning_starts=args.learning_starts, seed=args.seed, device="cpu", verbose=0)
    if isinstance(env.observation_space, spaces.Dict):
        model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, **common)
    else:
        model = SAC("MlpPolicy", env, **common)
    model.learn(total_timesteps=args.steps)
    mean, _ = evaluate_policy(model, gym.make(args.env), n_eval_episodes=1, deterministic=True)
    record = {"env": args.env, "steps": args.steps, "threads": torch.get_num_threads()}
    print(json.dumps(record | {"eval_return": float(mean)}))


if __name__ == "__main__":
    main()
