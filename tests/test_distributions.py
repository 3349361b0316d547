"""Tests for minisac.distributions: closed forms, TanhNormal, ActionBounds."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate
from torch.distributions import (
    AffineTransform,
    Independent,
    Normal,
    TanhTransform,
    TransformedDistribution,
)

from minisac.distributions import (
    ActionBounds,
    TanhNormal,
    gaussian_entropy,
    gaussian_log_prob,
    log1m_tanh_sq,
)

torch.set_num_threads(1)

DTYPES = [torch.float32, torch.float64]
# Gauss-Legendre nodes and weights on (-1, 1): exact for polynomials of degree < 2·400.
GL_NODES, GL_WEIGHTS = np.polynomial.legendre.leggauss(400)


def reference_tanh_normal(loc: torch.Tensor, scale: torch.Tensor) -> Independent:
    """torch's own tanh-squashed Gaussian, with the action dimension as event dimension."""
    return Independent(TransformedDistribution(Normal(loc, scale), [TanhTransform()]), 1)


def reference_log_prob_from_u(u, loc, scale) -> torch.Tensor:
    """log π(tanh u) computed in float64 with torch.distributions, from the pre-tanh value."""
    u, loc, scale = (t.detach().double() for t in (u, loc, scale))
    log_det = TanhTransform().log_abs_det_jacobian(u, torch.tanh(u))
    return (Normal(loc, scale).log_prob(u) - log_det).sum(-1)


def density_1d(loc: float, scale: float):
    """Vectorised TanhNormal density on (-1, 1) for a 1-D action, float64 numpy in and out."""
    dist = TanhNormal(torch.tensor([loc], dtype=torch.float64), torch.tensor([scale]).double())

    def p(a):
        a = torch.as_tensor(np.asarray(a, dtype=np.float64)).reshape(-1, 1)
        return dist.log_prob(a).exp().numpy()

    return p


# ----------------------------------------------------------------------------------------------
# Closed forms
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", DTYPES)
def test_gaussian_log_prob_matches_torch_normal(dtype):
    g = torch.Generator().manual_seed(0)
    x = torch.randn(4, 3, 5, generator=g, dtype=dtype)
    mean = torch.randn(3, 5, generator=g, dtype=dtype)
    std = torch.rand(4, 1, 5, generator=g, dtype=dtype) + 0.1
    got = gaussian_log_prob(x, mean, std)
    expected = Normal(mean, std).log_prob(x).sum(-1)
    assert got.shape == (4, 3) and got.dtype == dtype
    torch.testing.assert_close(got, expected)


@pytest.mark.parametrize("dtype", DTYPES)
def test_gaussian_entropy_matches_torch_normal(dtype):
    std = torch.tensor([[0.1, 1.0, 3.0], [0.5, 0.5, 2.0]], dtype=dtype)
    got = gaussian_entropy(std)
    expected = Normal(torch.zeros_like(std), std).entropy().sum(-1)
    assert got.shape == (2,)
    torch.testing.assert_close(got, expected)
    # one unit Gaussian: ½ log(2πe) ≈ 1.4189385
    assert gaussian_entropy(torch.ones(1)).item() == pytest.approx(1.4189385332046727)


def test_log1m_tanh_sq_matches_naive_where_naive_is_accurate():
    u = torch.linspace(-5, 5, 101, dtype=torch.float64)
    torch.testing.assert_close(log1m_tanh_sq(u), torch.log(1 - torch.tanh(u) ** 2))


def test_naive_form_fails_at_20_in_float32_but_stable_form_is_correct():
    u = torch.tensor([20.0, -20.0], dtype=torch.float32)
    naive = torch.log(1 - torch.tanh(u) ** 2)
    assert torch.isinf(naive).all() and (naive < 0).all()
    stable = log1m_tanh_sq(u)
    assert torch.isfinite(stable).all()
    # exact: log(4) − 2|u| − 2 log(1 + e^{−2|u|}) = 2 log 2 − 40 (the last term is ~1e-17)
    expected = 2 * math.log(2.0) - 40.0
    torch.testing.assert_close(stable, torch.full((2,), expected), rtol=1e-6, atol=1e-5)


