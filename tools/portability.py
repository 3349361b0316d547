"""Run strict nbval and the reproducibility tests under numeric profiles that emulate other CPUs.

Stored notebook outputs must be the same on every machine a student or instructor has. One
machine cannot be every CPU, but it can change the kernels its libraries pick, which is what a
different CPU does to the last bits of a float:

* ``mkl-compatible``: MKL's conditional numerical reproducibility mode, its most portable code path;
* ``avx2``: an AVX2-only CPU (no AVX-512): MKL, torch's vectorised kernels (ATen) and oneDNN capped;
* ``no-avx``: an older or different CPU: MKL portable path, ATen's scalar kernels, oneDNN at SSE4.1;
* ``threads2``: two BLAS/OpenMP threads for numpy and MKL, two torch threads for the
  reproducibility tests (notebooks pin torch to one thread themselves).

Usage::

    python tools/portability.py                     # every profile
    python tools/portability.py --profile no-avx    # one (repeatable)
    python tools/portability.py --notebooks notebooks/05_sac_humanoidstandup.ipynb
    python tools/portability.py --measure DIR       # execute under each profile, diff every cell

Prints, per profile, the notebook cells and tests that failed, and exits 1 if any did. With
``--measure`` it executes each notebook under each profile instead, saves the text outputs to
DIR/<profile>/<notebook>.json and prints every compared cell whose output differs from the
stored one: the raw material for the tolerances the notebooks state.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # minisac from this checkout, as `make portability` runs it
from minisac.portable import compared_text  # noqa: E402

PROFILES: dict[str, dict[str, str]] = {
    "default": {},
    "mkl-compatible": {"MKL_CBWR": "COMPATIBLE"},
    "avx2": {"MKL_CBWR": "AVX2", "ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2"},
    "no-avx": {
        "MKL_CBWR": "COMPATIBLE",
        "ATEN_CPU_CAPABILITY": "default",
        "ONEDNN_MAX_CPU_ISA": "SSE41",
    },
    "threads2": {"OMP_NUM_THREADS": "2", "MKL_NUM_THREADS": "2", "MINISAC_TEST_THREADS": "2"},
}

NBVAL_FLAGS = [
    "--nbval",
    "--nbval-current-env",
    "--nbval-sanitize-with",
    "notebooks/nbval_sanitize.cfg",
    "-p",
    "no:cacheprovider",
]
REPRODUCIBILITY_TESTS = ["tests/test_reproducibility.py", "tests/test_shipped_results.py"]
FAILED_LINE = re.compile(r"^FAILED (\S+)")


def profile_environment(name: str) -> dict[str, str]:
    """The process environment for one profile: the defaults of `make test` plus its variables."""
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1", "MINISAC_PROFILE": name}
    env.update(PROFILES[name])
    return env


def run_pytest(args: list[str], env: dict[str, str]) -> tuple[int, list[str]]:
    """Run pytest quietly; return its exit code and the ids of what failed."""
    command = [sys.executable, "-m", "pytest", "-q", "-rf", "--no-header", *args]
    result = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True)
    failed = [m.group(1) for line in result.stdout.splitlines() if (m := FAILED_LINE.match(line))]
    if result.returncode not in (0, 1):  # 1 = tests failed; anything else = pytest itself broke
        sys.stdout.write(result.stdout[-4000:] + result.stderr[-4000:])
    return result.returncode, failed


def check_profile(name: str, notebooks: list[str]) -> list[str]:
    """Everything that fails under one profile (empty when it passes)."""
    env = profile_environment(name)
    code_nb, failed_nb = run_pytest([*NBVAL_FLAGS, *notebooks], env)
    code_rt, failed_rt = run_pytest(REPRODUCIBILITY_TESTS, env)
    problems = failed_nb + failed_rt
    if not problems and (code_nb or code_rt):
        problems = [f"pytest exited {code_nb} (nbval) and {code_rt} (tests) without a FAILED line"]
    return problems


def text_outputs(nb: dict) -> dict[int, str]:
    """Code cell index -> the text nbval compares (streams and text/plain), for compared cells."""
    texts = {}
    for index, cell in enumerate(c for c in nb["cells"] if c["cell_type"] == "code"):
        if "NBVAL_IGNORE_OUTPUT" in "".join(cell["source"]):
            continue
        texts[index] = compared_text(cell)
    return texts


EXECUTE = """
import json, sys, nbformat
from nbclient import NotebookClient
nb = nbformat.read(sys.argv[1], as_version=4)
NotebookClient(nb, timeout=1800, allow_errors=True, resources={"metadata": {"path": "notebooks"}}).execute()
nbformat.write(nb, sys.argv[2])
"""


def measure(names: list[str], notebooks: list[Path], out: Path) -> None:
    """Execute every notebook under every profile and print the cells whose text output changed."""
    import difflib
    import json

    for name in names:
        (out / name).mkdir(parents=True, exist_ok=True)
        for path in notebooks:
            target = out / name / path.name
            command = [sys.executable, "-c", EXECUTE, str(path), str(target)]
            subprocess.run(command, cwd=ROOT, env=profile_environment(name), check=True)
            stored = text_outputs(json.loads(path.read_text()))
            fresh = text_outputs(json.loads(target.read_text()))
            for index, text in stored.items():
                if fresh.get(index) != text:
                    diff = difflib.unified_diff(
                        text.splitlines(), fresh.get(index, "").splitlines(), lineterm="", n=0
                    )
                    print(f"[{name}] {path.name} code cell {index}:")
                    print("    " + "\n    ".join(list(diff)[2:]))
            sys.stdout.flush()


SNAPSHOT = """
import os, pickle, sys, json
import numpy as np, matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
plt.show = lambda *a, **k: None
cells = [c for c in json.load(open(sys.argv[1]))["cells"] if c["cell_type"] == "code"]
os.chdir(os.path.dirname(os.path.abspath(sys.argv[1])))
namespace, values, previous = {"__name__": "__main__"}, {}, {}
def numeric(x):
    try:
        import torch
        if isinstance(x, torch.Tensor) and x.is_floating_point():
            return x.detach().double().numpy().copy()
    except ImportError:
        pass
    if isinstance(x, float):
        return np.array(x)
    if isinstance(x, np.ndarray) and x.dtype.kind == "f":
        return x.astype(float).copy()
    return None
