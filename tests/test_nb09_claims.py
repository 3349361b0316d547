"""Claims of notebook 09 (SAC in context) that are about minisac's code or the shipped results
rather than numbers the notebook computes itself (those are asserted in the notebook)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from minisac.analysis import (
    difference_interval,
    finished_runs,
    mean_of_evals,
    select_runs,
    separates,
)
from minisac.runio import read_csv
from minisac.sac import SACConfig
from minisac.train import TrainConfig, train

ROOT = Path(__file__).resolve().parent.parent


def test_minisac_makes_no_update_during_the_warm_up(tmp_path):
    """Section 4: the first update comes at step learning_starts, none before (the maze document
    updates during its warm-up). Pendulum's episodes are 200 steps: with learning_starts = 300
    the first episode has no update and the second has one per step from 300 to 400."""
    config = TrainConfig(
        env_id="Pendulum-v1",
        steps=400,
        out=str(tmp_path / "run"),
        eval_every=0,
        eval_episodes=1,
        progress_bar=False,
        sac=SACConfig(hidden=(8, 8), batch_size=32, learning_starts=300),
    )
    train(config, command=["test"])
    progress = read_csv(tmp_path / "run" / "progress.csv")
    assert progress["step"].tolist() == [200, 400]
    assert progress["updates"].tolist() == [0, 400 - 300 + 1]


def test_no_comparison_runs_are_shipped():
    """Section 2 says the SAC-against-TD3/DDPG/PPO runs are not shipped and draws no conclusion:
    if runs appear under results/baselines, that section must be rewritten to read them."""
    assert not (ROOT / "results" / "baselines").exists()


def _evaluation(sweep: str, name: str) -> dict[str, dict]:
    with (ROOT / "results" / "sweeps" / sweep / f"evaluate_{name}.csv").open() as f:
        return {row["run"]: row for row in csv.DictReader(f)}


def test_section_4_1_the_moving_goal_trained_worse_on_both_tasks():
    """Section 4.1, from the shipped files: trained on the moving goal (5 seeds), the agents'
    success on the fixed task at 15k-20k and their goals per 1000 steps on the moving task are
    both below the fixed-goal agents' (difference intervals exclude 0); the seeds overlap; the
    moving-goal buffers received fewer than 50 rewarded transitions, the fixed-goal ones more
    than 1000; and the two sweeps differ in env_kwargs alone."""
    sweeps = ROOT / "results" / "sweeps"
    fixed = select_runs(finished_runs(sweeps / "pointmaze_tau"), tau=0.005)
    moving = finished_runs(sweeps / "pointmaze_moving_target")
    assert len(fixed) == len(moving) == 5
    late = (15000, 17500, 20000)
    success = [
        mean_of_evals(sweeps / "pointmaze_tau", fixed, "success_rate", late),
        mean_of_evals(sweeps / "pointmaze_moving_target", moving, "success_rate", late),
    ]
    goals = [
        np.array([float(_evaluation(s, "moving")[n]["mean_return"]) for n in names])
        for s, names in (("pointmaze_tau", fixed), ("pointmaze_moving_target", moving))
    ]
    for a, b in (success, goals):
        diff = difference_interval(a, b)
        assert separates(diff) and diff[0] > 0 and b.max() > a.min()
    rewarded = [
        [read_csv(sweeps / s / n / "progress.csv")["episode_return"].sum() for n in names]
        for s, names in (("pointmaze_tau", fixed), ("pointmaze_moving_target", moving))
    ]
    assert min(rewarded[0]) > 1000 and max(rewarded[1]) < 50
    configs = [
        json.loads((sweeps / s / names[0] / "config.json").read_text())
        for s, names in (("pointmaze_tau", fixed), ("pointmaze_moving_target", moving))
    ]
    assert configs[1]["env_kwargs"] == {"continuing_task": True, "reset_target": True}
    assert configs[0]["env_kwargs"] == {}
    for key in ("env_id", "steps", "eval_every", "eval_episodes", "sac"):
        assert configs[0][key] == configs[1][key], key
