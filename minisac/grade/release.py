"""What is graded: the released notebooks in ``exercises/`` and the points in ``solutions/``.

A released notebook holds, for each exercise, a graded cell (tag ``exercise:<id>``, metadata
``{"minisac": {"exercise": id, "points": N}}``) and a check cell (metadata
``{"minisac": {"check": id}}``) that calls the check with the name of the student's function,
e.g. ``check.check_soft_policy_improvement(soft_policy_improvement)``. Every other code cell is
the instructor's setup and runs before the student's cells, unless it carries the tag
``grade:skip`` (use it for slow demonstrations and plots).
"""

from __future__ import annotations

import ast
import importlib
import inspect
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from minisac.exercises import EXERCISE_TAG_PREFIX

__all__ = [
    "Exercise",
    "ReleasedCell",
    "ReleasedNotebook",
    "ReleaseError",
    "load_release",
    "in_place_contract",
]

SKIP_TAG = "grade:skip"


class ReleaseError(ValueError):
    """The released notebooks do not follow the exercise convention."""


@dataclass
class ReleasedCell:
    index: int
    cell_type: str
    source: str
    tags: list[str]
    exercise: str | None = None  # the id, for a graded cell
    check_for: str | None = None  # the id, for a check cell

    @property
    def skipped(self) -> bool:
        return SKIP_TAG in self.tags


@dataclass
class Exercise:
    notebook: str
    id: str
    points: float
    cell_index: int
    function: str  # the expression the check cell passes to the check (the student's name)
    check_name: str  # dotted name of the check function
    check_kwargs: dict[str, Any] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    timeout: float | None = None  # seconds, from the cell metadata: overrides --timeout
    seeds: int | None = None  # how many seeds `validate` tries (metadata), else --seeds

    @property
    def key(self) -> str:
        return f"{self.notebook}/{self.id}"

    def resolve_check(self):
        """Import the check function (in the grader: instructor code only)."""
        return import_dotted(self.check_name)


@dataclass
class ReleasedNotebook:
    stem: str
    path: Path
    cells: list[ReleasedCell]
    exercises: list[Exercise]
    aliases: dict[str, str]  # names bound by the setup cells' imports -> dotted module path
    imports: list[str]  # modules the setup cells import (the sandbox pre-imports them)

    @property
    def name(self) -> str:
        return self.path.name

    def exercise(self, ex_id: str) -> Exercise:
        for ex in self.exercises:
            if ex.id == ex_id:
                return ex
        raise KeyError(ex_id)


def import_dotted(dotted: str) -> Any:
    """Import ``package.module.attr.attr`` (the longest importable module prefix, then getattr)."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for part in parts[cut:]:
            obj = getattr(obj, part)
        return obj
    raise ImportError(f"cannot import {dotted}")


def import_aliases(sources: list[str]) -> tuple[dict[str, str], list[str]]:
    """Names bound by import statements in these sources, and the modules they import."""
    aliases: dict[str, str] = {}
    modules: list[str] = []
    for source in sources:
        try:
            tree = ast.parse(source)
        except SyntaxError:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    modules.append(alias.name)
                    if alias.asname:
                        aliases[alias.asname] = alias.name
                    else:
                        root = alias.name.split(".")[0]
                        aliases[root] = root
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                modules.append(node.module)
                for alias in node.names:
                    if alias.name != "*":
                        aliases[alias.asname or alias.name] = f"{node.module}.{alias.name}"
    return aliases, list(dict.fromkeys(modules))


def dotted_name(node: ast.AST) -> str | None:
    """``a.b.c`` for a Name/Attribute chain, else None."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return ".".join(reversed(parts))
    return None


def _source(cell: dict) -> str:
    source = cell.get("source", "")
    return "".join(source) if isinstance(source, list) else str(source)


def _read_cells(path: Path) -> list[ReleasedCell]:
    nb = json.loads(path.read_text(encoding="utf-8"))
    cells = []
    for index, cell in enumerate(nb.get("cells", [])):
        meta = cell.get("metadata", {}) or {}
        tags = list(meta.get("tags", []) or [])
        minisac_meta = meta.get("minisac", {}) or {}
        exercise = next(
            (t[len(EXERCISE_TAG_PREFIX) :] for t in tags if t.startswith(EXERCISE_TAG_PREFIX)),
            minisac_meta.get("exercise"),
        )
        cells.append(
            ReleasedCell(
                index=index,
                cell_type=cell.get("cell_type", ""),
                source=_source(cell),
                tags=tags,
                exercise=str(exercise) if exercise and cell.get("cell_type") == "code" else None,
                check_for=str(minisac_meta["check"]) if minisac_meta.get("check") else None,
            )
        )
    return cells


def _exercise_metadata(path: Path | None) -> dict[str, dict]:
    """Exercise id -> its graded cell's ``minisac`` metadata (points, timeout, seeds)."""
    if path is None or not path.exists():
        return {}
    found = {}
    for cell in json.loads(path.read_text(encoding="utf-8")).get("cells", []):
        meta = (cell.get("metadata", {}) or {}).get("minisac", {}) or {}
        if meta.get("exercise"):
            found[str(meta["exercise"])] = dict(meta)
    return found


