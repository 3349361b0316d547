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

DEFAULT_OUT = Path("grades")  # grade writes here, report and show read here


class _ShowDefaults(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` gives every option's default: argparse's "(default: …)" where the help text
    does not say it already, and nothing for options whose absence is the default."""

    def _get_help_string(self, action: argparse.Action) -> str:
        unset = action.default is None or action.default is False or action.default == []
        if unset or "default" in (action.help or ""):
            return action.help or ""
        return super()._get_help_string(action)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m minisac.grade",
        description="Build, validate and grade the minisac exercises (see the instructor guide).",
        formatter_class=_ShowDefaults,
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
            "--time-scale",
            type=float,
            default=1.0,
            help="multiply every time limit (--timeout and each exercise's own budget) by this, "
            "on a machine slower than the one the budgets were set on",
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
            "--hidden-tests",
            type=Path,
            help="folder of hidden tests (never in the release; default: none)",
        )
        p.add_argument(
            "--allow-read",
            type=Path,
            action="append",
            default=[],
            help="extra folder the sandbox may read (repeatable; default: none)",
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

    build = verbs.add_parser(
        "build",
        formatter_class=_ShowDefaults,
        help="solutions/ -> exercises/ (the released stubs)",
    )
    release_options(build)

    check = verbs.add_parser(
        "validate",
        formatter_class=_ShowDefaults,
        help="every check passes on its solution and fails on its stub and on the broken "
        "solutions in solutions/broken/",
    )
    release_options(check)
    limit_options(check, 120.0)
    check.add_argument(
        "--seeds", type=int, default=2, help="seeds per solution: 0, then random ones"
    )
    check.add_argument(
        "--sheet",
        help="validate only this exercise sheet, e.g. 00_soft_backups (default: every sheet)",
    )
    check.add_argument(
        "--exercise",
        help="validate only this exercise (an id, or sheet/id), with its broken solutions "
        "(default: every exercise)",
    )

    grade = verbs.add_parser(
        "grade",
        formatter_class=_ShowDefaults,
        help="grade a folder with one sub-folder or notebook per student",
    )
    grade.add_argument("submissions", type=Path, help="one sub-folder or .ipynb file per student")
    release_options(grade)
    limit_options(grade, 60.0)
    grade.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help="where results, CSVs and feedback go"
    )
    grade.add_argument("--jobs", type=int, default=1, help="students graded in parallel")
    grade.add_argument(
        "--student",
        action="append",
        help="regrade only this student (repeatable; default: grade the students not cached)",
    )
    grade.add_argument(
        "--overrides", type=Path, help="CSV of manual grades, merged last (default: none)"
    )
    grade.add_argument(
        "--seed", type=int, help="the run's seed (default: random, recorded in run.json)"
    )
    grade.add_argument("--force", action="store_true", help="ignore cached results")

    report = verbs.add_parser(
        "report",
        formatter_class=_ShowDefaults,
        help="rewrite the CSVs and feedback pages from the results",
    )
    report.add_argument("--out", type=Path, default=DEFAULT_OUT, help="grade's --out")
    report.add_argument(
        "--exercises", type=Path, default=ROOT / "exercises", help="released notebooks"
    )
    report.add_argument(
        "--overrides",
        type=Path,
        help="CSV of manual grades (default: the one the last grade or report run used)",
    )

    show = verbs.add_parser("show", formatter_class=_ShowDefaults, help="why a student lost points")
    show.add_argument("student", help="a student's name, as grade printed it")
    show.add_argument("--out", type=Path, default=DEFAULT_OUT, help="grade's --out")
    show.add_argument(
        "--overrides",
        type=Path,
        help="CSV of manual grades (default: the one the last grade or report run used)",
    )
    return parser


def _limits(args) -> remote.Limits:
    if not args.time_scale > 0:
        raise ValueError(f"--time-scale must be a positive number, got {args.time_scale:g}")
    return remote.Limits(
        timeout_s=args.timeout,
        time_scale=args.time_scale,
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


def _check_overrides(path: Path | None) -> None:
    """Read an overrides CSV before anything is graded, so that a wrong path or column stops
    the run at once (its rows are matched to results only after grading)."""
    if path is None:
        return
    if not path.is_file():
        raise ValueError(
            f"--overrides {path} does not exist; write it after grading (columns student, "
            f"exercise, points) and pass it to `report`, or leave --overrides out."
        )
    apply_overrides({}, path)  # the columns and every points value, with no student yet


def _remember_overrides(out: Path, overrides: Path | None) -> dict:
    """Record in run.json the overrides file grade or report used, for later report and show
    runs without --overrides; returns run.json's contents."""
    meta_path = out / "run.json"
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    meta["overrides"] = str(overrides.resolve()) if overrides else None
    meta_path.write_text(json.dumps(meta, indent=1), encoding="utf-8")
    return meta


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
                sheet=args.sheet,
                exercise=args.exercise,
            )
            if problems:
                print(f"\n{len(problems)} problem(s):\n  " + "\n  ".join(problems), file=sys.stderr)
                return 1
            print("validate: every solution passes, every stub and broken solution fails")
            return 0
        if args.verb == "grade":
            start = time.monotonic()
            _check_overrides(args.overrides)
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
            meta = _remember_overrides(args.out, args.overrides)
            code = _report(args.out, args.exercises, args.overrides)
            cached = sorted(s for s, seed in meta.get("seeds", {}).items() if seed != meta["seed"])
            keep = f"; {len(cached)} cached, with their own seeds in run.json" if cached else ""
            print(f"graded in {time.monotonic() - start:.1f} s (seed {meta['seed']}{keep})")
            return code
        if args.verb == "report":
            overrides = _overrides(args, args.out)
            _check_overrides(overrides)
            code = _report(args.out, args.exercises, overrides)
            if args.overrides is not None:
                _remember_overrides(args.out, args.overrides)
            return code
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
