"""The train CLI never silently does nothing: a run without updates warns, a run killed before
its first checkpoint can be started again, SIGTERM checkpoints like Ctrl-C, and a run folder can
be plotted from the command line."""

from __future__ import annotations

import csv
import signal
import subprocess
import sys
import time
import warnings

import pytest
import torch

from minisac.__main__ import main
from minisac.sac import SACConfig
from minisac.train import CHECKPOINT, TrainConfig, train

torch.set_num_threads(1)


def tiny(out, steps=400, **kw) -> TrainConfig:
    sac = SACConfig(hidden=(16, 16), batch_size=16, learning_starts=100, buffer_size=2000)
    return TrainConfig(
        "Pendulum-v1",
        steps,
        seed=3,
        out=str(out),
        sac=sac,
        eval_every=0,
        eval_episodes=1,
        progress_bar=False,
        **kw,
    )


def rows(path) -> list[dict]:
    with open(path) as f:
        return [{k: v for k, v in r.items() if k != "time_s"} for r in csv.DictReader(f)]


def cli_train(out, *extra) -> list[str]:
    return ["train", "--env", "Pendulum-v1", "--out", str(out), "--eval-episodes", "1", *extra]


def test_steps_within_the_warm_up_warn_and_say_what_to_pass(tmp_path, capsys):
    with pytest.warns(UserWarning, match="makes 0 updates, so the agent learns nothing") as caught:
        assert main([*cli_train(tmp_path / "r", "--steps", "300"), "--no-progress"]) == 0
    message = str(caught[0].message)
    assert "--steps 300 <= --learning-starts 10000" in message
    assert "--learning-starts 150" in message  # a value below --steps
    assert '"status": "finished"' in capsys.readouterr().out


def test_a_run_that_updates_does_not_warn(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        train(tiny(tmp_path / "r", steps=400))


@pytest.mark.parametrize("resume", [False, True])
def test_a_run_killed_before_its_first_checkpoint_starts_over_and_says_so(tmp_path, resume):
    """What a run killed before its first checkpoint leaves: logs, no checkpoint.pt. Both
    `train` and `train --resume` start it again, and it ends as a run never interrupted."""
    straight = tmp_path / "straight"
    train(tiny(straight))
    killed = tmp_path / "killed"
    train(tiny(killed, steps=200))  # some logs ...
    (killed / CHECKPOINT).unlink()  # ... and no checkpoint, as after a kill -9
    assert (killed / "progress.csv").exists()
    with pytest.warns(UserWarning, match="stopped before its first checkpoint.*from step 0"):
        result = train(tiny(killed), resume=resume)
    assert result["status"] == "finished"
    for name in ("progress.csv", "eval.csv"):
        assert rows(killed / name) == rows(straight / name)


def test_a_run_with_a_checkpoint_still_needs_resume(tmp_path):
    train(tiny(tmp_path / "r", steps=200))
    with pytest.raises(ValueError, match="already holds a run; pass --resume"):
        train(tiny(tmp_path / "r", steps=400))


@pytest.mark.interrupts
def test_sigterm_writes_a_checkpoint_like_the_first_ctrl_c(tmp_path):
    """checkpoint_every is past the steps the run gets to, so only the stop can have written
    the checkpoint; the test waits for two finished episodes, not for a time."""
    out = tmp_path / "run"
    command = [sys.executable, "-m", "minisac", *cli_train(out, "--steps", "100000")]
    command += ["--learning-starts", "200", "--hidden", "16", "16", "--batch-size", "16"]
    command += ["--checkpoint-every", "100000", "--eval-every", "0", "--no-progress"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    progress = out / "progress.csv"
    deadline = time.monotonic() + 300  # a generous bound on a loaded machine, not a wait
    while not (progress.exists() and len(progress.read_text().splitlines()) >= 3):
        assert process.poll() is None, process.communicate()[1].decode()
        assert time.monotonic() < deadline, "the run wrote no two episodes in 5 minutes"
        time.sleep(0.05)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=300)
    assert process.returncode == 130, err.decode()
    assert "stopping at the end of this episode" in err.decode()
    checkpoint = torch.load(out / CHECKPOINT, weights_only=False)
    logged = rows(progress)
    assert checkpoint["step"] == int(logged[-1]["step"]) < 100000  # at an episode's end


def test_plot_writes_an_image_of_a_run(tmp_path, capsys):
    train(tiny(tmp_path / "r"))
    capsys.readouterr()
    assert main(["plot", str(tmp_path / "r"), "--out", str(tmp_path / "curves.png")]) == 0
    assert (tmp_path / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {tmp_path / 'curves.png'}" in capsys.readouterr().out
    assert main(["plot", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "plot.png").exists()


def test_plot_refuses_a_folder_that_is_not_a_run(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["plot", str(tmp_path)])
    assert info.value.code == 2
    assert "is not a run folder (no progress.csv)" in capsys.readouterr().err
