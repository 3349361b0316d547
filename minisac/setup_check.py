"""What notebook 00 runs: are the packages there, do the environments build and render?

Each check returns a :class:`Finding` that says what was found and, when something is wrong,
what to do about it, so that a newcomer never has to read a traceback to get started.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import os
from dataclasses import dataclass

__all__ = ["Finding", "check_packages", "check_environment", "REQUIRED_PACKAGES", "report"]

# import name -> distribution name (as in environment.lock)
REQUIRED_PACKAGES = {
    "numpy": "numpy",
    "scipy": "scipy",
    "torch": "torch",
    "gymnasium": "gymnasium",
    "gymnasium_robotics": "gymnasium-robotics",
    "mujoco": "mujoco",
    "matplotlib": "matplotlib",
    "ipywidgets": "ipywidgets",
    "nbval": "nbval",
}

FIX_INSTALL = (
    "run `make course` from the repository root (it builds .venv from environment.lock), "
    "and choose the kernel 'Python (minisac)' in JupyterLab"
)


@dataclass(frozen=True)
class Finding:
    name: str
    ok: bool
    detail: str
    fix: str = ""

    def __str__(self) -> str:
        mark = "ok " if self.ok else "FIX"
        line = f"[{mark}] {self.name}: {self.detail}"
        return line + (f"\n      -> {self.fix}" if not self.ok and self.fix else "")


def check_packages() -> list[Finding]:
    """Import every required package and report its version."""
    from importlib.metadata import PackageNotFoundError, version

    findings = []
    for module, dist in REQUIRED_PACKAGES.items():
        try:
            with contextlib.redirect_stderr(io.StringIO()):
                importlib.import_module(module)
            findings.append(Finding(dist, True, version(dist)))
        except (ImportError, PackageNotFoundError) as err:
            findings.append(Finding(dist, False, f"cannot import ({err})", FIX_INSTALL))
    return findings


def check_environment(env_id: str, render: bool = True):
    """Build ``env_id``, reset it with a fixed seed, and render one frame offscreen.

    Returns ``(finding, frame)``; ``frame`` is an (H, W, 3) uint8 array or None.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import gymnasium as gym

        with contextlib.redirect_stderr(io.StringIO()):  # an import-time notice about Adroit envs
            import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
        env = gym.make(env_id, render_mode="rgb_array" if render else None)
    except Exception as err:  # noqa: BLE001 - any failure here is reported with a fix
        return Finding(
            env_id, False, f"cannot be created ({type(err).__name__}: {err})", FIX_INSTALL
        ), None
    try:
        obs, _ = env.reset(seed=0)
        shapes = (
            {k: v.shape for k, v in obs.items()}
            if isinstance(obs, dict)
            else {"observation": obs.shape}
        )
        detail = f"observation {shapes}, action space {env.action_space}"
        frame = env.render() if render else None
    except Exception as err:  # noqa: BLE001
        fix = (
            "offscreen rendering failed: set MUJOCO_GL=egl (or osmesa) before importing mujoco, "
            "and restart the kernel; on a machine without EGL, `apt-get install libegl1`"
        )
        return Finding(
            env_id, False, f"reset/render failed ({type(err).__name__}: {err})", fix
        ), None
    finally:
        env.close()
    if frame is not None:
        detail += f", rendered a {frame.shape[1]}x{frame.shape[0]} frame"
    return Finding(env_id, True, detail), frame


def report(findings: list[Finding]) -> str:
    """All findings, one per line, then a one-line verdict."""
    lines = [str(f) for f in findings]
    problems = [f for f in findings if not f.ok]
    verdict = (
        "All good: you are ready for notebook 01."
        if not problems
        else f"{len(problems)} problem(s) above: follow the '->' lines, then run this notebook again."
    )
    return "\n".join(lines + [verdict])
