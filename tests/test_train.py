"""Trainer: determinism, exact resume, run-folder contents, evaluation, NaN guard."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
import torch

import minisac.runio
import minisac.sac
from minisac.sac import SACConfig
from minisac.train import (
    STOP_AT_EPISODE_END,
    STOP_NOW,
    TrainConfig,
    evaluate,
    find_results_dir,
    load_agent,
    read_csv,
    snapshot_steps,
    train,
    updates_due,
)

torch.set_num_threads(1)


def tiny(out, env_id="Pendulum-v1", steps=800, **kw):
    sac = SACConfig(hidden=(32, 32), batch_size=32, learning_starts=200, buffer_size=10_000)
    defaults = dict(eval_every=400, eval_episodes=1, checkpoint_every=200, progress_bar=False)
    defaults.update(kw)
    return TrainConfig(env_id=env_id, steps=steps, seed=3, out=str(out), sac=sac, **defaults)


def rows(path):
    with open(path) as f:
        return [{k: v for k, v in r.items() if k != "time_s"} for r in csv.DictReader(f)]


def test_same_seed_gives_identical_progress(tmp_path):
    train(tiny(tmp_path / "a", steps=600))
    train(tiny(tmp_path / "b", steps=600))
    a, b = rows(tmp_path / "a/progress.csv"), rows(tmp_path / "b/progress.csv")
    assert len(a) == 3 and a == b
    assert rows(tmp_path / "a/eval.csv") == rows(tmp_path / "b/eval.csv")


@pytest.mark.parametrize(
    "env_id, steps, stop, her",
    [("Pendulum-v1", 800, 400, False), ("PointMaze_UMaze-v3", 600, 300, True)],
)
def test_interrupt_and_resume_equals_straight_run(tmp_path, env_id, steps, stop, her):
    straight = tiny(tmp_path / "straight", env_id, steps, her=her, save_buffer=True)
    train(straight)
    resumed = tiny(tmp_path / "resumed", env_id, steps, her=her, save_buffer=True)
    first = train(resumed, stop_after=stop)
    assert first["status"] == "interrupted" and first["step"] == stop
    second = train(resumed, resume=True)
    assert second["status"] == "finished" and second["step"] == steps
    for name in ("progress.csv", "eval.csv"):
        assert rows(tmp_path / "straight" / name) == rows(tmp_path / "resumed" / name)
    resume_line = (tmp_path / "resumed/COMMAND.txt").read_text().splitlines()[-1]
    assert resume_line.startswith(f"resumed at step {stop}") and resume_line.endswith(
        "; buffer: restored"
    )
    a, _ = load_agent(tmp_path / "straight")
    b, _ = load_agent(tmp_path / "resumed")
    for p, q in zip(a.critic.parameters(), b.critic.parameters(), strict=True):
        assert torch.equal(p, q)
    for p, q in zip(a.actor.parameters(), b.actor.parameters(), strict=True):
        assert torch.equal(p, q)


def test_blocks_of_updates_come_every_k_steps_and_keep_the_ratio():
    """update_every = 50: 50 updates after every 50th step from learning_starts on, none
    between; over a run, as many updates as one per step, up to the first block (< 50 more)."""
    one_per_step = SACConfig(learning_starts=200, batch_size=32)
    blocks = SACConfig(learning_starts=200, batch_size=32, update_every=50)
    due = {t: updates_due(t, t, blocks) for t in range(1, 1001)}
    assert {t for t, n in due.items() if n} == set(range(200, 1001, 50))
    assert set(due.values()) == {0, 50}
    per_step = sum(updates_due(t, t, one_per_step) for t in range(1, 1001))
    assert per_step == 801 and 0 <= sum(due.values()) - per_step < 50
    assert updates_due(1000, 31, blocks) == 0  # no batch fits yet: no update


def test_a_run_in_blocks_logs_its_updates_and_resumes_exactly(tmp_path):
    straight = tiny(tmp_path / "straight", steps=800, save_buffer=True)
    straight.sac.update_every = 50
    train(straight)
    logged = [int(r["updates"]) for r in rows(tmp_path / "straight/progress.csv")]
    expected = [sum(updates_due(t, t, straight.sac) for t in range(1, end + 1)) for end in
                (200, 400, 600, 800)]  # fmt: skip
    assert logged == expected == [50, 250, 450, 650]
    resumed = tiny(tmp_path / "resumed", steps=800, save_buffer=True)
    resumed.sac.update_every = 50
    assert train(resumed, stop_after=400)["step"] == 400
    train(resumed, resume=True)
    for name in ("progress.csv", "eval.csv"):
        assert rows(tmp_path / "straight" / name) == rows(tmp_path / "resumed" / name)


def asks_from(step: int, level: int):
    """A should_stop that answers ``level`` from the ``step``-th call (train's step) on, else 0."""
    calls = []

    def should_stop() -> int:
        calls.append(step)
        return level if len(calls) >= step else 0

    return should_stop


@pytest.mark.parametrize(
    "level, stopped_at, checkpoint_at",
    [(True, 400, 400), (STOP_AT_EPISODE_END, 400, 400), (STOP_NOW, 250, 200)],
    ids=["true", "at-episode-end", "now"],
)
def test_should_stop_stops_the_run_and_a_resume_continues_exactly(
    tmp_path, level, stopped_at, checkpoint_at
):
    """Asked from step 250 on: level 1 (or True) stops at that episode's end (step 400) with a
    checkpoint; level 2 stops after step 250, and the checkpoint of step 200 remains."""
    straight = tiny(tmp_path / "straight", steps=600, save_buffer=True)
    train(straight)
    config = tiny(tmp_path / "stopped", steps=600, save_buffer=True)
    first = train(config, should_stop=asks_from(250, level))
    assert first["status"] == "interrupted" and first["step"] == stopped_at
    assert train(config, resume=True)["status"] == "finished"
    resumed = (tmp_path / "stopped/COMMAND.txt").read_text().splitlines()[-1]
    assert resumed.startswith(f"resumed at step {checkpoint_at}")
    for name in ("progress.csv", "eval.csv"):
        assert rows(tmp_path / "straight" / name) == rows(tmp_path / "stopped" / name)


@pytest.mark.parametrize("answer", ["yes", 3, -1, None, 1.0])
def test_a_should_stop_answer_that_is_no_stop_level_is_refused(tmp_path, answer):
    with pytest.raises(ValueError, match=r"should_stop\(\) returned .* must return False or 0"):
        train(tiny(tmp_path / "run", steps=400), should_stop=lambda: answer)


def test_run_folder_contents_and_evaluate_reproduces_final_eval(tmp_path):
    result = train(tiny(tmp_path / "run", steps=400, eval_episodes=2))
    run = tmp_path / "run"
    config = json.loads((run / "config.json").read_text())
    for key in ("env_id", "seed", "sac", "git_commit", "command", "minisac_version", "date"):
        assert key in config
    machine = config["machine"]  # which reproducibility claim applies (see minisac.machine)
    assert machine["torch_threads"] == config["torch_threads"] == 1
    for key in ("cpu_model", "cpu_isa", "torch_cpu_capability", "mkl_version", "mujoco_version"):
        assert key in machine
    assert machine["torch_version"] == torch.__version__
    progress = read_csv(run / "progress.csv")
    for key in (
        "step",
        "time_s",
        "episode_return",
        "episode_length",
        "success",
        "alpha",
        "entropy",
        "q_loss",
        "actor_loss",
        "q_mean",
    ):
        assert key in progress
    final = read_csv(run / "eval.csv")
    for key in ("step", "mean_return", "std_return", "success_rate"):
        assert key in final
    again = evaluate(run, episodes=2)
    assert again["mean_return"] == pytest.approx(final["mean_return"][-1], rel=1e-9)
    assert result["final_eval"]["mean_return"] == again["mean_return"]


def test_goal_env_logs_success(tmp_path):
    train(tiny(tmp_path / "maze", "PointMaze_UMaze-v3", steps=600, her=True))
    progress = read_csv(tmp_path / "maze/progress.csv")
    assert set(np.unique(progress["success"])) <= {0.0, 1.0}


def test_her_on_a_non_goal_env_is_refused(tmp_path):
    with pytest.raises(ValueError, match="--her needs a goal environment"):
        train(tiny(tmp_path / "x", her=True))


def test_existing_run_needs_resume_and_resume_needs_a_checkpoint(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        train(tiny(tmp_path / "none"), resume=True)
    train(tiny(tmp_path / "r", steps=200))
    with pytest.raises(ValueError, match="--resume"):
        train(tiny(tmp_path / "r", steps=200))


@pytest.mark.parametrize(
    "kw, match", [({"steps": -5}, "steps"), ({"eval_episodes": 0}, "eval_episodes")]
)
def test_bad_train_settings(tmp_path, kw, match):
    with pytest.raises(ValueError, match=match):
        tiny(tmp_path / "bad", **kw)


def test_non_finite_loss_stops_with_a_report_and_a_checkpoint(tmp_path, monkeypatch):
    real = minisac.sac.critic_loss
    monkeypatch.setattr(minisac.sac, "critic_loss", lambda q, y: real(q, y) * float("nan"))
    with pytest.raises(RuntimeError, match="non-finite loss at step 200") as info:
        train(tiny(tmp_path / "nan", steps=400))
    assert "reward" in str(info.value)
    assert (tmp_path / "nan/checkpoint_nonfinite.pt").exists()
    report = json.loads((tmp_path / "nan/nonfinite.json").read_text())
    assert report["step"] == 200 and "batch" in report


def test_plot_run_draws_a_run_folder(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from minisac.plots import plot_run

    train(tiny(tmp_path / "p", steps=400))
    fig = plot_run(tmp_path / "p", smoothing=2)
    assert len(fig.axes) == 6


def test_command_file_records_the_command_and_each_resume(tmp_path):
    command = ["python", "-m", "minisac", "train", "--env", "Pendulum-v1", "--seed", "3"]
    config = tiny(tmp_path / "run", steps=400)
    train(config, stop_after=200, command=command)
    lines = (tmp_path / "run/COMMAND.txt").read_text().splitlines()
    assert lines[0] == "python -m minisac train --env Pendulum-v1 --seed 3"
    assert lines[1] == "seed: 3" and lines[2].startswith("git commit: ")
    with pytest.warns(UserWarning, match="no saved replay buffer"):
        train(config, resume=True, command=command)
    lines = (tmp_path / "run/COMMAND.txt").read_text().splitlines()
    assert len(lines) == 5 and lines[4].startswith("resumed at step 200: python -m minisac")
    assert lines[4].endswith("; buffer: empty (none saved)")


def test_snapshots_keep_the_agent_during_training(tmp_path):
    train(tiny(tmp_path / "run", steps=600, snapshot_every=200))
    assert snapshot_steps(tmp_path / "run") == [200, 400, 600]
    snapshot = torch.load(tmp_path / "run/snapshots/step_0000200.pt", weights_only=False)
    assert not [k for k in snapshot["agent"] if k.endswith("_optimizer")]  # networks only
    early, _ = load_agent(tmp_path / "run", step=200)
    final, _ = load_agent(tmp_path / "run", step=600)
    last, _ = load_agent(tmp_path / "run")
    assert all(
        torch.equal(p, q)
        for p, q in zip(final.actor.parameters(), last.actor.parameters(), strict=True)
    )
    assert not all(
        torch.equal(p, q)
        for p, q in zip(early.actor.parameters(), last.actor.parameters(), strict=True)
    )
    with pytest.raises(
        ValueError, match=r"no snapshot at step 300; it has snapshots at steps \[200"
    ):
        load_agent(tmp_path / "run", step=300)


def test_find_results_dir_looks_in_the_folder_and_above(tmp_path):
    (tmp_path / "course/notebooks").mkdir(parents=True)
    (tmp_path / "course/results").mkdir()
    assert find_results_dir(tmp_path / "course/notebooks") == tmp_path / "course/results"
    with pytest.raises(FileNotFoundError, match="open the notebook from the course's notebooks/"):
        find_results_dir(tmp_path / "elsewhere")


def test_a_stripped_checkpoint_resumes_with_a_warning(tmp_path):
    """A shipped checkpoint holds the networks only (`minisac strip-snapshots`): its
    evaluation is unchanged, and resuming it says that Adam restarts."""
    config = tiny(tmp_path / "run", steps=400)
    train(config, stop_after=200)
    before = torch.load(tmp_path / "run/checkpoint.pt", weights_only=False)
    command = [sys.executable, "-m", "minisac", "strip-snapshots", str(tmp_path)]
    done = subprocess.run(command, capture_output=True, text=True)
    assert done.returncode == 0 and "stripped" in done.stdout, done.stderr
    assert "1 of 1 snapshots and checkpoints stripped" in done.stdout
    after = torch.load(tmp_path / "run/checkpoint.pt", weights_only=False)
    assert not [k for k in after["agent"] if k.endswith("_optimizer")]
    for name in ("actor", "critic", "critic_target"):
        for key, value in before["agent"][name].items():
            assert torch.equal(after["agent"][name][key], value)
    with pytest.warns(UserWarning, match="no optimiser state"):
        result = train(config, resume=True)
    assert result["status"] == "finished"


def _numbers(state: dict) -> int:
    return sum(v.numel() for v in state.values())


def _kept_fraction(actor: int, critic: int) -> float:
    """Actor, twin critic and its target, of those plus Adam's two moments of actor and critic."""
    return (actor + 2 * critic) / (3 * actor + 4 * critic)


def test_a_stripped_checkpoint_is_a_little_under_half_the_file(tmp_path):
    """runio.strip_optimizer_states' docstring: 0.45 for the Pendulum networks (measured on a
    real 256 x 256 checkpoint here, and counted) and for HumanoidStandup's (counted on the
    shipped networks)."""
    sac = SACConfig(hidden=(256, 256), batch_size=32, learning_starts=100, buffer_size=1000)
    config = TrainConfig(
        env_id="Pendulum-v1", steps=150, seed=3, out=str(tmp_path / "run"), sac=sac,
        eval_every=150, eval_episodes=1, checkpoint_every=150, progress_bar=False,
    )  # fmt: skip
    train(config)
    path = tmp_path / "run/checkpoint.pt"
    full_bytes = path.stat().st_size
    assert minisac.runio.strip_optimizer_states(path)
    measured = path.stat().st_size / full_bytes
    agent = torch.load(path, weights_only=False)["agent"]
    expected = _kept_fraction(_numbers(agent["actor"]), _numbers(agent["critic"]))
    assert abs(measured - expected) < 0.005 and round(expected, 2) == 0.45, (measured, expected)
    shipped = find_results_dir() / "humanoidstandup_sac_s0/checkpoint.pt"
    agent = torch.load(shipped, weights_only=False)["agent"]
    assert _numbers(agent["critic_target"]) == _numbers(agent["critic"])
    assert round(_kept_fraction(_numbers(agent["actor"]), _numbers(agent["critic"])), 2) == 0.45
