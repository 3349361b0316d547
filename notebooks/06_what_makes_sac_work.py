# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 06 · What makes SAC work
#
# Notebooks 01 to 05 built SAC and ran it. This one takes it apart again, one ingredient at a
# time, and asks what each contributes. It asks twice.
#
# **First, from the inside, on `Pendulum-v1`** (swing a pendulum up and hold it there: 3
# observations $(\cos\theta, \sin\theta, \dot\theta)$, one torque in $[-2, 2]$, reward
# $-(\theta^2 + 0.1\,\dot\theta^2 + 0.001\,u^2)$ per step with $|\theta| \le \pi$,
# $|\dot\theta| \le 8$ and $|u| \le 2$ (gymnasium 1.4.0, `envs/classic_control/pendulum.py`), so
# a step costs at most $\pi^2 + 6.4 + 0.004 \approx 16.27$ and a 200-step return lies between
# about −3255 and 0; every evaluation of the sweeps below stays well above that floor). Four
# small sweeps, a grid of settings × 3 seeds each: 64 × 64
# networks, 8000 environment steps, 1000 random warm-up steps, an evaluation of 5 deterministic
# episodes every 1000 steps, and the agent kept every 1000 steps (`snapshots/`), so we can go
# back and question the critic and the policy at any point of training. Pendulum is cheap enough
# for that, but too easy to show what the ingredients are *for*: its reward is dense and the
# random warm-up already visits much of its state space. On Pendulum, with three seeds, these
# runs cannot tell $\alpha = 0$ from the automatic temperature on the return, nor one critic
# from two. That is a finding about Pendulum (and three seeds), not about SAC.
#
# **Second, where each ingredient should matter, with 5 seeds per setting and a confidence
# interval on every comparison it draws a conclusion from**: entropy and exploration on the sparse-reward PointMaze of
# notebook 04, without HER (sections 1.6 and 1.7); the target network and clipped double-Q on
# `Hopper-v5`, a MuJoCo locomotion task whose critics must generalise over an 11-dimensional
# state (sections 2.1 and 3.1), and again on the maze (sections 2.2 and 3.2). These runs are short (20 000 steps), so they answer "does the
# ingredient make a difference that five seeds can see early in training?", not "how well does
# SAC do in the end?".
#
# 1. **Entropy regularisation**: fixed temperatures $\alpha \in \{0, 0.05, 0.2, 1\}$ against the
#    automatic one; how $\alpha$ and the policy's entropy move; the target entropy; what the
#    entropy bonus does to exploration, to the return and to robustness; then $\alpha = 0$
#    against the automatic temperature, and three target entropies, on the maze;
# 2. **target networks**: $\tau = 1$ (none), $0.005$ (SAC's default) and $0.0005$; then $\tau = 1$
#    against $0.005$ on Hopper and on the sparse maze;
# 3. **Q-function stability**: one critic against clipped double-Q, measured the honest way:
#    the critic's $Q(s,a)$ against Monte-Carlo soft returns of the same policy, on Pendulum, on
#    Hopper, and on the maze over training, with the critic's loss;
# 4. **seeds as a batch dimension**: a population of ten runs trained live, in one process;
# 5. a short quiz.
#
# **Bands.** Every curve is the mean over the seeds of its setting. The shaded band is ± one
# standard error of that mean (sample standard deviation / $\sqrt n$) when the setting has at
# least 3 finished seeds, and the min–max range over seeds when it has fewer; the legend gives
# $n$. `minisac.plots.plot_bands` draws the return curves, `plot_band` the other curves and
# `seed_band` the error bars, all with this one rule. Three seeds is few: read a band as "how
# much the seeds disagree", not as a confidence interval.
#
# **Intervals** (sections 1.6 and 1.7, sections 2.1 and 2.2, sections 3.1 and 3.2). Each run is
# summarised by one number: its mean over its last three evaluations, or its critic's mean bias
# at a snapshot. A setting's interval
# is the 95 % percentile bootstrap of the mean over its 5 seeds
# (`minisac.analysis.bootstrap_interval`, 20 000 resamples, seeded; the method of rliable,
# Agarwal et al. 2021, which the tests check it against), and a difference between two settings
# gets an interval of its own, the two settings' seeds resampled independently
# (`difference_interval`). Two settings are *separated* when the interval of their difference
# excludes 0; otherwise the comparison is *inconclusive*, and the text says so. Five seeds give
# wide intervals, and at $n = 5$ the percentile bootstrap tends to be too narrow rather than too
# wide: a separation that only just excludes 0 is weak evidence. Two more caveats. Runs with the
# same seed share their random warm-up (their first evaluations are identical), so the settings
# are paired; resampling them independently ignores the pairing, which widens the interval of a
# difference when paired runs are positively correlated. And many intervals are reported, a
# few per section: at 95 % each, about one in twenty may exclude 0 by chance.
#
# **Numbers in the text.** Where a paragraph quotes a number, a code cell computes it from the
# shipped runs (or from a rollout of their saved agents) and writes the paragraph, with an
# `assert` on each claim, so the text cannot drift from the data. A number computed live is
# printed only at a precision that the spread between machines cannot change
# (`minisac.portable.stable`).

# %%
import math
import shlex
import tempfile
import tomllib
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import Markdown, clear_output, display

from minisac.analysis import (
    bootstrap_interval,
    critic_bias_table,
    critic_vs_monte_carlo,
    difference_interval,
    eval_rows,
    finished_runs,
    mean_of_evals,
    mean_se,
    policy_rollouts,
    select_runs,
    separates,
    stack_runs,
    std_error,
)
from minisac.plots import plot_band, plot_bands, seed_band
from minisac.population_train import train_population
from minisac.portable import significant, stable
from minisac.quiz import Question, Quiz
from minisac.runio import find_results_dir, read_csv, snapshot_steps
from minisac.sac import SACConfig
from minisac.train import TrainConfig, load_agent

torch.set_num_threads(1)
plt.rcParams["figure.dpi"] = 80
ENV_ID = "Pendulum-v1"
ENV_NOTE = "Pendulum-v1"  # the figures of sections 1.1-1.5, 2 and 3 (1.6, 2.1, 3.1 say theirs)

SWEEPS = find_results_dir() / "sweeps"  # results/ beside notebooks/
# The runs this notebook reads: every run of the four sweeps whose eval.csv reached the sweep's
# steps (minisac.analysis.finished_runs). As shipped, that is every run the sweeps planned.
FINISHED = {
    sweep: finished_runs(SWEEPS / sweep)
    for sweep in ("pendulum_alpha", "pendulum_critics", "pendulum_tau", "pendulum_target_entropy")
}


def runs(sweep, **where):
    # The finished runs of `sweep` whose grid values match `where`: runs("pendulum_alpha", alpha=0.2)
    return select_runs(FINISHED[sweep], **where)


def alpha_runs(a):
    # (sweep folder, run names) of one temperature of the alpha sweep
    return SWEEPS / "pendulum_alpha", runs("pendulum_alpha", alpha=a)


def setting_runs(sweep, key, value, baseline):
    # (sweep folder, run names) for one setting of `key`; its baseline value is the alpha=auto runs
    if value == baseline:
        return alpha_runs("auto")
    return SWEEPS / sweep, runs(sweep, **{key: value})


def shown(x, digits=3):
    # A number read from the shipped files, to `digits` significant figures, with a minus sign.
    return significant(digits)(x).replace("-", "−")


def every_seed_below(x, y):
    # Whether every seed of setting x scored below every seed of setting y. With three seeds
    # against three this is the strongest ordering the data can show: if the setting made no
    # difference, it would happen by chance with probability 1/20 (one-sided exact permutation
    # test: 1 of the C(6, 3) = 20 ways to split six runs into two groups of three).
    return bool(np.max(x) < np.min(y))


def with_interval(ci, digits=2):
    # "0.62 [0.41, 0.80]": a mean over seeds and its 95 % bootstrap interval (from shipped files)
    mean, low, high = ci
    return f"{shown(mean, digits)} [{shown(low, digits)}, {shown(high, digits)}]"


def print_spec(sweep_dir):
    # the sweep's own copy of its spec and its COMMAND.txt; returns the spec
    spec = tomllib.loads((sweep_dir / "spec.toml").read_text())
    print(f"spec {spec['name']!r}: {spec['env']}, {spec['steps']} steps, seeds {spec['seeds']}")
    print(f"  grid {spec['grid']}, base {spec['base']}")
    for line in (sweep_dir / "COMMAND.txt").read_text().splitlines():
        print("  COMMAND.txt:", line)
    return spec


# %%
for sweep in FINISHED:
    spec = tomllib.loads((SWEEPS / sweep / "spec.toml").read_text())  # the sweep's copy
    planned = len(spec["seeds"]) * math.prod(len(v) for v in spec["grid"].values())
    print(
        f"spec {spec['name']!r}: {spec['env']}, {spec['steps']} steps, grid {spec['grid']}, "
        f"seeds {spec['seeds']}"
    )
    print(f"  finished runs read here: {len(FINISHED[sweep])} of {planned}")
    for line in (SWEEPS / sweep / "COMMAND.txt").read_text().splitlines():
        print("  COMMAND.txt:", line)
    # what the introduction says of every run
    assert (spec["env"], spec["steps"], spec["seeds"]) == (ENV_ID, 8000, [0, 1, 2])
    assert spec["base"] == {
        "hidden": [64, 64],
        "learning_starts": 1000,
        "eval_every": 1000,
        "eval_episodes": 5,
        "snapshot_every": 1000,
    }
baseline = runs("pendulum_alpha", alpha="auto")
print("baseline (automatic alpha, tau = 0.005, two critics, target entropy -1):", baseline)

# %% [markdown]
# ## 1. Entropy regularisation
#
# SAC maximises $\mathbb E\big[\sum_t \gamma^t (r_t + \alpha\,\mathcal H(\pi(\cdot\mid s_t)))\big]$.
# The temperature $\alpha$ sets the exchange rate between reward and entropy: $\alpha = 0$ is
# plain (deterministic-in-the-limit) actor-critic, large $\alpha$ pays the agent for acting
# randomly. The automatic temperature (`alpha = "auto"`, starting at $\alpha = 1$) adjusts
# $\log\alpha$ so that the policy's entropy tracks a target, $-\dim\mathcal A = -1$ nat here.
#
# Pendulum's rewards are between about $-16.3$ and $0$ per step, and the entropy of a 1-D squashed
# Gaussian is at most $\log 2 \approx 0.69$ nats (uniform on $[-1, 1]$), so $\alpha = 1$ is a
# large but not overwhelming bonus near the bottom, and a dominant one near the top, where the
# reward is close to 0.
#
# ### 1.1 Return

# %%
ALPHAS = [a for a in ["auto", 0.0, 0.05, 0.2, 1.0] if runs("pendulum_alpha", alpha=a)]
alpha_rows = [r for a in ALPHAS for r in eval_rows(*alpha_runs(a))]
fig, ax = plt.subplots(figsize=(8, 4.5))
plot_bands(alpha_rows, group="alpha", ax=ax)
ax.set_title(f"{ENV_NOTE}: evaluation return (5 deterministic episodes) by temperature")
ax.set_xlabel("environment step")
plt.show()

# %%
LATE = (6000, 7000, 8000)  # "late return": the mean of the last three evaluations of a run


def late_return(sweep_dir, names):
    # per run, the mean evaluation return over the steps in LATE
    return mean_of_evals(sweep_dir, names, "mean_return", LATE)


late_by_alpha = {a: late_return(*alpha_runs(a)) for a in ALPHAS}
final_by_alpha = {
    a: stack_runs(*alpha_runs(a), "mean_return", file="eval.csv")[1][:, -1] for a in ALPHAS
}
print("alpha   final return (step 8000)     late return (steps 6000-8000)")
for a in ALPHAS:
    print(f"{str(a):>5}  {mean_se(final_by_alpha[a])}  {mean_se(late_by_alpha[a])}")
ranking = sorted(ALPHAS, key=lambda a: -late_by_alpha[a].mean())
print("ranked by late return:", ranking)

# %%
late = {a: late_by_alpha[a].mean() for a in ALPHAS}
ordered_pairs = [
    (a, b) for a in ALPHAS for b in ALPHAS if every_seed_below(late_by_alpha[a], late_by_alpha[b])
]
assert late[0.0] >= late["auto"]  # "alpha = 0's mean is not below the automatic one's"
assert ordered_pairs == []  # "no temperature's seeds all lie below another's": no ranking
display(
    Markdown(
        "By the late return (the mean of the evaluations at steps 6000–8000), the temperatures' "
        "means come out as "
        + ", ".join(f"`{a}` ({shown(late[a])})" for a in ranking)
        + ". With three seeds per temperature that order is inside the noise: for no two "
        "temperatures do all three seeds of one lie below all three of the other, the only "
        "pattern that three seeds against three could show at the 5 % level (probability 1/20 "
        "by chance). So **these runs cannot rank the temperatures** on the return. What they do "
        r"show is that $\alpha = 0$ learns the task: its mean is not below the automatic "
        "temperature's, and its seeds interleave with those of every other temperature. On this "
        "small, dense-reward task the entropy bonus is not needed to learn. Folklore says the "
        "bonus is needed to explore; Pendulum's reward is dense and its 1000 random warm-up steps "
        "already visit a good part of the state space, so there is little left to discover "
        "(section 1.4 measures it). Section 1.6 asks the same question on a task where exploring "
        "is the hard part."
    )
)

