"""Measurements on rollouts (the Monte-Carlo soft return, to compare a critic's Q with the truth)
and on a sweep's run folders (which runs finished, their logs stacked over seeds; end of file).

Convention (the same as :mod:`minisac.tabular` and :mod:`minisac.losses`, Haarnoja et al. 2018):
the soft Q-value leaves out the entropy of the CURRENT step,

    Q^π(s, a) = r(s, a) + γ E_{s'}[V^π(s')],      V^π(s) = E_{a~π}[Q^π(s, a) − α log π(a|s)].

One rollout ``s_0, a_0, r_0, s_1, a_1, r_1, …, s_T`` (actions from π) gives a sample of
``Q^π(s_t, a_t)`` for every step t, unbiased when ``s_T`` is terminal or the ``bootstrap`` is an
unbiased estimate of V^π(s_T) (see the end of the rollout, below), by the backward recursion

    G_{T−1} = r_{T−1} + γ (1 − terminated) V̂(s_T)        (V̂(s_T): the ``bootstrap``)
    G_t     = r_t + γ [G_{t+1} − α log π(a_{t+1}|s_{t+1})]  for t < T − 1,

i.e. ``G_t = r_t + Σ_{k≥1} γ^k [r_{t+k} − α log π(a_{t+k}|s_{t+k})] + …``: every later step pays
its reward and its entropy bonus, the current step pays only its reward. The bracket
``G_{t+1} − α log π(a_{t+1}|s_{t+1})`` is a one-sample estimate of the soft value V(s_{t+1}).

The end of the rollout: if ``s_T`` is terminal (``terminated_last``) nothing follows it. If the
rollout was cut by a time limit (truncated), ``s_T`` still has a future: pass an estimate of its
soft value as ``bootstrap`` (for example ``min_i Q̄_i(s_T, a') − α log π(a'|s_T)`` from a
critic, or the exact value from the oracle); ``bootstrap = 0`` counts the observed steps only.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import torch

from minisac.returns import soft_returns
from minisac.runio import read_csv
from minisac.sweep import last_eval_step, parse_cell

__all__ = [
    "bootstrap_interval",
    "critic_bias",
    "critic_bias_table",
    "critic_vs_monte_carlo",
    "difference_interval",
    "eval_rows",
    "evaluation_table",
    "finished_runs",
    "iqm",
    "iqm_difference_interval",
    "iqm_interval",
    "mean_of_evals",
    "mean_se",
    "parse_run_name",
    "policy_rollouts",
    "select_runs",
    "separates",
    "soft_returns",
    "stack_runs",
    "std_error",
]


def policy_rollouts(
    agent,
    env_id: str,
    seeds,
    steps: int,
    deterministic: bool = False,
    torch_seed: int = 0,
    action_noise: float = 0.0,
    env_kwargs: dict | None = None,
) -> dict:
    """Roll ``agent``'s policy out in one environment per seed, all envs stepped together.

    Each env is made with ``max_episode_steps=steps`` (so a time limit shorter than ``steps``,
    such as Pendulum's 200, does not cut the rollout) and reset with its seed; a rollout that
    terminates early keeps its last state for the remaining steps with reward 0 (``alive``
    says which steps are real). Actions are ``a ~ π(·|s)`` (``deterministic``: ``tanh(μ(s))``)
    in [−1, 1], drawn from a torch generator seeded with ``torch_seed`` (the global torch
    stream is left alone); ``action_noise`` adds N(0, σ²) to the action before the clip to
    [−1, 1] and the map to the env's bounds (``log_probs`` stay those of the policy's action).

    Returns a dict of float64 arrays: ``obs`` (N, steps, obs_dim), the state each action was
    taken in; ``actions`` (N, steps, act_dim); ``rewards``, ``log_probs`` (log π(a_t|s_t)) and
    ``alive`` (N, steps); ``terminated`` (N,) bool.
    """
    from minisac.distributions import ActionBounds
    from minisac.envs import make_env

    seeds = [int(s) for s in seeds]
    envs = [make_env(env_id, max_episode_steps=int(steps), **(env_kwargs or {})) for _ in seeds]
    bounds = ActionBounds.from_space(envs[0].action_space)
    obs = np.stack([env.reset(seed=s)[0] for env, s in zip(envs, seeds, strict=True)])
    n, act_dim = len(seeds), bounds.act_dim
    out = {
        "obs": np.zeros((n, steps, obs.shape[1])),
        "actions": np.zeros((n, steps, act_dim)),
        "rewards": np.zeros((n, steps)),
        "log_probs": np.zeros((n, steps)),
        "alive": np.zeros((n, steps), dtype=bool),
    }
    done = np.zeros(n, dtype=bool)
    generator = torch.Generator().manual_seed(int(torch_seed))
    noise_rng = np.random.default_rng(int(torch_seed))
    param = agent.actor.head.weight
    for t in range(steps):
        with torch.no_grad():
            dist = agent.actor(torch.as_tensor(obs, dtype=param.dtype, device=param.device))
            u = dist.loc + dist.scale * torch.randn(
                dist.loc.shape, generator=generator, dtype=dist.loc.dtype
            )  # (N, d) pre-tanh sample
            if deterministic:
                u = dist.loc
            action = torch.tanh(u)
            log_prob = dist._log_prob_from_pre_tanh(u)  # (N,), exact also where tanh(u) is ±1
        action = action.cpu().double().numpy()
        out["obs"][:, t] = obs
        out["actions"][:, t] = action
        out["log_probs"][:, t] = log_prob.cpu().double().numpy()
        out["alive"][:, t] = ~done
        if action_noise:
            action = np.clip(action + action_noise * noise_rng.standard_normal(action.shape), -1, 1)
        for i, env in enumerate(envs):
            if done[i]:
                continue
            next_obs, reward, terminated, truncated, _ = env.step(bounds.to_env(action[i]))
            out["rewards"][i, t] = float(reward)
            obs[i] = next_obs
            done[i] = bool(terminated)
    for env in envs:
        env.close()
    out["terminated"] = done
    return out


def critic_vs_monte_carlo(
    agent,
    env_id: str,
    seeds,
    start_steps: int,
    horizon: int,
    torch_seed: int = 0,
) -> dict:
    """The critic's Q(s, a) against the Monte-Carlo soft return, at states the policy visits.

    One stochastic rollout of ``start_steps + horizon`` steps per seed (:func:`policy_rollouts`);
    the start points are its first ``start_steps`` states and actions (s_t, a_t), the states of
    an ordinary episode when ``start_steps`` is the env's time limit. Every start point has at
    least ``horizon`` further steps, summed by :func:`soft_returns` with the agent's current α
    and γ and ``bootstrap = 0``; the left-out tail is at most
    ``γ^horizon · max_t |r_t − α log π_t| / (1 − γ)`` (returned as ``tail_bound``, measured on
    the rollouts' own rewards and log π). The critic's Q leaves out the current step's entropy,
    as :func:`soft_returns` does, so the two are estimates of the same ``Q^π(s_t, a_t)``.

    In an environment that terminates (Hopper falls), a rollout that ended before a start point
    has no state there: ``alive`` (N, start_steps) marks the real start points, and only those
    are test points. After the terminal step no reward and no entropy bonus is counted.

    Returns float64 arrays ``q`` (n_critics, N, start_steps) (every critic), ``q_min``
    (N, start_steps) (the minimum over critics, the value SAC's actor and target use) and
    ``mc`` (N, start_steps), the bool array ``alive`` (N, start_steps), and the floats
    ``alpha``, ``gamma``, ``tail_bound``.
    """
    roll = policy_rollouts(agent, env_id, seeds, start_steps + horizon, torch_seed=torch_seed)
    alpha, gamma = float(agent.alpha), float(agent.config.gamma)
    log_probs = np.where(roll["alive"], roll["log_probs"], 0.0)  # no entropy after termination
    returns = soft_returns(roll["rewards"], log_probs, alpha, gamma, roll["terminated"])
    obs = roll["obs"][:, :start_steps]  # (N, S, obs_dim)
    actions = roll["actions"][:, :start_steps]  # (N, S, act_dim)
    param = agent.actor.head.weight
    with torch.no_grad():
        q = agent.critic(
            torch.as_tensor(obs.reshape(-1, obs.shape[-1]), dtype=param.dtype),
            torch.as_tensor(actions.reshape(-1, actions.shape[-1]), dtype=param.dtype),
        )  # (n_critics, N·S)
    q = q.double().numpy().reshape(-1, *obs.shape[:2])
    per_step = np.abs(roll["rewards"] - alpha * log_probs).max()
    return {
        "q": q,
        "q_min": q.min(axis=0),
        "mc": returns[:, :start_steps],
        "alive": roll["alive"][:, :start_steps],
        "alpha": alpha,
        "gamma": gamma,
        "tail_bound": float(gamma**horizon * per_step / (1 - gamma)) if gamma < 1 else np.inf,
    }


BIAS_COLUMNS = ["step", "bias_min", "bias_first", "points", "mean_q_min", "mean_mc", "tail_bound"]


def critic_bias(
    agent, env_id: str, seeds, start_steps: int, horizon: int, torch_seed: int = 0
) -> dict:
    """One row of a critic-bias table: the mean of Q − G over the test points of
    :func:`critic_vs_monte_carlo` (only the ``alive`` ones, where the env terminates).

    ``bias_min`` uses the minimum over the critics (for one critic: that critic), the value
    SAC's actor and target use; ``bias_first`` uses critic 1 alone; ``points`` is the number of
    test points; ``mean_q_min`` and ``mean_mc`` are the two means whose difference is
    ``bias_min``. A positive bias is an overestimate.
    """
    out = critic_vs_monte_carlo(agent, env_id, seeds, start_steps, horizon, torch_seed)
    alive = out["alive"]  # (N, S)
    mc = out["mc"][alive]  # (points,)
    return {
        "bias_min": float((out["q_min"][alive] - mc).mean()),
        "bias_first": float((out["q"][0][alive] - mc).mean()),
        "points": int(alive.sum()),
        "mean_q_min": float(out["q_min"][alive].mean()),
        "mean_mc": float(mc.mean()),
        "tail_bound": out["tail_bound"],
    }


def critic_bias_table(
    run_dir: str | Path, steps, seeds, start_steps: int, horizon: int
) -> list[dict]:
    """:func:`critic_bias` at each snapshot ``step`` of one run folder (rows in ``steps`` order).

    The rollouts of snapshot ``step`` draw their actions with ``torch_seed = step``, so a row
    depends only on the snapshot, the seeds and the lengths: recomputing it on the same machine
    and software gives the same numbers bit for bit.
    """
    from minisac.train import load_agent

    rows = []
    for step in steps:
        agent, config = load_agent(run_dir, step=int(step))
        row = critic_bias(agent, config.env_id, seeds, start_steps, horizon, torch_seed=int(step))
        rows.append({"step": int(step), **row})
    return rows


EVALUATION_COLUMNS = ["run", "episodes", "mean_return", "std_return", "success_rate", "mean_length"]


def evaluation_table(
    sweep_dir: str | Path, episodes: int, env_kwargs: dict, seed: int | None = None
) -> list[dict]:
    """Each finished run of a sweep, evaluated on another variant of its environment.

    One row per run (:data:`EVALUATION_COLUMNS`, run names sorted): ``episodes`` deterministic
    episodes of its final checkpoint with ``env_kwargs`` *in place of* the ones it trained
    with, reset seeds ``seed, seed + 1, …`` (default: each run's own evaluation seeds). The
    grid values are in the run's name (:func:`parse_run_name`). Used to cross-evaluate agents
    trained on one task and tested on another (fixed goals against a moving one).
    """
    from minisac.train import evaluate

    rows = []
    for name in finished_runs(sweep_dir):
        result = evaluate(Path(sweep_dir) / name, episodes, seed, env_kwargs=env_kwargs)
        rows.append({"run": name, **{k: result[k] for k in EVALUATION_COLUMNS[1:]}})
    return rows


# ----------------------------------------------------------------------------------------------
# A sweep's run folders: which runs finished, their grid values, their logs stacked over seeds.
# A sweep folder (``minisac sweep``) holds ``spec.toml`` and one folder per run, named by
# :func:`minisac.sweep.run_name` (``alpha=0.05__seed=1``), each with progress.csv and eval.csv.


def parse_run_name(name: str) -> dict:
    """The grid values and seed in a run's name: ``"alpha=0.05__seed=1"`` → ``{"alpha": 0.05,
    "seed": 1}``. Each value is read as sweep.csv's cells are (int, else float, else the text
    such as ``auto``), so the result compares equal to a row of :func:`minisac.sweep.load_sweep`.
    """
    pairs = (part.split("=", 1) for part in name.split("__"))
    return {key: parse_cell(text) for key, text in pairs}


def finished_runs(sweep_dir: str | Path) -> list[str]:
    """The names, sorted, of the runs in ``sweep_dir`` whose eval.csv reached the sweep's steps.

    A run is finished when the last evaluation in its eval.csv is at (or past) ``steps`` of the
    sweep's own copy of its spec, ``sweep_dir/spec.toml``; a run still training, or never
    started, is left out.
    """
    sweep_dir = Path(sweep_dir)
    steps = tomllib.loads((sweep_dir / "spec.toml").read_text())["steps"]
    return sorted(
        run.name
        for run in sweep_dir.iterdir()
        if run.is_dir() and (last_eval_step(run) or 0) >= steps
    )


def select_runs(names: list[str], **where) -> list[str]:
    """The names whose grid values equal every ``key=value`` of ``where``, in their order.

    ``select_runs(names, alpha="auto")`` keeps the automatic-temperature runs; with no
    ``where`` every name is kept.
    """
    return [n for n in names if all(parse_run_name(n)[k] == v for k, v in where.items())]


def eval_rows(sweep_dir: str | Path, names: list[str], **extra) -> list[dict]:
    """One row per run and evaluation, with the keys of a sweep.csv row (see
    :func:`minisac.sweep.load_sweep`): ``run``, the grid values and seed, ``step``,
    ``mean_return`` and ``std_return`` (and ``success_rate`` where eval.csv has it), plus ``extra`` (e.g. a grid value the run shares with
    another sweep's). Read from each run's eval.csv, so a sweep still running can be plotted
    with :func:`minisac.plots.plot_bands`.
    """
    rows = []
    for name in names:
        evals = read_csv(Path(sweep_dir) / name / "eval.csv")
        for k, step in enumerate(evals["step"]):
            row = {"run": name, **parse_run_name(name), **extra, "step": int(step)}
            columns = [c for c in ("mean_return", "std_return", "success_rate") if c in evals]
            row.update({c: float(evals[c][k]) for c in columns})
            rows.append(row)
    return rows


def stack_runs(
    sweep_dir: str | Path, names: list[str], column: str, file: str = "progress.csv"
) -> tuple[np.ndarray, np.ndarray]:
    """``steps`` (T,) int and ``values`` (n_runs, T): one column of each run's CSV, row by row.

    Raises ValueError if the runs' ``step`` columns differ (Pendulum's fixed 200-step episodes
    and fixed evaluation steps keep the runs of a sweep aligned).
    """
    tables = [read_csv(Path(sweep_dir) / name / file) for name in names]
    steps = tables[0]["step"]
    if not all(np.array_equal(t["step"], steps) for t in tables):
        raise ValueError(f"the {file} files of {names} have different steps: cannot stack them.")
    return steps.astype(int), np.stack([t[column] for t in tables])


def mean_of_evals(sweep_dir: str | Path, names: list[str], column: str, steps) -> np.ndarray:
    """``(n_runs,)``: each run's mean of eval.csv's ``column`` over its evaluations at ``steps``.

    The one-number-per-seed summary that :func:`bootstrap_interval` takes (say, the mean return
    of the last three evaluations). Raises ValueError if the runs have no evaluation at one of
    ``steps`` (or misaligned ones, as :func:`stack_runs` does).
    """
    at, values = stack_runs(sweep_dir, names, column, file="eval.csv")
    missing = sorted(set(steps) - set(at.tolist()))
    if missing:
        raise ValueError(f"the runs {names} of {sweep_dir} have no evaluation at steps {missing}.")
    return values[:, np.isin(at, steps)].mean(axis=1)


def std_error(values, axis: int = 0) -> np.ndarray | float:
    """The standard error of the mean along ``axis``: sample std (ddof=1) / √n; nan if n < 2."""
    values = np.asarray(values, dtype=float)
    n = values.shape[axis]
    if n < 2:
        return np.full(np.delete(values.shape, axis), np.nan)[()]
    return values.std(axis=axis, ddof=1) / np.sqrt(n)


def mean_se(values) -> str:
    """``"  -248.7 ±  16.7 (n=3)"``: the mean of per-seed numbers ± its standard error, 1 decimal."""
    values = np.asarray(values, dtype=float)
    return f"{values.mean():8.1f} ± {std_error(values):5.1f} (n={len(values)})"


# ----------------------------------------------------------------------------------------------
# Confidence intervals over seeds: the percentile bootstrap, as rliable (Agarwal et al., 2021,
# "Deep RL at the edge of the statistical precipice", the field's reference) computes it, here
# with scipy.stats.bootstrap, which resamples in one vectorised call: rliable's own loop over
# resamples takes seconds per interval. tests/test_analysis.py checks both give the same
# intervals. One number per seed (say, the mean return of its last evaluations); the interval
# says where the mean over seeds would land if the experiment were repeated with new seeds.


def bootstrap_interval(
    scores, reps: int = 20_000, seed: int = 0, confidence: float = 0.95
) -> tuple[float, float, float]:
    """``(mean, low, high)``: the mean of per-seed ``scores`` (n,) and its bootstrap interval.

    Percentile bootstrap over seeds, ``reps`` resamples drawn from
    ``np.random.default_rng(seed)``: the same scores give the same interval on every machine.
    With 5 seeds the interval is wide and, if anything, too narrow (the percentile bootstrap
    under-covers at small n); read it as "at least this uncertain".
    """
    scores = _per_seed(scores, "scores")
    low, high = _percentile_bootstrap((scores,), _mean, reps, seed, confidence)
    return float(scores.mean()), low, high


def difference_interval(
    scores_a, scores_b, reps: int = 20_000, seed: int = 0, confidence: float = 0.95
) -> tuple[float, float, float]:
    """``(mean_a − mean_b, low, high)``: the difference of two settings' means over seeds.

    The seeds of the two settings are resampled independently (as rliable's
    ``StratifiedIndependentBootstrap`` does): the runs of one setting are not paired with the
    other's. The settings are *separated* at this confidence when the interval excludes 0
    (:func:`separates`).
    """
    a, b = _per_seed(scores_a, "scores_a"), _per_seed(scores_b, "scores_b")
    low, high = _percentile_bootstrap((a, b), _difference_of_means, reps, seed, confidence)
    return float(a.mean() - b.mean()), low, high


# ----------------------------------------------------------------------------------------------
# The interquartile mean (IQM) and its stratified bootstrap interval, as rliable reports
# algorithms (Agarwal et al. 2021, Section 4, "Recommendations and Tools for Reliable Evaluation",
# its robust aggregate metrics; rliable 1.2,
# ``metrics.aggregate_iqm`` and ``library.StratifiedBootstrap``). The IQM is the mean of the
# middle half of all runs' scores (tasks pooled): it ignores the best and worst quarter, so one
# lucky or broken seed moves it less than the mean, and it is less noisy than the median. The
# bootstrap is *stratified*: each task's runs are resampled among themselves, so every resample
# keeps the same number of runs per task. tests/test_analysis.py checks both against rliable.


def iqm(scores) -> float:
    """The interquartile mean of ``scores`` (any shape, all entries pooled): the mean after
    cutting ``floor(n / 4)`` scores from each end of the sorted ``n`` (``scipy.stats.trim_mean``
    with 0.25, rliable's ``aggregate_iqm``). With 5 runs it is the mean of the middle 3."""
    from scipy.stats import trim_mean

    values = np.asarray(scores, dtype=np.float64)
    if values.size == 0 or not np.all(np.isfinite(values)):
        raise ValueError(f"iqm needs finite scores, at least one; got shape {values.shape}.")
    return float(trim_mean(values, 0.25, axis=None))


def iqm_interval(
    scores, reps: int = 20_000, seed: int = 0, confidence: float = 0.95
) -> tuple[float, float, float]:
    """``(iqm, low, high)``: the IQM of a ``(n_runs, n_tasks)`` score matrix (or ``(n_runs,)``
    for one task) and its stratified percentile-bootstrap interval (``reps`` resamples, each
    task's runs resampled with replacement among themselves, ``np.random.default_rng(seed)``)."""
    runs = _score_matrix(scores, "scores")
    rng = np.random.default_rng(seed)
    resampled = _iqm_of_resamples(runs, reps, rng)
    low, high = _percentiles(resampled, confidence)
    return iqm(runs), low, high


def iqm_difference_interval(
    scores_a, scores_b, reps: int = 20_000, seed: int = 0, confidence: float = 0.95
) -> tuple[float, float, float]:
    """``(iqm_a − iqm_b, low, high)``: the difference of two algorithms' IQMs on the same tasks,
    each algorithm's runs resampled independently (stratified per task). The two are
    *separated* at this confidence when the interval excludes 0 (:func:`separates`)."""
    a, b = _score_matrix(scores_a, "scores_a"), _score_matrix(scores_b, "scores_b")
    if a.shape[1] != b.shape[1]:
        raise ValueError(
            f"scores_a has {a.shape[1]} tasks and scores_b {b.shape[1]}: compare "
            "two algorithms on the same tasks."
        )
    rng = np.random.default_rng(seed)
    resampled = _iqm_of_resamples(a, reps, rng) - _iqm_of_resamples(b, reps, rng)
    low, high = _percentiles(resampled, confidence)
    return iqm(a) - iqm(b), low, high


def _score_matrix(scores, name: str) -> np.ndarray:
    runs = np.asarray(scores, dtype=np.float64)
    runs = runs[:, None] if runs.ndim == 1 else runs
    if runs.ndim != 2 or runs.shape[0] < 2 or not np.all(np.isfinite(runs)):
        raise ValueError(
            f"{name} must be finite scores of shape (n_runs,) or (n_runs, n_tasks) with at least "
            f"2 runs; got shape {np.shape(scores)}."
        )
    return runs


def _iqm_of_resamples(runs: np.ndarray, reps: int, rng: np.random.Generator) -> np.ndarray:
    """(reps,) IQMs of stratified resamples of ``runs`` (n_runs, n_tasks)."""
    from scipy.stats import trim_mean

    n_runs, n_tasks = runs.shape
    picks = rng.integers(0, n_runs, size=(reps, n_runs, n_tasks))  # run indices per task
    resampled = np.take_along_axis(runs[None], picks, axis=1)  # (reps, n_runs, n_tasks)
    return trim_mean(resampled.reshape(reps, -1), 0.25, axis=1)


def _percentiles(values: np.ndarray, confidence: float) -> tuple[float, float]:
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}.")
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(values, [tail, 100 - tail])
    return float(low), float(high)


def separates(interval: tuple[float, float, float]) -> bool:
    """True when a :func:`difference_interval` excludes 0 (its low and high have one sign)."""
    _, low, high = interval
    return low > 0 or high < 0


def _per_seed(scores, name: str) -> np.ndarray:
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim != 1 or len(scores) < 2 or not np.all(np.isfinite(scores)):
        raise ValueError(
            f"{name} must be a 1-D array of finite numbers, one per seed, with at least 2 seeds; "
            f"got shape {scores.shape}."
        )
    return scores


def _mean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return x.mean(axis=axis)


def _difference_of_means(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
    return x.mean(axis=axis) - y.mean(axis=axis)


def _percentile_bootstrap(samples, statistic, reps: int, seed: int, confidence: float):
    """(low, high) of the percentile bootstrap of ``statistic(*samples)``, each sample resampled
    on its own (``paired=False``)."""
    from scipy.stats import bootstrap

    if all(np.ptp(x) == 0 for x in samples):  # no spread: every resample gives the statistic
        value = float(statistic(*samples))
        return value, value
    result = bootstrap(
        samples,
        statistic,
        n_resamples=reps,
        confidence_level=confidence,
        method="percentile",
        vectorized=True,
        paired=False,
        rng=np.random.default_rng(seed),
    )
    return float(result.confidence_interval.low), float(result.confidence_interval.high)
