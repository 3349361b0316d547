"""Run an exercise notebook's cells in order and collect what each check cell said."""

import contextlib
import io
from pathlib import Path

import nbformat

from minisac.check import CheckFailed


def run_notebook_checks(path: Path) -> dict[str, Exception | None]:
    """Execute a notebook's code cells in order; return each check cell's outcome.

    The outcome is None when the check passed and the CheckFailed it raised otherwise. Other
    exceptions propagate: a setup cell that crashes is a bug in the notebook, not a failed check.
    """
    namespace: dict = {"__name__": "__main__"}
    outcomes: dict[str, Exception | None] = {}
    for cell in nbformat.read(path, as_version=4).cells:
        if cell.cell_type != "code" or cell.source.lstrip().startswith(("%", "!")):
            continue
        check_id = cell.metadata.get("minisac", {}).get("check")
        with contextlib.redirect_stdout(io.StringIO()):
            if check_id is None:
                exec(compile(cell.source, str(path), "exec"), namespace)
                continue
            try:
                exec(compile(cell.source, str(path), "exec"), namespace)
                outcomes[check_id] = None
            except CheckFailed as err:
                outcomes[check_id] = err
    return outcomes
