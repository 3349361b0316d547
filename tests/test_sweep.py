"""Sweeps: spec validation, run names, local and Ray backends, reruns, failures, sweep.csv."""

import csv
import dataclasses
import json
import signal
import sys

import numpy as np
import pytest
import torch

import minisac.sweep
from minisac.__main__ import main
from minisac.sac import SACConfig
from minisac.sweep import (
    SETTINGS,
    LocalBackend,
    SweepError,
    describe_plan,
    load_spec,
    load_sweep,
    run_name,
    run_sweep,
)
from minisac.train import TrainConfig, read_csv

torch.set_num_threads(1)

STEPS = 300
TINY = {
    "learning_starts": 100,
    "eval_every": 150,
    "eval_episodes": 1,
    "checkpoint_every": 100,
    "hidden": [16, 16],
    "batch_size": 16,
    "buffer_size": 1000,
}


def toml_value(value) -> str:
    return json.dumps(value)  # strings, numbers, booleans and lists read the same in TOML


def spec_text(spec: dict) -> str:
    lines = [f"{k} = {toml_value(v)}" for k, v in spec.items() if not isinstance(v, dict)]
    for table in ("base", "grid"):
        if table in spec:
            lines.append(f"[{table}]")
            lines += [f"{k} = {toml_value(v)}" for k, v in spec[table].items()]
    return "\n".join(lines) + "\n"


def tiny_spec(out, grid, seeds=(0,), **changes) -> dict:
    spec = {
        "name": "tiny",
        "env": "Pendulum-v1",
        "steps": STEPS,
        "seeds": list(seeds),
        "out": str(out),
        "base": dict(TINY),
        "grid": grid,
    }
    spec.update(changes)
    return spec


def write_spec(path, spec: dict):
    path.write_text(spec_text(spec))
    return path


def eval_steps(run_dir) -> list[int]:
    return [int(s) for s in read_csv(run_dir / "eval.csv")["step"]]


# ----------------------------------------------------------------------------------------------
# Validation
# ----------------------------------------------------------------------------------------------
def with_base(**settings) -> dict:
    return {"base": {**TINY, **settings}}


BAD_SPECS = [
    (with_base(learnig_starts=5), ["unknown setting 'learnig_starts'", "'learning_starts'"]),
    ({"seed": [0]}, ["unknown top-level key 'seed'", "Did you mean 'seeds'?"]),
    ({"learning_starts": 5}, ["unknown top-level key", "Settings go in [base]"]),
    ({"grid": {"alpha": []}}, ["[grid] alpha is empty"]),
    ({"grid": {"alpha": 0.2}}, ["[grid] alpha must be a list", "belongs in [base]"]),
    ({"grid": {"alpha": ["auto", "lots"]}}, ["[grid] alpha[1] must be 'auto' or a number"]),
    ({"grid": {"hidden": [64, 64]}}, ["[grid] hidden[0] must be a list of layer widths"]),
    ({"grid": {"seed": [0, 1]}}, ["give the seeds at the top level"]),
    (with_base(eval_episodes="ten"), ["[base] eval_episodes must be an integer, got 'ten'"]),
    (with_base(her=1), ["[base] her must be true or false"]),
    ({"steps": True}, ["steps must be a positive integer"]),
    ({"seeds": []}, ["seeds must be a non-empty list"]),
    ({"env": 3}, ["env must name a Gymnasium environment"]),
    ({"env": "Pendulum-v2"}, ["Did you mean: Pendulum-v1"]),
    ({"grid": {"alpha": [1, 1.0]}}, ["duplicate run name 'alpha=1.0__seed=0'"]),
    ({"seeds": [0, 0]}, ["duplicate run name 'alpha=auto__seed=0'"]),
    (
        {"base": TINY, "grid": {"alpha": ["auto"], "learning_starts": [10]}},
        ["learning_starts is in both [base] and [grid]"],
    ),
    (with_base(lr=1e-3, actor_lr=1e-4), ["'lr' sets actor_lr, critic_lr, alpha_lr", "keep one"]),
    ({"grid": {"tau": [0.5, 0.0]}}, ["run tau=0.0__seed=0: tau must satisfy 0 < tau <= 1"]),
]


