"""Command line: messages for bad input, evaluate's JSON line, the verb registry."""

import csv
import json

import pytest
import torch

from minisac.__main__ import COMMANDS, build_parser, config_from_args, main, register
from minisac.sac import SACConfig
from minisac.train import TrainConfig, train

torch.set_num_threads(1)


def run_cli(argv, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    return info.value.code, capsys.readouterr().err


def train_args(tmp_path, *extra):
    return ["train", "--steps", "10", "--out", str(tmp_path / "r"), *extra]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--env", "Pendulum-v2"], "Did you mean: Pendulum-v1"),
        (["--env", "CartPole-v1"], "Discrete action space"),
        (["--env", "Pendulum-v1", "--her"], "--her needs a goal environment"),
        (["--env", "Pendulum-v1", "--tau", "0"], "tau must satisfy 0 < tau <= 1"),
        (["--env", "Pendulum-v1", "--tau", "x"], "invalid float value: 'x'"),
        (["--env", "Pendulum-v1", "--alpha", "lots"], "--alpha must be 'auto' or a number"),
        (["--env", "Pendulum-v1", "--seed", "-1"], "seed must be a non-negative integer"),
        (["--env", "Pendulum-v1", "--threads", "0"], "torch_threads must be a positive integer"),
        (["--env", "Pendulum-v1", "--hidden", "0"], "hidden must be positive layer widths"),
        (["--env", "Pendulum-v1", "--resume"], "does not exist"),
        (["--env", "Pendulum-v1", "--env-kwargs", "[1]"], "must be a JSON object"),
    ],
)
def test_bad_train_input_gets_a_message(tmp_path, capsys, extra, message):
    code, err = run_cli(train_args(tmp_path, *extra), capsys)
    assert code == 2 and message in err


def test_negative_steps_are_refused(capsys):
    code, err = run_cli(["train", "--env", "Pendulum-v1", "--steps", "-5", "--out", "x"], capsys)
    assert code == 2 and "steps must be a positive integer, got -5" in err


def test_threads_default_to_the_usable_cpus_up_to_the_cap(monkeypatch):
    """``python -m minisac train`` without --threads: min(usable CPUs, cap), or OMP_NUM_THREADS."""
    import minisac.machine

    args = ["train", "--env", "Pendulum-v1", "--steps", "10", "--out", "x"]
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    for cpus in (1, 2, 64):
        monkeypatch.setattr(minisac.machine, "usable_cpus", lambda cpus=cpus: cpus)
        config = config_from_args(build_parser().parse_args(args))
        assert config.torch_threads == min(cpus, minisac.machine.THREADS_CAP)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert config_from_args(build_parser().parse_args(args)).torch_threads == 1


def test_threads_option_overrides_the_default(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    args = ["train", "--env", "Pendulum-v1", "--steps", "10", "--out", "x", "--threads", "3"]
    assert config_from_args(build_parser().parse_args(args)).torch_threads == 3


def test_python_runs_stay_single_threaded_whatever_the_machine():
    """Notebooks and sweeps build TrainConfig themselves: one thread unless they say otherwise."""
    assert TrainConfig("Pendulum-v1", 10).torch_threads == 1


def test_evaluate_prints_one_json_line(tmp_path, capsys):
    sac = SACConfig(hidden=(16, 16), batch_size=16, learning_starts=100, buffer_size=1000)
    config = TrainConfig(
        "Pendulum-v1",
        200,
        seed=1,
        out=str(tmp_path / "run"),
        sac=sac,
        eval_every=0,
        eval_episodes=1,
        progress_bar=False,
    )
    train(config)
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "run"), "--episodes", "1"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    result = json.loads(lines[-1])
    assert set(result) >= {"episodes", "mean_return", "std_return", "success_rate"}
    assert result["episodes"] == 1


def test_evaluate_refuses_a_folder_without_checkpoint(tmp_path, capsys):
    code, err = run_cli(["evaluate", str(tmp_path)], capsys)
    assert code == 2 and "no checkpoint.pt" in err


def test_strip_snapshots_refuses_a_missing_folder_and_a_foreign_file(tmp_path, capsys):
    code, err = run_cli(["strip-snapshots", str(tmp_path / "missing")], capsys)
    assert code == 2 and "is not a folder" in err
    torch.save({"weights": torch.zeros(2)}, tmp_path / "checkpoint.pt")
    code, err = run_cli(["strip-snapshots", str(tmp_path)], capsys)
    assert code == 2 and "is not a minisac snapshot or checkpoint" in err


def test_verbs_are_registered_and_extensible():
    assert {"train", "evaluate"} <= set(COMMANDS)
    register("hello", lambda p: p.add_argument("--name"), lambda a: 0, "say hello")
    try:
        args = build_parser().parse_args(["hello", "--name", "x"])
        assert args.command == "hello" and args.name == "x"
    finally:
        del COMMANDS["hello"]


