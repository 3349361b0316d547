"""Every notebook agrees with its jupytext source: same cells, same order, same metadata.

The ``.py`` percent scripts beside the notebooks are what authors edit (in an editor, or in
JupyterLab, which saves both through the pairing in jupytext.toml). A notebook whose cells drifted
from its source (an edit to one that never reached the other) fails here, with the first
differing lines and the command that brings them back together.
"""

from __future__ import annotations

import difflib
from pathlib import Path

import jupytext
import pytest
from jupytext.config import load_jupytext_config

ROOT = Path(__file__).resolve().parent.parent
PAIRED_DIRS = ["notebooks", "solutions"]
NOTEBOOKS = sorted(p for d in PAIRED_DIRS for p in (ROOT / d).glob("*.ipynb"))
SOURCES = sorted(p for d in PAIRED_DIRS for p in (ROOT / d).glob("*.py"))


def as_source_text(notebook: Path) -> str:
    """The percent script jupytext writes for ``notebook`` under its folder's jupytext.toml."""
    config = load_jupytext_config(str(notebook))
    return jupytext.writes(jupytext.read(notebook), fmt="py:percent", config=config)


def test_every_notebook_has_a_source_and_every_source_a_notebook():
    assert NOTEBOOKS, "no notebooks found"
    assert {p.with_suffix("") for p in NOTEBOOKS} == {p.with_suffix("") for p in SOURCES}, (
        "each notebooks/ and solutions/ .ipynb needs its .py source and the other way round: "
        "create a missing notebook with `make notebooks NB=<source.py>`"
    )


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_notebook_matches_its_source(notebook):
    source = notebook.with_suffix(".py")
    expected, actual = source.read_text(encoding="utf-8"), as_source_text(notebook)
    if expected != actual:
        diff = "\n".join(
            list(
                difflib.unified_diff(
                    expected.splitlines(),
                    actual.splitlines(),
                    f"{source.name} (source)",
                    f"{notebook.name} (notebook)",
                    lineterm="",
                )
            )[:40]
        )
        pytest.fail(
            f"{notebook.relative_to(ROOT)} and its source disagree. If the source is right, run "
            f"`make notebooks NB={source.relative_to(ROOT)}`; if the notebook is right, "
            f"`jupytext --sync {notebook.relative_to(ROOT)}`.\n{diff}",
            pytrace=False,
        )
