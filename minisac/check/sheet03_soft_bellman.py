"""Checks for sheet 03 (``03_soft_bellman_critics_exercises``): the soft Bellman target, the
critic loss, Polyak averaging, the actor loss and the temperature loss, all for DISCRETE actions
(exact expectations).

The exercise signatures (shapes: ``B`` transitions, ``A`` actions, ``n`` critics)::

    soft_bellman_target(batch, next_q, next_probs, next_log_probs, alpha, gamma) -> y (B,)
    critic_loss(q_all, action, target) -> scalar
    polyak_update(target, source, tau) -> None  (in place)
    actor_loss(probs, log_probs, q_values, alpha) -> scalar
    temperature_loss(log_alpha, probs, log_probs, target_entropy) -> scalar

``batch`` is a replay-buffer batch: a dict of tensors ``obs`` (B, S) one-hot, ``action`` (B,)
int64, ``reward`` (B,), ``next_obs`` (B, S), ``terminated`` (B,) and ``truncated`` (B,) as
float 0/1. ``alpha`` is a scalar tensor ``log_alpha.exp()`` that carries a gradient, as in a
training loop that learns the temperature; the losses must not pass gradient into it.

Each check compares with :mod:`minisac.losses` on a seeded random batch (float64); the target is
also compared with the tabular oracle :func:`minisac.tabular.soft_bellman_operator`. When the
answer is wrong, known-wrong variants (entropy sign flipped, max instead of min, the buffer's
action instead of the policy's, no done mask, truncation treated as termination, ...) are tried
to name the likely mistake; gradients are checked where they matter.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from minisac import losses, tabular
from minisac.check.common import (
    CheckFailed,
    call_student,
    compare,
    compare_value_and_grad,
    gradients,
    passed,
    snapshot,
    unchanged,
)
from minisac.gridworlds import random_mdp
from minisac.nets import mlp, target_copy

__all__ = [
    "check_actor_loss",
    "check_critic_loss",
    "check_polyak_update",
    "check_soft_bellman_target",
    "check_temperature_loss",
]


# (terminated, truncated) for the first rows of every random batch: each combination appears.
_DONE_PATTERN = ((0.0, 1.0), (1.0, 0.0), (0.0, 0.0), (1.0, 1.0), (0.0, 1.0))


# ----------------------------------------------------------------------------------------------
# Input generators and small helpers
# ----------------------------------------------------------------------------------------------
def _tensor(array, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    return torch.as_tensor(np.array(array), dtype=dtype)


def _sizes(rng: np.random.Generator) -> tuple[int, int, int]:
    """(B, S, A), all different from each other and from n_critics = 2 (wrong axes show up)."""
    batch = int(rng.choice([7, 9, 11]))
    n_states = int(rng.choice([5, 6]))
    n_actions = int(rng.choice([3, 4]))
    return batch, n_states, n_actions


def _replay_batch(rng: np.random.Generator, batch: int, n_states: int, n_actions: int) -> dict:
    """A random replay batch; its first rows cover every (terminated, truncated) combination."""
    done = np.zeros((batch, 2))
    done[: len(_DONE_PATTERN)] = _DONE_PATTERN
    done = done[rng.permutation(batch)]
    eye = torch.eye(n_states, dtype=torch.float64)
    return {
        "obs": eye[rng.integers(n_states, size=batch)],
        "action": torch.as_tensor(rng.integers(n_actions, size=batch), dtype=torch.int64),
        "reward": _tensor(rng.normal(size=batch)),
        "next_obs": eye[rng.integers(n_states, size=batch)],
        "terminated": _tensor(done[:, 0]),
        "truncated": _tensor(done[:, 1]),
    }


def _copy_batch(batch: dict) -> dict:
    return {key: value.clone() for key, value in batch.items()}


def _policy(rng: np.random.Generator, shape, spread: float = 1.5) -> torch.Tensor:
    """Random logits (leaf, requires_grad) of a softmax policy."""
    return _tensor(rng.normal(size=shape) * spread).requires_grad_(True)


def _learned_alpha(rng: np.random.Generator) -> tuple[float, torch.Tensor, torch.Tensor]:
    """(α, log_alpha leaf with requires_grad, α = log_alpha.exp() carrying a gradient)."""
    alpha = float(rng.choice([0.2, 0.35, 0.6]))
    log_alpha = torch.tensor(math.log(alpha), dtype=torch.float64, requires_grad=True)
    return alpha, log_alpha, log_alpha.exp()


def _require_tensor(name: str, got) -> torch.Tensor:
    if not isinstance(got, torch.Tensor):
        raise CheckFailed(
            f"{name}: expected a torch tensor, got {type(got).__name__}.\n"
            "Likely mistake: you used numpy, .item() or Python math; use torch operations."
        )
    return got


def _require_scalar(name: str, got: torch.Tensor, mistakes: dict[str, tuple]) -> None:
    if got.dim() == 0:
        return
    message = f"{name}: a loss must be a scalar (shape ()), got shape {tuple(got.shape)}."
    for description, shape in mistakes.items():
        if tuple(got.shape) == tuple(shape):
            message += f"\nLikely mistake: {description}."
            break
    raise CheckFailed(message)


def _grad(name: str, out: torch.Tensor, wrt: torch.Tensor) -> torch.Tensor:
    """d out.sum() / d wrt, zeros when no gradient flows."""
    (grad,) = gradients(name, out, [wrt])
    return torch.zeros_like(wrt) if grad is None else grad


def _carries_gradient(name: str, out: torch.Tensor, wrt: torch.Tensor) -> bool:
    return bool(_grad(name, out, wrt).abs().max() > 0)


def _leaf(t: torch.Tensor) -> torch.Tensor:
    """A fresh copy of ``t`` that requires grad (reference and student each get their own)."""
    return t.detach().clone().requires_grad_(True)


def _call_unchanged(name: str, fn: Callable, args: dict, *more):
    """Call the student with ``args`` (named for messages), then ``more``, positionally.

    Every exercise here promises not to modify its inputs (Polyak moves only the target): an
    in-place change of any tensor in ``args`` is reported as the mistake it is.
    """
    watched = {k: v for k, v in args.items() if isinstance(v, torch.Tensor | dict)}
    before = snapshot(watched)
    got = call_student(fn, *args.values(), *more, exercise=name)
    unchanged(name, before, watched)
    return got


def _expectation(probs: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
    return (probs * values).sum(-1)  # Σ_a π(a|s) values(s, a)


# ----------------------------------------------------------------------------------------------
# 1. Soft Bellman target
# ----------------------------------------------------------------------------------------------
def check_soft_bellman_target(fn: Callable, seed: int = 0) -> None:
    """``fn(batch, next_q, next_probs, next_log_probs, alpha, gamma) -> y`` of shape (B,).

    y = r + γ (1 − terminated) Σ_a' π(a'|s') [min_i Q̄_i(s', a') − α log π(a'|s')],
    with no gradient. Compared with :func:`minisac.losses.soft_bellman_target` on a random batch
    in which truncated and terminated transitions both occur, then on every (s, a, s') of a
    random MDP, where the P-weighted average of the targets over s' must equal the oracle's
    :func:`minisac.tabular.soft_bellman_operator`.
    """
    name = "soft_bellman_target"
    rng = np.random.default_rng(seed)
    batch_size, n_states, n_actions = _sizes(rng)
    batch = _replay_batch(rng, batch_size, n_states, n_actions)
    next_q = _tensor(rng.normal(size=(2, batch_size, n_actions)) * 2.0).requires_grad_(True)
    logits = _policy(rng, (batch_size, n_actions))
    next_log_probs = F.log_softmax(logits, dim=-1)  # (B, A), carries a gradient
    next_probs = next_log_probs.exp()
    alpha, log_alpha, alpha_t = _learned_alpha(rng)
    gamma = float(rng.choice([0.9, 0.95, 0.99]))
    inputs = (
        f"a random batch with B={batch_size}, A={n_actions}, 2 critics, alpha={alpha}, "
        f"gamma={gamma} (seed {seed}), where some transitions are truncated and some terminated"
    )
    r, term, trunc = batch["reward"], batch["terminated"], batch["truncated"]
    a_buffer = batch["action"]
    with torch.no_grad():
        q, lp, p = next_q.detach(), next_log_probs.detach(), next_probs.detach()
        q_min = q.min(0).values  # (B, A)
        v = _expectation(p, q_min - alpha * lp)  # (B,)
        expected = losses.soft_bellman_target(r, term, q, lp, alpha, gamma, next_probs=p)

        def target(next_v, not_done=1.0 - term):
            return r + gamma * not_done * next_v

        q_buffer = q_min.gather(1, a_buffer[:, None]).squeeze(1)  # Q̄(s', a_buffer)
        lp_buffer = lp.gather(1, a_buffer[:, None]).squeeze(1)
        mistakes = {
            "the entropy sign is flipped: V(s') = Σ π (Q̄ − α log π), not Σ π (Q̄ + α log π)": (
                target(_expectation(p, q_min + alpha * lp))
            ),
            "the entropy bonus −α log π is missing (this is the hard expected-SARSA target)": (
                target(_expectation(p, q_min))
            ),
            "you used the max over the two critics; clipped double-Q takes the MIN": target(
                _expectation(p, q.max(0).values - alpha * lp)
            ),
            "you averaged the two critics; clipped double-Q takes their MIN": target(
                _expectation(p, q.mean(0) - alpha * lp)
            ),
            "you used only the first critic; take the min over critics, next_q.min(dim=0)": target(
                _expectation(p, q[0] - alpha * lp)
            ),
            "the next action was taken from the replay buffer (batch['action'], the action at s) "
            "instead of the CURRENT policy at s'; average over a' ~ π(·|s') with next_probs": (
                target(q_buffer - alpha * lp_buffer)
            ),
            "the next action was taken from the replay buffer (batch['action']) and the entropy "
            "term dropped; the target averages over the current policy's a' ~ π(·|s')": (
                target(q_buffer)
            ),
            "the π-weights are missing: V(s') = Σ_a' π(a'|s') [...], not Σ_a' [...]": target(
                (q_min - alpha * lp).sum(-1)
            ),
            "you averaged uniformly over next actions; weight them by π(a'|s') (next_probs)": (
                target((q_min - alpha * lp).mean(-1))
            ),
            "you maximised over next actions (a Q-learning target); SAC's critic evaluates the "
            "current policy: average over a' ~ π(·|s')": target(q_min.max(-1).values),
            "there is no done mask: a TERMINATED transition must not bootstrap, multiply "
            "γ V(s') by (1 − terminated)": target(v, torch.ones_like(term)),
            "a TRUNCATED transition (time limit, terminated=0) was treated as terminal; only "
            "true termination stops bootstrapping, use (1 − terminated), not "
            "(1 − (terminated or truncated))": target(v, 1.0 - torch.maximum(term, trunc)),
            "the done mask is inverted: multiply by (1 − terminated), not by terminated": target(
                v, term
            ),
            "the discount γ is missing in front of V(s')": r + (1.0 - term) * v,
        }
    args = {
        "batch": _copy_batch(batch),
        "next_q": next_q,
        "next_probs": next_probs,
        "next_log_probs": next_log_probs,
        "alpha": alpha_t,
    }
    got = _require_tensor(name, _call_unchanged(name, fn, args, gamma))
    compare(
        name,
        got,
        expected,
        inputs=inputs,
        atol=1e-8,
        rtol=1e-8,
        mistakes=mistakes,
        hint="y = r + γ (1 − terminated) Σ_a' π(a'|s') [min_i Q̄_i(s', a') − α log π(a'|s')].",
    )
    if _carries_gradient(name, got, log_alpha):
        raise CheckFailed(
            f"{name}: your target carries a gradient into α (log_alpha) for {inputs}.\n"
            "Likely mistake: α is not detached. The target is a constant: compute it under "
            "`with torch.no_grad():` (or use alpha.detach())."
        )
    if _carries_gradient(name, got, next_q) or _carries_gradient(name, got, logits):
        raise CheckFailed(
            f"{name}: your target carries a gradient into next_q or the policy for {inputs}.\n"
            "Likely mistake: the target is not detached. It is a regression target, a constant: "
            "compute it under `with torch.no_grad():`."
        )

    # The oracle: every (s, a, s') of a random MDP. Averaged over s' ~ P(·|s, a), the targets
    # are one soft Bellman backup. Every transition is marked truncated at random: a time limit
    # must change nothing, the states still have a future.
    mdp = random_mdp(n_states, n_actions, gamma=gamma, seed=int(rng.integers(1 << 30)))
    Q = rng.normal(size=(n_states, n_actions))
    pi = rng.dirichlet(np.ones(n_actions), size=n_states)
    s, a, s_next = (
        idx.ravel() for idx in np.meshgrid(*(np.arange(k) for k in mdp.P.shape), indexing="ij")
    )
    n = s.size
    eye = torch.eye(n_states, dtype=torch.float64)
    oracle_batch = {
        "obs": eye[s],
        "action": torch.as_tensor(a, dtype=torch.int64),
        "reward": _tensor(mdp.R[s, a]),
        "next_obs": eye[s_next],
        "terminated": torch.zeros(n, dtype=torch.float64),
        "truncated": _tensor(rng.integers(2, size=n)),
    }
    q_table = _tensor(Q[s_next])  # (n, A)
    oracle_q = torch.stack([q_table, q_table + 0.5])  # the second critic is larger: min = Q
    oracle_alpha, _, _ = _learned_alpha(rng)
    backup = tabular.soft_bellman_operator(mdp, Q, pi, oracle_alpha)
    args = {
        "batch": oracle_batch,
        "next_q": oracle_q,
        "next_probs": _tensor(pi[s_next]),
        "next_log_probs": _tensor(np.log(pi[s_next])),
        "alpha": torch.tensor(oracle_alpha, dtype=torch.float64),
    }
    y = _require_tensor(name, _call_unchanged(name, fn, args, gamma))
    if tuple(y.shape) != (n,):
        raise CheckFailed(
            f"{name}: expected shape ({n},) for {n} transitions, got {tuple(y.shape)}."
        )
    averaged = (y.detach().double().reshape(mdp.P.shape) * _tensor(mdp.P)).sum(-1)  # (S, A)
    compare(
        name,
        averaged,
        backup,
        inputs=(
            f"every (s, a, s') of a random MDP (S={n_states}, A={n_actions}, seed {seed}), "
            "averaged over s' ~ P(·|s, a), compared with tabular.soft_bellman_operator"
        ),
        atol=1e-8,
        rtol=1e-8,
        hint="a time-limit truncation must not change the target; only `terminated` stops it.",
    )
    passed(
        name,
        "it matches minisac.losses, bootstraps through truncation, and its average over s' is "
        "the oracle's soft Bellman backup",
    )


# ----------------------------------------------------------------------------------------------
# 2. Critic loss
# ----------------------------------------------------------------------------------------------
def _critic_mistakes(q_sa: torch.Tensor, q_all: torch.Tensor, y: torch.Tensor) -> dict:
    """Known-wrong critic losses from Q_i(s, a) (n, B), every Q (n, B, A) and the target."""
    err = q_sa - y  # (n, B)
    return {
        "you averaged over the critics; the convention here SUMS the critics' losses: "
        "½ Σ_i mean_B (Q_i − y)²": 0.5 * err.pow(2).mean(),
        "the ½ is missing: this course uses the halved squared error ½ Σ_i mean_B (Q_i − y)² "
        "(F.mse_loss(q1, y) + F.mse_loss(q2, y) is twice that)": err.pow(2).mean(1).sum(),
        "you summed over the batch; take the MEAN over the batch": 0.5 * err.pow(2).sum(),
        "only the first critic is trained; both critics regress on the same target": (
            0.5 * err[0].pow(2).mean()
        ),
        "you regressed min_i Q_i on the target; each critic Q_i has its own squared error": (
            0.5 * (q_sa.min(0).values - y).pow(2).mean()
        ),
        "you regressed the Q-values of EVERY action on the target; gather the buffer action "
        "a, q_all.gather(2, ...)": 0.5 * (q_all - y[None, :, None]).pow(2).mean((1, 2)).sum(),
        "you averaged Q over actions instead of taking the buffer action's Q(s, a)": 0.5
        * (q_all.mean(-1) - y).pow(2).mean(1).sum(),
        "this is an absolute (L1) error; the critic loss is squared": (
            0.5 * err.abs().mean(1).sum()
        ),
    }


def check_critic_loss(fn: Callable, seed: int = 0) -> None:
    """``fn(q_all, action, target) -> ½ Σ_i mean_B (Q_i(s, a) − y)²`` (a scalar).

    ``q_all`` (n, B, A) are the online critics at s for every action, ``action`` (B,) the buffer
    action, ``target`` (B,). Compared with :func:`minisac.losses.critic_loss`; the gradient with
    respect to ``q_all`` must match and none may reach ``target``.
    """
    name = "critic_loss"
    rng = np.random.default_rng(seed)
    batch_size, _, n_actions = _sizes(rng)
    n_critics = 2
    q_all = _tensor(rng.normal(size=(n_critics, batch_size, n_actions))).requires_grad_(True)
    action = torch.as_tensor(rng.integers(n_actions, size=batch_size), dtype=torch.int64)
    target = _tensor(rng.normal(size=batch_size) * 1.5).requires_grad_(True)
    inputs = f"q_all of shape {(n_critics, batch_size, n_actions)} (seed {seed})"

    def gathered(q: torch.Tensor) -> torch.Tensor:
        index = action.view(1, -1, 1).expand(q.shape[0], -1, 1)
        return q.gather(2, index).squeeze(-1)  # (n, B)  Q_i(s, a_buffer)

    q_ref = _leaf(q_all)
    expected = losses.critic_loss(gathered(q_ref), target.detach())
    expected_grad = _grad(name, expected, q_ref)
    mistakes = _critic_mistakes(gathered(q_all).detach(), q_all.detach(), target.detach())

    got = _require_tensor(
        name,
        _call_unchanged(name, fn, {"q_all": q_all, "action": action.clone(), "target": target}),
    )
    _require_scalar(
        name,
        got,
        {
            "you returned one loss per critic; SUM them into one scalar": (n_critics,),
            "you returned the per-sample squared errors; average over the batch": (
                n_critics,
                batch_size,
            ),
        },
    )
    if _carries_gradient(name, got, target):
        raise CheckFailed(
            f"{name}: your loss sends a gradient into the target for {inputs}.\n"
            "Likely mistake: the target is not detached; use target.detach() so that only the "
            "online critics Q_i(s, a) are pulled towards y, not y towards them."
        )
    compare_value_and_grad(
        name,
        got,
        expected.detach(),
        {"q_all": q_all},
        {"q_all": expected_grad},
        inputs=inputs,
        atol=1e-8,
        rtol=1e-8,
        mistakes=mistakes,
        hint="gather Q_i(s, a) at the buffer action, then ½ Σ_i mean_B (Q_i(s, a) − y)².",
    )
    passed(name, "it matches minisac.losses.critic_loss, and only the critics get a gradient")


# ----------------------------------------------------------------------------------------------
# 3. Polyak averaging
# ----------------------------------------------------------------------------------------------
def _flat(module: nn.Module) -> torch.Tensor:
    return torch.cat([p.detach().reshape(-1) for p in module.parameters()])


def _polyak_of(target: nn.Module, source: nn.Module, tau: float, moves=lambda name: True):
    """θ̄ ← (1 − τ) θ̄ + τ θ for the parameters whose name ``moves`` accepts, flattened."""
    parts = [
        ((1.0 - tau) * p_bar + tau * p if moves(name) else p_bar).detach().reshape(-1)
        for (name, p_bar), p in zip(target.named_parameters(), source.parameters(), strict=True)
    ]
    return torch.cat(parts)


def check_polyak_update(fn: Callable, seed: int = 0) -> None:
    """``fn(target, source, tau)`` moves the target in place: θ̄ ← (1 − τ) θ̄ + τ θ.

    Checked on two small MLPs: the new target parameters, the source left untouched, the
    target's parameters still the same tensors (no autograd history), and τ = 1 as a copy.
    """
    name = "polyak_update"
    rng = np.random.default_rng(seed)
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        source = mlp(3, 2, hidden=(4,)).double()  # the online network: requires_grad=True
        target = target_copy(mlp(3, 2, hidden=(4,)).double())  # a different init, no grad
    tau = float(rng.choice([0.05, 0.1, 0.2]))
    inputs = f"two small MLPs (seed {seed}) and tau={tau}"
    theta_bar, theta = _flat(target), _flat(source)
    only_weights = _polyak_of(target, source, tau, lambda name: not name.endswith("bias"))
    only_biases = _polyak_of(target, source, tau, lambda name: name.endswith("bias"))
    params_before = list(target.parameters())

    returned = call_student(fn, target, source, tau, exercise=name)
    if not torch.equal(_flat(source), theta):
        raise CheckFailed(
            f"{name}: the SOURCE (online) network changed for {inputs}.\n"
            "Likely mistake: the roles are swapped. Only the target moves towards the source: "
            "θ̄ ← (1 − τ) θ̄ + τ θ; the online parameters θ are left alone."
        )
    params_after = list(target.parameters())
    if len(params_after) != len(params_before) or not all(
        a is b for a, b in zip(params_after, params_before, strict=True)
    ):
        raise CheckFailed(
            f"{name}: the target's parameter tensors were replaced by new ones for {inputs}.\n"
            "Likely mistake: update them in place (p_target.mul_(...).add_(...) or "
            "p_target.copy_(...)) so that optimisers and other references still see them."
        )
    history = [p for p in target.parameters() if p.grad_fn is not None or p.requires_grad]
    if history:
        raise CheckFailed(
            f"{name}: after your update the target's parameters require a gradient or carry "
            f"autograd history for {inputs}.\n"
            "Likely mistake: the in-place update was recorded by autograd; wrap it in "
            "`with torch.no_grad():`."
        )
    expected = (1.0 - tau) * theta_bar + tau * theta
    new = _flat(target)
    if torch.equal(new, theta_bar):
        detail = (
            " Your function returned a new network; the training loop keeps the old one."
            if isinstance(returned, nn.Module)
            else ""
        )
        raise CheckFailed(
            f"{name}: the target network did not change for {inputs}.{detail}\n"
            "Likely mistake: the update was not written into the target's parameters. "
            "`p_target = ...` only rebinds a name; use p_target.copy_(...) or "
            "p_target.mul_(1 - tau).add_(tau * p_source), under torch.no_grad()."
        )
    compare(
        name,
        new,
        expected,
        inputs=inputs,
        atol=1e-12,
        rtol=1e-10,
        mistakes={
            "τ is reversed: θ̄ ← (1 − τ) θ̄ + τ θ keeps MOST of the old target (τ is small), "
            "you kept most of the source": tau * theta_bar + (1.0 - tau) * theta,
            "this is a hard copy of the source; a soft update mixes in only a fraction τ": theta,
            "the old target is not scaled by (1 − τ): θ̄ ← (1 − τ) θ̄ + τ θ": theta_bar + tau * theta,
            "you moved the target AWAY from the source (θ̄ − τ(θ − θ̄))": theta_bar
            - tau * (theta - theta_bar),
            "only the weights moved, the biases did not: iterate over every parameter, "
            "zip(target.parameters(), source.parameters()), not only the weight matrices": (
                only_weights
            ),
            "only the biases moved, the weights did not: iterate over every parameter": (
                only_biases
            ),
        },
        hint="θ̄ ← (1 − τ) θ̄ + τ θ for every pair of parameters, zip(target..., source...).",
    )
    call_student(fn, target, source, 1.0, exercise=name)
    compare(name, _flat(target), theta, inputs="tau = 1 (must copy the source exactly)", atol=0)
    passed(name, "θ̄ ← (1 − τ) θ̄ + τ θ in place, source untouched, no autograd history")


# ----------------------------------------------------------------------------------------------
# 4. Actor loss
# ----------------------------------------------------------------------------------------------
def _actor_mistakes(p, lp, q, alpha, expected) -> dict[str, torch.Tensor]:
    """Known-wrong actor losses from detached π, log π (B, A) and Q (n, B, A)."""
    q_min = q.min(0).values

    def loss(per_action, weights=p):
        return (weights * per_action).sum(-1).mean()

    return {
        "the entropy sign is flipped: minimise E_π[α log π − Q], not E_π[−α log π − Q]": (
            loss(-alpha * lp - q_min)
        ),
        "the overall sign is flipped: you returned the objective E_π[Q − α log π]; the LOSS "
        "to minimise is its negative": -expected,
        "you used the max over the two critics; the actor uses their MIN": loss(
            alpha * lp - q.max(0).values
        ),
        "you averaged the two critics; the actor uses their MIN": loss(alpha * lp - q.mean(0)),
        "you used only the first critic; take min over critics, q_values.min(dim=0)": loss(
            alpha * lp - q[0]
        ),
        "the π-weights are missing: E_{a~π}[...] = Σ_a π(a|s) [...]": (
            (alpha * lp - q_min).sum(-1).mean()
        ),
        "you averaged uniformly over actions; weight them by π(a|s)": (
            (alpha * lp - q_min).mean(-1).mean()
        ),
        "α is missing in front of log π": loss(lp - q_min),
        "you summed over the batch; take the MEAN over states": (p * (alpha * lp - q_min)).sum(),
    }


def _actor_reference(logits, q_values, alpha, *, detach_probs: bool = False) -> torch.Tensor:
    """The actor loss from softmax logits (with ``detach_probs``: the known gradient mistake)."""
    log_probs = F.log_softmax(logits, dim=-1)
    probs = log_probs.exp()
    return losses.actor_loss(
        log_probs, q_values, alpha, probs=probs.detach() if detach_probs else probs
    )


def check_actor_loss(fn: Callable, seed: int = 0) -> None:
    """``fn(probs, log_probs, q_values, alpha) -> mean_B Σ_a π(a|s)[α log π(a|s) − min_i Q_i(s, a)]``.

    ``probs``, ``log_probs`` (B, A) come from softmax logits; ``q_values`` (n, B, A). Compared
    with :func:`minisac.losses.actor_loss`: the value, the gradient with respect to the logits
    (through both probs and log_probs), and no gradient into α.
    """
    name = "actor_loss"
    rng = np.random.default_rng(seed)
    batch_size, _, n_actions = _sizes(rng)
    logits = _policy(rng, (batch_size, n_actions))
    q_values = _tensor(rng.normal(size=(2, batch_size, n_actions)) * 2.0)
    alpha, log_alpha, alpha_t = _learned_alpha(rng)
    inputs = f"a batch of {batch_size} states, {n_actions} actions, alpha={alpha} (seed {seed})"
    logits_ref, logits_wrong = _leaf(logits), _leaf(logits)
    expected = _actor_reference(logits_ref, q_values, alpha)
    expected_grad = _grad(name, expected, logits_ref)
    wrong = _actor_reference(logits_wrong, q_values, alpha, detach_probs=True)
    with torch.no_grad():
        log_probs = F.log_softmax(logits, dim=-1)
        mistakes = _actor_mistakes(log_probs.exp(), log_probs, q_values, alpha, expected.detach())

    logits_in = _leaf(logits)
    log_probs_in = F.log_softmax(logits_in, dim=-1)
    args = {
        "probs": log_probs_in.exp(),
        "log_probs": log_probs_in,
        "q_values": q_values.clone(),
        "alpha": alpha_t,
    }
    got = _require_tensor(name, _call_unchanged(name, fn, args))
    _require_scalar(
        name, got, {"you returned one loss per state; average over the batch": (batch_size,)}
    )
    if _carries_gradient(name, got, log_alpha):
        raise CheckFailed(
            f"{name}: your loss sends a gradient into α (log_alpha) for {inputs}.\n"
            "Likely mistake: α is not detached. The temperature has its own loss; in the actor "
            "loss use alpha.detach()."
        )
    compare_value_and_grad(
        name,
        got,
        expected.detach(),
        {"the policy logits": logits_in},
        {"the policy logits": expected_grad},
        inputs=inputs,
        atol=1e-8,
        rtol=1e-8,
        mistakes=mistakes,
        grad_mistakes={
            "the policy logits": {
                "probs was detached; the gradient flows through probs (and log_probs)": (
                    _grad(name, wrong, logits_wrong)
                ),
            }
        },
        hint="loss = mean_B Σ_a π(a|s) [α log π(a|s) − min_i Q_i(s, a)].",
    )
    passed(name, "it matches minisac.losses.actor_loss, with the right gradient and α detached")


# ----------------------------------------------------------------------------------------------
# 5. Temperature loss
# ----------------------------------------------------------------------------------------------
def _temperature_forms(log_alpha, probs, log_probs, target_entropy) -> dict[str, tuple]:
    """The two accepted temperature losses and their gradients with respect to log α.

    Neither has a minimum in log α (the bracket is a constant); both have zero gradient exactly
    where the policy's mean entropy equals the target. Their gradients with
    respect to log α are −bracket (the log-α form, the course's) and −α · bracket (the α-form,
    CleanRL's): the same sign, the α-form's α times the log-α form's (smaller only while
    α < 1). Computed on the check's own copies.
    """
    bracket = ((probs * log_probs).sum(-1) + target_entropy).detach().mean()  # E[log π] + H̄
    forms = {}
    for form, loss_of in (
        ("log-α form", lambda la: -la * bracket),
        ("α-form", lambda la: -la.exp() * bracket),
    ):
        leaf = log_alpha.detach().clone().requires_grad_(True)
        loss = loss_of(leaf)
        forms[form] = (loss.detach(), _grad(form, loss, leaf))
    return forms


def _temperature_mistakes(la, p, lp, target_entropy) -> dict[str, torch.Tensor]:
    """Known-wrong temperature losses from detached log α, π and log π."""
    neg_entropy = (p * lp).sum(-1)  # (B,)  E_π[log π] = −H
    bracket = neg_entropy + target_entropy
    return {
        "the sign is flipped: −log α · mean[log π + H̄] (gradient descent must RAISE α "
        "when the entropy is below target)": la * bracket.mean(),
        "the sign is flipped: −α · mean[log π + H̄] (gradient descent must RAISE α when the "
        "entropy is below target)": la.exp() * bracket.mean(),
        "you used the entropy where E[log π] = −H belongs: the bracket is "
        "Σ_a π log π + H̄, not H + H̄": -la * (-neg_entropy + target_entropy).mean(),
        "the target entropy's sign is flipped: the bracket is E[log π] + H̄, not E[log π] − H̄": -la
        * (neg_entropy - target_entropy).mean(),
        "the π-weights are missing: E_π[log π] = Σ_a π(a|s) log π(a|s)": -la
        * (lp.sum(-1) + target_entropy).mean(),
        "you averaged log π uniformly over actions; weight it by π(a|s)": -la
        * (lp.mean(-1) + target_entropy).mean(),
        "you summed over the batch; take the MEAN over states": -la * bracket.sum(),
        "you averaged over the actions too (as CleanRL's sac_atari.py does), which divides the "
        "loss by the number of actions: sum π(a|s)(log π(a|s) + H̄) over actions, then average "
        "over states": -la * (p * (lp + target_entropy)).mean(),
        "you averaged over the actions too, in the α-form (CleanRL's sac_atari.py), which "
        "divides the loss by the number of actions: sum over actions, then average over states": -la.exp()
        * (p * (lp + target_entropy)).mean(),
    }


def check_temperature_loss(fn: Callable, seed: int = 0) -> None:
    """``fn(log_alpha, probs, log_probs, target_entropy) -> −log α · mean_B[Σ_a π log π + H̄]``.

    Compared with :func:`minisac.losses.temperature_loss`: the value, the gradient with respect
    to ``log_alpha`` (= mean entropy − target), and no gradient into the policy. The α-form
    ``−α · mean_B[Σ_a π log π + H̄]`` (CleanRL's, ``cleanrl/sac_continuous_action.py`` at fe8d8a0:
    ``−exp(log α) · (log π + H̄)``) is accepted too, with its own gradient.
    """
    name = "temperature_loss"
    rng = np.random.default_rng(seed)
    batch_size, _, n_actions = _sizes(rng)
    logits = _policy(rng, (batch_size, n_actions))
    log_probs = F.log_softmax(logits, dim=-1)
    probs = log_probs.exp()
    alpha, log_alpha, _ = _learned_alpha(rng)
    target_entropy = float(rng.choice([0.3, 0.5, 0.8])) * math.log(n_actions)
    inputs = (
        f"a batch of {batch_size} states, {n_actions} actions, alpha={alpha}, "
        f"target_entropy={target_entropy:.4f} (seed {seed})"
    )
    forms = _temperature_forms(log_alpha, probs, log_probs, target_entropy)
    mistakes = _temperature_mistakes(
        log_alpha.detach(), probs.detach(), log_probs.detach(), target_entropy
    )
    args = {"log_alpha": log_alpha, "probs": probs, "log_probs": log_probs}
    got = _require_tensor(name, _call_unchanged(name, fn, args, target_entropy))
    _require_scalar(
        name, got, {"you returned one loss per state; average over the batch": (batch_size,)}
    )
    if _carries_gradient(name, got, logits):
        raise CheckFailed(
            f"{name}: your loss sends a gradient into the policy for {inputs}.\n"
            "Likely mistake: the bracket log π + H̄ is not detached; the temperature loss must "
            "move only α (use probs.detach() and log_probs.detach())."
        )
    alpha_value, alpha_grad = forms["α-form"]
    form = "α-form" if bool(torch.isclose(got.detach(), alpha_value, 1e-8, 1e-8)) else "log-α form"
    expected, expected_grad = forms[form]
    compare_value_and_grad(
        name,
        got,
        expected,
        {"log_alpha": log_alpha},
        {"log_alpha": expected_grad},
        inputs=inputs,
        atol=1e-8,
        rtol=1e-8,
        mistakes=mistakes,
        hint="loss = −log_alpha · mean_B[Σ_a π(a|s) log π(a|s) + target_entropy].",
    )
    if form == "α-form":
        passed(
            name,
            "you wrote the α-form −α · mean[log π + H̄] (CleanRL's), which is accepted: it has "
            "the same zero of the gradient (mean entropy = target) as the course's "
            f"−log α · mean[log π + H̄], and its gradient with respect to log α is α = {alpha} "
            "times the log-α form's (same sign); Adam, which divides by the gradient's running "
            "size, then moves log α at about the same rate in both forms; the policy gets no "
            "gradient",
        )
        return
    passed(
        name,
        "it matches minisac.losses.temperature_loss; its gradient is H(π) − H̄ and the policy "
        "gets none",
    )