# %% [markdown]
# ### 1.2 The temperature and the entropy during training
#
# `progress.csv` logs, for every training episode (200 steps), the mean over its updates of
# $\alpha$ and of the single-sample entropy estimate $-\log\pi(\tilde a\mid s)$ on the batch. A
# fixed $\alpha$ is a flat line; the automatic one starts at 1.

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.3))
steps, auto_alpha = stack_runs(*alpha_runs("auto"), "alpha")
plot_band(ax1, steps, auto_alpha, "alpha=auto", color="C0")
for k, a in enumerate(ALPHAS):
    if a != "auto" and a > 0:
        ax1.axhline(a, color=f"C{k}", ls=":", label=f"alpha={a} (fixed)")
ax1.set_yscale("log")
ax1.set_title(f"{ENV_NOTE}: temperature alpha")
for k, a in enumerate(ALPHAS):
    steps, entropy = stack_runs(*alpha_runs(a), "entropy")
    plot_band(ax2, steps, entropy, f"alpha={a}", color=f"C{k}")
ax2.axhline(-1, color="grey", ls="--", lw=1, label="target of alpha=auto (−1)")
ax2.axhline(np.log(2), color="grey", ls=":", lw=1, label="uniform on [−1, 1] (log 2)")
ax2.set_title(f"{ENV_NOTE}: policy entropy estimate −E[log π] (nats)")
for ax in (ax1, ax2):
    ax.set_xlabel("environment step")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
plt.show()

# %%
steps, auto_alpha = stack_runs(*alpha_runs("auto"), "alpha")
first = np.isfinite(auto_alpha[0]).argmax()  # the first episode with updates
print(
    f"alpha=auto: {auto_alpha[:, first].mean():.3f} in the first episode with updates (step "
    f"{steps[first]}), minimum {np.nanmin(auto_alpha, axis=1).mean():.3f}, "
    f"{auto_alpha[:, -1].mean():.3f} at step {steps[-1]} (means over {len(auto_alpha)} seeds)"
)
final_entropy = {}
for a in ALPHAS:
    final_entropy[a] = stack_runs(*alpha_runs(a), "entropy")[1][:, -1]
    print(
        f"alpha={str(a):>4}: entropy in the last episode {final_entropy[a].mean():6.2f} nats "
        f"(seeds: {np.round(final_entropy[a], 2).tolist()})"
    )

# %%
entropy = {a: final_entropy[a].mean() for a in ALPHAS}
fixed = [0.0, 0.05, 0.2, 1.0]
gaussian_floor = 0.5 * math.log(2 * math.pi * math.e) - 5  # entropy of N(0, e^-10): log σ = -5
below_uniform = math.log(2) - entropy[1.0]  # KL(π ‖ uniform on [-1, 1]) = log 2 - H(π)
assert auto_alpha[:, -1].mean() < 0.5 * auto_alpha[:, first].mean()  # "falls from 1"
assert abs(entropy["auto"] - (-1.0)) < 0.5  # "approaches the target of -1 nat"
assert auto_alpha[:, -1].mean() < auto_alpha[:, -5].mean()  # "still falling at step 8000"
assert entropy[0.0] < gaussian_floor < -3.5  # "below the floor of the Gaussian alone"
assert max(entropy, key=entropy.get) == 1.0  # "the most random of the five"
assert below_uniform > 0.5  # "far from uniform"
assert all(entropy[a] <= entropy[b] for a, b in zip(fixed, fixed[1:]))  # "the larger alpha..."
display(
    Markdown(
        "The automatic temperature falls from 1 to about "
        f"{shown(auto_alpha[:, -1].mean(), 2)} by the end (mean over seeds), and the entropy of "
        "its policy approaches the target of −1 nat (last episode: "
        f"{shown(entropy['auto'], 2)}). α is still falling at step 8000: in a run this short "
        r"the temperature has not reached its equilibrium. With $\alpha = 0$ nothing holds the "
        f"entropy up: it ends at {shown(entropy[0.0], 2)} nats and the policy is nearly "
        r"deterministic. That is below the floor of the Gaussian alone ($\log\sigma \ge -5$ "
        r"gives $\tfrac12\log(2\pi e) - 5 \approx "
        f"{gaussian_floor:.1f}$): the mean has moved into tanh's saturation, where the "
        r"squashed density of a narrow Gaussian piles up against $\pm 1$ and "
        r"$-\log(1 - \tanh^2 u)$ makes $\log\pi$ very large — bang-bang torques, which is what "
        r"swinging a pendulum up needs. With $\alpha = 1$ the policy is the most random of the "
        f"five, at {shown(entropy[1.0], 2)} nats; yet that is {below_uniform:.2f} nats below "
        r"the uniform policy's $\log 2 = 0.69$, and since "
        r"$\mathrm{KL}(\pi\,\|\,\mathrm{uniform}) = \log 2 - \mathcal H(\pi)$ on $[-1, 1]$, it "
        f"is {below_uniform:.2f} nats from uniform: far from it, even at this large bonus. The "
        "fixed temperatures order the final entropies as their values do: the larger "
        r"$\alpha$, the more random the policy."
    )
)

# %% [markdown]
# ### 1.3 The target entropy
#
# The automatic temperature needs a target $\bar{\mathcal H}$; the usual $-\dim\mathcal A$ is
# $-1$ here. The sweep `pendulum_target_entropy` tries $0$ (more random) and $-3$ (more
# deterministic), everything else as the baseline.

# %%
TARGETS = [
    t for t in (0.0, -1.0, -3.0) if t == -1.0 or runs("pendulum_target_entropy", target_entropy=t)
]


def target_runs(t):
    # -1 = -dim(A) is the baseline: pendulum_alpha's automatic-alpha runs
    return setting_runs("pendulum_target_entropy", "target_entropy", t, baseline=-1.0)


# %%
def setting_panels(key, settings, runs_of, columns):
    # The evaluation return and two progress.csv columns over training, one line per setting of
    # `key` (its runs: runs_of(setting)), each the mean over seeds with its band. Returns the axes.
    rows = [r for v in settings for r in eval_rows(*runs_of(v), **{key: v})]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    plot_bands(rows, group=key, ax=ax[0])
    ax[0].set_title(f"{ENV_NOTE}: evaluation return")
    for k, v in enumerate(settings):
        for a, column in zip(ax[1:], columns, strict=True):
            plot_band(a, *stack_runs(*runs_of(v), column), f"{key}={v}", color=f"C{k}")
    for a in ax:
        a.set_xlabel("environment step")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    return ax


ax = setting_panels("target_entropy", TARGETS, target_runs, ("alpha", "entropy"))
for k, t in enumerate(TARGETS):
    ax[2].axhline(t, color=f"C{k}", ls=":", lw=1)
ax[1].set_yscale("log")
ax[1].set_title(f"{ENV_NOTE}: alpha (automatic)")
ax[2].set_title(f"{ENV_NOTE}: entropy estimate (dotted: targets)")
plt.show()

# %%
target_summary = {}
print("target   late return                  final alpha   final entropy")
for t in TARGETS:
    late = late_return(*target_runs(t))
    final_alpha = stack_runs(*target_runs(t), "alpha")[1][:, -1]
    final_ent = stack_runs(*target_runs(t), "entropy")[1][:, -1]
    target_summary[t] = (late, final_alpha, final_ent)
    print(f"{t:6.1f}  {mean_se(late)}   {final_alpha.mean():9.4f}   {final_ent.mean():9.2f}")
# Adam moves log(alpha) by at most about alpha_lr per update, so after U updates from alpha = 1
# the temperature cannot be much below exp(-alpha_lr * U).
sweep_dir, names = target_runs(min(TARGETS))
config = load_agent(sweep_dir / names[0])[1]
updates = int(read_csv(sweep_dir / names[0] / "progress.csv")["updates"][-1])
ALPHA_FLOOR = math.exp(-config.sac.alpha_lr * updates)
print(
    f"fastest possible fall: alpha_lr {config.sac.alpha_lr} x {updates} updates -> alpha >= "
    f"about {ALPHA_FLOOR:.3f}; target {min(TARGETS)} ends at "
    f"{target_summary[min(TARGETS)][1].mean():.3f}"
)

# %%
order = sorted(target_summary)  # targets in increasing order
late, final_alpha, final_ent = (
    {t: s[k].mean() for t, s in target_summary.items()} for k in range(3)
)
by_late = sorted(order, key=lambda t: -late[t])
late_se = max(std_error(target_summary[t][0]) for t in order)
assert all(np.diff([final_alpha[t] for t in order]) > 0)  # "the lower the target, the lower α"
assert not all(abs(final_ent[t] - t) < 0.5 for t in order)  # "not every run ... reached"
assert config.sac.alpha_lr == 3e-4 and final_alpha[min(order)] < 1.5 * ALPHA_FLOOR  # rate-limited
assert max(late.values()) - min(late.values()) < 2 * late_se  # "within about two s.e."
assert min(len(target_summary[t][0]) for t in order) == 3  # "with 3 seeds per target"
display(
    Markdown(
        "At the end of training: "
        + ", ".join(
            f"target {shown(t)}: α ≈ {shown(final_alpha[t], 2)}, entropy {shown(final_ent[t], 2)}"
            for t in TARGETS
        )
        + ". Not every run's entropy has reached its target within 8000 steps. The lower the "
        f"target, the lower the final α. Why has the target {shown(min(order))} not been reached? "
        r"Its $\log\alpha$ falls along an almost straight line (middle panel): Adam moves "
        r"$\log\alpha$ by about `alpha_lr` $= 3\cdot10^{-4}$ per update at most, so the "
        f"{updates} updates of a run can bring α from 1 down to about {ALPHA_FLOOR:.2f} and no "
        f"lower; this run ends at {shown(final_alpha[min(order)], 2)}. The temperature is "
        "**rate-limited**, not at an equilibrium: a short run with a low target needs a larger "
        "`alpha_lr` or a smaller `initial_alpha`. By the late return the targets rank "
        + ", ".join(f"{shown(t)} ({shown(late[t])})" for t in by_late)
        + ". The differences are within about two standard errors: with 3 seeds per target, "
        "this sweep cannot tell the targets apart on the return."
    )
)

# %% [markdown]
# ### 1.4 Exploration: how much of the state space does the policy visit?
#
# The folklore: the entropy bonus makes the agent explore. On Pendulum we can measure that
# directly. Its state is $(\theta, \dot\theta) \in [-\pi, \pi) \times [-8, 8]$; cut that into a
# $24 \times 24$ grid and count the fraction of cells the **stochastic** policy (the one that
# collects the data during training) visits in 4 episodes of 200 steps from fixed start states.
# We do it for every snapshot (every 1000 steps) of every run of the α sweep, with
# `minisac.analysis.policy_rollouts` (seeded: the action noise comes from its own torch
# generator). The reference line is the warm-up policy, uniform random actions, which collects
# the first 1000 transitions of every run.
#
# (On the maze of notebook 04 the question "does it explore?" becomes "does it ever reach the
# goal?": section 1.6.)

# %%
# NBVAL_IGNORE_OUTPUT
# Rollouts of the saved agents: the table's last digits may differ on another CPU. The claims
# below it are checked by asserts, and the numbers in the text are printed by `stable`.
GRID = 24
COVER_SEEDS = [500_000 + k for k in range(4)]  # start states: 4 seeded resets
SNAP_STEPS = snapshot_steps(SWEEPS / "pendulum_alpha" / baseline[0])


def visits(obs):
    # (GRID, GRID) visit counts of (theta, theta_dot) from Pendulum observations (..., 3)
    theta = np.arctan2(obs[..., 1], obs[..., 0]).ravel()
    counts, _, _ = np.histogram2d(
        theta, obs[..., 2].ravel(), bins=GRID, range=[[-np.pi, np.pi], [-8, 8]]
    )
    return counts


def uniform_random_obs(seeds, steps=200):
    import gymnasium as gym

    out = []
    for s in seeds:
        env = gym.make(ENV_ID)
        obs, _ = env.reset(seed=s)
        env.action_space.seed(s)
        trajectory = []
        for _ in range(steps):
            trajectory.append(obs)
            obs, *_ = env.step(env.action_space.sample())
        out.append(trajectory)
    return np.asarray(out)


RANDOM_COVERAGE = float((visits(uniform_random_obs(COVER_SEEDS)) > 0).mean())
coverage = {}  # alpha -> (n_seeds, n_snapshots) fraction of cells visited
early_visits = {}  # alpha -> visit counts of the first seed's snapshot at step 2000
for a in ALPHAS:
    per_run = []
    for name in runs("pendulum_alpha", alpha=a):
        row = []
        for step in SNAP_STEPS:
            agent, config = load_agent(SWEEPS / "pendulum_alpha" / name, step=step)
            roll = policy_rollouts(agent, ENV_ID, COVER_SEEDS, 200, torch_seed=step)
            counts = visits(roll["obs"])
            row.append((counts > 0).mean())
            if step == 2000 and a not in early_visits:
                early_visits[a] = counts
        per_run.append(row)
    coverage[a] = np.array(per_run)
print(f"fraction of the {GRID}x{GRID} (theta, theta_dot) grid visited in 4 episodes")
print(f"  uniform random actions (warm-up): {RANDOM_COVERAGE:.3f}")
print("  alpha   " + "  ".join(f"{s:>5}" for s in SNAP_STEPS) + "   mean")
for a in ALPHAS:
    print(
        f"  {str(a):>5}   "
        + "  ".join(f"{v:5.3f}" for v in coverage[a].mean(axis=0))
        + f"   {coverage[a].mean():.3f}"
    )

# %%
fig, ax = plt.subplots(figsize=(8, 4.2))
for k, a in enumerate(ALPHAS):
    plot_band(ax, SNAP_STEPS, coverage[a], f"alpha={a}", color=f"C{k}", marker="o", ms=3)
