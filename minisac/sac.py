"""The SAC agent: networks, optimisers and ONE update function you can read line by line.

Conventions: actions live in [-1, 1] (the trainer maps them to env units with
``ActionBounds``); soft Q excludes the current step's entropy (Haarnoja et al. 2018):

    Q(s, a) = r + γ (1 − terminated) V(s'),   V(s') = min_i Q̄_i(s', a') − α log π(a'|s'),  a' ~ π

One update, in this order (Algorithm 1 of Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and
Applications"; Stable-Baselines3 2.9 steps the temperature first, before the critic:
``stable_baselines3/sac/sac.py``, ``SAC.train``):

    1. critic:      minimise ½ Σ_i mean (Q_i(s, a) − y)²                 (minisac.losses.critic_loss)
    2. actor:       minimise mean[α log π(ã|s) − min_i Q_i(s, ã)], ã = tanh(μ + σ ε)
    3. temperature: minimise −log α · mean[log π(ã|s) + H_target]      (automatic α only)
    4. polyak:      θ̄ ← (1 − τ) θ̄ + τ θ                                 (skipped when τ = 1)

Switches for the analyses: ``alpha`` a float (fixed α) or ``"auto"``; ``tau = 1`` means no
target network (the critic bootstraps from itself); ``n_critics = 1`` for a single critic.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field

import numpy as np
import torch

from minisac.buffer import Batch
from minisac.distributions import TanhNormal
from minisac.losses import (
    actor_loss,
    check_tau,
    critic_loss,
    polyak_update,
    soft_bellman_target,
    temperature_loss,
)
from minisac.nets import GaussianActor, TwinQ, frozen, target_copy


@dataclass
class SACConfig:
    """SAC hyper-parameters.

    Learning rates, batch size, buffer size, τ, γ, one update per step, the 256 × 256 networks
    and the target entropy −dim(A) are the values of the SAC paper's hyperparameter table
    (Haarnoja et al. 2018b, arXiv:1812.05905, Appendix D) and Stable-Baselines3 2.9's defaults
    (``stable_baselines3/sac/sac.py``, ``SAC.__init__``). ``learning_starts`` is minisac's own:
    SB3's default is 100. ``initial_alpha = 1`` is SB3's starting value for ``ent_coef="auto"``.

    ``update_every = k`` groups the updates into blocks: k environment steps, then k ×
    ``updates_per_step`` updates, so the ratio of updates to environment steps does not change.
    That is SB3's ``train_freq = k`` with ``gradient_steps = k``
    (``stable_baselines3/common/off_policy_algorithm.py``), and the HumanoidStandup project's
    "alternated in batches of 50 steps" (k = 50). ``k = 1`` is the SAC paper's one update per step.
    """

    hidden: tuple[int, ...] = (256, 256)
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    alpha_lr: float = 3e-4
    batch_size: int = 256
    buffer_size: int = 1_000_000
    tau: float = 0.005
    gamma: float = 0.99
    updates_per_step: int = 1
    update_every: int = (
        1  # steps per block of updates (each block: update_every × updates_per_step)
    )
    learning_starts: int = 10_000  # random warm-up steps before the first update
    alpha: float | str = "auto"  # "auto" (tuned, log-α form) or a fixed float
    initial_alpha: float = 1.0
    target_entropy: float | None = None  # None -> −dim(A)
    n_critics: int = 2  # 1 = single critic
    device: str = "cpu"
    check_finite: bool = True  # stop with a message when a loss is NaN/inf
    precision: str = "float32"  # "bfloat16": matmuls under autocast (opt-in speed switch)

    def __post_init__(self) -> None:
        self.hidden = tuple(int(h) for h in self.hidden)
        self.validate()

    def validate(self) -> None:
        def positive(name: str, integer: bool = False) -> None:
            value = getattr(self, name)
            if not (value > 0) or (integer and int(value) != value):
                kind = "a positive integer" if integer else "positive"
                raise ValueError(f"{name} must be {kind}, got {value!r}.")

        for name in ("actor_lr", "critic_lr", "alpha_lr", "initial_alpha"):
            positive(name)
        for name in ("batch_size", "buffer_size", "updates_per_step", "update_every", "n_critics"):
            positive(name, integer=True)
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts}.")
        check_tau(self.tau)
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1], got {self.gamma}.")
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise ValueError(f"hidden must be positive layer widths, got {self.hidden}.")
        if self.precision not in ("float32", "bfloat16"):
            raise ValueError(f"precision must be 'float32' or 'bfloat16', got {self.precision!r}.")
        if isinstance(self.alpha, str):
            if self.alpha != "auto":
                self.alpha = parse_alpha(self.alpha)
        elif not (self.alpha >= 0 and math.isfinite(self.alpha)):
            raise ValueError(f"a fixed alpha must be a finite number >= 0, got {self.alpha}.")

    @property
    def auto_alpha(self) -> bool:
        return self.alpha == "auto"

    def to_dict(self) -> dict:
        return asdict(self)


def parse_alpha(text: str) -> float | str:
    """``"auto"`` or a non-negative float (the command line's ``--alpha``)."""
    if str(text).lower() == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"--alpha must be 'auto' or a number >= 0, got {text!r}.") from None
    if not (value >= 0 and math.isfinite(value)):
        raise ValueError(f"--alpha must be 'auto' or a number >= 0, got {text!r}.")
    return value