@pytest.mark.parametrize("changes, messages", BAD_SPECS)
def test_bad_specs_get_a_message_that_says_what_to_change(tmp_path, changes, messages):
    spec = tiny_spec(tmp_path / "out", {"alpha": ["auto"]})
    spec.update(changes)
    path = write_spec(tmp_path / "bad.toml", spec)
    with pytest.raises(SweepError) as info:
        load_spec(path)
    for message in messages:
        assert message in str(info.value)


def test_every_problem_is_listed_at_once(tmp_path):
    spec = tiny_spec(tmp_path / "out", {"alpha": []}, seeds=[-1])
    spec["base"]["gama"] = 0.9
    with pytest.raises(SweepError, match="3 problem") as info:
        load_spec(write_spec(tmp_path / "bad.toml", spec))
    assert "'gamma'" in str(info.value) and "seeds" in str(info.value)


def test_toml_pitfalls_and_file_errors(tmp_path):
    late_key = tmp_path / "late.toml"  # `steps` after [grid] belongs to the grid table
    late_key.write_text('env = "Pendulum-v1"\n[grid]\nalpha = ["auto"]\nsteps = 100\n')
    with pytest.raises(SweepError, match="must come before the first"):
        load_spec(late_key)
    broken = tmp_path / "broken.toml"
    broken.write_text("steps = = 3\n")
    with pytest.raises(SweepError, match="not valid TOML"):
        load_spec(broken)
    with pytest.raises(SweepError, match=r"\.toml or \.json"):
        load_spec(write_spec(tmp_path / "spec.yaml", tiny_spec(tmp_path, {})))
    with pytest.raises(SweepError, match="no such spec file"):
        load_spec(tmp_path / "missing.toml")


def test_a_json_spec_reads_like_the_toml_one(tmp_path):
    spec = tiny_spec(tmp_path / "out", {"alpha": ["auto", 0.1]})
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    from_json = load_spec(path)
    from_toml = load_spec(write_spec(tmp_path / "spec.toml", spec))
    assert [r.config for r in from_json.runs] == [r.config for r in from_toml.runs]


def test_settings_cover_every_config_field():
    settable = {f.name for f in dataclasses.fields(TrainConfig)} - {
        "env_id",
        "steps",
        "seed",
        "out",
        "sac",
        "progress_bar",
    }
    assert settable | {f.name for f in dataclasses.fields(SACConfig)} <= set(SETTINGS)


# ----------------------------------------------------------------------------------------------
# Run names and configs
# ----------------------------------------------------------------------------------------------
def test_run_names_are_readable_and_deterministic(tmp_path):
    assert run_name({"alpha": 0.05, "hidden": (64, 64)}, 1) == "alpha=0.05__hidden=64-64__seed=1"
    assert run_name({"env_kwargs": {"a": "x/y"}}, 0) == "env_kwargs=a-x_y__seed=0"
    assert run_name({}, 3) == "seed=3"
    spec = tiny_spec(tmp_path / "out", {"alpha": ["auto", 0.05], "tau": [1, 0.005]}, seeds=[0, 1])
    sweep = load_spec(write_spec(tmp_path / "s.toml", spec))
    names = [run.name for run in sweep.runs]
    assert names[:3] == ["alpha=auto__tau=1.0__seed=0", "alpha=auto__tau=1.0__seed=1"] + [
        "alpha=auto__tau=0.005__seed=0"
    ]
    assert names[-1] == "alpha=0.05__tau=0.005__seed=1" and len(names) == 8
    assert names == [run.name for run in load_spec(tmp_path / "s.toml").runs]
    last = sweep.runs[-1].config
    assert (last.seed, last.sac.alpha, last.sac.tau, last.sac.hidden) == (1, 0.05, 0.005, (16, 16))
    assert last.out == str((tmp_path / "out" / names[-1]).absolute())
    assert last.torch_threads == 1 and last.progress_bar is False


