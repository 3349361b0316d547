"""The stored-output rule: every output strict nbval compares is the same on every CPU.

README (Contributing) states the rule. This test reads every notebook under notebooks/ and checks
what can be checked without a second CPU:

1. A compared cell that computes something live (training, evaluation, rollouts, sampling, a
   backward pass, an environment step) and prints floats declares its tolerance in its metadata,
   ``tolerance={"rel": r}`` and/or ``{"abs": a}`` (the measured spread between machines, with a
   comment in the cell saying where it was measured), or ``{"exact": "why"}`` when what it prints
   cannot depend on the CPU.
2. Every float such a cell prints is printed at a precision its declared spread cannot change: the
   unit of its last digit is at least twice the spread. (Values near a rounding boundary are
   refused at recording time by ``minisac.portable.stable``.)
3. No assert compares a live result for equality with a stored one (a value read from a shipped
   file): across machines those agree only within a tolerance.

Cells marked ``NBVAL_IGNORE_OUTPUT`` are not compared; rules 1-2 skip them, rule 3 does not.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from minisac.portable import compared_text

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))

LIVE_CALL = re.compile(
    r"\b(train|evaluate|run_episodes|policy_rollouts|critic_vs_monte_carlo|rsample|sample|randn"
    r"|rand|backward|mean_and_log_std|act)\(|\.step\("
)
FLOAT = re.compile(
    r"(?<![\w.])[-+−]?(\d+)\.(\d+)(?:[eE]([-+]?\d+))?(%?)|(?<![\w.])(\d+)[eE]([-+]?\d+)"
)
STORED_SOURCE = re.compile(r"\b(?:read_csv|json\.loads?|load_sweep)\(")
LIVE_SOURCE = re.compile(r"\b(?:train|evaluate|run_episodes)\(")
ASSIGNMENT = re.compile(r"^\s*(\w+)\s*=\s*(.+)$", re.MULTILINE)
TIGHT_LITERAL = re.compile(r"\b1e-(?:[5-9]|1\d)\b")


def code_cells(notebook: Path) -> list[dict]:
    cells = json.loads(notebook.read_text(encoding="utf-8"))["cells"]
    return [c for c in cells if c["cell_type"] == "code"]


def float_units(text: str, literals: str = "") -> list[tuple[float, float]]:
    """(value, unit of its last printed digit) for each float written in ``text``.

    A number that also appears in ``literals`` (the cell's source) is a constant the code
    prints, like the 1e-6 of "below 1e-6: True", not a live result, and is left out.
    """
    found = []
    for m in FLOAT.finditer(text):
        if literals and m.group(0) in literals:
            continue
        if m.group(5):  # 2e+05: integer mantissa with an exponent
            exponent = int(m.group(6))
            found.append((float(f"{m.group(5)}e{exponent}"), 10.0**exponent))
            continue
        whole, decimals, exponent, percent = m.group(1), m.group(2), m.group(3), m.group(4)
        scale = (10.0 ** int(exponent) if exponent else 1.0) / (100.0 if percent else 1.0)
        value = float(f"{whole}.{decimals}") * scale
        found.append((value, 10.0 ** -len(decimals) * scale))
    return found


def declared_tolerance(cell: dict) -> dict | None:
    return cell.get("metadata", {}).get("tolerance")


def cells_and_ids(rule: str):
    for notebook in NOTEBOOKS:
        for index, cell in enumerate(code_cells(notebook)):
            yield pytest.param(notebook, index, cell, id=f"{notebook.stem}-cell{index}-{rule}")


def is_compared_live_cell_with_floats(cell: dict) -> bool:
    source = "".join(cell["source"])
    if "NBVAL_IGNORE_OUTPUT" in source or not LIVE_CALL.search(source):
        return False
    return bool(float_units(compared_text(cell)))


LIVE_CELLS = [p for p in cells_and_ids("digits") if is_compared_live_cell_with_floats(p.values[2])]


@pytest.mark.parametrize("notebook, index, cell", LIVE_CELLS)
def test_live_floats_are_printed_at_a_precision_their_spread_cannot_change(notebook, index, cell):
    where = f"{notebook.name}, code cell {index}"
    tolerance = declared_tolerance(cell)
    assert tolerance, (
        f"{where} computes live and prints floats, but declares no tolerance: add cell metadata "
        'tolerance={"rel": r} or {"abs": a} (the measured spread between machines, with a comment '
        'saying where it was measured), {"exact": "why"}, or mark it NBVAL_IGNORE_OUTPUT and '
        "assert within a tolerance in the next cell"
    )
    if "exact" in tolerance:
        assert str(tolerance["exact"]).strip(), f"{where}: say why the output is exact"
        return
    rel, absolute = float(tolerance.get("rel", 0.0)), float(tolerance.get("abs", 0.0))
    assert rel > 0 or absolute > 0, f"{where}: tolerance must give 'rel' or 'abs' > 0"
    for value, unit in float_units(compared_text(cell), literals="".join(cell["source"])):
        spread = rel * abs(value) + absolute
        assert unit >= 2 * spread, (
            f"{where} prints {value:g} to a last digit of {unit:g}, but its declared spread is "
            f"{spread:.3g}: print fewer digits (minisac.portable.stable) or ignore the output"
        )


def derived_names(source: str, roots: set[str]) -> set[str]:
    """``roots`` and every name assigned from an expression that mentions one of them."""
    names = set(roots)
    assignments = ASSIGNMENT.findall(source)
    for _ in range(len(assignments)):  # enough passes for any chain of assignments
        new = {t for t, rhs in assignments if set(re.findall(r"\b\w+\b", rhs)) & names}
        if new <= names:
            break
        names |= new
    return names


def stored_vs_live_equalities(notebook: Path) -> list[str]:
    """Assert lines that compare a live result with a stored one for (near-)equality."""
    source = "\n".join("".join(c["source"]) for c in code_cells(notebook))
    assignments = ASSIGNMENT.findall(source)
    stored = derived_names(source, {t for t, rhs in assignments if STORED_SOURCE.search(rhs)})
    live = derived_names(source, {t for t, rhs in assignments if LIVE_SOURCE.search(rhs)}) - stored
    bad = []
    for line in source.splitlines():
        if not line.lstrip().startswith("assert"):
            continue
        names = set(re.findall(r"\b\w+\b", line))
        tight = "==" in line or TIGHT_LITERAL.search(line) or "rel_tol=1e-6" in line
        if names & stored and names & live and tight:
            bad.append(line.strip())
    return bad


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.stem)
def test_no_assert_compares_a_live_result_with_a_stored_one_for_equality(notebook):
    bad = stored_vs_live_equalities(notebook)
    assert not bad, (
        f"{notebook.name}: a live result and a stored one agree only within a tolerance across "
        f"machines (measure it: tools/eval_spread.py), not exactly: {bad}"
    )


def test_the_digit_rule_catches_what_it_should():
    """The parser behind rule 2, on the drifts seen between an Intel and an AMD CPU."""
    assert float_units("sd 910") == []  # integers are not floats: sd is printed by stable()
    [(value, unit)] = float_units("final temperature α: 0.2317")
    assert math.isclose(value, 0.2317) and math.isclose(unit, 1e-4)
    [(value, unit)] = float_units("in 47.5% of all outputs")
    assert math.isclose(value, 0.475) and math.isclose(unit, 1e-3)
    [(value, unit)] = float_units("return 1.6e+05")
    assert math.isclose(value, 1.6e5) and math.isclose(unit, 1e4)


def test_the_equality_rule_catches_the_assert_that_failed_on_an_amd_cpu(tmp_path):
    """Rule 3 on notebook 05's old replay check, which held only on the recording CPU."""
    cells = [
        "evals = read_csv(RUN / 'eval.csv')\nfinal_row = evals['mean_return'][-1]",
        "replayed = evaluate(snapshot, episodes=5)",
        "assert abs(replayed['mean_return'] - final_row) <= 1e-6 * abs(final_row)",
        "assert abs(replayed['mean_return'] - evals['mean_return'][-1]) <= 1e-2 * 2e5",
    ]
    notebook = tmp_path / "nb.ipynb"
    notebook.write_text(
        json.dumps({"cells": [{"cell_type": "code", "source": c, "outputs": []} for c in cells]})
    )
    assert stored_vs_live_equalities(notebook) == [cells[2]]
