# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 09 · SAC in context: its rivals, its robots, and where this course departs from its sources
#
# The course was built from five documents (`../shared/seeds/`, listed in the course's design):
# lecture slides on maximum-entropy RL, a from-scratch SAC on PointMaze (the *maze document*), a
# review of SAC for robotics (the *review*), a SAC run on HumanoidStandup (the *run document*)
# and a question bank. Notebooks 00b to 08 cover their theory. This notebook takes up what they
# say about SAC's place among other algorithms and on real robots, and says plainly where the
# course does something other than they do.
#
# 1. **SAC's update next to TD3's**, in code: a deterministic actor with target smoothing
#    against a stochastic actor with an entropy term.
# 2. **SAC against TD3, DDPG and PPO**: what the review's central figure claims, the command
#    that measures it with Stable-Baselines3 at rl-zoo settings, and what that costs. The
#    course has not run it; nothing here pretends to its result.
# 3. **The slides' framing**: exploration by add-ons, varied behaviour when the agent cannot see
#    everything, soft Q-learning as an energy-based model, reparameterisation as the VAE trick,
#    and bounded actions with a Beta policy.
# 4. **The maze**: four places where the course's PointMaze differs from the maze document's,
#    and agents trained on the moving target against agents trained on fixed goals.
# 5. **HumanoidStandup**: the run document's finding that training returns are higher and
#    noisier than test returns, measured on the shipped run; its schedule of 50 steps then 50
#    updates against one update per step, on a short shipped sweep; and what v2 → v5 changed.
# 6. **Robots, and the limits of the evidence**: the Minitaur, the valve, the Lego tower, the
#    challenges the review lists, and what these results do and do not show.
# 7. **Explanatory questions** on section 6, with rubrics, in the question bank.
#
# Every number about this project's data is computed here from the shipped files, with an
# `assert` on each claim; every statement about a paper names its section or figure; every
# statement about a library names its version and the file read. The whole notebook runs in
# seconds: it trains nothing.

# %%
import csv
import importlib.metadata
import importlib.util
import inspect
import itertools
import math
import textwrap
import warnings

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import Markdown, display
from torch import nn

from minisac.analysis import (
    bootstrap_interval,
    difference_interval,
    finished_runs,
    iqm,
    iqm_interval,
    mean_of_evals,
    select_runs,
    separates,
)
from minisac.distributions import ActionBounds, gaussian_log_prob, log1m_tanh_sq
from minisac.envs import make_env, register_robotics
from minisac.losses import actor_loss, soft_bellman_target
from minisac.nets import GaussianActor, TwinQ, mlp, target_copy
from minisac.portable import significant
from minisac.quiz import load_bank
from minisac.runio import find_results_dir, read_csv
from minisac.train import load_agent

torch.set_num_threads(1)
plt.rcParams["figure.dpi"] = 80
RESULTS = find_results_dir()  # results/ beside notebooks/
REPO = RESULTS.parent


def sig(x, digits=3):
    # x to `digits` significant figures (exact values and values read from shipped files)
    return significant(digits)(float(x)).replace("-", "−")


# %% [markdown]
# ## 1. SAC's update next to TD3's, in code
#
# TD3 (Fujimoto, van Hoof and Meger 2018, "Addressing Function Approximation Error in
# Actor-Critic Methods", arXiv:1802.09477, Algorithm 1) is DDPG with three changes: twin
# critics with the minimum in the target (clipped double-Q, its Section 4.2), the actor and the
# targets updated only every second critic update (Section 5.2), and **target policy
# smoothing** (Section 5.3): the next action in the target is the *target actor's* action plus
# clipped Gaussian noise. SAC (Haarnoja et al. 2018, arXiv:1801.01290, Section 4.2; with twin
# critics as in arXiv:1812.05905, Algorithm 1) keeps the twin critics and their minimum, but its
# actor is a distribution: the next action is *sampled* from the current policy, and both the
# target and the actor's loss carry the entropy term $-\alpha\log\pi$.
#
# The two targets and the two actor losses, each a few lines, on one small batch. Actions live
# in $[-1, 1]$ (minisac's convention); the noise is passed in, so the two algorithms can be run
# on the same draws and compared exactly.

# %%
OBS_DIM, ACT_DIM, BATCH = 3, 2, 8
GAMMA, ALPHA = 0.99, 0.2
# TD3's target policy smoothing: noise N(0, 0.2²) clipped to ±0.5 (the authors' code,
# github.com/sfujim/TD3 at commit 34770cc, main.py: policy_noise 0.2, noise_clip 0.5)
TARGET_NOISE, NOISE_CLIP = 0.2, 0.5


class DeterministicActor(nn.Module):
    """TD3's and DDPG's actor: one action per state, a = tanh(mu(s)) in [-1, 1]."""

    def __init__(self):
        super().__init__()
        self.net = mlp(OBS_DIM, ACT_DIM, hidden=(16, 16))

    def forward(self, obs):
        return torch.tanh(self.net(obs))


def td3_target(batch, actor_target, critic_target, eps):
    # y = r + γ(1 − d) min_i Q̄_i(s', ã),  ã = clip(μ̄(s') + clip(σ̃ ε, −c, c), −1, 1)
    with torch.no_grad():
        noise = (TARGET_NOISE * eps).clamp(-NOISE_CLIP, NOISE_CLIP)
        next_act = (actor_target(batch["next_obs"]) + noise).clamp(-1.0, 1.0)
        next_q = critic_target(batch["next_obs"], next_act).min(dim=0).values
        return batch["reward"] + GAMMA * (1 - batch["terminated"]) * next_q


def sac_next_action(actor, obs, eps):
    # a = tanh(u), u = μ(s) + σ(s) ε, and log π(a|s) = log N(u; μ, σ) − Σ_j log(1 − tanh² u_j)
    mean, log_std = actor.mean_and_log_std(obs)
    u = mean + log_std.exp() * eps
    return torch.tanh(u), gaussian_log_prob(u, mean, log_std.exp()) - log1m_tanh_sq(u).sum(-1)


def sac_target(batch, actor, critic_target, alpha, eps):
    # y = r + γ(1 − d) [min_i Q̄_i(s', a') − α log π(a'|s')],  a' ~ π(·|s'): the CURRENT actor
    with torch.no_grad():
        next_act, next_log_prob = sac_next_action(actor, batch["next_obs"], eps)
        next_q = critic_target(batch["next_obs"], next_act).min(dim=0).values
        return batch["reward"] + GAMMA * (1 - batch["terminated"]) * (
            next_q - alpha * next_log_prob
        )


def td3_actor_loss(batch, actor, critic):
    # maximise Q_1(s, μ(s)): the first critic only, no entropy (every 2nd critic update)
    return -critic(batch["obs"], actor(batch["obs"]))[0].mean()


def sac_actor_loss(batch, actor, critic, alpha, eps):
    # minimise α log π(ã|s) − min_i Q_i(s, ã), ã reparameterised (every update)
    action, log_prob = sac_next_action(actor, batch["obs"], eps)
    return (alpha * log_prob - critic(batch["obs"], action).min(dim=0).values).mean()


# %%
torch.manual_seed(0)
batch = {
    "obs": torch.randn(BATCH, OBS_DIM),
    "act": torch.rand(BATCH, ACT_DIM) * 2 - 1,
    "reward": torch.randn(BATCH),
    "next_obs": torch.randn(BATCH, OBS_DIM),
    "terminated": (torch.rand(BATCH) < 0.25).float(),
}
td3_actor = DeterministicActor()
td3_actor_target = target_copy(td3_actor)
sac_actor = GaussianActor(OBS_DIM, ACT_DIM, hidden=(16, 16))
critic = TwinQ(OBS_DIM, ACT_DIM, hidden=(16, 16))
critic_target = target_copy(critic)
eps = torch.randn(BATCH, ACT_DIM)  # one set of N(0, 1) draws for both algorithms

y_td3 = td3_target(batch, td3_actor_target, critic_target, eps)
y_sac = sac_target(batch, sac_actor, critic_target, ALPHA, eps)
y_sac_no_entropy = sac_target(batch, sac_actor, critic_target, 0.0, eps)
_, next_log_prob = sac_next_action(sac_actor, batch["next_obs"], eps)

