"""What the notebook generators in ``tools/`` share: collecting cells and writing the file.

A generator builds its cells in order (``cells = Cells()``, then ``cells.md(...)`` and
``cells.code(...)``) and writes them with ``write_notebook(cells, path)``. Generators never
execute a notebook; execute it afterwards, in place, as each generator's docstring says, so
that its stored outputs come from this machine (strict nbval compares them).
"""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

NOTEBOOK_METADATA = {
    "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"},
    "language_info": {"name": "python"},
}


class Cells(list):
    """A notebook's cells, in order."""

    def md(self, text: str) -> None:
        """A markdown cell (leading and trailing blank lines dropped)."""
        self.append(new_markdown_cell(text.strip("\n")))

    def code(self, text: str, ignore_output: bool = False) -> None:
        """A code cell; ``ignore_output``: nbval does not compare its outputs, so the cell that
        follows it must assert what it shows, within a tolerance."""
        text = text.strip("\n")
        if ignore_output:
            text = "# NBVAL_IGNORE_OUTPUT\n" + text
        self.append(new_code_cell(text))

    def exercise(self, exercise_id: str, points: int, source: str) -> None:
        """An exercise cell (the solution; ``minisac.exercises build`` makes the stub) and the
        cell below it that runs its check, ``check.check_<exercise_id>(<exercise_id>)``."""
        self.append(
            new_code_cell(
                source.strip("\n"),
                metadata={"minisac": {"exercise": exercise_id, "points": points}},
            )
        )
        self.append(
            new_code_cell(
                f"check.check_{exercise_id}({exercise_id})",
                metadata={"minisac": {"check": exercise_id}},
            )
        )


def write_notebook(cells: list, path: Path) -> Path:
    """Write ``cells`` as a notebook (nbformat 4, Python 3 kernel) to ``path``."""
    nbformat.write(new_notebook(cells=list(cells), metadata=NOTEBOOK_METADATA), path)
    return path
