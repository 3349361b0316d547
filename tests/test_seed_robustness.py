"""The statistical asserts of the notebooks, run for many seeds instead of the recorded one.

A notebook's assert on a sampled or learned quantity must hold for any seed a student might
pick, at a false-alarm rate of at most 1e-3 (CONTRIBUTING.md, Claims). These tests run the
notebook's own cells (from the jupytext source) with the seed replaced, and measure each
assert's margin (the quantity minus its threshold; > 0 when it holds) over the seeds.

The rate is bounded at 95 % confidence by :func:`cell_rate_bound`: a one-sided normal
tolerance bound per margin (it counts that a few seeds only estimate the margin's mean and
spread), Bonferroni over a cell's margins. The margins are assumed normal over seeds. The
normal tail at the seeds' own z, Φ(−z), is only an estimate, and can be far too low with a few
seeds. Where the bound needs more seeds than a test can afford (notebook 03's training cells:
40), a replay of them is recorded in ``results/seed_robustness.json`` (``tools/seed_records.py``),
``tests/test_seed_robustness_record.py`` bounds the rates from it, and the slow tests here
replay some of those seeds and check that they still give the recorded margins.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import jupytext
import numpy as np
import pytest
import torch
from scipy.optimize import brentq
from scipy.stats import nct, norm

ROOT = Path(__file__).resolve().parents[1]
NB03 = ROOT / "notebooks" / "03_soft_bellman_critics.py"


def seed_record() -> dict:
    """results/seed_robustness.json: the replays of many seeds (tools/seed_records.py)."""
    return json.loads((ROOT / "results" / "seed_robustness.json").read_text())


CELL_RATE = 1e-3


def code_cells(path: Path) -> list[str]:
    """The sources of a notebook's code cells, in order."""
    return [cell.source for cell in jupytext.read(path).cells if cell.cell_type == "code"]


def the_cell(sources: list[str], marker: str) -> str:
    """The one code cell that contains ``marker``."""
    found = [source for source in sources if marker in source]
    assert len(found) == 1, f"{len(found)} cells contain {marker!r}"
    return found[0]


def run_cell(namespace: dict, source: str, replacements: dict[str, str] | None = None) -> None:
    """Execute a cell in ``namespace``, each ``old`` of ``replacements`` replaced (it must be there).

    A failing assert of the notebook's own stops the cell but is not raised: the quantities it
    tests are already in ``namespace``, and the margins computed from them show the failure."""
    for old, new in (replacements or {}).items():
        assert old in source, f"the notebook no longer contains {old!r}"
        source = source.replace(old, new)
    try:
        exec(compile(source, "<notebook cell>", "exec"), namespace)
    except AssertionError:
        pass


def z_needed(n_margins: int, cell_rate: float = CELL_RATE) -> float:
    """The one-sided z whose normal tail, times the number of margins, is the cell's rate."""
    return float(-norm.ppf(cell_rate / n_margins))


def margins_z(margins: dict[str, list[float]]) -> dict[str, float]:
    """Mean over seeds divided by the standard deviation over seeds, per margin."""
    return {name: float(np.mean(m) / np.std(m, ddof=1)) for name, m in margins.items()}


def tolerance_rate(z: float, n_seeds: int, confidence: float = 0.95) -> float:
    """The largest fraction of seeds that can fail, at ``confidence``, for a margin whose mean
    over ``n_seeds`` seeds is ``z`` of its sample standard deviations above 0 (normal margins).

    It inverts the one-sided normal tolerance factor k(n, p) = t'_{n−1}(δ = z_p √n) / √n, the
    ``confidence`` quantile of the noncentral t over √n: ``mean − k s > 0`` holds with that
    confidence only if at most p of all seeds fail. Unlike Φ(−z), it counts the uncertainty of
    both the mean and the sd of a few seeds."""

    def factor(p: float) -> float:
        return float(nct.ppf(confidence, n_seeds - 1, -norm.ppf(p) * math.sqrt(n_seeds)))

    if z * math.sqrt(n_seeds) >= factor(1e-15):
        return 1e-15
    return float(brentq(lambda p: factor(p) - z * math.sqrt(n_seeds), 1e-15, 0.5))