def test_command_line_names_set_their_fields(tmp_path):
    spec = tiny_spec(tmp_path / "out", {"single_critic": [True, False]})
    spec["base"].update(lr=1e-3, threads=2)
    runs = load_spec(write_spec(tmp_path / "s.toml", spec)).runs
    sac = runs[0].config.sac
    assert (sac.actor_lr, sac.critic_lr, sac.alpha_lr) == (1e-3, 1e-3, 1e-3)
    assert [r.config.sac.n_critics for r in runs] == [1, 2]
    assert runs[0].config.torch_threads == 2


def test_dry_run_lists_the_runs_and_writes_nothing(tmp_path, capsys):
    spec = tiny_spec(tmp_path / "out", {"alpha": ["auto", 0.2]}, seeds=[0, 1])
    assert main(["sweep", str(write_spec(tmp_path / "s.toml", spec)), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "4 runs (2 settings x 2 seeds)" in out
    assert "new      alpha=0.2__seed=1" in out
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------------------------
# A real local sweep: 2 runs in 2 worker processes (shared by the tests below)
# ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    spec = tiny_spec(root / "out", {"alpha": ["auto", 0.1]})
    path = write_spec(root / "alpha.toml", spec)
    outcomes = run_sweep(path, workers=2, command=["python", "-m", "minisac", "sweep", "x"])
    return path, load_spec(path), outcomes


def test_local_sweep_writes_sweep_csv_with_one_row_per_run_and_eval(finished_sweep):
    path, sweep, outcomes = finished_sweep
    assert [(o.name, o.status) for o in outcomes] == [
        ("alpha=auto__seed=0", "finished"),
        ("alpha=0.1__seed=0", "finished"),
    ]
    with (sweep.out / "sweep.csv").open() as f:
        reader = csv.DictReader(f)
        table = list(reader)
    assert reader.fieldnames == [
        "run",
        "alpha",
        "seed",
        "step",
        "mean_return",
        "std_return",
        "success_rate",
    ]
    assert [(r["run"], r["alpha"], r["step"]) for r in table] == [
        ("alpha=auto__seed=0", "auto", "150"),
        ("alpha=auto__seed=0", "auto", "300"),
        ("alpha=0.1__seed=0", "0.1", "150"),
        ("alpha=0.1__seed=0", "0.1", "300"),
    ]
    for run in sweep.runs:
        evals = read_csv(run.run_dir / "eval.csv")
        mine = [float(r["mean_return"]) for r in table if r["run"] == run.name]
        assert mine == list(evals["mean_return"])
        config = json.loads((run.run_dir / "config.json").read_text())
        assert config["sac"]["alpha"] == run.config.sac.alpha and config["steps"] == STEPS
    # Different α, same seed: the two runs really differ.
    assert table[1]["mean_return"] != table[3]["mean_return"]
    assert (sweep.out / "spec.toml").read_text() == path.read_text()
    assert "python -m minisac sweep x" in (sweep.out / "COMMAND.txt").read_text()


def test_load_sweep_returns_typed_rows(finished_sweep):
    _, sweep, _ = finished_sweep
    rows = load_sweep(sweep.out)
    assert len(rows) == 4
    assert [r["alpha"] for r in rows] == ["auto", "auto", 0.1, 0.1]
    assert rows[0]["step"] == 150 and isinstance(rows[0]["step"], int)
    assert isinstance(rows[0]["mean_return"], float) and rows[0]["seed"] == 0
    with pytest.raises(SweepError, match="does not exist"):
        load_sweep(sweep.out / "nothing")


class NoPool:
    def __init__(self, *args, **kwargs):
        raise AssertionError("a worker pool was started although nothing had to run")


def test_rerun_skips_finished_runs(finished_sweep, capsys, monkeypatch):
    path, sweep, _ = finished_sweep
    before = {r.name: (r.run_dir / "eval.csv").stat().st_mtime_ns for r in sweep.runs}
    csv_before = (sweep.out / "sweep.csv").read_text()
    monkeypatch.setattr(minisac.sweep, "ProcessPoolExecutor", NoPool)
    assert main(["sweep", str(path), "--workers", "2"]) == 0
    assert "2 runs (2 done)" in capsys.readouterr().out
    assert before == {r.name: (r.run_dir / "eval.csv").stat().st_mtime_ns for r in sweep.runs}
    assert (sweep.out / "sweep.csv").read_text() == csv_before
    assert len((sweep.out / "COMMAND.txt").read_text().splitlines()) == 2


def test_a_folder_with_other_settings_is_refused(finished_sweep, tmp_path, capsys, monkeypatch):
    path, sweep, _ = finished_sweep
    spec = tiny_spec(sweep.out, {"alpha": ["auto", 0.1]})
    spec["base"]["gamma"] = 0.9
    changed = write_spec(tmp_path / "changed.toml", spec)
    assert "conflict" in describe_plan(load_spec(changed))
    monkeypatch.setattr(minisac.sweep, "ProcessPoolExecutor", NoPool)
    commands_before = (sweep.out / "COMMAND.txt").read_text()
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(changed)])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "2 run folder(s) cannot be continued" in err
    assert "sac.gamma: 0.99 in the folder, 0.9 in the spec" in err
    assert (sweep.out / "spec.toml").read_text() == path.read_text()  # nothing was written
    assert (sweep.out / "COMMAND.txt").read_text() == commands_before
    assert all(minisac.sweep.run_state(r) == "done" for r in load_spec(path).runs)


