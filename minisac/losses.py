"""SAC losses: soft Bellman target, critic, actor and temperature losses, Polyak averaging.

The SAME functions serve both cases:

* **continuous** actions (one sampled action per state): log-probs have shape ``(B,)`` and
  Q-values ``(n_critics, B)``;
* **discrete** actions (exact expectation over the ``A`` actions): pass ``probs`` of shape
  ``(B, A)``; log-probs are ``(B, A)`` and Q-values ``(n_critics, B, A)``.

Soft Q convention (Haarnoja et al. 2018): ``Q(s,a) = r(s,a) + γ E_{s'}[V(s')]`` with
``V(s) = E_{a~π}[Q(s,a) − α log π(a|s)]``; the entropy of the current step is NOT inside Q.
With several critics, the minimum over critics is taken (clipped double-Q).

Gradient bookkeeping:

* :func:`soft_bellman_target` returns a constant (no gradient at all).
* :func:`critic_loss` gets its gradient only through ``q_pred``.
* :func:`actor_loss` gets its gradient through ``log_prob``/``probs`` and through ``q_values``
  (via the reparameterised action); α is a constant.
* :func:`temperature_loss` gets its gradient only through ``log_alpha``.
"""

from __future__ import annotations

import torch
import torch.nn as nn

__all__ = [
    "actor_loss",
    "check_tau",
    "critic_loss",
    "polyak_update",
    "soft_bellman_target",
    "temperature_loss",
]