ax.axhline(RANDOM_COVERAGE, color="grey", ls=":", label="uniform random actions")
ax.set(
    xlabel="snapshot (environment step)",
    ylabel="fraction of cells visited",
    title=f"{ENV_NOTE}: state coverage of the stochastic policy, 4 episodes",
)
ax.grid(alpha=0.3)
ax.legend(fontsize=7)
plt.show()

fig, axes = plt.subplots(1, len(ALPHAS), figsize=(3.1 * len(ALPHAS), 3.2))
for ax, a in zip(np.atleast_1d(axes), ALPHAS, strict=True):
    ax.imshow(
        np.log1p(early_visits[a]).T,
        origin="lower",
        extent=[-np.pi, np.pi, -8, 8],
        aspect="auto",
        cmap="viridis",
    )
    ax.set_title(f"alpha={a}, step 2000", fontsize=9)
    ax.set_xlabel("θ (0 = upright)")
np.atleast_1d(axes)[0].set_ylabel("dθ/dt")
fig.suptitle(f"{ENV_NOTE}: where the stochastic policy goes (log visits, first seed)", fontsize=10)
fig.tight_layout()
plt.show()

# %%
# Coverage counts grid cells: it moves in steps of one cell of one seed's rollouts, 1/576/3 =
# 0.0006 in a mean over 3 seeds. Measured on the shipped snapshots, it did not move at all:
# the same 120 values on an Intel AVX-512 and an AMD AVX2 CPU and under the numeric profiles of
# tools/portability.py on the AMD one. So the spread is 0, and the claims keep a margin of 3 steps.
COVERAGE_SPREAD = 0.0
COVERAGE_STEP = 1 / (GRID * GRID * len(coverage[0.0]))
mean_cover = {a: coverage[a].mean() for a in ALPHAS}
early_cover = {a: coverage[a][:, SNAP_STEPS.index(2000)].mean() for a in ALPHAS}
margin = 3 * COVERAGE_STEP  # every comparison below holds by more than this
falls = [a for a in ALPHAS if coverage[a][:, -1].mean() < early_cover[a] - margin]
assert max(mean_cover.values()) < RANDOM_COVERAGE - margin  # "no learned policy covers as much"
lowest = min(ALPHAS, key=mean_cover.get)  # the text names it from the data
ranked = sorted(early_cover.values())
if COVER_SEEDS == [500_000 + k for k in range(4)]:
    # The recorded start states: the text below describes these rollouts, and these pin it (a
    # description, exact on the stored snapshots, not a test of every start state; alpha = 0 was
    # also the lowest for 3 other sets). The order it prints cannot swap neighbours on any CPU.
    assert lowest == 0.0 and all(mean_cover[a] > mean_cover[0.0] + margin for a in ALPHAS if a)
    assert min(np.diff(ranked)) > margin
seed_cover = {a: coverage[a].mean(axis=1) for a in ALPHAS}  # per seed, over the snapshots
zero_below = [
    a for a in ALPHAS if a != lowest and every_seed_below(seed_cover[lowest], seed_cover[a])
]


def cover(x):
    return stable(x, spread=COVERAGE_SPREAD, fmt=".2f")


display(
    Markdown(
        "Averaged over all snapshots, the coverage ranks the temperatures as "
        + ", ".join(
            f"`{a}` ({cover(mean_cover[a])})" for a in sorted(ALPHAS, key=lambda a: -mean_cover[a])
        )
        + "; at the early snapshot 2000 it is "
        + ", ".join(
            f"`{a}` {cover(early_cover[a])}" for a in sorted(ALPHAS, key=lambda a: -early_cover[a])
        )
        + f". Uniform random actions cover {cover(RANDOM_COVERAGE)}. With these start states, "
        "coverage at the last snapshot is below its step-2000 value for "
        f"{len(falls)} of the {len(ALPHAS)} temperatures; four start states per seed are too "
        "few to show a trend over training. A policy that has learned to swing up and balance "
        "spends most of its 200 steps near the top, which by itself visits fewer cells. Coverage "
        "therefore measures exploration and (lack of) competence at once; a fair comparison is "
        "at the same snapshot, early. No learned policy covers as much as the uniform random "
        "warm-up: the 1000 random steps every run starts with are already the most exploratory "
        f"data it gets. In these rollouts `{lowest}` has the lowest mean coverage; every one of "
        "its seeds covers less than every seed of "
        + (", ".join(f"`{a}`" for a in zero_below) if zero_below else "no other temperature")
        + " (with three seeds against three, the 5 % level: 1/20 by chance, before any "
        f"correction for the {len(ALPHAS) - 1} temperatures compared; read the list as a "
        "description of these rollouts, four start states per seed), "
        + (
            "so against those the data show the folklore's direction: without an entropy bonus "
            "the stochastic policy collapses and explores less. "
            if zero_below and lowest == 0.0
            else "so the data cannot confirm the folklore's direction here. "
        )
        + "Lower coverage did not cost return here (section 1.1): Pendulum has nothing hidden "
        "to find."
    )
)

# %% [markdown]
# ### 1.5 Robustness: a heavier pendulum, a noisy motor
#
# Maximum-entropy policies are said to be more robust: having been trained to do well while
# acting randomly, they should tolerate perturbations. We take every run's **final** agent
# (snapshot 8000) and evaluate its deterministic policy, 5 episodes each, from the same start
# states as its own evaluations, under
#
# * **gravity** $g = 10$ (the training value), $12$ and $14$: `gym.make("Pendulum-v1", g=...)`,
#   through `policy_rollouts(..., env_kwargs={"g": g})` (`minisac.train.run_episodes` and
#   `evaluate` accept the same `env_kwargs`);
# * **action noise**: Gaussian noise of standard deviation 0.3 and 0.6 (in $[-1, 1]$ units, i.e.
#   0.6 and 1.2 N m) added to every action before it is clipped.
#
# At $g = 10$ without noise this reproduces the last row of each run's `eval.csv`, up to
# the last digits, which differ between CPUs (the cell checks it within a measured tolerance).

# %%
# NBVAL_IGNORE_OUTPUT
# Rollouts of the saved agents: the table's last digits differ between CPUs (the 0.05 / g=12
# entry printed -414.5 on an Intel AVX-512 CPU, -414.3 on an AMD AVX2 one and -414.8 there under
# MKL_CBWR=COMPATIBLE). The claims are checked below it, and the numbers in the text are
# printed by `stable`.
# ROBUST_SPREAD: the spread of one of these means (3 seeds x 5 episodes), measured on the shipped
# snapshots: 0.21 between an Intel AVX-512 and an AMD AVX2 CPU, at most 0.47 under the numeric
# profiles of tools/portability.py on the AMD one (one episode of 15 moved by up to 7); every
# other mean moved by less than 0.001. Against eval.csv at g = 10 the means moved by at most
# 6e-4: RUN_TOLERANCE allows ten times that.
ROBUST_SPREAD = 0.5
ROBUST_TORCH_SEED = 1  # the action noise's draws (the text below describes this seed)
RUN_TOLERANCE = 0.01
CONDITIONS = {
    "g=10": ({"g": 10.0}, 0.0),
    "g=12": ({"g": 12.0}, 0.0),
    "g=14": ({"g": 14.0}, 0.0),
    "noise 0.3": ({}, 0.3),
    "noise 0.6": ({}, 0.6),
}
robust = {}  # alpha -> {condition: (n_seeds,) mean return}
for a in ALPHAS:
    robust[a] = {c: [] for c in CONDITIONS}
    for name in runs("pendulum_alpha", alpha=a):
        agent, config = load_agent(SWEEPS / "pendulum_alpha" / name, step=SNAP_STEPS[-1])
        eval_seeds = [config.seed + 100_000 + k for k in range(config.eval_episodes)]
        for c, (kwargs, noise) in CONDITIONS.items():
            roll = policy_rollouts(
                agent,
                ENV_ID,
                eval_seeds,
                200,
                deterministic=True,
                action_noise=noise,
                env_kwargs=kwargs,
                torch_seed=ROBUST_TORCH_SEED,
            )
            robust[a][c].append(roll["rewards"].sum(axis=1).mean())
        last = read_csv(SWEEPS / "pendulum_alpha" / name / "eval.csv")["mean_return"][-1]
        # g = 10 without noise is the run's own last evaluation, up to the spread between CPUs
        assert abs(robust[a]["g=10"][-1] - last) <= RUN_TOLERANCE
    robust[a] = {c: np.array(v) for c, v in robust[a].items()}
print("final agents, deterministic policy, mean return of 5 episodes (mean over seeds)")
print("alpha  " + "".join(f"{c:>11}" for c in CONDITIONS) + "   worst drop from g=10")
for a in ALPHAS:
    values = [robust[a][c].mean() for c in CONDITIONS]
    print(
        f"{str(a):>5}  "
        + "".join(f"{v:11.1f}" for v in values)
        + f"   {min(values[1:]) - values[0]:9.1f}"
    )

# %%
fig, ax = plt.subplots(figsize=(9, 4))
width = 0.8 / len(ALPHAS)
for k, a in enumerate(ALPHAS):
    bands = [seed_band(robust[a][c]) for c in CONDITIONS]  # (mean, low, high) per condition
    ax.bar(
        np.arange(len(CONDITIONS)) + k * width,
        [mean for mean, _, _ in bands],
        width,
        yerr=[[mean - low for mean, low, _ in bands], [high - mean for mean, _, high in bands]],
        capsize=2,
        label=f"alpha={a} (n={len(robust[a]['g=10'])})",
        color=f"C{k}",
    )
ax.set_xticks(np.arange(len(CONDITIONS)) + 0.4 - width / 2, list(CONDITIONS))
ax.set_ylabel("return (mean over seeds; bars: ±1 s.e. or min–max)")
ax.set_title(f"{ENV_NOTE}: final deterministic policies under changed gravity and action noise")
ax.grid(alpha=0.3, axis="y")
ax.legend(fontsize=7)
plt.show()

# %%
perturbed = list(CONDITIONS)[1:]
mean_return = {a: {c: robust[a][c].mean() for c in CONDITIONS} for a in ALPHAS}
drop = {a: min(mean_return[a][c] for c in perturbed) - mean_return[a]["g=10"] for a in ALPHAS}
by_drop = sorted(ALPHAS, key=lambda a: -drop[a])
wins = [c for c in perturbed if mean_return["auto"][c] > mean_return[0.0][c]]
margin = 2 * ROBUST_SPREAD  # g = 10 hardly moves (< 0.001), so a drop moves as a mean does
mixed = 0 < len(wins) < len(perturbed)  # some perturbations each way
if ROBUST_TORCH_SEED == 1:
    # The runs' own evaluation seeds and torch_seed=1: the text describes these rollouts, and
    # this pins it (exact on the stored agents; 3 other sets of seeds gave 3, 2 and 2 wins of 4).
    # Neither the order nor a head-to-head comparison can change on another CPU.
    assert min(np.diff(sorted(drop.values()))) > margin  # the order cannot swap neighbours
    assert all(abs(mean_return["auto"][c] - mean_return[0.0][c]) > margin for c in perturbed)
    assert mixed
seed_drop = {
    a: np.min([robust[a][c] for c in perturbed], axis=0) - robust[a]["g=10"] for a in ALPHAS
}  # per seed: its largest drop
drop_pairs = [
    (a, b) for a in ALPHAS for b in ALPHAS if every_seed_below(seed_drop[a], seed_drop[b])
]


def lost(x):
    return stable(x, spread=ROBUST_SPREAD, fmt=significant(2)).replace("-", "−")


display(
    Markdown(
        "Ordered by how little they lose on average under their hardest perturbation (the "
        "largest drop from "
        "$g = 10$, to two significant figures), the temperatures come out as "
        + ", ".join(f"`{a}` ({lost(drop[a])})" for a in by_drop)
        + ". Head to head, the automatic temperature's policies beat those trained without an "
        f"entropy bonus under {len(wins)} of the {len(perturbed)} perturbations "
        f"({', '.join(wins) or 'none'}). "
        + (
            "The evidence is mixed: some perturbations favour the entropy bonus, others do not. "
            if mixed
            else "These rollouts point one way, but with three seeds that is no ranking either. "
        )
        + "And the order of the means is not a ranking: "
        + (
            "for no two temperatures does every seed of one lose more than every seed of the "
            "other (the 5 % pattern for three seeds against three), so "
            if not drop_pairs
            else "only for "
            + ", ".join(f"`{a}` against `{b}`" for a, b in drop_pairs)
            + " does every seed of the first lose more than every seed of the second (the 5 % "
            "pattern for three seeds against three, before any correction for the "
            f"{len(ALPHAS) * (len(ALPHAS) - 1) // 2} pairs compared), and otherwise "
        )
        + "**these runs cannot tell whether the entropy bonus makes the policies more robust**. "
        "With three seeds and five episodes per condition, read all of this as a description "
        "of these runs."
    )
)

# %% [markdown]
# ### 1.6 Where exploration decides: the sparse PointMaze
#
# Pendulum could not show what the entropy bonus is for: its reward scores every action, and
# random warm-up already visits much of its state space (section 1.4). The maze of notebook 04
# is the opposite. `PointMaze_UMaze-v3` (Gymnasium-Robotics) pays reward 1 for a step that ends
# within 0.45 of the goal and 0 otherwise; the ball and the goal start in random cells of the
# U-shaped maze, and an evaluation episode is a success if the ball reaches the goal within its
# 300 steps. Without HER (notebook 04's relabelling) the agent learns about the goal only from
# the episodes in which it happened to get there, so whether it keeps exploring decides whether
# it learns at all.
#
# The sweep `pointmaze_alpha` trains SAC without HER with $\alpha = 0$ against the automatic
# temperature: 5 seeds each, 20 000 steps (the first 1000 random), 128 × 128 networks, 20
# deterministic evaluation episodes every 2500 steps. A run's score is its mean success rate
# over the evaluations at steps 15 000, 17 500 and 20 000.

