"""minisac.plots: one band rule for every curve and bar drawn over seeds."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from minisac.plots import plot_band, plot_bands, seed_band, uses_standard_error  # noqa: E402

THREE_SEEDS = np.array([[0.0, 10.0], [3.0, 12.0], [9.0, 20.0]])  # (n_seeds, T)


def band_edges(ax) -> list[np.ndarray]:
    """The y of each band's polygon, one array per fill_between."""
    return [c.get_paths()[0].vertices[:, 1] for c in ax.collections]


def test_the_rule_is_standard_error_from_three_seeds():
    assert [uses_standard_error(n) for n in (1, 2, 3, 10)] == [False, False, True, True]


def test_seed_band_is_mean_plus_minus_standard_error_with_three_seeds():
    mean, low, high = seed_band(THREE_SEEDS)
    se = THREE_SEEDS.std(axis=0, ddof=1) / np.sqrt(3)
    np.testing.assert_allclose(mean, [4.0, 14.0])
    np.testing.assert_allclose(low, mean - se)
    np.testing.assert_allclose(high, mean + se)


def test_seed_band_is_min_max_with_two_seeds():
    mean, low, high = seed_band(THREE_SEEDS[:2])
    np.testing.assert_allclose(mean, [1.5, 11.0])
    np.testing.assert_allclose(low, [0.0, 10.0])
    np.testing.assert_allclose(high, [3.0, 12.0])
    assert seed_band(np.array([1.0, 5.0]))[1:] == (1.0, 5.0)  # per-seed numbers: one point


@pytest.mark.parametrize("n_seeds", [2, 3])
def test_plot_band_and_plot_bands_draw_the_same_band(n_seeds):
    values = THREE_SEEDS[:n_seeds]
    steps = [1000, 2000]
    rows = [
        {"alpha": "auto", "seed": seed, "step": step, "mean_return": values[seed, j]}
        for seed in range(n_seeds)
        for j, step in enumerate(steps)
    ]
    _, (left, right) = plt.subplots(1, 2)
    plot_bands(rows, ax=left)
    line = plot_band(right, steps, values, "alpha=auto")
    plt.close("all")
    assert line.get_label() == left.get_lines()[0].get_label()
    assert line.get_label().endswith("±1 s.e.)" if n_seeds == 3 else "min–max)")
    np.testing.assert_allclose(line.get_ydata(), left.get_lines()[0].get_ydata())
    np.testing.assert_allclose(band_edges(right)[0], band_edges(left)[0])
