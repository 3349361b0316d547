# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 03 · Soft Bellman critics: from tables to function approximation
#
# Notebook 02 computed soft values exactly: it knew the transition tensor $P$ and solved linear
# systems. SAC knows neither. It sees **sampled transitions** $(s, a, r, s')$ from a replay
# buffer, stores $Q$ in a **neural network**, and regresses that network on a target that is
# computed from (a slowly moving copy of) the network itself. Each of these changes can go wrong
# in its own way.
#
# This notebook makes the changes one at a time on a small random MDP, where the exact answer is
# still one call to the oracle `minisac.tabular` away, so every claim ends in an `assert`:
#
# 1. a neural **critic** trained from samples for a *fixed* policy converges to the exact soft
#    $Q^\pi$;
# 2. **target networks**: Polyak averaging with $\tau = 1$ (no target network), $0.005$ and
#    $0.0005$, trading speed for stability;
# 3. **overestimation**: maximising over noisy estimates inflates values, and bootstrapping
#    compounds it; the clipped double-Q minimum counters it;
# 4. the **actor** loss, minimised by gradient steps, lands on the Boltzmann policy
#    `soft_policy_improvement` of the critic;
# 5. the **temperature** loss drives the policy's entropy to its target;
# 6. **critic and actor together**, interleaved as in SAC, reach the soft-optimal policy of
#    `soft_policy_iteration`.
# 7. the original SAC's **value network** $V_\psi$: its loss $J_V$ learns the oracle's soft value.
#
# All the learning rules come from `minisac.losses` and all networks from `minisac.nets`; the
# exercise sheet `exercises/03_soft_bellman_critics_exercises.ipynb` has you write the five losses
# yourself.

# %%
import matplotlib.pyplot as plt
import numpy as np
import torch
import torch.nn.functional as F
from scipy.optimize import brentq
from scipy.special import logsumexp

from minisac import tabular
from minisac.gridworlds import random_mdp
from minisac.losses import (
    actor_loss,
    critic_loss,
    polyak_update,
    soft_bellman_target,
    temperature_loss,
)
from minisac.nets import DiscreteTwinQ, frozen, mlp, target_copy
from minisac.portable import rounded, stable
from minisac.quiz import Question, Quiz, bank_quiz

torch.set_num_threads(1)
np.set_printoptions(precision=3, suppress=True)
plt.rcParams["figure.dpi"] = 80


def tidy(x, digits=3, spread=0.0):
    # Round for printing; adding 0.0 turns a rounded -0.0 into 0.0 so that printouts are stable.
    # For what a network learned, `spread` is its measured drift between CPUs, and an entry that
    # sits too near a rounding boundary is refused while the outputs are recorded.
    return rounded(x, digits, spread) + 0.0


# Drift between CPUs of what the small networks below learn in 1000-2000 float32 steps, measured
# with tools/portability.py --values (largest over the numeric profiles, 2026-12-16): the
# actor's logits 5.5e-5 (so its probabilities, p(1 - p) times that, at most 1.4e-5), the
# temperature's 5.9e-6, the full SAC's policy 2.1e-6. The learned policies are printed at 2
# decimals: at 3, some entry always sits within twice its spread of a rounding boundary.
ACTOR_SPREAD, TEMPERATURE_SPREAD, SAC_SPREAD = 2e-5, 2e-5, 5e-6


# %% [markdown]
# ## 0. The MDP, the policy and the exact answer
#
# A random MDP with $S = 8$ states and $A = 3$ actions (Dirichlet transition rows, Gaussian
# rewards), discount $\gamma = 0.9$ and temperature $\alpha = 0.5$. The policy $\pi$ we evaluate
# is a fixed random one. Its exact soft action values come from one linear solve,
#
# $$Q^\pi(s,a) = R(s,a) + \gamma \sum_{s'} P(s'\mid s,a)\, V^\pi(s'), \qquad
# V^\pi(s) = \sum_a \pi(a\mid s)\big[Q^\pi(s,a) - \alpha\log\pi(a\mid s)\big],$$
#
# the SAC convention of the course: the entropy of the current step is not inside $Q$.

# %%
N_STATES, N_ACTIONS, GAMMA, ALPHA = 8, 3, 0.9, 0.5
mdp = random_mdp(N_STATES, N_ACTIONS, gamma=GAMMA, seed=3)
pi_fixed = np.random.default_rng(0).dirichlet(np.ones(N_ACTIONS), size=N_STATES)  # (S, A)
Q_exact = tabular.soft_policy_evaluation(mdp, pi_fixed, ALPHA)  # (S, A)

print("pi (rows: states):")
print(tidy(pi_fixed))
print("exact soft Q^pi:")
print(tidy(Q_exact))

# %% [markdown]
# **Features and data.** The critic sees a state as a one-hot vector of length $S$. The data are
# transitions drawn the way a replay buffer full of exploratory data would supply them: $s$ and
# $a$ uniform, $s' \sim P(\cdot\mid s, a)$, $r = R(s, a)$. No state is terminal in this MDP, so
# `terminated` is always $0$ (the exercises deal with terminal and truncated transitions). Every
# call draws a fresh batch, as if the buffer were infinite; this keeps the comparison with the
# exact $Q^\pi$ clean (a finite buffer converges to the $Q$ of its empirical transition
# frequencies instead).

# %%
ONE_HOT = torch.eye(N_STATES)  # (S, S): row s is the feature vector of state s
P_CUMULATIVE = mdp.P.cumsum(axis=-1)  # (S, A, S) for inverse-CDF sampling of s'
R_TABLE = torch.tensor(mdp.R, dtype=torch.float32)  # (S, A)


def sample_transitions(mdp, batch_size, rng, P_cumulative=P_CUMULATIVE):
    # A batch of transitions with uniform (s, a), s' ~ P(.|s, a) and r = R(s, a), as tensors.
    state = rng.integers(mdp.n_states, size=batch_size)
    action = rng.integers(mdp.n_actions, size=batch_size)
    u = rng.random(batch_size)[:, None]
    next_state = np.minimum((u > P_cumulative[state, action]).sum(axis=-1), mdp.n_states - 1)
    state, action, next_state = (torch.as_tensor(x) for x in (state, action, next_state))
    return {
        "state": state,  # (B,) indices, used to look up tables
        "obs": ONE_HOT[state],  # (B, S)
        "action": action,  # (B,)
        "reward": R_TABLE[state, action],  # (B,)
        "next_state": next_state,  # (B,)
        "next_obs": ONE_HOT[next_state],  # (B, S)
        "terminated": torch.zeros(batch_size),  # (B,)
    }


def q_at(q_all, action):
    # Q_i(s_b, a_b) from q_all (n_critics, B, A) and action (B,): shape (n_critics, B).
    return q_all[:, torch.arange(action.shape[0]), action]


def q_table(critic):
    # The critic's values on every state: (n_critics, S, A) as a float64 numpy array.
    with torch.no_grad():
        return critic(ONE_HOT).double().numpy()


def max_error(critic, Q_true):
    # max over critics, states and actions of |Q_i(s, a) - Q_true(s, a)|.
    return float(np.abs(q_table(critic) - Q_true[None]).max())


batch = sample_transitions(mdp, 4, np.random.default_rng(0))
print({key: tuple(value.shape) for key, value in batch.items()})


# %% [markdown]
# ## 1. A neural critic for a fixed policy
#
# The critic is `DiscreteTwinQ`: two independent MLPs (one hidden layer of 64 ReLU units here)
# evaluated as one batched module, each with one output per action, so $Q_i(s, \cdot)$ for all
# three actions comes out of one forward pass with shape `(2, B, 3)`. With discrete actions, the
# expectation over the next action is an exact sum, and the target of `soft_bellman_target` is
#
# $$y = r + \gamma\,(1 - d)\sum_{a'} \pi(a'\mid s')\Big[\min_{i=1,2} \bar Q_i(s', a')
# - \alpha \log \pi(a'\mid s')\Big],$$
#
# where $\bar Q_i$ are the **target critics**, a Polyak average of the online ones (section 2),
# and $d$ is the termination flag. The critic loss (`critic_loss`) is the halved squared error
# summed over the two critics,
#
# $$\mathcal{L}_Q = \tfrac12 \sum_i \operatorname{mean}_B \big(Q_i(s, a) - y\big)^2 .$$
#
# The target is computed under `torch.no_grad()`: it is a regression target, not something to
# be moved towards the prediction. One training step is: sample, compute $y$, one Adam step on
# $\mathcal{L}_Q$, one Polyak step of the target critics.


