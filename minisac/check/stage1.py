"""Checks for the stage-1 exercises: Gaussian policies, reparameterisation, tanh squashing, entropy.

Every exercise function takes the actor's raw outputs ``(loc, log_std)``: ``σ = exp(log_std)``.
Shapes follow :mod:`minisac.distributions`: the last dimension is the action dimension ``d``,
every leading dimension is a batch dimension, and log-densities are summed over ``d``.

Each check draws seeded random inputs (random batch shape and action dimension), compares the
student's answer with :mod:`minisac.distributions`, and when they disagree computes known-wrong
variants to name the likely mistake. Checks that sample use ``torch.random.fork_rng`` so they
leave the notebook's random stream untouched.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from minisac import distributions as D
from minisac.check import CheckFailed, call_student, compare, passed, to_numpy

__all__ = [
    "check_entropy_estimate",
    "check_gaussian_log_prob",
    "check_reparameterised_sample",
    "check_squashed_log_prob",
    "check_tanh_log_jacobian",
]

LOG_2PI = math.log(2.0 * math.pi)
LOG_2 = math.log(2.0)

# The float32 values at which the naive tanh correction breaks (tanh rounds to ±1 for |u| ≳ 9).
PROBE_U = (-50.0, -20.0, -9.5, -1.0, 0.0, 0.5, 9.5, 20.0, 50.0)


# ----------------------------------------------------------------------------------------------
# Input generators and small helpers
# ----------------------------------------------------------------------------------------------
def _shapes(rng: np.random.Generator) -> tuple[tuple[int, ...], int]:
    """A random batch shape (one or two dims) and an action dimension, all sizes distinct.

    Distinct sizes make "summed over the wrong dimension" visible as a wrong shape.
    """
    sizes = [int(s) for s in rng.choice(np.arange(2, 8), size=3, replace=False)]
    batch = tuple(sizes[:2]) if rng.random() < 0.5 else (sizes[0],)
    return batch, sizes[2]


def _tensor(array: np.ndarray, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    return torch.as_tensor(np.asarray(array), dtype=dtype)


def _signed_uniform(rng: np.random.Generator, low: float, high: float, shape) -> np.ndarray:
    """Values with |x| in [low, high] and a random sign (keeps log_std away from 0)."""
    return rng.uniform(low, high, size=shape) * rng.choice([-1.0, 1.0], size=shape)


def _fmt_shape(shape: Sequence[int]) -> str:
    return str(tuple(int(s) for s in shape))


def _require_tensor(name: str, got, what: str = "a torch tensor") -> torch.Tensor:
    if not isinstance(got, torch.Tensor):
        raise CheckFailed(
            f"{name}: expected {what}, got {type(got).__name__}.\n"
            "Likely mistake: you used numpy or Python math; use torch operations so that the "
            "result is a tensor that gradients can flow through."
        )
    return got


def _check_shape(
    name: str, got: torch.Tensor, expected: Sequence[int], mistakes: dict[str, Sequence[int]]
) -> None:
    """Raise with a named mistake when ``got`` does not have the ``expected`` shape."""
    got_shape = tuple(got.shape)
    if got_shape == tuple(expected):
        return
    message = f"{name}: wrong shape: expected {_fmt_shape(expected)}, got {_fmt_shape(got_shape)}."
    for description, shape in mistakes.items():
        if tuple(shape) == got_shape:
            message += f"\nLikely mistake: {description}."
            break
    raise CheckFailed(message)


def _grads(name: str, out: torch.Tensor, *inputs: torch.Tensor) -> list[torch.Tensor | None]:
    """Gradients of ``out.sum()`` with respect to ``inputs`` (None where no gradient flows)."""
    if not out.requires_grad:
        return [None] * len(inputs)
    try:
        grads = torch.autograd.grad(out.sum(), inputs, allow_unused=True)
    except RuntimeError as err:
        raise CheckFailed(f"{name}: backpropagating through your result failed: {err}") from err
    return list(grads)


# ----------------------------------------------------------------------------------------------
# 1. Gaussian log-likelihood
# ----------------------------------------------------------------------------------------------
def check_gaussian_log_prob(fn: Callable, seed: int = 0) -> None:
    """``fn(x, mean, log_std) -> log N(x; mean, exp(log_std))`` summed over the last dimension.

    Compared with :func:`minisac.distributions.gaussian_log_prob` on a random batch (float64),
    then with broadcast ``mean`` and ``log_std`` of shape ``(d,)``; gradients must reach
    ``mean`` and ``log_std``.
    """
    name = "gaussian_log_prob"
    rng = np.random.default_rng(seed)
    batch, d = _shapes(rng)
    shape = (*batch, d)
    mean = _tensor(rng.normal(size=shape))
    log_std = _tensor(_signed_uniform(rng, 0.3, 1.2, shape))
    std = log_std.exp()
    x = mean + 1.5 * std * _tensor(rng.normal(size=shape))
    inputs = f"x, mean, log_std of shape {_fmt_shape(shape)} (seed {seed})"

    mean_in = mean.clone().requires_grad_(True)
    log_std_in = log_std.clone().requires_grad_(True)
    got = _require_tensor(name, call_student(fn, x.clone(), mean_in, log_std_in, exercise=name))
    expected = D.gaussian_log_prob(x, mean, std)

    z = (x - mean) / std  # (*batch, d)
    per_dim = -0.5 * z**2 - log_std - 0.5 * LOG_2PI  # (*batch, d) the terms to be summed
    z_ls = (x - mean) / log_std  # log_std used where σ belongs
    mistakes = {
        "you did not sum over the action dimension: log π of a vector action is the sum of "
        "its per-dimension terms, .sum(dim=-1)": per_dim,
        "you summed over the batch (dimension 0) instead of the action dimension: use "
        ".sum(dim=-1)": per_dim.sum(0),
        "you summed over every dimension; sum over the action dimension only (dim=-1) and keep "
        "the batch shape": per_dim.sum(),
        "you averaged over the action dimension; independent coordinates add their "
        "log-densities, so use .sum(dim=-1)": per_dim.mean(-1),
        "the sign is flipped: this is the negative log-likelihood −log N": -expected,
        "the −½·log(2π) term is missing from each dimension": (-0.5 * z**2 - log_std).sum(-1),
        "the −log σ term is missing (each 1-D density is exp(−z²/2) / (σ√(2π)))": (
            -0.5 * z**2 - 0.5 * LOG_2PI
        ).sum(-1),
        "you used log_std where the standard deviation is expected: σ = exp(log_std)": (
            -0.5 * z_ls**2 - torch.log(log_std) - 0.5 * LOG_2PI
        ).sum(-1),
        "you divided by log_std instead of σ = exp(log_std) in z = (x − mean) / σ": (
            -0.5 * z_ls**2 - log_std - 0.5 * LOG_2PI
        ).sum(-1),
        "you divided by the variance σ² instead of σ in z = (x − mean) / σ": (
            -0.5 * ((x - mean) / std**2) ** 2 - log_std - 0.5 * LOG_2PI
        ).sum(-1),
        "the ½ in front of z² is missing": (-(z**2) - log_std - 0.5 * LOG_2PI).sum(-1),
        "you subtracted log σ² = 2·log_std instead of log σ": (
            -0.5 * z**2 - 2 * log_std - 0.5 * LOG_2PI
        ).sum(-1),
        "you subtracted log(2π) instead of ½·log(2π)": (-0.5 * z**2 - log_std - LOG_2PI).sum(-1),
    }
    compare(
        name,
        got,
        expected,
        inputs=inputs,
        atol=1e-8,
        rtol=1e-8,
        mistakes=mistakes,
        hint="log N(x; μ, σ) = Σ_j [−½((x_j − μ_j)/σ_j)² − log σ_j − ½ log(2π)], σ = exp(log_std).",
    )
    grad_mean, grad_log_std = _grads(name, got, mean_in, log_std_in)
    if grad_mean is None or grad_log_std is None:
        missing = " and ".join(
            n for n, g in (("mean", grad_mean), ("log_std", grad_log_std)) if g is None
        )
        raise CheckFailed(
            f"{name}: no gradient reaches {missing}.\n"
            "Likely mistake: part of the computation was detached (.detach(), .item(), numpy, or "
            "torch.no_grad()). The actor is trained through this log-density."
        )

    # Broadcasting: one mean and log_std for the whole batch, as for a state-independent policy.
    mean_1, log_std_1 = mean.reshape(-1, d)[0], log_std.reshape(-1, d)[0]  # (d,)
    got_b = call_student(fn, x.clone(), mean_1.clone(), log_std_1.clone(), exercise=name)
    compare(
        name,
        got_b,
        D.gaussian_log_prob(x, mean_1, log_std_1.exp()),
        inputs=f"x of shape {_fmt_shape(shape)} with mean and log_std of shape ({d},)",
        atol=1e-8,
        rtol=1e-8,
        hint="let broadcasting do the work: no loops, no reshapes of mean or log_std.",
    )
    passed(name, "it matches minisac.distributions.gaussian_log_prob, with gradients")


# ----------------------------------------------------------------------------------------------
# 2. Reparameterised sample
# ----------------------------------------------------------------------------------------------
def check_reparameterised_sample(fn: Callable, seed: int = 0) -> None:
    """``fn(loc, log_std, sample_shape) -> u`` with ``u = loc + exp(log_std) · ε``, ``ε ~ N(0, I)``.

    Shape ``(*sample_shape, *loc.shape)``. Checked: the shape, the mean and spread of many
    samples, independent noise across samples, batch and action dimensions, and that gradients
    reach ``loc`` and ``log_std`` with the reparameterisation values ``∂u/∂loc = 1`` and
    ``∂u/∂log_std = σ·ε = u − loc``.
    """
    name = "reparameterised_sample"
    rng = np.random.default_rng(seed)
    batch, d = _shapes(rng)
    shape = (*batch, d)
    loc = _tensor(rng.normal(size=shape) * 2.0)
    log_std = _tensor(_signed_uniform(rng, 0.8, 1.3, shape))
    std = log_std.exp()

    with torch.random.fork_rng():
        torch.manual_seed(seed)
        # Shapes first, with a small 2-D sample_shape and with sample_shape = ().
        for sample_shape in ((), (3, 2)):
            got = _require_tensor(
                name, call_student(fn, loc.clone(), log_std.clone(), sample_shape, exercise=name)
            )
            _check_shape(
                name,
                got,
                (*sample_shape, *shape),
                {
                    "you ignored sample_shape; the result has shape (*sample_shape, *loc.shape)": (
                        shape
                    ),
                    "sample_shape goes in FRONT of loc's shape, not behind it": (
                        *shape,
                        *sample_shape,
                    ),
                },
            )

        n = 20_000
        loc_in = loc.clone().requires_grad_(True)
        log_std_in = log_std.clone().requires_grad_(True)
        u = _require_tensor(name, call_student(fn, loc_in, log_std_in, (n,), exercise=name))
    _check_shape(name, u, (n, *shape), {})
    inputs = f"loc, log_std of shape {_fmt_shape(shape)} (seed {seed}) and {n} samples"
    samples = u.detach().to(torch.float64)  # (n, *batch, d)

    # Statistics of the n samples, one per (batch, action) entry.
    sample_mean, sample_std = samples.mean(0), samples.std(0)
    if bool((sample_std < 1e-9).all()):
        raise CheckFailed(
            f"{name}: all {n} samples are identical for {inputs}.\n"
            "Likely mistake: ε was drawn once and reused (or not drawn at all); draw "
            "torch.randn(*sample_shape, *loc.shape), a fresh ε for every sample."
        )

    def fits(mu: torch.Tensor, sigma: torch.Tensor) -> bool:
        mean_ok = (sample_mean - mu).abs() <= 6.0 * sigma / math.sqrt(n) + 1e-9
        std_ok = (sample_std - sigma).abs() <= 0.05 * sigma + 1e-9
        return bool(mean_ok.all() and std_ok.all())

    if not fits(loc, std):
        candidates = [
            ("you used log_std as the standard deviation; σ = exp(log_std)", loc, log_std.abs()),
            ("ε was multiplied by the variance σ² = exp(2·log_std), not by σ", loc, std**2),
            (
                "you treated log_std as a log-variance: σ = exp(log_std), not exp(log_std / 2)",
                loc,
                std.sqrt(),
            ),
            ("ε is not scaled: u = loc + σ·ε", loc, torch.ones_like(std)),
            ("loc is missing: u = loc + σ·ε", torch.zeros_like(loc), std),
            ("loc and σ are swapped: u = loc + σ·ε", std, loc.abs()),
            (
                "ε must be standard normal (torch.randn), not uniform on [0, 1) (torch.rand)",
                loc + 0.5 * std,
                std / math.sqrt(12.0),
            ),
        ]
        message = (
            f"{name}: the samples have the wrong distribution for {inputs}.\n"
            f"  expected mean {_short(loc)} and std {_short(std)}\n"
            f"  got      mean {_short(sample_mean)} and std {_short(sample_std)}"
        )
        for description, mu, sigma in candidates:
            if fits(mu, sigma):
                message += f"\nLikely mistake: {description}."
                break
        else:
            message += "\nHint: u = loc + exp(log_std) * torch.randn(*sample_shape, *loc.shape)."
        raise CheckFailed(message)

    # Independence: standardised noise must be uncorrelated across batch entries and actions.
    eps = ((samples - loc) / std).reshape(n, -1, d)  # (n, prod(batch), d)

    def corr(a: torch.Tensor, b: torch.Tensor) -> float:
        return float(torch.corrcoef(torch.stack([a, b]))[0, 1])

    if eps.shape[1] > 1 and abs(corr(eps[:, 0, 0], eps[:, 1, 0])) > 0.1:
        raise CheckFailed(
            f"{name}: the noise is the same for different batch entries ({inputs}).\n"
            "Likely mistake: ε has shape (*sample_shape, d) and is broadcast over the batch; "
            "draw ε with the full shape (*sample_shape, *loc.shape)."
        )
    if abs(corr(eps[:, 0, 0], eps[:, 0, 1])) > 0.1:
        raise CheckFailed(
            f"{name}: the noise is the same for every action dimension ({inputs}).\n"
            "Likely mistake: one ε per sample is broadcast over the action dimension; draw ε "
            "with the full shape (*sample_shape, *loc.shape)."
        )

    # Gradients: the whole point of the trick.
    grad_loc, grad_log_std = _grads(name, u, loc_in, log_std_in)
    no_flow = (
        "Likely mistake: the sample was drawn without reparameterisation (.sample(), "
        "torch.normal(loc, σ), torch.no_grad() or .detach()). Write u = loc + σ·ε with "
        "ε = torch.randn(...), so u is a differentiable function of loc and log_std."
    )
    if grad_loc is None and grad_log_std is None:
        raise CheckFailed(f"{name}: your sample carries no gradient at all.\n{no_flow}")
    zero = torch.zeros_like(loc)
    grad_loc = zero if grad_loc is None else grad_loc
    grad_log_std = zero if grad_log_std is None else grad_log_std
    if bool((grad_loc == 0).all() and (grad_log_std == 0).all()):
        raise CheckFailed(f"{name}: the gradients to loc and log_std are all zero.\n{no_flow}")
    expected_grad_loc = torch.full_like(loc, float(n))  # Σ_samples ∂u/∂loc = n
    expected_grad_log_std = (samples - loc).sum(0)  # Σ_samples σ·ε
    if not torch.allclose(grad_loc.double(), expected_grad_loc, rtol=1e-4, atol=1e-6):
        raise CheckFailed(
            f"{name}: wrong gradient with respect to loc for {inputs}: the sum over samples of "
            f"∂u/∂loc should be {n}, got {_short(grad_loc)}.\n"
            "Likely mistake: loc was detached or enters u other than as loc + σ·ε."
        )
    if not torch.allclose(grad_log_std.double(), expected_grad_log_std, rtol=1e-4, atol=1e-3):
        raise CheckFailed(
            f"{name}: wrong gradient with respect to log_std for {inputs}.\n"
            f"  expected Σ σ·ε = {_short(expected_grad_log_std)}\n"
            f"  got              {_short(grad_log_std)}\n"
            "Likely mistake: σ (or log_std) was detached, so the spread of the policy cannot "
            "be trained through the sample; use σ = log_std.exp() inside the graph."
        )
    passed(name, "right shape and distribution, and gradients flow to loc and log_std")


def _short(x: torch.Tensor, limit: int = 4) -> str:
    """The first few values of a tensor, for messages."""
    flat = to_numpy(x).ravel()
    body = np.array2string(flat[:limit], precision=3, separator=", ")
    return body + (" …" if flat.size > limit else "")


# ----------------------------------------------------------------------------------------------
# 3. The tanh log-density correction
# ----------------------------------------------------------------------------------------------
def check_tanh_log_jacobian(fn: Callable, seed: int = 0) -> None:
    """``fn(u) -> log(1 − tanh(u)²)`` elementwise (same shape as ``u``), stable for large |u|.

    Compared with :func:`minisac.distributions.log1m_tanh_sq` on moderate float64 values, then
    on float32 values up to |u| = 50, where the value and its gradient (−2·tanh(u)) must be
    finite and right.
    """
    name = "tanh_log_jacobian"
    rng = np.random.default_rng(seed)
    batch, d = _shapes(rng)
    shape = (*batch, d)
    u = _tensor(rng.uniform(-4.0, 4.0, size=shape))
    got = _require_tensor(name, call_student(fn, u.clone(), exercise=name))
    expected = D.log1m_tanh_sq(u)
    t = torch.tanh(u)
    log_1m_u_sq = torch.log(1.0 - u**2)  # NaN for |u| > 1
    mistakes = {
        "this function is elementwise; don't sum over the action dimension here (the "
        "squashed log-prob does that)": expected.sum(-1),
        "the sign is flipped: log(1 − tanh(u)²) ≤ 0 because 1 − tanh² ≤ 1": -expected,
        "the factor 2 is missing: log(1 − tanh(u)²) = 2·(log 2 − u − softplus(−2u))": (
            LOG_2 - u - F.softplus(-2 * u)
        ),
        "softplus(2u) should be softplus(−2u): 2·(log 2 − u − softplus(−2u))": 2
        * (LOG_2 - u - F.softplus(2 * u)),
        "the log 2 term is missing: 2·(log 2 − u − softplus(−2u))": 2 * (-u - F.softplus(-2 * u)),
        "you applied the formula to u instead of tanh(u): the correction is log(1 − tanh(u)²)": (
            log_1m_u_sq
        ),
        "the square is missing: log(1 − tanh(u)²), not log(1 − tanh(u))": torch.log(1.0 - t),
        "adding a small constant inside the log (log(1 − tanh² + ε)) biases the result; use "
        "the exact stable form 2·(log 2 − u − softplus(−2u))": torch.log(1 - t**2 + 1e-6),
    }
    compare(
        name,
        got,
        expected,
        inputs=f"u of shape {_fmt_shape(shape)} with |u| ≤ 4 (seed {seed})",
        atol=1e-8,
        rtol=1e-7,
        mistakes=mistakes,
        hint="1 − tanh(u)² = 4e^(−2u) / (1 + e^(−2u))²; take the log of that.",
    )

    # Large |u| in float32, where tanh(u) rounds to exactly ±1.
    probe = torch.tensor(PROBE_U, dtype=torch.float32, requires_grad=True)
    got32 = _require_tensor(name, call_student(fn, probe, exercise=name))
    expected32 = D.log1m_tanh_sq(probe.detach())
    values = to_numpy(got32).reshape(-1)
    where = f"float32 u = {list(PROBE_U)}"
    if values.shape != (len(PROBE_U),):
        raise CheckFailed(f"{name}: wrong shape for {where}: got {_fmt_shape(got32.shape)}.")
    if not np.all(np.isfinite(values)):
        bad = [PROBE_U[i] for i in np.flatnonzero(~np.isfinite(values))]
        message = (
            f"{name}: your result is {values[~np.isfinite(values)][0]} at u = {bad[0]} ({where})."
        )
        if min(abs(b) for b in bad) >= 9.0:
            message += (
                "\nLikely mistake: log(1 − a²) without the stable form is −inf for u = 20: in "
                "float32 tanh(20) rounds to exactly 1, so 1 − tanh² = 0. Use the identity "
                "log(1 − tanh(u)²) = 2·(log 2 − u − softplus(−2u)), which never forms 1 − tanh²."
            )
        raise CheckFailed(message)
    expected_values = to_numpy(expected32)
    if np.any(values > expected_values + 1.0):
        i = int(np.argmax(values - expected_values))
        raise CheckFailed(
            f"{name}: at u = {PROBE_U[i]} (float32) you return {values[i]:.4g}, the true value "
            f"is {expected_values[i]:.4g} ≈ 2·log 2 − 2|u|.\n"
            "Likely mistake: you kept the log finite by clamping or by adding a small constant; "
            "that caps the correction at log(ε). Use the exact stable form "
            "2·(log 2 − u − softplus(−2u))."
        )
    compare(name, got32, expected32, inputs=where, atol=1e-4, rtol=1e-5)
    (grad,) = _grads(name, got32, probe)
    if grad is None:
        raise CheckFailed(
            f"{name}: no gradient flows back to u.\nLikely mistake: the result was detached "
            "or computed with numpy; use torch operations."
        )
    grad_np = to_numpy(grad)
    if not np.all(np.isfinite(grad_np)):
        bad = PROBE_U[int(np.flatnonzero(~np.isfinite(grad_np))[0])]
        raise CheckFailed(
            f"{name}: the gradient is {grad_np[~np.isfinite(grad_np)][0]} at u = {bad} "
            f"(float32).\nLikely mistake: a torch.where/clamp hides the inf in the value but not "
            "in the gradient; use the stable form everywhere."
        )
    compare(
        f"{name} (gradient)",
        grad,
        -2.0 * torch.tanh(probe.detach()),
        inputs=where,
        atol=1e-4,
        rtol=1e-4,
        hint="d/du log(1 − tanh(u)²) = −2·tanh(u).",
    )
    passed(name, "it matches log1m_tanh_sq and stays finite (with its gradient) up to |u| = 50")


# ----------------------------------------------------------------------------------------------
# 4. Squashed-Gaussian log-prob
# ----------------------------------------------------------------------------------------------
def _squashed_reference(u: torch.Tensor, loc: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log π(tanh u) = log N(u; loc, σ) − Σ_j log(1 − tanh(u_j)²), the TanhNormal density."""
    return D.gaussian_log_prob(u, loc, log_std.exp()) - D.log1m_tanh_sq(u).sum(-1)