for index, cell in enumerate(cells):
    source = "".join(l for l in "".join(cell["source"]).splitlines(True) if not l.lstrip().startswith(("%", "!")))
    exec(compile(source, f"cell{index}", "exec"), namespace)
    now = {k: v for k, v in ((k, numeric(v)) for k, v in namespace.items()) if v is not None}
    values[index] = {k: v for k, v in now.items()
                     if k not in previous or previous[k].shape != v.shape or not np.array_equal(previous[k], v, equal_nan=True)}
    previous = now
pickle.dump(values, open(sys.argv[2], "wb"))
"""


def value_spread(names: list[str], notebook: Path, out: Path) -> None:
    """Full-precision spread of every float each cell leaves behind, across the profiles."""
    import pickle

    import numpy as np

    snapshots = {}
    for name in names:
        target = out / f"{notebook.stem}.{name}.pkl"
        command = [sys.executable, "-c", SNAPSHOT, str(notebook), str(target)]
        subprocess.run(command, cwd=ROOT, env=profile_environment(name), check=True)
        snapshots[name] = pickle.loads(target.read_bytes())
    base = snapshots[names[0]]
    for index, variables in base.items():
        worst = []
        for var, value in variables.items():
            for name in names[1:]:
                other = snapshots[name].get(index, {}).get(var)
                if other is None or other.shape != value.shape:
                    continue
                diff = np.abs(other - value)
                if diff.max(initial=0.0) > 0:
                    rel = float((diff / np.maximum(np.abs(value), 1e-300)).max())
                    worst.append((rel, float(diff.max()), var, name))
        if worst:
            rel, absolute, var, name = max(worst)
            print(
                f"{notebook.name} code cell {index}: largest drift {var} under {name}: "
                f"rel {rel:.1e}, abs {absolute:.1e}"
            )
        sys.stdout.flush()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", action="append", choices=sorted(PROFILES))
    parser.add_argument("--notebooks", nargs="+", default=["notebooks/"])
    parser.add_argument("--measure", type=Path, metavar="DIR")
    parser.add_argument("--values", type=Path, metavar="DIR", help="measure full-precision drift")
    args = parser.parse_args(argv)
    names = args.profile or list(PROFILES)
    if args.values:
        args.values.mkdir(parents=True, exist_ok=True)
        for n in args.notebooks:
            value_spread(names, (ROOT / n).resolve(), args.values)
        return 0
    if args.measure:
        paths = [
            p for n in args.notebooks for p in sorted((ROOT / n).glob("*.ipynb")) or [ROOT / n]
        ]
        measure(names, paths, args.measure)
        return 0
    failures = 0
    for name in names:
        problems = check_profile(name, args.notebooks)
        settings = " ".join(f"{k}={v}" for k, v in PROFILES[name].items()) or "(as installed)"
        print(f"{name:15s} {settings}: {'ok' if not problems else f'{len(problems)} failed'}")
        for problem in problems:
            print(f"    {problem}")
        failures += bool(problems)
        sys.stdout.flush()
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
