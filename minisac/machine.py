"""The machine a run ran on, and how many torch threads a run uses by default.

Floating-point results depend on the CPU: MKL, oneDNN and torch's vectorised kernels pick
different code per instruction set, and the thread count changes how sums are split. A run is
bit-identical only on the same CPU, software and thread count, so :func:`machine_info` records
all of them in the run's ``config.json``; a reader can then tell whether a difference is a bug
or the machine.

Threads: one training process gains from a second torch thread on a free machine (docs/benchmarks.md,
"Threads at the defaults"); more than two was not measured. :func:`default_threads` is the CPUs
this process may use, capped at :data:`THREADS_CAP`, unless ``OMP_NUM_THREADS`` says otherwise.
The command line's ``--threads`` overrides it; sweeps and the notebooks stay single-threaded
(``TrainConfig.torch_threads`` defaults to 1). On CPUs shared with other busy jobs two threads
can be slower than one (OpenMP's waiting thread spins; seen once and not recorded, so no figure:
docs/benchmarks.md): pass ``--threads 1`` there, as
``make test`` does with ``OMP_NUM_THREADS=1``.
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
import re
from pathlib import Path

import torch

THREADS_CAP = 2  # the most threads measured to help one training process (see the docstring)

# /proc/cpuinfo flags, best first: the x86 vector extensions MKL and torch choose kernels by.
_ISA_LEVELS = [
    ("avx512f", "avx512"),
    ("avx2", "avx2"),
    ("avx", "avx"),
    ("sse4_2", "sse4.2"),
    ("asimd", "neon"),  # aarch64 Linux names NEON 'asimd'
]
# Environment variables that change which kernels MKL, oneDNN and ATen use, or their threads.
NUMERIC_ENV_VARS = (
    "MKL_CBWR",
    "ATEN_CPU_CAPABILITY",
    "ONEDNN_MAX_CPU_ISA",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
)


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def default_threads() -> int:
    """Torch threads for one training process: every usable CPU, at most :data:`THREADS_CAP`.

    ``OMP_NUM_THREADS``, when set to a positive integer, is the user's choice and wins, as it
    does for torch itself (``make test`` sets it to 1).
    """
    requested = os.environ.get("OMP_NUM_THREADS", "").strip()
    if requested.isdigit() and int(requested) > 0:
        return int(requested)
    return max(1, min(usable_cpus(), THREADS_CAP))


def instruction_set_level(flags: set[str]) -> str:
    """The best vector extension in a set of /proc/cpuinfo flags, e.g. ``"avx2"``.

    ``"unknown"`` when none of the listed ones is there (or the flags could not be read).
    """
    for flag, level in _ISA_LEVELS:
        if flag in flags:
            return level
    return "unknown"


def _cpuinfo(path: Path = Path("/proc/cpuinfo")) -> tuple[str | None, set[str]]:
    """The first processor's model name and flags from /proc/cpuinfo (Linux; else empty)."""
    try:
        text = path.read_text()
    except OSError:
        return None, set()
    model = re.search(r"^model name\s*:\s*(.+)$", text, re.MULTILINE)
    flags = re.search(r"^(?:flags|Features)\s*:\s*(.*)$", text, re.MULTILINE)
    return (
        model.group(1).strip() if model else None,
        set(flags.group(1).split()) if flags else set(),
    )


def mkl_version() -> str | None:
    """The MKL version torch was built with, e.g. ``"2024.2"`` (None without MKL)."""
    if not torch.backends.mkl.is_available():
        return None
    found = re.search(r"Math Kernel Library Version ([\w.]+)", torch.__config__.show())
    return found.group(1) if found else "unknown"


def _version(distribution: str) -> str | None:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


def machine_info() -> dict:
    """Plain data on the CPU, the thread count and the numeric libraries of this process.

    ``cpu_isa`` is read from the CPU's flags; ``torch_cpu_capability`` is the kernel set torch
    actually uses (lower when ``ATEN_CPU_CAPABILITY`` forces it). ``torch_threads`` is the
    intra-op thread count at the time of the call. ``numeric_env`` lists only the variables
    that are set.
    """
    model, flags = _cpuinfo()
    return {
        "cpu_model": model or platform.processor() or platform.machine(),
        "cpu_isa": instruction_set_level(flags),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "usable_cpus": usable_cpus(),
        "torch_threads": torch.get_num_threads(),
        "torch_version": torch.__version__,
        "mkl_version": mkl_version(),
        "mujoco_version": _version("mujoco"),
        "numpy_version": _version("numpy"),
        "gymnasium_version": _version("gymnasium"),
        "python_version": platform.python_version(),
        "platform": platform.platform(),
        "numeric_env": {k: os.environ[k] for k in NUMERIC_ENV_VARS if k in os.environ},
    }
