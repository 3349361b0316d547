"""Helpers for the tests that run `minisac sweep` as a command and interrupt it."""

from __future__ import annotations

import csv
import json
import os
import secrets
import signal
import subprocess
import sys
import time
from pathlib import Path

from minisac.faults import Gate, wait_until

# Small Pendulum runs with an exact resume (save_buffer): four episodes of 200 steps each.
STEPS = 800
BASE = {
    "learning_starts": 200,
    "eval_every": 400,
    "eval_episodes": 1,
    "checkpoint_every": 200,
    "hidden": [32, 32],
    "batch_size": 32,
    "buffer_size": 1000,
    "save_buffer": True,
}


def write_spec(path: Path, out: Path, seeds: list[int], grid: dict, steps: int = STEPS) -> Path:
    """A TOML sweep spec of small Pendulum runs (``steps`` each) writing to ``out``."""
    lines = [
        'name = "stop"',
        'env = "Pendulum-v1"',
        f"steps = {steps}",
        f"seeds = {json.dumps(seeds)}",
        f"out = {json.dumps(str(out))}",
        "[base]",
        *(f"{k} = {json.dumps(v)}" for k, v in BASE.items()),
        "[grid]",
        *(f"{k} = {json.dumps(v)}" for k, v in grid.items()),
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


# Ray 2.61 starts a cluster with token authentication unless told otherwise, and `ray start
# --head` refuses without a token; every node and client of one test cluster shares this one,
# as `ray get-auth-token --generate` would make it (secrets.token_hex(32)).
RAY_TOKEN = secrets.token_hex(32)


def environment(gate: Gate | None = None) -> dict:
    """The environment of the sweep commands and the Ray nodes the tests start; with ``gate``,
    the runs report to that fault-injection gate (:mod:`minisac.faults`)."""
    return {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "RAY_USAGE_STATS_ENABLED": "0",
        "RAY_AUTH_TOKEN": RAY_TOKEN,
        **(gate.env() if gate is not None else {}),
    }


def start_sweep(spec: Path, log: Path, *options: str, gate: Gate | None = None) -> subprocess.Popen:
    """`python -m minisac sweep SPEC OPTIONS` in a session of its own, as a terminal runs it;
    its cwd is the spec's folder (not the repository, so Ray ships minisac with the job)."""
    command = [sys.executable, "-m", "minisac", "sweep", str(spec), *options]
    with log.open("a") as out:
        return subprocess.Popen(
            command,
            cwd=spec.parent,
            env=environment(gate),
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


# The bound on a whole sweep of these small runs (seconds each on this machine): only against a
# hang, never a race, since the tests act on held runs (minisac.faults), not on the clock.
SWEEP_TIMEOUT_S = 900


def run_sweep_command(spec: Path, log: Path, *options: str) -> int:
    """Run the sweep to its end; its exit status."""
    process = start_sweep(spec, log, *options)
    return process.wait(timeout=SWEEP_TIMEOUT_S)


def press_ctrl_c(process: subprocess.Popen) -> None:
    """SIGINT to the sweep's process group, as Ctrl-C in its terminal."""
    os.killpg(process.pid, signal.SIGINT)


def exit_status(process: subprocess.Popen) -> tuple[int, float]:
    """Wait for the process to exit: (exit status, seconds waited)."""
    t0 = time.monotonic()
    status = process.wait(timeout=SWEEP_TIMEOUT_S)
    return status, time.monotonic() - t0


def wait_for(condition, what: str, process=None, log: Path | None = None, timeout: float = 900):
    """Poll ``condition()`` until it is truthy (its value); fails as soon as ``process`` has
    exited (with ``log``), and after ``timeout`` seconds only against a hang."""
    return wait_until(condition, what, process=process, log=log, timeout=timeout)


def progress_without_time(run_dir: Path) -> list[dict]:
    """progress.csv's rows without the wall-clock column, the only one allowed to differ."""
    with (run_dir / "progress.csv").open() as f:
        return [{k: v for k, v in row.items() if k != "time_s"} for row in csv.DictReader(f)]


def progress_steps(run_dir: Path) -> int:
    """The step of progress.csv's last row (0: none)."""
    path = run_dir / "progress.csv"
    if not path.exists():
        return 0
    with path.open() as f:
        steps = [int(row["step"]) for row in csv.DictReader(f)]
    return steps[-1] if steps else 0


def last_eval_step(run_dir: Path) -> int:
    path = run_dir / "eval.csv"
    if not path.exists():
        return 0
    with path.open() as f:
        steps = [int(row["step"]) for row in csv.DictReader(f)]
    return steps[-1] if steps else 0


def resume_lines(run_dir: Path) -> list[str]:
    path = run_dir / "COMMAND.txt"
    if not path.exists():
        return []
    return [line for line in path.read_text().splitlines() if line.startswith("resumed at step")]
