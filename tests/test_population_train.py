"""minisac.population_train: a population writes single-run folders, resumes exactly after a
SIGKILL, and its members learn Pendulum-v1 as single runs do.

The learning threshold is the single runs' (tests/test_shipped_results.py: Pendulum-v1, best
deterministic evaluation of 10 episodes >= -200 by 20 000 steps), asked of every member of a
3-member population of 64×64 networks.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from minisac.faults import Gate
from minisac.population_train import (
    POPULATION_CHECKPOINT,
    _build,
    _evaluation_agents,
    member_agent,
    member_configs,
    train_population,
)
from minisac.runio import read_csv
from minisac.sac import SACConfig
from minisac.train import (
    EVAL_FIELDS,
    PROGRESS_FIELDS,
    TrainConfig,
    evaluate,
    load_agent,
    snapshot_steps,
)

REPO = Path(__file__).resolve().parents[1]


def tiny(out: Path, steps: int = 600, **kw) -> TrainConfig:
    sac = SACConfig(hidden=(16, 16), batch_size=32, learning_starts=200, buffer_size=10_000)
    defaults = {"env_id": "Pendulum-v1", "eval_every": 400, "eval_episodes": 1}
    defaults["checkpoint_every"] = 400
    return TrainConfig(steps=steps, out=str(out), sac=sac, **defaults | kw)


def rows(path: Path) -> list[dict]:
    with path.open() as f:
        return [{k: v for k, v in r.items() if k != "time_s"} for r in csv.DictReader(f)]


def test_evaluation_agents_are_built_once_and_then_act_as_freshly_built_members(tmp_path):
    """An evaluation reloads the agents the first one built: they must act bit for bit as
    members built afresh from the population's networks of that step."""
    run = _build(member_configs(tiny(tmp_path / "pop", seed=3), 2), tmp_path / "pop")
    observations = np.random.default_rng(0).normal(size=(20, run.agent.obs_dim)).astype(np.float32)  # fmt: skip

    def actions(agent) -> np.ndarray:  # (20, act_dim), deterministic: tanh(mean)
        return np.stack([agent.act(o, deterministic=True) for o in observations])

    first = _evaluation_agents(run)
    before = [actions(agent) for agent in first]
    with torch.no_grad():
        for parameter in run.agent.actor.parameters():  # as updates would change them
            parameter.add_(0.05 * torch.randn_like(parameter))
    again = _evaluation_agents(run)
    assert [id(agent) for agent in again] == [id(agent) for agent in first]
    for k, reloaded in enumerate(again):
        assert not np.array_equal(actions(reloaded), before[k])  # it holds the new networks
        assert np.array_equal(actions(reloaded), actions(member_agent(run.agent, k)))
    run.close()


def test_members_write_single_run_folders_that_evaluate_reads(tmp_path):
    configs = member_configs(tiny(tmp_path / "pop", seed=3, snapshot_every=300), 2)
    fixed = dataclasses.replace(configs[1].sac, alpha=0.2)  # member 1: α fixed at 0.2
    configs[1] = dataclasses.replace(configs[1], sac=fixed)
    result = train_population(configs, tmp_path / "pop")
    assert result["step"] == 600 and (tmp_path / "pop" / POPULATION_CHECKPOINT).is_file()
    returns, alphas = [], []
    for seed, cfg in zip((3, 4), configs, strict=True):
        run = Path(cfg.out)
        assert run == tmp_path / "pop" / f"seed_{seed}"
        for name in ("config.json", "COMMAND.txt", "progress.csv", "eval.csv", "checkpoint.pt"):
            assert (run / name).is_file(), name
        with (run / "progress.csv").open() as f:
            assert next(csv.reader(f)) == PROGRESS_FIELDS
        progress, evals = read_csv(run / "progress.csv"), read_csv(run / "eval.csv")
        assert progress["step"].tolist() == [200.0, 400.0, 600.0]  # Pendulum: 200-step episodes
        assert list(evals) == EVAL_FIELDS and evals["step"].tolist() == [400.0, 600.0]
        again = evaluate(run, episodes=1)  # the member's checkpoint.pt, as for a single run
        assert again["mean_return"] == evals["mean_return"][-1]
        assert snapshot_steps(run) == [300, 600]
        at_600, _ = load_agent(run, step=600)  # a snapshot, as a single run's
        final, _ = load_agent(run)
        assert all(
            torch.equal(a, b)
            for a, b in zip(at_600.actor.parameters(), final.actor.parameters(), strict=True)
        )
        returns.append(progress["episode_return"].tolist())
        recorded = json.loads((run / "config.json").read_text())
        assert recorded["seed"] == seed and recorded["population"]["size"] == 2
        alphas.append((recorded["sac"]["alpha"], progress["alpha"][1:].tolist()))
    assert returns[0] != returns[1]  # two seeds, two runs
    assert alphas[0][0] == "auto" and len(set(alphas[0][1])) == 2  # α tuned: it moves
    assert alphas[1] == (0.2, [pytest.approx(0.2, rel=1e-5)] * 2)  # fixed, and logged so


