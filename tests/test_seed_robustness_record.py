"""The figures that notebooks 03, 04 and 05 quote from their seed-robustness measurement,
checked against the record of that measurement, ``results/seed_robustness.json``.

The record holds what ``tests/test_seed_robustness.py``'s replay functions returned for many
seeds (2026-12-24): the moving-target episode of notebook 04 for reset seeds 0-299, the shipped
HumanoidStandup agent's episode for 46 episode seeds, notebook 05's live 2000-step run for
seeds 1-8, notebook 03's target-network runs for seeds 0-29, and the margins of notebook
03's training cells for seeds 0-39. That file's slow tests replay
some of those seeds (notebook 03's: 0-11); this one recomputes every quoted
statistic from the record, so that each number of the notebooks' text and comments has its
source one step away.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import chi2
from test_seed_robustness import (
    NB03_CELLS,
    NB05_LIVE_MEASURED,
    cell_rate_bound,
    seed_record,
    z_needed,
)

RECORD = seed_record()


def test_nb04_moving_target_figures():
    moving = RECORD["nb04_moving_target"]
    seeds, goals = np.array(moving["reset_seeds"]), np.array(moving["goals_reached"])
    assert seeds.tolist() == list(range(300))
    assert seeds[goals == 0].tolist() == [11, 42, 142]  # "3 of 0-299", about 1 %
    first_60 = goals[:60]
    assert np.median(first_60) == 15 and (first_60 == 0).sum() == 2  # "2 of those 60 seeds"
    assert goals[7] == 18  # the notebook's own seed


def test_nb05_threshold_figures():
    episode = RECORD["nb05_shipped_episode"]
    seeds, returns = np.array(episode["episode_seeds"]), np.array(episode["returns"])
    assert len(returns) == 46 and len(set(seeds.tolist())) == 46
    assert seeds[returns.argmin()] == 8 and round(returns.min()) == 149_061
    assert (returns < 150_000).sum() == 1  # "failed for one seed in 46"
    mean, sd = returns.mean(), returns.std(ddof=1)
    assert round(mean) == 155_784 and round(sd) == 1_558 and round(mean, -3) == 156_000
    sd_upper = sd * math.sqrt((len(returns) - 1) / chi2.ppf(0.05, len(returns) - 1))
    assert round(sd_upper) == 1_889
    k = (mean - 90_000) / sd_upper
    assert round(k, 1) == 34.8 and round(1 / (1 + k * k), 5) == 0.00082  # Cantelli
    assert 1 / (1 + k * k) < 1e-3


def test_nb05_live_run_figures():
    runs = RECORD["nb05_live_run"]
    assert [r["seed"] for r in runs] == list(range(1, 9))
    alpha_margin = np.array([r["alpha"][0] - r["alpha"][1] for r in runs])
    log_ratio = np.log([r["q_loss"][0] / r["q_loss"][1] for r in runs])
    assert all(r["alpha"][0] == 1.0 for r in runs)
    second_alpha = [r["alpha"][1] for r in runs]
    assert (round(min(second_alpha), 3), round(max(second_alpha), 3)) == (0.870, 0.875)
    ratios = np.exp(log_ratio)
    assert (round(ratios.min()), round(ratios.max())) == (38, 67)  # "38- to 67-fold"
    assert -97 < min(r["entropy"][0] for r in runs) and max(r["entropy"][0] for r in runs) < -75
    assert 7 < min(r["entropy"][1] for r in runs) and max(r["entropy"][1] for r in runs) < 8.4
    measured = {
        "alpha falls": (alpha_margin.mean(), alpha_margin.std(ddof=1)),
        "critic loss falls (log)": (log_ratio.mean(), log_ratio.std(ddof=1)),
    }
    for name, (mean, sd) in measured.items():
        quoted_mean, quoted_sd = NB05_LIVE_MEASURED[name]
        assert math.isclose(mean, quoted_mean, abs_tol=5e-4 if name == "alpha falls" else 5e-3)
        assert math.isclose(sd, quoted_sd, abs_tol=5e-5 if name == "alpha falls" else 5e-3)
    z = {name: mean / sd for name, (mean, sd) in measured.items()}
    assert round(z["alpha falls"]) == 87 and round(z["critic loss falls (log)"], 1) == 19.5
    assert min(z.values()) > z_needed(2)


def test_nb03_target_network_figures():
    """Notebook 03 section 2's ranges over seeds 0-29, and its asserts' factors for every seed."""
    runs = RECORD["nb03_target_network"]["runs"]
    assert [r["seed"] for r in runs] == list(range(30))

    def span(name: str, digits: int = 1) -> tuple[float, float]:
        values = [r[name] for r in runs]
        return round(min(values), digits), round(max(values), digits)

    assert span("wobble tau=1 / tau=0.005") == (2.6, 4.7)  # "2.6 to 4.7 times"
    assert span("wobble tau=1 / tau=0.0005") == (4.1, 7.5)
    assert span("worst / mean, tau=1") == (1.5, 2.3)
    assert span("worst / mean, tau=0.005", 2) == (1.13, 1.32)
    # the section's asserts (factors 1.5, 2.5, 1.1 and 1.5) held for every recorded seed
    assert all(r["wobble tau=1 / tau=0.005"] > 1.5 for r in runs)
    assert all(r["wobble tau=1 / tau=0.0005"] > 2.5 for r in runs)
    assert all(r["worst / mean, tau=1"] > 1.1 for r in runs)
    assert all(r["worst / mean, tau=0.005"] < 1.5 for r in runs)


def test_nb00b_variance_figures():
    """Notebook 00b section 2: tv[0] / (2 tv[1]) over batch seeds 1000-1099, sd 0.001, and every
    ratio its asserts compare above 1 by a wide margin for every seed."""
    runs = RECORD["nb00b_variance"]["runs"]
    assert [r["seed"] for r in runs] == list(range(1000, 1100))
    closest = np.array([r["tv0 / (2 tv1)"] for r in runs])
    assert round(closest.std(ddof=1), 3) == 0.001
    assert (round(closest.min(), 3), round(closest.max(), 3)) == (1.115, 1.12)
    for name in ("tv0 / (2 tv1)", "tv1 / (2 tv3)", "tv3 / tv4", "tv2 / tv3"):
        ratios = np.array([r[name] for r in runs])
        assert (ratios.mean() - 1) / ratios.std(ddof=1) > z_needed(4), name


def test_nb01_score_function_figures():
    """Notebook 01 section 2: the score-function variance's growth from d = 1 to 64 over torch
    seeds 1-300 (mean 1207, sd 53, 1084 to 1393) and its ratio to the d^2 law (1.024, sd 0.004);
    the notebook's bounds (|growth - 1200| < 300, |ratio - 1| < 0.1) at least 5 sd away."""
    runs = RECORD["nb01_score_function"]["runs"]
    assert [r["seed"] for r in runs] == list(range(1, 301))
    growth = np.array([r["growth"] for r in runs])
    law = np.array([r["to_d2_law"] for r in runs])
    assert (round(growth.mean()), round(growth.std(ddof=1))) == (1207, 53)
    assert (round(growth.min()), round(growth.max())) == (1084, 1393)
    assert (round(law.mean(), 3), round(law.std(ddof=1), 3)) == (1.024, 0.004)
    assert round((300 - abs(growth.mean() - 1200)) / growth.std(ddof=1), 1) == 5.6
    assert (0.1 - abs(law.mean() - 1)) / law.std(ddof=1) > 5