def _alpha_constant(alpha: float | torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """α as a detached tensor of ``like``'s dtype and device (α is never trained through here)."""
    if isinstance(alpha, torch.Tensor):
        if alpha.numel() != 1:
            raise ValueError(f"alpha must be a scalar, got a tensor of shape {tuple(alpha.shape)}.")
        return alpha.detach().to(dtype=like.dtype, device=like.device).reshape(())
    return torch.tensor(float(alpha), dtype=like.dtype, device=like.device)


def _check_probs(probs: torch.Tensor, log_prob: torch.Tensor, name: str) -> None:
    if probs.dim() != 2 or probs.shape != log_prob.shape:
        raise ValueError(
            f"discrete case: {name} probs and log-probs must both have shape (B, A); got "
            f"{tuple(probs.shape)} and {tuple(log_prob.shape)}."
        )


def _expected_over_actions(probs: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
    """``Σ_a π(a|s) values(s, a)`` over the last dim, with the convention ``0 · (±inf) = 0``.

    (If π(a|s) = 0 then log π(a|s) = −inf; that action contributes nothing to the expectation.)
    """
    terms = torch.where(probs > 0, probs * values, torch.zeros_like(values))  # (B, A)
    return terms.sum(dim=-1)  # (B,)


def soft_bellman_target(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    next_q: torch.Tensor,
    next_log_prob: torch.Tensor,
    alpha: float | torch.Tensor,
    gamma: float | torch.Tensor,
    next_probs: torch.Tensor | None = None,
) -> torch.Tensor:
    """Soft Bellman target ``y = r + γ (1 − terminated) V(s')``, shape ``(B,)``, no gradient.

    Continuous (``next_probs=None``), with ``a' ~ π(·|s')`` sampled from the current policy::

        V(s') = min_i Q̄_i(s', a') − α log π(a'|s')
        next_q: (n_critics, B) target-critic values at (s', a');  next_log_prob: (B,)

    Discrete (exact expectation over next actions)::

        V(s') = Σ_a π(a|s') [min_i Q̄_i(s', a) − α log π(a|s')]
        next_q: (n_critics, B, A);  next_log_prob: (B, A);  next_probs: (B, A)

    With ``n_critics = 1`` the minimum is the identity.

    !!! ``terminated`` MUST be the TRUE termination flag (the episode ended in a terminal state,
    e.g. the robot fell), NOT ``terminated or truncated``. A transition cut off by a TIME LIMIT
    (``truncated=True``, ``terminated=False``) still BOOTSTRAPS from V(s'): the state s' has a
    future, we merely stopped watching. Treating truncation as termination replaces V(s') by 0:
    it biases Q towards the immediate reward, downwards where soft values are positive (PointMaze,
    HumanoidStandup) and upwards where they are negative (Pendulum). !!!

    Args:
        reward: (B,).
        terminated: (B,), bool or 0/1 float.
        alpha: temperature, float or scalar tensor (detached here).
        gamma: discount in [0, 1], a float (checked here) or a scalar tensor: a population's
            per-member γ under ``torch.func.vmap`` (minisac.population), whose range is checked
            where it was made (vmap cannot branch on a value).

    Returns:
        y of shape (B,), computed under ``torch.no_grad()`` — a constant regression target.
    """
    if not isinstance(gamma, torch.Tensor) and not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {gamma}.")
    if reward.dim() != 1:
        raise ValueError(f"reward must have shape (B,), got {tuple(reward.shape)}.")
    batch = reward.shape[0]
    if terminated.shape != (batch,):
        raise ValueError(
            f"terminated must have shape ({batch},) like reward, got {tuple(terminated.shape)}."
        )
    if next_probs is None:
        if next_q.dim() != 2 or next_q.shape[1] != batch or next_log_prob.shape != (batch,):
            raise ValueError(
                "continuous case: next_q must be (n_critics, B) and next_log_prob (B,); got "
                f"{tuple(next_q.shape)} and {tuple(next_log_prob.shape)} with B={batch}. "
                "For a single critic pass next_q of shape (1, B); for discrete actions pass "
                "next_probs."
            )
    else:
        _check_probs(next_probs, next_log_prob, "next")
        if next_q.dim() != 3 or next_q.shape[1:] != next_probs.shape or batch != next_q.shape[1]:
            raise ValueError(
                "discrete case: next_q must be (n_critics, B, A) matching next_probs (B, A); got "
                f"{tuple(next_q.shape)} and {tuple(next_probs.shape)} with B={batch}."
            )

    with torch.no_grad():
        alpha_t = _alpha_constant(alpha, reward)
        min_next_q = next_q.detach().min(dim=0).values  # (B,) or (B, A)   min_i Q̄_i
        soft_q = min_next_q - alpha_t * next_log_prob.detach()  # Q̄ − α log π
        if next_probs is None:
            next_v = soft_q  # (B,)  single-sample estimate of V(s')
        else:
            next_v = _expected_over_actions(next_probs.detach(), soft_q)  # (B,)  exact V(s')
        not_done = 1.0 - terminated.to(reward.dtype)  # (B,)  1 unless truly terminal
        return reward.detach() + gamma * not_done * next_v  # (B,)  y = r + γ(1 − d)V(s')


def critic_loss(q_pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Critic regression loss ``½ Σ_i mean_B (Q_i(s, a) − y)²`` (a scalar).

    Convention: halved squared error, averaged over the batch and SUMMED over critics (the same
    as Stable-Baselines3 2.9, ``sac/sac.py``: ``0.5 * sum(F.mse_loss(...))``; CleanRL's
    ``sac_continuous_action.py`` at fe8d8a0 uses the un-halved MSE per critic). The gradient
    flows only into ``q_pred``; ``target`` is detached here as a safety net.

    Args:
        q_pred: (n_critics, B) — Q_i(s, a) at the buffer action (discrete: gathered at a).
        target: (B,) — from :func:`soft_bellman_target`.
    """
    if q_pred.dim() != 2 or target.shape != (q_pred.shape[1],):
        raise ValueError(
            f"q_pred must be (n_critics, B) and target (B,); got {tuple(q_pred.shape)} and "
            f"{tuple(target.shape)}. For a single critic use q_pred of shape (1, B)."
        )
    squared_error = (q_pred - target.detach().unsqueeze(0)).pow(2)  # (n_critics, B)
    return 0.5 * squared_error.mean(dim=1).sum()


def actor_loss(
    log_prob: torch.Tensor,
    q_values: torch.Tensor,
    alpha: float | torch.Tensor,
    probs: torch.Tensor | None = None,
) -> torch.Tensor:
    """Policy loss ``E_s[ E_{a~π}[α log π(a|s) − min_i Q_i(s, a)] ]`` (a scalar; minimise it).

    Continuous: ``log_prob`` (B,) and ``q_values`` (n_critics, B) evaluated at the
    REPARAMETERISED action ``a = tanh(μ + σ ε)``; loss = mean_B[α log π(a|s) − min_i Q_i(s, a)].
    The gradient reaches the actor through ``log_prob`` and through the action inside Q.

    Discrete: ``probs``, ``log_prob`` (B, A) and ``q_values`` (n_critics, B, A);
    loss = mean_B Σ_a π(a|s)[α log π(a|s) − min_i Q_i(s, a)]; the gradient flows through
    ``probs`` and ``log_prob`` (Q does not depend on the policy here).

    α is detached (the temperature has its own loss).

    **Do not update the critic with this loss.** ``q_values`` depend on the critic's
    parameters, so ``backward()`` also writes into the critic's ``.grad`` unless the critic is
    frozen. Either compute ``q_values`` inside ``minisac.nets.frozen(critic)`` (recommended: no
    critic gradients are accumulated at all), or step only the actor optimiser and zero the
    critic gradients before the next critic update.
    """
    alpha_t = _alpha_constant(alpha, log_prob)
    if probs is None:
        if log_prob.dim() != 1 or q_values.dim() != 2 or q_values.shape[1] != log_prob.shape[0]:
            raise ValueError(
                "continuous case: log_prob must be (B,) and q_values (n_critics, B); got "
                f"{tuple(log_prob.shape)} and {tuple(q_values.shape)}. For discrete actions "
                "pass probs."
            )
        min_q = q_values.min(dim=0).values  # (B,)
        return (alpha_t * log_prob - min_q).mean()
    _check_probs(probs, log_prob, "policy")
    if q_values.dim() != 3 or q_values.shape[1:] != probs.shape:
        raise ValueError(
            f"discrete case: q_values must be (n_critics, B, A) matching probs {tuple(probs.shape)}"
            f", got {tuple(q_values.shape)}."
        )
    min_q = q_values.min(dim=0).values  # (B, A)
    return _expected_over_actions(probs, alpha_t * log_prob - min_q).mean()


def temperature_loss(
    log_alpha: torch.Tensor,
    log_prob: torch.Tensor,
    target_entropy: float,
    probs: torch.Tensor | None = None,
) -> torch.Tensor:
    """Temperature loss in log-α form: ``−log α · mean_B[log π(a|s) + H_target]`` (a scalar).

    The bracket is detached: the gradient flows only into ``log_alpha``. Discrete case: the
    bracket uses the exact ``Σ_a π(a|s) log π(a|s) = −H(π(·|s))``.

    Sign: ``d loss / d log α = −mean[log π + H_target] = mean[H(π)] − H_target``, so gradient
    descent RAISES α when the policy's entropy is below the target and lowers it when above.

    Why optimise log α: α = exp(log α) stays positive under unconstrained steps, and a step in
    log α changes α by a relative factor, which suits a quantity spanning orders of magnitude.
    The α-form ``−α · mean[log π + H_target]`` (CleanRL's ``sac_continuous_action.py`` at
    fe8d8a0 optimises log α but puts α = exp(log α) here) has a gradient of the same sign, α
    times as large. Under plain gradient descent its steps would shrink with α, so α would near
    0 ever more slowly. Adam (used here and by CleanRL) divides by a running size of the
    gradient, which cancels a slowly varying factor α: over 1000 Adam steps at lr 3e-4 the two
    forms move log α by the same amount within 7 %, at α = 1 and at α = 1e-4
    (tests/test_losses.py). If α itself is the optimised parameter (not via exp), a step can even
    make it negative unless it is projected back.

    Args:
        log_alpha: scalar tensor with ``requires_grad=True``.
        log_prob: (B,) continuous, or (B, A) with ``probs`` (B, A) discrete.
        target_entropy: H_target in nats for the [−1, 1] action (continuous default −act_dim).
    """
    if log_alpha.numel() != 1:
        raise ValueError(f"log_alpha must be a scalar, got shape {tuple(log_alpha.shape)}.")
    if probs is None:
        if log_prob.dim() != 1:
            raise ValueError(
                f"continuous case: log_prob must be (B,), got {tuple(log_prob.shape)}; for "
                "discrete actions pass probs."
            )
        expected_log_prob = log_prob.detach()  # (B,)  sample of E[log π] = −H
    else:
        _check_probs(probs, log_prob, "policy")
        expected_log_prob = _expected_over_actions(probs.detach(), log_prob.detach())  # (B,)
    bracket = expected_log_prob + target_entropy  # (B,)  log π + H_target, a constant
    return -(log_alpha.reshape(()) * bracket).mean()


def check_tau(tau: float) -> float:
    """``tau`` as a float; raises ValueError unless ``0 < tau ≤ 1``.

    The one statement of τ's range: :func:`polyak_update` and ``SACConfig.validate`` both call
    it, so a bad τ gets the same message wherever it comes from (the command line included).
    """
    tau = float(tau)
    if not 0.0 < tau <= 1.0:  # also refuses nan
        raise ValueError(
            f"tau must satisfy 0 < tau <= 1 (1 = no target network; SAC typically uses "
            f"0.005), got {tau}."
        )
    return tau


@torch.no_grad()
def polyak_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """In-place Polyak averaging of parameters: ``θ̄ ← (1 − τ) θ̄ + τ θ``.

    ``tau=1`` copies ``source`` exactly; SAC typically uses ``tau=0.005``. Uses one fused
    ``torch._foreach_lerp_`` over all parameters. Only parameters are averaged (minisac's nets
    have no buffers). Raises ValueError unless ``0 < tau ≤ 1`` (:func:`check_tau`) and the
    modules' parameters match in number and shape.
    """
    tau = check_tau(tau)
    target_params = list(target.parameters())
    source_params = list(source.parameters())
    if len(target_params) != len(source_params) or any(
        t.shape != s.shape for t, s in zip(target_params, source_params, strict=False)
    ):
        raise ValueError(
            "target and source must have the same architecture (same parameter shapes); build "
            "the target with minisac.nets.target_copy(source)."
        )
    if not target_params:
        return
    if tau == 1.0:
        torch._foreach_copy_(target_params, source_params)
    else:
        torch._foreach_lerp_(target_params, source_params, tau)  # θ̄ + τ (θ − θ̄)
