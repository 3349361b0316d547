"""The SAC learning rules of minisac.losses and minisac.nets, run on a small random MDP with
one-hot state features, converge to the exact answers of the tabular oracle:

* a neural twin critic trained from sampled transitions reaches the exact soft Q^π of a fixed
  policy (max error < 0.1);
* actor-loss gradient steps reach soft_policy_improvement of a fixed critic (< 1e-3);
* temperature-loss steps drive the mean policy entropy to its target (< 5e-3 nats);
* critic and actor interleaved reach the soft-optimal policy of soft_policy_iteration
  (policy < 0.03, Q < 0.2), and with the temperature learned as well, the soft-optimal policy
  at the learned α, whose entropy is the target (policy < 0.03, entropy < 0.02 nats).

These are the claims of notebook 03, made small enough for CI (a few seconds each).
"""

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from scipy.optimize import brentq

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

torch.set_num_threads(1)

N_STATES, N_ACTIONS, ALPHA = 6, 3, 0.5
ONE_HOT = torch.eye(N_STATES)


@pytest.fixture(scope="module")
def mdp():
    return random_mdp(N_STATES, N_ACTIONS, gamma=0.9, seed=7)


def sample(mdp, batch_size, rng):
    """Uniform (s, a), s' ~ P(·|s, a), r = R(s, a): index tensors and rewards."""
    s = rng.integers(N_STATES, size=batch_size)
    a = rng.integers(N_ACTIONS, size=batch_size)
    cumulative = mdp.P[s, a].cumsum(axis=-1)  # (B, S)
    s_next = np.minimum((rng.random(batch_size)[:, None] > cumulative).sum(-1), N_STATES - 1)
    r = torch.as_tensor(mdp.R[s, a], dtype=torch.float32)
    return torch.as_tensor(s), torch.as_tensor(a), r, torch.as_tensor(s_next)


def q_table(critic) -> np.ndarray:
    with torch.no_grad():
        return critic(ONE_HOT).double().numpy()  # (n_critics, S, A)


def linear_decay(optimizer, steps):
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda t: max(0.02, 1.0 - t / steps))


def run_sac(mdp, *, steps, lr, fixed_pi=None, alpha=ALPHA, target_entropy=None, seed=0):
    """Soft actor-critic with discrete actions, exact expectations over actions.

    fixed_pi: evaluate this (S, A) policy (no actor); otherwise learn a softmax MLP actor.
    target_entropy: if given, learn α with the temperature loss (starting from ``alpha``).
    The targets are fast (τ = 0.05) and the step sizes decay linearly to 2 %, so that a couple
    of thousand steps suffice on this small MDP. Returns (critic, policy (S, A), final α).
    """
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    batch_size, tau = 128, 0.05
    critic = DiscreteTwinQ(N_STATES, N_ACTIONS, hidden=(64,), n_critics=2)
    target_critic = target_copy(critic)
    critic_opt = torch.optim.Adam(critic.parameters(), lr=lr)
    schedules = [linear_decay(critic_opt, steps)]
    if fixed_pi is None:
        actor = mlp(N_STATES, N_ACTIONS, hidden=(64,))
        actor_opt = torch.optim.Adam(actor.parameters(), lr=lr)
        schedules.append(linear_decay(actor_opt, steps))

        def log_policy(obs):
            return F.log_softmax(actor(obs), dim=-1)

    else:
        fixed_log_pi = torch.log(torch.tensor(fixed_pi, dtype=torch.float32))

        def log_policy(obs):
            return fixed_log_pi[obs.argmax(dim=-1)]

    log_alpha = torch.tensor(float(np.log(alpha)), requires_grad=True)
    alpha_opt = torch.optim.Adam([log_alpha], lr=3e-3)

    for _ in range(steps):
        s, a, r, s_next = sample(mdp, batch_size, rng)
        obs, next_obs = ONE_HOT[s], ONE_HOT[s_next]
        alpha_now = log_alpha.exp()
        with torch.no_grad():
            next_log_probs = log_policy(next_obs)
            y = soft_bellman_target(
                r,
                torch.zeros(batch_size),
                target_critic(next_obs),
                next_log_probs,
                alpha_now,
                mdp.gamma,
                next_probs=next_log_probs.exp(),
            )
        q = critic(obs)[:, torch.arange(batch_size), a]  # (2, B)
        critic_opt.zero_grad()
        critic_loss(q, y).backward()
        critic_opt.step()
        if fixed_pi is None:
            log_probs = log_policy(obs)
            with frozen(critic):
                q_all = critic(obs)
            actor_opt.zero_grad()
            actor_loss(log_probs, q_all, alpha_now, probs=log_probs.exp()).backward()
            actor_opt.step()
            if target_entropy is not None:
                log_probs = log_probs.detach()
                alpha_opt.zero_grad()
                temperature_loss(
                    log_alpha, log_probs, target_entropy, probs=log_probs.exp()
                ).backward()
                alpha_opt.step()
        polyak_update(target_critic, critic, tau)
        for schedule in schedules:
            schedule.step()

    with torch.no_grad():
        pi = log_policy(ONE_HOT).exp().double().numpy()
    return critic, pi, float(log_alpha.detach().exp())


