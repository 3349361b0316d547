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


# ----------------------------------------------------------------------------------------------
# bench/defaults.py: whole processes at each library's defaults, and the step breakdown
# ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def defaults():
    spec = importlib.util.spec_from_file_location("defaults", BENCH.parent / "defaults.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_defaults_command_is_minisac_train_at_its_defaults(defaults):
    """No --threads: the run gets minisac.machine.default_threads(), as a user's would."""
    import argparse

    from minisac.__main__ import add_train_arguments, config_from_args
    from minisac.machine import default_threads

    command = defaults.minisac_command("HumanoidStandup-v5", 4000, 1000, 3, "/tmp/x")
    assert command[1:4] == ["-m", "minisac", "train"]
    assert "--threads" not in command and "--her" not in command
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    config = config_from_args(parser.parse_args(command[4:]))
    assert config.torch_threads == default_threads()
    assert (config.steps, config.sac.learning_starts, config.seed) == (4000, 1000, 3)
    assert config.eval_episodes == 1  # the least evaluation the command line allows

    goal = defaults.minisac_command("PointMaze_UMaze-v3", 4000, 1000, 0, "/tmp/x", threads=2)
    assert "--her" in goal and goal[-2:] == ["--threads", "2"]


def test_sb3_command_leaves_threads_to_torch_unless_asked(defaults):
    command = defaults.sb3_command("Pendulum-v1", 4000, 1000, 1)
    assert command[1].endswith("sb3_train.py") and "--threads" not in command
    assert command[-6:] == ["--steps", "4000", "--learning-starts", "1000", "--seed", "1"]
    assert defaults.sb3_command("Pendulum-v1", 4000, 1000, 1, threads=1)[-2:] == ["--threads", "1"]


def test_children_choose_their_own_threads_but_keep_the_profile(defaults, monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.setenv("MKL_CBWR", "AVX2")
    env = defaults.child_environment()
    assert "OMP_NUM_THREADS" not in env and env["MKL_CBWR"] == "AVX2"


def test_a_thread_count_equal_to_both_defaults_reuses_the_defaults_runs(defaults):
    rows = defaults.settings([1, 2], {"minisac": 2, "sb3": 2})
    assert [r["setting"] for r in rows] == ["defaults", "1 thread", "2 threads"]
    assert [r.get("same_as") for r in rows] == [None, None, "defaults"]
    assert not any("same_as" in r for r in defaults.settings([1, 2], {"minisac": 1, "sb3": 2}))
    assert not any("same_as" in r for r in defaults.settings([2], {"minisac": 2, "sb3": 2}, False))
    only = defaults.settings([1, 2], {"minisac": 2, "sb3": 2}, with_defaults=False)
    assert [(r["setting"], "same_as" in r) for r in only] == [
        ("1 thread", False),
        ("2 threads", False),
    ]


def test_time_process_times_a_child(defaults):
    import sys

    timed = defaults.time_process([sys.executable, "-c", "pass"], defaults.child_environment())
    assert timed["wall_s"] > 0 and timed["cpu_s"] >= 0
    with pytest.raises(RuntimeError, match="failed"):
        defaults.time_process([sys.executable, "-c", "raise SystemExit(3)"], {})


def test_breakdown_of_a_tiny_run_adds_up(defaults):
    import minisac.train as mt
    from minisac.buffer import ReplayBuffer

    originals = (mt.SAC.update, mt.SAC.act, ReplayBuffer.sample, ReplayBuffer.add, mt.make_env)
    result = defaults.breakdown("Pendulum-v1", warmup=256, steps=6, threads=1)
    assert (mt.SAC.update, mt.SAC.act, ReplayBuffer.sample, ReplayBuffer.add, mt.make_env) == (
        originals
    )
    assert result["steps_timed"] == 6  # the first update falls on the last warm-up step
    assert set(result["ms"]) == {*defaults.PARTS, "other"}
    assert all(result["ms"][p] > 0 for p in defaults.PARTS)
    assert sum(result["ms"].values()) == pytest.approx(result["step_ms"])
    assert sum(result["share"].values()) == pytest.approx(1.0)
    summary = defaults.breakdown_summary([result, {**result, "threads": 2}])
    assert [s["threads"] for s in summary] == [1, 2]
    assert "| minisac | 1 | " in defaults.breakdown_table(summary)
    assert "| minisac | 2 | " in defaults.breakdown_table(summary, "cpu")


def test_table_names_the_default_thread_counts(defaults):
    row = {"env": "Pendulum-v1", "setting": "defaults", "minisac_threads": None}
    row |= {"sb3_threads": None, "minisac_steps_per_s": 150.0, "sb3_steps_per_s": 100.0}
    row |= {"ratio": 1.5, "paired_ratios": [1.4, 1.6], "cpu_ratio": 1.2, "paired_cpu_ratios": []}
    text = defaults.table([row], {"minisac": 2, "sb3": 4})
    assert "| Pendulum-v1 | defaults | 2 (default) | 4 (default) | 150.0 | 100.0 |" in text
    assert "1.50× (1.40–1.60) | 1.20×  |" in text


def test_readme_table_has_one_row_per_env(defaults):
    def row(env, setting, ratio, same=False):
        r = {"env": env, "setting": setting, "minisac_steps_per_s": 10.0 * ratio}
        r |= {"sb3_steps_per_s": 10.0, "ratio": ratio, "paired_ratios": [ratio, ratio + 0.1]}
        return r | ({"same_as": "defaults"} if same else {})

    record = {"default_threads": {"minisac": 2, "sb3": 2}, "rows": []}
    for env in ("Pendulum-v1", "PointMaze_UMaze-v3"):
        record["rows"] += [row(env, "defaults", 1.5), row(env, "1 thread", 1.2)]
        record["rows"].append(row(env, "2 threads", 1.5, same=True))
    text = defaults.readme_table(record).splitlines()
    assert len(text) == 4 and "defaults (minisac 2, SB3 2 threads): minisac" in text[0]
    assert text[3].startswith("| PointMaze_UMaze-v3 (HER) | 15.0 | 10.0 | 1.50× (1.50–1.60) |")
    assert text[3].endswith("| 1.50× (1.50–1.60) (the defaults runs) |")


def test_report_prints_the_saved_tables(defaults, tmp_path, capsys):
    import json

    path = tmp_path / "r.json"
    record = {"command": "python bench/defaults.py", "date_utc": "2026-12-16 22:30"}
    record |= {"load_average_at_start": [1.5, 1.0, 1.0], "rows": []}
    path.write_text(json.dumps(record))
    assert defaults.main(["--report", str(path)]) == {}
    assert "load 1.5" in capsys.readouterr().out


def test_the_defaults_table_quotes_the_shipped_benchmark():
    """Every cell of docs/benchmarks.md's "At the defaults a user gets" table is the shipped
    JSON's number:
    minisac / SB3 steps per second and their ratio, at the defaults and at one thread, under
    both profiles (bench/results_defaults_{default,avx2}.json)."""
    import json
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    page = (root / "docs" / "benchmarks.md").read_text()
    table = page[page.index("## At the defaults a user gets") :]
    table = table[table.index("| Pendulum-v1") : table.index("\n\n", table.index("| Pendulum-v1"))]
    results = {
        p: json.loads((root / "bench" / f"results_defaults_{p}.json").read_text())["rows"]
        for p in ("default", "avx2")
    }
    for line in table.splitlines():
        env = line.split("|")[1].strip().removesuffix(" (HER)")
        cells = re.findall(r"([\d.]+) (?:against|/) ([\d.]+): \**([\d.]+)×", line)
        assert len(cells) == 4, line
        settings = [("default", "defaults"), ("default", "1 thread")]
        settings += [("avx2", "defaults"), ("avx2", "1 thread")]
        for (profile, setting), cell in zip(settings, cells, strict=True):
            (row,) = [r for r in results[profile] if (r["env"], r["setting"]) == (env, setting)]
            expected = (row["minisac_steps_per_s"], row["sb3_steps_per_s"], row["ratio"])
            assert [f"{x:.1f}" for x in expected[:2]] + [f"{expected[2]:.2f}"] == list(cell)
