"""minisac against Stable-Baselines3 as a user runs them: whole processes, at their defaults.

``python bench/benchmark.py --defaults`` (or ``python bench/defaults.py``) times, side by side in
one run, for each environment:

- *defaults*: ``python -m minisac train`` with no ``--threads`` (so
  :func:`minisac.machine.default_threads`) against ``bench/sb3_train.py`` with no ``--threads``
  (torch's default thread count; SB3 never sets it);
- *N threads* for each ``--threads N`` (default 1 and 2): both given ``--threads N``.

Each is a fresh process: ``--steps`` environment steps in all (4000), the first
``--warmup`` (1000) random, then one update per step, then one deterministic evaluation episode
(minisac's ``--eval-episodes 1``, its least; SB3's ``evaluate_policy`` with one episode).
steps/s = ``--steps`` / the wall time of the whole process (imports and start-up included).
PointMaze uses HER in both. ``OMP_NUM_THREADS`` and ``MKL_NUM_THREADS`` are removed from the
children's environment, so "defaults" is what a user with a clean shell gets; the numeric
profile (``MKL_CBWR``, ``ATEN_CPU_CAPABILITY``, ``ONEDNN_MAX_CPU_ISA``) is inherited: run this
script under the profile to measure. Where a thread count equals both libraries' defaults, its
runs would repeat the defaults runs, so they are reused (``--no-reuse`` runs them anyway).

The libraries alternate (which goes first alternates too), ``--repeats`` runs each; the table
gives medians and, in brackets, the lowest and highest ratio of runs timed back to back. The
"CPU-time ratio" divides steps per CPU second of the whole process (all threads, from
``getrusage``) instead: on a loaded machine it is the steadier figure for one-thread runs, but
where a run has more threads it is not what the user waits for.

``bench/run_defaults.sh`` runs this under the default numeric profile and under the AVX2 one
and writes bench/results_defaults_{default,avx2}.json; ``--report FILE...`` prints their tables.

``--breakdown`` also splits one step of a real ``minisac.train.train`` run (in this process)
into the environment step, acting, the update, sampling the minibatch, storing the transition
and the rest, with ``time.perf_counter`` and ``time.process_time`` around each call (see
:func:`breakdown`), at each thread count of ``--breakdown-threads``; ``--breakdown-sb3``
splits SB3's step the same way (:func:`sb3_breakdown`).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

BENCH = Path(__file__).resolve().parent
ENVS = ["Pendulum-v1", "PointMaze_UMaze-v3", "HumanoidStandup-v5"]
GOAL_ENVS = {"PointMaze_UMaze-v3"}
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")  # removed: the children pick their own


def child_environment() -> dict[str, str]:
    """This process's environment without the thread-count variables (profile kept)."""
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
    env.setdefault("MUJOCO_GL", "egl")
    return env


def minisac_command(
    env_id: str, steps: int, warmup: int, seed: int, out: str, threads: int | None = None
) -> list[str]:
    """``python -m minisac train`` at its defaults except steps, warm-up, seed and folder."""
    command = [sys.executable, "-m", "minisac", "train", "--env", env_id, "--steps", str(steps)]
    command += ["--learning-starts", str(warmup), "--seed", str(seed), "--out", out]
    command += ["--eval-episodes", "1", "--no-progress"]
    if env_id in GOAL_ENVS:
        command.append("--her")
    if threads is not None:
        command += ["--threads", str(threads)]
    return command


def sb3_command(
    env_id: str, steps: int, warmup: int, seed: int, threads: int | None = None
) -> list[str]:
    """bench/sb3_train.py: SB3 SAC at its defaults except steps, warm-up and seed."""
    command = [sys.executable, str(BENCH / "sb3_train.py"), "--env", env_id]
    command += ["--steps", str(steps), "--learning-starts", str(warmup), "--seed", str(seed)]
    if threads is not None:
        command += ["--threads", str(threads)]
    return command


