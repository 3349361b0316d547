"""Refuse, before anything is installed, a Python that cannot install environment.lock.

Run by ``make setup`` with the interpreter it is about to use (``$(PYTHON)``). The lock is
compiled for CPython 3.11; its strictest pin sets the oldest 3.11 release it installs on, so a
Python outside that range would otherwise fail deep inside pip with "No matching
distribution", which names a package, not the Python version.
"""

import sys

OLDEST = (3, 11, 2)  # Debian 12's python3.11; every pin of environment.lock installs on it
SERIES = (3, 11)  # environment.lock is compiled for this minor version only


def main() -> int:
    found = sys.version_info[:3]
    if found[:2] == SERIES and found >= OLDEST:
        return 0
    wanted = ".".join(map(str, OLDEST))
    print(
        f"minisac needs CPython {SERIES[0]}.{SERIES[1]}.x, at least {wanted}; "
        f"{sys.executable} is {'.'.join(map(str, found))}.\n"
        f"Install one (Debian/Ubuntu: apt install python3.11 python3.11-venv; "
        f"or pyenv install 3.11; or https://www.python.org/downloads/) and run\n"
        f"  PYTHON=/path/to/python3.11 make setup",
        file=sys.stderr,
    )
    return 1


if __name__ == "__main__":
    sys.exit(main())