# ----------------------------------------------------------------------------------------------
# TanhNormal densities
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", DTYPES)
def test_log_prob_matches_torch_transformed_distribution(dtype):
    torch.manual_seed(1)
    loc = torch.randn(6, 3, dtype=dtype)
    scale = torch.rand(6, 3, dtype=dtype) + 0.2
    dist = TanhNormal(loc, scale)
    action, log_prob = dist.rsample_with_log_prob((7,))
    assert action.shape == (7, 6, 3) and log_prob.shape == (7, 6)
    assert action.dtype == dtype and log_prob.dtype == dtype
    ref = reference_tanh_normal(loc.double(), scale.double())
    tol = {} if dtype == torch.float64 else {"rtol": 1e-4, "atol": 1e-4}
    # torch inverts tanh with atanh, accurate in float64 away from ±1
    torch.testing.assert_close(log_prob.double(), ref.log_prob(action.double()), **tol)
    # and our log_prob(action) (atanh path) agrees with the rsample (pre-tanh) path
    torch.testing.assert_close(dist.log_prob(action), log_prob, **tol)


@pytest.mark.parametrize(
    ("loc", "scale", "gl_tol"),
    [(0.0, 1.0, 1e-6), (0.7, 0.3, 1e-6), (-1.5, 0.8, 1e-6), (2.0, 1.2, 1e-3)],
)
def test_density_integrates_to_one_1d(loc, scale, gl_tol):
    p = density_1d(loc, scale)
    total, _ = integrate.quad(lambda a: p(a)[0], -1.0, 1.0, limit=200, epsabs=1e-11)
    assert total == pytest.approx(1.0, abs=1e-7)
    # and with Gauss-Legendre quadrature, all nodes in one vectorised call (less accurate when
    # much mass sits in the sharp peak next to ±1, as for loc=2, scale=1.2)
    assert np.sum(GL_WEIGHTS * p(GL_NODES)) == pytest.approx(1.0, abs=gl_tol)


def test_density_integrates_to_one_2d():
    loc = torch.tensor([0.4, -0.8], dtype=torch.float64)
    scale = torch.tensor([0.6, 0.9], dtype=torch.float64)
    dist = TanhNormal(loc, scale)
    a1, a2 = np.meshgrid(GL_NODES, GL_NODES, indexing="ij")
    grid = torch.as_tensor(np.stack([a1, a2], axis=-1))  # (400, 400, 2)
    density = dist.log_prob(grid).exp().numpy()  # (400, 400)
    total = np.einsum("i,j,ij->", GL_WEIGHTS, GL_WEIGHTS, density)
    assert total == pytest.approx(1.0, abs=1e-6)


def test_samples_match_density_histogram():
    torch.manual_seed(2)
    loc, scale = 0.5, 0.7
    n = 200_000
    dist = TanhNormal(torch.tensor([loc], dtype=torch.float64), torch.tensor([scale]).double())
    samples = dist.sample((n,)).squeeze(-1).numpy()
    assert samples.shape == (n,) and np.all(np.abs(samples) < 1)
    edges = np.linspace(-1.0, 1.0, 41)
    frequency = np.histogram(samples, bins=edges)[0] / n
    p = density_1d(loc, scale)
    # probability of each bin: 20-point Gauss-Legendre inside the bin
    nodes, weights = np.polynomial.legendre.leggauss(20)
    half = 0.5 * (edges[1:] - edges[:-1])
    mid = 0.5 * (edges[1:] + edges[:-1])
    points = mid[:, None] + half[:, None] * nodes  # (40 bins, 20 nodes)
    bin_prob = half * (p(points.ravel()).reshape(points.shape) @ weights)  # (40,)
    assert bin_prob.sum() == pytest.approx(1.0, abs=1e-6)
    standard_error = np.sqrt(bin_prob * (1 - bin_prob) / n)
    assert np.all(np.abs(frequency - bin_prob) < 5 * standard_error + 1e-5)


@pytest.mark.parametrize(("loc", "scale"), [(0.0, 1.0), (1.0, 0.4), (-0.5, 2.0)])
def test_entropy_estimate_matches_numerical_integration(loc, scale):
    p = density_1d(loc, scale)

    def integrand(a):
        value = p(a)[0]
        return -value * np.log(value) if value > 0 else 0.0

    entropy, _ = integrate.quad(integrand, -1.0, 1.0, limit=400)
    torch.manual_seed(3)
    n = 100_000
    dist = TanhNormal(torch.tensor([loc]).double(), torch.tensor([scale]).double())
    estimate = dist.entropy_estimate(n).item()
    _, log_prob = dist.rsample_with_log_prob((n,))
    standard_error = log_prob.std().item() / math.sqrt(n)
    assert abs(estimate - entropy) < 5 * standard_error
    # squashing never increases entropy
    assert entropy < gaussian_entropy(torch.tensor([scale]).double()).item()


