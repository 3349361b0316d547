#!/usr/bin/env bash
# Show that the browser tests fail when a widget callback raises (issue 8's "done when").
#
# Copies the course and the package to a temporary directory, makes the quiz's Check button raise
# (minisac/quiz.py, on_click), and runs the e2e tests of the widget demo notebook against that
# copy (PYTHONPATH puts the broken package first, for the server and its kernels). The repository
# itself is never touched. Expected: the quiz test and the console test FAIL.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cp -r "$repo"/{minisac,tests,notebooks,exercises,pyproject.toml} "$work"/
[ -d "$repo/results" ] && cp -r "$repo/results" "$work"/
"$repo/.venv/bin/python" - "$work/minisac/quiz.py" <<'PY'
import sys
path = sys.argv[1]
text = open(path, encoding="utf-8").read()
hook = "        def on_click(_):\n"
assert hook in text, "minisac/quiz.py has no on_click callback to break"
broken = hook + '            raise RuntimeError("deliberately broken quiz callback (e2e demonstration)")\n'
open(path, "w", encoding="utf-8").write(text.replace(hook, broken, 1))
PY
cd "$work"
if PYTHONPATH="$work" "$repo/.venv/bin/python" -m pytest tests/e2e -p no:cacheprovider \
    -k "widget_demo and (quiz or consoles)" "$@"; then
  echo "UNEXPECTED: the e2e tests passed with a broken quiz callback" >&2
  exit 1
fi
echo "As expected: the e2e tests failed on the broken quiz callback."
