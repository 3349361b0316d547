"""Claims of notebooks/06_what_makes_sac_work about the shipped sweeps, as fast pytest checks.

The notebook asserts each claim of its text beside it; these tests check, from the shipped files
alone, what its prose states without a code cell: the settings the introduction gives for every
run, that every planned run finished, that the package's readers agree with sweep.csv, and the
α = 1 entropy sentence.
"""

import json
import math
import tomllib

import numpy as np
import pytest

from minisac.analysis import (
    eval_rows,
    finished_runs,
    mean_of_evals,
    parse_run_name,
    select_runs,
    stack_runs,
)
from minisac.runio import find_results_dir, read_csv
from minisac.sweep import load_sweep

SWEEPS = find_results_dir() / "sweeps"
NAMES = ["pendulum_alpha", "pendulum_critics", "pendulum_tau", "pendulum_target_entropy"]


@pytest.mark.parametrize("sweep", NAMES)
def test_every_planned_run_finished(sweep):
    spec = tomllib.loads((SWEEPS / sweep / "spec.toml").read_text())
    planned = len(spec["seeds"]) * math.prod(len(v) for v in spec.get("grid", {}).values())
    folders = sorted(p.name for p in (SWEEPS / sweep).iterdir() if p.is_dir())
    assert finished_runs(SWEEPS / sweep) == folders and len(folders) == planned


@pytest.mark.parametrize("sweep", NAMES)
def test_every_run_has_the_settings_the_introduction_states(sweep):
    """64 x 64 networks, 8000 steps, 1000 warm-up steps, 5 evaluation episodes and a snapshot
    every 1000 steps, on Pendulum-v1."""
    for run in finished_runs(SWEEPS / sweep):
        config = json.loads((SWEEPS / sweep / run / "config.json").read_text())
        assert (config["env_id"], config["steps"]) == ("Pendulum-v1", 8000)
        assert (config["eval_every"], config["eval_episodes"], config["snapshot_every"]) == (
            1000,
            5,
            1000,
        )
        assert config["sac"]["hidden"] == [64, 64] and config["sac"]["learning_starts"] == 1000


@pytest.mark.parametrize("sweep", NAMES)
def test_eval_rows_are_the_rows_of_sweep_csv(sweep):
    shipped = load_sweep(SWEEPS / sweep)
    rows = eval_rows(SWEEPS / sweep, finished_runs(SWEEPS / sweep))
    key = lambda r: (r["run"], r["step"])  # noqa: E731
    assert sorted(map(key, rows)) == sorted(map(key, shipped))
    by_key = {key(r): r for r in shipped}
    for row in rows:
        expected = by_key[key(row)]
        returns = ("mean_return", "std_return")
        assert {k: expected[k] for k in row if k not in returns} == {
            k: v for k, v in row.items() if k not in returns
        }
        assert [expected[k] for k in returns] == pytest.approx([row[k] for k in returns], rel=1e-12)


def test_alpha_1_policy_is_the_most_random_but_far_from_uniform():
    """Section 1.2: at α = 1 the final entropy estimate is 0.035 nats, the highest of the five
    temperatures, and 0.66 nats below the uniform policy's log 2 (its KL from uniform)."""
    sweep = SWEEPS / "pendulum_alpha"
    names = finished_runs(sweep)
    final = {
        a: stack_runs(sweep, select_runs(names, alpha=a), "entropy")[1][:, -1].mean()
        for a in ("auto", 0.0, 0.05, 0.2, 1.0)
    }
    assert max(final, key=final.get) == 1.0
    assert f"{final[1.0]:.3f}" == "0.035"
    assert f"{np.log(2) - final[1.0]:.2f}" == "0.66"


# ---------------------------------------------------------------- the 5-seed sweeps (sections 1.6,
# 2.1 and 3.1): PointMaze without HER for the temperature, Hopper for the critics and the target
FIVE_SEED = {
    "pointmaze_alpha": ("PointMaze_UMaze-v3", 20000, 1000, 20),
    "hopper_critics": ("Hopper-v5", 20000, 5000, 5),
    "hopper_tau": ("Hopper-v5", 20000, 5000, 5),
    "pointmaze_tau": ("PointMaze_UMaze-v3", 20000, 1000, 20),
    "pointmaze_moving_target": ("PointMaze_UMaze-v3", 20000, 1000, 20),  # notebook 09, 4.1
    "pointmaze_target_entropy": ("PointMaze_UMaze-v3", 20000, 1000, 20),
    "pointmaze_critics": ("PointMaze_UMaze-v3", 20000, 1000, 20),
}