def cell_rate_bound(margins: dict[str, list[float]], confidence: float = 0.95) -> float:
    """Bonferroni over a cell's margins of :func:`tolerance_rate`: the cell fails for at most
    this fraction of seeds (each margin's bound at ``confidence``)."""
    z = margins_z(margins)
    return sum(tolerance_rate(z[name], len(m), confidence) for name, m in margins.items())


# ---------------------------------------------------------------- notebook 03, section 3


def nb03_noise_model_margins(seed: int) -> dict[str, float]:
    """Section 3's asserts as margins (> 0 means the assert holds), for the noise seed ``seed``."""
    sources = code_cells(NB03)
    names: dict = {"__name__": "nb03"}
    run_cell(names, the_cell(sources, "import matplotlib.pyplot as plt"))  # imports and tidy

    run_cell(
        names,
        the_cell(sources, "mdp_ties = random_mdp("),
        {"rng = np.random.default_rng(0)": f"rng = np.random.default_rng({seed})"},
    )
    run_cell(
        names,
        the_cell(sources, "def fitted_value_iteration_bias("),
        {"burn_in=50, seed=0):": f"burn_in=50, seed={seed}):"},
    )
    run_cell(names, the_cell(sources, "single, twin = compounded["))  # the asserts themselves
    one, single, twin = names["one_step"], names["single"], names["twin"]
    return {
        "one-step soft bias > 0": float(one["soft, 1 critic"].min()),
        "one-step hard bias > 0": float(one["hard, 1 critic"].min()),
        "compounded bias > 0": float(single.min()),
        "compounded bias grows with sigma": float(np.diff(single).min()),
        "compounded > 4 x one-step": float((single - 4 * one["soft, 1 critic"]).min()),
        "twin < single": float((single - twin).min()),
        "one-step min of 2 < 1 critic": float(
            (one["soft, 1 critic"] - one["soft, min of 2"]).min()
        ),
        "twin underestimates at the smallest sigma": float(-twin[0]),
        "twin small at the largest sigma": float(0.2 * single[-1] - abs(twin[-1])),
    }


NB03_NOISE_SEEDS = range(100)


@pytest.fixture(scope="module")
def nb03_noise_margins() -> dict[str, list[float]]:
    runs = [nb03_noise_model_margins(seed) for seed in NB03_NOISE_SEEDS]

    return {name: [run[name] for run in runs] for name in runs[0]}


def test_nb03_noise_model_asserts_hold_for_every_seed(nb03_noise_margins):
    failing = {name: sum(v <= 0 for v in m) for name, m in nb03_noise_margins.items()}
    assert not any(failing.values()), failing


def test_nb03_noise_model_asserts_fail_for_under_1e_3_of_seeds(nb03_noise_margins):
    z = margins_z(nb03_noise_margins)
    needed = z_needed(len(z))
    low = {name: round(value, 1) for name, value in z.items() if value < needed}
    assert not low, f"z below {needed:.2f} (Bonferroni over {len(z)} margins): {low}"
    bound = cell_rate_bound(nb03_noise_margins)
    print(f"noise model cell: at 95 % confidence it fails for at most {bound:.1e} of seeds")
    assert bound < 2e-4, bound  # notebook 03's comment: "fewer than 2e-4 at 95 % confidence"


def test_z_needed_is_the_bonferroni_normal_tail():
    assert math.isclose(z_needed(1), 3.09, abs_tol=0.01)
    assert math.isclose(z_needed(9), 3.69, abs_tol=0.01)


