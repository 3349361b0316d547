"""Bring notebooks up to date with their jupytext sources and record their outputs (`make notebooks`).

Every ``notebooks/NAME.ipynb`` and ``solutions/NAME.ipynb`` is paired with a percent-format source
``NAME.py``. This script, for each source given (default: all of them):

1. updates the ``.ipynb`` from the ``.py`` with ``jupytext --update``: the cells' text and
   metadata come from the source; cell ids and outputs of unchanged cells are kept;
2. executes a course notebook (``notebooks/``) in place, top to bottom, with
   ``MINISAC_RECORDING=1`` (so ``minisac.portable.stable`` refuses live numbers printed too close
   to a rounding boundary), ``MUJOCO_GL=egl`` and one OpenMP thread: the outputs strict nbval
   compares. Solution sheets are not executed (their outputs are never shipped);
3. rebuilds ``exercises/`` from ``solutions/``.

    python tools/make_notebooks.py                                  # everything
    python tools/make_notebooks.py notebooks/06_what_makes_sac_work.py
    python tools/make_notebooks.py --no-execute notebooks/02_maximum_entropy_rl.py
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def sources(given: list[str]) -> list[Path]:
    """The .py sources to process; an .ipynb path is taken to mean its paired source."""
    if not given:
        return sorted([*ROOT.glob("notebooks/*.py"), *ROOT.glob("solutions/*.py")])
    paths = [(ROOT / g).resolve().with_suffix(".py") for g in given]
    missing = [p for p in paths if not p.is_file()]
    if missing:
        sys.exit(f"no such notebook source: {', '.join(map(str, missing))}")
    return paths


def update_notebook(source: Path) -> Path:
    """Write the source's cells into its paired .ipynb (created if missing), keeping outputs."""
    subprocess.run([BIN / "jupytext", "--quiet", "--to", "ipynb", "--update", source], check=True)
    return source.with_suffix(".ipynb")


def execute_notebook(notebook: Path) -> None:
    """Execute a course notebook in place, as strict nbval will compare it."""
    env = {**os.environ, "MINISAC_RECORDING": "1", "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
    command = [BIN / "jupyter", "nbconvert", "--to", "notebook", "--execute", "--inplace"]
    command += ["--ExecutePreprocessor.timeout=1800", "--ExecutePreprocessor.record_timing=False"]
    subprocess.run([*command, notebook], check=True, env=env, cwd=notebook.parent)
    drop_timestamps(notebook)


def drop_timestamps(notebook: Path) -> None:
    """Remove the execution timestamps of older runs, so a diff shows only what changed."""
    nb = nbformat.read(notebook, as_version=4)
    stamped = [c for c in nb.cells if "execution" in c.metadata]
    for cell in stamped:
        del cell.metadata["execution"]
    if stamped:
        nbformat.write(nb, notebook)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sources", nargs="*", help="notebook sources (.py) or notebooks (.ipynb)")
    parser.add_argument("--no-execute", action="store_true", help="update the cells only")
    args = parser.parse_args(argv)
    for source in sources(args.sources):
        notebook = update_notebook(source)
        if source.parent.name == "notebooks" and not args.no_execute:
            print(f"executing {notebook.relative_to(ROOT)}", flush=True)
            execute_notebook(notebook)
    subprocess.run([sys.executable, "-m", "minisac.exercises", "build"], check=True, cwd=ROOT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