def check_squashed_log_prob(fn: Callable, seed: int = 0) -> None:
    """``fn(u, loc, log_std) -> log π(a)`` for ``a = tanh(u)``, summed over the action dimension.

    Compared with minisac's :class:`~minisac.distributions.TanhNormal` density on a random
    float64 batch, then on float32 samples with |u| up to 20 (must be finite, with finite
    gradients to ``loc`` and ``log_std``).
    """
    name = "squashed_log_prob"
    rng = np.random.default_rng(seed)
    batch, d = _shapes(rng)
    shape = (*batch, d)
    loc = _tensor(rng.normal(size=shape))
    log_std = _tensor(_signed_uniform(rng, 0.3, 1.0, shape))
    std = log_std.exp()
    u = loc + std * _tensor(rng.normal(size=shape))
    got = _require_tensor(
        name, call_student(fn, u.clone(), loc.clone(), log_std.clone(), exercise=name)
    )
    expected = _squashed_reference(u, loc, log_std)
    gauss = D.gaussian_log_prob(u, loc, std)  # (*batch,)
    correction = D.log1m_tanh_sq(u)  # (*batch, d)
    gauss_with_log_std = D.gaussian_log_prob(u, loc, log_std)  # NaN where log_std < 0
    mistakes = {
        "the correction is missing: log π(a) = log N(u; loc, σ) − Σ_j log(1 − tanh(u_j)²)": gauss,
        "the correction has the wrong sign: subtract Σ_j log(1 − tanh(u_j)²), don't add it": (
            gauss + correction.sum(-1)
        ),
        "you evaluated the Gaussian at the action a = tanh(u); evaluate it at the pre-tanh u": (
            D.gaussian_log_prob(torch.tanh(u), loc, std) - correction.sum(-1)
        ),
        "the correction was computed at loc instead of at the sample u": (
            gauss - D.log1m_tanh_sq(loc).sum(-1)
        ),
        "you used log_std where the standard deviation is expected: σ = exp(log_std)": (
            gauss_with_log_std - correction.sum(-1)
        ),
        "the correction is not summed over the action dimension (the Gaussian part is)": (
            gauss.unsqueeze(-1) - correction
        ),
        "you summed over the batch (dimension 0) instead of the action dimension": (
            (-0.5 * ((u - loc) / std) ** 2 - log_std - 0.5 * LOG_2PI - correction).sum(0)
        ),
        "you averaged over the action dimension instead of summing": (
            (-0.5 * ((u - loc) / std) ** 2 - log_std - 0.5 * LOG_2PI - correction).mean(-1)
        ),
    }
    compare(
        name,
        got,
        expected,
        inputs=f"u, loc, log_std of shape {_fmt_shape(shape)} (seed {seed})",
        atol=1e-8,
        rtol=1e-8,
        mistakes=mistakes,
        hint="log π(a) = gaussian_log_prob(u, loc, log_std) − tanh_log_jacobian(u).sum(-1).",
    )

    # float32 with saturated tanh: the naive correction makes log π = +inf here.
    loc32 = torch.tensor([[12.0, -12.0, 0.0], [3.0, -1.0, 0.5]], requires_grad=True)
    log_std32 = torch.tensor([[0.7, 0.7, -0.5], [0.0, 0.2, -1.0]], requires_grad=True)
    u32 = torch.tensor([[20.0, -20.0, 0.5], [9.5, -3.0, 0.4]])
    where = f"float32 u = {u32.tolist()}"
    got32 = _require_tensor(name, call_student(fn, u32.clone(), loc32, log_std32, exercise=name))
    values = to_numpy(got32)
    if not np.all(np.isfinite(values)):
        raise CheckFailed(
            f"{name}: your log-prob is {values.ravel()[~np.isfinite(values.ravel())][0]} for "
            f"{where}.\nLikely mistake: log(1 − a²) without the stable form is −inf for u = 20 "
            "(float32 tanh(20) is exactly 1), so log π becomes +inf. Use the stable "
            "correction 2·(log 2 − u − softplus(−2u)) (your tanh_log_jacobian)."
        )
    expected32 = _squashed_reference(u32, loc32.detach(), log_std32.detach())
    compare(name, got32, expected32, inputs=where, atol=1e-3, rtol=1e-5)
    grad_loc, grad_log_std = _grads(name, got32, loc32, log_std32)
    for param, grad in (("loc", grad_loc), ("log_std", grad_log_std)):
        if grad is None or not bool(torch.isfinite(grad).all()):
            raise CheckFailed(
                f"{name}: the gradient to {param} is "
                f"{'missing' if grad is None else 'not finite'} for {where}.\nLikely mistake: "
                "part of the computation is detached or unstable; the actor is trained "
                "through this log-prob."
            )
    passed(name, "it matches the TanhNormal density and stays finite for saturated actions")