def test_a_population_that_never_leaves_its_warm_up_says_so(tmp_path):
    configs = member_configs(tiny(tmp_path / "pop", steps=150, eval_every=0), 2)
    with pytest.warns(UserWarning, match="learns nothing"):
        train_population(configs, tmp_path / "pop")


def test_members_that_cannot_share_a_loop_are_refused(tmp_path):
    a, b = tiny(tmp_path / "a"), tiny(tmp_path / "b", steps=800)
    with pytest.raises(ValueError, match="share steps"):
        train_population([a, b], tmp_path / "pop")
    with pytest.raises(ValueError, match="same out folder"):
        train_population([a, tiny(tmp_path / "a", seed=1)], tmp_path / "pop")
    with pytest.raises(ValueError, match="without HER"):
        train_population([tiny(tmp_path / "a", her=True)], tmp_path / "pop")
    with pytest.raises(ValueError, match="does not exist"):
        train_population([a], tmp_path / "pop", resume=True)
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "checkpoint.pt").write_bytes(b"a single run's")
    with pytest.raises(ValueError, match="already holds a run"):
        train_population([a], tmp_path / "pop")
    assert (tmp_path / "a" / "checkpoint.pt").read_bytes() == b"a single run's"


def test_on_episodes_end_sees_each_members_new_progress_row_and_leaves_the_run_unchanged(
    tmp_path,
):
    """The live-plot hook: called at every episode end (Pendulum: every 200 steps), after the
    rows are written; a hook that only reads leaves every row as a run without it writes."""
    train_population(member_configs(tiny(tmp_path / "a"), 2), tmp_path / "a")
    configs = member_configs(tiny(tmp_path / "b"), 2)
    seen = []

    def read_progress(step: int) -> None:
        seen.append(
            (step, [read_csv(Path(c.out) / "progress.csv")["step"].tolist() for c in configs])
        )

    train_population(configs, tmp_path / "b", on_episodes_end=read_progress)
    assert [step for step, _ in seen] == [200, 400, 600]
    for step, member_steps in seen:
        expected = [float(s) for s in range(200, step + 1, 200)]
        assert member_steps == [expected, expected], f"at step {step}"
    for cfg in configs:
        a, b = tmp_path / "a" / Path(cfg.out).name, Path(cfg.out)
        for name in ("progress.csv", "eval.csv"):
            assert rows(a / name) == rows(b / name), f"{b.name}: {name} differs"


