"""Sweeps: a grid of settings × seeds, each run an ordinary ``minisac train`` run folder.

A sweep is described by a small spec file, TOML (preferred) or JSON::

    name = "pendulum_alpha"
    env = "Pendulum-v1"
    steps = 20000
    seeds = [0, 1, 2]
    out = "results/sweeps/pendulum_alpha"   # relative paths: from the current directory

    [base]              # settings shared by every run
    learning_starts = 1000
    eval_every = 2000

    [grid]              # the cartesian product of these lists, times the seeds
    alpha = ["auto", 0.0, 0.05, 0.2, 1.0]

Conventions:

* **Settings** are the fields of :class:`~minisac.train.TrainConfig` and
  :class:`~minisac.sac.SACConfig`, plus the train command line's ``lr`` (all three learning
  rates), ``threads`` and ``single_critic``; write them with underscores (``learning_starts``).
  ``progress_bar`` is always off, and ``torch_threads`` defaults to 1, so each run is
  single-threaded.
* **Run names** are ``key=value`` for each grid key, in the spec's order, then the seed:
  ``alpha=0.05__seed=1``. Each run writes ``out/<run name>/`` (see :mod:`minisac.train`).
* **Reruns are incremental.** A run whose ``eval.csv`` reached ``steps`` is skipped, one with a
  checkpoint is resumed (``train(config, resume=True)``), one with logs but no checkpoint
  starts over. If a run folder holds a run with other settings (``steps`` aside), the sweep
  stops before it writes anything.
* **Backends** (:class:`Backend`, what :func:`run_sweep` is given). :class:`LocalBackend` runs
  each run in a worker process of its own (``--workers N``, default one per CPU);
  ``minisac.sweep_ray.RayBackend`` submits one Ray task per run (``num_cpus=1``) to
  ``ray.init(address=...)`` and needs no shared folder. This module never imports
  :mod:`minisac.sweep_ray` (which builds on it): the command line picks the backend. Ray is
  optional (``pip install 'minisac[ray]'``) and imported only when asked for.
* **Ctrl-C** (SIGINT to the sweep) starts no new run and makes every running run stop at the end
  of its episode with a checkpoint; a second Ctrl-C stops the runs at once (their last
  checkpoints remain), a third exits without waiting. The sweep passes each level on to its runs
  through ``train(..., should_stop=...)``, which each run asks after every step. Running the same
  command again continues each run as ``train --resume`` would (exactly, with
  ``save_buffer = true``).
* **Populations** (``--population on``): the runs that start from scratch
  and share a structure (every setting but the seed and the per-member numbers α, τ, γ, target
  entropy, learning rates: :func:`structure_key`) train together as one population in one
  worker (:mod:`minisac.population_train`; one structure is cut into one population per
  worker when there are fewer structures than workers), which writes the same run folders;
  its checkpoint is ``out/populations/<id>/population.pt``. A stopped population resumes exactly
  when the same runs are pending again. On Ray each population is one task (one population per
  CPU of the cluster at most), its checkpoint in the storage (``minisac.sweep_ray``). ``--population off`` (the default) runs every run on
  its own, as before.
* **Failures stay local.** A run that raises is reported at the end (its traceback is in
  ``out/<run name>/error.txt``); the other runs go on.
* **Outputs** of the sweep itself: ``out/sweep.csv`` (one row per run and evaluation, see
  :func:`aggregate`), ``out/spec.toml`` (a verbatim copy of the spec; ``spec.json`` for a JSON
  spec) and ``out/COMMAND.txt`` (one line per invocation: date, git commit, command line).
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import difflib
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import shlex
import shutil
import signal
import sys
import time
import tomllib
import traceback
from collections import Counter
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from minisac.population import MEMBER_SETTINGS, check_shared_structure
from minisac.population_train import (
    POPULATION_CHECKPOINT,
    check_population_configs,
    train_population,
)
from minisac.runio import git_description, read_csv
from minisac.sac import SACConfig, parse_alpha
from minisac.train import STOP_AT_EPISODE_END, STOP_NOW, TrainConfig, train

TOP_LEVEL_KEYS = ["name", "env", "steps", "seeds", "out", "base", "grid"]
EVAL_COLUMNS = ["step", "mean_return", "std_return", "success_rate"]  # copied from eval.csv


class SweepError(ValueError):
    """A spec or a sweep request that cannot run; the message says what to change."""


# ----------------------------------------------------------------------------------------------
# Settings: the names a spec may use and the type each one takes
# ----------------------------------------------------------------------------------------------
class _WrongType(Exception):
    """Raised by a type checker with a description of what it expected."""


def _integer(value):
    if isinstance(value, bool) or not isinstance(value, int):
        raise _WrongType("an integer")
    return value


def _number(value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _WrongType("a number")
    return float(value)  # so that 1 and 1.0 name the same run


def _boolean(value):
    if not isinstance(value, bool):
        raise _WrongType("true or false")
    return value


def _alpha(value):
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise _WrongType("'auto' or a number >= 0")
    try:
        return parse_alpha(value)
    except ValueError:
        raise _WrongType("'auto' or a number >= 0") from None


def _widths(value) -> tuple[int, ...]:
    ok = isinstance(value, list) and value
    if not ok or any(isinstance(w, bool) or not isinstance(w, int) for w in value):
        raise _WrongType("a list of layer widths, e.g. [256, 256]")
    return tuple(value)


def _table(value):
    if not isinstance(value, dict):
        raise _WrongType("a table, e.g. {continuing_task = false}")
    return value


def _one_of(*choices: str) -> Callable:
    def check(value):
        if value not in choices:
            raise _WrongType("one of " + ", ".join(repr(c) for c in choices))
        return value

    return check


SETTINGS: dict[str, Callable] = {
    # TrainConfig
    "her": _boolean,
    "her_k": _integer,
    "eval_every": _integer,
    "eval_episodes": _integer,
    "checkpoint_every": _integer,
    "save_buffer": _boolean,
    "snapshot_every": _integer,
    "torch_threads": _integer,
    "env_kwargs": _table,
    # SACConfig
    "hidden": _widths,
    "actor_lr": _number,
    "critic_lr": _number,
    "alpha_lr": _number,
    "batch_size": _integer,
    "buffer_size": _integer,
    "tau": _number,
    "gamma": _number,
    "updates_per_step": _integer,
    "update_every": _integer,
    "learning_starts": _integer,
    "alpha": _alpha,
    "initial_alpha": _number,
    "target_entropy": _number,
    "n_critics": _integer,
    "device": _one_of("cpu", "cuda"),
    "check_finite": _boolean,
    "precision": _one_of("float32", "bfloat16"),
    # the train command line's names for some of the above
    "lr": _number,
    "threads": _integer,
    "single_critic": _boolean,
}
CLI_NAMES = {  # command-line name -> the fields it sets
    "lr": ("actor_lr", "critic_lr", "alpha_lr"),
    "threads": ("torch_threads",),
    "single_critic": ("n_critics",),
}
SAC_FIELDS = {f.name for f in dataclasses.fields(SACConfig)}


def expand_cli_names(settings: dict) -> dict:
    """Replace the command line's names (``lr``, ``threads``, ``single_critic``) by fields."""
    out = {k: v for k, v in settings.items() if k not in CLI_NAMES}
    if "lr" in settings:
        out.update(actor_lr=settings["lr"], critic_lr=settings["lr"], alpha_lr=settings["lr"])
    if "threads" in settings:
        out["torch_threads"] = settings["threads"]
    if "single_critic" in settings:
        out["n_critics"] = 1 if settings["single_critic"] else 2
    return out