# %%
PM = SWEEPS / "pointmaze_alpha"
pm_spec = print_spec(PM)
PM_ALPHAS = pm_spec["grid"]["alpha"]  # ["auto", 0.0]
pm_runs = {a: select_runs(finished_runs(PM), alpha=a) for a in PM_ALPHAS}
print("finished runs per temperature:", {a: len(names) for a, names in pm_runs.items()})
assert (pm_spec["env"], pm_spec["steps"], len(pm_spec["seeds"])) == ("PointMaze_UMaze-v3", 20000, 5)
assert all(len(names) == 5 for names in pm_runs.values())  # "5 seeds per setting"

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.3))
plot_bands([r for a in PM_ALPHAS for r in eval_rows(PM, pm_runs[a])], y="success_rate", ax=ax1)
ax1.set(
    xlabel="environment step",
    ylabel="success rate (20 deterministic episodes)",
    title="PointMaze_UMaze-v3, sparse reward, no HER: success",
)
for a in PM_ALPHAS:
    steps, entropy = stack_runs(PM, pm_runs[a], "entropy")
    plot_band(ax2, steps, entropy, f"alpha={a}")
ax2.set(
    xlabel="environment step",
    ylabel="entropy estimate −log π on the batch (nats)",
    title="PointMaze_UMaze-v3: the policy's entropy during training",
)
ax2.grid(alpha=0.3)
ax2.legend(fontsize=8)
plt.show()

# %%
PM_LAST = (15000, 17500, 20000)  # per seed: the mean success rate of its last three evaluations
pm_score = {a: mean_of_evals(PM, pm_runs[a], "success_rate", PM_LAST) for a in PM_ALPHAS}
pm_ci = {a: bootstrap_interval(pm_score[a]) for a in PM_ALPHAS}
pm_diff = {b: difference_interval(pm_score["auto"], pm_score[b]) for b in PM_ALPHAS[1:]}
print("success rate at steps 15000-20000: per seed, then mean [95 % bootstrap interval]")
for a in PM_ALPHAS:
    print(f"  alpha = {a!s:>4}: {np.round(pm_score[a], 3).tolist()}  {with_interval(pm_ci[a])}")
for b, d in pm_diff.items():
    verdict = "separated" if separates(d) else "not separated"
    print(f"  auto - ({b}): {with_interval(d)}  {verdict}")

# %%
auto_ci, zero_ci, diff = pm_ci["auto"], pm_ci[0.0], pm_diff[0.0]
pm_entropy = {a: stack_runs(PM, pm_runs[a], "entropy")[1] for a in PM_ALPHAS}  # per episode
final_pm_entropy = {a: np.nanmean(v[:, -10:], axis=1) for a, v in pm_entropy.items()}  # per seed
assert final_pm_entropy[0.0].max() < final_pm_entropy["auto"].min()  # "every alpha = 0 seed ..."
assert abs(final_pm_entropy["auto"].mean() - (-2.0)) < 0.5  # "near its target, -2"
assert separates(diff) and diff[0] > 0 and zero_ci[0] > 0  # "separate, for auto"; "not zero"
display(
    Markdown(
        "Mean success rate at steps 15 000–20 000 (95 % bootstrap interval over 5 seeds): "
        f"automatic temperature {with_interval(auto_ci)}, α = 0 {with_interval(zero_ci)}. The "
        f"difference (automatic minus α = 0) is {with_interval(diff)}, an interval that excludes "
        "0: on this maze, at this budget, **five seeds separate the two, in favour of the entropy "
        "bonus**. The entropy panel is consistent with the usual explanation, that the bonus "
        "keeps the data-collecting policy exploring: the automatic temperature holds the "
        "policy's entropy near its target, $-\\dim\\mathcal A = -2$ nats (last 10 training "
        f"episodes: {shown(final_pm_entropy['auto'].mean(), 2)}), while with α = 0 nothing holds "
        "it up, and over the same episodes every α = 0 seed's estimate is below every automatic "
        f"seed's (mean {shown(final_pm_entropy[0.0].mean(), 2)} nats, a nearly deterministic "
        "policy). This notebook does not measure how much of the maze either policy visits "
        "(section 1.4 does that on Pendulum), and α = 0 changes more than exploration: it also "
        "removes the entropy terms from the critic's target and the actor's loss. So the "
        "separation is measured; the mechanism is the likely one, not a measured one."
    )
)

# %% [markdown]
# ### 1.7 The target entropy on the maze
#
# Section 1.3 asked what the target entropy $\bar{\mathcal H}$ does on Pendulum, where three
# seeds could not tell. Here the question is asked where exploration decides. The sweep
# `pointmaze_target_entropy` trains section 1.6's maze agent (automatic temperature, no HER,
# 5 seeds, 20 000 steps) with $\bar{\mathcal H} = 0$ (a more random policy) and
# $\bar{\mathcal H} = -4$ (a more deterministic one). The default
# $-\dim\mathcal A = -2$ is section 1.6's automatic runs, with the same settings. The score is
# section 1.6's.

# %%
PE = SWEEPS / "pointmaze_target_entropy"
pe_spec = print_spec(PE)
assert pe_spec["base"] == pm_spec["base"] and pe_spec["grid"] == {"target_entropy": [0.0, -4.0]}
MAZE_TARGETS = {  # target entropy -> (sweep folder, run names); -2 = -dim(A), section 1.6's runs
    0.0: (PE, select_runs(finished_runs(PE), target_entropy=0.0)),
    -2.0: (PM, pm_runs["auto"]),
    -4.0: (PE, select_runs(finished_runs(PE), target_entropy=-4.0)),
}
assert all(len(names) == 5 for _, names in MAZE_TARGETS.values())  # "5 seeds"
me_score = {t: mean_of_evals(d, n, "success_rate", PM_LAST) for t, (d, n) in MAZE_TARGETS.items()}
me_ci = {t: bootstrap_interval(v) for t, v in me_score.items()}
me_diff = {t: difference_interval(me_score[t], me_score[-2.0]) for t in (0.0, -4.0)}
me_entropy = {  # per seed: the entropy estimate over the last 10 training episodes
    t: np.nanmean(stack_runs(d, n, "entropy")[1][:, -10:], axis=1)
    for t, (d, n) in MAZE_TARGETS.items()
}
me_alpha = {t: stack_runs(d, n, "alpha")[1][:, -1] for t, (d, n) in MAZE_TARGETS.items()}
fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
for k, (t, (d, names)) in enumerate(MAZE_TARGETS.items()):
    label = f"target {t:g}"
    plot_band(ax[0], *stack_runs(d, names, "success_rate", file="eval.csv"), label, color=f"C{k}")
    plot_band(ax[1], *stack_runs(d, names, "alpha"), label, color=f"C{k}")
    plot_band(ax[2], *stack_runs(d, names, "entropy"), label, color=f"C{k}")
    ax[2].axhline(t, color=f"C{k}", ls=":", lw=1)
ax[0].set(ylabel="success rate (20 deterministic episodes)", title="PointMaze, no HER: success")
ax[1].set(yscale="log", ylabel="α", title="PointMaze: α (automatic)")
ax[2].set(ylabel="entropy estimate (nats)", title="PointMaze: entropy (dotted: targets)")
for a in ax:
    a.set_xlabel("environment step")
    a.grid(alpha=0.3)
    a.legend(fontsize=7)
plt.show()
print("target   success at 15k-20k: per seed, mean [95 % interval]     final α    last entropy")
for t in MAZE_TARGETS:
    print(f"{t:6.1f}   {np.round(me_score[t], 3).tolist()}  {with_interval(me_ci[t])}   "
          f"{shown(me_alpha[t].mean(), 2):>7}   {shown(me_entropy[t].mean(), 2):>6}")  # fmt: skip
for t, d in me_diff.items():
    print(f"  target {t:g} minus target -2: {with_interval(d)}")

# %%
te_order = sorted(MAZE_TARGETS)  # -4, -2, 0
assert not any(separates(d) for d in me_diff.values())  # "inconclusive", both
assert not separates(difference_interval(me_score[0.0], me_score[-4.0]))  # and 0 against -4
for low, high in zip(te_order, te_order[1:]):  # "every seed in order", entropy and alpha
    assert me_entropy[low].max() < me_entropy[high].min()
    assert me_alpha[low].max() < me_alpha[high].min()
assert np.abs(me_entropy[0.0]).max() < 0.1 and me_entropy[-4.0].max() > -3.5  # reached / not
display(
    Markdown(
        "**The target sets the entropy; five seeds cannot see it in the success rate.** At the "
        "end of training every seed is in the order of its target, both in its entropy "
        "estimate (last 10 training episodes: target 0 "
        f"{shown(me_entropy[0.0].mean(), 2)}, target −2 {shown(me_entropy[-2.0].mean(), 2)}, "
        f"target −4 {shown(me_entropy[-4.0].mean(), 2)} nats, the last one short of its target "
        "after 20 000 steps) and in its α (the lower the target, the lower α, every seed). "
        "The success rates at 15 000–20 000 steps: "
        + ", ".join(f"target {shown(t)} {with_interval(me_ci[t])}" for t in MAZE_TARGETS)
        + ". Target 0 minus the default: "
        f"{with_interval(me_diff[0.0])}; target −4 minus the default: "
        f"{with_interval(me_diff[-4.0])}. Both intervals include 0, and so does 0 against −4: "
        "**inconclusive**. Section 1.6 separated α = 0 from the automatic temperature on the "
        "same maze; within targets from 0 to −4, these runs cannot tell whether the exact level "
        "matters at this budget. That is not evidence that it does not: with five seeds, a "
        "difference smaller than these intervals' half-widths could easily go unseen."
    )
)

# %% [markdown]
# ## 2. Target networks
#
# The critic is trained towards $y = r + \gamma\,[\min_i \bar Q_i(s', a') - \alpha\log\pi(a'\mid
# s')]$, where $\bar Q$ is a Polyak average of the critic, $\bar\theta \leftarrow (1-\tau)\bar\theta
# + \tau\theta$ after every update. $\tau = 1$ means no target network: the critic chases its own
# latest output. $\tau = 0.005$ is SAC's default (the target's memory is about $1/\tau = 200$
# updates); $\tau = 0.0005$ makes it ten times slower (2000 updates, a quarter of this run).
# Notebook 03 showed on the tabular oracle why a slow target steadies the regression and what it
# costs in speed; here is the same trade on Pendulum.

# %%
TAUS = [t for t in (1.0, 0.005, 0.0005) if t == 0.005 or runs("pendulum_tau", tau=t)]


def tau_runs(t):
    # 0.005 is the baseline: pendulum_alpha's automatic-alpha runs
    return setting_runs("pendulum_tau", "tau", t, baseline=0.005)


# %%
ax = setting_panels("tau", TAUS, tau_runs, ("q_mean", "q_loss"))
ax[1].set_title(f"{ENV_NOTE}: mean Q(s, a) on the batches")
ax[2].set_yscale("log")
ax[2].set_title(f"{ENV_NOTE}: critic loss")
plt.show()

# %%
SOLVED = -400  # an evaluation above this swings up and holds (a random policy scores ~ -1200)
tau_summary = {}
print("tau      late return                first step above -400, per seed   worst late eval")
for t in TAUS:
    steps, values = stack_runs(*tau_runs(t), "mean_return", file="eval.csv")
    reached = [int(steps[row > SOLVED][0]) if (row > SOLVED).any() else None for row in values]
    worst_late = values[:, np.isin(steps, LATE)].min()
    q_loss = stack_runs(*tau_runs(t), "q_loss")[1][:, -5:].mean(axis=1)  # last 5 episodes
    q_mean = stack_runs(*tau_runs(t), "q_mean")[1][:, -1]  # last episode, per seed
    tau_summary[t] = {
        "late": late_return(*tau_runs(t)),
        "reached": reached,
        "worst_late": worst_late,
        "q_loss": q_loss,
        "q_mean": q_mean,
    }
    print(f"{t:<7} {mean_se(tau_summary[t]['late'])}   {str(reached):<32}  {worst_late:8.1f}")
print("tau      critic loss (last 5 episodes)   mean Q on the batches (last episode)")
for t, s in tau_summary.items():
    print(f"{t:<7} {s['q_loss'].mean():14.3g}   {s['q_mean'].mean():20.1f}")

