"""What a newcomer reads first agrees with what they see: notebook 00 ends with the words its
introduction says to wait for, and each exercise sheet names its lesson at the top."""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parent.parent
SHEETS = sorted((ROOT / "exercises").glob("*.ipynb"))


def test_notebook_00_ends_with_the_words_it_tells_you_to_wait_for():
    nb = nbformat.read(ROOT / "notebooks" / "00_setup_check.ipynb", as_version=4)
    intro = nb.cells[0].source
    wanted = re.search(r"When the last line says \*([^*]+)\*", intro).group(1)
    last = [c for c in nb.cells if c.cell_type == "code"][-1]
    printed = "".join(o.get("text", "") for o in last.outputs).strip().splitlines()[-1]
    assert printed.startswith(wanted), (
        f"the intro waits for {wanted!r}, the last line is {printed!r}"
    )


@pytest.mark.parametrize("sheet", SHEETS, ids=lambda p: p.stem)
def test_each_exercise_sheet_names_its_lesson_at_the_top(sheet):
    nb = nbformat.read(sheet, as_version=4)
    top = nb.cells[0]
    assert top.cell_type == "markdown"
    found = re.search(r"\*\*Lesson:\*\* `(notebooks/[\w.]+\.ipynb)`", top.source)
    assert found, (
        f"{sheet.name}: its first cell does not name its lesson (**Lesson:** `notebooks/…`)"
    )
    assert (ROOT / found.group(1)).is_file(), f"{sheet.name}: {found.group(1)} does not exist"