@pytest.mark.interrupts
def test_sigint_then_resume_continues_exactly(tmp_path):
    """A real Ctrl-C: the run stops at the episode end with a checkpoint; --resume finishes it
    with the same rows as an uninterrupted run. The Ctrl-C lands while the run is held by the
    fault gate (minisac.faults) after its checkpoint at step 400, so where it stops does not
    depend on how fast this machine is."""
    import csv
    import os
    import signal
    import subprocess
    import sys

    from minisac.faults import Gate

    def command(out, *extra):
        return [
            sys.executable,
            "-m",
            "minisac",
            "train",
            "--env",
            "Pendulum-v1",
            "--steps",
            "1400",
            "--seed",
            "2",
            "--out",
            str(out),
            "--hidden",
            "32",
            "32",
            "--batch-size",
            "32",
            "--learning-starts",
            "200",
            "--checkpoint-every",
            "200",
            "--eval-every",
            "600",
            "--eval-episodes",
            "1",
            "--save-buffer",
            "--no-progress",
            *extra,
        ]

    def rows(path):
        with open(path) as f:
            return [{k: v for k, v in r.items() if k != "time_s"} for r in csv.DictReader(f)]

    straight = subprocess.run(command(tmp_path / "a"), capture_output=True, text=True)
    assert straight.returncode == 0, straight.stderr
    gate = Gate(tmp_path / "gate")
    gate.hold("checkpoint", 400)
    log = tmp_path / "b.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            command(tmp_path / "b"),
            stdout=out,
            stderr=subprocess.STDOUT,
            env={**os.environ, **gate.env()},
        )
    gate.wait("checkpoint", 400, process=proc, log=log)
    proc.send_signal(signal.SIGINT)
    gate.wait("stop", process=proc, log=log)
    gate.release_all()
    assert proc.wait(timeout=900) == 130, log.read_text()
    interrupted = rows(tmp_path / "b" / "progress.csv")
    assert [row["step"] for row in interrupted] == ["200", "400", "600"]  # the next episode end
    resumed = subprocess.run(command(tmp_path / "b", "--resume"), capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    for name in ("progress.csv", "eval.csv"):
        assert rows(tmp_path / "a" / name) == rows(tmp_path / "b" / name)


def finished_pendulum_sweep(tmp_path):
    """A sweep folder with one finished 200-step Pendulum run, ``n_critics=2__seed=0``
    (snapshots at 100 and 200 steps); returns the folder."""
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "spec.toml").write_text('name = "s"\nenv = "Pendulum-v1"\nsteps = 200\n')
    sac = SACConfig(hidden=(16, 16), batch_size=16, learning_starts=100, buffer_size=1000)
    config = TrainConfig(
        "Pendulum-v1",
        200,
        out=str(sweep / "n_critics=2__seed=0"),
        sac=sac,
        eval_every=100,
        eval_episodes=1,
        snapshot_every=100,
        progress_bar=False,
    )
    train(config)
    return sweep


def test_critic_bias_writes_a_table_per_finished_run(tmp_path, capsys):
    """`minisac critic-bias SWEEP`: one critic_bias.csv per finished run (a row per snapshot,
    the numbers critic_bias_table computes, bit for bit on the same machine) and the command
    with its commit and date in critic_bias.COMMAND.txt; an unfinished sweep is refused."""
    from minisac.analysis import BIAS_COLUMNS, critic_bias_table
    from minisac.runio import read_csv

    sweep = finished_pendulum_sweep(tmp_path)
    argv = ["critic-bias", str(sweep), "--steps", "100", "200", "--rollout-seeds", "3", "4"]
    assert main([*argv, "--start-steps", "20", "--horizon", "30"]) == 0
    table = read_csv(sweep / "n_critics=2__seed=0" / "critic_bias.csv")
    assert list(table) == BIAS_COLUMNS and table["step"].tolist() == [100, 200]
    expected = critic_bias_table(sweep / "n_critics=2__seed=0", [100, 200], [3, 4], 20, 30)
    assert table["bias_min"].tolist() == [row["bias_min"] for row in expected]
    assert table["points"].tolist() == [40, 40]  # Pendulum never terminates: 2 x 20 points
    command = (sweep / "critic_bias.COMMAND.txt").read_text()
    assert " git " in command and "python -m minisac critic-bias" in command
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "spec.toml").write_text('name = "e"\nsteps = 200\n')
    code, err = run_cli(
        [
            "critic-bias",
            str(tmp_path / "empty"),
            *argv[2:],
            "--start-steps",
            "20",
            "--horizon",
            "30",
        ],
        capsys,
    )
    assert code == 2 and "no finished runs" in err


def test_evaluate_sweep_writes_one_row_per_run_on_the_given_variant(tmp_path, capsys):
    """`minisac evaluate-sweep SWEEP --name N --env-kwargs JSON`: evaluate_N.csv holds, per
    finished run, what evaluate() gives with those env kwargs in place of the run's own (here
    a lighter gravity, which changes the returns), and evaluate_N.COMMAND.txt the command; a
    name that is not a plain word and an unfinished sweep are refused."""
    from minisac.analysis import EVALUATION_COLUMNS
    from minisac.train import evaluate

    sweep = finished_pendulum_sweep(tmp_path)
    run = sweep / "n_critics=2__seed=0"
    argv = ["evaluate-sweep", str(sweep), "--episodes", "2", "--env-kwargs", '{"g": 2.0}']
    assert main([*argv, "--name", "light"]) == 0
    with (sweep / "evaluate_light.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == EVALUATION_COLUMNS and [r["run"] for r in rows] == [run.name]
    light = evaluate(run, episodes=2, env_kwargs={"g": 2.0})
    assert float(rows[0]["mean_return"]) == light["mean_return"]  # csv writes repr: exact
    assert light["mean_return"] != evaluate(run, episodes=2)["mean_return"]  # not the run's env
    command = (sweep / "evaluate_light.COMMAND.txt").read_text()
    assert " git " in command and "python -m minisac evaluate-sweep" in command
    code, err = run_cli([*argv, "--name", "../elsewhere"], capsys)
    assert code == 2 and "letters, digits" in err
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "spec.toml").write_text('name = "e"\nsteps = 200\n')
    code, err = run_cli(
        ["evaluate-sweep", str(tmp_path / "empty"), *argv[2:], "--name", "x"], capsys
    )
    assert code == 2 and "no finished runs" in err