def build_config(env: str, steps: int, seed: int, out: Path, settings: dict) -> TrainConfig:
    """The TrainConfig of one run; raises ValueError (from the configs) for bad values."""
    settings = expand_cli_names(settings)
    sac = SACConfig(**{k: v for k, v in settings.items() if k in SAC_FIELDS})
    rest = {k: v for k, v in settings.items() if k not in SAC_FIELDS}
    return TrainConfig(
        env_id=env, steps=steps, seed=seed, out=str(out), progress_bar=False, sac=sac, **rest
    )


# ----------------------------------------------------------------------------------------------
# The spec: reading and validating it
# ----------------------------------------------------------------------------------------------
@dataclass
class RunPlan:
    """One run of a sweep: its name, its grid values, its seed and its full config."""

    name: str
    grid_values: dict
    seed: int
    config: TrainConfig

    @property
    def run_dir(self) -> Path:
        return Path(self.config.out)


@dataclass
class Sweep:
    """A validated spec and the runs it stands for, in order (grid combinations, then seeds)."""

    name: str
    env: str
    steps: int
    seeds: list[int]
    out: Path
    base: dict
    grid: dict
    spec_path: Path
    runs: list[RunPlan]


def read_spec_file(path: Path) -> dict:
    """The spec as a dict, from a ``.toml`` or ``.json`` file."""
    if not path.is_file():
        raise SweepError(f"{path}: no such spec file.")
    text = path.read_text()
    if path.suffix == ".toml":
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise SweepError(f"{path} is not valid TOML: {err}.") from None
    if path.suffix == ".json":
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as err:
            raise SweepError(f"{path} is not valid JSON: {err}.") from None
        if not isinstance(raw, dict):
            raise SweepError(f"{path} must hold a JSON object, like the TOML spec's keys.")
        return raw
    raise SweepError(f"{path}: a sweep spec must end in .toml or .json.")


def _suggestion(key: str, known: list[str]) -> str:
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    return f" Did you mean {close[0]!r}?" if close else ""


def _unknown_setting(table: str, key: str) -> str:
    if key == "seed":
        return f"[{table}] seed: give the seeds at the top level, e.g. seeds = [0, 1, 2]."
    if key in TOP_LEVEL_KEYS:
        return (
            f"[{table}] {key}: {key!r} is a top-level key. In TOML, top-level keys must come "
            f"before the first [table]."
        )
    return (
        f"[{table}] unknown setting {key!r}.{_suggestion(key, list(SETTINGS))} "
        f"Settings are TrainConfig/SACConfig fields, written with underscores."
    )