# 1. SAC's target is minisac's soft_bellman_target: the same ten lines as the package's update.
with torch.no_grad():
    next_act, _ = sac_next_action(sac_actor, batch["next_obs"], eps)
    next_q_both = critic_target(batch["next_obs"], next_act)  # (2, B)
minisac_y = soft_bellman_target(
    batch["reward"], batch["terminated"], next_q_both, next_log_prob, ALPHA, GAMMA
)
same_as_minisac = torch.allclose(y_sac, minisac_y, atol=1e-6)
# 2. The entropy term: the target minus its α = 0 version is exactly −γ(1 − d) α log π(a'|s').
entropy_part = -GAMMA * (1 - batch["terminated"]) * ALPHA * next_log_prob
entropy_is_the_difference = torch.allclose(y_sac - y_sac_no_entropy, entropy_part, atol=1e-5)
# 3. Which actor the target asks: change the CURRENT actors' weights and recompute.
with torch.no_grad():
    for p in [*td3_actor.parameters(), *sac_actor.parameters()]:
        p.add_(0.5 * torch.randn_like(p))
td3_ignores_current_actor = torch.equal(
    td3_target(batch, td3_actor_target, critic_target, eps), y_td3
)
sac_follows_current_actor = not torch.allclose(
    sac_target(batch, sac_actor, critic_target, ALPHA, eps), y_sac
)
# 4. TD3's smoothing noise never moves the target action more than c from the target actor's.
with torch.no_grad():
    shift = (TARGET_NOISE * eps).clamp(-NOISE_CLIP, NOISE_CLIP)
noise_is_clipped = bool(shift.abs().max() <= NOISE_CLIP)
# 5. Which critics the actor asks: change critic 2 alone.
critic_changed = target_copy(critic)
with torch.no_grad():
    for p in critic_changed.parameters():
        p[1].add_(1.0)  # member 1 of each batched layer is critic 2
td3_actor_ignores_q2 = torch.equal(
    td3_actor_loss(batch, td3_actor, critic_changed), td3_actor_loss(batch, td3_actor, critic)
)
sac_actor_uses_min = not torch.allclose(
    sac_actor_loss(batch, sac_actor, critic_changed, ALPHA, eps),
    sac_actor_loss(batch, sac_actor, critic, ALPHA, eps),
)
# 6. SAC's actor loss is minisac's actor_loss on the same reparameterised actions.
action, log_prob = sac_next_action(sac_actor, batch["obs"], eps)
same_actor_loss = torch.allclose(
    sac_actor_loss(batch, sac_actor, critic, ALPHA, eps),
    actor_loss(log_prob, critic(batch["obs"], action), ALPHA),
    atol=1e-6,
)
checks = {
    "SAC target = minisac.losses.soft_bellman_target": same_as_minisac,
    "SAC target − its α=0 version = −γ(1−d) α log π(a'|s')": entropy_is_the_difference,
    "TD3 target unchanged when the current actor changes": td3_ignores_current_actor,
    "SAC target changes when the current actor changes": sac_follows_current_actor,
    "TD3 smoothing noise within ±c": noise_is_clipped,
    "TD3 actor loss unchanged when critic 2 changes": td3_actor_ignores_q2,
    "SAC actor loss changes when critic 2 changes": sac_actor_uses_min,
    "SAC actor loss = minisac.losses.actor_loss": same_actor_loss,
}
for number, (name, holds) in enumerate(checks.items(), start=1):
    print(f"{number}. {name:<58} {holds}")
print("target shapes:", tuple(y_td3.shape), tuple(y_sac.shape))

# %%
assert all(checks.values()), [name for name, holds in checks.items() if not holds]

# %% [markdown]
# Read the checks as the difference between the two algorithms:
#
# * **Where the next action comes from.** TD3's target asks the *target actor* $\bar\mu$ and
#   adds noise (check 3: the current actor can change without moving TD3's target). SAC's asks
#   the *current* stochastic actor for a sample (check 4). So TD3 keeps three target networks
#   (actor and two critics), SAC two (the critics; minisac's `critic_target`, Polyak-averaged
#   with $\tau = 0.005$). When the slides say SAC has "no need for target networks", read it as *no
#   target actor*: the target critics stay, and notebook 06 §2 shows what removing them costs.
# * **Why TD3 adds noise and SAC does not.** A deterministic target policy lets the critic fit
#   narrow peaks in $Q(s', \cdot)$; TD3 smooths the target over a small neighbourhood of
#   $\bar\mu(s')$, clipped so that it stays local (check 5). SAC's target action is random
#   already, so its target is smoothed by the policy itself, with the policy's own spread
#   $\sigma(s)$ (held up by the temperature) rather than a fixed 0.2.
# * **The entropy term.** SAC's target and actor loss carry $-\alpha\log\pi$ (check 2); TD3's
#   carry nothing. With $\alpha = 0$ and a policy collapsed onto its mean, SAC's target would be
#   TD3's with the current actor in place of the target actor and no smoothing noise.
# * **Which critic the actor climbs.** TD3's actor follows $Q_1$ alone (check 6, as in its
#   Algorithm 1); SAC's follows $\min(Q_1, Q_2)$ (check 7), the same pessimistic estimate as its
#   target.
# * **Exploration.** TD3 and DDPG act with $\mu(s)$ plus Gaussian noise of a fixed scale (0.1 in
#   the authors' code and in rl-zoo's settings below); SAC acts with a sample of $\pi(\cdot\mid s)$
#   and evaluates with $\tanh(\mu(s))$. DDPG, in Stable-Baselines3, is TD3 with one critic, no
#   smoothing noise and no delay.

# %% [markdown]
# ## 2. SAC against TD3, DDPG and PPO
#
# **The claim.** The review's Figure 1 (taken from arXiv:1812.05905, Figure 1; the review's
# Section V describes it) plots SAC, DDPG, TD3 and PPO on OpenAI Gym's MuJoCo tasks and the
# rllab humanoid. The review reads it as: SAC comparable on the easier tasks and far ahead on
# Humanoid-v2 and the rllab humanoid; DDPG and TD3 making no progress on the complex tasks; PPO
# not yet converged on the rllab humanoid, so perhaps as good in the end, but slower. The
# slides show the same figure ("SAC vs. TD3").
#
# **Checking it on a budget.** `bench/sb3_baselines.py` trains Stable-Baselines3's TD3, DDPG
# and PPO at the settings of rl-baselines3-zoo (commit `22e3ff2`, `hyperparams/td3.yml`,
# `ddpg.yml`, `ppo.yml`; the zoo has entries for the `-v4` MuJoCo tasks and none for `-v5`, so
# the `-v4` entries are used) and writes the same `progress.csv` and `eval.csv` as
# `minisac train`, so `minisac.analysis` reads both. Its `report` prints, for each algorithm,
# the **interquartile mean** (IQM) over seeds of each run's mean return over its last three
# evaluations, with a 95 % stratified bootstrap interval (`minisac.analysis.iqm_interval`,
# rliable's method, which `tests/test_analysis.py` checks it against), and the interval of
# SAC's IQM minus each rival's. The settings it uses:

# %%
spec = importlib.util.spec_from_file_location("sb3_baselines", REPO / "bench" / "sb3_baselines.py")
baselines = importlib.util.module_from_spec(spec)
spec.loader.exec_module(baselines)  # needs no Stable-Baselines3 until a run starts
print("rl-baselines3-zoo commit", baselines.ZOO_COMMIT)
for (algo, zoo_env), settings in sorted(baselines.ZOO.items()):
    shown = {k: v for k, v in settings.items() if k != "policy"}
    print(f"  {algo:>4} on {zoo_env:<11}: {shown}")
    if "policy" in settings:
        print(f"  {'':>4}    {'':<11}  policy: {settings['policy']} (x 2 layers, pi and vf)")

# %%
assert baselines.ZOO_COMMIT.startswith("22e3ff2")
assert baselines.ZOO[("td3", "Hopper-v4")]["noise_std"] == 0.1  # "0.1 ... rl-zoo's settings"
assert baselines.default_zoo_env("Hopper-v5") == "Hopper-v4"  # "the -v4 entries are used"