class NonFiniteLossError(RuntimeError):
    """A loss became NaN or inf; ``self.report`` holds the loss values and batch statistics."""

    def __init__(self, message: str, report: dict) -> None:
        super().__init__(message)
        self.report = report


def batch_statistics(batch: Batch) -> dict:
    """min/max/mean and non-finite counts of every batch field (for NaN reports)."""
    stats = {}
    for name in ("obs", "action", "reward", "next_obs", "terminated"):
        x = getattr(batch, name).detach().double()
        finite = torch.isfinite(x)
        vals = x[finite]
        stats[name] = {
            "min": float(vals.min()) if vals.numel() else float("nan"),
            "max": float(vals.max()) if vals.numel() else float("nan"),
            "mean": float(vals.mean()) if vals.numel() else float("nan"),
            "non_finite": int((~finite).sum()),
        }
    return stats


def _make_adam(params, lr: float) -> torch.optim.Adam:
    """Adam whose step is one fused kernel over all parameters (fewer kernel calls per update
    than the multi-tensor ``foreach`` version; its gain alone was not measured, see
    docs/benchmarks.md); falls back to ``foreach`` where the fused kernel is unavailable."""
    params = list(params)
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, ValueError):
        return torch.optim.Adam(params, lr=lr, foreach=True)