def test_entropy_estimate_shape_and_factorisation():
    torch.manual_seed(4)
    loc = torch.tensor([[0.0, 1.0], [0.5, -0.5], [2.0, 0.0]], dtype=torch.float64)
    scale = torch.tensor([[1.0, 0.4], [0.3, 0.3], [0.5, 1.5]], dtype=torch.float64)
    estimate = TanhNormal(loc, scale).entropy_estimate(50_000)
    assert estimate.shape == (3,)
    # the action dimensions are independent, so H is the sum of the 1-D entropies
    for b in range(3):
        expected = 0.0
        for j in range(2):
            p = density_1d(loc[b, j].item(), scale[b, j].item())
            values = p(GL_NODES)
            expected += -np.sum(GL_WEIGHTS * values * np.log(values))
        assert estimate[b].item() == pytest.approx(expected, abs=0.03)


# ----------------------------------------------------------------------------------------------
# Numerical stability
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_rsample_log_prob_finite_for_pre_tanh_values_up_to_50_float32(sign):
    torch.manual_seed(5)
    loc = torch.full((16, 3), 50.0 * sign, requires_grad=True)
    log_scale = torch.full((16, 3), math.log(0.5), requires_grad=True)
    dist = TanhNormal(loc, log_scale.exp())
    u, action = dist.rsample_with_pre_tanh()
    assert torch.all(action.abs() == 1.0)  # float32 tanh has saturated completely
    torch.manual_seed(5)
    action, log_prob = dist.rsample_with_log_prob()
    assert torch.isfinite(log_prob).all()
    torch.testing.assert_close(
        log_prob.double(), reference_log_prob_from_u(u, loc, log_scale.exp()), rtol=1e-5, atol=1e-3
    )
    log_prob.sum().backward()
    assert torch.isfinite(loc.grad).all() and torch.isfinite(log_scale.grad).all()
    # d log π / d loc = 2 tanh(u) ≈ ±2 per dimension (the Gaussian part cancels under rsample)
    torch.testing.assert_close(loc.grad, torch.full_like(loc, 2.0 * sign))


@pytest.mark.parametrize("dtype", DTYPES)
def test_log_prob_of_boundary_actions_is_finite_with_finite_gradients(dtype):
    loc = torch.tensor([[0.3, 8.0, -8.0]], dtype=dtype, requires_grad=True)
    scale = torch.tensor([[0.5, 1.0, 1.0]], dtype=dtype, requires_grad=True)
    action = torch.tensor([[1.0, 1.0, -1.0]], dtype=dtype)
    log_prob = TanhNormal(loc, scale).log_prob(action)
    assert torch.isfinite(log_prob).all()
    log_prob.sum().backward()
    assert torch.isfinite(loc.grad).all() and torch.isfinite(scale.grad).all()
    # the clamp is documented: ±1 is evaluated at ±(1 − eps)
    eps = 1e-6 if dtype == torch.float32 else 1e-12
    # (compare at the clamp value as rounded to dtype: near ±1, d log π / da ~ 1/(1 − |a|))
    clamped = torch.tensor([[1 - eps, 1 - eps, -1 + eps]], dtype=dtype).double()
    ref = reference_tanh_normal(loc.detach().double(), scale.detach().double())
    torch.testing.assert_close(log_prob.double(), ref.log_prob(clamped), rtol=1e-4, atol=1e-3)


def test_sample_and_mode():
    loc = torch.tensor([[0.2, -3.0]], requires_grad=True)
    dist = TanhNormal(loc, torch.tensor([[0.1, 0.1]]))
    assert not dist.sample().requires_grad
    assert dist.sample((5,)).shape == (5, 1, 2)
    torch.testing.assert_close(dist.mode, torch.tanh(loc))
    assert dist.batch_shape == (1,) and dist.act_dim == 2
    assert dist.rsample_with_log_prob()[0].requires_grad


def test_scalar_scale_broadcasts_to_loc():
    loc = torch.zeros(4, 2, dtype=torch.float64)
    dist = TanhNormal(loc, 0.5)
    assert dist.scale.shape == (4, 2) and dist.scale.dtype == torch.float64