# %% [markdown]
# **The commands.** Five seeds of each algorithm on `Hopper-v5` for one million steps, and the
# same on `Humanoid-v5` (the harder task, two million steps: the zoo's budget for TD3 and DDPG
# on Humanoid), with the course's own `.venv` (SB3 2.9.2 is in `environment.lock`, for
# `tests/test_sb3_baselines.py`). minisac's SAC runs go into the same folder with its own command, at its
# defaults (those `bench/sb3_train.py` lists for SB3's SAC) and the zoo's 10 000 random steps for
# SAC on MuJoCo (`hyperparams/sac.yml`).
#
# ```bash
# for seed in 0 1 2 3 4; do
#   for algo in td3 ddpg ppo; do
#     .venv/bin/python bench/sb3_baselines.py --algo $algo --env Hopper-v5 \
#         --steps 1000000 --seed $seed --out results/baselines/hopper_v5/algo=${algo}__seed=$seed
#   done
#   .venv/bin/python -m minisac train --env Hopper-v5 --steps 1000000 --seed $seed \
#       --learning-starts 10000 --eval-every 10000 --eval-episodes 10 --no-progress \
#       --out results/baselines/hopper_v5/algo=sac__seed=$seed
# done
# .venv/bin/python bench/sb3_baselines.py report results/baselines/hopper_v5
# ```
#
# (For Humanoid: `Humanoid-v5`, `--steps 2000000`, folder `results/baselines/humanoid_v5`.)
# `tests/test_sb3_baselines.py` runs each algorithm for 400 steps and checks the files and the
# report; it is skipped where SB3 is not installed.
#
# **What it costs, and why it is not shipped.** The cost is the gradient updates. The shipped
# HumanoidStandup run made about 58 SAC updates per second (256 × 256 networks, two threads;
# computed below from its `eval.csv`, evaluations included), and the SAC runs of notebook 06's
# Hopper sweep between 50 and 85 (128 × 128 networks, one thread). At 50 to 100 steps a second
# a million-step SAC run takes 3 to 6 hours (for 256 × 256 networks that rate was measured with
# two threads, so on one core it is slower); TD3 and DDPG, with one update per step
# and 400 × 300 networks, are of the same order; PPO at the zoo's Hopper settings makes 80
# minibatch steps per 512 environment steps and is much cheaper. Five seeds of four algorithms
# on Hopper are therefore some 45 to 90 hours of runs at those rates, and Humanoid, at twice the steps and with
# larger inputs, more than twice that. The course's machine has two cores, so the runs are
# not shipped and **this course draws no conclusion about SAC against TD3, DDPG or PPO**. What
# a student who runs them can compare with the figure: the published curves are for the Gym
# tasks of 2018 (Humanoid-v2 among them) and the rllab humanoid, with other implementations and
# hyper-parameters, so agreement is a question of shape (who leads, who fails to learn), not of
# numbers.

# %%
hs = read_csv(RESULTS / "humanoidstandup_sac_s0" / "eval.csv")
resumed = hs["step"] >= 140_000  # the session after the resume (one process, two threads)
steps_per_second = np.ptp(hs["step"][resumed]) / np.ptp(hs["time_s"][resumed])
hopper = RESULTS / "sweeps" / "hopper_critics"
hopper_runs = select_runs(finished_runs(hopper), n_critics=2)
hopper_rates = []
for name in hopper_runs:
    e = read_csv(hopper / name / "eval.csv")  # updates start at 5000 steps
    hopper_rates.append((e["step"][-1] - 5000) / (e["time_s"][-1] - e["time_s"][1]))
print(f"HumanoidStandup, steps 140000-300000: {sig(steps_per_second, 2)} steps per s of wall time")
rate_range = f"{sig(min(hopper_rates), 2)} to {sig(max(hopper_rates), 2)}"
print(f"Hopper sweep, n_critics=2, 5 seeds: {rate_range} updates per s")
print(f"1e6 steps at 50 and 100 steps per s: {1e6 / 50 / 3600:.1f} and {1e6 / 100 / 3600:.1f} h")

# %%
assert round(steps_per_second, -1) in (50, 60)  # "about 58"
assert sig(steps_per_second, 2) == "58"
assert 50 <= min(hopper_rates) and max(hopper_rates) <= 85  # "between 50 and 85"

# %% [markdown]
# **The report, on the shipped SAC runs alone.** To show what the report computes, here it is
# on the five SAC seeds of notebook 06's Hopper sweep (`hopper_critics`, two critics): 20 000
# steps and 128 × 128 networks, so early training, and SAC alone; this is not the comparison.

# %%
last_three = (15000, 17500, 20000)
sac_scores = mean_of_evals(hopper, hopper_runs, "mean_return", last_three)
value, low, high = iqm_interval(sac_scores)
print("per seed, mean return over the last three evaluations:", np.round(sac_scores, 1).tolist())
print(f"mean {sig(sac_scores.mean())} | IQM {sig(value)} [{sig(low)}, {sig(high)}] (95 %)")

# %%
assert len(sac_scores) == 5 and low <= value <= high
assert abs(iqm(sac_scores) - np.sort(sac_scores)[1:4].mean()) < 1e-9  # IQM of 5 = middle 3

# %% [markdown]
# With five runs the IQM is the mean of the middle three: the best and the worst seed do not
# count, so one run that diverged or got lucky moves it less than it moves the mean. It is the
# aggregate that rliable reports (rliable 1.2, `metrics.aggregate_iqm`, a 25 % trimmed mean; the
# library of Agarwal et al. 2021, "Deep Reinforcement Learning at the Edge of the Statistical
# Precipice"), with intervals from its stratified bootstrap. With five seeds the interval is
# wide, and a comparison between algorithms needs the interval of the difference, which the
# report prints.

# %% [markdown]
# ## 3. The slides' framing
#
# ### 3.1 Exploration by add-ons
#
# The slides open with "hard" RL: the optimal policy of an MDP is greedy,
# $\pi^*(s) = \arg\max_a Q^*(s, a)$, so exploration has to be added from outside: ε-greedy or a
# softmax over Q-values in DQN, noise added to a deterministic action in DDPG, and stochastic
# policies that become deterministic over time in A3C and PPO. Each add-on is a rule about how
# much to explore that the objective knows nothing about. Maximum-entropy RL puts the rule
# into the objective: $\alpha\,\mathcal H(\pi(\cdot\mid s))$ is rewarded like the reward, and
# with the automatic temperature its size is learned against a target entropy (notebook 03).
# The add-ons, on one state with four discrete actions:

# %%
q = np.array([1.0, 0.9, 0.2, -0.5])  # Q(s, a) of four actions
epsilon, temperature = 0.1, 0.2
eps_greedy = np.full(4, epsilon / 4) + (1 - epsilon) * (q == q.max())
softmax = np.exp(q / temperature) / np.exp(q / temperature).sum()
print("Q(s, a):             ", q)
print("ε-greedy (ε = 0.1):  ", np.round(eps_greedy, 3))
print("softmax (τ = 0.2):   ", np.round(softmax, 3))
print("greedy (exploit only):", (q == q.max()).astype(float))

# %%
assert abs(eps_greedy[1] - eps_greedy[3]) < 1e-12  # ε-greedy: the runner-up = the worst action
assert softmax[1] > 10 * softmax[3]  # softmax: ranks the non-greedy actions by their value

# %% [markdown]
# ε-greedy spreads its exploration evenly over the non-greedy actions, however bad (the
# runner-up gets the same 0.025 as the worst); the softmax ranks them by value. The soft-optimal
# policy of maximum-entropy RL *is* such a softmax, with $\alpha$ as its temperature (notebook
# 02). In continuous actions neither is available as such: DDPG explores around one action, a
# unimodal cloud, which is the slides' argument for learning the spread instead.
#
# ### 3.2 Varied behaviour when the agent cannot see everything
#
# The slides' second argument: the greedy policy is optimal for an MDP, "not obligatorily for a
# POMDP". Chess is their example: the opponent is part of the environment you do not observe,
# and a player who always plays the same opening is adapted to and beaten; "variety in playing
# is beneficial". The smallest exact case is Sutton and Barto's *short corridor with switched
# actions* (Reinforcement Learning: An Introduction, 2nd ed., Example 13.1): three states that
# look the same to the agent, reward −1 a step; `right` moves right in the first and third state
# and left in the second. A policy that sees no state picks `right` with one probability $p$
# everywhere.