@dataclass(eq=False)
class SAC:
    """A SAC agent for ``obs_dim``-dimensional observations and ``act_dim``-dimensional actions.

    Attributes: ``actor`` (GaussianActor), ``critic`` (TwinQ, ``n_critics`` batched members),
    ``critic_target`` (its Polyak copy; ``None`` when τ = 1), ``log_alpha`` (scalar tensor),
    and the three Adam optimisers. Agents compare by identity (``eq=False``): two agents
    built from the same settings are still two agents.
    """

    obs_dim: int
    act_dim: int
    config: SACConfig = field(default_factory=SACConfig)

    def __post_init__(self) -> None:
        cfg = self.config
        self.device = torch.device(cfg.device)
        self.actor = GaussianActor(self.obs_dim, self.act_dim, cfg.hidden).to(self.device)
        self.critic = TwinQ(self.obs_dim, self.act_dim, cfg.hidden, cfg.n_critics).to(self.device)
        self.critic_target = target_copy(self.critic) if cfg.tau < 1.0 else None
        self.target_entropy = (
            -float(self.act_dim) if cfg.target_entropy is None else float(cfg.target_entropy)
        )
        initial = cfg.initial_alpha if cfg.auto_alpha else max(float(cfg.alpha), 1e-30)
        self.log_alpha = torch.tensor(
            math.log(initial), device=self.device, requires_grad=cfg.auto_alpha
        )
        self.actor_optimizer = _make_adam(self.actor.parameters(), cfg.actor_lr)
        self.critic_optimizer = _make_adam(self.critic.parameters(), cfg.critic_lr)
        self.alpha_optimizer = (
            _make_adam([self.log_alpha], cfg.alpha_lr) if cfg.auto_alpha else None
        )

    @property
    def alpha(self) -> torch.Tensor:
        """Current temperature α = exp(log α) (detached); exactly ``config.alpha`` when fixed."""
        if not self.config.auto_alpha:
            return torch.tensor(float(self.config.alpha), device=self.device)
        return self.log_alpha.detach().exp()

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Action in [-1, 1]^act_dim for one observation (deterministic: tanh(mean))."""
        action = self.actor.act(obs, deterministic=deterministic)
        return action.cpu().numpy()

    # ------------------------------------------------------------------------------------------
    # Network calls used by the update (float32 results whatever the matmul precision)
    # ------------------------------------------------------------------------------------------
    def _matmul_precision(self):
        """bfloat16 autocast for the matmuls when ``precision="bfloat16"``, else a no-op."""
        enabled = self.config.precision == "bfloat16"
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=enabled)

    def policy(self, obs: torch.Tensor) -> TanhNormal:
        """π(·|s) as a float32 TanhNormal (the actor's forward pass)."""
        with self._matmul_precision():
            mean, log_std = self.actor.mean_and_log_std(obs)
        return TanhNormal(mean.float(), log_std.float().exp(), validate=False)

    def q_values(self, critic: TwinQ, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """All critics' Q_i(s, a), shape (n_critics, B), float32."""
        with self._matmul_precision():
            return critic(obs, action).float()

    # ------------------------------------------------------------------------------------------
    # The update
    # ------------------------------------------------------------------------------------------
    def update(self, batch: Batch, return_floats: bool = True) -> dict:
        """One SAC gradient step on ``batch``: critic → actor → temperature → polyak.

        Returns a dict of logged values (python floats; 0-d tensors when
        ``return_floats=False``, which avoids a device sync per step). Raises
        NonFiniteLossError BEFORE the offending optimiser step if a loss is NaN/inf.
        """
        cfg = self.config
        alpha = self.alpha  # (), detached: treated as a constant in the critic and actor steps

        # 1. Critic: regress every Q_i(s, a) onto y = r + γ(1 − terminated) V̄(s').
        with torch.no_grad():
            next_action, next_log_prob = self.policy(batch.next_obs).rsample_with_log_prob()
            target_net = self.critic_target if self.critic_target is not None else self.critic
            next_q = self.q_values(
                target_net, batch.next_obs, next_action
            )  # (n_critics, B)  Q̄_i(s', a')
            target = soft_bellman_target(
                batch.reward, batch.terminated, next_q, next_log_prob, alpha, cfg.gamma
            )  # (B,)
        q_pred = self.q_values(self.critic, batch.obs, batch.action)  # (n_critics, B)  Q_i(s, a)
        q_loss = critic_loss(q_pred, target)
        self._check("q_loss", q_loss, batch)
        self.critic_optimizer.zero_grad(set_to_none=True)
        q_loss.backward()
        self.critic_optimizer.step()

        # 2. Actor: reparameterised action ã = tanh(μ(s) + σ(s) ε); critic weights frozen.
        action, log_prob = self.policy(batch.obs).rsample_with_log_prob()  # (B, d), (B,)
        with frozen(self.critic):
            q_new = self.q_values(
                self.critic, batch.obs, action
            )  # (n_critics, B), gradient flows into ã
        pi_loss = actor_loss(log_prob, q_new, alpha)
        self._check("actor_loss", pi_loss, batch)
        self.actor_optimizer.zero_grad(set_to_none=True)
        pi_loss.backward()
        self.actor_optimizer.step()

        # 3. Temperature: push the policy entropy −E[log π] towards the target −dim(A).
        if self.alpha_optimizer is not None:
            alpha_loss = temperature_loss(self.log_alpha, log_prob, self.target_entropy)
            self.alpha_optimizer.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_optimizer.step()
        else:
            alpha_loss = torch.zeros((), device=self.device)

        # 4. Target network: θ̄ ← (1 − τ) θ̄ + τ θ.
        if self.critic_target is not None:
            polyak_update(self.critic_target, self.critic, cfg.tau)

        stats = {
            "q_loss": q_loss.detach(),
            "actor_loss": pi_loss.detach(),
            "alpha_loss": alpha_loss.detach(),
            "alpha": alpha,
            "entropy": -log_prob.detach().mean(),  # single-sample estimate of H(π(·|s))
            "q_mean": q_pred.detach().mean(),
        }
        if return_floats:
            return {k: float(v) for k, v in stats.items()}
        return stats

    def _check(self, name: str, loss: torch.Tensor, batch: Batch) -> None:
        if self.config.check_finite and not bool(torch.isfinite(loss)):
            value = float(loss.detach())
            report = {name: value, "batch": batch_statistics(batch)}
            raise NonFiniteLossError(f"{name} is {value}", report)

    # ------------------------------------------------------------------------------------------
    # Saving
    # ------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Networks, log α and all optimiser states (a deep copy: enough to continue exactly)."""
        state = {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": None
            if self.critic_target is None
            else self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "alpha_optimizer": None
            if self.alpha_optimizer is None
            else self.alpha_optimizer.state_dict(),
        }
        return copy.deepcopy(state)

    def network_state_dict(self) -> dict:
        """Networks and log α only: enough to act and to query the critic, not to train on."""
        state = self.state_dict()
        return {k: v for k, v in state.items() if not k.endswith("_optimizer")}

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        if self.critic_target is not None:
            self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        if "actor_optimizer" not in state:  # a snapshot: networks only (see network_state_dict)
            return
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        if self.alpha_optimizer is not None:
            self.alpha_optimizer.load_state_dict(state["alpha_optimizer"])
