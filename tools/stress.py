"""`make stress`: the tests that interrupt, kill or time out, run again and again, idle and loaded.

A test that acts on a child process (Ctrl-C, SIGTERM, SIGKILL, a grader's timeout) must pass
however fast the machine is. This runs the tests marked ``interrupts`` (see pyproject.toml)
``--repeats`` times on the machine as it is, and as many times with ``--burners`` processes that
each keep a core busy beside them (a stand-in for a loaded machine), the two kinds interleaved,
and reports each test's pass count and its time (median and range)::

    python tools/stress.py --repeats 10 --burners 2 --out stress.json

Exit status 1 when any test failed in any repeat. ``--load-note`` records what else was running.
A stopped run resumes: ``--resume --out stress.json`` adds repeats to the record until each kind
has ``--repeats``, after checking that nothing the tests depend on has changed since the commit
the record began at (otherwise it refuses, and a new run must start).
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


def run_once(extra: list[str]) -> dict[str, tuple[bool, float, str]]:
    """One pytest run of the marked tests: test id -> (passed, seconds, failure's first line)."""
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
            failure = case.find("failure")
            failure = failure if failure is not None else case.find("error")
            why = "" if failure is None else (failure.get("message") or "").splitlines()[:1]
            results[test] = (failure is None, float(case.get("time", 0)), "".join(why)[:300])
        return results


def burners(count: int) -> list[subprocess.Popen]:
    """``count`` processes that each keep one core busy until killed."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]


def summarise(runs: list[dict[str, tuple[bool, float, str]]]) -> dict[str, dict]:
    tests = sorted({test for run in runs for test in run})
    summary = {}
    for test in tests:
        seen = [run[test] for run in runs if test in run]
        times = [seconds for _, seconds, _ in seen]
        summary[test] = {
            "passed": sum(ok for ok, _, _ in seen),
            "failures": [why for ok, _, why in seen if not ok],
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


def file_of_test(test_id: str) -> str:
    """The file of a junit test id such as ``tests.e2e.test_site::test_x``."""
    parts = test_id.split("::")[0].split(".")
    for k in range(len(parts), 0, -1):
        candidate = "/".join(parts[:k]) + ".py"
        if (ROOT / candidate).exists():
            return candidate
    return "tests"  # not found: compare the whole folder


def changed_since(commit: str, test_ids: list[str]) -> list[str]:
    """The files that decide these tests' outcome and differ from ``commit`` (working tree
    included): the package (its question bank aside), this tool, the locks, the marked tests'
    own files, and every helper under tests/ (conftest, support modules, fixture folders)."""
    helpers = [p for p in (ROOT / "tests").iterdir() if not p.name.startswith("test_")]
    paths = ["minisac", ":(exclude)minisac/questions", "tools/stress.py", "pyproject.toml"]
    paths += ["environment.lock", "requirements-ray.lock"]
    paths += sorted({file_of_test(test) for test in test_ids})
    paths += sorted(str(p.relative_to(ROOT)) for p in helpers if p.name != "__pycache__")
    diff = subprocess.run(
        ["git", "diff", "--name-only", commit, "--", *paths],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    return diff.stdout.split()


def resumed(path: Path) -> tuple[dict, dict[str, list]]:
    """The record and the runs of an earlier stress run, if the code they tested is unchanged."""
    record = json.loads(path.read_text())
    if "runs" not in record or "commit" not in record:
        raise SystemExit(f"{path} holds no runs to resume (written by an older tools/stress.py)")
    runs = {
        kind: [{t: tuple(r) for t, r in run.items()} for run in record["runs"][kind]]
        for kind in ("idle", "loaded")
    }
    tests = sorted({test for kind in runs.values() for run in kind for test in run})
    changed = changed_since(record["commit"], tests)
    if changed:
        raise SystemExit(
            f"cannot resume {path}: since its commit {record['commit'][:12]} these files "
            f"changed, so new repeats would test other code: {', '.join(changed)}. "
            "Start a new stress run instead (without --resume)."
        )
    return record, runs


def current_commit() -> str:
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    return head.stdout.strip()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10, help="runs of each kind (default 10)")
    parser.add_argument("--burners", type=int, default=2, help="busy processes when loaded (2)")
    parser.add_argument("--out", type=Path, help="write the counts and times here as JSON")
    parser.add_argument(
        "--resume", action="store_true", help="continue the run recorded in --out up to --repeats"
    )
    parser.add_argument("--load-note", default="", help="what else ran on the machine")
    parser.add_argument("pytest_args", nargs="*", help="more pytest arguments (after --)")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.burners < 0:
        parser.error("--repeats must be >= 1 and --burners >= 0")
    if args.resume and not (args.out and args.out.exists()):
        parser.error("--resume needs --out naming the record of the run to continue")
    session = {
        "command": " ".join(["tools/stress.py", *(sys.argv[1:] if argv is None else argv)]),
        "started": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "load_note": args.load_note,
    }
    if args.resume:
        record, runs = resumed(args.out)
        if record.get("burners", args.burners) != args.burners:
            parser.error(
                f"{args.out} was loaded with --burners {record['burners']}, not "
                f"{args.burners}: resume with --burners {record['burners']}, or start a new run"
            )
        record["sessions"].append(session)
    else:
        runs = {"idle": [], "loaded": []}
        record = {
            "commit": current_commit(),
            "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
            "burners": args.burners,
            "sessions": [session],
        }
    summary = {kind: summarise(results) for kind, results in runs.items()}
    for i in range(len(runs["loaded"]), args.repeats):  # interleaved: idle, loaded, idle, ...
        for kind in ("idle", "loaded"):
            if len(runs[kind]) > i:  # an idle run whose loaded partner was cut off
                continue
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
                record["summary"], record["runs"] = summary, runs
                args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(table(summary))
    all_passed = all(
        row["passed"] == row["runs"] for kind in summary.values() for row in kind.values()
    )
    return 0 if all_passed else 1


if __name__ == "__main__":
    sys.exit(main())