# %%
def corridor_value(p_right):
    # Expected return from the start of the short corridor (S&B Example 13.1), exactly: solve
    # v = −1 + P v for the three non-terminal states (state 2 swaps the actions' effects).
    p, q_ = p_right, 1 - p_right
    P = np.array([[q_, p, 0.0], [p, 0.0, q_], [0.0, q_, 0.0]])  # state 3 --right--> goal
    return np.linalg.solve(np.eye(3) - P, -np.ones(3))[0]


grid = np.linspace(0.01, 0.99, 981)
values = np.array([corridor_value(p) for p in grid])
best = grid[values.argmax()]
print(f"best p(right) = {best:.2f}: value {values.max():.2f}")
print(f"p(right) = 0.99: {corridor_value(0.99):.1f}; p(right) = 0.01: {corridor_value(0.01):.1f}")
fig, ax = plt.subplots(figsize=(6, 3))
ax.plot(grid, values)
ax.axvline(best, color="k", ls=":", lw=0.8)
ax.set(xlabel="probability of 'right' in every state", ylabel="expected return", ylim=(-100, 0))
ax.set_title("short corridor: the best memoryless policy is stochastic")
ax.grid(alpha=0.3)
plt.show()

# %%
assert 0.55 < best < 0.62 and -11.7 < values.max() < -11.6  # S&B: p ≈ 0.59, value ≈ −11.6
assert corridor_value(0.99) < 5 * values.max()  # near-deterministic policies are far worse

# %% [markdown]
# The best memoryless policy plays `right` with probability about 0.59 and expects −11.66;
# either deterministic policy never reaches the goal (its value tends to $-\infty$). Variety
# here is not a hedge against an opponent but the only way to get through states the agent
# cannot tell apart. This is an argument for stochastic policies, not yet for maximum entropy:
# the best $p$ is a specific number, not the most random one. SAC's entropy bonus is what keeps
# a stochastic policy from collapsing before such a mixture has been found.
#
# ### 3.3 Soft Q-learning: an energy-based policy and its partition function
#
# Soft Q-learning (Haarnoja, Tang, Abbeel and Levine 2017, "Reinforcement Learning with Deep
# Energy-Based Policies", arXiv:1702.08165, Sections 2 and 3) takes the soft-optimal policy
# literally: $\pi(a\mid s) = \exp\big((Q(s,a) - V(s))/\alpha\big)$, a Boltzmann distribution
# whose **energy** is $\mathcal E(s, a) = -Q(s, a)/\alpha$ (the slides: "see restricted
# Boltzmann machines"). Its normaliser is the **partition function**
# $Z(s) = \int \exp(Q(s,a)/\alpha)\,da$, and the soft value is its logarithm,
# $V(s) = \alpha\log Z(s)$. With continuous actions $Z$ is an integral no network computes, so
# soft Q-learning estimates $V$ by importance sampling and trains a separate sampling network
# (Section 3.3; notebook 01 §5). SAC avoids $Z$ altogether: its actor minimises
# $\mathrm{KL}(\pi\,\Vert\,\exp(Q/\alpha)/Z)$, in which $\log Z$ is a constant of the policy and
# drops out of the gradient. On a finite action set everything is exact:

# %%
alpha = 0.2
log_z = np.log(np.exp(q / alpha).sum())  # the partition function, in logs
boltzmann = np.exp(q / alpha - log_z)  # π(a) = exp((Q(a) − V)/α) with V = α log Z
soft_value = alpha * log_z
expected = (boltzmann * (q - alpha * np.log(boltzmann))).sum()  # E_π[Q − α log π]
print(f"α log Z = {soft_value:.6f}   E_π[Q − α log π] = {expected:.6f}   max Q = {q.max()}")

# %%
assert abs(soft_value - expected) < 1e-12  # V = α log Z is the soft value of the Boltzmann π
assert soft_value > q.max()  # the soft value exceeds the best Q: the entropy bonus

# %% [markdown]
# ### 3.4 Reparameterisation is the VAE trick
#
# The slides note that $a = \mu_\theta(s) + \sigma_\theta(s)\,\xi$, $\xi\sim\mathcal N(0, 1)$, is
# "the same reparametrization trick used in variational autoencoders". Kingma and Welling
# (2013, "Auto-Encoding Variational Bayes", arXiv:1312.6114, Section 2.4) write a sample of the
# encoder's $q_\phi(z\mid x)$ as a differentiable function $z = g_\phi(\epsilon, x)$ of noise
# $\epsilon$ that does not depend on $\phi$, so that a Monte-Carlo estimate of
# $\mathbb E_{q_\phi}[f(z)]$ can be differentiated through the sample. SAC's actor loss
# $\mathbb E_{\xi}[\alpha\log\pi(f_\phi(\xi; s)\mid s) - Q(s, f_\phi(\xi; s))]$ is the same
# construction with the critic in the role of the decoder's log-likelihood: the gradient
# reaches $\phi$ through the action. Notebook 01 §2 measures how much less noisy it is than the
# score-function estimator that REINFORCE and PPO use.
#
# ### 3.5 Bounded actions: the squashed Gaussian and the Beta policy
#
# A Gaussian puts mass outside any box of actions. Clipping the sample to the bounds, as
# Stable-Baselines3's PPO does before it steps the environment (`np.clip` in `collect_rollouts`),
# makes the log-probability used in the gradient that of a distribution the environment never
# sees. The slides point to **Beta** policies (Chou,
# Maturana and Scherer 2017, "Improving Stochastic Policy Gradients in Continuous Control with
# Deep Reinforcement Learning using the Beta Distribution", ICML): a Beta distribution lives on
# $[0, 1]$, so rescaled to the bounds it needs no clipping, and its log-density changes only by
# the constant $-\log(\text{high} - \text{low})$ per dimension. SAC's answer is the squashed
# Gaussian, $a = \tanh(u)$, with the $\log(1 - \tanh^2 u)$ correction (notebook 01 §3.2), which
# keeps the reparameterised sample that its actor loss needs. Both cannot exceed the maximum
# entropy of the box, $\log 2$ per dimension on $[-1, 1]$, which the uniform $\mathrm{Beta}(1,1)$
# reaches:

# %%
beta = torch.distributions.Beta(torch.tensor([1.0, 2.0, 5.0]), torch.tensor([1.0, 2.0, 5.0]))
entropy_on_box = beta.entropy() + math.log(2.0)  # rescaled from [0, 1] to [−1, 1]
print("Beta(k, k) for k = 1, 2, 5, entropy on [−1, 1] (nats):", np.round(entropy_on_box.numpy(), 3))
print(f"log 2 = {math.log(2):.3f}; reparameterised sample available: {beta.has_rsample}")

# %%
assert abs(float(entropy_on_box[0]) - math.log(2)) < 1e-6  # Beta(1, 1) is the uniform
assert bool(torch.all(entropy_on_box[1:] < math.log(2)))  # every other Beta is below it
assert beta.has_rsample  # torch samples Beta with a reparameterised (implicit) gradient

# %% [markdown]
# torch's `Beta` (torch 2.13, `torch/distributions/beta.py`, via the Dirichlet's implicit
# reparameterisation) has `rsample`, so a Beta actor could be trained with SAC's loss too. The
# course keeps the squashed Gaussian, as Stable-Baselines3's SAC does (notebook 01 §4).

