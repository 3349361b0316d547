# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Exercise 03: the five SAC losses
#
# **Lesson:** `notebooks/03_soft_bellman_critics.ipynb`. Open it beside this sheet.
#
# Notebook 03 trains soft critics, actors and temperatures with `minisac.losses`. Here you write
# those five pieces yourself, in their **discrete-action** form, where every expectation over
# actions is an exact sum. Fill in each cell marked `# YOUR CODE HERE`, run it, then run the check
# below it. A check compares your function with `minisac.losses` on a random batch (and the target
# also with the exact tabular oracle), and when they disagree it names the mistake that most likely
# explains the difference.
#
# Conventions (Haarnoja et al. 2018):
#
# $$Q(s,a) = r(s,a) + \gamma\, \mathbb{E}_{s'}[V(s')], \qquad
# V(s) = \sum_a \pi(a\mid s)\,\big[Q(s,a) - \alpha \log \pi(a\mid s)\big].$$
#
# Shapes: `B` transitions, `A` actions, `n` critics (SAC uses `n = 2`). Critic outputs put the
# critic index first: `(n, B, A)`. The temperature is learned as `log_alpha`; the training loop
# passes `alpha = log_alpha.exp()`, a tensor that **carries a gradient**. Only the temperature
# loss may send gradient into it.

# %%
import torch

import minisac.check.sheet03_soft_bellman as check

torch.set_num_threads(1)


# %% [markdown]
# ## 1. The soft Bellman target
#
# A replay batch is a dict of tensors:
#
# | key | shape | meaning |
# |---|---|---|
# | `obs` | (B, S) | the state s (one-hot) |
# | `action` | (B,) int64 | the action the agent took **in s** |
# | `reward` | (B,) | r |
# | `next_obs` | (B, S) | the next state s' |
# | `terminated` | (B,) 0/1 | s' is a true terminal state: it has no future |
# | `truncated` | (B,) 0/1 | a time limit cut the episode at s': s' still has a future |
#
# The training loop has already evaluated the **target** critics at s' for every action,
# `next_q` of shape `(n, B, A)`, and the **current** policy at s', `next_probs` and
# `next_log_probs` of shape `(B, A)`. Return the target, shape `(B,)`:
#
# $$y = r + \gamma\,(1 - \text{terminated}) \sum_{a'} \pi(a'\mid s')
# \Big[\min_i \bar Q_i(s', a') - \alpha \log \pi(a'\mid s')\Big].$$
#
# Things to get right: the target is a constant (no gradient into anything, α included); the
# next action comes from the current policy, not from the buffer; only true termination stops
# bootstrapping; clipped double-Q takes the minimum.


# %% minisac={"exercise": "soft_bellman_target"}
def soft_bellman_target(batch, next_q, next_probs, next_log_probs, alpha, gamma):
    """y = r + γ (1 − terminated) Σ_a' π(a'|s') [min_i Q̄_i(s', a') − α log π(a'|s')], shape (B,).

    float64 throughout, compared at 1e-8 (absolute and relative). A truncated
    transition still bootstraps. No gradient flows from y into next_q, the policy or α.
    The inputs are not modified.
    """
    ### BEGIN SOLUTION
    with torch.no_grad():
        min_next_q = next_q.min(dim=0).values  # (B, A)  clipped double-Q
        soft_next_q = min_next_q - alpha * next_log_probs  # (B, A)  Q̄ − α log π
        next_v = (next_probs * soft_next_q).sum(dim=-1)  # (B,)  V(s') = E_{a'~π}[...]
        not_done = 1.0 - batch["terminated"]  # (B,)  truncated transitions still bootstrap
        return batch["reward"] + gamma * not_done * next_v
    ### END SOLUTION


# %% minisac={"check": "soft_bellman_target"}
check.check_soft_bellman_target(soft_bellman_target)


# %% [markdown]
# ## 2. The critic loss
#
# `q_all` `(n, B, A)` holds the **online** critics at s for every action; `action` `(B,)` is the
# action from the buffer; `target` `(B,)` comes from exercise 1. Each critic regresses its own
# $Q_i(s, a)$ on the same target. Return the scalar
#
# $$\mathcal{L}_Q = \tfrac12 \sum_i \operatorname{mean}_B \big(Q_i(s, a) - y\big)^2 .$$
#
# (The ½ and the sum over critics are this course's convention, the same as Stable-Baselines3
# 2.9's, `stable_baselines3/sac/sac.py`.)
# Only the critics may receive a gradient. Tip: `q_all[:, torch.arange(B), action]` picks
# $Q_i(s_b, a_b)$ for every critic.


# %% minisac={"exercise": "critic_loss"}
def critic_loss(q_all, action, target):
    """½ Σ_i mean_B (Q_i(s, a) − y)², a scalar; the gradient flows only into q_all.

    float64 throughout, value and gradient compared at 1e-8 (absolute and relative).
    The inputs are not modified.
    """
    ### BEGIN SOLUTION
    rows = torch.arange(action.shape[0])
    q_sa = q_all[:, rows, action]  # (n, B)  Q_i(s_b, a_b)
    squared_error = (q_sa - target.detach()).pow(2)  # (n, B)
    return 0.5 * squared_error.mean(dim=1).sum()
    ### END SOLUTION