def _check_base(base: dict, problems: list[str]) -> dict:
    """``[base]``: known names with values of the right type (normalised)."""
    checked = {}
    for key, value in base.items():
        if key not in SETTINGS:
            problems.append(_unknown_setting("base", key))
            continue
        try:
            checked[key] = SETTINGS[key](value)
        except _WrongType as err:
            problems.append(f"[base] {key} must be {err}, got {value!r}.")
    return checked


def _check_grid(grid: dict, problems: list[str]) -> dict:
    """``[grid]``: each key a non-empty list of values of the setting's type."""
    checked = {}
    for key, values in grid.items():
        if key not in SETTINGS:
            problems.append(_unknown_setting("grid", key))
            continue
        if not isinstance(values, list):
            problems.append(
                f"[grid] {key} must be a list of values, e.g. {key} = [{values!r}]; a single "
                f"value shared by every run belongs in [base]."
            )
            continue
        if not values:
            problems.append(f"[grid] {key} is empty; give it at least one value.")
            continue
        column = []
        for i, value in enumerate(values):
            try:
                column.append(SETTINGS[key](value))
            except _WrongType as err:
                problems.append(f"[grid] {key}[{i}] must be {err}, got {value!r}.")
        checked[key] = column
    return checked


def _check_cli_names(keys: list[str], problems: list[str]) -> None:
    """A command-line name and a field it sets must not both appear (``lr`` and ``actor_lr``)."""
    for cli_name, fields in CLI_NAMES.items():
        clash = [f for f in fields if f in keys]
        if cli_name in keys and clash:
            problems.append(
                f"{cli_name!r} sets {', '.join(fields)}, and the spec also sets "
                f"{', '.join(clash)}; keep one of them."
            )


def _check_top_level(raw: dict, spec_path: Path, problems: list[str]) -> dict:
    """name, env, steps, seeds, out: present where required, of the right type."""
    for key in raw:
        if key not in TOP_LEVEL_KEYS:
            hint = _suggestion(key, TOP_LEVEL_KEYS)
            if key in SETTINGS and not hint:
                hint = " Settings go in [base] (shared) or [grid] (varied)."
            problems.append(f"unknown top-level key {key!r}.{hint}")
    name = raw.get("name", spec_path.stem)
    if not isinstance(name, str) or not name:
        problems.append(f"name must be a non-empty string, got {name!r}.")
    env = raw.get("env")
    if not isinstance(env, str):
        problems.append(
            f'env must name a Gymnasium environment, e.g. env = "Pendulum-v1"; got {env!r}.'
        )
    steps = raw.get("steps")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        problems.append(f"steps must be a positive integer, e.g. steps = 20000; got {steps!r}.")
    seeds = raw.get("seeds", [0])
    if (
        not isinstance(seeds, list)
        or not seeds
        or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds)
    ):
        problems.append(
            f"seeds must be a non-empty list of integers >= 0, e.g. [0, 1, 2]; got {seeds!r}."
        )
    out = raw.get("out", f"results/sweeps/{name}")
    if not isinstance(out, str) or not out:
        problems.append(f"out must be a folder path, got {out!r}.")
    for table in ("base", "grid"):
        if not isinstance(raw.get(table, {}), dict):
            problems.append(f"{table} must be a table ([{table}] in TOML).")
    return {"name": name, "env": env, "steps": steps, "seeds": seeds, "out": out}