# %% [markdown]
# ## 4. The maze: where the course differs from the maze document
#
# The maze document trains SAC on `PointMaze_UMaze-v3` and its goal is a *moving* target in a
# sparse-reward maze. Notebook 04 does the same task with four differences; each is a choice,
# and each is stated here with what the course does.
#
# * **The success radius.** The document counts the goal reached "when the Euclidean distance is
#   less than 0.5 m" (its Section 4.1.3). The environment's own radius is 0.45: the sparse
#   reward is `distance <= 0.45` and `info["success"]` uses the same test
#   (gymnasium-robotics, read below from the installed source). The course keeps the
#   environment's radius, so that the reward, the success rate and HER's relabelled rewards
#   (`compute_reward`) are one and the same test; a 0.5 m radius would need a wrapper that
#   rewrites all three.
# * **The continuing task.** PointMaze's default is `continuing_task=True`: reaching the goal
#   does not end the episode, which runs its 300 steps. The document speaks of reaching the goal
#   as the event that earns the reward and does not say whether the episode then stops. The
#   course keeps the default, and notebook 04 says so.
# * **The per-step reward at the goal.** Because the task continues, the reward is 1 for *every*
#   step that ends within the radius, not once per episode; a return counts steps spent at the
#   goal. "Success" (the goal touched at least once) is therefore the course's measure, not the
#   return.
# * **Updates during the warm-up.** The document trains the actor and the critic during its
#   random warm-up ("the Actor neural network is being trained but is not yet used to select
#   actions", Section 5). minisac does not: the first update comes at the first step with
#   `step >= learning_starts` and a full batch (`minisac/train.py`, `_learn`). Updating during
#   the warm-up fits the networks to random-policy data for longer; not updating keeps one
#   update per step after the warm-up and none before, as Stable-Baselines3 does (its
#   `learning_starts`).
#
# Notebook 04 §6 only *evaluates* its agent on the moving target (`reset_target=True`), after
# training it on fixed goals; section 4.1 below trains agents on the moving target.

# %%
register_robotics()  # imports gymnasium_robotics once, without its notice about other envs
maze_source = inspect.getsource(
    importlib.import_module("gymnasium_robotics.envs.maze.maze_v4").MazeEnv.compute_reward
)
point_init = inspect.signature(
    importlib.import_module("gymnasium_robotics.envs.maze.point_maze").PointMazeEnv.__init__
)
defaults = {k: point_init.parameters[k].default for k in ("reward_type", "continuing_task")}
print("gymnasium-robotics", importlib.metadata.version("gymnasium-robotics"))
radius_lines = [line.strip() for line in maze_source.splitlines() if "0.45" in line]
print("MazeEnv.compute_reward, sparse branch:", radius_lines)
print("PointMazeEnv defaults:", defaults)
env = make_env("PointMaze_UMaze-v3")
obs, _ = env.reset(seed=0)
goal = obs[6:8]
on_goal = env.unwrapped.compute_reward(goal + np.array([0.44, 0.0]), goal, {})
off_goal = env.unwrapped.compute_reward(goal + np.array([0.46, 0.0]), goal, {})
print(f"reward 0.44 from the goal: {on_goal}; 0.46 from it: {off_goal}")
print("episode length:", env.spec.max_episode_steps)
env.close()

# %%
assert importlib.metadata.version("gymnasium-robotics") == "1.4.2"
assert "(distance <= 0.45)" in maze_source  # the environment's own radius, 0.45
assert defaults == {"reward_type": "sparse", "continuing_task": True}
assert (on_goal, off_goal) == (1.0, 0.0) and env.spec.max_episode_steps == 300

# %% [markdown]
# ### 4.1 The moving target, trained
#
# The maze document's agent learns to reach a *moving* target. Two sweeps compare training on
# it with training on fixed goals, on `PointMaze_UMaze-v3` without HER, at one set of settings
# (notebook 06, section 1.6: automatic temperature, 128 × 128 networks, 1000 random steps, 5
# seeds, 20 000 steps):
#
# * **fixed goals**: `pointmaze_tau`'s τ = 0.005 runs (notebook 06, section 2.2), trained on the
#   default task, where the goal stays put and every step within its radius pays 1;
# * **moving goal**: `pointmaze_moving_target`, the same settings with
#   `env_kwargs = {continuing_task = true, reset_target = true}`, where a new goal is drawn each
#   time the ball reaches the current one, so reaching a goal pays 1 once.
#
# Two scores. **Fixed task**: the success rate (the goal reached within 300 steps, 20
# deterministic episodes) averaged over the evaluations at 15 000, 17 500 and 20 000 steps; the
# moving sweep's own evaluations measure the same thing, because until the first goal is reached
# the two tasks are one and the same (checked below). **Moving task**: goals reached in a
# 1000-step episode with the goal moving, 20 deterministic episodes of each run's final agent,
# from `python -m minisac evaluate-sweep` (its command is in each sweep's
# `evaluate_moving.COMMAND.txt`). A run's return on the moving task counts its goals: the reward
# is computed before the goal moves, and the new goal is drawn more than 0.45 away.

# %%
FIXED_SWEEP = RESULTS / "sweeps" / "pointmaze_tau"
MOVING_SWEEP = RESULTS / "sweeps" / "pointmaze_moving_target"
TRAINED_ON = {  # label -> (sweep folder, run names)
    "fixed goals": (FIXED_SWEEP, select_runs(finished_runs(FIXED_SWEEP), tau=0.005)),
    "moving goal": (MOVING_SWEEP, finished_runs(MOVING_SWEEP)),
}
moving_spec = (MOVING_SWEEP / "spec.toml").read_text()
assert "continuing_task = true, reset_target = true" in moving_spec
for folder in (FIXED_SWEEP, MOVING_SWEEP):
    print((folder / "evaluate_moving.COMMAND.txt").read_text().strip().split("  ", 2)[2])


def evaluation_csv(folder, name):
    # {run name: row} of a sweep's evaluate_NAME.csv (python -m minisac evaluate-sweep)
    with (folder / f"evaluate_{name}.csv").open() as f:
        return {
            row["run"]: {k: float(v) for k, v in row.items() if k != "run"}
            for row in csv.DictReader(f)
        }


LATE = (15000, 17500, 20000)
fixed_task = {
    k: mean_of_evals(d, names, "success_rate", LATE) for k, (d, names) in TRAINED_ON.items()
}
goals = {
    k: np.array([evaluation_csv(d, "moving")[n]["mean_return"] for n in names])
    for k, (d, names) in TRAINED_ON.items()
}
rewarded = {  # transitions with reward 1 that each run's replay buffer received in training
    k: np.array([read_csv(d / n / "progress.csv")["episode_return"].sum() for n in names])
    for k, (d, names) in TRAINED_ON.items()
}
fixed_minus_moving = {
    "fixed task": difference_interval(fixed_task["fixed goals"], fixed_task["moving goal"]),
    "moving task": difference_interval(goals["fixed goals"], goals["moving goal"]),
}


def interval_text(ci, digits=2):
    mean, low, high = ci
    return f"{sig(mean, digits)} [{sig(low, digits)}, {sig(high, digits)}]"


print("per seed, then mean [95 % bootstrap interval over 5 seeds]")
for k in TRAINED_ON:
    print(f"trained on {k}:")
    print(f"  fixed task, success at 15k-20k: {np.round(fixed_task[k], 3).tolist()}  "
          f"{interval_text(bootstrap_interval(fixed_task[k]))}")  # fmt: skip
    print(f"  moving task, goals in 1000 steps: {np.round(goals[k], 2).tolist()}  "
          f"{interval_text(bootstrap_interval(goals[k]))}")  # fmt: skip
    print(f"  rewarded transitions in training: {rewarded[k].astype(int).tolist()}")
for task, ci in fixed_minus_moving.items():
    print(f"fixed goals minus moving goal, {task}: {interval_text(ci)}")

# %%
fig, ax = plt.subplots(figsize=(7, 3.6))
for i, (k, (d, names)) in enumerate(TRAINED_ON.items()):
    for j, name in enumerate(names):
        e = read_csv(d / name / "eval.csv")
        ax.plot(e["step"], e["success_rate"], "o-", ms=3, color=f"C{i}", alpha=0.7,
                label=f"trained on {k}" if j == 0 else None)  # fmt: skip
ax.set(xlabel="environment step", ylabel="success rate, fixed task (20 episodes)",
       title="PointMaze_UMaze-v3, no HER: one line per seed")  # fmt: skip
ax.set_ylim(-0.05, 1.05)
ax.grid(alpha=0.3)
ax.legend(fontsize=8)
plt.show()

# %%
# The two tasks agree until the first goal is reached: the moving sweep's final evaluation in
# its own eval.csv equals its agents' success on the fixed task (evaluate_fixed.csv, the same
# reset seeds), run for run.
moving_on_fixed = evaluation_csv(MOVING_SWEEP, "fixed")
for name in TRAINED_ON["moving goal"][1]:
    last = read_csv(MOVING_SWEEP / name / "eval.csv")["success_rate"][-1]
    assert moving_on_fixed[name]["success_rate"] == last
