"""Build the student exercise notebooks in ``exercises/`` from the solutions in ``solutions/``.

The convention
--------------
* A solution notebook marks the code a student must write::

      def soft_policy_improvement(Q, alpha):
          ### BEGIN SOLUTION
          return softmax(Q / alpha, axis=1)
          ### END SOLUTION

* ``python -m minisac.exercises build`` replaces each marked region by ``# YOUR CODE HERE`` and
  ``raise NotImplementedError()``, at the indentation of the BEGIN marker, clears all outputs,
  keeps cell ids and tags, and tags each graded cell (one that held a region) with a stable
  ``exercise:<id>`` tag. The id comes from the cell metadata ``{"minisac": {"exercise": ...}}``;
  when that is missing it is the name of the first function defined in the cell.
* Unclosed, nested or stray markers are refused with the file, cell and line.
* ``exercises/`` is generated: never edit it by hand. ``python -m minisac.exercises check``
  exits non-zero when it is stale, and the test suite runs that check.
"""

from __future__ import annotations

import argparse
import copy
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import nbformat

BEGIN = "### BEGIN SOLUTION"
END = "### END SOLUTION"
STUB_LINES = ("# YOUR CODE HERE", "raise NotImplementedError()")
EXERCISE_TAG_PREFIX = "exercise:"
ROOT = Path(__file__).resolve().parent.parent

__all__ = ["MarkerError", "strip_solution", "build_notebook", "build_all", "exercise_id", "main"]


class MarkerError(ValueError):
    """A solution notebook has a malformed BEGIN/END SOLUTION marker."""


@dataclass(frozen=True)
class _Where:
    path: str
    cell: int

    def at(self, line: int) -> str:
        return f"{self.path}, cell {self.cell}, line {line}"


def strip_solution(source: str, where: _Where | None = None) -> tuple[str, int]:
    """Replace each marked region of one cell's source by the stub. Returns (stub, n_regions)."""
    where = where or _Where("<source>", 0)
    out: list[str] = []
    inside_since: int | None = None
    regions = 0
    for number, line in enumerate(source.splitlines(), start=1):
        stripped = line.strip()
        if stripped == BEGIN:
            if inside_since is not None:
                raise MarkerError(
                    f"{where.at(number)}: nested '{BEGIN}' (the region opened at line "
                    f"{inside_since} is not closed yet)"
                )
            inside_since = number
            indent = line[: len(line) - len(line.lstrip())]
            out.extend(indent + stub for stub in STUB_LINES)
            regions += 1
        elif stripped == END:
            if inside_since is None:
                raise MarkerError(f"{where.at(number)}: '{END}' without a matching '{BEGIN}'")
            inside_since = None
        elif BEGIN in line or END in line:
            raise MarkerError(
                f"{where.at(number)}: a solution marker must stand alone on its line: {line!r}"
            )
        elif inside_since is None:
            out.append(line)
    if inside_since is not None:
        raise MarkerError(f"{where.at(inside_since)}: '{BEGIN}' is never closed by '{END}'")
    return "\n".join(out), regions


_DEF = re.compile(r"^\s*def\s+([A-Za-z_]\w*)", re.MULTILINE)


def exercise_id(cell, notebook_stem: str) -> str:
    """The stable id of a graded cell: its metadata id, else the first function it defines."""
    meta = cell.get("metadata", {}).get("minisac", {})
    if meta.get("exercise"):
        return str(meta["exercise"])
    match = _DEF.search(cell.get("source", ""))
    if match:
        return match.group(1)
    raise MarkerError(
        f"{notebook_stem}: a graded cell defines no function and has no "
        "metadata minisac.exercise id; add one"
    )


def build_notebook(solution_path: Path) -> nbformat.NotebookNode:
    """The exercise version of one solution notebook (in memory)."""
    nb = nbformat.read(solution_path, as_version=4)
    stub = copy.deepcopy(nb)
    stub.metadata.pop("jupytext", None)  # a released sheet is plain, not paired with a .py
    seen: set[str] = set()
    for index, cell in enumerate(stub.cells):
        cell.metadata.pop("lines_to_next_cell", None)  # jupytext's layout hint for the .py source
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
        where = _Where(
            str(
                solution_path.relative_to(ROOT)
                if solution_path.is_relative_to(ROOT)
                else solution_path
            ),
            index,
        )
        source, regions = strip_solution(cell.source, where)
        if regions == 0:
            continue
        if cell.cell_type != "code":
            raise MarkerError(f"{where.at(1)}: solution markers are only allowed in code cells")
        ex_id = exercise_id(cell, solution_path.stem)
        if ex_id in seen:
            raise MarkerError(
                f"{where.at(1)}: exercise id {ex_id!r} is used twice in this notebook"
            )
        seen.add(ex_id)
        cell.source = source
        tags = [t for t in cell.metadata.get("tags", []) if not t.startswith(EXERCISE_TAG_PREFIX)]
        cell.metadata["tags"] = tags + [EXERCISE_TAG_PREFIX + ex_id]
        cell.metadata.setdefault("minisac", {})["exercise"] = ex_id
    return stub


def _serialise(nb: nbformat.NotebookNode) -> str:
    return nbformat.writes(nb) + "\n"


def build_all(
    solutions: Path = ROOT / "solutions",
    exercises: Path = ROOT / "exercises",
    check_only: bool = False,
) -> list[str]:
    """Build every ``solutions/*.ipynb`` into ``exercises/``. Returns the stale or written paths.

    With ``check_only`` nothing is written: the returned list names the exercise notebooks that
    are missing, different from what would be built, or left over without a solution.
    """
    changed: list[str] = []
    expected = set()
    for solution in sorted(solutions.glob("*.ipynb")):
        target = exercises / solution.name
        expected.add(target.name)
        text = _serialise(build_notebook(solution))
        if target.exists() and target.read_text(encoding="utf-8") == text:
            continue
        changed.append(str(target))
        if not check_only:
            exercises.mkdir(parents=True, exist_ok=True)
            target.write_text(text, encoding="utf-8")
    for leftover in sorted(exercises.glob("*.ipynb")):
        if leftover.name not in expected:
            changed.append(f"{leftover} (no solution notebook)")
            if not check_only:
                leftover.unlink()
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m minisac.exercises", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "verb",
        choices=["build", "check"],
        help="build: regenerate exercises/; check: fail if exercises/ is stale",
    )
    parser.add_argument("--solutions", type=Path, default=ROOT / "solutions")
    parser.add_argument("--exercises", type=Path, default=ROOT / "exercises")
    args = parser.parse_args(argv)
    try:
        changed = build_all(args.solutions, args.exercises, check_only=args.verb == "check")
    except MarkerError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.verb == "check":
        if changed:
            print(
                "exercises/ is stale; run `python -m minisac.exercises build`:\n  "
                + "\n  ".join(changed),
                file=sys.stderr,
            )
            return 1
        print("exercises/ is up to date")
        return 0
    print("\n".join(f"wrote {p}" for p in changed) or "exercises/ already up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