def _limit(meta: dict, key: str, kind: type, where: str) -> Any:
    """A positive number from an exercise's metadata, or None; anything else is refused."""
    value = meta.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0:
        raise ReleaseError(
            f"{where}: the cell metadata's minisac.{key} must be a positive number, got {value!r}"
        )
    return kind(value)


def _parse_check_call(source: str, aliases: dict[str, str]) -> tuple[str, str, dict, list[str]]:
    """(check dotted name, student expression, literal kwargs, problems) of a check cell."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = dotted_name(node.func)
        if not name or not name.split(".")[-1].startswith("check"):
            continue
        problems = []
        head, _, rest = name.partition(".")
        base = aliases.get(head, head)
        check_name = f"{base}.{rest}" if rest else base
        if node.args:
            function = ast.unparse(node.args[0])
        else:
            function = next((ast.unparse(k.value) for k in node.keywords if k.arg == "fn"), "")
        if not function:
            problems.append("the check call passes no function")
        kwargs = {}
        for keyword in node.keywords:
            if keyword.arg in (None, "fn", "seed"):
                continue
            try:
                kwargs[keyword.arg] = ast.literal_eval(keyword.value)
            except ValueError:
                problems.append(
                    f"the check's argument {keyword.arg}= is not a literal; the grader "
                    "cannot evaluate it outside the notebook"
                )
        if len(node.args) > 1:
            problems.append("the check call passes extra positional arguments; use keywords")
        return check_name, function, kwargs, problems
    raise ReleaseError("no call to a check_... function")


def load_notebook(path: Path, solutions: Path | None = None) -> ReleasedNotebook:
    cells = _read_cells(path)
    setup_sources = [
        c.source
        for c in cells
        if c.cell_type == "code" and c.exercise is None and c.check_for is None and not c.skipped
    ]
    aliases, imports = import_aliases(setup_sources)
    metadata = _exercise_metadata(path)
    for ex_id, meta in _exercise_metadata(solutions / path.name if solutions else None).items():
        metadata[ex_id] = {**metadata.get(ex_id, {}), **meta}  # the solution's wins
    exercises = []
    for cell in cells:
        if cell.exercise is None:
            continue
        check_cells = [c for c in cells if c.check_for == cell.exercise]
        problems = []
        check_name, function, kwargs = "", "", {}
        if not check_cells:
            problems.append("no check cell (metadata minisac.check) for this exercise")
        else:
            try:
                check_name, function, kwargs, problems = _parse_check_call(
                    check_cells[0].source, aliases
                )
            except (ReleaseError, SyntaxError) as err:
                problems.append(f"its check cell cannot be read: {err}")
        meta = metadata.get(cell.exercise, {})
        ex_points = meta.get("points")
        if ex_points is None:
            problems.append("no points in the cell metadata (minisac.points); counting 1")
            ex_points = 1.0
        exercises.append(
            Exercise(
                notebook=path.stem,
                id=cell.exercise,
                points=float(ex_points),
                cell_index=cell.index,
                function=function,
                check_name=check_name,
                check_kwargs=kwargs,
                problems=problems,
                timeout=_limit(meta, "timeout", float, f"{path.name}/{cell.exercise}"),
                seeds=_limit(meta, "seeds", int, f"{path.name}/{cell.exercise}"),
            )
        )
    return ReleasedNotebook(path.stem, path, cells, exercises, aliases, imports)


def load_release(exercises: Path, solutions: Path | None = None) -> list[ReleasedNotebook]:
    """Every released notebook that has at least one exercise, in file order."""
    notebooks = []
    for path in sorted(Path(exercises).glob("*.ipynb")):
        nb = load_notebook(path, solutions)
        if nb.exercises:
            notebooks.append(nb)
    if not notebooks:
        raise ReleaseError(
            f"no exercise notebooks in {exercises}; run `python -m minisac.grade build`"
        )
    return notebooks


def check_takes_seed(check) -> bool:
    try:
        return "seed" in inspect.signature(check).parameters
    except (TypeError, ValueError):
        return False


def grading_mode(check) -> str:
    """``remote`` (the default: the check runs in the grader) or ``sandbox`` (opt-in, weaker)."""
    mode = getattr(check, "grading", None)
    if mode is None:
        module = inspect.getmodule(check)
        modes = getattr(module, "GRADING", {}) or {}
        mode = modes.get(getattr(check, "__name__", ""), "remote")
    return "sandbox" if mode == "sandbox" else "remote"


# Exercises whose functions change their arguments in place by contract. Better declared by the
# check module (``IN_PLACE = {"check_polyak_update"}``) or the check (``check.in_place = True``).
KNOWN_IN_PLACE = frozenset(
    {"minisac.check.stage2.check_polyak_update", "minisac.check.stage3.check_sac_update"}
)


def in_place_contract(exercise: Exercise, check) -> bool:
    """Whether the exercise's function changes its arguments in place by contract.

    Then the grader copies such changes back into the check's arguments. Otherwise it copies
    nothing back, and a change in place fails the exercise (the check's inputs stay its own).
    """
    declared = getattr(check, "in_place", None)
    if declared is not None:
        return bool(declared)
    module = inspect.getmodule(check)
    names = getattr(module, "IN_PLACE", ()) or ()
    name = getattr(check, "__name__", "")
    return name in names or exercise.check_name in KNOWN_IN_PLACE
