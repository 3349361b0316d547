"""Run folders on disk: the files a training run writes, and reading them back.

A run folder holds::

    config.json      every setting, package version, git commit (and git_dirty: whether the
                     package's code differed from it), command line, date, machine
    COMMAND.txt      the command line, seed, git commit (marked "with uncommitted changes" when
                     git_dirty) and date, for people (a line per resume)
    progress.csv     one row per finished training episode
    eval.csv         one row per evaluation
    checkpoint.pt    agent + optimisers + RNG states + counters (written at episode ends)
    buffer.pt        the replay buffer, only with ``save_buffer=True``
    snapshots/       step_0010000.pt, ...: the agent's networks every ``snapshot_every`` steps

This module knows file names and formats only; what goes into a checkpoint or a CSV row is the
trainer's business (:mod:`minisac.train`). Checkpoints are written atomically (to a temporary
file, then renamed), so an interrupted write never leaves a half-written ``checkpoint.pt``.
"""

from __future__ import annotations

import csv
import datetime
import importlib.metadata
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path
from typing import IO, Any

import numpy as np
import torch

from minisac.machine import machine_info

CHECKPOINT = "checkpoint.pt"
BUFFER = "buffer.pt"


# ----------------------------------------------------------------------------------------------
# Provenance: what made a run
# ----------------------------------------------------------------------------------------------
def package_version() -> str | None:
    """The installed minisac version (None when run from a tree that is not installed)."""
    try:
        return importlib.metadata.version("minisac")
    except importlib.metadata.PackageNotFoundError:
        return None


PACKAGE_ROOT = Path(__file__).resolve().parent.parent
CODE_PATHS = ("minisac", "pyproject.toml")  # the code a run's provenance vouches for
TEMPORARY_SUFFIX = ".tmp"  # atomic_save's half-written files; syncs and copies leave them out
UNCOMMITTED = " (with uncommitted changes)"  # after a commit that does not name the code that ran


def _git(*args: str) -> str | None:
    """``git args`` in the checkout minisac is imported from: its stdout, or None on failure."""
    try:
        out = subprocess.run(
            ["git", *args], cwd=PACKAGE_ROOT, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def git_commit() -> str | None:
    """The commit of the checkout minisac is imported from (None outside a git checkout).

    It names the code that ran only if :func:`git_dirty` is False.
    """
    return _git("rev-parse", "HEAD") or None


def git_dirty() -> bool | None:
    """Whether the package's code (``CODE_PATHS``) differs from :func:`git_commit`.

    Modified, staged and untracked files all count. None outside a git checkout.
    """
    status = _git("status", "--porcelain", "--", *CODE_PATHS)
    return None if status is None else bool(status)


def git_description() -> str:
    """The commit for a provenance line, marked when the code that ran was not committed."""
    commit = git_commit()
    if commit is None:
        return "unknown"
    return commit + UNCOMMITTED if git_dirty() else commit


def config_record(settings: dict, command: list[str] | None) -> dict:
    """What ``config.json`` holds: ``settings`` plus versions, commit, command, date and machine.

    ``command`` defaults to ``sys.argv``. Call it after the run has set its torch threads, so
    that ``machine.torch_threads`` is the count the run uses.
    """
    return {
        **settings,
        "minisac_version": package_version(),
        "torch_version": torch.__version__,
        "git_commit": git_commit(),
        "git_dirty": git_dirty(),  # True: the code that ran is not the commit's
        "command": command if command is not None else sys.argv,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": machine_info(),
    }


def write_config(run_dir: Path, record: dict) -> None:
    """Write ``run_dir/config.json`` (replaced on every resume: it describes the last session)."""
    with (run_dir / "config.json").open("w") as f:
        json.dump(record, f, indent=2, default=str)


def write_command_file(
    path: Path, record: dict, resumed_at: int | None, buffer_restored: bool = False
) -> None:
    """COMMAND.txt: how the run was made, for a person reading results/ (config.json has all).

    A fresh run writes four lines (command, seed, git commit, date). A resume
    (``resumed_at`` is its step) appends one line that also says whether the replay buffer
    came back with it.
    """
    lines = [
        shlex.join(str(part) for part in record["command"]),
        f"seed: {record['seed']}",
        f"git commit: {record['git_commit']}" + (UNCOMMITTED if record.get("git_dirty") else ""),
        f"date: {record['date']}",
    ]
    if resumed_at is None or not path.exists():
        path.write_text("\n".join(lines) + "\n")
    else:
        with path.open("a") as f:
            buffer = "buffer: restored" if buffer_restored else "buffer: empty (none saved)"
            f.write(f"resumed at step {resumed_at}: " + "; ".join([*lines, buffer]) + "\n")


# ----------------------------------------------------------------------------------------------
# Checkpoints and snapshots
# ----------------------------------------------------------------------------------------------
def atomic_save(obj: Any, path: Path) -> None:
    """``torch.save`` to ``path`` through a temporary file, so ``path`` is never half-written."""
    tmp = path.with_suffix(path.suffix + TEMPORARY_SUFFIX)
    torch.save(obj, tmp)
    os.replace(tmp, path)


def snapshot_path(run_dir: str | Path, step: int) -> Path:
    """Where the snapshot of ``run_dir`` at ``step`` lives (``snapshot_every`` runs only)."""
    return Path(run_dir) / "snapshots" / f"step_{step:07d}.pt"


def snapshot_steps(run_dir: str | Path) -> list[int]:
    """The steps at which ``run_dir`` holds snapshots, in increasing order."""
    return sorted(int(p.stem.removeprefix("step_")) for p in Path(run_dir).glob("snapshots/*.pt"))


def files_to_strip(root: str | Path) -> list[Path]:
    """Every agent snapshot (``snapshots/step_*.pt``) and ``checkpoint.pt`` under ``root``."""
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"{root} is not a folder; give a run folder or a folder of runs.")
    return sorted([*root.rglob("snapshots/step_*.pt"), *root.rglob("checkpoint.pt")])