def test_a_folder_recorded_before_a_setting_existed_has_that_setting_s_default(finished_sweep):
    """config.json files written before ``update_every`` existed lack it: they were made with
    one update per step, so they match a spec at the default and conflict with any other."""
    path, sweep, _ = finished_sweep
    for run in sweep.runs:
        recorded = json.loads((run.run_dir / "config.json").read_text())
        del recorded["sac"]["update_every"]
        (run.run_dir / "config.json").write_text(json.dumps(recorded))
    assert all(minisac.sweep.run_state(r) == "done" for r in load_spec(path).runs)
    blocks = dataclasses.replace(sweep.runs[0].config.sac, update_every=50)
    plan = dataclasses.replace(
        sweep.runs[0], config=dataclasses.replace(sweep.runs[0].config, sac=blocks)
    )
    assert "sac.update_every: 1 in the folder, 50 in the spec" in minisac.sweep.settings_conflict(
        plan
    )


def test_aggregate_only_rewrites_sweep_csv(finished_sweep, capsys):
    path, sweep, _ = finished_sweep
    (sweep.out / "sweep.csv").unlink()
    assert main(["sweep", str(path), "--aggregate"]) == 0
    assert len(load_sweep(sweep.out)) == 4


# ----------------------------------------------------------------------------------------------
# Failures
# ----------------------------------------------------------------------------------------------
def test_a_failing_run_is_reported_and_the_others_finish(tmp_path, capsys):
    # her = true on Pendulum passes the spec check but train() refuses it when it starts.
    spec = tiny_spec(tmp_path / "out", {"her": [False, True]})
    path = write_spec(tmp_path / "her.toml", spec)
    assert main(["sweep", str(path), "--workers", "2"]) == 1
    captured = capsys.readouterr()
    assert "failed: her=true__seed=0: ValueError: --her needs a goal environment" in captured.err
    assert "1 of 2 runs failed" in captured.err
    out = tmp_path / "out"
    assert eval_steps(out / "her=false__seed=0") == [150, 300]
    assert "Traceback" in (out / "her=true__seed=0" / "error.txt").read_text()
    assert {r["run"] for r in load_sweep(out)} == {"her=false__seed=0"}