# %%
def train_critic(mdp, pi, alpha, *, tau, lr, steps, seed, decay_lr, batch_size=128, eval_every=25):
    # Soft policy evaluation of the fixed policy pi (S, A) from sampled transitions.
    # Returns the critic and its max error against the exact Q^pi every eval_every steps.
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    P_cumulative = mdp.P.cumsum(axis=-1)
    Q_true = tabular.soft_policy_evaluation(mdp, pi, alpha)
    pi_t = torch.tensor(pi, dtype=torch.float32)  # (S, A)
    log_pi_t = torch.log(pi_t)  # (S, A)

    critic = DiscreteTwinQ(mdp.n_states, mdp.n_actions, hidden=(64,), n_critics=2)
    target_critic = target_copy(critic)
    optimizer = torch.optim.Adam(critic.parameters(), lr=lr)
    # With decay_lr the step size falls linearly to 2 % of lr: the SGD noise then averages out.
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda t: max(0.02, 1.0 - t / steps) if decay_lr else 1.0
    )
    checkpoints, errors = [], []
    for step in range(steps + 1):
        if step % eval_every == 0:
            checkpoints.append(step)
            errors.append(max_error(critic, Q_true))
        if step == steps:
            break
        batch = sample_transitions(mdp, batch_size, rng, P_cumulative)
        s_next = batch["next_state"]
        with torch.no_grad():
            next_q = target_critic(batch["next_obs"])  # (2, B, A)   Q̄_i(s', ·)
            y = soft_bellman_target(
                batch["reward"],
                batch["terminated"],
                next_q,
                log_pi_t[s_next],
                alpha,
                mdp.gamma,
                next_probs=pi_t[s_next],
            )  # (B,)
        q = q_at(critic(batch["obs"]), batch["action"])  # (2, B)   Q_i(s, a)
        loss = critic_loss(q, y)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        schedule.step()
        polyak_update(target_critic, critic, tau)  # Q̄ ← (1 − τ) Q̄ + τ Q
    return critic, np.array(checkpoints), np.array(errors)


# %% [markdown]
# Four thousand steps with Adam, a learning rate falling linearly from $3\cdot10^{-3}$, and
# $\tau = 0.02$ (section 2 is about that choice).

# %%
critic, steps_1, errors_1 = train_critic(
    mdp, pi_fixed, ALPHA, tau=0.02, lr=3e-3, steps=4000, seed=0, decay_lr=True
)
Q_learned = q_table(critic)  # (2, S, A)
print(
    f"max |Q_i - Q^pi| at the start: {errors_1[0]:.3f}, after 1000 steps: {errors_1[40]:.3f}, "
    f"at the end: {errors_1[-1]:.3f}"
)
print("critic 1 minus exact:")
print(tidy(Q_learned[0] - Q_exact, 2))
CRITIC_TOLERANCE = 0.1
# Any seed: results/seed_robustness.json replays this notebook's training cells for torch seeds
# 0-39 (tests/test_seed_robustness.py replays 0-11 against it). All pass, and at 95 % confidence
# this assert fails for under 1e-3 of seeds (9e-4: a normal tolerance bound, which counts that 40
# seeds only estimate the margin's mean and spread; the margins are assumed normal).
assert errors_1[-1] < CRITIC_TOLERANCE, errors_1[-1]

# %%
fig, (ax_curve, ax_scatter) = plt.subplots(1, 2, figsize=(11, 4))
ax_curve.semilogy(steps_1, errors_1)
ax_curve.axhline(CRITIC_TOLERANCE, color="gray", ls="--", lw=1, label="tolerance of the assert")
ax_curve.set(
    xlabel="gradient step",
    ylabel=r"max$_{i,s,a}$ |Q$_i$ − Q$^\pi$|",
    title="Neural critic vs exact soft policy evaluation",
)
ax_curve.legend()
lims = [Q_exact.min() - 0.3, Q_exact.max() + 0.3]
for i, marker in enumerate("ox"):
    ax_scatter.scatter(
        Q_exact.ravel(), Q_learned[i].ravel(), marker=marker, label=f"critic {i + 1}"
    )
ax_scatter.plot(lims, lims, color="gray", lw=1)
ax_scatter.set(
    xlim=lims,
    ylim=lims,
    xlabel=r"exact Q$^\pi$(s, a)  (tabular oracle)",
    ylabel=r"learned Q$_i$(s, a)",
    title="After 4000 steps: all 24 state-action pairs",
)
ax_scatter.legend()
fig.tight_layout()
plt.show()

# %% [markdown]
# The error falls fast at first and then more slowly. A plausible reading, which this notebook
# does not test: the bootstrapped part of the target can only be right once the target critics
# are, and they follow the online critics with a lag; and the decaying learning rate lets the
# noise of the sampled $s'$ average out in the last stretch (a run with a constant learning rate
# beside this one would show how much of it is that).

# %% [markdown]
# ## 2. Target networks: how fast should $\bar Q$ follow $Q$?
#
# After every gradient step, `polyak_update` moves the target critics a fraction $\tau$ of the way
# to the online ones, $\bar\theta \leftarrow (1-\tau)\bar\theta + \tau\theta$. So $\bar\theta$ is
# an exponential moving average of the online parameters over roughly the last $1/\tau$ steps:
#
# * $\tau = 1$: no target network, the target is computed from the very network being trained;
# * $\tau = 0.005$ (SAC's default): an average over about 200 steps;
# * $\tau = 0.0005$: over about 2000 steps.
#
# A lagging target slows the propagation of value information: each "round" of bootstrapping
# takes about $1/\tau$ steps, and errors shrink by a factor of about $\gamma$ per round. But it
# also filters out the noise of each gradient step, and it stops the target from chasing the
# prediction. To make the trade visible, we use a longer horizon, $\gamma = 0.95$ (bootstrapping
# matters more), and a large constant learning rate, $10^{-2}$ (noisier steps), for 3000 steps.

# %%
mdp_long = tabular.FiniteMDP(mdp.P, mdp.R, 0.95)
TAUS = (1.0, 0.005, 0.0005)
tau_runs = {}
for tau in TAUS:
    _, steps_tau, errors_tau = train_critic(
        mdp_long, pi_fixed, ALPHA, tau=tau, lr=1e-2, steps=3000, seed=0, decay_lr=False
    )
    tau_runs[tau] = errors_tau

# %%
fig, ax = plt.subplots(figsize=(8, 4))
for tau, errors_tau in tau_runs.items():
    ax.semilogy(steps_tau, errors_tau, label=f"τ = {tau:g}", lw=1.2)
ax.set(
    xlabel="gradient step",
    ylabel=r"max$_{i,s,a}$ |Q$_i$ − Q$^\pi$|",
    title=r"Target networks on the same problem ($\gamma$ = 0.95, lr = 1e-2)",
)
ax.legend()
fig.tight_layout()
plt.show()


# %% [markdown]
# Four numbers per run: **speed**, the first step at which the error falls below $0.5$; the
# **mean** and the **worst** error over the last third of training; and the **wobble**, the
# standard deviation of $\log(\text{error})$ over the last third, a measure of how much the
# error swings relative to its size (0.1 means swings of about ±10 %).