def strip_optimizer_states(path: str | Path) -> bool:
    """Drop the agent's optimiser states (its ``*_optimizer`` entries) from one file, in place.

    The networks, log α and everything else are copied unchanged (bit for bit), so acting,
    evaluating and querying the critic give the same numbers, and the file shrinks to a little
    under half: it keeps the actor, the twin critic and its target (a + 2c numbers, for a
    actor and c critic parameters) of the 3a + 4c a full one holds with Adam's two moments of
    the actor and the critic (0.45 for the Pendulum networks and for HumanoidStandup's;
    tests/test_train.py). With τ = 1 there is no target, so less is kept. A stripped
    ``checkpoint.pt`` still resumes: ``train --resume`` warns that Adam restarts from zero.
    Returns False (and leaves the file alone) when there was nothing to drop.
    """
    path = Path(path)
    state = torch.load(path, weights_only=False)
    if not isinstance(state, dict) or not isinstance(state.get("agent"), dict):
        raise ValueError(
            f"{path} is not a minisac snapshot or checkpoint (no 'agent' state in it); "
            "strip only the files that `minisac train` wrote."
        )
    if not any(key.endswith("_optimizer") for key in state["agent"]):
        return False
    state["agent"] = {k: v for k, v in state["agent"].items() if not k.endswith("_optimizer")}
    atomic_save(state, path)
    return True


# ----------------------------------------------------------------------------------------------
# CSV logs
# ----------------------------------------------------------------------------------------------
class CsvLog:
    """An append-only CSV with a fixed header; each row is flushed as it is written.

    Floats are written with ``repr``, so reading them back gives the same float exactly.
    """

    def __init__(self, path: Path, fields: list[str]) -> None:
        new = not path.exists()
        self.file: IO[str] = path.open("a", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=fields)
        if new:
            self.writer.writeheader()

    def write(self, row: dict) -> None:
        self.writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def truncate_csv(path: Path, fields: list[str], max_step: int) -> None:
    """Keep the header and the rows with ``step <= max_step`` (used when resuming)."""
    rows = []
    if path.exists():
        with path.open() as f:
            rows = [r for r in csv.DictReader(f) if int(r["step"]) <= max_step]
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """A CSV written by the trainer as a dict of float arrays (empty cells -> nan)."""
    with Path(path).open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    return {
        k: np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows])
        for k in rows[0]
    }


# ----------------------------------------------------------------------------------------------
# Finding the shipped runs
# ----------------------------------------------------------------------------------------------
def find_results_dir(start: str | Path | None = None) -> Path:
    """The course's ``results/`` folder: the nearest one in ``start`` (default: cwd) or above.

    Notebooks run in ``notebooks/``, so this finds ``results/`` beside it, in a clone of the
    course or in any copy of it.
    """
    start = Path.cwd() if start is None else Path(start)
    for folder in [start, *start.resolve().parents]:
        if (folder / "results").is_dir():
            return folder / "results"
    raise FileNotFoundError(
        f"no results/ folder in {start} or above it: open the notebook from the course's "
        f"notebooks/ folder (the shipped runs live in results/ beside it)."
    )
