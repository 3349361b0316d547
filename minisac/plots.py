"""Plotting helpers for run folders written by ``minisac train``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from minisac.train import read_csv


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over ``window`` points (shorter at the start); nan-aware."""
    values = np.asarray(values, dtype=float)
    out = np.empty_like(values)
    for i in range(len(values)):
        chunk = values[max(0, i - window + 1) : i + 1]
        out[i] = np.nanmean(chunk) if np.isfinite(chunk).any() else np.nan
    return out


def plot_run(run_dir: str | Path, smoothing: int = 10, axes=None):
    """Plot training/eval returns, success (goal envs), α, entropy and losses of one run.

    Returns the matplotlib Figure (call ``plt.show()`` yourself in notebooks).
    """
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    progress = read_csv(run_dir / "progress.csv")
    evals = read_csv(run_dir / "eval.csv") if (run_dir / "eval.csv").exists() else {}
    if not progress:
        raise ValueError(f"{run_dir / 'progress.csv'} has no rows yet.")
    if axes is None:
        fig, axes = plt.subplots(2, 3, figsize=(13, 6.5))
    else:
        fig = np.ravel(axes)[0].figure
    ax = np.ravel(axes)
    step = progress["step"]

    ax[0].plot(step, progress["episode_return"], alpha=0.3, label="training episode")
    ax[0].plot(step, smooth(progress["episode_return"], smoothing), label=f"smoothed ({smoothing})")
    if evals:
        ax[0].errorbar(
            evals["step"],
            evals["mean_return"],
            yerr=evals["std_return"],
            fmt="o-",
            ms=3,
            capsize=2,
            label="evaluation (deterministic)",
        )
    ax[0].set_title("return")
    ax[0].legend(fontsize=8)

    has_success = np.isfinite(progress["success"]).any()
    if has_success:
        ax[1].plot(step, smooth(progress["success"], smoothing), label="training (smoothed)")
        if evals:
            ax[1].plot(evals["step"], evals["success_rate"], "o-", ms=3, label="evaluation")
        ax[1].set_ylim(-0.05, 1.05)
        ax[1].set_title("success rate")
        ax[1].legend(fontsize=8)
    else:
        ax[1].plot(step, progress["q_mean"])
        ax[1].set_title("mean Q(s, a) on batches")

    ax[2].plot(step, progress["alpha"])
    ax[2].set_yscale("log")
    ax[2].set_title("temperature α")
    ax[3].plot(step, progress["entropy"])
    ax[3].set_title("policy entropy estimate −E[log π] (nats)")
    ax[4].plot(step, progress["q_loss"])
    ax[4].set_yscale("log")
    ax[4].set_title("critic loss")
    ax[5].plot(step, progress["actor_loss"])
    ax[5].set_title("actor loss")
    for a in ax:
        a.set_xlabel("environment step")
        a.grid(alpha=0.3)
    fig.suptitle(run_dir.name)
    fig.tight_layout()
    return fig
