"""Action distributions for SAC: the diagonal Gaussian, the tanh-squashed Gaussian, action bounds.

Conventions used throughout minisac:

* The **last dimension is the action dimension** ``d``; every leading dimension is a batch
  dimension. Log-densities and entropies are summed over the action dimension, so they have the
  batch shape (the input shape without its last dimension).
* Works in float32 and float64; the result has the dtype of the inputs.
* A minisac action lives in ``(-1, 1)^d``. The policy samples a pre-tanh Gaussian value
  ``u ~ N(loc, scale²)`` and acts with ``a = tanh(u)``. Mapping ``a`` to the environment's box
  ``[low, high]`` happens in exactly one place, :class:`ActionBounds`.

Change of variables for ``a = tanh(u)`` (elementwise, so the Jacobian is diagonal)::

    log π(a) = log N(u; loc, scale) − Σ_j log(1 − tanh(u_j)²)

and ``log(1 − tanh(u)²)`` is computed by :func:`log1m_tanh_sq` in a form that stays finite for
large ``|u|`` (the naive form gives ``log(0) = −inf`` once ``tanh(u)`` rounds to ±1).
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

__all__ = [
    "ActionBounds",
    "TanhNormal",
    "gaussian_entropy",
    "gaussian_log_prob",
    "log1m_tanh_sq",
]

LOG_2PI = math.log(2.0 * math.pi)
LOG_2 = math.log(2.0)


# ----------------------------------------------------------------------------------------------
# Closed forms
# ----------------------------------------------------------------------------------------------
def gaussian_log_prob(x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """Log-density of a diagonal Gaussian, summed over the last (action) dimension.

    log N(x; μ, σ) = Σ_j [ −½((x_j − μ_j)/σ_j)² − log σ_j − ½ log(2π) ]

    Args:
        x: a tensor that broadcasts with ``mean`` and ``std``; last dimension = action
            dimension ``d``.
        mean: the Gaussian's mean, broadcasting with ``x``.
        std: its standard deviation, broadcasting with ``x``; must be positive (not checked
            here: this is the inner-loop function).

    Returns:
        Tensor of the broadcast batch shape (everything but the last dimension).
        Gradients flow to all three arguments.
    """
    z = (x - mean) / std  # (..., d) standardised value
    return (-0.5 * z.pow(2) - torch.log(std) - 0.5 * LOG_2PI).sum(dim=-1)


def gaussian_entropy(std: torch.Tensor) -> torch.Tensor:
    """Differential entropy of a diagonal Gaussian (in nats), summed over the last dimension.

    H = Σ_j [ ½ log(2πe) + log σ_j ]   — it does not depend on the mean.

    Returns a tensor of shape ``std.shape[:-1]``.
    """
    return (0.5 * (LOG_2PI + 1.0) + torch.log(std)).sum(dim=-1)


def log1m_tanh_sq(u: torch.Tensor) -> torch.Tensor:
    """Elementwise ``log(1 − tanh(u)²)``, the log-Jacobian of ``a = tanh(u)``, computed stably.

    Using 1 − tanh(u)² = 4 / (e^u + e^−u)² = 4 e^−2u / (1 + e^−2u)², take logs:

        log(1 − tanh(u)²) = 2 · (log 2 − u − softplus(−2u))

    ``softplus`` is evaluated without overflow for any sign of ``u``, so this is finite
    (≈ 2 log 2 − 2|u|) where the naive ``log(1 − tanh(u)**2)`` gives ``−inf`` (float32, |u| ≳ 9).
    Not summed: the output has the shape of ``u``.
    """
    return 2.0 * (LOG_2 - u - F.softplus(-2.0 * u))


# ----------------------------------------------------------------------------------------------
# Tanh-squashed Gaussian
# ----------------------------------------------------------------------------------------------
def _as_float_tensor(value, name: str) -> torch.Tensor:
    if not isinstance(value, torch.Tensor):
        value = torch.as_tensor(value, dtype=torch.get_default_dtype())
    if not torch.is_floating_point(value):
        raise ValueError(f"{name} must be a floating-point tensor, got dtype {value.dtype}.")
    return value


class TanhNormal:
    """SAC policy distribution: ``u ~ N(loc, diag(scale²))``, action ``a = tanh(u) ∈ (−1, 1)^d``.

    Args:
        loc: Gaussian mean of the pre-tanh value, shape ``(*batch, d)``.
        scale: Gaussian standard deviation, positive, broadcastable with ``loc``.
        validate: check that ``scale > 0`` and both are finite (ValueError otherwise). Shapes
            and dtypes are always checked.

    The batch shape is the broadcast shape without its last dimension. Sampling with
    ``sample_shape`` gives actions of shape ``(*sample_shape, *batch, d)`` and log-probs of shape
    ``(*sample_shape, *batch)``.

    Use :meth:`rsample_with_log_prob` in SAC updates: it computes ``log π`` from the pre-tanh
    sample ``u`` (exact and stable) instead of inverting ``tanh`` (lossy near ±1).
    """

    def __init__(self, loc: torch.Tensor, scale: torch.Tensor, validate: bool = True) -> None:
        loc = _as_float_tensor(loc, "loc")
        if not isinstance(scale, torch.Tensor):
            scale = torch.as_tensor(scale, dtype=loc.dtype, device=loc.device)
        scale = _as_float_tensor(scale, "scale")
        if loc.dim() == 0:
            raise ValueError(
                "loc must have at least one dimension (the last dimension is the action "
                "dimension); for a 1-D action pass shape (..., 1)."
            )
        if loc.dtype != scale.dtype:
            raise ValueError(
                f"loc ({loc.dtype}) and scale ({scale.dtype}) must have the same dtype."
            )
        try:
            loc, scale = torch.broadcast_tensors(loc, scale)
        except RuntimeError as err:
            raise ValueError(
                f"loc of shape {tuple(loc.shape)} and scale of shape {tuple(scale.shape)} do "
                "not broadcast; give scale the shape of loc (or a shape that broadcasts to it)."
            ) from err
        if validate:
            self._validate(loc, scale)
        self._loc = loc
        self._scale = scale

    @staticmethod
    def _validate(loc: torch.Tensor, scale: torch.Tensor) -> None:
        with torch.no_grad():
            if not bool((scale > 0).all()):
                raise ValueError(
                    "scale must be strictly positive everywhere (got min "
                    f"{scale.min().item():.3g}); pass a standard deviation, e.g. log_std.exp()."
                )
            if not bool(torch.isfinite(loc).all() and torch.isfinite(scale).all()):
                raise ValueError("loc and scale must be finite (found inf or nan).")

    # -- shape and summary properties ----------------------------------------------------------
    @property
    def loc(self) -> torch.Tensor:
        """Mean of the pre-tanh Gaussian, shape ``(*batch, d)``."""
        return self._loc

    @property
    def scale(self) -> torch.Tensor:
        """Standard deviation of the pre-tanh Gaussian, shape ``(*batch, d)``."""
        return self._scale

    @property
    def batch_shape(self) -> torch.Size:
        return self._loc.shape[:-1]

    @property
    def act_dim(self) -> int:
        return self._loc.shape[-1]

    @property
    def mode(self) -> torch.Tensor:
        """Deterministic action ``tanh(loc)``, used for evaluation episodes.

        (It is the tanh of the Gaussian's mode, not the squashed density's mode: the Jacobian
        factor 1/(1 − a²) pushes that one away from 0, towards the nearer bound, and for
        loc = 0 and σ² > ½ the density has its peaks near ±1 and a dip at 0. SAC evaluates with
        ``tanh(loc)`` by convention.)
        """
        return torch.tanh(self._loc)

    def __repr__(self) -> str:
        return (
            f"TanhNormal(batch_shape={tuple(self.batch_shape)}, act_dim={self.act_dim}, "
            f"dtype={self._loc.dtype})"
        )

    # -- sampling ------------------------------------------------------------------------------
    def rsample_with_pre_tanh(
        self, sample_shape: torch.Size | tuple[int, ...] = ()
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised sample: ``u = loc + scale · ε`` with ``ε ~ N(0, I)``, ``a = tanh(u)``.

        Returns ``(u, a)``, both of shape ``(*sample_shape, *batch, d)``; gradients flow from
        both to ``loc`` and ``scale`` (the reparameterisation trick).
        """
        shape = torch.Size(sample_shape) + self._loc.shape
        eps = torch.randn(shape, dtype=self._loc.dtype, device=self._loc.device)
        u = self._loc + self._scale * eps  # (*sample_shape, *batch, d)
        return u, torch.tanh(u)

    def rsample_with_log_prob(
        self, sample_shape: torch.Size | tuple[int, ...] = ()
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised action and its log-density: ``(a, log π(a))``.

        ``log π(a) = log N(u; loc, scale) − Σ_j log(1 − tanh(u_j)²)``, computed from the pre-tanh
        sample ``u`` (never from ``atanh(a)``), so it is finite even when ``tanh(u)`` rounds to
        ±1. Shapes: ``a`` is ``(*sample_shape, *batch, d)``, ``log π`` is
        ``(*sample_shape, *batch)``. Both carry gradients to ``loc`` and ``scale``.
        """
        u, action = self.rsample_with_pre_tanh(sample_shape)
        log_prob = self._log_prob_from_pre_tanh(u)
        return action, log_prob

    def sample(self, sample_shape: torch.Size | tuple[int, ...] = ()) -> torch.Tensor:
        """Action sample without gradient, shape ``(*sample_shape, *batch, d)``."""
        with torch.no_grad():
            return self.rsample_with_pre_tanh(sample_shape)[1]

    # -- densities -----------------------------------------------------------------------------
    def _log_prob_from_pre_tanh(self, u: torch.Tensor) -> torch.Tensor:
        gaussian = gaussian_log_prob(u, self._loc, self._scale)  # (...,)  log N(u)
        return gaussian - log1m_tanh_sq(u).sum(dim=-1)  # − Σ log|d tanh(u)/du|

    def log_prob(self, action: torch.Tensor, eps: float | None = None) -> torch.Tensor:
        """Log-density of given actions in ``(−1, 1)^d`` (e.g. actions from a replay buffer).

        The action is first clamped to ``[−1 + eps, 1 − eps]`` and then inverted with
        ``u = atanh(a)``. The clamp matters because actions stored as float32 are often exactly
        ±1 (float32 ``tanh(u)`` rounds to 1 for ``u ≳ 9``), and ``atanh(±1) = ±inf``. Clamping
        replaces such an action by the nearest representable interior one, ``|u| ≤ atanh(1−eps)``
        (≈ 7.25 for eps = 1e-6, ≈ 14.2 for eps = 1e-12); the density is then exact for that
        nearby action, not for the boundary itself (which has density 0 or ∞).
        Default eps: 1e-6 for float32, 1e-12 for float64. (Not for float16 or bfloat16:
        1 − 1e-6 rounds to 1 there, so they would need eps ≥ 1e-3 and 1e-2.)

        Prefer :meth:`rsample_with_log_prob` for freshly sampled actions: it is exact.

        Args:
            action: shape broadcastable with ``(*batch, d)``, e.g. ``(*sample_shape, *batch, d)``.
        Returns:
            log π(action), shape = broadcast batch shape. Gradients flow to ``loc``, ``scale``
            and ``action`` (where the clamp is not active).
        """
        action = _as_float_tensor(action, "action")
        if action.dim() == 0 or action.shape[-1] not in (1, self.act_dim):
            raise ValueError(
                f"action has shape {tuple(action.shape)} but this distribution has action "
                f"dimension {self.act_dim}; the last dimension must be the action dimension."
            )
        if eps is None:
            eps = 1e-12 if action.dtype == torch.float64 else 1e-6
        if not 0.0 < eps < 1.0:
            raise ValueError(f"eps must lie in (0, 1), got {eps}.")
        a = action.clamp(-1.0 + eps, 1.0 - eps)
        u = torch.atanh(a)  # pre-tanh value
        return self._log_prob_from_pre_tanh(u)

    def entropy_estimate(self, n_samples: int = 1000) -> torch.Tensor:
        """Monte-Carlo estimate of the entropy ``H = −E[log π(a)]`` of the squashed action.

        The tanh-normal has no closed-form entropy. This averages ``−log π`` over ``n_samples``
        reparameterised samples (so it is differentiable; wrap in ``torch.no_grad()`` for
        logging). Standard error ≈ std(log π) / sqrt(n_samples). Shape = batch shape.

        Note ``H ≤ gaussian_entropy(scale)``: squashing only loses entropy.
        """
        if int(n_samples) < 1:
            raise ValueError(f"n_samples must be a positive integer, got {n_samples}.")
        _, log_prob = self.rsample_with_log_prob((int(n_samples),))  # (n, *batch)
        return -log_prob.mean(dim=0)


# ----------------------------------------------------------------------------------------------
# Action bounds: the one place minisac actions meet environment units
# ----------------------------------------------------------------------------------------------
class ActionBounds:
    """Affine map between minisac actions ``a ∈ [−1, 1]^d`` and env actions ``x ∈ [low, high]``.

    x = center + half_range · a,   with center = (high + low)/2, half_range = (high − low)/2.

    This is the ONLY place in minisac where actions are rescaled. The agent, its losses, the
    replay buffer and the temperature tuning all work with ``a ∈ [−1, 1]``; the environment
    wrapper calls :meth:`to_env` right before ``env.step``.

    **Densities and entropies.** The map is affine with constant Jacobian ``diag(half_range)``, so

        log p_env(x) = log π(a) − Σ_j log half_range_j      (= log π(a) − log_abs_det_jacobian)
        H_env        = H(π)   + Σ_j log half_range_j

    The entropy in env units is just the [−1, 1] entropy shifted by a constant. Example:
    HumanoidStandup-v5 has 17 actuators with bounds ±0.4, so half_range = 0.4 and
    Σ log 0.4 = 17 · log 0.4 ≈ −15.58 nats: the same policy has 15.58 nats *less* entropy when
    measured in env units. **minisac tunes α against the entropy of the [−1, 1] action**, so the
    usual target entropy ``−d`` means the same thing for every environment regardless of its
    bounds. Stable-Baselines3 (2.9) does the same: its squashed Gaussian's log-probability is
    computed in [−1, 1] (``common/distributions.py``) and actions are rescaled only to step the
    environment (``common/off_policy_algorithm.py``). CleanRL's ``sac_continuous_action.py``
    does not: it subtracts ``log(action_scale · (1 − y²))``, the environment-unit density
    (notebook 01).

    Args:
        low: a 1-D array or tensor of shape ``(d,)`` with finite entries, the lower bounds.
        high: the upper bounds, of the same shape, ``low < high`` elementwise (unbounded
            boxes are refused: tanh cannot reach them).
    """

    def __init__(self, low, high) -> None:
        low_np = np.asarray(
            low.detach().cpu().numpy() if isinstance(low, torch.Tensor) else low, dtype=np.float64
        )
        high_np = np.asarray(
            high.detach().cpu().numpy() if isinstance(high, torch.Tensor) else high,
            dtype=np.float64,
        )
        low_np, high_np = np.atleast_1d(low_np), np.atleast_1d(high_np)
        if low_np.shape != high_np.shape or low_np.ndim != 1:
            raise ValueError(
                f"low {low_np.shape} and high {high_np.shape} must be 1-D arrays of the same "
                "shape (one entry per action dimension)."
            )
        if not (np.all(np.isfinite(low_np)) and np.all(np.isfinite(high_np))):
            raise ValueError(
                "action bounds must be finite; a tanh policy cannot cover an unbounded box. "
                "Clip the environment's action space or choose finite bounds."
            )
        if not np.all(low_np < high_np):
            bad = np.flatnonzero(~(low_np < high_np)).tolist()
            raise ValueError(f"need low < high in every dimension; violated at indices {bad}.")
        self.low = low_np  # (d,) float64
        self.high = high_np  # (d,) float64
        self.center = 0.5 * (high_np + low_np)  # (d,)
        self.half_range = 0.5 * (high_np - low_np)  # (d,)

    @classmethod
    def from_space(cls, space) -> ActionBounds:
        """Build from a ``gymnasium.spaces.Box`` (uses ``space.low`` and ``space.high``)."""
        return cls(space.low, space.high)

    @property
    def act_dim(self) -> int:
        return int(self.low.shape[0])

    @property
    def log_abs_det_jacobian(self) -> float:
        """``Σ_j log((high_j − low_j)/2)``: log-volume change of the map [−1, 1]^d → [low, high]."""
        return float(np.sum(np.log(self.half_range)))

    def _like(self, arr: np.ndarray, ref):
        if isinstance(ref, torch.Tensor):
            return torch.as_tensor(arr, dtype=ref.dtype, device=ref.device)
        ref_dtype = np.asarray(ref).dtype
        return arr.astype(ref_dtype if np.issubdtype(ref_dtype, np.floating) else np.float64)

    def to_env(self, a):
        """Map minisac actions ``a ∈ [−1, 1]^d`` (shape ``(..., d)``) to env units.

        Returns the same type as ``a`` (tensor or numpy array). Values of ``a`` are not clipped.
        """
        return self._like(self.center, a) + self._like(self.half_range, a) * a

    def from_env(self, x):
        """Inverse of :meth:`to_env`: env-unit actions ``x`` (shape ``(..., d)``) to ``[−1, 1]``."""
        return (x - self._like(self.center, x)) / self._like(self.half_range, x)

    def env_log_prob(self, log_prob):
        """Log-density in env units: ``log p_env(x) = log π(a) − log_abs_det_jacobian``."""
        return log_prob - self.log_abs_det_jacobian

    def env_entropy(self, entropy):
        """Entropy in env units: ``H_env = H(π) + log_abs_det_jacobian`` (see class docstring)."""
        return entropy + self.log_abs_det_jacobian

    def __repr__(self) -> str:
        return (
            f"ActionBounds(act_dim={self.act_dim}, "
            f"log_abs_det_jacobian={self.log_abs_det_jacobian:.4f})"
        )
