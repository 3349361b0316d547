"""Reproducibility, in the two kinds README states, each tested as what it is.

* Bit-identical on the same machine and software: a seeded training run, and an evaluation of a
  shipped checkpoint, done twice in this process, give identical numbers (no tolerance at all).
* Within a stated tolerance on any machine: tests/test_shipped_results.py compares each shipped
  checkpoint's evaluation with the eval.csv another CPU wrote, within the measured tolerance.

Under ``make portability`` these run once per numeric profile (MINISAC_TEST_THREADS=2 for the
two-thread one), so "the same machine" is each profile in turn.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import torch

from minisac.runio import read_csv
from minisac.sac import SACConfig
from minisac.train import TrainConfig, evaluate, train

RESULTS = Path(__file__).resolve().parent.parent / "results"
TIME_COLUMNS = {"time_s"}  # wall-clock seconds, the one column that may differ


@pytest.fixture(autouse=True)
def torch_threads():
    """The thread count a profile asks for (1 by default, like the notebooks)."""
    before = torch.get_num_threads()
    torch.set_num_threads(int(os.environ.get("MINISAC_TEST_THREADS", "1")))
    yield
    torch.set_num_threads(before)


def short_run(out: Path) -> dict[str, dict]:
    """A 600-step seeded Pendulum run with updates and two evaluations; its CSVs as tables."""
    config = TrainConfig(
        env_id="Pendulum-v1",
        steps=600,
        seed=3,
        eval_every=300,
        eval_episodes=2,
        checkpoint_every=600,
        out=str(out),
        progress_bar=False,
        torch_threads=torch.get_num_threads(),
        sac=SACConfig(hidden=(32, 32), learning_starts=200, batch_size=64),
    )
    train(config)
    return {name: read_csv(out / f"{name}.csv") for name in ("progress", "eval")}


def test_a_seeded_training_run_repeats_bit_for_bit(tmp_path):
    first, second = short_run(tmp_path / "a"), short_run(tmp_path / "b")
    for table in ("progress", "eval"):
        columns = set(first[table]) - TIME_COLUMNS
        assert columns == set(second[table]) - TIME_COLUMNS
        for column in sorted(columns):
            a, b = first[table][column], second[table][column]
            assert a.tobytes() == b.tobytes(), f"{table}.csv column {column!r} differs: {a} {b}"
    assert len(first["eval"]["step"]) == 2 and first["progress"]["updates"][-1] > 0


def test_evaluating_a_shipped_checkpoint_twice_gives_identical_returns():
    run = RESULTS / "humanoidstandup_sac_s0"
    if not (run / "checkpoint.pt").is_file():
        pytest.skip("the shipped HumanoidStandup run is not in this checkout")
    first = evaluate(run, episodes=1)
    second = evaluate(run, episodes=1)
    assert first["returns"] == second["returns"]  # exact: same machine, same software


def test_config_json_says_which_claim_applies(tmp_path):
    """A run records what decides bit-identity: CPU, instruction set, threads, library versions."""
    short_run(tmp_path / "run")
    machine = json.loads((tmp_path / "run" / "config.json").read_text())["machine"]
    for key in (
        "cpu_model",
        "cpu_isa",
        "torch_threads",
        "torch_version",
        "mkl_version",
        "mujoco_version",
    ):
        assert key in machine, f"config.json's machine record lacks {key!r}: {machine}"