# Live, on this machine, in one 1000-step episode of one agent on the moving task: the return
# is the number of times the goal moved (exact here, whatever the CPU: both are counted in the
# same rollout).
agent, _ = load_agent(MOVING_SWEEP / TRAINED_ON["moving goal"][1][0])
moving_env = make_env("PointMaze_UMaze-v3", continuing_task=True, reset_target=True,
                      max_episode_steps=1000)  # fmt: skip
bounds = ActionBounds.from_space(moving_env.action_space)
obs, _ = moving_env.reset(seed=100_000)
episode_return, goal_moves, done = 0.0, 0, False
while not done:
    next_obs, reward, terminated, truncated, _ = moving_env.step(
        bounds.to_env(agent.act(obs, deterministic=True))
    )
    episode_return += reward
    goal_moves += not np.array_equal(next_obs[6:8], obs[6:8])
    obs, done = next_obs, terminated or truncated
moving_env.close()
assert episode_return == goal_moves
# What the text below says of the shipped runs.
assert all(len(names) == 5 for _, names in TRAINED_ON.values())  # "5 seeds"
assert all(separates(ci) and ci[0] > 0 for ci in fixed_minus_moving.values())  # both separated
assert fixed_task["moving goal"].max() > fixed_task["fixed goals"].min()  # seeds overlap
assert goals["moving goal"].max() > goals["fixed goals"].min()  # seeds overlap
assert rewarded["moving goal"].max() < 50 < 1000 < rewarded["fixed goals"].min()
display(
    Markdown(
        "**Trained on the moving goal, the agents did worse on both tasks.** On the fixed task "
        f"the fixed-goal agents' success at 15 000–20 000 steps is higher by "
        f"{interval_text(fixed_minus_moving['fixed task'])}, and on the moving task itself they "
        f"reach more goals in 1000 steps, by {interval_text(fixed_minus_moving['moving task'])} "
        "(95 % bootstrap intervals of the difference of means over 5 seeds each). Both intervals "
        "exclude 0, so at this budget five seeds separate the two ways of training; the seeds "
        "overlap (the best moving-goal run beats the worst fixed-goal run on each score), so the "
        "separation is one of means, not of every run. The likely reason is in the reward the "
        "buffers received: the fixed-goal runs stored between "
        f"{int(rewarded['fixed goals'].min())} and {int(rewarded['fixed goals'].max())} "
        "transitions with reward 1, because each step at the goal pays; the moving-goal runs "
        f"stored between {int(rewarded['moving goal'].min())} and "
        f"{int(rewarded['moving goal'].max())}, one per goal reached. Without HER these are the "
        "only transitions whose reward is not 0. That reading is consistent with the counts, not "
        "tested by them: no shipped run changes the count alone (the moving goal with HER, which "
        "relabels stored transitions with goals the ball did reach, would be one). Notebook 04 "
        "trains on fixed goals, with HER, and tests on the moving goal afterwards (its section "
        "6)."
    )
)

# %% [markdown]
# ## 5. HumanoidStandup: training returns against test returns
#
# The run document trains SAC on `HumanoidStandup-v2` and observes that "the reward of the
# training episodes tends to be higher and higher-variance compared to the test episodes",
# because training uses the stochastic policy and testing the deterministic one. The shipped
# run (notebook 05) logs both: one training episode of the stochastic policy per 1000 steps in
# `progress.csv`, and every 10 000 steps an evaluation of 5 deterministic episodes in
# `eval.csv`.
#
# **How it is measured.** At each evaluation step $s$ from 20 000 to 290 000 (28 points), take
# the 10 training episodes that end in $(s - 5000, s + 5000]$, centred on the evaluation so
# that learning during the window does not favour either side; the first evaluation is left out
# (its window holds the random warm-up) and the last (its window would run past the end). Per
# point: the training mean minus the test mean ("higher"), and the log of the training
# standard deviation over the test standard deviation ("noisier"; both with ddof = 1). Each is
# averaged over the 28 points, with a 95 % percentile bootstrap interval over the points
# (20 000 resamples, seeded). **Rule:** the finding holds if the interval lies above 0, it is
# reversed if the interval lies below 0, and the data cannot tell otherwise.

# %%
progress = read_csv(RESULTS / "humanoidstandup_sac_s0" / "progress.csv")
evals = read_csv(RESULTS / "humanoidstandup_sac_s0" / "eval.csv")
EVAL_EPISODES = 5  # config.json: eval_episodes
points = evals["step"][1:-1]  # 20 000 ... 290 000
rows = []
for s in points:
    window = (progress["step"] > s - 5000) & (progress["step"] <= s + 5000)
    train_returns = progress["episode_return"][window]
    k = int(np.flatnonzero(evals["step"] == s)[0])
    test_sd = evals["std_return"][k] * math.sqrt(EVAL_EPISODES / (EVAL_EPISODES - 1))  # ddof=1
    train_sd = train_returns.std(ddof=1)
    rows.append(
        (len(train_returns), train_returns.mean(), train_sd, evals["mean_return"][k], test_sd)
    )
rows = np.array(rows)
higher = rows[:, 1] - rows[:, 3]  # training mean − test mean, per point
noisier = np.log(rows[:, 2] / rows[:, 4])  # log(training sd / test sd), per point


def point_bootstrap(values, reps=20_000, seed=0, block=1):
    # 95 % percentile interval of the mean over points; block > 1 resamples runs of `block`
    # consecutive points (a moving-block bootstrap), for points that are not independent.
    rng = np.random.default_rng(seed)
    n = len(values)
    starts = rng.integers(0, n - block + 1, size=(reps, math.ceil(n / block)))
    picks = (starts[:, :, None] + np.arange(block)).reshape(reps, -1)[:, :n]
    return tuple(np.percentile(values[picks].mean(axis=1), [2.5, 97.5]))


def verdict(interval):
    low, high = interval
    return "holds" if low > 0 else "reversed" if high < 0 else "cannot tell"


higher_ci, noisier_ci = point_bootstrap(higher), point_bootstrap(noisier)
higher_ci4, noisier_ci4 = point_bootstrap(higher, block=4), point_bootstrap(noisier, block=4)
print(
    f"{len(points)} points, {int(rows[:, 0].min())}-{int(rows[:, 0].max())} training episodes each"
)
print(
    f"training − test mean: {sig(higher.mean())} [{sig(higher_ci[0])}, {sig(higher_ci[1])}]"
    f" -> 'higher' {verdict(higher_ci)}; training above test at {(higher > 0).sum()} of "
    f"{len(higher)} points"
)
ratio, ratio_ci = np.exp(noisier.mean()), np.exp(noisier_ci)
print(
    f"training sd / test sd (geometric mean): {sig(ratio, 2)} [{sig(ratio_ci[0], 2)}, "
    f"{sig(ratio_ci[1], 2)}] -> 'noisier' {verdict(noisier_ci)}"
)
print(
    f"blocks of 4 points: higher [{sig(higher_ci4[0])}, {sig(higher_ci4[1])}] -> "
    f"{verdict(higher_ci4)}; noisier [{sig(math.exp(noisier_ci4[0]), 2)}, "
    f"{sig(math.exp(noisier_ci4[1]), 2)}] -> {verdict(noisier_ci4)}"
)
print(f"lag-1 correlation of the differences: {np.corrcoef(higher[:-1], higher[1:])[0, 1]:.2f}")

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 3.6))
ax1.plot(points, rows[:, 1], "o-", ms=3, label="training (stochastic), mean of 10 episodes")
ax1.plot(points, rows[:, 3], "s-", ms=3, label="test (deterministic), mean of 5 episodes")
ax1.set(xlabel="environment step", ylabel="episode return", title="means around each evaluation")
ax1.legend(fontsize=8)
ax2.semilogy(points, rows[:, 2], "o-", ms=3, label="training sd")
ax2.semilogy(points, rows[:, 4], "s-", ms=3, label="test sd")
ax2.set(xlabel="environment step", ylabel="standard deviation (log scale)", title="spreads")
ax2.legend(fontsize=8)
for ax in (ax1, ax2):
    ax.grid(alpha=0.3)
plt.show()