# %%
def summarise(errors_tau, threshold=0.5):
    late = errors_tau[2 * len(errors_tau) // 3 :]
    below = np.flatnonzero(errors_tau < threshold)
    first = int(steps_tau[below[0]]) if below.size else None
    return {
        "first": first,
        "mean": float(late.mean()),
        "worst": float(late.max()),
        "wobble": float(np.log(late).std()),
    }


summary = {tau: summarise(errors_tau) for tau, errors_tau in tau_runs.items()}
print(f"{'tau':>8} {'steps to < 0.5':>15} {'late mean':>10} {'late worst':>11} {'wobble':>7}")
for tau, row in summary.items():
    print(
        f"{tau:>8g} {str(row['first']):>15} {row['mean']:>10.3f} {row['worst']:>11.3f} "
        f"{row['wobble']:>7.3f}"
    )

fast, default, slow = summary[1.0], summary[0.005], summary[0.0005]
# Any seed: torch seeds 0-39 all pass, and at 95 % confidence the cell fails for under 1e-3 of
# seeds (Bonferroni over its 9 margins; see section 1). The ratios, over seeds 0-29: tau = 1 wobbles
# 2.6-4.7 times as much as tau = 0.005 and 4.1-7.5 times as much as tau = 0.0005; its late worst
# error is 1.5-2.3 times its late mean, tau = 0.005's 1.13-1.32 times.
# Speed: tau = 1 gets below 0.5 within a few hundred steps, the lagging targets take thousands.
assert fast["first"] is not None and fast["first"] < 500
assert default["first"] is None or default["first"] > 1000
assert slow["first"] is None
# Accuracy within this budget: the faster the target, the lower the average error ...
assert fast["mean"] < default["mean"] < slow["mean"]
# ... but stability runs the other way: tau = 1 wobbles more than the others.
assert fast["wobble"] > 1.5 * default["wobble"] and fast["wobble"] > 2.5 * slow["wobble"]
assert fast["worst"] > 1.1 * fast["mean"] and default["worst"] < 1.5 * default["mean"]

# %% [markdown]
# What the run shows, honestly:
#
# * **$\tau = 1$ is the fastest**, and within 3000 steps it even has the lowest average error.
#   Here it does not diverge: with one-hot features and a small network the "deadly triad"
#   (function approximation, bootstrapping, off-policy data) does not blow up. Its cost is
#   **instability**: every gradient step moves the target too, the noise of one step is fed
#   straight into the next target, and the error keeps swinging instead of settling: its wobble
#   is several times that of the lagging targets (2.6 to 4.7 times $\tau = 0.005$'s over seeds
#   0 to 29), and its worst error over the last third is 1.5 to 2.3 times its mean there. In the
#   table above, stopping at its worst moment gives a critic about as far off as the worst
#   moment of the $\tau = 0.005$ run.
# * **$\tau = 0.005$** is smooth and still improving steadily at the end, but slow: a round of
#   bootstrapping takes about $1/\tau = 200$ steps and shrinks the error by only about
#   $\gamma$, so the error falls by a factor $e$ only every $1/(\tau(1-\gamma)) = 4000$ steps.
# * **$\tau = 0.0005$** wobbled less than $\tau = 0.005$ in each of the 40 recorded seeds
#   (results/seed_robustness.json), though not by a margin that holds for any seed at the
#   course's 1e-3 (so there is no assert on it), and it is ten times slower again: far too slow
#   for this budget.
#
# A full SAC run is hundreds of thousands of steps or more (the shipped HumanoidStandup run of
# notebook 05: 300 000), so its default $\tau = 0.005$ pays little for the speed it loses, and
# with larger networks a target that moves with every step can make the regression chase itself:
# notebook 06 measures that on Hopper, where without a target network the critic's Q exceeds the
# Monte-Carlo return by thousands. On this tiny problem a faster $\tau = 0.02$ (sections 1 and
# 6) is a good compromise.

# %% [markdown]
# ## 3. Q-function stability: overestimation and clipped double-Q
#
# The soft value of the next state is a (soft) **maximum** over actions: for the Boltzmann policy
# $\pi = \operatorname{softmax}(Q/\alpha)$,
#
# $$V(s') = \sum_{a'} \pi(a'\mid s')\big[Q(s',a') - \alpha\log\pi(a'\mid s')\big]
# = \alpha \log \sum_{a'} \exp\big(Q(s',a')/\alpha\big),$$
#
# which tends to $\max_{a'} Q(s', a')$ as $\alpha \to 0$. Both are convex functions of the
# $Q$-values, so by Jensen's inequality, **unbiased noise in $Q$ becomes upward bias in $V$**:
# $\mathbb{E}[\max_a(Q + \varepsilon)] \ge \max_a Q$. The critic is then trained towards the
# inflated value, and through bootstrapping the bias is passed on and compounds, roughly by a
# factor $\gamma/(1-\gamma)$.
#
# SAC (after TD3) keeps two independently initialised critics and uses their minimum in the
# target.
# We measure both against the oracle with a noise model: every estimate is the exact soft-optimal
# $Q^*$ plus independent Gaussian noise of standard deviation $\sigma$, per critic, state and
# action. Maximisation bias is largest when many actions are nearly tied, so this section uses an
# MDP with $A = 10$ actions and small rewards, and $\alpha = 0.1$.
#
# The next-state value is computed with `soft_bellman_target` itself: with $r = 0$, $\gamma = 1$
# and no termination, the target *is* $V(s')$; the policy is the Boltzmann policy of the
# (minimum) critic, which is what SAC's actor is trained to be.

# %%
mdp_ties = random_mdp(8, 10, gamma=0.9, seed=3, reward_scale=0.3)
ALPHA_TIES = 0.1
Q_star_ties, V_star_ties = tabular.soft_value_iteration(mdp_ties, ALPHA_TIES)
Q_hard_ties, V_hard_ties = tabular.value_iteration(mdp_ties)


def estimated_value(noisy_q, alpha):
    # V(s') from critic estimates noisy_q (n_critics, B, A), through soft_bellman_target:
    # the policy is softmax(min_i Q_i / alpha), r = 0, gamma = 1, not terminated.
    log_pi = torch.log_softmax(noisy_q.min(dim=0).values / alpha, dim=-1)  # (B, A)
    zeros = torch.zeros(noisy_q.shape[1], dtype=noisy_q.dtype)
    return soft_bellman_target(zeros, zeros, noisy_q, log_pi, alpha, 1.0, next_probs=log_pi.exp())


def hard_value(noisy_q):
    # The alpha -> 0 limit: max_a min_i Q_i(s', a).
    return noisy_q.min(dim=0).values.max(dim=-1).values


SIGMAS = np.array([0.05, 0.1, 0.2, 0.3, 0.4])
rng = np.random.default_rng(0)
n_draws = 2000
one_step = {"soft, 1 critic": [], "soft, min of 2": [], "hard, 1 critic": [], "hard, min of 2": []}
for sigma in SIGMAS:
    noise = sigma * rng.standard_normal((2, n_draws, *Q_star_ties.shape))  # (2, draws, S, A)
    soft_q = torch.as_tensor(Q_star_ties + noise).reshape(2, -1, 10)  # (2, draws·S, A)
    hard_q = torch.as_tensor(Q_hard_ties + noise).reshape(2, -1, 10)
    V_soft = np.tile(V_star_ties, n_draws)  # the exact value of each row
    V_hard = np.tile(V_hard_ties, n_draws)
    one_step["soft, 1 critic"].append(
        float((estimated_value(soft_q[:1], ALPHA_TIES).numpy() - V_soft).mean())
    )
    one_step["soft, min of 2"].append(
        float((estimated_value(soft_q, ALPHA_TIES).numpy() - V_soft).mean())
    )
    one_step["hard, 1 critic"].append(float((hard_value(hard_q[:1]).numpy() - V_hard).mean()))
    one_step["hard, min of 2"].append(float((hard_value(hard_q).numpy() - V_hard).mean()))
one_step = {name: np.array(bias) for name, bias in one_step.items()}
print("one-step bias of V(s') (mean estimate minus exact), per noise level sigma =", SIGMAS)
for name, bias in one_step.items():
    print(f"  {name:>15}: {tidy(bias)}")


# %% [markdown]
# **Compounding.** Now let the noisy values be bootstrapped: a "fitted" soft value iteration in
# which each backup is made from the current estimates and then fitted with fresh noise,
#
# $$Q_i^{k+1} = R + \gamma P\, \hat V^k + \sigma\,\varepsilon_i^{k+1}, \qquad
# \hat V^k = \text{value of } \min_i Q_i^k \text{ (or of } Q_1^k \text{ alone)}.$$
#
# The noise has mean zero, so without the maximisation the iteration would fluctuate around
# $Q^*$. We run 250 backups for every $\sigma$ at once and average the last 200 against the
# oracle's $Q^*$.


# %%
def fitted_value_iteration_bias(n_critics, sigmas, n_backups=250, burn_in=50, seed=0):
    rng = np.random.default_rng(seed)
    n_states, n_actions = mdp_ties.R.shape
    Q = np.zeros((n_critics, len(sigmas), n_states, n_actions))  # one run per sigma
    scale = np.asarray(sigmas)[None, :, None, None]
    running = []
    for k in range(n_backups):
        q = torch.as_tensor(Q).reshape(n_critics, -1, n_actions)  # (n, sigmas·S, A)
        V = estimated_value(q, ALPHA_TIES).numpy().reshape(len(sigmas), n_states)  # (sigmas, S)
        backup = mdp_ties.R + mdp_ties.gamma * np.einsum("sat,kt->ksa", mdp_ties.P, V)
        Q = backup[None] + scale * rng.standard_normal(Q.shape)
        if k >= burn_in:
            running.append(Q.mean(axis=0))  # (sigmas, S, A), the critics' average
    return (np.mean(running, axis=0) - Q_star_ties).mean(axis=(1, 2))  # (sigmas,)


compounded = {
    "soft, 1 critic": fitted_value_iteration_bias(1, SIGMAS),
    "soft, min of 2": fitted_value_iteration_bias(2, SIGMAS),
}
print("bias of Q after bootstrapping (mean over s, a of estimate minus Q*), sigma =", SIGMAS)
for name, bias in compounded.items():
    print(f"  {name:>15}: {tidy(bias)}")

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
styles = {
    "soft, 1 critic": ("C3", "-"),
    "soft, min of 2": ("C0", "-"),
    "hard, 1 critic": ("C3", ":"),
    "hard, min of 2": ("C0", ":"),
}
for name, bias in one_step.items():
    color, ls = styles[name]
    ax1.plot(SIGMAS, bias, marker="o", color=color, ls=ls, label=name)
for name, bias in compounded.items():
    color, ls = styles[name]
    ax2.plot(SIGMAS, bias, marker="o", color=color, ls=ls, label=name)
for ax, title in (
    (ax1, "One step: bias of the next-state value"),
    (ax2, "After bootstrapping: bias of Q"),
):
    ax.axhline(0, color="gray", lw=1)
    ax.set(
        xlabel=r"noise of the critic estimates $\sigma$",
        ylabel="estimate − exact (oracle)",
        title=title,
    )
    ax.legend()
fig.tight_layout()
plt.show()

# %%
single, twin = compounded["soft, 1 critic"], compounded["soft, min of 2"]
# For any seed of the noise: tests/test_seed_robustness.py runs this cell for 100 seeds and
# measures each margin (left side minus right side) in standard deviations over the seeds, z.
# The false-alarm rate beside each assert is the one-sided normal tail at its smallest z; the
# cell as a whole fails for fewer than 1e-3 of seeds (Bonferroni over its 9 margins), and for
# fewer than 2e-4 at 95 % confidence once the 100 seeds' own uncertainty is counted (a normal
# tolerance bound).
# A single critic overestimates at every noise level, one step and after bootstrapping ...
assert np.all(one_step["soft, 1 critic"] > 0) and np.all(one_step["hard, 1 critic"] > 0)  # z 20
assert np.all(single > 0) and np.all(np.diff(single) > 0)  # z 7: rate < 1e-12
# ... and bootstrapping multiplies the one-step bias several times over.
assert np.all(single > 4 * one_step["soft, 1 critic"])  # z 4.1 (at the smallest sigma): 2e-5
# The minimum of two critics always sits below the single critic ...
assert np.all(twin < single) and np.all(one_step["soft, min of 2"] < one_step["soft, 1 critic"])
# ... it overcorrects when the noise is small (an underestimate) ...
assert twin[0] < 0  # z 31
# ... and at the largest noise its bias is a small fraction of the single critic's.
assert abs(twin[-1]) < 0.2 * single[-1]  # z 16
print(f"sigma = {SIGMAS[-1]}: single critic bias {single[-1]:+.3f}, min of two {twin[-1]:+.3f}")


# %% [markdown]
# The single critic's bias grows quickly with the noise and is amplified by bootstrapping; the
# minimum of two critics removes most of it at large noise. It is not free: with independent
# errors, $\min(\varepsilon_1, \varepsilon_2)$ has mean $-\sigma/\sqrt\pi$, so at small noise,
# where there is little maximisation bias to cancel, the minimum **underestimates**, and that
# bias compounds too. The trade is still a good one for actor-critic methods: the actor searches
# for actions with high $Q$, so an overestimate attracts the policy towards exactly the errors
# that produced it, and the next targets inherit them; an underestimate repels the policy from
# its own errors and does not feed itself in the same way. That is the argument of Fujimoto, van
# Hoof and Meger (2018, "Addressing Function Approximation Error in Actor-Critic Methods", ICML,
# Section 4.2): the value of underestimated actions is not propagated through the policy update.
# This noise model has no actor, so it does not test it. (Real twin critics are trained on the
# same data, so their errors are positively correlated and the minimum's downward pull is
# smaller than in this independent-noise model.)

# %% [markdown]
# ## 4. The actor: gradient steps towards the Boltzmann policy
#
# Freeze the critic trained in section 1 and take $Q(s,a) = \min_i Q_i(s,a)$ from it. The actor is
# the simplest softmax policy there is: a table of logits, $\pi(\cdot\mid s) =
# \operatorname{softmax}(\text{logits}[s])$, starting uniform. `actor_loss` with `probs` computes
#
# $$\mathcal{L}_\pi = \operatorname{mean}_s \sum_a \pi(a\mid s)\big[\alpha\log\pi(a\mid s) -
# Q(s,a)\big] = \operatorname{mean}_s \Big[\alpha\,\mathrm{KL}\big(\pi(\cdot\mid s)\,\big\|\,
# \tfrac{1}{Z(s)}e^{Q(s,\cdot)/\alpha}\big) - \alpha \log Z(s)\Big],$$
#
# and since $\log Z$ does not depend on $\pi$, its minimiser is the Boltzmann policy
# $\operatorname{softmax}(Q/\alpha)$: exactly `soft_policy_improvement(Q, alpha)` of the oracle.
# The critic is evaluated inside `frozen(critic)` so that the actor's backward pass leaves the
# critic's gradients alone.


# %% tolerance={"abs": 2e-05}
def q_values_frozen(critic, obs):
    with frozen(critic):
        return critic(obs)  # (2, B, A), no gradient into the critic


Q_critic = q_table(critic).min(axis=0)  # (S, A)  min_i Q_i, the actor's Q
pi_improved = tabular.soft_policy_improvement(Q_critic, ALPHA)  # the oracle's answer

critic.zero_grad(set_to_none=True)  # forget the last critic step's gradients
torch.manual_seed(0)
logits = torch.zeros(N_STATES, N_ACTIONS, requires_grad=True)  # uniform start
actor_optimizer = torch.optim.SGD([logits], lr=20.0)  # plain gradient descent (see below)
q_all_states = q_values_frozen(critic, ONE_HOT)  # the critic is fixed: evaluate once
gap_history = []
for _ in range(1000):
    log_probs = F.log_softmax(logits, dim=-1)  # (S, A)
    loss = actor_loss(log_probs, q_all_states, ALPHA, probs=log_probs.exp())
    actor_optimizer.zero_grad()
    loss.backward()
    actor_optimizer.step()
    gap_history.append(float(np.abs(log_probs.exp().detach().double().numpy() - pi_improved).max()))

pi_actor = F.softmax(logits, dim=-1).detach().double().numpy()
print("actor after 1000 steps:")
print(tidy(pi_actor, 2, spread=ACTOR_SPREAD))
gap = np.abs(pi_actor - pi_improved).max()
print("max |pi_actor - softmax(Q/alpha)| below 1e-6:", gap < 1e-6)  # float32 resolution ~1e-7
# Not statistical: full-batch gradient descent on a fixed critic, with nothing sampled, so the
# same for every seed (the critic of section 1 changes with its seed; the limit is that critic's
# own softmax(Q/alpha), whatever it is).
assert gap < 1e-3
assert all(p.grad is None for p in critic.parameters())  # the critic received no gradient

# %%
fig, ax = plt.subplots(figsize=(7, 3.5))
ax.semilogy(gap_history)
ax.axhline(1e-3, color="gray", ls="--", lw=1, label="tolerance of the assert")
ax.set(
    xlabel="actor gradient step",
    ylabel=r"max$_{s,a}$ |π − softmax(Q/α)|",
    title="Actor-loss updates converge to soft policy improvement",
)
ax.legend()
fig.tight_layout()
plt.show()

# %% [markdown]
# The greedy-looking improvement step of soft policy iteration, $\pi \leftarrow
# \operatorname{softmax}(Q/\alpha)$, is thus replaced in SAC by gradient descent on a loss whose
# minimum is that same policy. With a continuous action the sum over actions becomes one
# reparameterised sample, but the minimiser is the same. (The gap cannot shrink far below the
# resolution of float32 probabilities, about $10^{-7}$ here, whatever the method.)
#
# A practical remark: this actor uses plain gradient descent. The loss is averaged over eight
# states, so its gradient is small and a large step size (20) is stable. Adam would be a poor fit
# for this exact optimum: it divides each gradient by a running estimate of its own size, so its
# steps do not shrink as the gradient vanishes near the optimum (not run here). In SAC proper the
# critic keeps moving, so the actor never sits at such an exact optimum, and Adam is the usual
# choice.

# %% [markdown]
# ## 5. The temperature: driving the entropy to its target
#
# Instead of fixing $\alpha$, SAC fixes a **target entropy** $\bar{\mathcal H}$ and adapts
# $\alpha$. That is not a heuristic bolted on: $\alpha$ is the **Lagrange multiplier** of a
# constrained problem, and the temperature loss is **dual gradient descent** on it.
#
# **The constrained problem.** Keep the critic $Q$ of section 4 fixed. The actor picks a policy
# in every state, and we ask for the largest expected $Q$ whose average entropy is at least
# $\bar{\mathcal H}$:
#
# $$\max_\pi\; \operatorname{mean}_s \sum_a \pi(a\mid s)\,Q(s,a)
# \quad\text{subject to}\quad \operatorname{mean}_s \mathcal H\big(\pi(\cdot\mid s)\big) \ge \bar{\mathcal H}.$$
#
# **The Lagrangian** adds the constraint with a multiplier $\alpha \ge 0$:
#
# $$\mathcal L(\pi, \alpha) = \operatorname{mean}_s\Big[\sum_a \pi(a\mid s)\,Q(s,a) + \alpha\,\mathcal H\big(\pi(\cdot\mid s)\big)\Big] - \alpha\,\bar{\mathcal H}.$$
#
# For a fixed $\alpha$, maximising $\mathcal L$ over $\pi$ is the actor's problem of section 4:
# the maximiser is the Boltzmann policy $\pi_\alpha = \operatorname{softmax}(Q/\alpha)$, with value
# $\alpha\log\sum_a e^{Q(s,a)/\alpha}$ in each state. So the **dual function** is
#
# $$g(\alpha) = \max_\pi \mathcal L(\pi, \alpha) = \operatorname{mean}_s\, \alpha \log \sum_a e^{Q(s,a)/\alpha} \;-\; \alpha\,\bar{\mathcal H}.$$
#
# For every $\alpha \ge 0$ it bounds the constrained optimum from above (**weak duality**: for a
# feasible $\pi$ the added term $\alpha(\mathcal H - \bar{\mathcal H})$ is $\ge 0$), and it is
# convex, a maximum of functions affine in $\alpha$. The **dual problem** is
# $\min_{\alpha \ge 0} g(\alpha)$. Its gradient needs no derivative of $\pi_\alpha$, because
# $\pi_\alpha$ maximises $\mathcal L$ (the envelope theorem):
#
# $$g'(\alpha) = \operatorname{mean}_s \mathcal H\big(\pi_\alpha(\cdot\mid s)\big) - \bar{\mathcal H}.$$
#
# At the minimum, either $g'(\alpha^\star) = 0$, so the entropy is exactly $\bar{\mathcal H}$ (the
# constraint is **tight**), or $\alpha^\star = 0$ with the entropy above the target (the
# constraint is **slack**): **complementary slackness**,
# $\alpha^\star\big(\mathcal H(\pi_{\alpha^\star}) - \bar{\mathcal H}\big) = 0$. The problem is
# concave in $\pi$ (a linear objective, a concave entropy) and strictly feasible when
# $\bar{\mathcal H} < \log 3$ (the uniform policy), so by Slater's condition there is no duality
# gap: $\pi_{\alpha^\star}$ solves the constrained problem.
#
# **The loss is the dual step.** SAC's temperature objective (Haarnoja et al., 2018, "Soft
# Actor-Critic Algorithms and Applications", arXiv:1812.05905, Section 5, where the same
# derivation is made for the whole MDP) is $J(\alpha) = \mathbb{E}_{a\sim\pi}[-\alpha\log\pi(a\mid
# s) - \alpha\bar{\mathcal H}] = \alpha\,(\mathcal H(\pi) - \bar{\mathcal H})$ with $\pi$ held
# fixed, whose derivative in $\alpha$ is $g'(\alpha)$. minisac's `temperature_loss`, like most
# implementations, takes the step in $\log\alpha$ instead, which keeps $\alpha$ positive without
# a projection:
#
# $$\mathcal{L}_\alpha = -\log\alpha\cdot\operatorname{mean}_s\big[\textstyle\sum_a
# \pi(a\mid s)\log\pi(a\mid s) + \bar{\mathcal H}\big], \qquad
# \frac{\partial\mathcal{L}_\alpha}{\partial\log\alpha} = \mathcal{H}(\pi) - \bar{\mathcal H}.$$
#
# Same sign, same fixed points. Too little entropy makes the gradient negative, so descent raises
# $\alpha$, which makes the actor's target $\operatorname{softmax}(Q/\alpha)$ flatter, which
# raises the entropy; too much lowers $\alpha$. SAC does not maximise over $\pi$ before each
# $\alpha$ step: it alternates one actor step and one temperature step, dual descent with an
# inexact inner maximisation.
#
# **Checked on the oracle.** First exactly, in float64, on the exact soft $Q^\pi$ of section 0:
# dual descent $\log\alpha \leftarrow \log\alpha - \eta\, g'(\alpha)$ with $\pi_\alpha$ from
# `tabular.soft_policy_improvement`, for a target $\bar{\mathcal H} = 0.6$ nats (the uniform
# policy over three actions has $\log 3 \approx 1.10$) and for a target no policy can miss,
# $\bar{\mathcal H} = -0.5$ (a discrete entropy is never negative, so this constraint cannot
# bind; continuous SAC's target $-\dim\mathcal A$ can, because a differential entropy can be
# negative).


# %%
def boltzmann_entropy(Q, alpha):
    # mean_s H(softmax(Q(s, .) / alpha)): the entropy of the Lagrangian's maximiser pi_alpha
    return float(tabular.policy_entropy(tabular.soft_policy_improvement(Q, alpha)).mean())


def dual_function(Q, alpha, target_entropy):
    # g(alpha) = mean_s alpha logsumexp(Q(s, .) / alpha) - alpha * target_entropy
    return float((alpha * logsumexp(Q / alpha, axis=1)).mean() - alpha * target_entropy)


def expected_q(Q, pi):
    # the primal objective: mean_s sum_a pi(a|s) Q(s, a)
    return float((pi * Q).sum(axis=1).mean())


def dual_descent(Q, target_entropy, steps=200, step_size=1.0):
    # gradient descent on g in log alpha, starting at alpha = 1; returns the alphas visited
    log_alpha, alphas = 0.0, []
    for _ in range(steps):
        log_alpha -= step_size * (boltzmann_entropy(Q, np.exp(log_alpha)) - target_entropy)
        alphas.append(np.exp(log_alpha))
    return np.array(alphas)


# The tight case: H_bar = 0.6 < log 3.
alphas_tight = dual_descent(Q_exact, 0.6)
alpha_root = brentq(lambda a: boltzmann_entropy(Q_exact, a) - 0.6, 1e-3, 1e3)
pi_star = tabular.soft_policy_improvement(Q_exact, alphas_tight[-1])
primal_value = expected_q(Q_exact, pi_star)
duality_gap = dual_function(Q_exact, alphas_tight[-1], 0.6) - primal_value
print(f"tight:  dual descent alpha = {alphas_tight[-1]:.6f}, root of g'(alpha) = {alpha_root:.6f}")
print(f"        mean entropy of pi_alpha = {boltzmann_entropy(Q_exact, alphas_tight[-1]):.6f} nats")
print(
    f"        primal value {primal_value:.6f}, dual value g(alpha*) {primal_value + duality_gap:.6f}"
)
assert abs(alphas_tight[-1] - alpha_root) < 1e-9 * alpha_root  # converged to the root
assert abs(boltzmann_entropy(Q_exact, alphas_tight[-1]) - 0.6) < 1e-9  # the constraint is tight
assert abs(duality_gap) < 1e-9  # no duality gap: pi_alpha* solves the constrained problem

# Weak duality, checked against 20 000 random policies: every feasible one scores at most g(alpha*).
dual_rng = np.random.default_rng(0)
random_policies = dual_rng.dirichlet(np.ones(N_ACTIONS), size=(20_000, N_STATES))
feasible = tabular.policy_entropy(random_policies).mean(axis=1) >= 0.6
best_random = (random_policies * Q_exact).sum(axis=2).mean(axis=1)[feasible].max()
print(f"        best of {feasible.sum()} feasible random policies: {best_random:.4f}")
assert best_random <= primal_value + 1e-12

# The slack case: H_bar = -0.5 binds no policy, so alpha -> 0 and pi_alpha -> the greedy policy.
alphas_slack = dual_descent(Q_exact, -0.5, steps=100)
pi_slack = tabular.soft_policy_improvement(Q_exact, alphas_slack[-1])
print(f"slack:  alpha after 100 steps below 1e-20: {alphas_slack[-1] < 1e-20}")
assert np.all(np.diff(alphas_slack) < 0) and alphas_slack[-1] < 1e-20  # alpha -> 0
assert np.allclose(pi_slack, tabular.greedy_policy(Q_exact))  # the unconstrained optimum
assert alphas_slack[-1] * (boltzmann_entropy(Q_exact, alphas_slack[-1]) + 0.5) < 1e-20  # slackness

# %%
alpha_grid = np.logspace(-2, 1, 200)
fig, (ax_g, ax_d) = plt.subplots(1, 2, figsize=(11, 3.5))
ax_g.plot(alpha_grid, [dual_function(Q_exact, a, 0.6) for a in alpha_grid])
ax_g.axvline(alpha_root, color="gray", ls="--", lw=1, label=r"$\alpha^\star$ (root of $g'$)")
ax_g.axhline(primal_value, color="C1", ls=":", lw=1, label="constrained optimum")
ax_g.set(xscale="log", xlabel=r"$\alpha$", ylabel=r"$g(\alpha)$", title="Dual function, target 0.6")
ax_g.legend()
ax_d.semilogy(alphas_tight, label="target 0.6 (tight)")
ax_d.semilogy(alphas_slack, label="target -0.5 (slack)")
ax_d.set(xlabel="dual descent step", ylabel=r"$\alpha$", title="Dual descent on log α")
ax_d.legend()
fig.tight_layout()
plt.show()

# %% [markdown]
# Now the same with what SAC has: the learned critic of section 4 and learned logits. We
# alternate one actor step (with the current $\alpha$, detached) and one temperature step, with
# `temperature_loss` and Adam on $\log\alpha$, keeping the critic fixed, for
# $\bar{\mathcal H} = 0.6$ nats.
#
# At the fixed point the actor is $\operatorname{softmax}(Q/\alpha^\star)$ and its mean entropy is
# $\bar{\mathcal H}$; we find $\alpha^\star$ independently by solving
# $\operatorname{mean}_s \mathcal{H}\big(\operatorname{softmax}(Q(s,\cdot)/\alpha)\big) =
# \bar{\mathcal H}$ for $\alpha$ with a root finder, the root of $g'$ above.

# %% tolerance={"abs": 2e-05}
TARGET_ENTROPY = 0.6


def mean_entropy(pi):
    return float(tabular.policy_entropy(pi).mean())


alpha_star = brentq(
    lambda a: mean_entropy(tabular.soft_policy_improvement(Q_critic, a)) - TARGET_ENTROPY, 1e-3, 1e3
)

torch.manual_seed(0)
logits = torch.zeros(N_STATES, N_ACTIONS, requires_grad=True)
log_alpha = torch.zeros((), requires_grad=True)  # alpha = 1 to start
actor_optimizer = torch.optim.SGD([logits], lr=20.0)
alpha_optimizer = torch.optim.Adam([log_alpha], lr=0.01)
alpha_history, entropy_history = [], []
for _ in range(1000):
    alpha = log_alpha.exp()  # carries a gradient into log_alpha ...
    log_probs = F.log_softmax(logits, dim=-1)
    loss_pi = actor_loss(log_probs, q_all_states, alpha, probs=log_probs.exp())
    actor_optimizer.zero_grad()
    alpha_optimizer.zero_grad()
    loss_pi.backward()
    actor_optimizer.step()
    assert log_alpha.grad is None  # ... but actor_loss detaches it: the actor never trains alpha

    log_probs = F.log_softmax(logits, dim=-1)
    loss_alpha = temperature_loss(log_alpha, log_probs, TARGET_ENTROPY, probs=log_probs.exp())
    loss_alpha.backward()  # only log_alpha gets a gradient: the bracket is detached inside
    alpha_optimizer.step()
    alpha_history.append(log_alpha.detach().exp().item())
    entropy_history.append(mean_entropy(log_probs.exp().detach().double().numpy()))

final_alpha, final_entropy = alpha_history[-1], entropy_history[-1]
learned = stable(final_alpha, TEMPERATURE_SPREAD, ".4f")
print(f"alpha: learned {learned}, root finder {alpha_star:.4f}")
print(
    f"mean entropy: {stable(final_entropy, TEMPERATURE_SPREAD, '.4f')} nats (target {TARGET_ENTROPY})"
)
# Not statistical: every state, every action, no sampling (torch.manual_seed changes nothing
# here), and alpha_star is the root for the same critic, so these hold for any seed upstream.
assert abs(final_entropy - TARGET_ENTROPY) < 5e-3
assert abs(final_alpha - alpha_star) < 0.01 * alpha_star

# %%
fig, (ax_a, ax_h) = plt.subplots(1, 2, figsize=(11, 3.5))
ax_a.plot(alpha_history)
ax_a.axhline(alpha_star, color="gray", ls="--", lw=1, label=r"$\alpha^\star$ (root finder)")
ax_a.set(xlabel="step", ylabel=r"$\alpha$", title="Temperature")
ax_a.legend()
ax_h.plot(entropy_history)
ax_h.axhline(TARGET_ENTROPY, color="gray", ls="--", lw=1, label="target entropy")
ax_h.set(xlabel="step", ylabel="mean policy entropy (nats)", title="Entropy of the actor")
ax_h.legend()
fig.tight_layout()
plt.show()

# %% [markdown]
# The constraint is on the **average** entropy over the states in the batch (here all states
# equally): states where one action is clearly better end up with less entropy than $0.6$ nats,
# states with near-ties with more. One temperature cannot set each state's entropy separately.

# %% [markdown]
# ## 6. Critic and actor together: soft policy iteration, approximately
#
# Now nothing is fixed except $\alpha = 0.5$. Each step of the loop below does what SAC does:
#
# 1. sample a batch of transitions;
# 2. **critic step**: the target uses the **current** actor's $\pi(\cdot\mid s')$, never an
#    action from the buffer, so the critic evaluates the policy being learned;
# 3. **actor step** on the batch's states, with the critic frozen;
# 4. Polyak step of the target critics ($\tau = 0.02$).
#
# The actor is now a small network too (one-hot state → 64 ReLU units → 3 logits). If the pair
# converges, the actor is the Boltzmann policy of its own soft $Q$, which is the fixed point of
# soft policy iteration: the soft-optimal policy $\pi^*$ of `soft_policy_iteration`.

# %% tolerance={"abs": 5e-06}
pi_star, Q_star = tabular.soft_policy_iteration(mdp, ALPHA)


def train_actor_critic(
    mdp, alpha, *, steps, seed, tau=0.02, lr=3e-3, batch_size=128, eval_every=50
):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    critic = DiscreteTwinQ(mdp.n_states, mdp.n_actions, hidden=(64,), n_critics=2)
    target_critic = target_copy(critic)
    actor = mlp(mdp.n_states, mdp.n_actions, hidden=(64,))  # one-hot state -> logits
    critic_optimizer = torch.optim.Adam(critic.parameters(), lr=lr)
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=lr)

    def decay(t):  # both learning rates fall linearly to 2 %
        return max(0.02, 1.0 - t / steps)

    schedules = [
        torch.optim.lr_scheduler.LambdaLR(opt, decay) for opt in (critic_optimizer, actor_optimizer)
    ]
    history = {"step": [], "policy error": [], "Q error": []}
    for step in range(steps + 1):
        if step % eval_every == 0:
            with torch.no_grad():
                pi_now = F.softmax(actor(ONE_HOT), dim=-1).double().numpy()
            history["step"].append(step)
            history["policy error"].append(float(np.abs(pi_now - pi_star).max()))
            history["Q error"].append(max_error(critic, Q_star))
        if step == steps:
            break
        batch = sample_transitions(mdp, batch_size, rng)

        # 2. critic: regress on r + γ Σ_a' π(a'|s') [min_i Q̄_i(s', a') − α log π(a'|s')]
        with torch.no_grad():
            next_log_probs = F.log_softmax(actor(batch["next_obs"]), dim=-1)  # (B, A)
            y = soft_bellman_target(
                batch["reward"],
                batch["terminated"],
                target_critic(batch["next_obs"]),
                next_log_probs,
                alpha,
                mdp.gamma,
                next_probs=next_log_probs.exp(),
            )
        loss_q = critic_loss(q_at(critic(batch["obs"]), batch["action"]), y)
        critic_optimizer.zero_grad()
        loss_q.backward()
        critic_optimizer.step()

        # 3. actor: minimise E_s Σ_a π(a|s) [α log π(a|s) − min_i Q_i(s, a)]
        log_probs = F.log_softmax(actor(batch["obs"]), dim=-1)  # (B, A)
        loss_pi = actor_loss(
            log_probs, q_values_frozen(critic, batch["obs"]), alpha, probs=log_probs.exp()
        )
        actor_optimizer.zero_grad()
        loss_pi.backward()
        actor_optimizer.step()

        # 4. target critics follow slowly
        polyak_update(target_critic, critic, tau)
        for schedule in schedules:
            schedule.step()
    return actor, critic, {key: np.array(value) for key, value in history.items()}


