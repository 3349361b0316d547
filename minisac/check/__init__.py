"""Exercise checks: run a student's function on seeded random inputs, compare with minisac's
reference, and explain the most likely mistake when they disagree.

A check either prints one line starting with ``✅`` or raises :class:`CheckFailed` whose message
says which input was used, what was expected, what came back and what the mistake probably is.
The likely mistake is found by computing known-wrong variants of the reference ("the entropy
sign flipped", "max instead of min", ...) and seeing which one the student's answer matches.

Stage modules: :mod:`minisac.check.tabular` (foundation), and one module per stage.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

__all__ = ["CheckFailed", "NotImplementedYet", "call_student", "compare", "passed", "to_numpy"]


class CheckFailed(AssertionError):
    """An exercise check found a wrong answer. The message is meant for the student."""

    def _render_traceback_(self) -> list[str]:
        # IPython shows this instead of a traceback: the student needs the message, not the
        # frames of the checking code.
        return [
            f"{type(self).__name__}: {line}" if i == 0 else line
            for i, line in enumerate(str(self).splitlines())
        ]


class NotImplementedYet(CheckFailed):
    """The exercise still raises NotImplementedError."""


def to_numpy(x: Any) -> np.ndarray:
    """A float64 numpy copy of a number, array or torch tensor (detached)."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().double().numpy()
    return np.asarray(x, dtype=np.float64)


def call_student(fn: Callable, *args, exercise: str, **kwargs):
    """Call the student's function; turn a stub's NotImplementedError into a friendly failure."""
    if not callable(fn):
        raise CheckFailed(f"{exercise}: expected a function, got {type(fn).__name__}.")
    try:
        return fn(*args, **kwargs)
    except NotImplementedError:
        raise NotImplementedYet(
            f"{exercise}: not implemented yet. Fill in the cell above (replace "
            "`raise NotImplementedError()`), run it, then run this check again."
        ) from None
    except CheckFailed:
        raise
    except Exception as err:  # the student's code crashed: report it as a check failure
        raise CheckFailed(f"{exercise}: your function raised {type(err).__name__}: {err}") from err


def _describe(x: np.ndarray, limit: int = 6) -> str:
    flat = np.asarray(x).ravel()
    body = np.array2string(flat[:limit], precision=4, separator=", ")
    more = f" … ({flat.size} values, shape {tuple(np.shape(x))})" if flat.size > limit else ""
    return body + more


def compare(
    exercise: str,
    got: Any,
    expected: Any,
    *,
    inputs: str = "",
    atol: float = 1e-6,
    rtol: float = 1e-5,
    mistakes: Mapping[str, Any] | None = None,
    hint: str = "",
) -> None:
    """Raise :class:`CheckFailed` unless ``got`` matches ``expected`` (shape and values).

    Args:
        exercise: name shown to the student.
        inputs: a short description of the inputs used.
        mistakes: known-wrong answers by description; if ``got`` matches one, the message names it.
        hint: added to the message when no known mistake matches.
    """
    got_arr, exp_arr = to_numpy(got), to_numpy(expected)
    where = f" for {inputs}" if inputs else ""
    if got_arr.shape != exp_arr.shape:
        message = f"{exercise}: wrong shape{where}: expected {exp_arr.shape}, got {got_arr.shape}."
        for description, wrong in (mistakes or {}).items():
            if to_numpy(wrong).shape == got_arr.shape:
                message += f"\nLikely mistake: {description}."
                break
        raise CheckFailed(message)
    if np.allclose(got_arr, exp_arr, atol=atol, rtol=rtol, equal_nan=False):
        return
    message = (
        f"{exercise}: wrong values{where}.\n"
        f"  expected: {_describe(exp_arr)}\n"
        f"  got:      {_describe(got_arr)}"
    )
    if not np.all(np.isfinite(got_arr)):
        message += "\nYour result contains NaN or inf."
    for description, wrong in (mistakes or {}).items():
        wrong_arr = to_numpy(wrong)
        if wrong_arr.shape == got_arr.shape and np.allclose(
            got_arr, wrong_arr, atol=atol, rtol=rtol, equal_nan=True
        ):
            message += f"\nLikely mistake: {description}."
            break
    else:
        if hint:
            message += f"\nHint: {hint}"
    raise CheckFailed(message)


def passed(exercise: str, detail: str = "") -> None:
    """Print the one-line success message of a check."""
    print(f"✅ {exercise}: correct{' — ' + detail if detail else ''}.")
