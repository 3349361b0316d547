"""Refuse, before anything is installed, a Python that cannot install environment.lock.

Run by ``make setup`` with the interpreter it is about to use (``$(PYTHON)``). The lock is
compiled for CPython 3.11 (any 3.11.x), so another Python would otherwise fail deep inside pip
with "No matching distribution", which names a package, not the Python version.
"""

import sys

# Every pin of environment.lock installs from 3.11.0 on (Debian 12's python3.11 is 3.11.2):
# soupsieve is held at 2.10 (pyproject.toml: soupsieve<3), as its 3.x releases need 3.11.5;
# checked with `pip install --dry-run --no-deps --ignore-installed --python-version 3.11.0
# --target DIR -r environment.lock`.
OLDEST = (3, 11, 0)
SERIES = (3, 11)  # environment.lock is compiled for this minor version only


def supported(version: "tuple[int, int, int]") -> bool:  # a string: runs on old Pythons too
    """Whether CPython ``version`` (major, minor, micro) installs environment.lock."""
    return version[:2] == SERIES and version >= OLDEST


def main() -> int:
    found = tuple(sys.version_info[:3])
    if supported(found):
        return 0
    print(
        f"minisac needs CPython {SERIES[0]}.{SERIES[1]} (any {SERIES[0]}.{SERIES[1]}.x, "
        f"environment.lock is compiled for it); "
        f"{sys.executable} is {'.'.join(map(str, found))}.\n"
        f"Install one (Debian/Ubuntu: apt install python3.11 python3.11-venv; "
        f"or pyenv install 3.11; or https://www.python.org/downloads/) and run\n"
        f"  PYTHON=/path/to/python3.11 make setup",
        file=sys.stderr,
    )
    return 1


if __name__ == "__main__":
    sys.exit(main())
