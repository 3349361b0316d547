"""Learning curves that a check hands to whoever runs it.

A learning check (the capstone's) trains the student's agent and gets back its evaluations,
``[(step, mean_return), …]``. It passes them to :func:`record_curve` whether it then passes or
fails. In a notebook nobody collects them (the live plot already shows the curve); the grader
runs each check inside :func:`collect_curves` and keeps the last curve with the result, and the
student's feedback page draws it (:func:`minisac.grade.report.feedback_html`).

A curve is plain data, safe to store as JSON::

    {"exercise": str, "steps": [int, …], "returns": [float, …], "threshold": float | None,
     "reference": {"label": str, "steps": [int, …], "returns": [float, …]} | None,
     "ylabel": str}
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterable, Iterator
from typing import Any

__all__ = ["MAX_POINTS", "collect_curves", "learning_curve", "record_curve"]

MAX_POINTS = 1000  # a curve keeps at most this many points (the first ones)
_collectors: list[list[dict[str, Any]]] = []


def _points(pairs: Iterable[Any]) -> tuple[list[int], list[float]]:
    """(steps, returns) of the well-formed, finite ``(step, value)`` pairs, in order."""
    steps: list[int] = []
    values: list[float] = []
    for pair in pairs:
        if len(steps) >= MAX_POINTS:
            break
        try:
            step, value = pair
            step, value = int(step), float(value)
        except (TypeError, ValueError, OverflowError):
            continue
        if math.isfinite(value):
            steps.append(step)
            values.append(value)
    return steps, values


def _finite_or_none(value: Any) -> float | None:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def learning_curve(
    exercise: str,
    evaluations: Iterable[Any],
    *,
    threshold: float | None = None,
    reference: Iterable[Any] | None = None,
    reference_label: str = "reference",
    ylabel: str = "mean evaluation return",
) -> dict[str, Any]:
    """The curve as plain data (see the module docstring); malformed points are left out."""
    steps, returns = _points(evaluations)
    curve: dict[str, Any] = {
        "exercise": str(exercise),
        "steps": steps,
        "returns": returns,
        "threshold": _finite_or_none(threshold),
        "reference": None,
        "ylabel": str(ylabel),
    }
    if reference is not None:
        ref_steps, ref_returns = _points(reference)
        curve["reference"] = {
            "label": str(reference_label),
            "steps": ref_steps,
            "returns": ref_returns,
        }
    return curve


def record_curve(exercise: str, evaluations: Iterable[Any], **options: Any) -> None:
    """Hand the student's curve to the innermost :func:`collect_curves`, if one is running.

    ``options`` are those of :func:`learning_curve`. Outside the grader this does nothing.
    """
    if _collectors:
        _collectors[-1].append(learning_curve(exercise, evaluations, **options))


@contextlib.contextmanager
def collect_curves() -> Iterator[list[dict[str, Any]]]:
    """Collect the curves the checks run in this block record (a list, filled as they come)."""
    found: list[dict[str, Any]] = []
    _collectors.append(found)
    try:
        yield found
    finally:
        for i in reversed(range(len(_collectors))):  # by identity: empty lists compare equal
            if _collectors[i] is found:
                del _collectors[i]
                break