# %%
late, worst, q_mean = (
    {t: np.mean(s[key]) for t, s in tau_summary.items()} for key in ("late", "worst_late", "q_mean")
)
speed = {t: np.mean([x or 9000 for x in s["reached"]]) for t, s in tau_summary.items()}
loss_ratio = tau_summary[1.0]["q_loss"].mean() / tau_summary[0.005]["q_loss"].mean()
by_tau = {t: s["late"] for t, s in tau_summary.items()}  # late return per seed
# "slowest" and "worse in every seed": the 1/20 pattern of three seeds against three
assert every_seed_below(by_tau[0.0005], by_tau[1.0])
assert every_seed_below(by_tau[0.0005], by_tau[0.005])
assert speed[0.0005] > speed[0.005]
assert tau_summary[0.0005]["reached"] == [None] * 3  # "none of its seeds gets above -400"
assert tau_summary[1.0]["reached"] == [None] * 3  # "no seed gets above -400"
assert every_seed_below(by_tau[1.0], by_tau[0.005])  # "worse than SAC's default, every seed"
assert loss_ratio > 2  # "its loss stays ... times the default's"
assert q_mean[1.0] < q_mean[0.005] < q_mean[0.0005] < 0  # "the faster the target, the sooner"
display(
    Markdown(
        "Late return: "
        + ", ".join(f"τ = {t}: {shown(late[t])}" for t in TAUS)
        + ". Worst single evaluation at steps 6000–8000 (over all seeds): "
        + ", ".join(f"τ = {t}: {shown(worst[t])}" for t in TAUS)
        + ". Mean first step above −400 (a seed that never got there counts as 9000): "
        + ", ".join(f"τ = {t}: {shown(speed[t])}" for t in TAUS)
        + r". The slow target ($\tau = 0.0005$) learns slowest by the late return: every one of "
        r"its seeds ends below every seed of $\tau = 1$ and of the default (the 1/20 pattern of "
        "three seeds against three, section 1.1), as expected: the values it bootstraps from lag "
        "thousands of updates behind. None of its seeds gets above −400 "
        f"within 8000 steps: its mean Q ends at {shown(q_mean[0.0005])}, barely away from the "
        "initial 0, and its critic loss is tiny because it is fitting an almost constant target "
        "— a low critic loss is not a sign of a good critic. Without a target network "
        r"($\tau = 1$) the late return is worse than with SAC's default in every seed (the same "
        "1/20 pattern), and the run is "
        f"unstable: the critic chases its own output, its loss stays about {shown(loss_ratio, 2)} "
        "times the default's to the end, and no seed gets above −400. The mean Q on the batches "
        f"ends at {shown(q_mean[1.0])} without a target network, {shown(q_mean[0.005])} with "
        f"τ = 0.005 and {shown(q_mean[0.0005])} with τ = 0.0005: the faster the target, the "
        "sooner the critic's values move from their start at 0 towards the very negative soft "
        "values of this task (section 3 measures how far the default's critic lags behind "
        "them): a fast target buys speed with instability, a slow one stability with lag."
    )
)

# %% [markdown]
# ### 2.1 The target network on Hopper
#
# `Hopper-v5` (Gymnasium, MuJoCo) has three torques and an 11-number state, and an episode ends
# when the hopper falls (`terminated`), at the latest after 1000 steps; the reward is 1 per step
# alive plus the forward speed, minus a small control cost. The sweep `hopper_tau` trains with
# $\tau = 1$ (no target network), everything else as the baseline runs of `hopper_critics` (two
# critics, $\tau = 0.005$): 5 seeds each, 20 000 steps of which the first 5000 random, 128 × 128
# networks, 5 deterministic evaluation episodes every 2500 steps. A run's score is its mean
# evaluation return at steps 15 000, 17 500 and 20 000. The single-critic runs of section 3.1
# are in the same figure.

# %%
HC, HT = SWEEPS / "hopper_critics", SWEEPS / "hopper_tau"
hc_spec, ht_spec = print_spec(HC), print_spec(HT)
assert {k: v for k, v in hc_spec["base"].items()} == ht_spec["base"]  # the same settings otherwise
HOPPER = {  # label -> (sweep folder, run names); twin critics with tau = 0.005 is the baseline
    "twin, τ = 0.005": (HC, select_runs(finished_runs(HC), n_critics=2)),
    "single, τ = 0.005": (HC, select_runs(finished_runs(HC), n_critics=1)),
    "twin, τ = 1": (HT, select_runs(finished_runs(HT), tau=1.0)),
}
print("finished runs:", {k: len(names) for k, (_, names) in HOPPER.items()})
assert all(len(names) == 5 for _, names in HOPPER.values())  # "5 seeds per setting"

# %%
HOP_LAST = (15000, 17500, 20000)  # per seed: the mean return of its last three evaluations
hop_score = {
    k: mean_of_evals(d, names, "mean_return", HOP_LAST) for k, (d, names) in HOPPER.items()
}
hop_ci = {k: bootstrap_interval(v) for k, v in hop_score.items()}
base = hop_score["twin, τ = 0.005"]
hop_diff = {k: difference_interval(base, v) for k, v in hop_score.items() if k != "twin, τ = 0.005"}
fig, ax = plt.subplots(figsize=(8, 4.5))
for k, (d, names) in HOPPER.items():
    steps, values = stack_runs(d, names, "mean_return", file="eval.csv")
    plot_band(ax, steps, values, k)
ax.set(
    xlabel="environment step",
    ylabel="evaluation return (5 deterministic episodes)",
    title="Hopper-v5: clipped double-Q and the target network",
)
ax.grid(alpha=0.3)
ax.legend(fontsize=8)
plt.show()
print("return at steps 15000-20000: per seed, then mean [95 % bootstrap interval]")
for k, v in hop_score.items():
    print(f"  {k:<18} {np.round(v).astype(int).tolist()}  {with_interval(hop_ci[k], 3)}")
for k, d in hop_diff.items():
    verdict = "separated" if separates(d) else "not separated"
    print(f"  baseline - ({k}): {with_interval(d, 3)}  {verdict}")


# %%
def verdict(diff, what, larger, smaller):
    # one sentence on a difference interval: separated (which is larger) or inconclusive
    if separates(diff):
        first, second = (larger, smaller) if diff[0] > 0 else (smaller, larger)
        return (
            f"{what}: {with_interval(diff, 3)}, an interval that excludes 0, so five seeds "
            f"separate them: {first} is higher than {second}."
        )
    return (
        f"{what}: {with_interval(diff, 3)}, an interval that includes 0, so five seeds do "
        "**not** separate them: inconclusive."
    )


tau_diff = hop_diff["twin, τ = 1"]
mid = {k: mean_of_evals(d, names, "mean_return", (10000,)) for k, (d, names) in HOPPER.items()}
first = {k: mean_of_evals(d, names, "mean_return", (2500,)) for k, (d, names) in HOPPER.items()}
assert not separates(tau_diff)  # "inconclusive" (the sentences after it depend on it)
assert hop_score["twin, τ = 1"].max() > hop_score["twin, τ = 0.005"].max()  # "one seed above"
assert np.array_equal(first["twin, τ = 1"], first["twin, τ = 0.005"])  # the shared warm-up
assert mid["twin, τ = 1"].mean() < first["twin, τ = 1"].mean()  # "no better than at 2500"
assert mid["twin, τ = 1"].max() < mid["twin, τ = 0.005"].min()  # "every tau = 1 seed below"
assert (mid["twin, τ = 0.005"] > first["twin, τ = 0.005"]).all()  # "every baseline seed improved"
assert hop_score["twin, τ = 1"].mean() > 5 * mid["twin, τ = 1"].mean()  # "improved later"
display(
    Markdown(
        "Mean return at steps 15 000–20 000 (95 % bootstrap interval over 5 seeds): "
        + ", ".join(f"{k} {with_interval(hop_ci[k], 3)}" for k in HOPPER)
        + ". "
        + verdict(tau_diff, "The baseline minus τ = 1", "the baseline", "τ = 1")
        + " By this score five seeds cannot tell a missing target network from SAC's default "
        "this early: one τ = 1 seed ended above every baseline seed. The curves show what the "
        "score averages away, the path. Every seed shares its first evaluation (step 2500, "
        "mean " + shown(first["twin, τ = 1"].mean(), 2) + ") with its baseline run: the "
        "warm-up is the same. By step 10 000 every baseline seed had improved on it (mean "
        f"{shown(mid['twin, τ = 0.005'].mean(), 3)}), while the τ = 1 runs scored no better "
        f"than at the start (mean {shown(mid['twin, τ = 1'].mean(), 2)}), every one of them "
        "below every baseline seed; they improved later (the score above). That "
        "comparison was chosen after looking at the curves, so read it as a description of "
        "these runs, not as a test. Section 3.1 shows what their critic looked like. What would "
        "decide the return question: more seeds and longer runs, with the score fixed in "
        "advance."
    )
)

# %% [markdown]
# ### 2.2 The target network on the maze
#
# The sweep `pointmaze_tau` trains section 1.6's maze agent (automatic temperature, no HER,
# 128 × 128 networks, 5 seeds, 20 000 steps) with $\tau = 1$ and with SAC's default
# $\tau = 0.005$, with the same code on the same machine. The score is section 1.6's: a run's
# mean success rate over the evaluations at steps 15 000, 17 500 and 20 000. Then
# `python -m minisac critic-bias` measured every run's critic at its snapshots of 10 000 and
# 20 000 steps against Monte-Carlo soft returns, as section 3.1 does on Hopper: 8 seeded
# rollouts of the stochastic policy, the first 1000 steps of each as test points, and 500 more
# steps summed after each. The maze never terminates, so the sum stops at 500 steps, and
# $\gamma^{500} = 0.007$ of the return's scale is left out.

# %%
PT = SWEEPS / "pointmaze_tau"
pt_spec = print_spec(PT)
print("critic_bias.COMMAND.txt:", (PT / "critic_bias.COMMAND.txt").read_text().strip())
assert pt_spec["base"] == pm_spec["base"] and pt_spec["grid"] == {"tau": [1.0, 0.005]}
MAZE_TAU = {f"τ = {t:g}": select_runs(finished_runs(PT), tau=t) for t in (0.005, 1.0)}
assert all(len(names) == 5 for names in MAZE_TAU.values())  # "5 seeds"
mt_score = {k: mean_of_evals(PT, n, "success_rate", PM_LAST) for k, n in MAZE_TAU.items()}
mt_ci = {k: bootstrap_interval(v) for k, v in mt_score.items()}
mt_diff = difference_interval(mt_score["τ = 0.005"], mt_score["τ = 1"])
MAZE_BIAS_STEPS = (10000, 20000)
mt_tables = {
    k: [read_csv(PT / n / "critic_bias.csv") for n in names] for k, names in MAZE_TAU.items()
}
assert all(tuple(t["step"].astype(int)) == MAZE_BIAS_STEPS for ts in mt_tables.values() for t in ts)
mt_bias = {k: np.stack([t["bias_min"] for t in ts]) for k, ts in mt_tables.items()}  # (5, 2) each
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.3))
for k, names in MAZE_TAU.items():
    steps, values = stack_runs(PT, names, "success_rate", file="eval.csv")
    plot_band(ax1, steps, values, k)
    plot_band(ax2, np.array(MAZE_BIAS_STEPS), mt_bias[k], k)
ax1.set(xlabel="environment step", ylabel="success rate (20 deterministic episodes)",
        title="PointMaze_UMaze-v3, no HER: the target network")  # fmt: skip
ax2.axhline(0, color="gray", lw=0.8)
ax2.set(xlabel="snapshot (environment step)", ylabel="mean of Q(s,a) − G per seed",
        title="The critic against Monte-Carlo soft returns")  # fmt: skip
for ax in (ax1, ax2):
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
plt.show()
print("success rate at steps 15000-20000: per seed, then mean [95 % bootstrap interval]")
for k, v in mt_score.items():
    print(f"  {k:<10} {np.round(v, 3).tolist()}  {with_interval(mt_ci[k])}")
print(f"  (τ = 0.005) - (τ = 1): {with_interval(mt_diff)}")
print("mean of Q(s,a) - G per seed at steps 10000 and 20000")
for k, v in mt_bias.items():
    print(f"  {k:<10} " + "  ".join(str(np.round(v[:, j], 1).tolist()) for j in range(2)))

# %%
# The baseline's runs are bit-identical to section 1.6's automatic runs (every progress.csv
# column but time), which were trained 3 days earlier at another commit on an AVX2 CPU; this
# sweep ran on an AVX-512 one. tests/test_nb06_claims.py checks every row of the five pairs.
same_as_1_6 = np.array_equal(mt_score["τ = 0.005"], pm_score["auto"])
tau1_below = every_seed_below(mt_score["τ = 1"], mt_score["τ = 0.005"])
far_at_10k = np.abs(mt_bias["τ = 1"][:, 0]) > np.abs(mt_bias["τ = 0.005"][:, 0]).max()
assert same_as_1_6 and separates(mt_diff) and mt_diff[0] > 0 and tau1_below  # shipped runs
assert far_at_10k.sum() == 4 and (mt_bias["τ = 1"][far_at_10k, 0] > 0).sum() == 2
assert not separates(difference_interval(mt_bias["τ = 1"][:, 1], mt_bias["τ = 0.005"][:, 1]))
display(
    Markdown(
        "Mean success rate at steps 15 000–20 000 (95 % bootstrap interval over 5 seeds): "
        f"τ = 0.005 {with_interval(mt_ci['τ = 0.005'])}, τ = 1 {with_interval(mt_ci['τ = 1'])}. "
        + verdict(mt_diff, "τ = 0.005 minus τ = 1", "τ = 0.005", "τ = 1")
        + " Every τ = 1 seed scored below every τ = 0.005 seed; if τ made no difference, that "
        "would happen by chance with probability 1/252 (one of the C(10, 5) ways to split ten "
        "runs into two groups of five). So on this sparse maze, unlike on Hopper at the same "
        "budget (section 2.1), **the target network is needed**. The critic panel shows less "
        "than one might expect: at 10 000 steps four of the five τ = 1 critics were off from the "
        "Monte-Carlo return by more than any τ = 0.005 critic, two too high and two too low, "
        "but by 20 000 steps the two settings' mean biases are not separated. That description "
        "was read off these ten runs after training, not fixed in advance, and what the critic "
        "does between the two snapshots is not measured here."
    )
)

