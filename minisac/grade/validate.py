"""``validate``: every check passes on its solution and fails on its stub, through the grader.

For every notebook in ``solutions/`` and every exercise in it, the solution's cell is graded
exactly as a student's would be (grafted into the release, run in the sandbox, checked from
the grader) with the notebook's seed 0 and with random seeds, and must get full marks; the
released stub must get none. Also reported: a stale ``exercises/``, exercises without points
or check cell, checks that cannot be imported, and a solution that uses its own reference.
"""

from __future__ import annotations

import secrets
from collections.abc import Callable
from pathlib import Path

from minisac.exercises import build_all
from minisac.grade import remote
from minisac.grade.runner import GradeConfig, Grader, sandbox_warnings
from minisac.grade.submission import find_cells, read_notebook

__all__ = ["validate"]


def validate(
    solutions: Path,
    exercises: Path,
    *,
    seeds: int = 2,
    limits: remote.Limits | None = None,
    hidden_tests: Path | None = None,
    progress: Callable[[str], None] = print,
) -> list[str]:
    """Check the whole release. Returns the problems found (empty: all good)."""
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
    seed_list = [0] + [secrets.randbelow(2**31) for _ in range(max(seeds - 1, 0))]
    try:
        for rnb in grader.release:
            solution = read_notebook(Path(solutions) / rnb.name)
            if solution.error:
                problems.append(
                    f"{rnb.name}: the solution notebook cannot be read: {solution.error}"
                )
                continue
            solution_cells = find_cells(solution, rnb)
            stub_cells = find_cells(read_notebook(rnb.path), rnb)
            for ex in rnb.exercises:
                problems += [f"{ex.key}: {p}" for p in ex.problems]
                bad = []
                seeds_here = seed_list[: ex.seeds] if ex.seeds else seed_list
                for seed in seeds_here:
                    grader.fixed_seed = seed
                    got = grader.grade_exercise("solution", rnb, ex, solution_cells)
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
                    f"solution passes (seeds {', '.join(map(str, seeds_here))}), "
                    f"stub gets '{stub.status}'"
                )
                progress(line if not bad else f"BAD {ex.key}: " + "; ".join(bad))
                problems += [f"{ex.key}: {b}" for b in bad]
    finally:
        grader.close()
        grader.fixed_seed = None
    return problems
