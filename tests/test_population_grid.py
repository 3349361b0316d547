"""bench/population_grid.py and bench/sb3_train.py's sweep mode: the grid benchmark's parts.

Nothing here needs Stable-Baselines3 (a benchmark-only extra) or trains: the SB3 settings are
read from minisac configs, the process-group kill is checked on a process tree of ``sleep``s,
and the summary on made-up timings.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from minisac.sac import SACConfig
from minisac.sweep import build_config, load_spec
from minisac.train import TrainConfig

BENCH = Path(__file__).resolve().parents[1] / "bench"


def load(name: str):
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def grid():
    return load("population_grid")


@pytest.fixture(scope="module")
def sb3_train():
    return load("sb3_train")


def test_sb3_settings_are_the_minisac_configs(sb3_train):
    settings = {"hidden": [64, 64], "learning_starts": 1000, "lr": 1e-3, "alpha": 0.05}
    config = build_config(
        "Pendulum-v1", 8000, 3, Path("out"), settings | {"tau": 0.02, "gamma": 0.9}
    )
    settings = sb3_train.sb3_sac_settings(config)
    assert settings["policy_kwargs"] == {"net_arch": [64, 64]}
    assert (settings["learning_rate"], settings["ent_coef"]) == (1e-3, 0.05)
    assert (settings["tau"], settings["gamma"], settings["learning_starts"]) == (0.02, 0.9, 1000)
    assert (settings["batch_size"], settings["buffer_size"]) == (256, 1_000_000)
    assert settings["target_entropy"] == "auto" and settings["gradient_steps"] == 1
    auto = TrainConfig("Pendulum-v1", 10, sac=SACConfig(initial_alpha=0.1, target_entropy=-2.0))
    assert sb3_train.sb3_sac_settings(auto)["ent_coef"] == "auto_0.1"
    assert sb3_train.sb3_sac_settings(auto)["target_entropy"] == -2.0


@pytest.mark.parametrize(
    "sac", [SACConfig(actor_lr=1e-3), SACConfig(n_critics=1), SACConfig(precision="bfloat16")]
)
def test_settings_sb3_cannot_take_are_refused(sb3_train, sac):
    with pytest.raises(SystemExit, match="SB3"):
        sb3_train.sb3_sac_settings(TrainConfig("Pendulum-v1", 10, sac=sac))


@pytest.mark.parametrize("name", ["pendulum", "umaze"])
def test_each_grid_is_a_valid_five_seed_spec(grid, tmp_path, name):
    spec = tmp_path / "spec.toml"
    spec.write_text(grid.GRIDS[name].format(steps=1100, out=tmp_path / "out", threads=2))
    sweep = load_spec(spec)
    assert sweep.seeds == [0, 1, 2, 3, 4] and sweep.steps == 1100
    assert {plan.config.torch_threads for plan in sweep.runs} == {2}
    assert len(sweep.runs) == {"pendulum": 15, "umaze": 10}[name]
    assert grid.last_returns(spec) is None  # nothing ran yet
    for k, plan in enumerate(sweep.runs):  # every run's eval.csv reaching the steps, but one
        plan.run_dir.mkdir(parents=True)
        last = 1000 if k == 0 else 1100
        (plan.run_dir / "eval.csv").write_text(f"step,mean_return\n1000,-9.0\n{last},{-k}.5\n")
    assert grid.last_returns(spec) is None
    (sweep.runs[0].run_dir / "eval.csv").write_text("step,mean_return\n1100,-0.5\n")
    returns = grid.last_returns(spec)
    assert list(returns) == [plan.name for plan in sweep.runs]
    assert returns[sweep.runs[2].name] == -2.5


def test_the_arrangements_run_the_sweep_and_sb3_commands(grid):
    spec = Path("s.toml")
    on, off, sb3, serial = (grid.arrangement_command(a, spec, 2, "py") for a in grid.ARRANGEMENTS)
    assert on[-4:] == ["--workers", "2", "--population", "on"] and "sweep" in on
    assert off[-1] == "off"
    assert sb3[0] == "py" and sb3[1].endswith("sb3_train.py") and sb3[-2:] == ["--workers", "2"]
    assert serial[:-1] == sb3[:-1] and serial[-1] == "1"  # one run at a time ...
    threads = {a: grid.shape(a, 2)[1] for a in grid.ARRANGEMENTS}
    assert threads == {"population": 1, "singles": 1, "sb3": 1, "sb3_one_process": 2}  # ... on 2


def test_killing_the_group_kills_the_grandchildren(grid, tmp_path):
    """A child in its own session starts a grandchild; the group kill must reach both."""
    pid_file = tmp_path / "grandchild.pid"
    tree = (
        "import subprocess, sys, time; "
        "p = subprocess.Popen(['sleep', '600']); "
        f"open({str(pid_file)!r}, 'w').write(str(p.pid)); time.sleep(600)"
    )
    child = subprocess.Popen([sys.executable, "-c", tree], start_new_session=True)
    ready = subprocess.run(  # wait for the event (the pid file), not for a time
        ["sh", "-c", f"while [ ! -s {pid_file} ]; do sleep 0.05; done"], timeout=60
    )
    assert ready.returncode == 0
    grandchild = int(pid_file.read_text())
    grid.kill_process_group(child)
    assert child.returncode == -9
    gone = subprocess.run(  # SIGKILL is delivered asynchronously: wait for the death
        [
            "sh",
            "-c",
            f"while kill -0 {grandchild} 2>/dev/null && ! grep -q '^[^)]*) Z' /proc/{grandchild}/stat; do sleep 0.05; done",
        ],  # fmt: skip
        timeout=60,
    )
    assert gone.returncode == 0 and not alive(grandchild)


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie left for an init that does not reap counts as gone)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def test_a_command_past_its_timeout_is_reported_and_killed(grid):
    outcome = grid.run_killing_group_on_timeout(["sleep", "600"], 0.2, dict(os.environ))
    assert outcome == "timed out"
    assert grid.run_killing_group_on_timeout(["false"], 60, dict(os.environ)) == "failed"
    assert grid.run_killing_group_on_timeout(["true"], 60, dict(os.environ)) == "ok"


def test_summary_takes_medians_of_successful_timings_and_their_ratios(grid):
    def timing(arrangement, seconds, outcome="ok"):
        return {"arrangement": arrangement, "seconds": seconds, "outcome": outcome}

    timings = [timing("population", s) for s in (10, 12, 11)]
    timings += [timing("singles", s) for s in (20, 24, 22)]
    timings += [timing("sb3", 33), timing("sb3", 99, "timed out"), timing("sb3", 30)]
    summary = grid.summarise(timings)
    assert summary["population"]["median_s"] == 11 and summary["sb3"]["n_ok"] == 2
    assert (summary["sb3"]["min_s"], summary["sb3"]["max_s"]) == (30, 33)
    ratios = summary["ratios_of_medians"]
    assert ratios["singles_over_population"] == 2.0
    assert ratios["sb3_over_population"] == 31.5 / 11
    assert ratios["sb3_over_singles"] == 31.5 / 22
    assert "sb3_best_over_population" not in ratios  # SB3 timed one way only
    timings += [timing("sb3_one_process", s) for s in (40, 44, 42)]
    ratios = grid.summarise(timings)["ratios_of_medians"]
    assert ratios["sb3_one_process_over_sb3"] == 42 / 31.5
    assert ratios["sb3_best_over_population"] == 31.5 / 11  # the lower of the two SB3 medians
    timings = [t for t in timings if t["arrangement"] != "sb3"]
    assert grid.summarise(timings)["ratios_of_medians"]["sb3_best_over_population"] == 42 / 11


def test_the_docs_table_is_the_recorded_grid_benchmark(grid):
    """docs/benchmarks.md's grid table is bench/results_population_grid.json's, as recorded."""
    record = json.loads((BENCH / "results_population_grid.json").read_text())
    docs = (BENCH.parent / "docs" / "benchmarks.md").read_text()
    for line in grid.markdown_table(record).splitlines():
        assert line in docs, f"docs/benchmarks.md lacks the recorded row {line!r}"
    assert record["commit"][:7] in docs and not record["uncommitted_changes"]
    for result in record["grids"].values():
        assert all(t["outcome"] == "ok" for t in result["timings"])
        assert {t["repeat"] for t in result["timings"]} == set(range(record["settings"]["repeats"]))
    pendulum = {(t["repeat"], t["arrangement"]): t["seconds"] for t in record["grids"]["pendulum"]["timings"]}  # fmt: skip
    for repeat in (0, 1):  # the prose's paired ratios of the two quiet repeats
        for slow in ("sb3", "singles"):
            assert f"{pendulum[repeat, slow] / pendulum[repeat, 'population']:.2f}×" in docs
    singles = [f"{pendulum[r, 'singles']:.0f}" for r in (2, 1, 0)]  # the loaded repeat, then two
    assert f"({singles[0]} s against {singles[1]} and {singles[2]} s" in docs


def test_the_docs_table_of_both_sb3_arrangements_is_its_record_and_the_goal_is_not_reached(grid):
    """docs/benchmarks.md's second grid table is bench/results_population_grid_sb3_arrangements
    .json's; the prose's findings hold in it: SB3's best arrangement is two processes of one
    thread (the faster of the two in every repeat), and the issue's goal (SB3's best / populations
    >= 3, singles / populations >= 2) is not reached."""
    record = json.loads((BENCH / "results_population_grid_sb3_arrangements.json").read_text())
    docs = (BENCH.parent / "docs" / "benchmarks.md").read_text()
    for line in grid.markdown_table(record).splitlines():
        assert line in docs, f"docs/benchmarks.md lacks the recorded row {line!r}"
    assert record["commit"][:7] in docs and not record["uncommitted_changes"]
    assert record["settings"]["arrangements"] == list(grid.ARRANGEMENTS)
    assert record["settings"]["repeats"] == 3 and list(record["grids"]) == ["pendulum"]
    timings = record["grids"]["pendulum"]["timings"]
    assert len(timings) == 12 and all(t["outcome"] == "ok" for t in timings)
    seconds = {(t["repeat"], t["arrangement"]): t["seconds"] for t in timings}
    for repeat in range(3):
        assert seconds[repeat, "sb3"] < seconds[repeat, "sb3_one_process"]
        assert seconds[repeat, "population"] < seconds[repeat, "singles"] < seconds[repeat, "sb3"]
    ratios = record["grids"]["pendulum"]["summary"]["ratios_of_medians"]
    assert ratios["sb3_best_over_population"] == ratios["sb3_over_population"] < 3
    assert ratios["singles_over_population"] < 2
    assert f"({ratios['sb3_one_process_over_sb3']:.2f}× the median)" in docs
    within = {  # the ratios within each repeat, as the prose gives them
        slow: [f"{seconds[r, slow] / seconds[r, 'population']:.2f}×" for r in range(3)]
        for slow in ("sb3", "singles")
    }
    assert "({}, {} and {} within repeats 0, 1 and 2)".format(*within["sb3"]) in docs
    assert "({}, {}, {})".format(*within["singles"]) in docs
    earlier = json.loads((BENCH / "results_population_grid.json").read_text())
    then = earlier["grids"]["pendulum"]["summary"]
    now = record["grids"]["pendulum"]["summary"]
    slower = [now[a]["median_s"] / then[a]["median_s"] for a in ("population", "singles", "sb3")]
    assert f"by a similar factor of {min(slower):.2f}–{max(slower):.2f}" in docs
    for arrangement in ("population", "singles", "sb3"):
        assert f"{now[arrangement]['median_s']:.0f} s against {then[arrangement]['median_s']:.0f} s" in docs  # fmt: skip