# ----------------------------------------------------------------------------------------------
# Property tests over shapes, action dimensions, scales and dtypes
# ----------------------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(
    batch_shape=st.lists(st.integers(1, 3), min_size=0, max_size=3),
    act_dim=st.integers(1, 6),
    n_samples=st.integers(1, 3),
    scale=st.floats(0.05, 3.0),
    loc_scale=st.floats(0.0, 3.0),
    double=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_property_shapes_and_log_prob(
    batch_shape, act_dim, n_samples, scale, loc_scale, double, seed
):
    dtype = torch.float64 if double else torch.float32
    g = torch.Generator().manual_seed(seed)
    shape = (*batch_shape, act_dim)
    loc = loc_scale * torch.randn(shape, generator=g, dtype=dtype)
    scales = scale * (0.5 + torch.rand(shape, generator=g, dtype=dtype))
    dist = TanhNormal(loc, scales)
    torch.manual_seed(seed)
    u, action = dist.rsample_with_pre_tanh((n_samples,))
    torch.manual_seed(seed)
    action2, log_prob = dist.rsample_with_log_prob((n_samples,))
    assert action.shape == (n_samples, *shape) and log_prob.shape == (n_samples, *batch_shape)
    assert action.dtype == dtype and log_prob.dtype == dtype
    assert torch.equal(action, action2)
    assert torch.all(action.abs() <= 1)
    assert torch.isfinite(log_prob).all()
    ref = reference_log_prob_from_u(u, loc, scales)
    tol = {"rtol": 1e-9, "atol": 1e-9} if double else {"rtol": 1e-4, "atol": 1e-3}
    torch.testing.assert_close(log_prob.double(), ref, **tol)
    assert dist.entropy_estimate(4).shape == tuple(batch_shape)
    assert gaussian_log_prob(u, loc, scales).shape == (n_samples, *batch_shape)
    assert gaussian_entropy(scales).shape == tuple(batch_shape)


@settings(max_examples=30, deadline=None)
@given(
    act_dim=st.integers(1, 6),
    scale=st.floats(0.1, 1.5),
    seed=st.integers(0, 2**16),
)
def test_property_log_prob_of_given_actions_matches_torch(act_dim, scale, seed):
    g = torch.Generator().manual_seed(seed)
    loc = torch.randn(3, act_dim, generator=g, dtype=torch.float64)
    scales = torch.full((3, act_dim), scale, dtype=torch.float64)
    action = 1.8 * torch.rand(5, 3, act_dim, generator=g, dtype=torch.float64) - 0.9
    got = TanhNormal(loc, scales).log_prob(action)
    expected = reference_tanh_normal(loc, scales).log_prob(action)
    torch.testing.assert_close(got, expected)


# ----------------------------------------------------------------------------------------------
# ActionBounds
# ----------------------------------------------------------------------------------------------
def test_action_bounds_maps_and_inverts():
    bounds = ActionBounds(np.array([-2.0, 0.0, -0.4]), np.array([2.0, 1.0, 0.4]))
    a = np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0], [0.0, 0.0, 0.5]], dtype=np.float32)
    x = bounds.to_env(a)
    assert isinstance(x, np.ndarray) and x.dtype == np.float32
    np.testing.assert_allclose(x, [[-2, 0, -0.4], [2, 1, 0.4], [0, 0.5, 0.2]], rtol=1e-6)
    np.testing.assert_allclose(bounds.from_env(x), a, atol=1e-6)
    a_t = torch.tensor(a, dtype=torch.float64)
    x_t = bounds.to_env(a_t)
    assert isinstance(x_t, torch.Tensor) and x_t.dtype == torch.float64
    torch.testing.assert_close(bounds.from_env(x_t), a_t)
    # tensors are accepted as bounds too
    bounds_t = ActionBounds(torch.tensor([-2.0, 0.0, -0.4]), torch.tensor([2.0, 1.0, 0.4]))
    np.testing.assert_allclose(bounds_t.to_env(a), x, rtol=1e-6)


def test_humanoid_standup_log_jacobian():
    bounds = ActionBounds(np.full(17, -0.4), np.full(17, 0.4))
    assert bounds.log_abs_det_jacobian == pytest.approx(17 * math.log(0.4))
    assert bounds.log_abs_det_jacobian == pytest.approx(-15.58, abs=0.005)
    assert isinstance(bounds.log_abs_det_jacobian, float)
    assert bounds.env_entropy(1.0) == pytest.approx(1.0 + 17 * math.log(0.4))


def test_action_bounds_shift_log_density_by_exactly_the_log_jacobian():
    low = np.array([-3.0, 0.5])
    high = np.array([1.0, 0.7])
    bounds = ActionBounds(low, high)
    torch.manual_seed(6)
    loc = torch.tensor([0.3, -0.2], dtype=torch.float64)
    scale = torch.tensor([0.8, 0.5], dtype=torch.float64)
    action, log_prob = TanhNormal(loc, scale).rsample_with_log_prob((10,))
    env_log_prob = bounds.env_log_prob(log_prob)
    expected_shift = math.log(2.0) + math.log(0.1)  # log((1 − (−3))/2) + log((0.7 − 0.5)/2)
    torch.testing.assert_close(log_prob - env_log_prob, torch.full_like(log_prob, expected_shift))
    # ... and agrees with torch's tanh + affine transformed distribution in env units
    center = torch.as_tensor(bounds.center)
    half_range = torch.as_tensor(bounds.half_range)
    env_dist = Independent(
        TransformedDistribution(
            Normal(loc, scale), [TanhTransform(), AffineTransform(center, half_range)]
        ),
        1,
    )
    x = bounds.to_env(action)
    torch.testing.assert_close(env_log_prob, env_dist.log_prob(x))