def test_the_tolerance_rate_counts_the_few_seeds_and_tends_to_the_normal_tail():
    """z = 4.3 from 12 seeds bounds the rate only to 3.5e-3 (Φ(−4.3) is 8.5e-6); with 10⁵
    seeds the bound nears Φ(−z). A cell's bound adds its margins' rates."""
    assert math.isclose(tolerance_rate(4.3, 12), 3.5e-3, rel_tol=0.05)
    assert math.isclose(tolerance_rate(3.0, 100_000), norm.cdf(-3.0), rel_tol=0.05)
    assert tolerance_rate(3.0, 12) > tolerance_rate(3.0, 40) > norm.cdf(-3.0)
    rng = np.random.default_rng(0)
    margins = {"a": list(rng.normal(4.0, 1.0, 40)), "b": list(rng.normal(5.0, 1.0, 40))}
    z = margins_z(margins)
    assert math.isclose(cell_rate_bound(margins), sum(tolerance_rate(v, 40) for v in z.values()))


# ---------------------------------------------------------------- notebook 03, trained critics


def nb03_base(sources: list[str]) -> dict:
    """Notebook 03's setup: imports, the MDP and policy of section 0, the critic's training loop."""
    names: dict = {"__name__": "nb03"}
    for marker in (
        "import matplotlib.pyplot as plt",
        "N_STATES, N_ACTIONS, GAMMA, ALPHA =",
        "ONE_HOT = torch.eye(N_STATES)",
        "def train_critic(",
    ):
        run_cell(names, the_cell(sources, marker))
    return names


def first_below(steps, errors, threshold=0.5, before=None) -> float:
    """Margin for 'the error first falls below ``threshold`` before step ``before``'."""
    steps, errors = np.asarray(steps), np.asarray(errors)
    return float(threshold - errors[steps < before].min())


def nb03_target_network_runs(names: dict, sources: list[str], seed: int) -> tuple[dict, ...]:
    """Section 2 of notebook 03 run in ``names`` with its training seed replaced (its asserts
    run too): the summaries of the tau = 1, 0.005 and 0.0005 runs."""
    run_cell(names, the_cell(sources, "TAUS = (1.0, 0.005, 0.0005)"), {"seed=0": f"seed={seed}"})
    run_cell(names, the_cell(sources, "def summarise("))
    return tuple(names["summary"][tau] for tau in (1.0, 0.005, 0.0005))


def nb03_training_margins(seed: int) -> dict[str, float]:
    """Sections 1, 2, 4, 6 and 7 of notebook 03 with every training seed replaced by ``seed``.

    Each margin is > 0 exactly when the notebook's assert holds (the asserts also run)."""
    sources = code_cells(NB03)
    names = nb03_base(sources)
    run_cell(
        names,
        the_cell(sources, "critic, steps_1, errors_1 = train_critic("),
        {"seed=0": f"seed={seed}"},
    )
    margins = {"section 1: max |Q - Q^pi| < 0.1": 0.1 - float(names["errors_1"][-1])}

    fast, default, slow = nb03_target_network_runs(names, sources, seed)
    steps, runs = names["steps_tau"], names["tau_runs"]
    margins |= {
        "tau=1 below 0.5 before step 500": first_below(steps, runs[1.0], before=500),
        "tau=0.005 not below 0.5 by step 1000": float(runs[0.005][steps <= 1000].min() - 0.5),
        "tau=0.0005 never below 0.5": float(runs[0.0005].min() - 0.5),
        "late mean: tau=1 < tau=0.005": default["mean"] - fast["mean"],
        "late mean: tau=0.005 < tau=0.0005": slow["mean"] - default["mean"],
        "wobble: tau=1 > 1.5 x tau=0.005": fast["wobble"] - 1.5 * default["wobble"],
        "wobble: tau=1 > 2.5 x tau=0.0005": fast["wobble"] - 2.5 * slow["wobble"],
        "wobble: tau=0.005 > tau=0.0005": default["wobble"] - slow["wobble"],
        "worst: tau=1 > 1.1 x its mean": fast["worst"] - 1.1 * fast["mean"],
        "worst: tau=0.005 < 1.5 x its mean": 1.5 * default["mean"] - default["worst"],
    }

    run_cell(names, the_cell(sources, "def q_values_frozen("))  # section 4, deterministic
    margins["section 4: |pi - softmax(Q/alpha)| < 1e-3"] = 1e-3 - float(names["gap"])

    run_cell(names, the_cell(sources, "def train_actor_critic("))
    run_cell(
        names,
        the_cell(sources, "actor, critic_ac, history = train_actor_critic("),
        {"seed=0": f"seed={seed}"},
    )
    history = names["history"]
    margins["section 6: policy error < 0.02"] = 0.02 - float(history["policy error"][-1])
    margins["section 6: Q error < 0.1"] = 0.1 - float(history["Q error"][-1])

    run_cell(
        names,
        the_cell(sources, "v_rng = np.random.default_rng(11)"),
        {"v_rng = np.random.default_rng(11)": f"v_rng = np.random.default_rng({11 + seed})"},
    )
    margins["section 7: max |V_psi - V| < 0.03"] = 0.03 - float(names["v_error"])
    return margins


