"""Neural networks for SAC: the Gaussian actor, ensembles of critics, target networks.

Shapes: observations are ``(B, obs_dim)``, continuous actions ``(B, act_dim)`` in ``[−1, 1]``.
Every critic module evaluates all its ``n_critics`` members in one batched pass and returns the
critic index as the FIRST dimension: ``(n_critics, B)`` for continuous actions,
``(n_critics, B, n_actions)`` for discrete ones. ``n_critics=1`` is allowed (a single critic).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np
import torch
import torch.nn as nn

from minisac.distributions import TanhNormal

__all__ = [
    "BatchedLinear",
    "DiscreteTwinQ",
    "GaussianActor",
    "TwinQ",
    "batched_mlp",
    "frozen",
    "mlp",
    "target_copy",
]


def _check_dims(**dims: int) -> None:
    for name, value in dims.items():
        if not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}.")


def mlp(
    in_dim: int,
    out_dim: int,
    hidden: Sequence[int] = (256, 256),
    activation: type[nn.Module] = nn.ReLU,
) -> nn.Sequential:
    """Multi-layer perceptron ``Linear → act → … → Linear`` (no activation after the last layer).

    ``hidden=()`` gives a single linear layer.
    """
    _check_dims(in_dim=in_dim, out_dim=out_dim)
    sizes = [in_dim, *hidden, out_dim]
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(activation())
    return nn.Sequential(*layers)


# ----------------------------------------------------------------------------------------------
# Actor
# ----------------------------------------------------------------------------------------------
class GaussianActor(nn.Module):
    """Squashed-Gaussian policy π(·|s) = TanhNormal(μ(s), σ(s)).

    One trunk (an MLP with ``hidden`` layers) feeds one linear head that outputs
    ``2 · act_dim`` numbers, split into the mean ``μ`` and a raw log-std.

    **Bounding the log-std.** The raw output ``r`` is mapped smoothly into
    ``[log_std_min, log_std_max]``::

        log σ = log_std_min + ½ (log_std_max − log_std_min) (tanh(r) + 1)

    (as in CleanRL's SAC, ``cleanrl/sac_continuous_action.py``, range [−5, 2];
    Stable-Baselines3 2.9 instead clamps to [−20, 2], ``stable_baselines3/sac/policies.py``,
    which has zero gradient outside the range). Why bound at all: it is a numerical guard, not
    part of SAC's objective. The loss does not reward a tiny σ, it penalises one (its term
    ``α log π ≈ −α log σ`` grows as σ shrinks), but an unconstrained head can still produce
    extreme values: a tiny σ makes the critic's gradient to log σ, σ · ε · ∂Q/∂u, vanish with
    it (and in float32 ``μ + σ ε`` rounds to μ once σ/|μ| is below about 6e-8, so the sample
    stops varying); ``exp`` of a log σ above about
    88.7 overflows float32; and a huge σ puts almost all mass where tanh saturates, so actions
    become ±1 and the gradient through tanh vanishes. With the defaults (−5, 2)
    σ ∈ [0.0067, 7.39].

    Args:
        obs_dim: size of the observation.
        act_dim: size of the action.
        hidden: trunk widths.
        log_std_min: lower bound on log σ.
        log_std_max: upper bound on log σ, ``log_std_min < log_std_max``.
        activation: activation class of the trunk.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (256, 256),
        log_std_min: float = -5.0,
        log_std_max: float = 2.0,
        activation: type[nn.Module] = nn.ReLU,
    ) -> None:
        super().__init__()
        _check_dims(obs_dim=obs_dim, act_dim=act_dim)
        if not log_std_min < log_std_max:
            raise ValueError(
                f"need log_std_min < log_std_max, got {log_std_min} and {log_std_max}."
            )
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.log_std_min = float(log_std_min)
        self.log_std_max = float(log_std_max)
        hidden = tuple(hidden)
        if hidden:
            self.trunk = nn.Sequential(
                mlp(obs_dim, hidden[-1], hidden[:-1], activation), activation()
            )
            head_in = hidden[-1]
        else:
            self.trunk = nn.Identity()
            head_in = obs_dim
        self.head = nn.Linear(head_in, 2 * act_dim)

    def bounded_log_std(self, raw: torch.Tensor) -> torch.Tensor:
        """Map an unconstrained tensor smoothly into ``[log_std_min, log_std_max]``."""
        half_width = 0.5 * (self.log_std_max - self.log_std_min)
        return self.log_std_min + half_width * (torch.tanh(raw) + 1.0)

    def mean_and_log_std(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(μ(s), log σ(s))``, each of shape ``(*batch, act_dim)``."""
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(
                f"obs has shape {tuple(obs.shape)}; expected last dimension obs_dim={self.obs_dim}."
            )
        features = self.trunk(obs)  # (*batch, hidden[-1])
        mean, raw_log_std = self.head(features).chunk(2, dim=-1)  # 2 × (*batch, act_dim)
        return mean, self.bounded_log_std(raw_log_std)

    def forward(self, obs: torch.Tensor) -> TanhNormal:
        """The policy distribution at ``obs`` (shape ``(*batch, obs_dim)``)."""
        mean, log_std = self.mean_and_log_std(obs)
        # σ > 0 and finite by construction, so the (synchronising) value checks are skipped.
        return TanhNormal(mean, log_std.exp(), validate=False)

    @torch.no_grad()
    def act(self, obs: torch.Tensor | np.ndarray, deterministic: bool = False) -> torch.Tensor:
        """Action in ``[−1, 1]^act_dim`` for acting in the environment (no gradient).

        ``deterministic=True`` returns ``tanh(μ(s))`` (evaluation episodes), otherwise a sample.
        Accepts a tensor or numpy array of shape ``(obs_dim,)`` or ``(B, obs_dim)``; numpy input
        is converted to the dtype of the actor's parameters.
        """
        param = self.head.weight
        obs_t = torch.as_tensor(obs, dtype=param.dtype, device=param.device)
        dist = self(obs_t)
        return dist.mode if deterministic else dist.sample()


# ----------------------------------------------------------------------------------------------
# Batched critics
# ----------------------------------------------------------------------------------------------
class BatchedLinear(nn.Module):
    """``n_members`` independent linear layers evaluated with ONE ``torch.baddbmm`` call.

    y_k = x_k W_k + b_k   for k = 1 … n_members,
    weight: (n_members, in_features, out_features), bias: (n_members, 1, out_features).

    Input ``x`` of shape ``(n_members, B, in)`` (member k sees ``x[k]``) or ``(B, in)`` (every
    member sees the same batch). Output ``(n_members, B, out)``.

    Each member is initialised like ``nn.Linear``: weight and bias uniform in
    ``±1/sqrt(in_features)``, drawn independently for every member (so the critics differ).
    """

    def __init__(
        self, n_members: int, in_features: int, out_features: int, bias: bool = True
    ) -> None:
        super().__init__()
        _check_dims(n_members=n_members, in_features=in_features, out_features=out_features)
        self.n_members = int(n_members)
        self.in_features = int(in_features)
        self.out_features = int(out_features)
        self.weight = nn.Parameter(torch.empty(n_members, in_features, out_features))
        if bias:
            self.bias = nn.Parameter(torch.empty(n_members, 1, out_features))
        else:
            self.register_parameter("bias", None)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        # nn.Linear's default (kaiming_uniform with a=√5) equals U(±1/√fan_in) for the weight;
        # its bias is U(±1/√fan_in) too. Sampling whole tensors makes members independent.
        bound = 1.0 / math.sqrt(self.in_features)
        nn.init.uniform_(self.weight, -bound, bound)
        if self.bias is not None:
            nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(self.n_members, -1, -1)  # (n, B, in), no copy
        if x.dim() != 3 or x.shape[0] != self.n_members or x.shape[-1] != self.in_features:
            raise ValueError(
                f"BatchedLinear expects input (B, {self.in_features}) or "
                f"({self.n_members}, B, {self.in_features}), got {tuple(x.shape)}."
            )
        if self.bias is None:
            return torch.bmm(x, self.weight)  # (n, B, out)
        return torch.baddbmm(self.bias, x, self.weight)  # (n, B, out) = b + x @ W

    def extra_repr(self) -> str:
        return (
            f"n_members={self.n_members}, in_features={self.in_features}, "
            f"out_features={self.out_features}, bias={self.bias is not None}"
        )


def batched_mlp(
    n_members: int,
    in_dim: int,
    out_dim: int,
    hidden: Sequence[int] = (256, 256),
    activation: type[nn.Module] = nn.ReLU,
) -> nn.Sequential:
    """``n_members`` independent MLPs as one stack ``BatchedLinear → act → … → BatchedLinear``.

    Maps ``(B, in_dim)`` or ``(n_members, B, in_dim)`` to ``(n_members, B, out_dim)``.
    """
    sizes = [in_dim, *hidden, out_dim]
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(BatchedLinear(n_members, sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(activation())
    return nn.Sequential(*layers)


class TwinQ(nn.Module):
    """``n_critics`` soft Q-functions Q_i(s, a) for continuous actions, evaluated together.

    Input is ``concat(obs, act)``; each critic is an independent MLP (independent init), all
    computed by one :func:`batched_mlp`. ``forward(obs, act)`` returns ``(n_critics, B)``.
    SAC uses n_critics=2 and the minimum over critics (clipped double Q); n_critics=1 gives a
    single critic for analyses.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (256, 256),
        n_critics: int = 2,
        activation: type[nn.Module] = nn.ReLU,
    ) -> None:
        super().__init__()
        _check_dims(obs_dim=obs_dim, act_dim=act_dim, n_critics=n_critics)
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.n_critics = int(n_critics)
        self.net = batched_mlp(n_critics, obs_dim + act_dim, 1, hidden, activation)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """Q-values ``(n_critics, B)`` for ``obs (B, obs_dim)`` and ``act (B, act_dim)``."""
        if obs.dim() != 2 or obs.shape[-1] != self.obs_dim:
            raise ValueError(f"obs must have shape (B, {self.obs_dim}), got {tuple(obs.shape)}.")
        if act.shape != (obs.shape[0], self.act_dim):
            raise ValueError(
                f"act must have shape ({obs.shape[0]}, {self.act_dim}) to match obs, got "
                f"{tuple(act.shape)}."
            )
        x = torch.cat([obs, act], dim=-1)  # (B, obs_dim + act_dim)
        return self.net(x).squeeze(-1)  # (n_critics, B)