def test_a_stop_request_checkpoints_and_the_resumed_population_continues_exactly(tmp_path):
    """A sweep's stop request (stop_requested) stops mid-episode at step 500 with a checkpoint;
    resuming gives the rows and networks of the uninterrupted population."""
    train_population(member_configs(tiny(tmp_path / "a", steps=1000), 2), tmp_path / "a")
    configs = member_configs(tiny(tmp_path / "b", steps=1000), 2)
    calls = []

    def after_500_steps() -> bool:
        calls.append(1)
        return len(calls) >= 500

    stopped = train_population(configs, tmp_path / "b", stop_requested=after_500_steps)
    assert (stopped["status"], stopped["step"]) == ("interrupted", 500)
    assert train_population(configs, tmp_path / "b", resume=True)["status"] == "finished"
    for cfg in configs:
        a, b = tmp_path / "a" / Path(cfg.out).name, Path(cfg.out)
        for name in ("progress.csv", "eval.csv"):
            assert rows(a / name) == rows(b / name), f"{b.name}: {name} differs"
        agent_a, _ = load_agent(a)
        agent_b, _ = load_agent(b)
        for p, q in zip(agent_a.critic.parameters(), agent_b.critic.parameters(), strict=True):
            assert torch.equal(p, q)


def test_a_maze_population_checkpoints_where_every_episode_ends_and_resumes_exactly(tmp_path):
    """PointMaze's env pickles its constructor's arguments only (EzPickle), so it is saved by
    its generators at a step where every member's episode ends (UMaze: 300-step episodes): a
    stop asked for at step 250 takes effect at step 300, and the resumed population matches
    the uninterrupted one."""
    maze = {"env_id": "PointMaze_UMaze-v3", "steps": 700, "checkpoint_every": 250}
    train_population(member_configs(tiny(tmp_path / "a", **maze), 2), tmp_path / "a")
    configs = member_configs(tiny(tmp_path / "b", **maze), 2)
    calls = []

    def from_step_250() -> bool:
        calls.append(1)
        return len(calls) >= 250

    stopped = train_population(configs, tmp_path / "b", stop_requested=from_step_250)
    assert (stopped["status"], stopped["step"]) == ("interrupted", 300)
    train_population(configs, tmp_path / "b", resume=True)
    for cfg in configs:
        a, b = tmp_path / "a" / Path(cfg.out).name, Path(cfg.out)
        for name in ("progress.csv", "eval.csv"):
            assert rows(a / name) == rows(b / name), f"{b.name}: {name} differs"
        success = read_csv(b / "progress.csv")["success"]  # logged, as a single run logs it
        assert len(success) == 2 and set(success.tolist()) <= {0.0, 1.0}


def _command(out: Path, *extra: str) -> list[str]:
    return [
        sys.executable, "-m", "minisac", "train", "--population", "3", "--env", "Pendulum-v1",
        "--steps", "1000", "--seed", "5", "--out", str(out), "--hidden", "16", "16",
        "--batch-size", "32", "--learning-starts", "200", "--checkpoint-every", "300",
        "--eval-every", "500", "--eval-episodes", "1", "--threads", "1", "--no-progress", *extra,
    ]  # fmt: skip


ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


@pytest.fixture(scope="module")
def straight_population(tmp_path_factory) -> Path:
    """The uninterrupted population of _command (seeds 5, 6, 7), run once for both tests."""
    out = tmp_path_factory.mktemp("straight") / "a"
    straight = subprocess.run(_command(out), capture_output=True, text=True, env=ENV)
    assert straight.returncode == 0, straight.stderr
    return out


def _interrupt_while_held(tmp_path: Path, how: signal.Signals) -> None:
    """Start the population in tmp_path/b, hold it just after its checkpoint at step 300
    (mid-episode: Pendulum's episodes end at multiples of 200), send ``how``, and wait for the
    process to end: SIGKILL kills it there; SIGINT asks it to stop: released, it stops at the
    next step with a checkpoint (301) and exits with 130."""
    gate = Gate(tmp_path / "gate")
    gate.hold("checkpoint", 300)
    log = tmp_path / "b.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            _command(tmp_path / "b"),
            stdout=out,
            stderr=subprocess.STDOUT,
            env={**ENV, **gate.env()},
        )
        try:
            (marker,) = gate.wait("checkpoint", 300, process=proc, log=log)
            assert marker["pid"] == proc.pid and marker["run"] == "b"
            proc.send_signal(how)
            if how == signal.SIGINT:
                gate.release("checkpoint", 300)
            expected = -signal.SIGKILL if how == signal.SIGKILL else 130
            assert proc.wait(timeout=120) == expected, log.read_text()
        finally:
            gate.release_all()
            if proc.poll() is None:
                proc.kill()