@pytest.mark.parametrize("sweep", list(FIVE_SEED))
def test_five_seed_sweeps_finished_with_the_stated_settings(sweep):
    """Every planned run finished, 5 seeds per setting, 128 x 128 networks, and the env, steps,
    warm-up and evaluation episodes that notebook 06 states; the spec in sweeps/ is the one
    the sweep ran (its copy in the sweep folder)."""
    env, steps, warmup, episodes = FIVE_SEED[sweep]
    spec = tomllib.loads((SWEEPS / sweep / "spec.toml").read_text())
    assert spec == tomllib.loads((SWEEPS.parent.parent / "sweeps" / f"{sweep}.toml").read_text())
    assert spec["seeds"] == [0, 1, 2, 3, 4]
    planned = len(spec["seeds"]) * math.prod(len(v) for v in spec.get("grid", {}).values())
    folders = sorted(p.name for p in (SWEEPS / sweep).iterdir() if p.is_dir())
    assert finished_runs(SWEEPS / sweep) == folders and len(folders) == planned
    for run in folders:
        config = json.loads((SWEEPS / sweep / run / "config.json").read_text())
        assert (config["env_id"], config["steps"], config["her"]) == (env, steps, False)
        assert (config["sac"]["learning_starts"], config["eval_episodes"]) == (warmup, episodes)
        assert config["sac"]["hidden"] == [128, 128]
        assert "command" in config and "git_commit" in config  # provenance beside the run


@pytest.mark.parametrize("sweep", ["hopper_critics", "hopper_tau", "pointmaze_tau"])
def test_critic_bias_tables_cover_every_run_and_snapshot(sweep):
    """critic_bias.csv (written by `minisac critic-bias`, its command in critic_bias.COMMAND.txt)
    has a row for each snapshot that notebook 06 reads, with Q − G = mean Q − mean G."""
    command = (SWEEPS / sweep / "critic_bias.COMMAND.txt").read_text()
    assert "python -m minisac critic-bias" in command and " git " in command
    for run in finished_runs(SWEEPS / sweep):
        table = read_csv(SWEEPS / sweep / run / "critic_bias.csv")
        assert table["step"].astype(int).tolist() == [10000, 20000]
        assert (table["points"] > 0).all()
        np.testing.assert_allclose(
            table["bias_min"], table["mean_q_min"] - table["mean_mc"], rtol=1e-9, atol=1e-9
        )
        if parse_run_name(run).get("n_critics", 2) == 2:
            assert (table["bias_min"] <= table["bias_first"] + 1e-9).all()  # the min is lower


def _last_evals(sweep, names, column, steps=(15000, 17500, 20000)):
    return mean_of_evals(SWEEPS / sweep, names, column, steps)


def _bias(sweep, names, column="bias_min"):
    return np.stack([read_csv(SWEEPS / sweep / n / "critic_bias.csv")[column] for n in names])


def test_section_1_6_entropy_bonus_separates_on_the_sparse_maze():
    """The automatic temperature's success rate at steps 15k-20k is higher than alpha = 0's, and
    the interval of the difference excludes 0; alpha = 0's entropy ends below every auto seed's."""
    from minisac.analysis import difference_interval, separates

    names = finished_runs(SWEEPS / "pointmaze_alpha")
    auto, zero = (select_runs(names, alpha=a) for a in ("auto", 0.0))
    diff = difference_interval(
        *(_last_evals("pointmaze_alpha", n, "success_rate") for n in (auto, zero))
    )
    assert separates(diff) and diff[0] > 0
    entropy = {
        a: np.nanmean(stack_runs(SWEEPS / "pointmaze_alpha", n, "entropy")[1][:, -10:], axis=1)
        for a, n in (("auto", auto), (0.0, zero))
    }
    assert entropy[0.0].max() < entropy["auto"].min()


def test_section_1_7_target_entropy_on_the_maze_sets_entropy_but_success_cannot_tell():
    """Targets 0, -2 (section 1.6's automatic runs) and -4: every seed's final alpha and late
    entropy are in the order of its target; no two targets' success rates at 15k-20k are
    separated."""
    from minisac.analysis import difference_interval, separates

    te = finished_runs(SWEEPS / "pointmaze_target_entropy")
    runs = {
        0.0: ("pointmaze_target_entropy", select_runs(te, target_entropy=0.0)),
        -2.0: (
            "pointmaze_alpha",
            select_runs(finished_runs(SWEEPS / "pointmaze_alpha"), alpha="auto"),
        ),
        -4.0: ("pointmaze_target_entropy", select_runs(te, target_entropy=-4.0)),
    }
    score = {t: _last_evals(s, n, "success_rate") for t, (s, n) in runs.items()}
    for a, b in ((0.0, -2.0), (-4.0, -2.0), (0.0, -4.0)):
        assert not separates(difference_interval(score[a], score[b]))
    alpha = {t: stack_runs(SWEEPS / s, n, "alpha")[1][:, -1] for t, (s, n) in runs.items()}
    entropy = {
        t: np.nanmean(stack_runs(SWEEPS / s, n, "entropy")[1][:, -10:], axis=1)
        for t, (s, n) in runs.items()
    }
    for low, high in ((-4.0, -2.0), (-2.0, 0.0)):
        assert alpha[low].max() < alpha[high].min() and entropy[low].max() < entropy[high].min()