class DiscreteTwinQ(nn.Module):
    """``n_critics`` soft Q-functions for discrete actions: ``forward(obs) → (n_critics, B, A)``.

    One output per action (like DQN), so soft values ``V(s) = Σ_a π(a|s)[Q(s,a) − α log π(a|s)]``
    can be computed exactly. With ``hidden=()`` each critic is linear in the features, which with
    one-hot state features is exactly a table Q[s, a] (used to compare with ``minisac.tabular``).
    """

    def __init__(
        self,
        obs_dim: int,
        n_actions: int,
        hidden: Sequence[int] = (64, 64),
        n_critics: int = 2,
        activation: type[nn.Module] = nn.ReLU,
    ) -> None:
        super().__init__()
        _check_dims(obs_dim=obs_dim, n_actions=n_actions, n_critics=n_critics)
        self.obs_dim = int(obs_dim)
        self.n_actions = int(n_actions)
        self.n_critics = int(n_critics)
        self.net = batched_mlp(n_critics, obs_dim, n_actions, hidden, activation)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Q-values of shape ``(n_critics, B, n_actions)`` for ``obs (B, obs_dim)``."""
        if obs.dim() != 2 or obs.shape[-1] != self.obs_dim:
            raise ValueError(f"obs must have shape (B, {self.obs_dim}), got {tuple(obs.shape)}.")
        return self.net(obs)  # (n_critics, B, n_actions)


# ----------------------------------------------------------------------------------------------
# Target networks and gradient control
# ----------------------------------------------------------------------------------------------
def target_copy(module: nn.Module) -> nn.Module:
    """Target network: a deep copy of ``module`` whose parameters have ``requires_grad=False``.

    Update it with ``minisac.losses.polyak_update(target, module, tau)``, never with an optimiser.
    """
    target = copy.deepcopy(module)
    target.requires_grad_(False)
    return target


@contextmanager
def frozen(module: nn.Module) -> Iterator[nn.Module]:
    """Temporarily set ``requires_grad=False`` on all parameters of ``module``.

    Use it around the critic call in the actor update::

        with frozen(critic):
            q = critic(obs, action)       # action = actor sample: gradient still flows into it
        loss = actor_loss(log_prob, q, alpha)

    Gradients then reach the actor through the action but are not accumulated into the
    critic's ``.grad`` (and the backward pass skips the critic weight gradients). The previous
    flags are restored on exit.
    """
    params = list(module.parameters())
    previous = [p.requires_grad for p in params]
    try:
        for p in params:
            p.requires_grad_(False)
        yield module
    finally:
        for p, flag in zip(params, previous, strict=True):
            p.requires_grad_(flag)