# %%
assert len(points) == 28 and np.all(rows[:, 0] == 10)  # "28 points", "10 training episodes"
assert verdict(higher_ci) == "reversed" and verdict(higher_ci4) == "cannot tell"
assert verdict(noisier_ci) == "holds" and verdict(noisier_ci4) == "holds"
assert sig(ratio, 2) == "2.5" and (higher > 0).sum() == 8  # numbers quoted below
test_level = rows[:, 3].mean()  # the mean test return over the points
assert 0 < higher_ci4[1] < 0.005 * test_level  # "a fraction of a percent" above 0
display(
    Markdown(
        f"**Noisier: holds.** The training episodes' spread is {sig(ratio, 2)} times the test "
        f"episodes' (geometric mean over the points; 95 % interval {sig(ratio_ci[0], 2)} to "
        f"{sig(ratio_ci[1], 2)}), and the interval stays above 1 when the points are resampled "
        "in blocks of four. Not all of that spread need be the noise in the policy's actions: "
        "the ten training episodes are played by ten slightly different policies (the weights "
        "change at every step), while the five test episodes share one frozen policy.\n\n"
        f"**Higher: does not hold on this run.** The training mean is *below* the test mean on "
        f"average, by {sig(-higher.mean())} (interval {sig(-higher_ci[1])} to "
        f"{sig(-higher_ci[0])}), and above it at only {(higher > 0).sum()} of {len(higher)} "
        "points. Treating the points as independent, the interval excludes 0: by the rule, the "
        "finding is reversed. Resampled in blocks of four, the interval reaches "
        f"{sig(higher_ci4[1])} above 0, {sig(100 * higher_ci4[1] / test_level, 1)} % of the mean "
        "test return. So neither interval leaves room for training returns that are higher by "
        "more than a fraction of a percent, and whether they are lower the data say only "
        "weakly. The run document's reason, the stochastic policy, accounts for a larger "
        "*spread*; it predicts no sign for the *mean*. One run and one seed: another seed, or the "
        "document's v2 task, may differ."
    )
)

# %% [markdown]
# ### What v2 → v5 changed
#
# The run document used `HumanoidStandup-v2` (mujoco-py); the course uses `HumanoidStandup-v5`
# (the `mujoco` bindings). The installed Gymnasium's own "Version History" (the docstring of
# `gymnasium/envs/mujoco/humanoidstandup_v5.py`, printed below) lists the changes. For a
# comparison of returns the ones that matter: **v5 drops observation entries that are always
# zero** (the `cinert`, `cvel` and `cfrc_ext` of the world body and the root's
# `qfrc_actuator`), so its observation has 348 numbers instead of v4's 376; v4 moved from
# mujoco-py to the `mujoco` bindings (different simulator releases can change trajectories);
# v5 makes the reward's weights arguments whose defaults are "effectively the same as in v4",
# and v5's `reset` returns a non-empty `info`. The task, the 17 torques in $[-0.4, 0.4]$ and
# the 1000-step episodes are unchanged, so the returns are of the same kind, but no published
# v2 curve is a v5 baseline.

# %%
standup_v5 = importlib.import_module("gymnasium.envs.mujoco.humanoidstandup_v5")
history = standup_v5.HumanoidStandupEnv.__doc__.split("## Version History")[1]
print("gymnasium", importlib.metadata.version("gymnasium"), "- humanoidstandup_v5.py:")
for line in history.strip().splitlines():
    if any(word in line for word in ("v5:", "v4:", "v2:", "Excluded", "effectively", "reset()")):
        print(textwrap.fill(line.strip(), 100, initial_indent="  ", subsequent_indent="      "))
v5 = gym.make("HumanoidStandup-v5")
with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)  # "v4 is out of date": we know
    v4 = gym.make("HumanoidStandup-v4")
print("observation sizes: v4", v4.observation_space.shape[0], "| v5", v5.observation_space.shape[0])
print("actions:", v5.action_space, "| episode length:", v5.spec.max_episode_steps)
v4.close()
v5.close()

# %%
assert importlib.metadata.version("gymnasium") == "1.4.0"
assert (v4.observation_space.shape[0], v5.observation_space.shape[0]) == (376, 348)
assert "effectively the same as in `v4`" in history and "Excluded the `cinert`" in history

# %% [markdown]
# ### Blocks of 50 steps against one update per step
#
# The first of the run document's "additional design choices" (its section before Tests):
# "environment interaction steps and training steps were alternated in batches of 50 steps
# each rather that as individual steps", which keeps one update per environment step on
# average. minisac's `update_every` does the
# same: `--update-every 50` collects 50 steps, then makes 50 updates (`docs/cli.md`; it is
# Stable-Baselines3's `train_freq=50, gradient_steps=50`). The shipped sweep
# `sweeps/humanoidstandup_update_every.toml` trains both schedules, 5 seeds each, with 64 × 64
# networks for 20 000 steps, the first 5 000 of them random warm-up, as two populations
# (`python -m minisac sweep sweeps/humanoidstandup_update_every.toml --workers 2 --population on`).
# That budget is far below the 300 000 steps of notebook 05's run: it asks only whether the schedule
# changes early learning when the number of updates is the same.
#
# **How it is measured.** Per seed, the mean of its deterministic evaluations (5 episodes each)
# at 15 000 and 20 000 steps. Then the difference of the two schedules' means over seeds, blocks
# minus one-per-step, with a 95 % percentile bootstrap interval that resamples each schedule's
# seeds independently (`minisac.analysis.difference_interval`, 20 000 resamples, seeded).
# **Rule:** as in section 5: the blocks help if the interval lies above 0, hurt if it lies
# below 0, and the data cannot tell otherwise.

# %%
UTD = RESULTS / "sweeps" / "humanoidstandup_update_every"
utd_runs = finished_runs(UTD)
LATE = [15_000, 20_000]
by_schedule = {k: select_runs(utd_runs, update_every=k) for k in (1, 50)}
late_means = {k: mean_of_evals(UTD, names, "mean_return", LATE) for k, names in by_schedule.items()}
updates_made = {
    k: [int(read_csv(UTD / name / "progress.csv")["updates"][-1]) for name in names]
    for k, names in by_schedule.items()
}
blocks_minus_steps = difference_interval(late_means[50], late_means[1])
BLOCKS_WORDS = {"holds": "blocks higher", "reversed": "blocks lower", "cannot tell": "cannot tell"}
for k in (1, 50):
    print(
        f"update_every={k:>2}: {len(by_schedule[k])} seeds, {updates_made[k][0]} updates each, "
        f"late mean return {sig(late_means[k].mean())} (seeds {sig(late_means[k].min())} to "
        f"{sig(late_means[k].max())})"
    )
diff, low, high = blocks_minus_steps
print(
    f"blocks − one per step: {sig(diff)} [{sig(low)}, {sig(high)}] -> "
    f"{BLOCKS_WORDS[verdict((low, high))]}"
)

fig, ax = plt.subplots(figsize=(7, 3.6))
for k, style in ((1, "-"), (50, "--")):
    for i, name in enumerate(by_schedule[k]):
        evals_k = read_csv(UTD / name / "eval.csv")
        label = f"update_every={k}" if i == 0 else None
        ax.plot(evals_k["step"], evals_k["mean_return"], style, color=f"C{k // 50}", label=label)
ax.set(xlabel="environment step", ylabel="test return (5 episodes)",
       title="HumanoidStandup-v5, 64×64, one line per seed")  # fmt: skip
ax.legend(fontsize=8)
ax.grid(alpha=0.3)
plt.show()

# %% [markdown]
# Two checks on that rule. With 5 seeds the percentile bootstrap interval is, if anything, too
# narrow (`minisac.analysis.bootstrap_interval` says why), so the same difference also gets an
# **exact permutation test**: under "the schedule makes no difference" the 10 runs' labels are
# exchangeable, and the p-value is the share of all 252 ways to split them into two groups of 5
# whose difference of means is at least as far from 0 as the one observed. And the interval is
# recomputed from the last evaluation alone.


# %%
def permutation_p_value(a, b):
    # two-sided exact permutation test of mean(a) - mean(b): every split of the pooled runs
    pooled = np.concatenate([a, b])
    observed = abs(a.mean() - b.mean())
    splits = list(itertools.combinations(range(len(pooled)), len(a)))
    extreme = 0
    for chosen in splits:
        in_a = np.isin(np.arange(len(pooled)), chosen)
        extreme += abs(pooled[in_a].mean() - pooled[~in_a].mean()) >= observed - 1e-9
    return extreme / len(splits), len(splits)