def test_section_2_2_the_target_network_separates_on_the_sparse_maze():
    """tau = 0.005 succeeds more often than tau = 1 at steps 15k-20k (the difference's interval
    excludes 0), every tau = 1 seed below every tau = 0.005 seed; at 10k four tau = 1 critics
    are off by more than any tau = 0.005 critic, at 20k the mean biases are not separated."""
    from minisac.analysis import difference_interval, separates

    names = finished_runs(SWEEPS / "pointmaze_tau")
    default, none = (select_runs(names, tau=t) for t in (0.005, 1.0))
    score = {
        k: _last_evals("pointmaze_tau", n, "success_rate") for k, n in (("d", default), ("n", none))
    }
    diff = difference_interval(score["d"], score["n"])
    assert separates(diff) and diff[0] > 0 and score["n"].max() < score["d"].min()
    bias_d, bias_n = _bias("pointmaze_tau", default), _bias("pointmaze_tau", none)
    far = bias_n[np.abs(bias_n[:, 0]) > np.abs(bias_d[:, 0]).max(), 0]
    assert len(far) == 4 and (far > 0).sum() == 2  # "two too high and two too low"
    assert not separates(difference_interval(bias_n[:, 1], bias_d[:, 1]))


def test_section_2_2_baseline_is_bit_identical_to_section_1_6s_automatic_runs():
    """pointmaze_tau's tau = 0.005 runs repeat pointmaze_alpha's automatic ones (same settings,
    another commit, an AVX2 CPU against an AVX-512 one): every progress.csv and eval.csv column
    but the wall-clock time is identical, row for row."""
    for seed in range(5):
        for table in ("progress.csv", "eval.csv"):
            a = read_csv(SWEEPS / "pointmaze_alpha" / f"alpha=auto__seed={seed}" / table)
            b = read_csv(SWEEPS / "pointmaze_tau" / f"tau=0.005__seed={seed}" / table)
            assert list(a) == list(b)
            for column in a:
                if column != "time_s":
                    np.testing.assert_array_equal(a[column], b[column], err_msg=column)
    machines = [
        json.loads((SWEEPS / sweep / run / "config.json").read_text())["machine"]["cpu_isa"]
        for sweep, run in (
            ("pointmaze_alpha", "alpha=auto__seed=0"),
            ("pointmaze_tau", "tau=0.005__seed=0"),
        )
    ]
    assert machines == ["avx2", "avx512"]


def test_section_3_2_on_the_maze_one_critic_ends_above_two_and_the_loss_cannot_tell():
    """pointmaze_critics: the two-critic runs are pointmaze_tau's tau = 0.005 runs (every
    progress.csv column but the time); critic_bias.csv has the 8 snapshots; one critic's bias
    minus two's is separated (positive) at 15k, 17.5k and 20k only; at 20k every single critic
    is above 0 and every twin minimum below; per critic the loss stays below 0.2 in every
    episode; the success rate does not separate the two."""
    from minisac.analysis import difference_interval, separates

    names = finished_runs(SWEEPS / "pointmaze_critics")
    twin, single = (select_runs(names, n_critics=k) for k in (2, 1))
    for seed, run in enumerate(twin):
        a = read_csv(SWEEPS / "pointmaze_critics" / run / "progress.csv")
        b = read_csv(SWEEPS / "pointmaze_tau" / f"tau=0.005__seed={seed}" / "progress.csv")
        for column in a:
            if column != "time_s":
                np.testing.assert_array_equal(a[column], b[column], err_msg=column)
    steps = list(range(2500, 20001, 2500))
    for run in names:
        table = read_csv(SWEEPS / "pointmaze_critics" / run / "critic_bias.csv")
        assert table["step"].astype(int).tolist() == steps and (table["points"] > 0).all()
    b_twin, b_single = _bias("pointmaze_critics", twin), _bias("pointmaze_critics", single)
    separated = [
        s
        for j, s in enumerate(steps)
        if separates(d := difference_interval(b_single[:, j], b_twin[:, j])) and d[0] > 0
    ]
    assert separated == [15000, 17500, 20000]
    assert b_single[:, -1].min() > 0 > b_twin[:, -1].max()
    for k, runs in ((2, twin), (1, single)):
        loss = stack_runs(SWEEPS / "pointmaze_critics", runs, "q_loss")[1] / k
        assert np.nanmax(loss) < 0.2
    success = [_last_evals("pointmaze_critics", n, "success_rate") for n in (twin, single)]
    assert not separates(difference_interval(*success))


def test_section_3_1_single_critic_overestimates_and_the_return_cannot_tell():
    """On Hopper the single critic's bias is higher than the twin minimum's at both snapshots
    (separated), positive in every seed at 20k while the twin's interval includes 0; the return
    at 15k-20k does not separate one critic from two."""
    from minisac.analysis import bootstrap_interval, difference_interval, separates

    names = finished_runs(SWEEPS / "hopper_critics")
    twin, single = (select_runs(names, n_critics=k) for k in (2, 1))
    b_twin, b_single = _bias("hopper_critics", twin), _bias("hopper_critics", single)
    for j in range(2):
        diff = difference_interval(b_single[:, j], b_twin[:, j])
        assert separates(diff) and diff[0] > 0
    assert b_single[:, 1].min() > 0
    _, low, high = bootstrap_interval(b_twin[:, 1])
    assert low < 0 < high
    returns = [_last_evals("hopper_critics", n, "mean_return") for n in (twin, single)]
    assert not separates(difference_interval(*returns))