# %% [markdown]
# ## 3. Q-function stability: one critic against clipped double-Q
#
# Notebook 03 measured overestimation exactly, on a tabular MDP: a maximum (soft or hard) over
# noisy, unbiased estimates is biased **up** (Jensen), bootstrapping compounds the bias, and the
# minimum of two independent critics pulls it **down** — at small noise it overcorrects into an
# underestimate. Here we measure the same quantity on the trained Pendulum agents, where there
# is no oracle, by comparing the critic with the truth it is supposed to estimate:
#
# * for each snapshot (every 1000 steps) of the twin-critic runs (the baseline) and of the
#   single-critic runs (`pendulum_critics`, `n_critics = 1`, everything else equal), roll the
#   **stochastic** policy out from 8 seeded start states;
# * every state $s_t$ of the first 200 steps (an ordinary episode's states) with the action $a_t$
#   the policy took there is a test point: the critic says $Q(s_t, a_t)$ — the minimum over the
#   two critics for the twin, its one critic for the single — and the rollout says the
#   Monte-Carlo soft return $G_t = r_t + \sum_{k\ge1}\gamma^k\,[r_{t+k} - \alpha\log\pi(a_{t+k}\mid
#   s_{t+k})]$ (`minisac.analysis.soft_returns`; like $Q$, it leaves out the current step's
#   entropy);
# * Pendulum's time limit would cut the return at step 200, so the rollouts are made with
#   `max_episode_steps = 900`: every test point has at least 700 more steps, and the tail left
#   out is at most $\gamma^{700}\max_t|r_t - \alpha\log\pi_t|/(1-\gamma)$ (printed below; under 2.5,
#   against values in the hundreds). No bootstrap from the critic enters $G_t$.
#
# The bias is $\overline{Q - G}$ over the 1600 test points of a snapshot; $G_t$ is a one-sample
# estimate, so single points are noisy, but their mean is not. `critic_vs_monte_carlo` does all
# of this; it is short, read it in `minisac/analysis.py`.

# %%
# NBVAL_IGNORE_OUTPUT
# Rollouts and forward passes of the saved critics: the last digits may differ on another CPU.
# The claims are checked below it, and the numbers in the text are printed by `stable`.
# Spread of the means over seeds quoted in the text, measured on the shipped snapshots: the Intel
# AVX-512 and the AMD AVX2 CPU printed the same table; under the numeric profiles of
# tools/portability.py on the AMD one they moved by at most 0.0014 (one seed's bias at one
# snapshot by at most 0.012).
BIAS_SPREAD = 0.002
BIAS_SEEDS = [700_000 + k for k in range(8)]
critic_runs = {
    "twin (min of 2)": ("pendulum_alpha", runs("pendulum_alpha", alpha="auto")),
    "single": ("pendulum_critics", runs("pendulum_critics", n_critics=1)),
}
bias = {"twin (min of 2)": [], "twin, critic 1 alone": [], "single": []}  # (n_seeds, n_snapshots)
tail, final_points = 0.0, {}
for label, (sweep, names) in critic_runs.items():
    for name in names:
        rows = {label: []} | ({"twin, critic 1 alone": []} if label.startswith("twin") else {})
        for step in SNAP_STEPS:
            agent, config = load_agent(SWEEPS / sweep / name, step=step)
            out = critic_vs_monte_carlo(
                agent, ENV_ID, BIAS_SEEDS, start_steps=200, horizon=700, torch_seed=step
            )
            tail = max(tail, out["tail_bound"])
            gap = out["q_min"] - out["mc"]
            rows[label].append(gap.mean())
            if label.startswith("twin"):
                rows["twin, critic 1 alone"].append((out["q"][0] - out["mc"]).mean())
            if step == SNAP_STEPS[-1] and label not in final_points:
                final_points[label] = (out["mc"].ravel(), out["q_min"].ravel())
        for k, v in rows.items():
            bias[k].append(v)
bias = {k: np.array(v) for k, v in bias.items()}
print(f"largest possible tail left out of any G_t: {tail:.2f}")
print("bias mean(Q - G) over seeds, per snapshot step")
print("  step  " + "".join(f"{k:>22}" for k in bias))
for j, step in enumerate(SNAP_STEPS):
    print(
        f"  {step:4d}  "
        + "".join(f"{bias[k][:, j].mean():15.1f} ± {std_error(bias[k][:, j]):5.1f}" for k in bias)
    )
print("(mean ± s.e. over seeds)")
print("seeds:", {k: len(v) for k, v in bias.items()})
print(
    "per seed, mean bias over snapshots 6000-8000:",
    {k: np.round(v[:, -3:].mean(axis=1), 1).tolist() for k, v in bias.items()},
)

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.3))
styles = {
    "twin (min of 2)": dict(color="C0"),
    "twin, critic 1 alone": dict(color="C0", ls=":"),
    "single": dict(color="C3"),
}
for k, v in bias.items():
    plot_band(ax1, SNAP_STEPS, v, k, marker="o", ms=3, **styles[k])
ax1.axhline(0, color="grey", lw=1)
ax1.set(
    xlabel="snapshot (environment step)",
    ylabel="mean of Q(s,a) − G (soft return)",
    title=f"{ENV_NOTE}: bias of the critic at the policy's states",
)
ax1.grid(alpha=0.3)
ax1.legend(fontsize=7)
for k, (mc, q) in final_points.items():
    ax2.scatter(mc, q, s=3, alpha=0.3, label=f"{k}, first seed", color=styles[k]["color"])
low = min(min(mc.min(), q.min()) for mc, q in final_points.values())
ax2.plot([low, 0], [low, 0], color="grey", lw=1, label="Q = G")
ax2.set(
    xlabel="Monte-Carlo soft return G",
    ylabel="critic Q(s, a)",
    title=f"{ENV_NOTE}: step {SNAP_STEPS[-1]}, every test point",
)
ax2.grid(alpha=0.3)
ax2.legend(fontsize=7, markerscale=4)
plt.show()

# %%
twin, single, critic_1 = bias["twin (min of 2)"], bias["single"], bias["twin, critic 1 alone"]
early = [j for j, s in enumerate(SNAP_STEPS) if s <= 3000]
late = {k: v[:, -3:].mean(axis=1) for k, v in bias.items()}  # per seed, snapshots 6000-8000
gap = late["single"].mean() - late["twin (min of 2)"].mean()
noise = 2 * max(std_error(late["single"]), std_error(late["twin (min of 2)"]))
assert tail < 2.5  # "under 2.5": the left-out tail is negligible
assert np.all(twin <= critic_1 + 1e-9)  # the minimum is below one member, by construction
assert min(twin[:, early].mean(), single[:, early].mean()) > 100  # "overestimate by hundreds"
separated = abs(gap) >= noise - 2 * BIAS_SPREAD  # beyond two standard errors, on any CPU
assert abs(abs(gap) - noise) > 2 * BIAS_SPREAD  # the verdict cannot flip with the CPU


def biased(x, digits):
    return stable(x, spread=BIAS_SPREAD, fmt=significant(digits)).replace("-", "−")


display(
    Markdown(
        "The first thing the measurement shows is not the one the folklore predicts: early in "
        "training **both** kinds of critic overestimate, by hundreds (snapshots up to 3000: "
        f"twin {biased(twin[:, early].mean(), 3)}, single {biased(single[:, early].mean(), 3)})."
        " That cannot be the maximisation bias that the minimum removes, since twin and single "
        "show it alike. Pendulum's true soft values are large and negative (hundreds to over a "
        "thousand), the critics start near 0, and the regression towards a bootstrapped target "
        "closes that gap only gradually (the target inherits the optimism, about "
        r"$1/(1-\gamma) = 100$ steps deep). The bias shrinks as the critics catch up and the "
        "policy improves. Over the last three snapshots (6000–8000) the single critic's bias "
        f"averages {biased(late['single'].mean(), 2)} ± {biased(std_error(late['single']), 2)} "
        f"and the twin minimum's {biased(late['twin (min of 2)'].mean(), 2)} ± "
        f"{biased(std_error(late['twin (min of 2)']), 2)} (mean ± s.e. over seeds). The "
        + (
            "difference is beyond two standard errors. "
            if separated
            else "difference is within two standard errors: on Pendulum, at this scale, the "
            "measurement cannot separate one critic from two. "
        )
        + "Whatever maximisation bias notebook 03's "
        "mechanism adds here is small next to the learning lag and the seed-to-seed spread. "
        "Within the twin, the minimum is below critic 1 alone by construction, but only by "
        f"{biased((critic_1 - twin).mean(), 1)} on average: notebook 03's downward pull of the "
        r"minimum, $-\sigma/\sqrt\pi$ for independent errors, is small here because two critics "
        "trained on the same batches towards the same target make strongly correlated errors. "
        "Section 3.1 repeats the measurement on Hopper."
    )
)

# %% [markdown]
# ### 3.1 One critic or two, on Hopper
#
# Section 3's measurement, repeated where the critic must generalise: for the snapshots at
# 10 000 and 20 000 steps of every Hopper run, `python -m minisac critic-bias` rolled the
# stochastic policy out from 8 seeded start states for up to 1500 steps and compared the critic's
# $Q(s_t, a_t)$ (the minimum over the two critics; the single critic's own value) with the
# Monte-Carlo soft return $G_t$, at every step $t < 1000$ at which the hopper was still up. After
# a fall nothing is added to $G_t$: the fall is a true terminal state
# (`minisac.analysis.critic_vs_monte_carlo` marks the test points that exist). A run's bias at a
# snapshot is the mean of $Q - G$ over its test points; positive is an overestimate. The table
# is shipped in each run's `critic_bias.csv`; one of its rows is recomputed live below.

# %%
bias_commands = [(d / "critic_bias.COMMAND.txt").read_text().strip() for d in (HC, HT)]
for line in bias_commands:
    print("critic_bias.COMMAND.txt:", line)
BIAS_STEPS = (10000, 20000)
bias_tables = {  # label -> one critic_bias.csv table per seed
    k: [read_csv(d / n / "critic_bias.csv") for n in names] for k, (d, names) in HOPPER.items()
}
assert all(tuple(t["step"].astype(int)) == BIAS_STEPS for ts in bias_tables.values() for t in ts)
# label -> (n_seeds, 2): mean of Q - G at the snapshots, for the value the target uses
hop_bias = {k: np.stack([t["bias_min"] for t in ts]) for k, ts in bias_tables.items()}
hop_critic_1 = np.stack([t["bias_first"] for t in bias_tables["twin, τ = 0.005"]])
bias_ci = {
    k: [bootstrap_interval(v[:, j]) for j in range(len(BIAS_STEPS))] for k, v in hop_bias.items()
}
single_minus_twin = [
    difference_interval(hop_bias["single, τ = 0.005"][:, j], hop_bias["twin, τ = 0.005"][:, j])
    for j in range(len(BIAS_STEPS))
]
print("mean of Q(s,a) - G over the test points: mean over seeds [95 % bootstrap interval]")
print("  " + " " * 18 + "".join(f"{'step ' + str(s):>24}" for s in BIAS_STEPS))
for k, cis in bias_ci.items():
    print(f"  {k:<18}" + "".join(f"{with_interval(ci, 3):>24}" for ci in cis))
print(
    f"  {'single - twin':<18}" + "".join(f"{with_interval(ci, 3):>24}" for ci in single_minus_twin)
)

# %%
# NBVAL_IGNORE_OUTPUT
# One row of the shipped critic_bias.csv recomputed live from the saved snapshot. On the machine
# and software that wrote it the row is bit-identical (critic_bias_table seeds every rollout);
# on another CPU the rollouts' last bits differ, and a fall one step earlier or later moves G.
# BIAS_LIVE_TOL: measured on the AMD AVX2 CPU that wrote the table, recomputing six rows (three
# runs, both snapshots) under the five numeric profiles of tools/portability.py: the bias moved
# by at most 6e-5 and no rollout fell at another step. 0.5 allows one of the 8 rollouts to fall
# a step earlier or later on another CPU (about 100 test points moved by a few units each).
BIAS_LIVE_TOL = 0.5
command = shlex.split(bias_commands[0].split("  ", 2)[2])  # date, git, then the command
after = command[command.index("--rollout-seeds") + 1 :]
rollout_seeds = [
    int(x) for x in after[: next(i for i, x in enumerate(after) if x.startswith("--"))]
]
start_steps = int(command[command.index("--start-steps") + 1])
horizon = int(command[command.index("--horizon") + 1])
checked = HOPPER["single, τ = 0.005"][1][0]
(live,) = critic_bias_table(HC / checked, [20000], rollout_seeds, start_steps, horizon)
shipped = read_csv(HC / checked / "critic_bias.csv")
row = int(np.flatnonzero(shipped["step"] == 20000)[0])
print(
    f"{checked}, step 20000: bias live {live['bias_min']:.4f}, shipped {shipped['bias_min'][row]:.4f}"
)
assert abs(live["bias_min"] - shipped["bias_min"][row]) <= BIAS_LIVE_TOL