def format_value(value) -> str:
    """A grid value as it appears in run names and in sweep.csv: ``0.05``, ``auto``,
    ``true``, ``64-64`` (hidden widths), ``key-value+key-value`` (a table)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "-".join(format_value(v) for v in value)
    if isinstance(value, dict):
        return "+".join(f"{k}-{format_value(v)}" for k, v in value.items())
    return str(value)


def run_name(grid_values: dict, seed: int) -> str:
    """``key=value`` for each grid key in order, then ``seed=N``, joined by ``__``.

    Characters other than letters, digits and ``.=+-`` become ``_``, so that a name is always
    a safe folder name.
    """
    parts = [f"{k}={format_value(v)}" for k, v in grid_values.items()] + [f"seed={seed}"]
    name = "__".join(parts)
    return "".join(c if c.isalnum() or c in ".=+-_" else "_" for c in name)


def plan_runs(top: dict, base: dict, grid: dict, problems: list[str]) -> list[RunPlan]:
    """Every grid combination times every seed, with its config (checked by the configs)."""
    out = Path(top["out"]).absolute()  # Ray workers may start in another folder
    runs, seen = [], set()
    for combination in itertools.product(*grid.values()):
        grid_values = dict(zip(grid, combination, strict=True))
        for seed in top["seeds"]:
            name = run_name(grid_values, seed)
            if name in seen:
                problems.append(
                    f"duplicate run name {name!r}: a grid list or seeds holds the same value "
                    f"twice (1 and 1.0 count as the same number)."
                )
                continue
            seen.add(name)
            try:
                config = build_config(
                    top["env"], top["steps"], seed, out / name, {**base, **grid_values}
                )
            except (ValueError, TypeError) as err:
                problems.append(f"run {name}: {err}")
                return runs  # the same mistake would repeat in every run
            runs.append(RunPlan(name, grid_values, seed, config))
    return runs


def _raise_problems(spec_path: Path, problems: list[str]) -> None:
    if problems:
        listed = "\n".join(f"  - {p}" for p in problems)
        raise SweepError(f"{spec_path} has {len(problems)} problem(s):\n{listed}")


def load_spec(path: str | Path) -> Sweep:
    """Read and validate a sweep spec; raises SweepError listing every problem found."""
    spec_path = Path(path)
    raw = read_spec_file(spec_path)
    problems: list[str] = []
    top = _check_top_level(raw, spec_path, problems)
    base = raw.get("base", {}) if isinstance(raw.get("base", {}), dict) else {}
    grid = raw.get("grid", {}) if isinstance(raw.get("grid", {}), dict) else {}
    base = _check_base(base, problems)
    grid = _check_grid(grid, problems)
    for key in sorted(set(base) & set(grid)):
        problems.append(f"{key} is in both [base] and [grid]; keep it in one of them.")
    _check_cli_names([*base, *grid], problems)
    _raise_problems(spec_path, problems)
    runs = plan_runs(top, base, grid, problems)
    _raise_problems(spec_path, problems)
    top["out"] = Path(top["out"]).absolute()
    return Sweep(spec_path=spec_path, base=base, grid=grid, runs=runs, **top)


# ----------------------------------------------------------------------------------------------
# The state of a run folder
# ----------------------------------------------------------------------------------------------
IGNORED_WHEN_COMPARING = {"steps", "out", "progress_bar", "torch_threads"}
# Settings added after runs were recorded: a config.json without one was made with this value.
ADDED_SETTINGS = {"sac.update_every": 1}


def _differences(recorded: dict, planned: dict, prefix: str = "") -> list[str]:
    """``key: recorded -> planned`` for each setting that differs (nested dicts flattened)."""
    found = []
    for key, want in planned.items():
        if not prefix and key in IGNORED_WHEN_COMPARING:
            continue
        have = recorded.get(key, ADDED_SETTINGS.get(f"{prefix}{key}"))
        if isinstance(want, dict) and isinstance(have, dict) and key != "env_kwargs":
            found += _differences(have, want, f"{prefix}{key}.")
        elif have != want:
            found.append(f"{prefix}{key}: {have!r} in the folder, {want!r} in the spec")
    return found


def settings_conflict(plan: RunPlan) -> str | None:
    """Why the run folder cannot be continued with this plan's settings (None: it can).

    ``steps`` may differ: a finished run is extended by raising ``steps``.
    """
    path = plan.run_dir / "config.json"
    if not path.exists():
        return None
    recorded = json.loads(path.read_text())
    planned = json.loads(json.dumps(plan.config.to_dict(), default=str))
    found = _differences(recorded, planned)
    if not found:
        return None
    return (
        f"{plan.run_dir} holds a run with other settings ({'; '.join(found)}); delete the "
        f"folder or change out in the spec."
    )


def refuse_conflicts(sweep: Sweep) -> None:
    """Stop before anything is written when ``out`` holds runs with other settings (most
    likely another sweep's): they would be mixed with this one's in sweep.csv."""
    conflicts = [c for c in map(settings_conflict, sweep.runs) if c]
    if conflicts:
        listed = "\n".join(f"  - {c}" for c in conflicts)
        raise SweepError(f"{len(conflicts)} run folder(s) cannot be continued:\n{listed}")


def last_eval_step(run_dir: Path) -> int | None:
    """The step of the last row of ``eval.csv`` (None: no evaluation yet)."""
    path = run_dir / "eval.csv"
    steps = read_csv(path).get("step") if path.exists() else None
    return None if steps is None or len(steps) == 0 else int(steps[-1])


def run_state(plan: RunPlan) -> str:
    """``done`` (eval.csv reached steps), ``resume`` (a checkpoint), ``restart`` (logs but no
    checkpoint: the run starts over), ``new`` (nothing yet) or ``conflict`` (other settings)."""
    if settings_conflict(plan):
        return "conflict"
    last = last_eval_step(plan.run_dir)
    if last is not None and last >= plan.config.steps:
        return "done"
    if (plan.run_dir / "checkpoint.pt").exists():
        return "resume"
    if (plan.run_dir / "progress.csv").exists():
        return "restart"
    return "new"


# ----------------------------------------------------------------------------------------------
# Running one run (inside a worker process or a Ray task)
# ----------------------------------------------------------------------------------------------
# The stop levels are train's (STOP_AT_EPISODE_END: the sweep's first Ctrl-C, STOP_NOW: its
# second; a third exits without waiting for the runs).
POLL_S = 0.2  # how often the sweep looks for ended runs and a new Ctrl-C


@dataclass
class RunOutcome:
    """What became of one run: ``finished``, ``skipped`` (was done), ``interrupted`` (stopped
    with its checkpoint: a rerun resumes it), ``not started`` (the sweep was stopped first) or
    ``failed`` (``error`` says why). ``node`` says where it ran (Ray only)."""

    name: str
    status: str
    seconds: float = 0.0
    final_return: float | None = None
    error: str | None = None
    node: str | None = None

    def describe(self) -> str:
        if self.status == "failed":
            return f"{self.name}: FAILED: {self.error}"
        if self.status == "skipped":
            return f"{self.name}: already finished, skipped"
        if self.status == "not started":
            return f"{self.name}: not started (the sweep was stopped)"
        ret = "" if self.final_return is None else f", final mean_return {self.final_return:.4g}"
        where = "" if self.node is None else f" on {self.node}"
        return f"{self.name}: {self.status} in {self.seconds:.1f} s{where}{ret}"


def _clear_logs(run_dir: Path) -> None:
    """Remove the logs of a run that never reached a checkpoint, so that it can start over."""
    for name in ("progress.csv", "eval.csv", "config.json"):
        (run_dir / name).unlink(missing_ok=True)


def _no_stop() -> int:
    return 0


def execute_run(
    config: TrainConfig, state: str, command: list[str], stop_level: Callable[[], int] = _no_stop
) -> RunOutcome:
    """Train one run (``state`` from :func:`run_state`); never raises for a failing run.

    ``stop_level()`` is the sweep's stop level, passed to ``train`` as ``should_stop`` (asked
    after every step, so it must be cheap); a run asked to stop before it starts does not start.
    """
    run_dir = Path(config.out)
    if stop_level():
        return RunOutcome(run_dir.name, "not started")
    t0 = time.perf_counter()
    try:
        (run_dir / "error.txt").unlink(missing_ok=True)
        if state == "restart":
            _clear_logs(run_dir)
        result = train(config, resume=state == "resume", command=command, should_stop=stop_level)
    except KeyboardInterrupt:  # a SIGINT sent to the worker itself, twice: the last checkpoint
        return RunOutcome(run_dir.name, "interrupted", time.perf_counter() - t0)
    except Exception as err:  # noqa: BLE001  (one failing run must not stop the sweep)
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "error.txt").write_text(traceback.format_exc())
        message = f"{type(err).__name__}: {err} (traceback in {run_dir / 'error.txt'})"
        return RunOutcome(run_dir.name, "failed", time.perf_counter() - t0, error=message)
    final = result["final_eval"] or {}
    return RunOutcome(
        run_dir.name, result["status"], time.perf_counter() - t0, final.get("mean_return")
    )


# ----------------------------------------------------------------------------------------------
# Populations: runs of one structure trained together
# ----------------------------------------------------------------------------------------------
@dataclass
class PopulationGroup:
    """Runs that train as one population; ``folder`` holds its ``population.pt``."""

    plans: list[RunPlan]
    folder: Path

    @property
    def names(self) -> list[str]:
        return [plan.name for plan in self.plans]

    @property
    def resume(self) -> bool:
        """A checkpoint of exactly these runs exists (the folder is named after them)."""
        return (self.folder / POPULATION_CHECKPOINT).exists()


def structure_key(config: TrainConfig) -> str | None:
    """What runs must share to train as one population (None: this run cannot join one).

    Every setting but the seed, the run folder, ``save_buffer`` (a population always keeps its
    buffers) and the per-member numbers (:data:`minisac.population.MEMBER_SETTINGS`).
    """
    try:
        check_population_configs([config])
        check_shared_structure([config.sac])
    except ValueError:
        return None
    settings = config.to_dict()
    for name in ("seed", "out", "save_buffer"):
        settings.pop(name)
    settings["sac"] = {k: v for k, v in settings["sac"].items() if k not in MEMBER_SETTINGS}
    return json.dumps(settings, sort_keys=True, default=str)


def population_groups(
    sweep: Sweep, pending: list[tuple[RunPlan, str]], workers: int = 1
) -> tuple[list[PopulationGroup], list[tuple[RunPlan, str]]]:
    """Split the pending runs into populations and runs that go alone.

    A run joins a population when it starts from scratch (``new`` or ``restart``: a single
    run's checkpoint is resumed on its own) and can be a member (:func:`structure_key`); runs
    with equal keys form one population. With fewer structures than ``workers``, each one is
    cut into nearly equal populations, so that every worker has one; a population of one
    member runs alone.
    """
    by_key: dict[str, list[tuple[RunPlan, str]]] = {}
    alone = []
    for plan, state in pending:
        key = structure_key(plan.config) if state in ("new", "restart") else None
        if key is None:
            alone.append((plan, state))
        else:
            by_key.setdefault(key, []).append((plan, state))
    parts = max(1, math.ceil(workers / max(1, len(by_key))))  # populations per structure
    groups = []
    for members in by_key.values():
        size = math.ceil(len(members) / parts)
        for chunk in (members[i : i + size] for i in range(0, len(members), size)):
            if len(chunk) == 1:
                alone += chunk
                continue
            plans = [plan for plan, _ in chunk]
            digest = hashlib.sha1("\n".join(p.name for p in plans).encode()).hexdigest()[:12]
            groups.append(PopulationGroup(plans, sweep.out / "populations" / digest))
    return groups, alone


def execute_population(
    configs: list[TrainConfig],
    folder: Path,
    resume: bool,
    command: list[str],
    stop_level: Callable[[], int] = _no_stop,
) -> list[RunOutcome]:
    """Train one population; one outcome per member, never raises for a failing population.

    A stop request (``stop_level() >= 1``) stops it at the next step with a checkpoint.
    """
    names = [Path(c.out).name for c in configs]
    if stop_level():
        return [RunOutcome(name, "not started") for name in names]
    t0 = time.perf_counter()
    for config in configs:
        (Path(config.out) / "error.txt").unlink(missing_ok=True)
    try:
        result = train_population(configs, folder, resume, command, lambda: stop_level() > 0)
    except Exception as err:  # noqa: BLE001  (one failing population must not stop the sweep)
        message = f"{type(err).__name__}: {err} (population {folder})"
        for config in configs:
            Path(config.out).mkdir(parents=True, exist_ok=True)
            (Path(config.out) / "error.txt").write_text(traceback.format_exc())
        return [RunOutcome(n, "failed", time.perf_counter() - t0, error=message) for n in names]
    seconds = time.perf_counter() - t0
    outcomes = []
    for config, name in zip(configs, names, strict=True):
        evals = read_csv(Path(config.out) / "eval.csv") if result["status"] == "finished" else {}
        final = float(evals["mean_return"][-1]) if evals else None
        outcomes.append(RunOutcome(name, result["status"], seconds, final))
    return outcomes


def _run_population_in_local_worker(configs, folder, resume, command) -> list[RunOutcome]:
    return execute_population(configs, folder, resume, command, _read_worker_stop_level)


# ----------------------------------------------------------------------------------------------
# Backends: start the runs, report them as they end, pass a stop request on
# ----------------------------------------------------------------------------------------------
class RunningRuns(Protocol):
    """The runs a backend has started (:class:`LocalRuns`, ``sweep_ray.RayRuns``)."""

    def busy(self) -> bool:
        """Some run has not been reported yet."""

    def poll(self, timeout: float) -> list[RunOutcome]:
        """The runs that ended, waiting up to ``timeout`` seconds for one."""

    def request_stop(self, level: int) -> None:
        """Start no new run; running runs stop (1: at their episode end, 2: at once). Returns
        once the runs can see the level (their next ``should_stop()`` call may answer it)."""

    def close(self, now: bool = False) -> None:
        """Release the workers; ``now``: kill them without waiting."""


class Backend(Protocol):
    """Where a sweep's runs train: :class:`LocalBackend`, or ``minisac.sweep_ray.RayBackend``.

    :func:`run_sweep` calls, in order: ``prepare(sweep)`` before it reads the run folders,
    ``start(pending, command)`` for the runs left to do, and ``settle(sweep, outcomes)`` when
    every run has ended.
    """

    def prepare(self, sweep: Sweep) -> None:
        """Bring every run folder into ``sweep.out`` (Ray: from the sweep's storage)."""

    def start(self, pending: list[tuple[RunPlan, str]], command: list[str]) -> RunningRuns:
        """Start the runs, each with its :func:`run_state`."""

    def settle(self, sweep: Sweep, outcomes: list[RunOutcome]) -> list[RunOutcome]:
        """The outcomes, once the runs' results are in ``sweep.out`` (a run whose results did
        not arrive fails)."""


def default_workers() -> int:
    """The CPUs this process may use (one single-threaded run per CPU)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


_WORKER_STOP_LEVEL = None  # in a local worker process: the sweep's shared stop level


def _start_local_worker(stop_level) -> None:
    """First thing in each local worker: a process group of its own, so that the terminal's
    Ctrl-C reaches only the sweep, which passes it on through ``stop_level``."""
    global _WORKER_STOP_LEVEL
    if hasattr(os, "setpgrp"):
        os.setpgrp()
    _WORKER_STOP_LEVEL = stop_level


def _read_worker_stop_level() -> int:
    """The sweep's stop level, read from shared memory: cheap enough for every step."""
    return _WORKER_STOP_LEVEL.value


def _run_in_local_worker(config: TrainConfig, state: str, command: list[str]) -> RunOutcome:
    return execute_run(config, state, command, _read_worker_stop_level)


class LocalBackend:
    """Each run in a worker process of its own on this machine, writing ``out/`` directly."""

    def __init__(self, workers: int | None = None, population: bool = False) -> None:
        if workers is not None and (isinstance(workers, bool) or workers < 1):
            raise SweepError(f"workers must be a positive integer, got {workers!r}.")
        self.workers = workers  # None: one per CPU
        self.population = population  # group the runs that share a structure (populations)
        self.sweep: Sweep | None = None

    def prepare(self, sweep: Sweep) -> None:
        """Nothing to bring in: the runs' folders are ``out/`` itself. Remembers the sweep,
        whose populations are grouped under ``out/populations``."""
        self.sweep = sweep

    def start(self, pending: list[tuple[RunPlan, str]], command: list[str]) -> LocalRuns:
        workers = self.workers or default_workers()
        groups, alone = [], pending
        if self.population:
            groups, alone = population_groups(self.sweep, pending, workers)
        return LocalRuns(alone, min(workers, len(groups) + len(alone)), command, groups)

    def settle(self, sweep: Sweep, outcomes: list[RunOutcome]) -> list[RunOutcome]:
        return outcomes


class LocalRuns:
    """Runs in ``workers`` fresh ("spawn") processes; a crashed worker fails only its run."""

    def __init__(
        self,
        pending: list[tuple[RunPlan, str]],
        workers: int,
        command: list[str],
        groups: list[PopulationGroup] = (),
    ):
        context = multiprocessing.get_context("spawn")
        self.stop_level = context.Value("i", 0)
        self.pool = ProcessPoolExecutor(
            workers,
            mp_context=context,
            initializer=_start_local_worker,
            initargs=(self.stop_level,),
        )
        self.running: dict[Future, list[str]] = {}  # a future: one run, or a population's
        for group in groups:
            configs = [plan.config for plan in group.plans]
            job = (_run_population_in_local_worker, configs, group.folder, group.resume, command)
            self.running[self.pool.submit(*job)] = group.names
        for plan, state in pending:
            future = self.pool.submit(_run_in_local_worker, plan.config, state, command)
            self.running[future] = [plan.name]

    def busy(self) -> bool:
        return bool(self.running)

    def poll(self, timeout: float) -> list[RunOutcome]:
        done, _ = wait(self.running, timeout=timeout, return_when=FIRST_COMPLETED)
        return [o for future in done for o in self._outcomes(future, self.running.pop(future))]

    @staticmethod
    def _outcomes(future: Future, names: list[str]) -> list[RunOutcome]:
        if future.cancelled():
            return [RunOutcome(name, "not started") for name in names]
        try:
            result = future.result()
        except Exception as err:  # noqa: BLE001  (the worker process died)
            return [RunOutcome(n, "failed", error=f"worker process died: {err!r}") for n in names]
        return result if isinstance(result, list) else [result]

    def request_stop(self, level: int) -> None:
        self.stop_level.value = level  # shared memory: the workers' next read sees it
        for future in self.running:
            future.cancel()  # succeeds for the runs still queued; a started one checks the level

    def close(self, now: bool = False) -> None:
        if now:  # the workers have their own process group: nothing else stops them
            for process in list(self.pool._processes.values()):  # noqa: SLF001
                process.kill()
        self.pool.shutdown(wait=True, cancel_futures=True)


# ----------------------------------------------------------------------------------------------
# The sweep
# ----------------------------------------------------------------------------------------------
STOP_MESSAGES = {
    STOP_AT_EPISODE_END: "stopping: no new run starts; each running run stops at the end of its "
    "episode with a checkpoint (Ctrl-C again: stop the runs at once)",
    STOP_NOW: "stopping the runs at once; their last checkpoints remain (Ctrl-C again: exit "
    "without waiting for them)",
}


class SweepInterrupt:
    """The sweep's SIGINT handler: each Ctrl-C raises ``level``; the third exits at once."""

    def __init__(self) -> None:
        self.level = 0
        self._previous = None

    def __enter__(self) -> SweepInterrupt:
        try:
            self._previous = signal.signal(signal.SIGINT, self._handle)
        except ValueError:  # not the main thread: Ctrl-C is not ours to handle
            self._previous = None
        return self

    def _handle(self, signum, frame) -> None:
        self.level += 1
        if self.level > STOP_NOW:
            raise KeyboardInterrupt

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def run_all(runs: RunningRuns, interrupt: SweepInterrupt, total: int) -> list[RunOutcome]:
    """Collect every run's outcome, printing each; pass each new Ctrl-C on to the runs.

    The stop message is printed once the runs can see the level (the tests wait for it).
    """
    outcomes, passed_on = [], 0
    try:
        while runs.busy():
            if interrupt.level > passed_on:
                passed_on = interrupt.level
                runs.request_stop(passed_on)
                print(f"\n{STOP_MESSAGES[passed_on]}", file=sys.stderr, flush=True)
            for outcome in runs.poll(POLL_S):
                outcomes.append(outcome)
                print(f"[{len(outcomes)}/{total}] {outcome.describe()}", flush=True)
        runs.close()
    except KeyboardInterrupt:
        runs.close(now=True)
        raise
    return outcomes


def _command_line() -> list[str]:
    return ["python", "-m", "minisac", *sys.argv[1:]]


def write_provenance(sweep: Sweep, command: list[str]) -> None:
    """``out/spec.toml`` (a copy of the spec) and one more line in ``out/COMMAND.txt``."""
    sweep.out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(sweep.spec_path, sweep.out / f"spec{sweep.spec_path.suffix}")
    date = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    with (sweep.out / "COMMAND.txt").open("a") as f:
        f.write(f"{date}  git {git_description()}  {shlex.join(command)}\n")


def run_sweep(
    sweep: Sweep | str | Path,
    workers: int | None = None,
    command: list[str] | None = None,
    backend: Backend | None = None,
    population: bool = False,
) -> list[RunOutcome]:
    """Run every unfinished run of a sweep, then write ``out/sweep.csv``; one outcome per run.

    Ctrl-C (SIGINT) starts no new run and stops each running one at its episode end with a
    checkpoint; a second stops them at once; a third exits without waiting. Run the same
    command again to continue.

    Args:
        sweep: a :class:`Sweep` or the path of its spec.
        workers: local worker processes (default: one per CPU), for the default backend.
        command: the command line recorded in COMMAND.txt and config.json (default sys.argv).
        backend: where the runs train (default ``LocalBackend(workers, population)``); for Ray,
            ``minisac.sweep_ray.RayBackend(address, storage)``.
        population: for the default backend: train the runs that share a structure as
            populations (see the module docstring); False runs every run on its own.
    """
    if not isinstance(sweep, Sweep):
        sweep = load_spec(sweep)
    if backend is None:
        backend = LocalBackend(workers, population)
    elif workers is not None:
        raise SweepError("workers is for the default backend; give LocalBackend(workers) instead.")
    elif population:
        raise SweepError(
            "population is for the default backend; give LocalBackend(population=True) or "
            "RayBackend(population=True) instead."
        )
    command = command if command is not None else _command_line()
    backend.prepare(sweep)
    refuse_conflicts(sweep)
    states = [(plan, run_state(plan)) for plan in sweep.runs]
    counts = Counter(state for _, state in states)
    print(
        f"sweep {sweep.name}: {len(sweep.runs)} runs ("
        + ", ".join(f"{n} {state}" for state, n in counts.items())
        + f") -> {sweep.out}",
        flush=True,
    )
    outcomes = [RunOutcome(plan.name, "skipped") for plan, state in states if state == "done"]
    pending = [(plan, state) for plan, state in states if state != "done"]
    write_provenance(sweep, command)
    if pending:
        with SweepInterrupt() as interrupt:
            ended = run_all(backend.start(pending, command), interrupt, len(pending))
            outcomes += backend.settle(sweep, ended)
    aggregate(sweep)
    order = {plan.name: i for i, plan in enumerate(sweep.runs)}
    return sorted(outcomes, key=lambda o: order[o.name])


# ----------------------------------------------------------------------------------------------
# Aggregation and reading back
# ----------------------------------------------------------------------------------------------
def sweep_rows(sweep: Sweep) -> list[dict]:
    """One row per (run, evaluation): run, the grid values, seed, step, returns, success."""
    rows = []
    for plan in sweep.runs:
        path = plan.run_dir / "eval.csv"
        if not path.exists():
            continue
        with path.open() as f:
            for record in csv.DictReader(f):
                row = {"run": plan.name}
                row.update({k: format_value(v) for k, v in plan.grid_values.items()})
                row["seed"] = plan.seed
                row.update({k: record[k] for k in EVAL_COLUMNS})
                rows.append(row)
    return rows


def aggregate(sweep: Sweep) -> Path:
    """Write ``out/sweep.csv`` from the runs' eval.csv files (runs without one are left out).

    Columns: ``run``, one per grid key (values as in run names), ``seed``, then
    :data:`EVAL_COLUMNS`. One tidy row per run and evaluation step, in the sweep's run order.
    """
    fields = ["run", *sweep.grid, "seed", *EVAL_COLUMNS]
    sweep.out.mkdir(parents=True, exist_ok=True)
    path = sweep.out / "sweep.csv"
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(sweep_rows(sweep))
    return path


def parse_cell(text: str) -> int | float | str:
    """A cell of sweep.csv (or a value in a run's name) as written: int, else float, else the
    text itself (``auto``, ``true``, ``64-64``)."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def load_sweep(out_dir: str | Path) -> list[dict]:
    """The rows of ``out_dir/sweep.csv`` as dicts; numbers become int or float, the rest
    (``auto``, ``true``, ``64-64``) stay strings. Feed them to :func:`minisac.plots.plot_bands`."""
    path = Path(out_dir) / "sweep.csv"
    if not path.exists():
        raise SweepError(f"{path} does not exist; run `python -m minisac sweep SPEC` first.")
    with path.open() as f:
        return [{k: parse_cell(v) for k, v in row.items()} for row in csv.DictReader(f)]


def describe_plan(sweep: Sweep) -> str:
    """The run list with each run's state, for ``--dry-run``."""
    combos = len(sweep.runs) // len(sweep.seeds)
    lines = [
        f"sweep {sweep.name}: {len(sweep.runs)} runs ({combos} settings x {len(sweep.seeds)} "
        f"seeds), {sweep.env}, {sweep.steps} steps -> {sweep.out}"
    ]
    for plan in sweep.runs:
        state = run_state(plan)
        detail = f"  ({settings_conflict(plan)})" if state == "conflict" else ""
        lines.append(f"  {state:<8} {plan.name}{detail}")
    return "\n".join(lines)