# ----------------------------------------------------------------------------------------------
# 5. Monte-Carlo entropy estimate
# ----------------------------------------------------------------------------------------------
_HERMITE_NODES, _HERMITE_WEIGHTS = np.polynomial.hermite_e.hermegauss(120)


def tanh_normal_entropy_quadrature(loc, std) -> np.ndarray:
    """Exact (quadrature) entropy of TanhNormal(loc, std), summed over the last dimension.

    H(a) = H(u) + E_u[Σ_j log(1 − tanh(u_j)²)] with u ~ N(loc, std²); the coordinates are
    independent, so each 1-D expectation is a Gauss–Hermite sum. float64 numpy.
    """
    loc, std = to_numpy(loc), to_numpy(std)
    u = loc[..., None] + std[..., None] * _HERMITE_NODES  # (..., d, nodes)
    weights = _HERMITE_WEIGHTS / math.sqrt(2.0 * math.pi)
    expected_log_jac = (to_numpy(D.log1m_tanh_sq(torch.from_numpy(u))) * weights).sum(-1)
    return (0.5 * (LOG_2PI + 1.0) + np.log(std) + expected_log_jac).sum(-1)


def check_entropy_estimate(fn: Callable, seed: int = 0) -> None:
    """``fn(loc, log_std, n_samples) -> Ĥ``: a Monte-Carlo estimate of the TanhNormal entropy.

    ``Ĥ = −(1/n) Σ_i log π(a_i)`` over ``n`` reparameterised samples, shape = batch shape.
    Compared with the exact entropy (Gauss–Hermite quadrature) within 5 standard errors,
    and gradients must reach ``loc`` and ``log_std``.
    """
    name = "entropy_estimate"
    rng = np.random.default_rng(seed)
    batch, d = _shapes(rng)
    d = min(d, 4)
    shape = (*batch, d)
    loc = _tensor(rng.normal(size=shape))
    log_std = _tensor(rng.uniform(-1.0, 0.7, size=shape))
    std = log_std.exp()
    n = 20_000
    inputs = f"loc, log_std of shape {_fmt_shape(shape)} (seed {seed}) and n_samples={n}"

    with torch.random.fork_rng():
        torch.manual_seed(seed)
        loc_in = loc.clone().requires_grad_(True)
        log_std_in = log_std.clone().requires_grad_(True)
        got = _require_tensor(name, call_student(fn, loc_in, log_std_in, n, exercise=name))
        torch.manual_seed(seed + 1)
        _, ref_log_prob = D.TanhNormal(loc, std).rsample_with_log_prob((n,))  # (n, *batch)

    exact = torch.from_numpy(tanh_normal_entropy_quadrature(loc, std))  # (*batch,)
    standard_error = ref_log_prob.std(0) / math.sqrt(n)  # (*batch,)
    tol = float(5.0 * standard_error.max()) + 1e-6
    _check_shape(
        name,
        got,
        batch,
        {
            "you averaged over everything, including the batch; average over the samples "
            "(dimension 0) only": (),
            "you averaged over the batch instead of over the samples: log π has shape "
            "(n_samples, *batch), average over dimension 0": (n,),
            "you averaged over the last dimension instead of the sample dimension": (
                n,
                *batch[:-1],
            ),
            "your log-prob was not summed over the action dimension": shape,
        },
    )
    gaussian_entropy = D.gaussian_entropy(std)  # (*batch,)
    got_np, exact_np = to_numpy(got), to_numpy(exact)
    if np.allclose(got_np, n * exact_np, rtol=0.05, atol=n * tol):
        raise CheckFailed(
            f"{name}: your estimate is about n_samples = {n} times the entropy for {inputs}.\n"
            "Likely mistake: you summed −log π over the samples instead of averaging."
        )
    compare(
        name,
        got,
        exact,
        inputs=inputs,
        atol=tol,
        rtol=0.0,
        mistakes={
            "the sign is flipped: the entropy is H = −E[log π(a)]": -exact,
            "this is the entropy of the pre-tanh Gaussian (closed form, or log π without the "
            "tanh correction); squashing lowers it: H(a) = H(u) + E[Σ_j log(1 − tanh(u_j)²)]": (
                gaussian_entropy
            ),
            "the tanh correction has the wrong sign: the squashed entropy can only be LOWER "
            "than the Gaussian's": 2 * gaussian_entropy - exact,
        },
        hint=(
            "draw u = loc + σ·ε with ε of shape (n_samples, *loc.shape), compute log π of "
            "a = tanh(u) from u, and return −log π averaged over dimension 0. An estimate "
            "from only a few samples would also miss by this much."
        ),
    )
    grad_loc, grad_log_std = _grads(name, got, loc_in, log_std_in)
    if grad_loc is None or grad_log_std is None or bool((grad_log_std == 0).all()):
        raise CheckFailed(
            f"{name}: your estimate carries no gradient to loc and log_std.\nLikely mistake: "
            "the samples were drawn without reparameterisation (.sample(), torch.normal, "
            "no_grad or .detach()); use your reparameterised_sample so the estimate is "
            "differentiable, as SAC's losses need."
        )
    passed(name, f"within {tol:.3f} nats of the exact entropy, and differentiable")