# %%
diff_10k, diff_20k = single_minus_twin
tail_bound = {k: max(t["tail_bound"].max() for t in tables) for k, tables in bias_tables.items()}
true_10k = np.mean(  # the Monte-Carlo returns of the tau = 0.005 runs at step 10 000
    [t["mean_mc"][0] for k in ("twin, τ = 0.005", "single, τ = 0.005") for t in bias_tables[k]]
)
hop_single, hop_twin = hop_bias["single, τ = 0.005"], hop_bias["twin, τ = 0.005"]
_, twin_low, twin_high = bias_ci["twin, τ = 0.005"][1]
assert max(tail_bound["twin, τ = 0.005"], tail_bound["single, τ = 0.005"]) < 4  # "under 4"
assert tail_bound["twin, τ = 1"] < 25  # "under 25"
assert np.all(
    hop_twin <= hop_critic_1 + 1e-9
)  # the minimum is below critic 1 alone, by construction
assert separates(diff_10k) and separates(diff_20k) and diff_20k[1] > 0  # "separated, single higher"
assert hop_single[:, 1].min() > 0 and twin_low < 0 < twin_high  # "every seed"; "includes 0"
assert (
    max(hop_single[:, 0].max(), hop_twin[:, 0].max()) < 0 and 50 < true_10k < 200
)  # "both under", "~100"
gap = (hop_critic_1 - hop_twin).mean()  # how far the minimum is below critic 1, on average
assert not separates(
    hop_diff["single, τ = 0.005"]
)  # "not yet cost ... anything five seeds can see"
assert gap < 0.1 * diff_20k[0] and abs(hop_critic_1[:, 1].mean()) < 0.25 * hop_single[:, 1].mean()
top = int(hop_single[:, 0].argmax())  # the single-critic run with the least negative bias at 10k
without_top = np.delete(hop_single[:, 0], top).mean() - hop_twin[:, 0].mean()
assert without_top < 0.7 * diff_10k[0]  # "one run carries much of it"
display(
    Markdown(
        "Every test point has at least 500 further steps or ends in a fall, so the tail left out "
        "of any $G_t$ is under 4 in the τ = 0.005 runs and under 25 in the τ = 1 runs, against "
        "values near 100 in the τ = 0.005 runs. "
        + verdict(
            diff_10k,
            "Single minus twin, mean bias at step 10 000",
            "the single critic's bias",
            "the twin minimum's",
        )
        + " "
        + verdict(diff_20k, "At step 20 000", "the single critic's bias", "the twin minimum's")
        + " At step 20 000 the single critic **overestimates** the soft return of its own "
        f"policy in every seed (from {shown(hop_single[:, 1].min(), 3)} to "
        f"{shown(hop_single[:, 1].max(), 3)}), while the twin minimum shows no bias five seeds can "
        f"detect (interval {with_interval(bias_ci['twin, τ = 0.005'][1], 2)}, which includes 0). "
        "This is consistent with notebook 03's mechanism, now with function approximation: the "
        "actor climbs wherever the critic is too "
        "high, the target's soft value carries those errors into the next regression, and the "
        "minimum of two critics removes most of it. At step 10 000 both still *under*estimate: "
        f"the critics started near 0, the true values average {shown(true_10k, 2)}, and the "
        "regression towards bootstrapped targets closes that gap only gradually — section 3's lag, "
        "with the sign of Hopper's positive rewards. The separation at 10 000 steps is weak "
        "evidence in the sense of the Intervals paragraph: one single-critic run carries much of "
        f"it (without it the difference would be {shown(without_top, 2)}). Within the twin runs "
        f"the minimum is below critic 1 alone by only {shown(gap, 2)} on average, so taking the "
        "minimum at the end is not what makes the difference: the twin runs were *trained* "
        "differently (their critics' target and their actor both use the minimum), and critic 1 "
        "of a twin run, on its own, is about as unbiased as the minimum (mean "
        f"{shown(hop_critic_1[:, 1].mean(), 2)} at step 20 000, against the single critic's "
        f"{shown(hop_single[:, 1].mean(), 2)}). "
        + verdict(
            hop_diff["single, τ = 0.005"],
            "The return, by contrast (baseline minus single, section 2.1)",
            "the twin critics' return",
            "the single critic's",
        )
        + " In 20 000 steps the overestimation has not yet cost the single critic's policy "
        "anything five seeds can see. What would decide it is a longer run, where the bias has "
        "time to compound: Fujimoto et al. (2018, the TD3 paper, Figure 1) measured DDPG's "
        "single critic above the true value over 10⁶ steps on Hopper-v1 and Walker2d-v1, "
        "against their clipped double-Q."
    )
)

# %%
tau_bias = hop_bias["twin, τ = 1"]
tau_true = np.array([t["mean_mc"][0] for t in bias_tables["twin, τ = 1"]])  # (5,) at 10k
assert tau_bias[:, 0].min() > 20 * np.abs(tau_true).max()  # "errors of thousands ... hundreds"
assert tau_bias[:, 1].min() > hop_twin[:, 1].max()  # "every tau = 1 seed above every baseline"
tau_alpha = [
    np.nanmax(read_csv(HT / n / "progress.csv")["alpha"]) for n in HOPPER["twin, τ = 1"][1]
]
base_alpha = [
    np.nanmax(read_csv(HC / n / "progress.csv")["alpha"]) for n in HOPPER["twin, τ = 0.005"][1]
]
assert min(tau_alpha) > 3 * max(base_alpha) and tau_true.max() < 0  # "rose to ..., negative"
display(
    Markdown(
        "And the critic without a target network ($\\tau = 1$, section 2.1) is not a little "
        "biased, it is far off: at step 10 000 its Q exceeds the Monte-Carlo return by "
        f"{with_interval(bias_ci['twin, τ = 1'][0], 3)} on average, where the soft returns "
        f"themselves are in the hundreds (run means from {shown(tau_true.min(), 2)} to "
        f"{shown(tau_true.max(), 2)}; negative because a soft return pays −α log π per step and "
        "in these runs the temperature rose to between "
        f"{shown(min(tau_alpha), 2)} and {shown(max(tau_alpha), 2)}, against at most "
        f"{shown(max(base_alpha), 2)}, its starting value, in the baseline). With τ = 1 the "
        "critic regresses towards targets computed from its own latest weights, so an error is "
        "copied into the next target at once; in these runs the minimum of the two critics did "
        "not hold that back. By step 20 000 the gap has shrunk to "
        f"{with_interval(bias_ci['twin, τ = 1'][1], 3)}, and every τ = 1 seed is still above "
        f"every baseline seed (lowest {shown(tau_bias[:, 1].min(), 2)} against highest "
        f"{shown(hop_twin[:, 1].max(), 2)}). The returns of section 2.1 stayed low while the "
        "critic was this far off; whether the one caused the other, these runs cannot say."
    )
)

# %% [markdown]
# ### 3.2 The critic during training, on the maze
#
# The maze document asks how stable the critic is during training. The sweep
# `pointmaze_critics` trains section 1.6's maze agent with two critics (clipped double-Q,
# SAC's default) and with one, 5 seeds each, and keeps the networks every 2500 steps. Two views
# of each critic over training:
#
# * **its loss**: progress.csv's `q_loss`, the halved squared soft Bellman error on the batch,
#   averaged over each training episode's updates. `minisac.losses.critic_loss` *sums* it over
#   the critics, so it is divided here by the number of critics, to compare one critic's error
#   with one critic's;
# * **its Q against the Monte-Carlo soft return** at every snapshot, by
#   `python -m minisac critic-bias` with section 2.2's settings (8 rollouts of the stochastic
#   policy, 1000 test points each, 500 steps summed after each point).
#
# The two-critic half repeats section 2.2's τ = 0.005 runs with more snapshots; a snapshot draws
# no random number, so the two must be the same runs, and the cell below checks that they are.

# %%
PC = SWEEPS / "pointmaze_critics"
pc_spec = print_spec(PC)
print("critic_bias.COMMAND.txt:", (PC / "critic_bias.COMMAND.txt").read_text().strip())
pc_base = {k: v for k, v in pc_spec["base"].items() if k != "snapshot_every"}
assert pc_base == {k: v for k, v in pm_spec["base"].items() if k != "snapshot_every"}
assert pc_spec["base"]["snapshot_every"] == 2500 and pc_spec["grid"] == {"n_critics": [2, 1]}
MAZE_CRITICS = {  # label -> run names
    "two critics": select_runs(finished_runs(PC), n_critics=2),
    "one critic": select_runs(finished_runs(PC), n_critics=1),
}
assert all(len(names) == 5 for names in MAZE_CRITICS.values())  # "5 seeds each"
for twin_run, tau_run in zip(MAZE_CRITICS["two critics"], MAZE_TAU["τ = 0.005"], strict=True):
    a, b = (read_csv(d / n / "progress.csv") for d, n in ((PC, twin_run), (PT, tau_run)))
    assert all(np.array_equal(a[c], b[c], equal_nan=True) for c in a if c != "time_s")
N_CRITICS = {"two critics": 2, "one critic": 1}
pc_tables = {
    k: [read_csv(PC / n / "critic_bias.csv") for n in names] for k, names in MAZE_CRITICS.items()
}
PC_STEPS = tuple(int(s) for s in pc_tables["two critics"][0]["step"])
assert all(tuple(t["step"].astype(int)) == PC_STEPS for ts in pc_tables.values() for t in ts)
pc_bias = {k: np.stack([t["bias_min"] for t in ts]) for k, ts in pc_tables.items()}  # (5, 8)
pc_mc = {k: np.stack([t["mean_mc"] for t in ts]) for k, ts in pc_tables.items()}  # (5, 8)
pc_loss = {  # (steps, (5, episodes)): one critic's loss per training episode
    k: (lambda steps, v: (steps, v / N_CRITICS[k]))(*stack_runs(PC, names, "q_loss"))
    for k, names in MAZE_CRITICS.items()
}
pc_score = {k: mean_of_evals(PC, n, "success_rate", PM_LAST) for k, n in MAZE_CRITICS.items()}
pc_bias_diff = [  # one critic minus two, at each snapshot
    difference_interval(pc_bias["one critic"][:, j], pc_bias["two critics"][:, j])
    for j in range(len(PC_STEPS))
]
pc_score_diff = difference_interval(pc_score["two critics"], pc_score["one critic"])
fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
for k, names in MAZE_CRITICS.items():
    plot_band(ax[0], *pc_loss[k], k)
    plot_band(ax[1], np.array(PC_STEPS), pc_bias[k], k)
    plot_band(ax[2], *stack_runs(PC, names, "success_rate", file="eval.csv"), k)
ax[0].set(yscale="log", ylabel="½ (Q − y)² per critic, batch mean", title="The critic's loss")
ax[1].axhline(0, color="gray", lw=0.8)
ax[1].set(ylabel="mean of Q(s,a) − G per seed", title="Q against Monte-Carlo soft returns")
ax[2].set(ylabel="success rate (20 episodes)", title="PointMaze, no HER: success")
for a in ax:
    a.set_xlabel("environment step")
    a.grid(alpha=0.3)
    a.legend(fontsize=8)
plt.show()
print("mean of Q(s,a) - G: one critic minus two, per snapshot [95 % interval]")
for s, d in zip(PC_STEPS, pc_bias_diff, strict=True):
    print(f"  step {s:>5}: two {shown(pc_bias['two critics'][:, PC_STEPS.index(s)].mean(), 2):>6}, "
          f"one {shown(pc_bias['one critic'][:, PC_STEPS.index(s)].mean(), 2):>6}, "
          f"difference {with_interval(d)}")  # fmt: skip
print(f"success at 15k-20k, two critics minus one: {with_interval(pc_score_diff)}")

# %%
j20, j15 = PC_STEPS.index(20000), PC_STEPS.index(15000)
pc_tail = max(t["tail_bound"].max() for ts in pc_tables.values() for t in ts)
per_critic_max = {k: np.nanmax(loss) for k, (_, loss) in pc_loss.items()}
late_separated = [s for s, d in zip(PC_STEPS, pc_bias_diff, strict=True) if separates(d)]
assert pc_tail < 3  # "under 3"
assert late_separated == [15000, 17500, 20000] and all(pc_bias_diff[j][0] > 0 for j in (j15, j20))
assert pc_bias["one critic"][:, j20].min() > 0 > pc_bias["two critics"][:, j20].max()
assert pc_bias["one critic"][:, j20].min() > pc_bias["two critics"][:, j20].max()  # 1/252
assert (pc_bias["one critic"][:, 0].max() < -70) and (pc_bias["two critics"][:, 0].max() < -70)
pc_q0 = [t["mean_q_min"][0] for ts in pc_tables.values() for t in ts]  # Q at 2500 steps
assert max(pc_q0) < 0.15 * min(t["mean_mc"][0] for ts in pc_tables.values() for t in ts)
assert max(per_critic_max.values()) < 0.2  # "below 0.2"
late_loss = {k: np.nanmean(loss[:, -10:]) for k, (_, loss) in pc_loss.items()}
assert 2 / 3 < late_loss["one critic"] / late_loss["two critics"] < 3 / 2  # "the same size"
assert all(np.abs(v[:, PC_STEPS.index(7500)]).max() < 15 for v in pc_bias.values())  # "closed"
assert not separates(pc_score_diff)  # the success rate: inconclusive
display(
    Markdown(
        "**The loss did not show what the Monte-Carlo returns show.** Per critic, the loss "
        "stayed small in both settings throughout (every training episode's mean below 0.2) and "
        "was of the same size in both (last 10 training episodes: "
        f"{shown(late_loss['two critics'], 2)} with two critics, "
        f"{shown(late_loss['one critic'], 2)} with one): by its loss, neither critic was "
        "unstable, and the two could not be told apart. "
        "Against the Monte-Carlo soft returns (every test point has 500 further steps, so the "
        "tail left out is under 3), both started far too low: at 2500 steps every critic "
        "was more than 70 below, as a critic that starts near 0 is while the early policy's "
        "soft returns, entropy bonus included, are large. By 7500 steps every critic was within "
        "15 of them. Then the two settings parted. "
        + verdict(
            pc_bias_diff[j15],
            "One critic minus two at 15 000 steps",
            "the single critic's bias",
            "the twin minimum's",
        )  # fmt: skip
        + " "
        + verdict(
            pc_bias_diff[j20], "At 20 000 steps", "the single critic's bias", "the twin minimum's"
        )  # fmt: skip
        + " At 20 000 steps every single critic **over**estimates its policy's soft return "
        f"(from {shown(pc_bias['one critic'][:, j20].min(), 2)} to "
        f"{shown(pc_bias['one critic'][:, j20].max(), 2)}) and every twin minimum "
        f"**under**estimates it (from {shown(pc_bias['two critics'][:, j20].min(), 2)} to "
        f"{shown(pc_bias['two critics'][:, j20].max(), 2)}); if the number of critics made no "
        "difference, every one-critic seed would land above every two-critic seed with "
        "probability 1/252. That is section 3.1's finding on Hopper again, on the maze, and "
        "notebook 03's mechanism: the maximum the actor climbs pushes a lone critic up, and the "
        "minimum of two pushes it down, here past the truth. "
        + verdict(
            pc_score_diff,
            "The success rate at 15 000–20 000 steps (two minus one)",
            "two critics",
            "one",
        )  # fmt: skip
        + " So in these 20 000 steps the bias has not yet cost the single critic's policy "
        "anything five seeds can see. Which steps separate was read off these runs afterwards, "
        "not fixed in advance, and eight snapshots give eight intervals."
    )
)

