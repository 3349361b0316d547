"""Plotting helpers for run folders written by ``minisac train`` and sweeps (``minisac sweep``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from minisac.analysis import std_error
from minisac.runio import read_csv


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


MIN_SEEDS_FOR_SE = 3  # fewer seeds than this: the band is the min–max range instead


def uses_standard_error(n_seeds: int) -> bool:
    """The band rule: ± one standard error with at least 3 seeds, the min–max range with fewer
    (a standard error from 2 values means little)."""
    return n_seeds >= MIN_SEEDS_FOR_SE


def _band(values, standard_error: bool) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) over seeds (axis 0): mean ± one standard error, or the min–max range.

    ``values`` is (n_seeds,) for one point or (n_seeds, T) for a curve; low and high have the
    shape of one seed's values. The one band rule of this module: :func:`plot_bands`,
    :func:`plot_band` and :func:`seed_band` all draw theirs from here.
    """
    values = np.asarray(values, dtype=float)
    if not standard_error:
        return values.min(axis=0), values.max(axis=0)
    mean, se = values.mean(axis=0), std_error(values, axis=0)
    return mean - se, mean + se


def _band_name(standard_error: bool) -> str:
    return "±1 s.e." if standard_error else "min–max"


def seed_band(values) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, low, high) over seeds (axis 0) of ``values`` (n_seeds,) or (n_seeds, T), with the
    band of :func:`uses_standard_error`'s rule for n_seeds = ``len(values)``."""
    values = np.asarray(values, dtype=float)
    low, high = _band(values, uses_standard_error(len(values)))
    return values.mean(axis=0), low, high


def plot_band(ax, x, values, label: str, **style):
    """Draw the mean over seeds of ``values`` (n_seeds, len(x)) against ``x``, with its band.

    The band follows :func:`plot_bands`' rule (± one standard error with at least 3 seeds,
    min–max with fewer) and the legend says which, and n. ``style`` goes to ``ax.plot``
    (``color``, ``ls``, ``marker``...). Returns the line.
    """
    values = np.asarray(values, dtype=float)
    mean, low, high = seed_band(values)
    band = _band_name(uses_standard_error(len(values)))
    (line,) = ax.plot(x, mean, label=f"{label} (n={len(values)}, {band})", **style)
    ax.fill_between(x, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    return line


def plot_bands(rows: list[dict], x: str = "step", y: str = "mean_return", group="alpha", ax=None):
    """Mean of ``y`` over seeds against ``x``, one line per value of ``group``, with a band.

    ``rows`` are dicts such as :func:`minisac.sweep.load_sweep` returns. The band is ± one
    standard error of the mean over seeds (sample std / √n) for a group with at least 3 seeds,
    and the min–max range over seeds for a group with fewer (a standard error from 2 values
    means little: :func:`uses_standard_error`); the legend says which, and n. The number of
    seeds of a group is the most rows it has at one ``x``. Rows with the same ``group`` value
    and ``x`` are pooled whatever their other columns, so for a grid of several keys, filter
    the rows first (e.g. ``[r for r in rows if r["tau"] == 0.005]``). ``group=None`` pools all
    rows in one line. Groups appear in the order of their first row. Returns the matplotlib
    Axes.
    """
    import matplotlib.pyplot as plt

    if not rows:
        raise ValueError("plot_bands: no rows to plot.")
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    groups: dict = {}
    for row in rows:
        key = row[group] if group is not None else y
        groups.setdefault(key, {}).setdefault(row[x], []).append(float(row[y]))
    for key, by_x in groups.items():
        xs = sorted(by_x)
        n = max(len(v) for v in by_x.values())
        standard_error = uses_standard_error(n)
        means = [float(np.mean(by_x[v])) for v in xs]
        low, high = zip(*(_band(by_x[v], standard_error) for v in xs), strict=True)
        band = _band_name(standard_error)
        name = f"{group}={key}" if group is not None else y
        (line,) = ax.plot(xs, means, label=f"{name} (n={n}, {band})")
        ax.fill_between(xs, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    ax.set_xlabel(x)
    ax.set_ylabel(f"{y} (mean over seeds)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return ax