actor, critic_ac, history = train_actor_critic(mdp, ALPHA, steps=4000, seed=0)
with torch.no_grad():
    pi_learned = F.softmax(actor(ONE_HOT), dim=-1).double().numpy()
POLICY_TOLERANCE, Q_TOLERANCE = 0.02, 0.1
policy_error = stable(history["policy error"][-1], SAC_SPREAD, ".4f")
Q_error = stable(history["Q error"][-1], SAC_SPREAD, ".4f")
print(f"max |pi - pi*| = {policy_error}   (tolerance {POLICY_TOLERANCE})")
print(f"max |Q_i - Q*| = {Q_error}   (tolerance {Q_TOLERANCE})")
print("learned policy:")
print(tidy(pi_learned, 2, spread=SAC_SPREAD))
print("soft-optimal policy (soft_policy_iteration):")
print(tidy(pi_star, 2))
# Any seed: torch seeds 0-39 all pass; at 95 % confidence the pair fails for under 3e-4 of seeds
# (see section 1).
assert history["policy error"][-1] < POLICY_TOLERANCE
assert history["Q error"][-1] < Q_TOLERANCE

# %%
fig, (ax_err, ax_bar) = plt.subplots(1, 2, figsize=(11, 4))
ax_err.semilogy(history["step"], history["policy error"], label=r"max |π − π*|")
ax_err.semilogy(history["step"], history["Q error"], label=r"max |Q$_i$ − Q*|")
ax_err.set(
    xlabel="step (one critic and one actor update each)",
    ylabel="error vs oracle",
    title="Interleaved actor-critic vs soft policy iteration",
)
ax_err.legend()
x = np.arange(N_STATES)
for a in range(N_ACTIONS):
    offset = (a - 1) * 0.28  # three bars side by side per state
    ax_bar.bar(
        x + offset, pi_star[:, a], width=0.26, color=f"C{a}", alpha=0.4, label=f"π*(a={a}|s)"
    )
    ax_bar.scatter(x + offset, pi_learned[:, a], color=f"C{a}", marker="x", zorder=3)