NB03_TRAINING_SEEDS = range(12)
# The notebook cells whose asserts nb03_training_margins measures, and each cell's margins. The
# one margin left out ("wobble: tau=0.005 > tau=0.0005") is a sentence of section 2's text that
# the record backs for its 40 seeds; it has no assert, as it is not far enough from failing.
NB03_CELLS = {
    "section 1": ["section 1: max |Q - Q^pi| < 0.1"],
    "section 2": [
        "tau=1 below 0.5 before step 500",
        "tau=0.005 not below 0.5 by step 1000",
        "tau=0.0005 never below 0.5",
        "late mean: tau=1 < tau=0.005",
        "late mean: tau=0.005 < tau=0.0005",
        "wobble: tau=1 > 1.5 x tau=0.005",
        "wobble: tau=1 > 2.5 x tau=0.0005",
        "worst: tau=1 > 1.1 x its mean",
        "worst: tau=0.005 < 1.5 x its mean",
    ],
    "section 4": ["section 4: |pi - softmax(Q/alpha)| < 1e-3"],
    "section 6": ["section 6: policy error < 0.02", "section 6: Q error < 0.1"],
    "section 7": ["section 7: max |V_psi - V| < 0.03"],
}
NB03_ASSERTED = [name for names in NB03_CELLS.values() for name in names]


def nb03_target_network_ratios(seed: int) -> dict[str, float]:
    """Section 2 of notebook 03 with its training seed replaced: the ratios its asserts and text
    compare (wobble of tau = 1 over the others', each run's late worst error over its late mean).
    ``results/seed_robustness.json`` holds them for seeds 0-29 (its ``nb03_target_network``)."""
    sources = code_cells(NB03)
    fast, default, slow = nb03_target_network_runs(nb03_base(sources), sources, seed)
    return {
        "wobble tau=1 / tau=0.005": fast["wobble"] / default["wobble"],
        "wobble tau=1 / tau=0.0005": fast["wobble"] / slow["wobble"],
        "worst / mean, tau=1": fast["worst"] / fast["mean"],
        "worst / mean, tau=0.005": default["worst"] / default["mean"],
        "worst / mean, tau=0.0005": slow["worst"] / slow["mean"],
    }


@pytest.fixture(scope="module")
def nb03_training() -> dict[str, list[float]]:
    torch.set_num_threads(1)
    runs = [nb03_training_margins(seed) for seed in NB03_TRAINING_SEEDS]
    return {name: [run[name] for run in runs] for name in runs[0]}


def test_nb03_trained_critics_pass_for_every_seed(nb03_training):
    failing = {name: sum(v <= 0 for v in nb03_training[name]) for name in NB03_ASSERTED}
    assert not any(failing.values()), failing


