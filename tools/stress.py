"""`make stress`: the tests that interrupt, kill or time out, run again and again, idle and loaded.

A test that acts on a child process (Ctrl-C, SIGTERM, SIGKILL, a grader's timeout) must pass
however fast the machine is. This runs the tests marked ``interrupts`` (see pyproject.toml)
``--repeats`` times on the machine as it is, and as many times with ``--burners`` processes that
each keep a core busy beside them (a stand-in for a loaded machine), the two kinds interleaved,
and reports each test's pass count and its time (median and range)::

    python tools/stress.py --repeats 10 --burners 2 --out stress.json

Exit status 1 when any test failed in any repeat. ``--load-note`` records what else was running.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARKER = "interrupts"


def run_once(extra: list[str]) -> dict[str, tuple[bool, float]]:
    """One pytest run of the marked tests: test id -> (passed, seconds)."""
    with tempfile.TemporaryDirectory() as scratch:
        report = Path(scratch) / "junit.xml"
        command = [sys.executable, "-m", "pytest", "-m", MARKER, "-q", "-p", "no:cacheprovider"]
        command += [f"--junitxml={report}", *extra]
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": "egl"}
        subprocess.run(command, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, check=False)
        if not report.exists():
            raise SystemExit("pytest wrote no report: run it by hand to see why")
        results = {}
        for case in ET.parse(report).iter("testcase"):
            test = f"{case.get('classname')}::{case.get('name')}"
            if case.find("skipped") is not None:
                continue
            failed = case.find("failure") is not None or case.find("error") is not None
            results[test] = (not failed, float(case.get("time", 0)))
        return results


def burners(count: int) -> list[subprocess.Popen]:
    """``count`` processes that each keep one core busy until killed."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]


def summarise(runs: list[dict[str, tuple[bool, float]]]) -> dict[str, dict]:
    tests = sorted({test for run in runs for test in run})
    summary = {}
    for test in tests:
        seen = [run[test] for run in runs if test in run]
        times = [seconds for _, seconds in seen]
        summary[test] = {
            "passed": sum(ok for ok, _ in seen),
            "runs": len(runs),
            "median_s": round(statistics.median(times), 1) if times else None,
            "min_s": round(min(times), 1) if times else None,
            "max_s": round(max(times), 1) if times else None,
        }
    return summary


def table(summary: dict[str, dict[str, dict]]) -> str:
    lines = ["| test | idle passed | idle s (median [min, max]) | loaded passed | loaded s |"]
    lines.append("|---|---|---|---|---|")
    for test in sorted(summary["idle"]):
        cells = [test]
        for kind in ("idle", "loaded"):
            row = summary[kind].get(test, {"passed": 0, "runs": 0, "median_s": None})
            cells.append(f"{row['passed']}/{row['runs']}")
            cells.append(f"{row['median_s']} [{row.get('min_s')}, {row.get('max_s')}]")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10, help="runs of each kind (default 10)")
    parser.add_argument("--burners", type=int, default=2, help="busy processes when loaded (2)")
    parser.add_argument("--out", type=Path, help="write the counts and times here as JSON")
    parser.add_argument("--load-note", default="", help="what else ran on the machine")
    parser.add_argument("pytest_args", nargs="*", help="more pytest arguments (after --)")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.burners < 0:
        parser.error("--repeats must be >= 1 and --burners >= 0")
    runs: dict[str, list] = {"idle": [], "loaded": []}
    record = {
        "command": " ".join(["tools/stress.py", *(sys.argv[1:] if argv is None else argv)]),
        "started": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "burners": args.burners,
        "load_note": args.load_note,
    }
    for i in range(args.repeats):  # interleaved: idle, loaded, idle, loaded, ...
        for kind in ("idle", "loaded"):
            busy = burners(args.burners) if kind == "loaded" else []
            try:
                runs[kind].append(run_once(args.pytest_args))
            finally:
                for process in busy:
                    process.kill()
                    process.wait()
            print(f"repeat {i + 1}/{args.repeats} {kind}: done", file=sys.stderr)
            summary = {kind: summarise(results) for kind, results in runs.items()}
            if args.out:  # after every run, so that a stopped stress run still reports
                record["summary"] = summary
                args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(table(summary))
    all_passed = all(
        row["passed"] == row["runs"] for kind in summary.values() for row in kind.values()
    )
    return 0 if all_passed else 1


if __name__ == "__main__":
    sys.exit(main())
