"""Wall clock of whole grids: minisac populations, minisac single runs, SB3 two ways (a benchmark).

The grids (``GRIDS``), each 5 seeds, one torch thread per run (but see ``sb3_one_process``):

* ``pendulum``: Pendulum-v1, 64×64 networks, ``--steps`` steps (8000), α ∈ {auto, 0.05, 0.2}
  (15 runs), evaluations of 5 episodes every 1000 steps;
* ``umaze``: PointMaze_UMaze-v3 without HER (as sweeps/pointmaze_alpha.toml: 128×128,
  α ∈ {auto, 0}; 10 runs), ``--maze-steps`` steps (3000), 5 evaluation episodes at the end.

The arrangements (``ARRANGEMENTS``), each one process started into a fresh folder and timed
from start to exit (start-up, imports and evaluations included on every side):

* ``population``: ``python -m minisac sweep SPEC --workers W --population on``;
* ``singles``: ``python -m minisac sweep SPEC --workers W --population off`` (one run per
  worker process at a time, W at a time);
* ``sb3``: ``python bench/sb3_train.py --spec SPEC --workers W``: SB3 2.9's SAC on the same
  spec's runs, arranged as ``singles`` (W worker processes, one run each at a time), with each
  run's settings taken from its minisac config and the same evaluations (count, episodes,
  seeds, fresh env) written to eval.csv: evaluation cost is matched, not excluded;
* ``sb3_one_process``: the same SB3 runs one at a time in one worker process with W torch
  threads (``--workers 1`` and ``threads = W`` in the spec), SB3's other way to use W cores.
  The lower of the two SB3 medians is "SB3's best arrangement".

The arrangements rotate across ``--repeats`` rounds (round r starts at the r-th arrangement),
so that load from elsewhere hits each alike. Reported: each timing with the load average
before and after it, each arrangement's median [min, max], the ratios of medians (sb3 and
singles over population, sb3 over singles, SB3's best over population), the machine, the command, the git commit and the
date. Every run's eval.csv must reach the grid's steps, else the timing is marked failed. A
process that runs past ``--timeout`` is killed with its whole process group (its sweep
workers included) and marked timed out. SB3 must be importable by ``--sb3-python`` (default:
this interpreter; e.g. ``PYTHONPATH=/tmp/sb3pkgs``, see bench/requirements.txt).

    python bench/population_grid.py --out bench/results_population_grid.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
ARRANGEMENTS = ("population", "singles", "sb3", "sb3_one_process")
SB3_ARRANGEMENTS = ("sb3", "sb3_one_process")

GRIDS = {
    "pendulum": """name = "bench_pendulum_grid"
env = "Pendulum-v1"
steps = {steps}
seeds = [0, 1, 2, 3, 4]
out = "{out}"

[base]
hidden = [64, 64]
threads = {threads}
learning_starts = 1000
eval_every = 1000
eval_episodes = 5
checkpoint_every = {steps}

[grid]
alpha = ["auto", 0.05, 0.2]
""",
    "umaze": """name = "bench_umaze_grid"
env = "PointMaze_UMaze-v3"
steps = {steps}
seeds = [0, 1, 2, 3, 4]
out = "{out}"

[base]
hidden = [128, 128]
threads = {threads}
learning_starts = 1000
eval_every = 0
eval_episodes = 5
checkpoint_every = {steps}