ax_bar.set(
    xlabel="state s",
    ylabel="probability",
    xticks=x,
    title="Bars: soft-optimal π*; crosses: learned actor",
)
ax_bar.legend(fontsize=8)
fig.tight_layout()
plt.show()

# %% [markdown]
# The policy can be right before the critic is: the actor only needs the *differences* between
# actions' values, while the absolute level of $Q$ (which includes up to
# $\gamma\alpha\log 3/(1-\gamma) \approx 4.9$ of discounted entropy bonus, the factor $\gamma$
# because $Q$ leaves out the current step's entropy) has to be propagated through many rounds
# of bootstrapping.

# %% [markdown]
# ## 7. The original SAC's value network $V_\psi$
#
# The first version of SAC (Haarnoja et al., 2018, "Soft Actor-Critic: Off-Policy Maximum Entropy
# Deep Reinforcement Learning with a Stochastic Actor", ICML) had a third kind of network, a
# state-value network $V_\psi$, trained on
#
# $$J_V(\psi) = \mathbb{E}_{s\sim\mathcal D}\Big[\tfrac12\Big(V_\psi(s) - \mathbb{E}_{a\sim\pi}\big[Q(s,a) - \alpha\log\pi(a\mid s)\big]\Big)^2\Big],$$
#
# written here with the temperature; the paper omits it by scaling the reward by $1/\alpha$
# (its Section 3), so its Eq. 5 has no $\alpha$,
# with states from the replay buffer and the action sampled **fresh from the current policy**.
# Its slow copy $V_{\bar\psi}$ supplied the critic's target $r + \gamma V_{\bar\psi}(s')$. The
# later version, the one minisac implements, dropped $V_\psi$: the target's
# $\min_i \bar Q_i(s', a') - \alpha\log\pi(a'\mid s')$ with $a' \sim \pi(\cdot\mid s')$ is a
# one-sample estimate of the same soft value. The minimiser of $J_V$ is the per-state mean of its
# target, which is the soft value $V^\pi$ of section 0 (Haarnoja et al., 2018a, Section 4.1,
# Eq. 3), `tabular.soft_value`. We check that: a table
# $V_\psi$ (one parameter per state) trained by Adam on $J_V$ with sampled actions and the exact
# $Q^\pi$ as its critic, against the oracle (2000 Adam steps on batches of 256 states).

