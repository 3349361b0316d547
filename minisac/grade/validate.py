"""``validate``: every check passes on its solution and fails on its stub, through the grader.

For every notebook in ``solutions/`` and every exercise in it, the solution's cell is graded
exactly as a student's would be (grafted into the release, run in the sandbox, checked from
the grader, within the exercise's own time limit if its metadata declares one) with the
notebook's seed 0 and with random seeds (as many as its metadata's ``seeds``, else
``--seeds``), and must get full marks; the released stub must get none. Each line says how
long the solution took, and of what budget.

Deliberately broken solutions are declared in ``solutions/broken/<notebook>.toml`` (see
:func:`load_broken`): each is the solution with a few lines changed, graded as a submission,
and the exercise it names must fail with the message it names.

Also reported: a stale ``exercises/``, exercises without points or check cell, checks that
cannot be imported, and a solution that uses its own reference.

``sheet`` and ``exercise`` (``validate --sheet NAME --exercise NAME``) narrow the run to one
sheet, one exercise, or one exercise of one sheet (with that exercise's broken solutions);
a name that matches nothing is refused, with the names there are, before anything is graded.
"""

from __future__ import annotations

import re
import secrets
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from minisac.exercises import build_all
from minisac.grade import remote
from minisac.grade.release import Exercise, ReleasedNotebook, ReleaseError
from minisac.grade.runner import GradeConfig, Grader, sandbox_warnings
from minisac.grade.submission import find_cells, read_notebook

__all__ = ["BrokenSolution", "load_broken", "validate"]

BROKEN_DIR = "broken"  # under solutions/: <notebook stem>.toml


@dataclass(frozen=True)
class BrokenSolution:
    """The solution with ``edits`` (cell exercise id, old text, new text); ``fails`` must fail."""

    name: str
    fails: str
    message: str  # a regular expression the failure's message must match
    edits: tuple[tuple[str, str, str], ...]


def load_broken(path: Path) -> list[BrokenSolution]:
    """The broken solutions declared in ``path`` (a TOML file of ``[[broken]]`` tables).

    Each table has ``name``, ``fails`` (the exercise that must fail), ``message`` (a regular
    expression its message must match) and ``edits``: a list of ``{cell, old, new}``, each
    replacing the text ``old`` with ``new`` in the solution's cell of the exercise ``cell``.
    """
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ReleaseError(f"{path}: cannot be read as TOML: {err}") from None
    found = []
    for number, entry in enumerate(data.get("broken", []), start=1):
        where = f"{path}, broken solution {number}"
        try:
            edits = tuple((str(e["cell"]), str(e["old"]), str(e["new"])) for e in entry["edits"])
            broken = BrokenSolution(
                str(entry["name"]), str(entry["fails"]), str(entry["message"]), edits
            )
            re.compile(broken.message)
        except (KeyError, TypeError) as err:
            raise ReleaseError(
                f"{where}: needs name, fails, message and edits = [{{cell, old, new}}, …] "
                f"(missing or malformed: {err})"
            ) from None
        except re.error as err:
            raise ReleaseError(f"{where}: message is not a regular expression: {err}") from None
        if not edits:
            raise ReleaseError(f"{where}: no edits, so it is the solution itself")
        found.append(broken)
    return found


def _broken_cells(solution_cells: dict, broken: BrokenSolution) -> tuple[dict, str | None]:
    """The solution's cells with the edits made, or a problem if one cannot be made."""
    cells = dict(solution_cells)
    for cell, old, new in broken.edits:
        if cell not in cells:
            return cells, f"no solution cell for the exercise {cell!r}"
        source, how = cells[cell]
        if old not in source:
            return cells, f"the text to change is not in the solution's {cell} cell: {old!r}"
        cells[cell] = (source.replace(old, new), how)
    return cells, None


def select(
    release: list[ReleasedNotebook], sheet: str | None = None, exercise: str | None = None
) -> list[tuple[ReleasedNotebook, list[Exercise]]]:
    """The sheets and exercises to validate: all, or those ``sheet`` and ``exercise`` name.

    ``sheet`` is a released notebook's name, with or without ``.ipynb``
    (``00_soft_backups``); ``exercise`` an exercise id (``critic_loss``, every sheet that has
    it) or ``sheet/id``. Raises ValueError, listing what there is, when nothing matches.
    """
    if sheet is not None:
        stem = sheet.removesuffix(".ipynb")
        sheets = [rnb for rnb in release if rnb.stem == stem]
        if not sheets:
            raise ValueError(
                f"--sheet {sheet}: no such exercise sheet; the sheets are "
                + ", ".join(rnb.stem for rnb in release)
            )
        release = sheets
    chosen = [(rnb, list(rnb.exercises)) for rnb in release]
    if exercise is None:
        return chosen
    chosen = [
        (rnb, [ex for ex in exercises if exercise in (ex.id, ex.key)]) for rnb, exercises in chosen
    ]
    chosen = [(rnb, exercises) for rnb, exercises in chosen if exercises]
    if not chosen:
        known = sorted({ex.key for rnb in release for ex in rnb.exercises})
        where = f" in {sheet}" if sheet is not None else ""
        raise ValueError(
            f"--exercise {exercise}: no such exercise{where}; the exercises are " + ", ".join(known)
        )
    return chosen