# %% [markdown]
# ## 4. Seeds as a batch dimension: a population trained live
#
# Every curve above is a mean over seeds, and every seed was a process of its own, running the
# same small matrix products as all the others. `minisac.population_train.train_population`
# trains N runs in one process instead: their networks are stacked on a leading *member*
# dimension (`minisac.population.Population`), so one update steps every member, while each
# member keeps its own environment, its own replay rows drawn by its own generator, its own
# temperature and optimiser state, and writes an ordinary run folder (`progress.csv`,
# `eval.csv`, `checkpoint.pt`) that `minisac.analysis` reads as it reads a single run. Settings
# that are numbers per member ($\alpha$ fixed or automatic, $\tau$, $\gamma$, the learning rates,
# the target entropy) may differ inside one population; `minisac sweep --population on` groups a
# grid's cells that way.
#
# The cell below trains the 64 × 64 agent of the sweeps for 5 seeds × 2 temperatures (automatic,
# and fixed at $\alpha = 0.2$): ten members, one population, 3000 steps of which the first 1000
# are the random warm-up. The figure is redrawn at every episode end (every 200 steps) from the
# members' `progress.csv` files, through `train_population`'s `on_episodes_end` hook: the thin
# lines are the seeds, the band is the mean ± one standard error over the five seeds of a
# temperature (the rule of **Bands** above).
#
# **What a run this short can and cannot show.** It is kept short so that the notebook stays
# quick to run, and it stops before Pendulum is learned: in the shipped sweep of section 1.1,
# every automatic-temperature and every $\alpha = 0.2$ run still evaluates below −1000 at step
# 3000, and every one is above −400 by step 6000. So this run cannot show learning, and cannot
# rank the two temperatures. That members of a population learn as single runs do rests on a
# test, `tests/test_population_train.py`, in which every member of a population of three
# 64 × 64 agents reaches the single runs' threshold on Pendulum (a best evaluation of −200 or
# more by step 20 000). What the short run does show is where the spread between seeds comes
# from, as it appears.

# %%
# NBVAL_IGNORE_OUTPUT
# Trains ten members for real, in one process. Their numbers differ in the
# last bits between CPUs, so this output is not compared; the next cell asserts what the text
# says about them.
LIVE_STEPS, LIVE_WARM_UP, LIVE_SEEDS, LIVE_ALPHAS = 3000, 1000, range(5), ("auto", 0.2)
live_tmp = tempfile.TemporaryDirectory(prefix="nb06_population_")  # removed two cells below
LIVE_DIR = Path(live_tmp.name)


def live_names(alpha):
    # the run folders (inside LIVE_DIR) of one temperature's members, in seed order
    return [f"alpha={alpha}__seed={seed}" for seed in LIVE_SEEDS]


live_configs = [
    TrainConfig(
        ENV_ID,
        LIVE_STEPS,
        seed=seed,
        out=str(LIVE_DIR / name),
        eval_every=0,  # a single evaluation, at the end
        eval_episodes=1,
        checkpoint_every=LIVE_STEPS,
        sac=SACConfig(hidden=(64, 64), learning_starts=LIVE_WARM_UP, alpha=alpha),
    )
    for alpha in LIVE_ALPHAS
    for seed, name in zip(LIVE_SEEDS, live_names(alpha), strict=True)
]
fig, (ax_return, ax_alpha) = plt.subplots(1, 2, figsize=(13, 4.3))


def draw_population(step):
    # Redraw both panels from the members' progress.csv files, as written up to `step`.
    for ax in (ax_return, ax_alpha):
        ax.clear()
    for k, alpha in enumerate(LIVE_ALPHAS):
        steps, returns = stack_runs(LIVE_DIR, live_names(alpha), "episode_return")
        ax_return.plot(steps, returns.T, color=f"C{k}", lw=0.7, alpha=0.5)
        plot_band(ax_return, steps, returns, f"alpha={alpha}", color=f"C{k}")
        steps, alphas = stack_runs(LIVE_DIR, live_names(alpha), "alpha")  # nan in the warm-up
        plot_band(ax_alpha, steps, alphas, f"alpha={alpha}", color=f"C{k}")
    ax_return.axvline(LIVE_WARM_UP, color="grey", ls=":", lw=1, label="end of the warm-up")
    ax_return.set_title(f"{ENV_ID}, live population: training episode return, step {step}")
    ax_alpha.set_title("temperature alpha (mean over the episode's updates)")
    for ax in (ax_return, ax_alpha):
        ax.set_xlim(0, LIVE_STEPS)
        ax.set_xlabel("environment step")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    clear_output(wait=True)  # replace the previous drawing
    display(fig)


# train_population seeds torch with member 0's seed, each member's generator with its own
live_result = train_population(
    live_configs, LIVE_DIR / "population", on_episodes_end=draw_population
)
clear_output(wait=True)
plt.show()

# %%
# What the text below says of the live run, checked on every CPU: each property is exact.
episodes_per_member = {
    cfg.out: len(read_csv(Path(cfg.out) / "progress.csv")["step"]) for cfg in live_configs
}
live_progress = {
    a: [read_csv(LIVE_DIR / n / "progress.csv") for n in live_names(a)] for a in LIVE_ALPHAS
}
warm_up = live_progress["auto"][0]["step"] <= LIVE_WARM_UP  # the same steps in every member
shared_warm_up = [
    np.array_equal(auto["episode_return"][warm_up], fixed["episode_return"][warm_up])
    for auto, fixed in zip(live_progress["auto"], live_progress[0.2], strict=True)
]
split_after = [
    not np.array_equal(auto["episode_return"][~warm_up], fixed["episode_return"][~warm_up])
    for auto, fixed in zip(live_progress["auto"], live_progress[0.2], strict=True)
]
fixed_alpha = np.concatenate([t["alpha"][~warm_up] for t in live_progress[0.2]])
auto_moves = [len(np.unique(t["alpha"][~warm_up])) > 1 for t in live_progress["auto"]]
print(
    f"{live_result['status']} at step {live_result['step']}; episodes per member:",
    sorted(set(episodes_per_member.values())),
)
print("same seed, same warm-up episodes (steps 200-1000) under both temperatures:", shared_warm_up)
print("and different episodes after it:", split_after)
print(
    "fixed alpha logged as 0.2 in every episode with updates:",
    bool(np.allclose(fixed_alpha, 0.2, rtol=1e-5)),
)
print("the automatic alpha moves in every member:", auto_moves)
# exact: 15 episodes of 200 steps each
assert live_result["status"] == "finished" and set(episodes_per_member.values()) == {15}
# exact: same generator seed and environment seed, and no network acts in the warm-up
assert all(shared_warm_up)
# exact (up to a tie of probability 0): after it, each member acts with its own networks
assert all(split_after)
# exact up to float32 rounding (of log 0.2, and of the episode's sum of alphas)
assert np.allclose(fixed_alpha, 0.2, rtol=1e-5)
# exact (up to a tie of probability 0): Adam moves log alpha unless the entropy hits its target
assert all(auto_moves)
shipped_auto_and_fixed = {
    a: stack_runs(*alpha_runs(a), "mean_return", file="eval.csv") for a in ("auto", 0.2)
}
at_3000 = [v[:, list(at).index(3000)] for at, v in shipped_auto_and_fixed.values()]
at_6000 = [v[:, list(at).index(6000)] for at, v in shipped_auto_and_fixed.values()]
assert max(x.max() for x in at_3000) < -1000  # "still evaluates below −1000 at step 3000"
assert min(x.min() for x in at_6000) > -400  # "above −400 by step 6000"
live_tmp.cleanup()

# %% [markdown]
# **What the figure shows.** For the first 1000 steps the two temperatures' curves coincide
# seed by seed (the automatic temperature's lines lie under the others): a member's warm-up
# actions come from its own generator, seeded with its seed, and its environment is reset with
# that seed, so the members with seed 0 under the automatic temperature and under
# $\alpha = 0.2$ play the same five warm-up episodes (the check above finds them identical, for
# every seed). The spread between seeds in that stretch is the
# environment's and the random actions' alone: no network has acted yet. From step 1000 each
# member acts with its own networks, initialised differently, and the paths of the two
# temperatures split. The fixed temperature stays at 0.2 in every member; the automatic one
# starts at 1 and moves, as section 1.2 follows over 8000 steps. Whether the split helps one
# temperature more than the other is what a run this short cannot tell.

# %% [markdown]
# ## 5. Quiz

# %%
quiz = Quiz(
    [
        Question(
            "A SAC run with fixed α = 0 ends with a policy entropy estimate near −8 nats on a "
            "1-D action. What has happened to the policy?",
            [
                "It has become nearly deterministic: nothing in the objective pays for "
                "randomness, so σ shrank and the actions sit near the bounds ±1, where the "
                "squashed density of a narrow Gaussian is extremely peaked",
                "Negative entropy means the log-density estimate is broken",
                "The policy has become uniform on [−1, 1]",
                "α = 0 turns SAC into random search",
            ],
            answer=0,
            explanations=[
                "Right: with α = 0 the actor maximises Q alone, and a narrower Gaussian around "
                "the best action is never worse. Differential entropy is negative for narrow "
                "densities, and tanh's Jacobian −log(1 − tanh²u) pushes it far lower when the "
                "mean is saturated.",
                "Differential entropy of a continuous density can be any real number; a "
                "narrow Gaussian has a negative one.",
                "Uniform on [−1, 1] has the largest entropy, log 2 ≈ +0.69 nats.",
                "With α = 0, SAC is an ordinary (off-policy) actor-critic; its actions follow "
                "the critic, not chance.",
            ],
        ),
        Question(
            "The automatic temperature is given a target entropy of −3 instead of −1. What "
            "changes?",
            [
                "α settles lower, so that the policy's entropy can fall to −3: a more "
                "deterministic policy",
                "α settles higher, to push the entropy up to −3",
                "Nothing: the target only rescales the temperature loss",
                "The critic's targets stop including the entropy",
            ],
            answer=0,
            explanations=[
                "Right: the temperature loss raises α while the entropy is below the target and "
                "lowers it while above; a lower target is held by a lower α.",
                "−3 is below −1: reaching it means less entropy, which needs less pay for "
                "entropy, not more.",
                "The target sets where the temperature loss's gradient changes sign, so it "
                "decides the equilibrium α.",
                "The critic's target always contains −α log π; only the value of α changes.",
            ],
        ),
        Question(
            "With τ = 1, what does the critic bootstrap from?",
            [
                "From itself, as it is right now: there is no separate target network",
                "From a copy frozen at the start of training",
                "From the Monte-Carlo return of the episode",
                "From the minimum over all past critics",
            ],
            answer=0,
            explanations=[
                "Right: θ̄ ← (1 − τ) θ̄ + τ θ with τ = 1 is θ̄ = θ; minisac then skips the copy "
                "and uses the critic in the target.",
                "That would be τ = 0, which minisac refuses: the target would never learn.",
                "SAC's targets always bootstrap from a critic; Monte-Carlo returns are what "
                "section 3 compares the critic against.",
                "Polyak averaging is an exponential moving average of the weights, not a "
                "minimum over time.",
            ],
        ),
        Question(
            "On a task whose rewards are all negative, a freshly trained critic's Q lies far "
            "above the Monte-Carlo soft return early in training, for one critic and for two "
            "alike. Which explanation fits best?",
            [
                "The critics start near 0 while the true values are in the hundreds below "
                "zero, and bootstrapping closes that gap only gradually",
                "The minimum of two critics always overestimates",
                "The Monte-Carlo returns were cut at 200 steps",
                "The entropy term is counted twice in Q",
            ],
            answer=0,
            explanations=[
                "Right: an optimistic start on a task with only negative rewards looks like "
                "overestimation until the regression catches up; the maximisation bias of "
                "notebook 03 is what can separate one critic from two on top of it.",
                "In notebook 03 the minimum overcorrects into an underestimate; it does not "
                "create an upward bias.",
                "A return cut short would miss negative rewards and so make G too HIGH, not "
                "too low; section 3's rollouts run 700 steps past every test point anyway.",
                "Q and G both leave out the current step's entropy and include every later "
                "one: the same convention.",
            ],
        ),
    ],
    title="Notebook 06: what makes SAC work",
    shuffle=6,
)
quiz.show()

# %% [markdown]
# The feedback a student would see for option A of question 3:

# %%
print(quiz.check(2, 0))