# %% tolerance={"exact": "prints only the oracle soft values (float64 linear algebra) and a boolean"}
V_exact = tabular.soft_value(Q_exact, pi_fixed, ALPHA)  # (S,)
# The soft value feeds the critic's target: R + gamma P V gives back Q exactly.
assert np.allclose(mdp.R + GAMMA * mdp.P @ V_exact, Q_exact)

torch.manual_seed(0)
v_rng = np.random.default_rng(11)
V_psi = torch.zeros(N_STATES, requires_grad=True)  # a table: V_psi(s) = V_psi[s]
v_optimizer = torch.optim.Adam([V_psi], lr=0.05)
# The one-sample targets are noisy (alpha log pi reaches -4.4 here): halve the step size every
# 250 steps so that the table settles on the mean instead of jittering around it.
v_schedule = torch.optim.lr_scheduler.StepLR(v_optimizer, step_size=250, gamma=0.5)
Q_torch = torch.tensor(Q_exact, dtype=torch.float32)
log_pi_table = torch.tensor(np.log(pi_fixed), dtype=torch.float32)
for _ in range(2000):
    state = torch.as_tensor(v_rng.integers(N_STATES, size=256))
    action = torch.as_tensor(
        np.minimum((v_rng.random((256, 1)) > pi_fixed[state].cumsum(1)).sum(1), N_ACTIONS - 1)
    )
    target = Q_torch[state, action] - ALPHA * log_pi_table[state, action]  # one-sample target
    loss = 0.5 * ((V_psi[state] - target) ** 2).mean()  # J_V
    v_optimizer.zero_grad()
    loss.backward()
    v_optimizer.step()
    v_schedule.step()

