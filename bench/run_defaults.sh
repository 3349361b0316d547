#!/bin/sh
# The two tables of docs/benchmarks.md (At the defaults a user gets): bench/defaults.py under the default numeric profile, then under the
# AVX2 one of tools/portability.py, each with the HumanoidStandup-v5 breakdown of both libraries.
# Run it on an otherwise idle machine (the defaults use two threads, and two threads on busy
# cores measure the other jobs: see docs/benchmarks.md). SB3 must be importable (bench/requirements.txt),
# e.g. PYTHONPATH=/tmp/sb3pkgs. Extra arguments go to both runs, e.g. --repeats 1.
set -e
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
BREAKDOWN="--breakdown --breakdown-sb3 --breakdown-steps 300 --breakdown-repeats 1"
# shellcheck disable=SC2086
"$PY" bench/defaults.py $BREAKDOWN "$@" --json bench/results_defaults_default.json
# shellcheck disable=SC2086
MKL_CBWR=AVX2 ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2 \
    "$PY" bench/defaults.py $BREAKDOWN "$@" --json bench/results_defaults_avx2.json