def default_thread_counts(env: dict[str, str] | None = None) -> dict[str, int]:
    """The thread counts the two libraries pick at their defaults, asked of a fresh process."""
    code = (
        "import json, torch; from minisac.machine import default_threads; "
        "print(json.dumps({'torch_default': torch.get_num_threads(), "
        "'minisac_default': default_threads()}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        env=env or child_environment(),
        capture_output=True,
        text=True,
        check=True,
    )
    found = json.loads(out.stdout.strip().splitlines()[-1])
    return {"minisac": found["minisac_default"], "sb3": found["torch_default"]}


def time_process(command: list[str], env: dict[str, str]) -> dict:
    """Run ``command`` to its end: wall seconds and the CPU seconds of the child (all threads)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed ({done.returncode}):\n{done.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu}


def settings(
    threads: list[int], defaults: dict[str, int], reuse: bool = True, with_defaults: bool = True
) -> list[dict]:
    """The rows of one environment: defaults first, then each equal thread count.

    A thread count equal to both defaults is marked ``same_as: "defaults"`` (its runs would be
    the defaults runs again) unless ``reuse`` is false or there is no defaults row.
    """
    rows = [{"setting": "defaults", "minisac_threads": None, "sb3_threads": None}]
    if not with_defaults:
        rows, reuse = [], False
    for n in threads:
        row = {"setting": f"{n} thread" + ("s" if n > 1 else ""), "minisac_threads": n}
        row["sb3_threads"] = n
        if reuse and defaults["minisac"] == n and defaults["sb3"] == n:
            row["same_as"] = "defaults"
        rows.append(row)
    return rows


def spread(ratios: list[float]) -> str:
    """'(lowest–highest)' of the paired ratios, for the table."""
    return f"({min(ratios):.2f}–{max(ratios):.2f})" if ratios else ""


def compare(
    env_id: str,
    steps: int,
    warmup: int,
    repeats: int,
    rows: list[dict],
    env: dict[str, str],
    log=print,
) -> list[dict]:
    """Time both libraries for each setting of ``rows``, alternating; returns filled rows."""
    runs = {row["setting"]: {"minisac": [], "sb3": []} for row in rows if "same_as" not in row}
    for rep in range(repeats):
        for row in rows:
            if "same_as" in row:
                continue
            with tempfile.TemporaryDirectory(prefix="bench_defaults_") as out:
                commands = {
                    "minisac": minisac_command(
                        env_id, steps, warmup, rep, out + "/run", row["minisac_threads"]
                    ),
                    "sb3": sb3_command(env_id, steps, warmup, rep, row["sb3_threads"]),
                }
                order = ["minisac", "sb3"] if rep % 2 == 0 else ["sb3", "minisac"]
                for library in order:
                    timed = time_process(commands[library], env)
                    timed["steps_per_s"] = steps / timed["wall_s"]
                    timed["load_average"] = os.getloadavg()[0]
                    runs[row["setting"]][library].append(timed)
                    log(f"{env_id} {row['setting']} rep {rep} {library}: {json.dumps(timed)}")
    filled = []
    for row in rows:
        source = runs[row.get("same_as", row["setting"])]
        ours = [r["steps_per_s"] for r in source["minisac"]]
        theirs = [r["steps_per_s"] for r in source["sb3"]]
        median_ours, median_theirs = float(np.median(ours)), float(np.median(theirs))
        # steps per CPU second of the whole process (all its threads): robust to load from
        # elsewhere where a run has one thread; with more, CPU time is not the user's wait
        cpu_ours = [steps / r["cpu_s"] for r in source["minisac"]]
        cpu_theirs = [steps / r["cpu_s"] for r in source["sb3"]]
        filled.append(
            {
                "env": env_id,
                **row,
                "minisac_steps_per_s": median_ours,
                "sb3_steps_per_s": median_theirs,
                "ratio": median_ours / median_theirs,
                "paired_ratios": [o / t for o, t in zip(ours, theirs, strict=True)],
                "cpu_ratio": float(np.median(cpu_ours)) / float(np.median(cpu_theirs)),
                "paired_cpu_ratios": [o / t for o, t in zip(cpu_ours, cpu_theirs, strict=True)],
                "minisac_runs": source["minisac"],
                "sb3_runs": source["sb3"],
            }
        )
    return filled


# ----------------------------------------------------------------------------------------------
# One step, broken down
# ----------------------------------------------------------------------------------------------
PARTS = ("env_step", "act", "update", "sample", "buffer_add")


def breakdown(
    env_id: str, warmup: int, steps: int, threads: int, seed: int = 0, eval_episodes: int = 1
) -> dict:
    """Where one training step's time goes, in a real ``minisac.train.train`` run.

    ``env.step`` (of the training env, through the trainer's ``make_env``), ``SAC.act``,
    ``SAC.update``, ``ReplayBuffer.sample`` and ``ReplayBuffer.add`` are wrapped with
    ``perf_counter`` and ``process_time`` marks. The window runs from the start of the first
    update to the start of the last, so it covers whole steps after the warm-up; "other" is
    what the window holds beyond the five parts (the trainer's loop, tallies, logging,
    episode resets). ``cpu_per_wall`` above 1 means more than one thread was busy (or
    spinning) during that part.
    """
    import minisac.train as mt
    from minisac.buffer import ReplayBuffer
    from minisac.sac import SACConfig

    wall = dict.fromkeys(PARTS, 0.0)
    cpu = dict.fromkeys(PARTS, 0.0)
    calls = dict.fromkeys(PARTS, 0)
    snapshots = []  # at each update's start: (perf_counter, process_time, copies of the sums)

    def timed(part, function):
        def wrapper(*args, **kwargs):
            w, c = time.perf_counter(), time.process_time()
            try:
                return function(*args, **kwargs)
            finally:
                wall[part] += time.perf_counter() - w
                cpu[part] += time.process_time() - c
                calls[part] += 1

        return wrapper

    original_update = mt.SAC.update
    timed_update = timed("update", original_update)

    def update(self, batch, return_floats=True):
        snapshots.append((time.perf_counter(), time.process_time(), dict(wall), dict(cpu)))
        return timed_update(self, batch, return_floats)

    original_make_env = mt.make_env

    def make_env(*args, **kwargs):
        env = original_make_env(*args, **kwargs)
        env.step = timed("env_step", env.step)
        return env

    patches = [
        (mt.SAC, "update", update),
        (mt.SAC, "act", timed("act", mt.SAC.act)),
        (ReplayBuffer, "sample", timed("sample", ReplayBuffer.sample)),
        (ReplayBuffer, "add", timed("buffer_add", ReplayBuffer.add)),
        (mt, "make_env", make_env),
    ]
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in patches]
    out = tempfile.TemporaryDirectory(prefix="bench_breakdown_")
    config = mt.TrainConfig(
        env_id=env_id,
        steps=warmup + steps,
        seed=seed,
        out=out.name,
        her=env_id in GOAL_ENVS,
        eval_every=0,
        eval_episodes=eval_episodes,
        checkpoint_every=10**9,
        progress_bar=False,
        torch_threads=threads,
        sac=SACConfig(learning_starts=warmup),
    )
    try:
        for owner, name, value in patches:
            setattr(owner, name, value)
        mt.train(config)
    finally:
        for owner, name, value in saved:
            setattr(owner, name, value)
        out.cleanup()
    result = _window(env_id, threads, snapshots, wall, cpu)
    result["calls"] = calls
    return result


def sb3_breakdown(env_id: str, warmup: int, steps: int, threads: int, seed: int = 0) -> dict:
    """:func:`breakdown` for Stable-Baselines3 SAC at its defaults (needs SB3 installed).

    Wrapped on the model: its VecEnv's ``step``, ``_sample_action`` (acting), ``train`` (one
    gradient step; "update" below is ``train`` less its minibatch sampling),
    ``replay_buffer.sample`` and ``_store_transition`` ("buffer_add"). The window runs from the
    first ``train`` call's start to the last one's.
    """
    import gymnasium as gym
    import torch
    from gymnasium import spaces
    from stable_baselines3 import SAC, HerReplayBuffer

    from minisac.envs import register_robotics

    register_robotics()
    torch.set_num_threads(threads)
    env = gym.make(env_id)
    common = dict(learning_starts=warmup, seed=seed, device="cpu", verbose=0)
    if isinstance(env.observation_space, spaces.Dict):
        model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, **common)
    else:
        model = SAC("MlpPolicy", env, **common)
    wall = dict.fromkeys(PARTS, 0.0)
    cpu = dict.fromkeys(PARTS, 0.0)
    snapshots = []

    def timed(part, function, snapshot=False):
        def wrapper(*args, **kwargs):
            if snapshot:
                snapshots.append((time.perf_counter(), time.process_time(), dict(wall), dict(cpu)))
            w, c = time.perf_counter(), time.process_time()
            try:
                return function(*args, **kwargs)
            finally:
                wall[part] += time.perf_counter() - w
                cpu[part] += time.process_time() - c

        return wrapper

    model.env.step = timed("env_step", model.env.step)
    model._sample_action = timed("act", model._sample_action)
    model.train = timed("update", model.train, snapshot=True)
    model.replay_buffer.sample = timed("sample", model.replay_buffer.sample)
    model._store_transition = timed("buffer_add", model._store_transition)
    model.learn(total_timesteps=warmup + steps)
    return _window(env_id, threads, snapshots, wall, cpu, nested={"update": "sample"})


def _window(env_id, threads, snapshots, wall, cpu, nested=None) -> dict:
    """Per-step ms of each part between the first and the last snapshot (see breakdown)."""
    (w0, c0, wall0, cpu0), (w1, c1, wall1, cpu1) = snapshots[0], snapshots[-1]
    n = len(snapshots) - 1  # whole steps in the window
    window_wall, window_cpu = w1 - w0, c1 - c0
    parts_ms = {p: 1e3 * (wall1[p] - wall0[p]) / n for p in PARTS}
    parts_cpu_ms = {p: 1e3 * (cpu1[p] - cpu0[p]) / n for p in PARTS}
    for outer, inner in (nested or {}).items():  # a part timed inside another
        parts_ms[outer] -= parts_ms[inner]
        parts_cpu_ms[outer] -= parts_cpu_ms[inner]
    parts_ms["other"] = 1e3 * window_wall / n - sum(parts_ms.values())
    parts_cpu_ms["other"] = 1e3 * window_cpu / n - sum(parts_cpu_ms.values())
    step_ms = 1e3 * window_wall / n
    return {
        "env": env_id,
        "threads": threads,
        "steps_timed": n,
        "step_ms": step_ms,
        "step_cpu_ms": 1e3 * window_cpu / n,
        "ms": parts_ms,
        "cpu_ms": parts_cpu_ms,
        "share": {p: v / step_ms for p, v in parts_ms.items()},
        "cpu_per_wall": {
            p: (parts_cpu_ms[p] / parts_ms[p] if parts_ms[p] > 0 else None) for p in parts_ms
        },
        "load_average": os.getloadavg()[0],
    }


def breakdowns(
    env_id: str,
    warmup: int,
    steps: int,
    threads: list[int],
    repeats: int,
    log=print,
    sb3: bool = False,
) -> list[dict]:
    """:func:`breakdown` (and, with ``sb3``, :func:`sb3_breakdown`) at each thread count,
    alternating, ``repeats`` times; per-run results tagged with ``library``."""
    functions = {"minisac": breakdown} | ({"sb3": sb3_breakdown} if sb3 else {})
    runs = []
    for rep in range(repeats):
        for n in threads if rep % 2 == 0 else threads[::-1]:
            for library in functions if rep % 2 == 0 else list(functions)[::-1]:
                result = functions[library](env_id, warmup, steps, n, seed=rep)
                result |= {"library": library, "repeat": rep}
                runs.append(result)
                log(f"breakdown {json.dumps(result)}")
    return runs


def breakdown_summary(runs: list[dict]) -> list[dict]:
    """Per library and thread count: the median over repeats of each part's ms per step
    (wall and CPU)."""
    summary = []
    keys = sorted({(r.get("library", "minisac"), r["threads"]) for r in runs})
    for library, n in keys:
        mine = [r for r in runs if r.get("library", "minisac") == library and r["threads"] == n]
        ms = {p: float(np.median([r["ms"][p] for r in mine])) for p in mine[0]["ms"]}
        cpu_ms = {p: float(np.median([r["cpu_ms"][p] for r in mine])) for p in mine[0]["ms"]}
        step = float(np.median([r["step_ms"] for r in mine]))
        step_cpu = float(np.median([r["step_cpu_ms"] for r in mine]))
        summary.append(
            {
                "env": mine[0]["env"],
                "library": library,
                "threads": n,
                "repeats": len(mine),
                "step_ms": step,
                "step_cpu_ms": step_cpu,
                "step_ms_runs": [r["step_ms"] for r in mine],
                "ms": ms,
                "cpu_ms": cpu_ms,
                "share": {p: v / step for p, v in ms.items()},
                "cpu_share": {p: v / step_cpu for p, v in cpu_ms.items()},
            }
        )
    return summary


# ----------------------------------------------------------------------------------------------
# Report
# ----------------------------------------------------------------------------------------------
def threads_text(row: dict, library: str, defaults: dict[str, int]) -> str:
    n = row[f"{library}_threads"]
    return f"{defaults[library]} (default)" if n is None else str(n)


def table(rows: list[dict], defaults: dict[str, int]) -> str:
    lines = [
        "| env | setting | minisac threads | SB3 threads | minisac steps/s | SB3 steps/s "
        "| ratio (paired range) | CPU-time ratio |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        same = " (= defaults)" if r.get("same_as") else ""
        lines.append(
            f"| {r['env']} | {r['setting']}{same} | {threads_text(r, 'minisac', defaults)} | "
            f"{threads_text(r, 'sb3', defaults)} | {r['minisac_steps_per_s']:.1f} | "
            f"{r['sb3_steps_per_s']:.1f} | {r['ratio']:.2f}× {spread(r['paired_ratios'])} | "
            f"{r['cpu_ratio']:.2f}× {spread(r['paired_cpu_ratios'])} |"
        )
    return "\n".join(lines)


def breakdown_table(summary: list[dict], clock: str = "wall") -> str:
    """ms per step and share of each part; ``clock`` "wall" or "cpu" (process_time)."""
    parts = [*PARTS, "other"]
    ms, share, step = (
        ("ms", "share", "step_ms") if clock == "wall" else ("cpu_ms", "cpu_share", "step_cpu_ms")
    )
    lines = [
        f"| library | threads | {clock} ms per step | " + " | ".join(parts) + " |",
        "|---|---|---|" + "---|" * len(parts),
    ]
    for s in summary:
        cells = [f"{s[ms][p]:.2f} ({100 * s[share][p]:.0f} %)" for p in parts]
        lines.append(
            f"| {s['library']} | {s['threads']} | {s[step]:.2f} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines)


def readme_table(record: dict) -> str:
    """One row per environment: each setting's steps/s of both and the ratio (docs/benchmarks.md's form)."""
    defaults = record["default_threads"]
    names = list(dict.fromkeys(r["setting"] for r in record["rows"]))
    head = ["env"]
    for name in names:
        if name == "defaults":
            name = f"defaults (minisac {defaults['minisac']}, SB3 {defaults['sb3']} threads)"
        head += [f"{name}: minisac", "SB3", "ratio"]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for env_id in dict.fromkeys(r["env"] for r in record["rows"]):
        cells = [env_id + (" (HER)" if env_id in GOAL_ENVS else "")]
        for name in names:
            r = next(r for r in record["rows"] if r["env"] == env_id and r["setting"] == name)
            ratio = f"{r['ratio']:.2f}×"
            if len(r["paired_ratios"]) > 1:
                ratio += f" {spread(r['paired_ratios'])}"
            if r.get("same_as"):
                ratio += " (the defaults runs)"
            cells += [f"{r['minisac_steps_per_s']:.1f}", f"{r['sb3_steps_per_s']:.1f}", ratio]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=ENVS)
    parser.add_argument("--steps", type=int, default=4000, help="environment steps in all")
    parser.add_argument("--warmup", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3, help="runs per library and setting")
    parser.add_argument("--threads", type=int, nargs="*", default=[1, 2])
    parser.add_argument("--no-reuse", action="store_true", help="rerun settings = defaults")
    parser.add_argument("--no-defaults", action="store_true", help="only the equal threads")
    parser.add_argument("--breakdown", action="store_true", help="also break a step down")
    parser.add_argument("--breakdown-env", default="HumanoidStandup-v5")
    parser.add_argument("--breakdown-threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--breakdown-steps", type=int, default=1000, help="timed steps")
    parser.add_argument("--breakdown-repeats", type=int, default=2)
    parser.add_argument("--breakdown-only", action="store_true")
    parser.add_argument("--breakdown-sb3", action="store_true", help="also break SB3's down")
    parser.add_argument("--json", default=None, help="write the results here (after each env)")
    parser.add_argument("--report", nargs="+", default=None, help="only print these JSONs' tables")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> dict:
    from minisac.machine import machine_info

    args = parse_args(argv)
    if args.report:
        for path in args.report:
            record = json.loads(Path(path).read_text())
            load = record["load_average_at_start"][0]
            print(f"{path}: {record['command']}, {record['date_utc']} UTC, load {load:.1f}")
            if record["rows"]:
                print(readme_table(record))
            if record.get("breakdown"):
                print(breakdown_table(record["breakdown"]))
                print(breakdown_table(record["breakdown"], "cpu"))
        return {}
    env = child_environment()
    defaults = default_thread_counts(env)
    record = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "load_average_at_start": os.getloadavg(),
        "machine": machine_info(),
        "default_threads": defaults,
        "steps": args.steps,
        "warmup": args.warmup,
        "repeats": args.repeats,
        "rows": [],
    }
    print(f"load average {os.getloadavg()}, default threads {defaults}", flush=True)

    def save() -> None:
        if args.json:
            Path(args.json).write_text(json.dumps(record, indent=2) + "\n")

    if args.breakdown or args.breakdown_only:
        runs = breakdowns(
            args.breakdown_env,
            args.warmup,
            args.breakdown_steps,
            args.breakdown_threads,
            args.breakdown_repeats,
            log=_log,
            sb3=args.breakdown_sb3,
        )
        record["breakdown_runs"] = runs
        record["breakdown"] = breakdown_summary(runs)
        print(breakdown_table(record["breakdown"]))
        print(breakdown_table(record["breakdown"], "cpu"))
        save()
    if not args.breakdown_only:
        rows = settings(args.threads, defaults, not args.no_reuse, not args.no_defaults)
        for env_id in args.envs:
            record["rows"] += compare(
                env_id, args.steps, args.warmup, args.repeats, rows, env, log=_log
            )
            save()
        print(table(record["rows"], defaults))
    record["load_average_at_end"] = os.getloadavg()
    save()
    return record


def _log(text: str) -> None:
    print(text, flush=True)


if __name__ == "__main__":
    main()