def test_nb03_trained_critics_match_their_record(nb03_training):
    """Seeds 0-11 replayed now give the margins that the 40-seed record holds for them, each
    within a quarter of the margin's spread over the record's seeds: the record, from which
    tests/test_seed_robustness_record.py bounds the cells' rates, still describes the
    notebook's cells (training amplifies rounding, so not bit for bit across CPUs)."""
    recorded = seed_record()["nb03_training_margins"]["runs"]
    assert set(nb03_training) == set(recorded[0]) - {"seed"}
    for name, live in nb03_training.items():
        spread = np.std([run[name] for run in recorded], ddof=1)
        for seed, value in zip(NB03_TRAINING_SEEDS, live, strict=True):
            assert abs(value - recorded[seed][name]) <= 0.25 * spread + 1e-9, (name, seed, value)


# ---------------------------------------------------------------- notebook 00b, variances

NB00B = ROOT / "notebooks" / "00b_policy_gradients.py"


def nb00b_variance_ratios(seeds) -> list[dict[str, float]]:
    """Section 2 of notebook 00b with its batch of 20 000 episodes drawn from each of ``seeds``
    (it uses 2): the ratios its variance asserts compare, each > 1 exactly when one holds
    (``tv[0] > 2 tv[1] > 4 tv[3]``, ``tv[3] > tv[4]``, ``tv[2] > tv[3]``)."""
    sources = code_cells(NB00B)
    names: dict = {"__name__": "nb00b"}
    run_cell(names, the_cell(sources, "from minisac import policy_gradient as pg"))
    run_cell(names, the_cell(sources, "HORIZON = 4"))
    run_cell(names, the_cell(sources, "grad_exact = pg.policy_gradient("))
    source = the_cell(sources, "total_variance = {}")
    ratios = []
    for seed in seeds:
        run_cell(names, source, {"np.random.default_rng(2))": f"np.random.default_rng({seed}))"})
        tv = names["tv"]
        ratios.append(
            {
                "tv0 / (2 tv1)": tv[0] / (2 * tv[1]),
                "tv1 / (2 tv3)": tv[1] / (2 * tv[3]),
                "tv3 / tv4": tv[3] / tv[4],
                "tv2 / tv3": tv[2] / tv[3],
            }
        )
    return ratios


# ---------------------------------------------------------------- notebook 01, score function

NB01 = ROOT / "notebooks" / "01_gaussian_policies.py"


def nb01_score_function_growth(seeds) -> list[dict[str, float]]:
    """Section 2 of notebook 01 with torch seeded by each of ``seeds`` before its estimator cell:
    the score-function variance's growth from d = 1 to d = 64, and its ratio to the d^2 law,
    the two quantities its asserts bound."""
    sources = code_cells(NB01)
    names: dict = {"__name__": "nb01"}
    run_cell(names, the_cell(sources, "from minisac.distributions import ("))
    estimators = the_cell(sources, "SIGMA, REPEATS = 0.5, 2000")
    growth = the_cell(sources, "sf_variance = {d: by_dimension[d][ESTIMATORS[0]][1]")
    runs = []
    for seed in seeds:
        torch.manual_seed(seed)
        run_cell(names, estimators)
        run_cell(names, growth)
        law = (1.25 * 64) ** 2 / (names["SIGMA"] ** 2 * 16)
        runs.append({"growth": names["growth"], "to_d2_law": names["sf_variance"][64] / law})
    return runs


# ---------------------------------------------------------------- notebook 05, random torques

NB05 = ROOT / "notebooks" / "05_sac_humanoidstandup.py"


