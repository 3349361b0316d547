"""Printing live numbers so that every CPU prints the same text.

A number computed by a network forward pass, a rollout or a training run differs between CPUs in
its last bits (MKL, oneDNN and torch pick kernels per instruction set), and a long rollout can
amplify that into visible digits. The notebooks' stored outputs are compared by strict nbval on
every machine, so a live number is printed only at a precision its measured spread cannot
change:

    stable(156_000.5, spread=160, fmt=".2g")   # '1.6e+05', the same on every CPU
    stable(0.48, spread=0.01, fmt=".1f")        # '0.5'

Rounding alone is not enough: a value that sits next to a rounding boundary (0.449 with
``fmt=".1f"``) flips with the smallest drift. So when the outputs are being recorded
(``MINISAC_RECORDING=1``, which ``make notebooks`` sets), ``stable`` refuses a value that lies
within twice its spread of a boundary, and the author picks fewer digits. A value recorded that
far from the boundary prints the same on any machine whose drift stays within the spread.
Outside recording it just formats, so a student's notebook never fails here.

The spread passed in must be measured (tools/portability.py and tools/eval_spread.py run the
code under numeric profiles that emulate other CPUs); the cell says where its number came from.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

Formatter = str | Callable[[float], str]


class TooCloseToRounding(ValueError):
    """A live value lies so near a rounding boundary that another CPU could print it otherwise."""


def recording() -> bool:
    """True while stored outputs are being recorded (``MINISAC_RECORDING=1``)."""
    return os.environ.get("MINISAC_RECORDING") == "1"


def _formatter(fmt: Formatter) -> Callable[[float], str]:
    return fmt if callable(fmt) else (lambda x: format(x, fmt))


def stable(value: float, spread: float, fmt: Formatter = ".3g") -> str:
    """``value`` formatted with ``fmt``, checked (when recording) to survive a drift of ``spread``.

    Args:
        value: the live number.
        spread: the largest drift between machines, measured, in the units of ``value``
            (absolute, not relative: pass ``rel * abs(value)`` for a relative spread).
        fmt: a format spec (``".3g"``, ``".1f"``, ``".0%"``) or a function from float to text.

    Raises:
        TooCloseToRounding: while recording, if ``value ± 2·spread`` would print differently.
        ValueError: if ``spread`` is negative.
    """
    if spread < 0:
        raise ValueError(f"spread must be >= 0 (a size of drift), got {spread}")
    to_text = _formatter(fmt)
    text = to_text(float(value))
    if recording():
        margin = 2.0 * spread
        low, high = to_text(float(value) - margin), to_text(float(value) + margin)
        if not low == text == high:
            raise TooCloseToRounding(
                f"{value!r} prints as {text!r}, but within ±{margin:.3g} (twice the measured "
                f"spread) it prints as {low!r} or {high!r}: another CPU could print a different "
                "text. Print it with fewer digits, or mark the cell NBVAL_IGNORE_OUTPUT and "
                "assert it within a tolerance instead."
            )
    return text


def rounded(values, decimals: int, spread: float) -> np.ndarray:
    """``np.round(values, decimals)``, checked (when recording) like :func:`stable`, elementwise.

    For printing arrays of live numbers: ``print(rounded(log_probs, 4, spread=1e-6))`` prints
    what ``print(log_probs.round(4))`` would, and refuses while recording an entry within twice
    ``spread`` of a rounding boundary. Accepts numpy arrays, torch tensors and floats.
    """
    array = np.asarray(values.detach().numpy() if hasattr(values, "detach") else values)
    x = array.astype(float)
    if recording():
        margin = 2.0 * spread
        low, high = np.round(x - margin, decimals), np.round(x + margin, decimals)
        unstable = (low != np.round(x, decimals)) | (high != np.round(x, decimals))
        if unstable.any():
            where = tuple(int(i) for i in np.argwhere(unstable)[0])
            raise TooCloseToRounding(
                f"entry {where} = {x[where]!r} rounds differently within ±{margin:.3g} (twice the "
                f"measured spread) at {decimals} decimals: print fewer decimals, or ignore the "
                "cell's output and assert within a tolerance instead."
            )
    return np.round(array, decimals)  # in the input's own dtype, as .round(decimals) would


def compared_text(cell: dict) -> str:
    """The text of a code cell's outputs that strict nbval compares: streams, text/plain, errors.

    ``cell`` is a notebook cell as JSON (a dict); images and widget views are not compared.
    """
    parts = []
    for out in cell.get("outputs", []):
        if out["output_type"] == "stream":
            parts.append("".join(out["text"]))
        elif "text/plain" in out.get("data", {}):
            parts.append("".join(out["data"]["text/plain"]))
        elif out["output_type"] == "error":
            parts.append(f"{out['ename']}: {out['evalue']}")
    return "".join(parts)


def significant(digits: int) -> Callable[[float], str]:
    """A formatter: ``digits`` significant figures, written without an exponent (30900, 0.262)."""

    def to_text(x: float) -> str:
        return f"{float(f'{x:.{digits}g}'):g}"

    return to_text