# ----------------------------------------------------------------------------------------------
# Ray: its real-cluster test is tests/test_sweep_ray.py; without Ray, the message
# ----------------------------------------------------------------------------------------------
def test_missing_ray_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    path = write_spec(tmp_path / "s.toml", tiny_spec(tmp_path / "out", {"alpha": [0.1]}))
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(path), "--backend", "ray", "--address", "auto"])
    assert info.value.code == 2
    assert "pip install 'minisac[ray]'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------------------------
# plot_bands
# ----------------------------------------------------------------------------------------------
def test_plot_bands_draws_the_mean_and_the_right_band():
    import matplotlib

    matplotlib.use("Agg")
    from minisac.plots import plot_bands

    rows = []
    for seed, offset in enumerate([0.0, 3.0, 9.0]):  # α = "auto": 3 seeds -> ± standard error
        rows += [
            {"alpha": "auto", "seed": seed, "step": s, "mean_return": s + offset} for s in (1, 2)
        ]
    for seed, offset in enumerate([0.0, 4.0]):  # α = 0.1: 2 seeds -> min–max
        rows += [
            {"alpha": 0.1, "seed": seed, "step": s, "mean_return": -s + offset} for s in (1, 2)
        ]
    ax = plot_bands(rows)
    lines = ax.get_lines()
    assert [line.get_label() for line in lines] == [
        "alpha=auto (n=3, ±1 s.e.)",
        "alpha=0.1 (n=2, min–max)",
    ]
    np.testing.assert_allclose(lines[0].get_ydata(), [5.0, 6.0])
    np.testing.assert_allclose(lines[1].get_ydata(), [1.0, 0.0])
    se = np.std([0.0, 3.0, 9.0], ddof=1) / np.sqrt(3)
    auto_band, fixed_band = (c.get_paths()[0].vertices[:, 1] for c in ax.collections)
    np.testing.assert_allclose([auto_band.min(), auto_band.max()], [5.0 - se, 6.0 + se])
    np.testing.assert_allclose([fixed_band.min(), fixed_band.max()], [-2.0, 3.0])


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda path: run_sweep(path, workers=2, backend=LocalBackend(1)), "workers is for the"),
        (lambda path: run_sweep(path, backend=LocalBackend(0)), "workers must be a positive"),
    ],
    ids=["workers-and-a-backend", "no-workers"],
)
def test_a_bad_backend_request_is_refused_before_anything_is_written(tmp_path, call, message):
    path = write_spec(tmp_path / "s.toml", tiny_spec(tmp_path / "out", {"alpha": [0.1]}))
    with pytest.raises(SweepError, match=message):
        call(path)
    assert not (tmp_path / "out").exists()


def test_storage_is_for_the_ray_backend(tmp_path, capsys):
    path = write_spec(tmp_path / "s.toml", tiny_spec(tmp_path / "out", {"alpha": [0.1]}))
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(path), "--storage", "s3://bucket/sweeps/x"])
    assert info.value.code == 2
    assert "--storage is for --backend ray" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_sigterm_stops_a_sweep_as_its_first_ctrl_c_does(tmp_path, monkeypatch):
    """``kill`` (SIGTERM) must reach the sweep's Ctrl-C handler, not end the sweep's process and
    leave its worker processes (in process groups of their own) training on. The signal is
    raised in this process, inside a stand-in for the sweep: no process is started or killed."""
    path = write_spec(tmp_path / "s.toml", tiny_spec(tmp_path / "out", {"alpha": [0.2]}))
    levels = []

    def sweep_sent_sigterm(sweep, command, backend):
        with minisac.sweep.SweepInterrupt() as interrupt:
            signal.raise_signal(signal.SIGTERM)
            levels.append(interrupt.level)
        return []

    def without_the_command(signum, frame):  # SIGTERM here would otherwise end the process
        raise AssertionError("SIGTERM did not become the sweep's Ctrl-C")

    monkeypatch.setattr(minisac.sweep, "run_sweep", sweep_sent_sigterm)
    previous = signal.signal(signal.SIGTERM, without_the_command)
    try:
        assert main(["sweep", str(path)]) == 0
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert levels == [1]  # the first Ctrl-C's level: stop at the episode's end, checkpointed
