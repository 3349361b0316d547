"""``python -m minisac.grade`` (alias ``minisac-grade``): build, validate, grade, report, show."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from minisac.exercises import ROOT, MarkerError, build_all
from minisac.grade import hidden as hidden_mod
from minisac.grade import isolation, remote
from minisac.grade.release import ReleaseError, load_release
from minisac.grade.report import (
    OverrideError,
    apply_overrides,
    format_student,
    load_results,
    with_ungraded,
    write_reports,
)
from minisac.grade.runner import GradeConfig, grade_all
from minisac.grade.validate import validate

__all__ = ["main"]

DEFAULT_OUT = Path(".grade")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m minisac.grade",
        description="Build, validate and grade the minisac exercises (see the instructor guide).",
    )
    verbs = parser.add_subparsers(dest="verb", required=True)

    def release_options(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--solutions", type=Path, default=ROOT / "solutions", help="solution notebooks"
        )
        p.add_argument(
            "--exercises", type=Path, default=ROOT / "exercises", help="released notebooks"
        )

    def limit_options(p: argparse.ArgumentParser, timeout: float) -> None:
        p.add_argument(
            "--timeout", type=float, default=timeout, help="seconds per exercise (wall clock)"
        )
        p.add_argument(
            "--memory-mb", type=int, default=3072, help="address-space limit per exercise"
        )
        p.add_argument(
            "--disk-mb",
            type=int,
            default=remote.Limits.disk_mb,
            help="size cap of each job folder (its tmpfs, with bubblewrap): all it may write",
        )
        p.add_argument(
            "--hidden-tests", type=Path, help="folder of hidden tests (never in the release)"
        )
        p.add_argument(
            "--allow-read",
            type=Path,
            action="append",
            default=[],
            help="extra folder the sandbox may read",
        )
        p.add_argument(
            "--no-landlock", action="store_true", help="do not use Landlock (debugging only)"
        )
        p.add_argument(
            "--require-isolation",
            action=argparse.BooleanOptionalAction,
            default=bool(os.environ.get("CI")),
            help="refuse to grade without bubblewrap's namespaces (default: on when CI is set)",
        )
        p.add_argument(
            "--no-isolation",
            action="store_true",
            help="do not use bubblewrap even where it works (debugging only)",
        )

    build = verbs.add_parser("build", help="solutions/ -> exercises/ (the released stubs)")
    release_options(build)

    check = verbs.add_parser(
        "validate",
        help="every check passes on its solution and fails on its stub and on the broken "
        "solutions in solutions/broken/",
    )
    release_options(check)
    limit_options(check, 120.0)
    check.add_argument(
        "--seeds", type=int, default=2, help="seeds per solution: 0, then random ones"
    )

    grade = verbs.add_parser(
        "grade", help="grade a folder with one sub-folder or notebook per student"
    )
    grade.add_argument("submissions", type=Path, help="one sub-folder or .ipynb file per student")
    release_options(grade)
    limit_options(grade, 60.0)
    grade.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help="where results, CSVs and feedback go"
    )
    grade.add_argument("--jobs", type=int, default=1, help="students graded in parallel")
    grade.add_argument("--student", action="append", help="regrade only this student (repeatable)")
    grade.add_argument("--overrides", type=Path, help="CSV of manual grades, merged last")
    grade.add_argument(
        "--seed", type=int, help="the run's seed (default: random, recorded in run.json)"
    )
    grade.add_argument("--force", action="store_true", help="ignore cached results")

    report = verbs.add_parser("report", help="rewrite the CSVs and feedback pages from the results")
    report.add_argument("--out", type=Path, default=DEFAULT_OUT)
    report.add_argument("--exercises", type=Path, default=ROOT / "exercises")
    report.add_argument("--overrides", type=Path, help="default: the one the last grade run used")

    show = verbs.add_parser("show", help="why a student lost points")
    show.add_argument("student")
    show.add_argument("--out", type=Path, default=DEFAULT_OUT)
    show.add_argument("--overrides", type=Path, help="default: the one the last grade run used")
    return parser


def _limits(args) -> remote.Limits:
    return remote.Limits(
        timeout_s=args.timeout,
        memory_mb=args.memory_mb,
        disk_mb=args.disk_mb,
        landlock=not args.no_landlock,
        extra_read_roots=tuple(str(p.resolve()) for p in args.allow_read),
        isolation=not args.no_isolation,
        require_isolation=args.require_isolation,
    )


def _hidden(args) -> Path | None:
    if args.hidden_tests is None:
        return None
    if not args.hidden_tests.is_dir():
        raise ValueError(f"--hidden-tests {args.hidden_tests} is not a folder")
    minisac_dir = Path(__file__).resolve().parent.parent
    hidden_mod.check_location(args.hidden_tests, [minisac_dir, args.exercises])
    return args.hidden_tests.resolve()


def _overrides(args, out: Path) -> Path | None:
    if getattr(args, "overrides", None) is not None:
        return args.overrides
    meta = out / "run.json"
    if meta.exists():
        remembered = json.loads(meta.read_text(encoding="utf-8")).get("overrides")
        return Path(remembered) if remembered else None
    return None


def _report(out: Path, exercises: Path, overrides: Path | None) -> int:
    results = load_results(out)
    results, warnings = apply_overrides(results, overrides)
    try:
        release = load_release(exercises)
    except ReleaseError:
        release = None
    results = with_ungraded(results, out, release)
    for warning in warnings:
        print(f"warning: {warning}", file=sys.stderr)
    ungraded = sorted(s for s, rows in results.items() if any(r.status == "ungraded" for r in rows))
    if ungraded:
        print(f"not graded (see their rows): {', '.join(ungraded)}", file=sys.stderr)
    written = write_reports(results, out, release)
    print(
        f"wrote {written[0]}, {written[1]} and {len(written) - 2} feedback pages in {out / 'feedback'}"
    )
    return 1 if ungraded else 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.verb == "build":
            changed = build_all(args.solutions, args.exercises)
            print("\n".join(f"wrote {p}" for p in changed) or "exercises/ already up to date")
            return 0
        if args.verb == "validate":
            problems = validate(
                args.solutions,
                args.exercises,
                seeds=args.seeds,
                limits=_limits(args),
                hidden_tests=_hidden(args),
            )
            if problems:
                print(f"\n{len(problems)} problem(s):\n  " + "\n  ".join(problems), file=sys.stderr)
                return 1
            print("validate: every solution passes, every stub and broken solution fails")
            return 0
        if args.verb == "grade":
            start = time.monotonic()
            config = GradeConfig(
                exercises=args.exercises,
                solutions=args.solutions if args.solutions.is_dir() else None,
                limits=_limits(args),
                hidden_tests=_hidden(args),
                seed=args.seed,
            )
            try:
                grade_all(
                    config,
                    args.submissions,
                    args.out,
                    jobs=args.jobs,
                    students=args.student,
                    force=args.force,
                )
            except BaseException:  # the class CSV still, with the students not graded marked
                if (args.out / "run.json").exists():
                    try:
                        _report(args.out, args.exercises, args.overrides)
                    except Exception as err:
                        print(f"error: the class CSV could not be written: {err}", file=sys.stderr)
                raise
            meta_path = args.out / "run.json"
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
            meta["overrides"] = str(args.overrides.resolve()) if args.overrides else None
            meta_path.write_text(json.dumps(meta, indent=1), encoding="utf-8")
            code = _report(args.out, args.exercises, args.overrides)
            print(f"graded in {time.monotonic() - start:.1f} s (seed {meta['seed']})")
            return code
        if args.verb == "report":
            return _report(args.out, args.exercises, _overrides(args, args.out))
        if args.verb == "show":
            results, warnings = apply_overrides(load_results(args.out), _overrides(args, args.out))
            if args.student not in results:
                known = ", ".join(sorted(results)[:10])
                print(
                    f"no results for {args.student!r} in {args.out} (students: {known} ...)",
                    file=sys.stderr,
                )
                return 2
            print(format_student(args.student, results[args.student]))
            return 0
    except (
        ReleaseError,
        MarkerError,
        OverrideError,
        FileNotFoundError,
        KeyError,
        ValueError,
        isolation.IsolationUnavailable,
    ) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 2
