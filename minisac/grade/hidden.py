"""Hidden tests: an instructor's extra tests, kept out of the release and out of the sandbox.

Put Python files in a folder of your own (never inside the minisac package or exercises/) and
pass it with ``--hidden-tests DIR``. A hidden test is a function marked with
:func:`hidden_test`; it receives the student's function (a proxy to the sandbox, exactly as a
check does) and a seed, and raises ``AssertionError`` or ``CheckFailed`` when the answer is
wrong::

    import numpy as np
    from minisac.grade import hidden_test

    @hidden_test("soft_policy_improvement")
    def rows_sum_to_one(fn, seed):
        Q = np.random.default_rng(seed).normal(size=(5, 3))
        assert np.allclose(fn(Q, 0.7).sum(axis=1), 1.0)

Hidden tests run in the grader, after the exercise's own check has passed; the exercise's
points need every one of its hidden tests to pass. Feedback names a failed hidden test and
nothing more. ``"<notebook>/<id>"`` targets one notebook when ids repeat across notebooks.
"""

from __future__ import annotations

import hashlib
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

__all__ = ["hidden_test", "HiddenTest", "load_hidden_tests", "hidden_tests_digest"]

_MARK = "__minisac_hidden_test__"


def hidden_test(exercise: str, name: str | None = None) -> Callable:
    """Mark ``fn(student_function, seed)`` as a hidden test of ``exercise``."""

    def mark(fn: Callable) -> Callable:
        setattr(fn, _MARK, (str(exercise), name or fn.__name__))
        return fn

    return mark


@dataclass(frozen=True)
class HiddenTest:
    exercise: str  # "<id>" or "<notebook>/<id>"
    name: str
    fn: Callable
    source: str  # file it came from

    def applies_to(self, notebook: str, exercise_id: str) -> bool:
        return self.exercise in (exercise_id, f"{notebook}/{exercise_id}")


def _files(directory: Path) -> list[Path]:
    return sorted(p for p in Path(directory).rglob("*.py") if not p.name.startswith("."))


def check_location(directory: Path, forbidden: list[Path]) -> None:
    """Refuse a hidden-tests folder inside the package or the release."""
    where = Path(directory).resolve()
    for place in forbidden:
        place = place.resolve()
        if where == place or place in where.parents:
            raise ValueError(
                f"the hidden tests in {directory} are inside {place}, which students receive; "
                "keep them in a folder of your own outside the course repository's package "
                "and release"
            )


def load_hidden_tests(directory: Path) -> list[HiddenTest]:
    """Import every ``*.py`` under ``directory`` and collect its marked functions."""
    tests = []
    for index, path in enumerate(_files(directory)):
        spec = importlib.util.spec_from_file_location(f"_minisac_hidden_{index}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        for value in vars(module).values():
            mark = getattr(value, _MARK, None)
            if callable(value) and mark:
                tests.append(HiddenTest(mark[0], mark[1], value, str(path)))
    return tests


def hidden_tests_digest(directory: Path | None) -> str:
    digest = hashlib.sha256()
    if directory is not None:
        for path in _files(directory):
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()