def test_neural_critic_reaches_exact_soft_q_of_a_fixed_policy(mdp):
    pi = np.random.default_rng(0).dirichlet(np.ones(N_ACTIONS), size=N_STATES)
    critic, _, _ = run_sac(mdp, steps=3000, lr=3e-3, fixed_pi=pi)
    Q_exact = tabular.soft_policy_evaluation(mdp, pi, ALPHA)
    error = np.abs(q_table(critic) - Q_exact[None]).max()
    assert error < 0.1, f"max |Q_i − Q^π| = {error:.4f}"


def test_actor_updates_reach_soft_policy_improvement_of_a_fixed_critic():
    rng = np.random.default_rng(1)
    Q = rng.normal(size=(N_STATES, N_ACTIONS)) * 2.0
    q_values = torch.tensor(Q, dtype=torch.float32)[None]  # one critic: (1, S, A)
    logits = torch.zeros(N_STATES, N_ACTIONS, requires_grad=True)
    optimizer = torch.optim.SGD([logits], lr=20.0)  # Adam jitters near an exact optimum
    for _ in range(1200):
        log_probs = F.log_softmax(logits, dim=-1)
        loss = actor_loss(log_probs, q_values, ALPHA, probs=log_probs.exp())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    pi = F.softmax(logits, dim=-1).detach().double().numpy()
    gap = np.abs(pi - tabular.soft_policy_improvement(Q, ALPHA)).max()
    assert gap < 1e-3, f"max |π − softmax(Q/α)| = {gap:.2e}"


def test_temperature_updates_reach_the_target_entropy():
    rng = np.random.default_rng(2)
    Q = rng.normal(size=(N_STATES, N_ACTIONS)) * 2.0
    q_values = torch.tensor(Q, dtype=torch.float32)[None]
    target_entropy = 0.5
    logits = torch.zeros(N_STATES, N_ACTIONS, requires_grad=True)
    log_alpha = torch.zeros((), requires_grad=True)
    actor_opt = torch.optim.SGD([logits], lr=20.0)
    alpha_opt = torch.optim.Adam([log_alpha], lr=0.01)
    for _ in range(2000):
        log_probs = F.log_softmax(logits, dim=-1)
        actor_opt.zero_grad()
        actor_loss(log_probs, q_values, log_alpha.exp(), probs=log_probs.exp()).backward()
        actor_opt.step()
        assert log_alpha.grad is None or float(log_alpha.grad) == 0.0  # α detached for the actor
        log_probs = F.log_softmax(logits, dim=-1)
        alpha_opt.zero_grad()
        temperature_loss(log_alpha, log_probs, target_entropy, probs=log_probs.exp()).backward()
        alpha_opt.step()
        alpha_opt.zero_grad()
    pi = F.softmax(logits, dim=-1).detach().double().numpy()
    entropy = tabular.policy_entropy(pi).mean()
    assert abs(entropy - target_entropy) < 5e-3, entropy

    def mean_entropy_at(alpha):
        return tabular.policy_entropy(tabular.soft_policy_improvement(Q, alpha)).mean()

    alpha_star = brentq(lambda x: mean_entropy_at(x) - target_entropy, 1e-3, 1e3)
    alpha = float(log_alpha.detach().exp())
    assert abs(alpha - alpha_star) < 0.01 * alpha_star, (alpha, alpha_star)


def test_actor_and_critic_reach_the_soft_optimal_policy(mdp):
    critic, pi, _ = run_sac(mdp, steps=2000, lr=5e-3)
    pi_star, Q_star = tabular.soft_policy_iteration(mdp, ALPHA)
    policy_gap = np.abs(pi - pi_star).max()
    q_gap = np.abs(q_table(critic) - Q_star[None]).max()
    assert policy_gap < 0.03, f"max |π − π*| = {policy_gap:.4f}"
    assert q_gap < 0.2, f"max |Q_i − Q*| = {q_gap:.4f}"


def test_actor_critic_and_temperature_reach_the_soft_optimal_policy_at_target_entropy(mdp):
    target_entropy = 0.6
    _, pi, alpha = run_sac(mdp, steps=2000, lr=5e-3, target_entropy=target_entropy, alpha=1.0)
    pi_star, _ = tabular.soft_policy_iteration(mdp, alpha)
    policy_gap = np.abs(pi - pi_star).max()
    entropy = tabular.policy_entropy(pi).mean()
    assert policy_gap < 0.03, f"max |π − π*(α={alpha:.3f})| = {policy_gap:.4f}"
    assert abs(entropy - target_entropy) < 0.02, entropy
