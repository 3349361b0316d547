"""``python -m minisac.grade``: see :mod:`minisac.grade.cli`."""

import sys

from minisac.grade.cli import main

if __name__ == "__main__":
    sys.exit(main())
