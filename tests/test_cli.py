"""Command line: messages for bad input, evaluate's JSON line, the verb registry."""

import json

import pytest
import torch

from minisac.__main__ import COMMANDS, build_parser, main, register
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
        (["--env", "Pendulum-v1", "--tau", "0"], "tau must lie in (0, 1]"),
        (["--env", "Pendulum-v1", "--alpha", "lots"], "--alpha must be 'auto' or a number"),
        (["--env", "Pendulum-v1", "--seed", "-1"], "expected an integer >= 0"),
        (["--env", "Pendulum-v1", "--resume"], "does not exist"),
        (["--env", "Pendulum-v1", "--env-kwargs", "[1]"], "must be a JSON object"),
    ],
)
def test_bad_train_input_gets_a_message(tmp_path, capsys, extra, message):
    code, err = run_cli(train_args(tmp_path, *extra), capsys)
    assert code == 2 and message in err


def test_negative_steps_are_refused(capsys):
    code, err = run_cli(["train", "--env", "Pendulum-v1", "--steps", "-5", "--out", "x"], capsys)
    assert code == 2 and "expected a positive integer" in err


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


def test_verbs_are_registered_and_extensible():
    assert {"train", "evaluate"} <= set(COMMANDS)
    register("hello", lambda p: p.add_argument("--name"), lambda a: 0, "say hello")
    try:
        args = build_parser().parse_args(["hello", "--name", "x"])
        assert args.command == "hello" and args.name == "x"
    finally:
        del COMMANDS["hello"]