def test_env_density_integrates_to_one():
    bounds = ActionBounds([-0.4], [0.4])
    p = density_1d(0.2, 0.6)
    x = 0.4 * GL_NODES  # Gauss-Legendre nodes on (−0.4, 0.4); weights scale by 0.4
    log_p_a = np.log(p(bounds.from_env(x)))
    p_env = np.exp(bounds.env_log_prob(log_p_a))
    assert np.sum(0.4 * GL_WEIGHTS * p_env) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize(
    ("low", "high"),
    [
        ([-np.inf, -1.0], [1.0, 1.0]),
        ([-1.0, -1.0], [1.0, np.inf]),
        ([-1.0, np.nan], [1.0, 1.0]),
        ([-1.0, 1.0], [1.0, 1.0]),  # low == high
        ([1.0], [-1.0]),  # low > high
        ([-1.0, -1.0], [1.0]),  # shape mismatch
        ([[-1.0]], [[1.0]]),  # not 1-D
    ],
)
def test_action_bounds_refuses_bad_bounds(low, high):
    with pytest.raises(ValueError):
        ActionBounds(low, high)


# ----------------------------------------------------------------------------------------------
# Bad inputs
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("loc", "scale"),
    [
        (torch.zeros(3), torch.tensor([1.0, 0.0, 1.0])),  # zero scale
        (torch.zeros(3), torch.tensor([1.0, -1.0, 1.0])),  # negative scale
        (torch.zeros(3), torch.tensor([1.0, float("nan"), 1.0])),  # nan scale
        (torch.tensor([0.0, float("inf")]), torch.ones(2)),  # infinite loc
        (torch.zeros(3), torch.ones(2)),  # shapes do not broadcast
        (torch.tensor(0.0), torch.tensor(1.0)),  # no action dimension
        (torch.zeros(2, dtype=torch.float64), torch.ones(2)),  # dtype mismatch
        (torch.zeros(2, dtype=torch.int64), torch.ones(2)),  # integer loc
    ],
)
def test_tanh_normal_rejects_bad_parameters(loc, scale):
    with pytest.raises(ValueError):
        TanhNormal(loc, scale)


def test_tanh_normal_rejects_bad_method_arguments():
    dist = TanhNormal(torch.zeros(4, 3), torch.ones(4, 3))
    with pytest.raises(ValueError):
        dist.log_prob(torch.zeros(4, 2))  # wrong action dimension
    with pytest.raises(ValueError):
        dist.log_prob(torch.zeros(4, 3), eps=0.0)
    with pytest.raises(ValueError):
        dist.entropy_estimate(0)


@pytest.mark.parametrize(("loc", "scale"), [(0.5, 0.3), (1.0, 0.5), (-1.0, 0.5)])
def test_the_squashed_density_peaks_beyond_the_mode_action(loc, scale):
    """TanhNormal.mode's docstring: tanh(loc) is not the squashed density's maximiser; the
    Jacobian 1/(1 − a²) pushes that one away from 0, towards the nearer bound."""
    dist = TanhNormal(torch.tensor([loc], dtype=torch.float64), torch.tensor([scale]).double())
    actions = torch.linspace(-0.9999, 0.9999, 200_001, dtype=torch.float64).unsqueeze(-1)
    peak = actions[dist.log_prob(actions).argmax()].item()
    mode = dist.mode.item()
    assert abs(peak) > abs(mode) + 0.05 and math.copysign(1, peak) == math.copysign(1, loc)


def test_a_wide_squashed_density_around_zero_dips_at_zero():
    """TanhNormal.mode's docstring: for loc = 0 and σ² > ½ the peaks sit near ±1, a dip at 0."""
    dist = TanhNormal(torch.zeros(1, dtype=torch.float64), torch.full((1,), 0.9).double())
    actions = torch.tensor([[-0.9], [0.0], [0.9]], dtype=torch.float64)
    left, middle, right = dist.log_prob(actions).tolist()
    assert middle < left and middle < right