def test_nb05_random_torques_over_100_seeds():
    """Section 1 of notebook 05 averages three random-torque episodes (seeds 0-2) and asserts
    2.5e4 < mean < 4.5e4; sections 3 and 5 assert 3.5 x that mean below 156 000 and 150 000.
    Over seeds 0-99 (the notebook's own episode function): mean 3.33e4, all within [3.0e4, 4.2e4],
    and each bound on the mean of three at least 6 of its standard deviations away. (Section 3's
    THRESHOLD > 2 x RANDOM_MEAN, with THRESHOLD = 90 000, follows from the upper bound 4.5e4.)"""
    sources = code_cells(NB05)
    names: dict = {"__name__": "nb05"}
    run_cell(names, the_cell(sources, 'ENV_ID = "HumanoidStandup-v5"'))  # imports and settings
    run_cell(names, the_cell(sources, "bounds = ActionBounds.from_space(env.action_space)"))

    source = the_cell(sources, "def uniform_random_episode(")
    run_cell(names, source[: source.index("random_returns = []")])  # the function only
    returns = np.array([names["uniform_random_episode"](names["env"], s)[0] for s in range(100)])
    assert 3.2e4 < returns.mean() < 3.45e4 and round(returns.mean(), -2) == 33_300
    assert 3.0e4 < returns.min() and returns.max() < 4.2e4
    sd_of_three = returns.std(ddof=1) / math.sqrt(3)
    for bound in (2.5e4, 4.5e4, 156_000 / 3.5):
        assert abs(bound - returns.mean()) > 5.9 * sd_of_three, bound


# ---------------------------------------------------------------- notebook 04, the moving target

NB04 = ROOT / "notebooks" / "04_sac_pointmaze.py"


def nb04_moving_target_goals(seeds) -> list[int]:
    """Goals the shipped HER agent reaches in section 6's 1000-step moving-target episode, for
    each reset seed in ``seeds`` (the notebook uses 7). The notebook's own cell, up to its plot."""
    sources = code_cells(NB04)
    names: dict = {"__name__": "nb04"}
    run_cell(names, the_cell(sources, 'ENV_ID = "PointMaze_UMaze-v3"'))  # imports and settings
    run_cell(names, the_cell(sources, "agent, agent_config = load_agent("))
    source = the_cell(sources, "moving_env = make_env(ENV_ID, continuing_task=True")
    source = source[: source.index("path, goals = np.array(path")]
    goals = []
    for seed in seeds:
        run_cell(names, source, {"moving_env.reset(seed=7)": f"moving_env.reset(seed={seed})"})
        goals.append(int(names["goals_reached"]))
    return goals


# ---------------------------------------------------------------- notebook 05, the shipped agent


def nb05_shipped_names() -> dict:
    """Notebook 05's settings, the shipped run's files and its checkpoint, loaded as it does."""
    sources = code_cells(NB05)
    names: dict = {"__name__": "nb05"}
    run_cell(names, the_cell(sources, 'ENV_ID = "HumanoidStandup-v5"'))
    run_cell(names, the_cell(sources, "bounds = ActionBounds.from_space(env.action_space)"))
    run_cell(names, the_cell(sources, 'RUN = RESULTS / "humanoidstandup_sac_s0"'))
    run_cell(names, the_cell(sources, "snapshot = Path(tempfile.mkdtemp("))
    source = the_cell(sources, "def rendered_episode(")
    run_cell(names, source[: source.index("episode_return, heights, frames, frame_steps =")])
    return names


def nb05_shipped_episode_returns(seeds) -> list[float]:
    """Section 3's one rendered episode of the shipped agent, for each episode seed in ``seeds``
    (the notebook uses 100 000, the first evaluation seed)."""
    names = nb05_shipped_names()
    return [float(names["rendered_episode"](names["agent"], seed=s)[0]) for s in seeds]


# ---------------------------------------------------------------- notebook 05, training live