def recorded_cell_margins() -> dict[str, dict[str, list[float]]]:
    """The asserts of each recorded cell as margins over its recorded seeds (> 0: it holds)."""
    live = RECORD["nb05_live_run"]
    variance = RECORD["nb00b_variance"]["runs"]
    score = RECORD["nb01_score_function"]["runs"]
    return {
        "nb05 live run (8 seeds)": {
            "alpha falls": [r["alpha"][0] - r["alpha"][1] for r in live],
            "critic loss falls (log)": [math.log(r["q_loss"][0] / r["q_loss"][1]) for r in live],
        },
        "nb00b variances (100 seeds)": {
            name: [r[name] - 1 for r in variance]
            for name in ("tv0 / (2 tv1)", "tv1 / (2 tv3)", "tv3 / tv4", "tv2 / tv3")
        },
        "nb01 score function (300 seeds)": {
            "|growth - 1200| < 300": [300 - abs(r["growth"] - 1200) for r in score],
            "|ratio to d^2 - 1| < 0.1": [0.1 - abs(r["to_d2_law"] - 1) for r in score],
        },
    }


def test_every_recorded_cell_fails_for_under_1e_3_of_seeds_at_95_percent():
    """CONTRIBUTING (Claims): the rate of a measured cell is a 95 % bound that counts the
    seeds' own uncertainty (cell_rate_bound; normal margins assumed), not Φ(−z)."""
    for cell, margins in recorded_cell_margins().items():
        assert all(v > 0 for m in margins.values() for v in m), cell
        assert cell_rate_bound(margins) < 1e-3, cell


# Notebook 03's comments: each training cell's 95 % bound over torch seeds 0-39.
NB03_QUOTED_BOUNDS = {
    "section 1": 1e-3,
    "section 2": 1e-3,
    "section 4": 1e-6,
    "section 6": 3e-4,
    "section 7": 1e-6,
}


def test_nb03_training_cells_fail_for_under_their_quoted_rates():
    """Notebook 03's training cells over torch seeds 0-39: every assert holds for every seed,
    each cell's 95 % bound is under the rate its comment quotes (section 1's 9e-4 too), and
    tau = 0.0005 wobbled less than tau = 0.005 in each seed (the text's claim, no assert)."""
    runs = RECORD["nb03_training_margins"]["runs"]
    assert [r["seed"] for r in runs] == list(range(40))
    for cell, names in NB03_CELLS.items():
        margins = {name: [r[name] for r in runs] for name in names}
        assert all(v > 0 for m in margins.values() for v in m), cell
        assert cell_rate_bound(margins) < NB03_QUOTED_BOUNDS[cell], cell
    section_1 = {name: [r[name] for r in runs] for name in NB03_CELLS["section 1"]}
    assert round(cell_rate_bound(section_1), 4) == 0.0009
    assert all(r["wobble: tau=0.005 > tau=0.0005"] > 0 for r in runs)