V_learned = V_psi.detach().double().numpy()
print("exact soft V^pi:", tidy(V_exact, 2))
v_error = np.abs(V_learned - V_exact).max()
assert v_error < 0.03  # any seed of v_rng: 40 pass; at 95 %, under 1e-6 fail (see section 1)
print("V_psi after 2000 steps on J_V matches it to within 0.03 in every state")
# Without the entropy term the same regression learns the hard value instead: off by alpha H.
gap = V_exact - (pi_fixed * Q_exact).sum(1)
assert np.allclose(gap, ALPHA * tabular.policy_entropy(pi_fixed))
print(f"leaving out -alpha log pi would miss alpha H(pi(.|s)), up to {gap.max():.3f} here")

# %% [markdown]
# ## 8. Quiz

# %%
quiz = Quiz(
    [
        Question(
            "A transition ends because the episode hit its time limit (truncated = 1, "
            "terminated = 0). What should the soft Bellman target be?",
            [
                "y = r: the episode is over, there is nothing left to bootstrap from",
                "y = r + γ V(s'): s' still has a future, we merely stopped watching",
                "The transition must be dropped from the replay buffer",
                "y = r + V(s') without the discount, to make up for the cut",
            ],
            answer=1,
            explanations=[
                "That is the target for a TRUE terminal state. Treating a time limit the same "
                "way teaches the critic that the world ends at step T: near the limit Q is "
                "pulled towards r alone and misses γ V(s'), too low where future values are "
                "positive and too high where they are negative (as on Pendulum).",
                "Right: only true termination multiplies V(s') by zero. The time limit is a "
                "property of our experiment, not of the MDP.",
                "Not needed, and wasteful: the transition (s, a, r, s') is perfectly valid "
                "data; only its bootstrapping must be handled right.",
                "No: the discount is part of the value's definition and does not depend on "
                "why the episode stopped.",
            ],
        ),
        Question(
            "In section 2, what does τ = 1 in polyak_update mean?",
            [
                "The target critic never changes",
                "The target critic is the online critic after every step: there is no target "
                "network",
                "The target critic averages the online critic over the last 1000 steps",
                "Training stops after one step",
            ],
            answer=1,
            explanations=[
                "That would be τ = 0 (which polyak_update refuses): the target would be frozen at "
                "its initial value forever.",
                "Right: θ̄ ← 0·θ̄ + 1·θ copies the online parameters. Fastest propagation, but "
                "the target moves with every noisy step.",
                "That describes τ ≈ 0.001; the averaging window is about 1/τ steps.",
                "No: τ only affects how the target critic follows the online one.",
            ],
        ),
        Question(
            "Why does a single critic overestimate the soft value of the next state, even when "
            "its errors have mean zero?",
            [
                "Because the entropy bonus is always positive",
                "Because the soft value α log Σ exp(Q/α) is convex in Q, so by Jensen's "
                "inequality the mean of the noisy value exceeds the value of the mean",
                "Because Adam has a bias towards large values",
                "It does not: zero-mean errors give a zero-mean error in V",
            ],
            answer=1,
            explanations=[
                "The entropy bonus is part of the exact value too; section 3 measures the bias "
                "against the exact soft value, which includes it.",
                "Right: a (soft) maximum picks out the actions whose noise happens to be "
                "positive. Bootstrapping then passes the bias on, roughly amplified by "
                "γ/(1 − γ).",
                "The bias appears without any optimiser at all, in section 3's noise model.",
                "That would be true for a linear function of Q; the (soft) maximum is not linear.",
            ],
        ),
        Question(
            "The temperature loss is −log α · mean[log π(a|s) + H̄]. The policy's entropy is "
            "currently ABOVE the target H̄. What does one gradient-descent step do?",
            [
                "It raises α, so the policy becomes even more random",
                "It lowers α, so the actor's target softmax(Q/α) becomes sharper and the "
                "entropy falls",
                "It changes the policy's logits directly",
                "Nothing, as long as the critic is fixed",
            ],
            answer=1,
            explanations=[
                "The gradient with respect to log α is H(π) − H̄ > 0, so descent DEcreases log α.",
                "Right: d loss/d log α = H(π) − H̄ > 0, so log α goes down; the next actor steps "
                "then move towards a sharper Boltzmann policy.",
                "No: the bracket is detached, so the temperature loss only moves α; the actor "
                "reacts through its own loss.",
                "The temperature step does not involve the critic at all; section 5 keeps the "
                "critic fixed and α still converges.",
            ],
        ),
        Question(
            "In the interleaved loop of section 6, where does the next action a' in the "
            "critic's target come from?",
            [
                "From the replay buffer: the action the agent took after s'",
                "From the current actor: an expectation over a' ~ π(·|s')",
                "It is the action with the largest Q̄(s', a')",
                "It is the same action a that was taken in s",
            ],
            answer=1,
            explanations=[
                "Such an action (if it were stored) belongs to an old behaviour policy; using it "
                "would evaluate that old policy, not the current one.",
                "Right: the critic evaluates the policy being learned, so a' is drawn from (here: "
                "averaged exactly over) the current actor.",
                "That would be Q-learning's hard maximum; SAC's soft target averages over the "
                "policy and adds the entropy term instead.",
                "No: a belongs to s; at s' the policy chooses afresh.",
            ],
        ),
    ]
    + bank_quiz(
        ids=[
            "vn-loss",
            "vn-why-dropped",
            "tq-bias-sign",
            "tn-ema",
            "temp-dual-multiplier",
            "temp-dual-slack",
        ]
    ).questions,
    title="Notebook 03: soft Bellman critics",
)
quiz.show()

# %% [markdown]
# The feedback a student would see for choosing option A of question 1, and option B of
# question 4:

# %%
print(quiz.check(0, 0))
print(quiz.check(3, 1))
