"""`make setup` refuses a Python that cannot install environment.lock, before pip runs, and says
what it needs and how to get it (tools/check_python.py)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "tools" / "check_python.py"


OTHER_PYTHONS = ("python3.12", "python3.13", "python3.10") + tuple(
    str(p) for p in sorted(Path.home().glob(".pyenv/versions/3.1[023]*/bin/python"))
)


def runs(python: str) -> bool:
    try:
        return subprocess.run([python, "-c", "pass"], capture_output=True).returncode == 0
    except OSError:
        return False


def load_check():
    spec = importlib.util.spec_from_file_location("check_python", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("version", [(3, 11, 0), (3, 11, 2), (3, 11, 7), (3, 11, 14)])
def test_every_3_11_is_accepted(version):
    assert load_check().supported(version)


@pytest.mark.parametrize("version", [(3, 10, 14), (3, 12, 1), (3, 13, 0)])
def test_other_versions_are_refused(version):
    assert not load_check().supported(version)


def test_this_python_passes():
    done = subprocess.run([sys.executable, str(SCRIPT)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_a_refusal_names_the_version_found_and_how_to_get_3_11():
    """Run under another interpreter when one is installed (pyenv's, for instance)."""
    python = next((name for name in OTHER_PYTHONS if runs(name)), None)
    if python is None:
        pytest.skip(f"none of {', '.join(OTHER_PYTHONS)} runs here, so none can be refused")
    done = subprocess.run([python, str(SCRIPT)], capture_output=True, text=True)
    assert done.returncode == 1
    assert "needs CPython 3.11 (any 3.11.x" in done.stderr
    assert "PYTHON=/path/to/python3.11 make setup" in done.stderr


def test_the_lock_pins_a_soupsieve_that_works_on_every_3_11():
    """soupsieve 3.x needs Python >= 3.11.5 (3.0 was yanked for it: possessive quantifiers)."""
    lock = (ROOT / "environment.lock").read_text().splitlines()
    pin = next(line for line in lock if line.startswith("soupsieve=="))
    major = int(pin.split("==")[1].split(".")[0])
    assert major < 3, f"{pin} requires Python >= 3.11.5; pin soupsieve<3"
