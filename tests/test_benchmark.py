"""bench/benchmark.py: its FLOP count is torch's own, and its minisac timing runs the trainer.

Stable-Baselines3 is a benchmark-only extra, so nothing here needs it.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from minisac.sac import SAC, SACConfig

BENCH = Path(__file__).resolve().parents[1] / "bench" / "benchmark.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("benchmark", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(
    "obs_dim, act_dim",
    [(3, 1), (8, 2), (348, 17)],  # Pendulum, PointMaze (flattened), HumanoidStandup
    ids=["pendulum", "pointmaze", "humanoidstandup"],
)
def test_update_flops_equal_torch_flop_counter(bench, obs_dim, act_dim):
    """The 'fraction of the matmul ceiling' rests on update_flops: it must count what runs."""
    torch.manual_seed(0)
    agent = SAC(obs_dim, act_dim, SACConfig())
    batch = bench.random_batch(obs_dim, act_dim, np.random.default_rng(0))
    with FlopCounterMode(display=False) as counter:
        agent.update(batch, return_floats=False)
    assert counter.get_total_flops() == bench.update_flops(obs_dim, act_dim)


def test_matmul_ceiling_is_a_rate(bench):
    gflops = bench.matmul_ceiling_gflops(sizes=(64, 128), seconds=0.05)
    assert 0.1 < gflops < 1e5


def test_minisac_timing_runs_the_trainer(bench):
    steps_per_s = bench.minisac_steps_per_s("Pendulum-v1", warmup=256, steps=20)
    assert steps_per_s > 0


def test_spread_names_lowest_and_highest(bench):
    assert bench.spread([1.5, 1.25, 2.0]) == "(1.25–2.00)"
    assert bench.spread([]) == ""