[grid]
alpha = ["auto", 0.0]
""",
}


def shape(arrangement: str, workers: int) -> tuple[int, int]:
    """(worker processes at a time, torch threads per run): each arrangement fills the W cores
    (``workers``), with W processes of one thread, or, in ``sb3_one_process``, one of W."""
    return (1, workers) if arrangement == "sb3_one_process" else (workers, 1)


def arrangement_command(arrangement: str, spec: Path, workers: int, sb3_python: str) -> list:
    """The command line that runs every run of ``spec`` in the given arrangement."""
    processes = str(shape(arrangement, workers)[0])
    if arrangement in SB3_ARRANGEMENTS:
        return [sb3_python, str(BENCH / "sb3_train.py"), "--spec", str(spec), "--workers", processes]  # fmt: skip
    population = "on" if arrangement == "population" else "off"
    return [sys.executable, "-m", "minisac", "sweep", str(spec), "--workers", processes, "--population", population]  # fmt: skip


def run_killing_group_on_timeout(command: list, timeout: float, env: dict) -> str:
    """Run ``command`` in a session of its own: "ok", "failed" (exit code != 0) or "timed out".

    On a timeout the whole process group is killed (SIGKILL), so that no sweep worker the
    command started is left running.
    """
    process = subprocess.Popen(
        command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        _, stderr = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        kill_process_group(process)
        return "timed out"
    if process.returncode != 0:
        print(stderr.decode(errors="replace")[-2000:], file=sys.stderr)
        return "failed"
    return "ok"


def kill_process_group(process: subprocess.Popen) -> None:
    """SIGKILL the process group that ``process`` leads (start_new_session=True) and reap it."""
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass  # the group has already gone
    process.wait()


def last_returns(spec: Path) -> dict[str, float] | None:
    """Each run's last evaluation return, or None unless every run of ``spec`` reached its
    steps (eval.csv's last row)."""
    from minisac.runio import read_csv
    from minisac.sweep import load_spec

    sweep = load_spec(spec)
    evals = {plan.name: plan.run_dir / "eval.csv" for plan in sweep.runs}
    if not all(e.exists() for e in evals.values()):
        return None
    tables = {name: read_csv(e) for name, e in evals.items()}
    if any("step" not in t or int(t["step"][-1]) < sweep.steps for t in tables.values()):
        return None
    return {name: float(t["mean_return"][-1]) for name, t in tables.items()}


def time_arrangement(arrangement: str, grid: str, steps: int, args, root: Path) -> dict:
    """One timing: the arrangement's process on a fresh copy of ``grid``'s spec."""
    folder = Path(tempfile.mkdtemp(prefix=f"{grid}_{arrangement}_", dir=root))
    spec = folder / "spec.toml"
    threads = shape(arrangement, args.workers)[1]
    spec.write_text(GRIDS[grid].format(steps=steps, out=folder / "out", threads=threads))
    command = arrangement_command(arrangement, spec, args.workers, args.sb3_python)
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MUJOCO_GL": "egl"}
    load_before = os.getloadavg()
    start = time.perf_counter()
    outcome = run_killing_group_on_timeout(command, args.timeout, env)
    seconds = time.perf_counter() - start
    returns = last_returns(spec) if outcome == "ok" else None
    if returns is None and outcome == "ok":
        outcome = "failed"  # exited 0, but some run did not reach its last evaluation
    return {
        "arrangement": arrangement,
        "seconds": seconds,
        "outcome": outcome,
        "load_before": load_before,
        "load_after": os.getloadavg(),
        "last_eval_returns": returns,
    }


def summarise(timings: list[dict]) -> dict:
    """Per arrangement timed: median [min, max] of the successful timings; the ratios of
    medians, SB3's best arrangement (the lower of its medians) among them."""
    summary = {}
    for arrangement in [a for a in ARRANGEMENTS if any(t["arrangement"] == a for t in timings)]:
        seconds = [t["seconds"] for t in timings if t["arrangement"] == arrangement]
        good = [t["seconds"] for t in timings if t["arrangement"] == arrangement and t["outcome"] == "ok"]  # fmt: skip
        summary[arrangement] = {
            "median_s": statistics.median(good) if good else None,
            "min_s": min(good) if good else None,
            "max_s": max(good) if good else None,
            "all_s": seconds,
            "n_ok": len(good),
        }
    medians = {a: summary.get(a, {}).get("median_s") for a in ARRANGEMENTS}
    sb3_medians = [medians[a] for a in SB3_ARRANGEMENTS if medians[a]]
    medians["sb3_best"] = min(sb3_medians) if sb3_medians else None

    def ratio(slow: str, fast: str) -> float | None:
        return medians[slow] / medians[fast] if medians[slow] and medians[fast] else None

    summary["ratios_of_medians"] = {
        "sb3_over_population": ratio("sb3", "population"),
        "singles_over_population": ratio("singles", "population"),
        "sb3_over_singles": ratio("sb3", "singles"),
    }
    if medians["sb3_one_process"]:
        summary["ratios_of_medians"] |= {
            "sb3_one_process_over_sb3": ratio("sb3_one_process", "sb3"),
            "sb3_best_over_population": ratio("sb3_best", "population"),
        }
    return summary


COLUMNS = {
    "population": "minisac populations, s",
    "singles": "minisac single runs, s",
    "sb3": "SB3 single runs, s",
    "sb3_one_process": "SB3 one run at a time, {workers} threads, s",
}
RATIO_COLUMNS = {
    "sb3_over_population": "SB3 / populations",
    "singles_over_population": "singles / populations",
    "sb3_over_singles": "SB3 / singles",
    "sb3_one_process_over_sb3": "SB3 one at a time / SB3 2 at a time",
    "sb3_best_over_population": "SB3's best / populations",
}


def markdown_table(record: dict) -> str:
    """The docs/benchmarks.md table of a record: per grid, each timed arrangement's median
    [min, max] seconds and the ratios of medians (tests/test_population_grid.py checks the
    docs' copy). A record made before ``sb3_one_process`` existed keeps its three columns."""

    def seconds(cell: dict) -> str:
        if cell["median_s"] is None:
            return "–"
        return f"{cell['median_s']:.0f} [{cell['min_s']:.0f}, {cell['max_s']:.0f}] ({cell['n_ok']})"

    def ratio(value: float | None) -> str:
        return "–" if value is None else f"{value:.2f}×"

    timed = [a for a in ARRANGEMENTS if a in record["settings"]["arrangements"]]
    ratios = [k for k in RATIO_COLUMNS if k in next(iter(record["grids"].values()))["summary"]["ratios_of_medians"]]  # fmt: skip
    columns = [COLUMNS[a].format(workers=record["settings"]["workers"]) for a in timed]
    header = ["grid", "runs × steps", *columns, *(RATIO_COLUMNS[k] for k in ratios)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for grid, result in record["grids"].items():
        summary = result["summary"]
        runs = {"pendulum": 15, "umaze": 10}[grid]
        cells = [seconds(summary[a]) for a in timed]
        cells += [ratio(summary["ratios_of_medians"][k]) for k in ratios]
        lines.append(f"| {grid} | {runs} × {result['steps']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def provenance() -> dict:
    """Commit, date, command and the machine, for the JSON record."""
    from minisac.machine import machine_info

    def git(*words: str) -> str:
        result = subprocess.run(["git", *words], cwd=BENCH, capture_output=True, text=True)
        return result.stdout.strip()

    return {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "commit": git("rev-parse", "HEAD"),
        "uncommitted_changes": bool(git("status", "--porcelain")),
        "date_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "os_cpu_count": os.cpu_count(),
        "machine": machine_info(),
    }


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grids", nargs="+", default=list(GRIDS), choices=list(GRIDS))
    parser.add_argument("--arrangements", nargs="+", default=list(ARRANGEMENTS), choices=ARRANGEMENTS)  # fmt: skip
    parser.add_argument("--steps", type=int, default=8000, help="Pendulum grid's steps")
    parser.add_argument("--maze-steps", type=int, default=3000, help="UMaze grid's steps")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--timeout", type=float, default=1800, help="seconds per process")
    parser.add_argument("--sb3-python", default=sys.executable, help="a Python that has SB3")
    parser.add_argument("--out", default=None, help="JSON file to write (default: print only)")
    args = parser.parse_args(argv)
    if min(args.steps, args.maze_steps, args.workers, args.repeats) < 1:
        raise SystemExit("--steps, --maze-steps, --workers and --repeats must be positive.")
    return args


def write_record(record: dict, timings: dict, steps: dict, out: str | None) -> str:
    """The record with every timing so far and its summary; written to ``out`` when given."""
    record["load_average_after"] = os.getloadavg()
    record["grids"] = {
        grid: {"steps": steps[grid], "timings": done, "summary": summarise(done)}
        for grid, done in timings.items()
    }
    text = json.dumps(record, indent=2)
    if out:
        Path(out).write_text(text + "\n")
    return text


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    steps = {"pendulum": args.steps, "umaze": args.maze_steps}
    record = provenance() | {"settings": vars(args), "load_average_before": os.getloadavg()}
    timings: dict[str, list[dict]] = {grid: [] for grid in args.grids}
    with tempfile.TemporaryDirectory(prefix="population_grid_") as root:
        for repeat in range(args.repeats):
            shift = repeat % len(args.arrangements)
            order = args.arrangements[shift:] + args.arrangements[:shift]
            for grid in args.grids:
                for arrangement in order:
                    timing = time_arrangement(arrangement, grid, steps[grid], args, Path(root))
                    timings[grid].append(timing | {"repeat": repeat})
                    print(f"repeat {repeat} {grid} {arrangement}: {timing['seconds']:.1f} s "
                          f"{timing['outcome']}, load {timing['load_before'][0]:.2f} -> "
                          f"{timing['load_after'][0]:.2f}", flush=True)  # fmt: skip
                    write_record(record, timings, steps, args.out)  # so far, if it is cut short
    print(write_record(record, timings, steps, args.out))
    print(markdown_table(record))


if __name__ == "__main__":
    main()