@pytest.mark.interrupts
@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_a_population_interrupted_while_held_at_a_checkpoint_resumes_bit_identically(
    tmp_path, straight_population, how
):
    """The interruption lands while the run is held by the fault gate (minisac.faults), so
    where it stops does not depend on the machine's speed. The resumed population's CSVs,
    member checkpoints and population checkpoint equal the uninterrupted run's (only time_s
    differs)."""
    _interrupt_while_held(tmp_path, how)
    partial = read_csv(tmp_path / "b" / "seed_5" / "progress.csv")
    assert partial["step"].max() == 200
    assert not (tmp_path / "b" / "seed_5" / "checkpoint.pt").exists()
    resumed = subprocess.run(
        _command(tmp_path / "b", "--resume"), capture_output=True, text=True, env=ENV
    )
    assert resumed.returncode == 0, resumed.stderr
    for seed in (5, 6, 7):
        a, b = straight_population / f"seed_{seed}", tmp_path / "b" / f"seed_{seed}"
        for name in ("progress.csv", "eval.csv"):
            assert rows(a / name) == rows(b / name), f"seed {seed}: {name} differs"
        assert len(rows(a / "progress.csv")) == 5 and len(rows(a / "eval.csv")) == 2
        # SIGKILL: from the held checkpoint; SIGINT: the stop is seen after step 300's
        # checkpoint, so the population stops with one at step 301
        resumed_at = 300 if how == signal.SIGKILL else 301
        assert f"resumed at step {resumed_at}" in (b / "COMMAND.txt").read_text()
        state_a = torch.load(a / "checkpoint.pt", weights_only=False)["agent"]
        state_b = torch.load(b / "checkpoint.pt", weights_only=False)["agent"]
        for part in ("actor", "critic", "critic_target"):
            for name, value in state_a[part].items():
                assert torch.equal(value, state_b[part][name]), f"seed {seed}: {part}.{name}"
    full_a = torch.load(straight_population / POPULATION_CHECKPOINT, weights_only=False)
    full_b = torch.load(tmp_path / "b" / POPULATION_CHECKPOINT, weights_only=False)
    assert full_a["step"] == full_b["step"] == 1000
    for name, value in full_a["agent"]["critic_optimizer"].items():
        if name != "step":
            assert all(
                torch.equal(x, y)
                for x, y in zip(value, full_b["agent"]["critic_optimizer"][name], strict=True)
            )
    assert torch.equal(full_a["agent"]["log_alpha"], full_b["agent"]["log_alpha"])


def test_every_member_of_a_small_population_passes_the_single_run_pendulum_threshold(tmp_path):
    """3 members × 64×64 (the sweeps' size), the shipped single runs' other settings
    (learning_starts 1000, batch 256, evaluations of 10 episodes every 2000 steps)."""
    sac = SACConfig(hidden=(64, 64), learning_starts=1000)
    base = TrainConfig(
        env_id="Pendulum-v1", steps=20_000, seed=0, out=str(tmp_path / "pop"), eval_every=2000,
        eval_episodes=10, checkpoint_every=20_000, sac=sac,
    )  # fmt: skip
    configs = member_configs(base, 3)
    train_population(configs, tmp_path / "pop")
    for cfg in configs:
        evals = read_csv(Path(cfg.out) / "eval.csv")
        best = evals["mean_return"].max()
        at = int(evals["step"][evals["mean_return"].argmax()])
        print(f"seed {cfg.seed}: best evaluation {best:.1f} at step {at}")  # for the record
        assert best >= -200.0, f"seed {cfg.seed}: best evaluation {best:.1f} < -200 by 20000 steps"