p_two_sided, n_splits = permutation_p_value(late_means[50], late_means[1])
last_only = {
    k: mean_of_evals(UTD, names, "mean_return", [20_000]) for k, names in by_schedule.items()
}
last_diff = difference_interval(last_only[50], last_only[1])
print(f"exact permutation test, {n_splits} splits: two-sided p = {p_two_sided:.3f}")
print(
    f"last evaluation only: {sig(last_diff[0])} [{sig(last_diff[1])}, {sig(last_diff[2])}] -> "
    f"{BLOCKS_WORDS[verdict(last_diff[1:])]}"
)

# %%
assert sorted(len(names) for names in by_schedule.values()) == [5, 5]
assert set(updates_made[1]) == {15_001} and set(updates_made[50]) == {15_050}  # within a block
BLOCKS_VERDICT = verdict(blocks_minus_steps[1:])  # "reversed": the blocks' interval is below 0
assert BLOCKS_VERDICT == "reversed" and verdict(last_diff[1:]) == "cannot tell"
assert n_splits == 252 and 0.05 < p_two_sided < 0.1 and f"{p_two_sided:.3f}" == "0.071"
display(
    Markdown(
        f"**Blocks of 50: lower on this budget by the rule, but weak evidence.** With the same "
        f"number of updates (15 001 against 15 050), the blocks' late test return is "
        f"{sig(-diff)} below one update per step on average over 5 seeds, with a 95 % interval "
        f"from {sig(-high)} to {sig(-low)} below, so by the rule the blocks hurt. The checks "
        f"temper that: the exact permutation test gives a two-sided p of {p_two_sided:.3f} "
        f"({n_splits} splits), which is not below 0.05, and at the last evaluation alone the "
        f"interval ({sig(last_diff[1])} to {sig(last_diff[2])}) holds 0. So the blocks' lag "
        "early in training is a hint, not a finding; more seeds would settle it. The document "
        "gives two reasons for the blocks, batching the training and letting each version of "
        "the policy act for a while; neither is measured here beyond this test return."
    )
)


# %% [markdown]
# ## 6. Robots, and the limits of the evidence
#
# The review's case for SAC in robotics rests on two real-robot experiments of the SAC paper
# (arXiv:1812.05905), which the review reports in its Section V; the slides add a third, from
# soft Q-learning.
#
# * **The Minitaur walks after about two hours.** A small quadruped learned to walk from
#   scratch in the real world, with no simulation, in about 2 hours of training: roughly 400
#   episodes of at most 500 steps (review, Section V, and its Fig. 2). Trained on flat ground,
#   the policy then walked up and down a slope, pushed through a small wall of wooden bricks
#   and climbed small stairs without further training (review Fig. 2: training, stairs, bricks
#   and hill settings; the slides' "Real-world robotics" pages).
# * **The valve, from images and from state.** A 3-finger, 9-degree-of-freedom hand learned to
#   turn a valve to a target position from a fixed camera's RGB images in about 20 hours of real
#   time (resets and network training included), about 300 000 environment steps. Given the
#   valve's angle instead of images, it learned in 3 hours, against 7.4 hours reported for PPO
#   on the same task in earlier work (review, Section V, citing its references 20 and 27).
# * **The Lego tower.** The slides show a robot arm stacking Lego bricks that, trained with a
#   maximum-entropy policy, "learns to explore the whole state-action space" and is therefore
#   more robust to being pushed after training. The slide's source line is the Berkeley AI
#   Research blog post on *soft Q-learning* (6 October 2017): this result is soft Q-learning's,
#   SAC's predecessor, not SAC's.
#
# **The challenges the review lists** (its Section III): the **sample cost** of deep RL
# (millions of steps even for simple tasks, impractical on a real robot); **safe exploration**
# (random actions damage expensive hardware; limits such as a maximum joint velocity are one
# remedy); **wear and tear** and other changing dynamics, and outside factors such as light that
# change what the sensors report; the **sim-to-real gap** (a policy trained in an imperfect
# simulator does not transfer without further measures); and **sparse rewards and reward
# engineering** (a binary reward is rarely observed by random exploration, while a hand-designed
# one needs domain knowledge, more sensors, and invites the agent to exploit it).
#
# ### What these results show, and what they do not
#
# * **They show feasibility, not reliability.** Each robot result is reported as one training
#   run on one robot; the review gives no spread over runs and no failure rate. "SAC learned to
#   walk in 2 hours" says it can; how often it does, and how long it takes across seeds, the
#   evidence does not say. On a robot the cost of a run is the point of the experiment, and it
#   is also why there are few runs.
# * **The Minitaur's reward was built by hand.** The review notes (Sections V and VI) that the
#   reward penalised large pitch angles and extending the front legs under the robot, and that
#   no run with an unmodified reward is reported. So the two hours measure SAC *with* that
#   shaping; how much the shaping did is unknown. That is the reward-engineering challenge of
#   Section III, met by hand, not solved by the algorithm.
# * **The comparisons are few and not like for like.** On the Minitaur there is no other
#   algorithm at all. The valve's 3 h against PPO's 7.4 h compares SAC with a number from
#   earlier work on the same task (the review's reference 27), not with PPO run beside it, and
#   in wall-clock hours; it is one result against one result. The 20-hour image-based result
#   has no comparison.
# * **Robustness was tried, not measured.** The slope, bricks and stairs (and the pushed Lego
#   tower) are demonstrations on a few unseen situations, not a rate of success over a
#   distribution of perturbations; and the Lego result is soft Q-learning's.
# * **Safe exploration is left open.** The review's conclusion (Section VI) says the paper does
#   not address how the entropy bonus, which rewards random actions, interacts with safety; on
#   hardware that is the other side of "explores more widely".
# * **Sim-to-real is avoided, not solved.** Training directly on the robot removes the reality
#   gap by paying the sample cost on the robot; it works where two to twenty hours of robot
#   time are affordable.
#
# What they do support: an off-policy, entropy-regularised method learned two hard real-robot
# tasks from scratch in hours, without simulation. That is the claim; the rest needs runs that were not made.

# %% [markdown]
# ## 7. Explanatory questions
#
# Three questions on section 6, answered in prose and graded by hand against a model answer
# and a rubric (`minisac/questions/nb09_sac_in_context.toml`; release them with
# `python -m minisac.questions --notebook 09 --out DIR`, which writes the students' sheet and
# the instructors' answers and rubrics apart).

# %%
robot_questions = [e for e in load_bank().explanatory if e.notebook == "09"]
for n, e in enumerate(robot_questions, start=1):
    print(f"{n}. [{e.id}, {e.max_points:g} points] {e.prompt}\n")

# %%
assert len(robot_questions) == 3 and all(len(e.rubric) >= 4 for e in robot_questions)

# %% [markdown]
# ## Summary
#
# * TD3's target asks a target actor and smooths it with clipped noise; SAC's asks the current
#   stochastic actor and subtracts $\alpha\log\pi$; TD3's actor climbs $Q_1$, SAC's
#   $\min(Q_1, Q_2)$ and the entropy (section 1, checked in code).
# * The SAC-against-TD3/DDPG/PPO figure can be checked with `bench/sb3_baselines.py` and its
#   IQM report; the runs cost tens of core-hours and are not shipped, so the course draws no
#   conclusion from them (section 2).
# * The slides' arguments, each in a few exact lines: add-on exploration, stochastic policies
#   where states look alike, the partition function that SAC never computes, the VAE trick, and
#   the Beta policy (section 3).
# * The course's maze keeps the environment's radius (0.45), its continuing task and per-step
#   reward, and does not update during warm-up (section 4). Trained on the moving goal without
#   HER, 5 seeds did worse than 5 trained on fixed goals, on the fixed task and on the moving
#   one (section 4.1).
# * On the shipped HumanoidStandup run, training returns are noisier than test returns, as the
#   run document found, but not higher (section 5). Its schedule, 50 environment steps then 50
#   updates, trailed one update per step in 5 seeds × 20 000 steps, but the evidence is weak
#   (an exact permutation test's p is 0.071).
# * The robot results show that SAC *can* learn on real hardware in hours; one run per robot,
#   a hand-shaped reward and comparisons with other work's numbers limit what they show beyond
#   that (section 6).