def _validate_broken(
    grader: Grader,
    rnb: ReleasedNotebook,
    solution_cells: dict,
    path: Path,
    progress: Callable[[str], None],
    only: set[str] | None = None,
) -> list[str]:
    """Grade each broken solution of ``rnb`` (only those that fail an exercise in ``only``,
    when given); the problems (a broken one that is not caught)."""
    problems = []
    grader.fixed_seed = 0
    for broken in load_broken(path):
        if only is not None and broken.fails not in only:
            continue
        label = f"{rnb.stem}/{broken.fails} broken '{broken.name}'"
        try:
            ex = rnb.exercise(broken.fails)
        except KeyError:
            problems.append(f"{label}: {path} names no exercise of {rnb.name}")
            continue
        cells, problem = _broken_cells(solution_cells, broken)
        if problem:
            problems.append(f"{label}: {problem}")
            progress(f"BAD {label}: {problem}")
            continue
        got = grader.grade_exercise("broken", rnb, ex, cells)
        lines = got.message.strip().splitlines() or [""]
        likely = [line for line in lines[1:] if line.startswith("Likely mistake")]
        first = " … ".join([lines[0], *likely[:1]])
        caught = got.points == 0 and got.status != "passed"
        named = re.search(broken.message, got.message) is not None
        if caught and named:
            progress(f"ok  {label} gets '{got.status}' in {got.duration:.1f} s: {first}")
            continue
        why = (
            "passes its check"
            if not caught
            else f"fails, but its message does not match {broken.message!r}"
        )
        problems.append(f"{label} {why} ('{got.status}': {got.message})")
        progress(f"BAD {label} {why}: {first}")
    return problems


def validate(
    solutions: Path,
    exercises: Path,
    *,
    seeds: int = 2,
    limits: remote.Limits | None = None,
    hidden_tests: Path | None = None,
    progress: Callable[[str], None] = print,
    sheet: str | None = None,
    exercise: str | None = None,
) -> list[str]:
    """Check the release, or the sheet and exercise named (see :func:`select`). Returns the
    problems found (empty: all good)."""
    problems: list[str] = []
    stale = build_all(Path(solutions), Path(exercises), check_only=True)
    if stale:
        problems.append(
            "exercises/ is stale (run `python -m minisac.grade build`): " + ", ".join(stale)
        )
        return problems
    config = GradeConfig(
        exercises=Path(exercises),
        solutions=Path(solutions),
        limits=limits or remote.Limits(timeout_s=60),
        hidden_tests=hidden_tests,
    )
    for warning in sandbox_warnings(config, []):
        progress(f"WARNING: {warning}")
    grader = Grader(config)
    try:
        chosen = select(grader.release, sheet, exercise)
    except ValueError:
        grader.close()
        raise
    seed_list = [0] + [secrets.randbelow(2**31) for _ in range(max(seeds - 1, 0))]
    try:
        for rnb, exercises in chosen:
            solution = read_notebook(Path(solutions) / rnb.name)
            if solution.error:
                problems.append(
                    f"{rnb.name}: the solution notebook cannot be read: {solution.error}"
                )
                continue
            solution_cells = find_cells(solution, rnb)
            stub_cells = find_cells(read_notebook(rnb.path), rnb)
            for ex in exercises:
                problems += [f"{ex.key}: {p}" for p in ex.problems]
                bad = []
                seeds_here = seed_list[: ex.seeds] if ex.seeds else seed_list
                budget = grader.limits_for(ex).timeout_s
                slowest = 0.0
                for seed in seeds_here:
                    grader.fixed_seed = seed
                    got = grader.grade_exercise("solution", rnb, ex, solution_cells)
                    slowest = max(slowest, got.duration)
                    if got.status != "passed":
                        bad.append(
                            f"the solution gets '{got.status}' with seed {seed}: {got.message}"
                        )
                        break
                grader.fixed_seed = seeds_here[-1]
                stub = grader.grade_exercise("stub", rnb, ex, stub_cells)
                if stub.status == "passed" or stub.points > 0:
                    bad.append("the released stub passes its check")
                prepared = grader.prepare(ex)
                mode = prepared.mode
                if prepared.check is not None and not prepared.takes_seed:
                    bad.append(
                        f"{ex.check_name} has no `seed` parameter, so the grader cannot draw "
                        "fresh inputs for it"
                    )
                line = (
                    f"{'ok ' if not bad else 'BAD'} {ex.key} ({ex.points:g} points, {mode} check): "
                    f"solution passes (seeds {', '.join(map(str, seeds_here))}) in at most "
                    f"{slowest:.1f} s of its {budget:g} s, stub gets '{stub.status}'"
                )
                progress(line if not bad else f"BAD {ex.key}: " + "; ".join(bad))
                problems += [f"{ex.key}: {b}" for b in bad]
            broken_path = Path(solutions) / BROKEN_DIR / f"{rnb.stem}.toml"
            if broken_path.exists():
                only = None if exercise is None else {ex.id for ex in exercises}
                problems += _validate_broken(
                    grader, rnb, solution_cells, broken_path, progress, only
                )
    finally:
        grader.close()
        grader.fixed_seed = None
    return problems