def nb05_live_run(seed: int) -> dict[str, list[float]]:
    """Section 4's 2000-step training run with its seed replaced: the progress file's alpha and
    critic loss per episode (two episodes)."""
    sources = code_cells(NB05)
    names: dict = {"__name__": "nb05"}
    run_cell(names, the_cell(sources, 'ENV_ID = "HumanoidStandup-v5"'))
    source = the_cell(sources, "live = train(")
    run_cell(names, source[: source.index('print("status:"')], {"seed=0,": f"seed={seed},"})
    progress = names["live_progress"]
    return {key: [float(v) for v in progress[key]] for key in ("alpha", "q_loss", "entropy")}


def test_nb04_moving_target_over_60_seeds():
    """Section 6 of notebook 04 replays its moving-target cell for reset seeds 0-59 (it uses 7).
    The markdown says: a median of about 15 goals, and some seeds reach none (on the recording
    machine seeds 11 and 42, and 142 of 0-299, 2026-12-24). A rollout's last bits differ between
    CPUs, so which seeds stall may differ; that some do, and the median, should not."""
    torch.set_num_threads(1)
    goals = np.array(nb04_moving_target_goals(range(60)))
    assert 13 <= np.median(goals) <= 17
    assert 1 <= (goals == 0).sum() <= 6  # "goals_reached > 0" is false for some seeds
    assert goals[7] > 0  # the notebook's own seed


def test_nb05_shipped_agent_episode_above_threshold_for_other_seeds():
    """Section 3 of notebook 05 plays one episode of the shipped agent (seed 100 000) and asserts
    its return > THRESHOLD = 90 000. Measured over 46 episode seeds (0-39, 100000-100005,
    2026-12-24): mean 155 784, sd 1 558, lowest 149 061 (seed 8); THRESHOLD is 34.8 of the
    sd's 95 % upper bound below the mean, a Cantelli rate of 8.2e-4 (the notebook's comment).
    This test replays seeds 0-5 (15 s): every one passes, and their margin, in their own sd, is
    about k = 30 here. It checks that much, k > 15, as a guard that the spread has not grown;
    the rate itself needs the 46 seeds (Cantelli: 1e-3 needs k = 31.6)."""
    torch.set_num_threads(1)
    names = nb05_shipped_names()
    returns = np.array([names["rendered_episode"](names["agent"], seed=s)[0] for s in range(6)])
    threshold = names["THRESHOLD"]
    assert threshold == 90_000 and (returns > threshold).all()
    assert 1.5e5 < returns.mean() < 1.6e5
    assert (returns.mean() - threshold) / returns.std(ddof=1) > 15  # 6 seeds: 30 measured


# Notebook 05's live run, measured with seeds 1-8 (2026-12-24): per-seed margins of its two
# asserts, alpha[0] - alpha[1] and log(q_loss[0] / q_loss[1]), mean and sd over the 8 seeds.
NB05_LIVE_MEASURED = {"alpha falls": (0.1286, 0.0015), "critic loss falls (log)": (3.97, 0.20)}


def test_nb05_live_run_with_another_seed():
    """Section 4 of notebook 05 asserts that alpha and the critic loss fall in its 2000-step run.
    Over seeds 1-8 the margins were z = 87 and 19.5 (NB05_LIVE_MEASURED; z = 3.29 keeps the
    pair under 1e-3). Eight runs take 4 minutes, so this test replays one more seed (9, about
    30 s) and checks that both asserts hold and that its margins lie within 4 sd of the
    measured means: the measurement still describes the notebook's run."""
    torch.set_num_threads(1)
    run = nb05_live_run(9)
    margins = {
        "alpha falls": run["alpha"][0] - run["alpha"][1],
        "critic loss falls (log)": math.log(run["q_loss"][0] / run["q_loss"][1]),
    }
    for name, value in margins.items():
        mean, sd = NB05_LIVE_MEASURED[name]
        assert value > 0 and abs(value - mean) < 4 * sd, (name, value)
    assert min(mean / sd for mean, sd in NB05_LIVE_MEASURED.values()) > z_needed(2)