# %% minisac={"check": "critic_loss"}
check.check_critic_loss(critic_loss)


# %% [markdown]
# ## 3. Polyak averaging of the target critics
#
# Move every parameter of the `target` network a fraction `tau` of the way towards the
# corresponding parameter of the `source` (online) network, **in place**:
#
# $$\bar\theta \leftarrow (1 - \tau)\,\bar\theta + \tau\,\theta .$$
#
# `tau = 1` copies the source; SAC uses `tau = 0.005`. The source must not change, and the update
# must not be recorded by autograd. Return nothing.


# %% minisac={"exercise": "polyak_update"}
def polyak_update(target, source, tau):
    """θ̄ ← (1 − τ) θ̄ + τ θ for every parameter, in place, without autograd.

    Every parameter, biases included; the target's parameters stay the same tensor
    objects; the source is not modified. Returns None.
    """
    ### BEGIN SOLUTION
    with torch.no_grad():
        for p_target, p_source in zip(target.parameters(), source.parameters()):
            p_target.mul_(1.0 - tau).add_(tau * p_source)
    ### END SOLUTION


# %% minisac={"check": "polyak_update"}
check.check_polyak_update(polyak_update)


# %% [markdown]
# ## 4. The actor loss
#
# `probs` and `log_probs` `(B, A)` come from the actor's softmax logits, so they carry the actor's
# gradient; `q_values` `(n, B, A)` are the critics at s (computed inside `minisac.nets.frozen`, so
# they are constants here). Return the scalar
#
# $$\mathcal{L}_\pi = \operatorname{mean}_B \sum_a \pi(a\mid s)\,
# \Big[\alpha \log \pi(a\mid s) - \min_i Q_i(s, a)\Big].$$
#
# It equals $\alpha\,\mathrm{KL}\big(\pi \,\|\, \exp(Q/\alpha)/Z\big) - \alpha \log Z$, so its
# minimiser is the Boltzmann policy $\operatorname{softmax}(Q/\alpha)$. α is a constant for the
# actor: it has its own loss.


# %% minisac={"exercise": "actor_loss"}
def actor_loss(probs, log_probs, q_values, alpha):
    """mean_B Σ_a π(a|s) [α log π(a|s) − min_i Q_i(s, a)], a scalar; α is detached.

    float64, value and gradient (through both probs and log_probs) compared at 1e-8
    (absolute and relative). The inputs are not modified.
    """
    ### BEGIN SOLUTION
    alpha = alpha.detach()
    min_q = q_values.min(dim=0).values  # (B, A)
    per_state = (probs * (alpha * log_probs - min_q)).sum(dim=-1)  # (B,)
    return per_state.mean()
    ### END SOLUTION


# %% minisac={"check": "actor_loss"}
check.check_actor_loss(actor_loss)


# %% [markdown]
# ## 5. The temperature loss
#
# SAC tunes α so that the policy's entropy stays near a target $\bar{\mathcal H}$. With
# `log_alpha` a scalar tensor that requires a gradient, return the scalar
#
# $$\mathcal{L}_\alpha = -\log\alpha \cdot \operatorname{mean}_B
# \Big[\sum_a \pi(a\mid s)\log\pi(a\mid s) + \bar{\mathcal H}\Big],$$
#
# with the bracket treated as a constant. Its gradient is
# $\partial\mathcal{L}_\alpha / \partial\log\alpha = \mathcal H(\pi) - \bar{\mathcal H}$: gradient
# descent raises α when the entropy is below target and lowers it when above. The policy must not
# receive a gradient from this loss.


# %% minisac={"exercise": "temperature_loss"}
def temperature_loss(log_alpha, probs, log_probs, target_entropy):
    """−log α · mean_B[Σ_a π log π + H̄], a scalar; the gradient flows only into log_alpha.

    The α-form −α · mean_B[Σ_a π log π + H̄] is accepted too (CleanRL's continuous SAC
    uses it; its sac_atari.py also averages over the actions, which divides it by their
    number): the same zero of the gradient, where the mean entropy equals H̄, and a
    gradient α times the log-α form's. float64, compared at 1e-8 (absolute and
    relative). The inputs are not modified.
    """
    ### BEGIN SOLUTION
    expected_log_prob = (probs * log_probs).sum(dim=-1).detach()  # (B,)  = −H(π(·|s))
    return -(log_alpha * (expected_log_prob + target_entropy)).mean()
    ### END SOLUTION


# %% minisac={"check": "temperature_loss"}
check.check_temperature_loss(temperature_loss)

# %% [markdown]
# ## What you built
#
# These five functions are the whole learning rule of SAC, up to the sampling of continuous
# actions. Notebook 03 uses `minisac.losses`, which computes the same quantities and also handles
# the continuous case, where the sums over actions become one sampled, reparameterised action.
