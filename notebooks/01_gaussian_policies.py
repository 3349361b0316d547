# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 01 · Gaussian policies, reparameterisation and entropy
#
# SAC acts with a **stochastic** policy: in every state it samples an action from a
# distribution $\pi_\theta(a\mid s)$ that a network outputs. For continuous actions that
# distribution is a Gaussian squashed by $\tanh$ into the box $(-1, 1)^d$. This notebook takes
# that object apart, one state at a time (the network is replaced by free parameters
# $\mu, \log\sigma$; everything holds per state):
#
# 1. **A Gaussian policy**: sampling, the log-likelihood, and its gradient (the *score*),
#    in closed form next to autograd.
# 2. **Two gradient estimators** for $\nabla_\theta\,\mathbb E_{a\sim\pi_\theta}[f(a)]$: the
#    score function (REINFORCE) and the reparameterised one. We measure their bias and variance.
#    The second is why SAC can train its actor *through the critic*.
# 3. **Entropy**: the Gaussian closed form, what $\tanh$ does to densities and entropy, and
#    how to compute the $\tanh$ correction without producing $-\infty$.
# 4. **Action bounds**: the one place minisac maps $[-1,1]$ to an environment's units, and
#    what it does to log-densities (HumanoidStandup, bounds $\pm 0.4$).
# 5. **Why entropy and softmax policies**: the Boltzmann policy $\propto\exp(Q/\alpha)$ on a
#    one-dimensional $Q$ with two peaks, and the best squashed Gaussian found by SAC's actor
#    objective, which is a KL divergence that seeks modes.
# 6. A short **quiz**.
#
# The exercises for this notebook are in `exercises/01_gaussian_policies_exercises.ipynb`:
# there you write these pieces yourself. Here we use the reference implementation,
# `minisac.distributions`.

# %%
import math

import matplotlib.pyplot as plt
import numpy as np
import torch

from minisac.distributions import (
    ActionBounds,
    TanhNormal,
    gaussian_entropy,
    gaussian_log_prob,
    log1m_tanh_sq,
)
from minisac.portable import rounded, stable
from minisac.quiz import Question, Quiz, bank_quiz
from minisac.widgets import slider

torch.set_num_threads(1)
torch.manual_seed(0)
plt.rcParams.update(
    {
        "figure.dpi": 80,
        "axes.grid": True,
        "grid.alpha": 0.3,
        "axes.spines.top": False,
        "axes.spines.right": False,
        "legend.frameon": False,
    }
)

# %% [markdown]
# ## 1. A Gaussian policy
#
# A diagonal Gaussian policy in a state $s$ has a mean vector $\mu$ and a standard-deviation
# vector $\sigma$ (both outputs of the actor network, $\sigma = e^{\log\sigma}$ so it stays
# positive). An action is sampled by drawing standard normal noise and moving it:
#
# $$a = \mu + \sigma \odot \xi, \qquad \xi \sim \mathcal N(0, I).$$
#
# The coordinates are independent, so the log-likelihood is a sum over the $d$ action
# dimensions of one-dimensional terms:
#
# $$\log \pi(a) = \sum_{j=1}^{d}\Big[-\frac{(a_j-\mu_j)^2}{2\sigma_j^2} - \log\sigma_j
# - \tfrac12\log 2\pi\Big].$$
#
# In minisac the last dimension of a tensor is always the action dimension and log-densities
# are summed over it (`minisac.distributions.gaussian_log_prob`). A check against
# `torch.distributions`:

# %% tolerance={"exact": "15 torch normals (no vectorised path) and elementwise float32: identical under every profile (tools/portability.py --values)"}
mu = torch.tensor([0.5, -1.0, 0.0])  # (d,) with d = 3
sigma = torch.tensor([0.3, 1.0, 2.0])  # (d,)
xi = torch.randn(5, 3)  # (N, d) standard normal noise
actions = mu + sigma * xi  # (N, d) five sampled actions

ours = gaussian_log_prob(actions, mu, sigma)  # (N,)
torch_reference = torch.distributions.Normal(mu, sigma).log_prob(actions).sum(-1)  # (N,)
assert torch.allclose(ours, torch_reference, atol=1e-6)
print("actions:\n", actions.numpy().round(3))
print("log π(a), minisac:            ", ours.numpy().round(4))
print("log π(a), torch.distributions:", torch_reference.numpy().round(4))

# %% [markdown]
# ### The score
#
# Policy-gradient methods need the gradient of the log-likelihood with respect to the
# parameters, the **score** $\nabla_\theta \log\pi(a)$. For the Gaussian it has a closed
# form. Write $z_j = (a_j-\mu_j)/\sigma_j$ for the standardised action:
#
# $$\frac{\partial \log\pi}{\partial\mu_j} = \frac{a_j-\mu_j}{\sigma_j^2} = \frac{z_j}{\sigma_j},
# \qquad
# \frac{\partial \log\pi}{\partial\sigma_j} = \frac{(a_j-\mu_j)^2}{\sigma_j^3} - \frac{1}{\sigma_j}
# = \frac{z_j^2-1}{\sigma_j},
# \qquad
# \frac{\partial \log\pi}{\partial\log\sigma_j} = z_j^2 - 1.$$
#
# Read them as instructions: if a sampled action lies to the right of the mean ($z_j>0$),
# moving $\mu_j$ right makes it more likely; if it lies more than one standard deviation out
# ($z_j^2>1$), widening the policy makes it more likely. The rest of the chain rule, from
# $\mu$ and $\sigma$ to the network weights, is autograd's job. Below, the closed form is next
# to autograd for each of the five actions above. Each row of `mu_rows` is its own leaf, so
# autograd gives one gradient per action.

# %% tolerance={"exact": "autograd of elementwise float32 on the same 15 normals: identical under every profile (tools/portability.py --values)"}
n_actions = actions.shape[0]
mu_rows = mu.expand(n_actions, -1).clone().requires_grad_(True)  # (N, d)
sigma_rows = sigma.expand(n_actions, -1).clone().requires_grad_(True)  # (N, d)
gaussian_log_prob(actions, mu_rows, sigma_rows).sum().backward()

z = (actions - mu) / sigma  # (N, d)
score_mu = z / sigma  # ∂ log π / ∂μ
score_sigma = (z**2 - 1) / sigma  # ∂ log π / ∂σ
assert torch.allclose(mu_rows.grad, score_mu, atol=1e-5)
assert torch.allclose(sigma_rows.grad, score_sigma, atol=1e-5)

print("∂ log π / ∂μ   closed form:\n", score_mu.numpy().round(3))
print("∂ log π / ∂μ   autograd:\n", mu_rows.grad.numpy().round(3))
print("∂ log π / ∂σ   closed form:\n", score_sigma.numpy().round(3))
print("∂ log π / ∂σ   autograd:\n", sigma_rows.grad.numpy().round(3))

# %% [markdown]
# One property of the score is used again and again in policy-gradient theory: its
# **expectation is zero**, $\mathbb E_{a\sim\pi}[\nabla_\theta\log\pi(a)] =
# \int \nabla_\theta \pi(a)\,da = \nabla_\theta \int \pi(a)\, da = \nabla_\theta 1 = 0$.
# This is why subtracting a constant *baseline* from the return does not bias REINFORCE.
# A Monte-Carlo check with 200 000 samples (the standard errors are below 0.01):

# %% tolerance={"abs": 1e-05}
many = mu + sigma * torch.randn(200_000, 3)
z_many = (many - mu) / sigma
# torch draws 200 000 normals with vectorised kernels that differ per CPU: the samples drift by
# up to 2.1e-6 (tools/portability.py --values, no-avx profile), so the means are printed at 2
# decimals and checked against twice a spread of 1e-5.
print("mean of ∂ log π/∂μ over samples:     ", rounded((z_many / sigma).mean(0), 2, 1e-5) + 0.0)
print("mean of ∂ log π/∂log σ over samples: ", rounded((z_many**2 - 1).mean(0), 2, 1e-5) + 0.0)

# %% [markdown]
# In one dimension the whole picture fits in a figure: on the left the density with a
# histogram of samples, on the right the two scores as functions of the action. The score
# with respect to $\mu$ is a straight line through the mean. The score with respect to
# $\log\sigma$ is a parabola: negative inside one standard deviation (those actions
# would become more likely if the policy narrowed), positive outside.

# %%
mu_1d, sigma_1d = 0.3, 0.5
a_axis = torch.linspace(-1.5, 2.1, 400)
samples_1d = mu_1d + sigma_1d * torch.randn(20_000)
density_1d = gaussian_log_prob(
    a_axis[:, None], torch.tensor([mu_1d]), torch.tensor([sigma_1d])
).exp()
z_axis = (a_axis - mu_1d) / sigma_1d

fig, (ax_density, ax_score) = plt.subplots(1, 2, figsize=(11, 3.6))
ax_density.hist(samples_1d.numpy(), bins=80, density=True, color="0.8", label="20 000 samples")
ax_density.plot(a_axis, density_1d, color="C0", lw=2, label=r"$\mathcal{N}(a;\,0.3,\,0.5^2)$")
ax_density.set(xlabel="action $a$", ylabel="density", title="A 1-D Gaussian policy")
ax_density.legend()
ax_score.plot(a_axis, z_axis / sigma_1d, color="C1", lw=2, label=r"$\partial \log\pi/\partial\mu$")
ax_score.plot(
    a_axis, z_axis**2 - 1, color="C2", lw=2, label=r"$\partial \log\pi/\partial\log\sigma$"
)
ax_score.axhline(0, color="k", lw=0.8)
for k in (-1, 1):
    ax_score.axvline(mu_1d + k * sigma_1d, color="0.5", ls=":", lw=1)
ax_score.set(
    xlabel="action $a$", ylabel="score", ylim=(-3, 8), title=r"Scores (dotted: $\mu \pm \sigma$)"
)
ax_score.legend()
plt.tight_layout()
plt.show()

# %% [markdown]
# ## 2. Two ways to differentiate an expectation
#
# The actor wants to change $\theta = (\mu, \sigma)$ so that the expected value of some
# function of the action goes up, $J(\theta) = \mathbb E_{a\sim\pi_\theta}[f(a)]$. The
# expectation is over a distribution that itself depends on $\theta$, so there are two ways
# to get an unbiased Monte-Carlo gradient from $N$ samples.
#
# **Score function** (likelihood ratio, REINFORCE). Move the gradient onto the density:
# $\nabla_\theta\int f(a)\,\pi_\theta(a)\,da = \int f(a)\,\pi_\theta(a)\,\nabla_\theta\log
# \pi_\theta(a)\,da$, so
#
# $$\hat g_{\text{SF}} = \frac1N\sum_{i=1}^N f(a_i)\,\nabla_\theta\log\pi_\theta(a_i),
# \qquad a_i\sim\pi_\theta.$$
#
# It only needs *values* of $f$ (a reward, a return), which is why on-policy methods use it.
# A constant baseline $b$ can be subtracted, $f(a_i)-b$, without bias, because the score has mean zero.
#
# **Reparameterisation** (pathwise). Write the sample as a differentiable function of
# $\theta$ and noise that does not depend on $\theta$, $a = \mu + \sigma\odot\xi$, and
# differentiate inside the expectation:
#
# $$\hat g_{\text{RP}} = \frac1N\sum_{i=1}^N \nabla_a f(a_i)\,\frac{\partial a_i}{\partial\theta},
# \qquad a_i = \mu+\sigma\odot\xi_i .$$
#
# It needs the *gradient* $\nabla_a f$. SAC has one: $f$ is (roughly) the critic $Q(s,a)$,
# a neural network that autograd can differentiate with respect to its action input.
#
# **A test with a known answer.** Take $f(a) = \lVert a - c\rVert^2$. Then
# $J = \lVert\mu-c\rVert^2 + \sum_j\sigma_j^2$ and the true gradient is
# $\nabla_\mu J = 2(\mu - c)$. We estimate $\nabla_\mu J$ with $\mu = \mathbf 1$, $c = 0$,
# $\sigma = 0.5$, repeat each estimator 2000 times, and measure its bias (the distance from
# the average estimate to the truth) and its variance. Both are averaged over the $d$
# coordinates. Besides the plain estimators we try two baselines: the exact $J(\theta)$,
# a constant and so unbiased (an oracle: in RL you would have to learn it), and the mean of
# $f$ over the same $N$ samples, the cheap choice, which is *biased* because each sample
# then appears inside its own baseline.

# %% tolerance={"exact": "identical to the last bit under every profile (tools/portability.py --values)"}
SIGMA, REPEATS = 0.5, 2000
ESTIMATORS = [
    "score function",
    "score function, baseline b = J (oracle)",
    "score function, baseline = batch mean",
    "reparameterised",
]


def gradient_estimates(n_samples: int, dim: int) -> dict[str, torch.Tensor]:
    """REPEATS independent estimates of ∇_μ E[‖a − c‖²] per estimator, each (REPEATS, dim)."""
    mu, c, sigma = torch.ones(dim), torch.zeros(dim), torch.full((dim,), SIGMA)
    xi = torch.randn(REPEATS, n_samples, dim)
    a = mu + sigma * xi  # (R, N, d) samples
    f = ((a - c) ** 2).sum(-1, keepdim=True)  # (R, N, 1) objective values
    score_mu = (a - mu) / sigma**2  # (R, N, d) ∇_μ log π(a)
    J = ((mu - c) ** 2).sum() + (sigma**2).sum()  # the exact E[f]
    batch_mean = f.mean(1, keepdim=True)  # (R, 1, 1)
    return {
        ESTIMATORS[0]: (f * score_mu).mean(1),
        ESTIMATORS[1]: ((f - J) * score_mu).mean(1),
        ESTIMATORS[2]: ((f - batch_mean) * score_mu).mean(1),
        ESTIMATORS[3]: (2 * (a - c)).mean(1),  # ∇_a f · ∂a/∂μ, with ∂a/∂μ = 1
    }


def bias_and_variance(n_samples: int, dim: int) -> dict[str, tuple[float, float]]:
    """Per estimator: (RMS bias over coordinates, mean variance per coordinate)."""
    true_gradient = 2 * torch.ones(dim)
    result = {}
    for name, g in gradient_estimates(n_samples, dim).items():
        bias = (g.mean(0) - true_gradient).pow(2).mean().sqrt().item()
        result[name] = (bias, g.var(0).mean().item())
    return result


SAMPLE_SIZES = [1, 2, 4, 8, 16, 32, 64, 128, 256]
DIMENSIONS = [1, 2, 4, 8, 16, 32, 64]
by_samples = {n: bias_and_variance(n, dim=4) for n in SAMPLE_SIZES}
by_dimension = {d: bias_and_variance(16, dim=d) for d in DIMENSIONS}

print(f"{'N=16 samples':40s} {'variance, d=1':>14s} {'variance, d=64':>15s}")
for name in ESTIMATORS:
    print(f"{name:40s} {by_dimension[1][name][1]:14.3f} {by_dimension[64][name][1]:15.3f}")
print(f"theory for the reparameterised estimator: 4σ²/N = {4 * SIGMA**2 / 16:.4f} at every d")

# How fast the score-function variance grows: f(a) has mean ‖μ‖² + dσ² = 1.25 d, and every
# coordinate's score (variance 1/σ²) is multiplied by it, so for large d the variance per
# coordinate approaches (1.25 d)² / (σ² N), which grows like d², not like d.
sf_variance = {d: by_dimension[d][ESTIMATORS[0]][1] for d in DIMENSIONS}
growth = sf_variance[64] / sf_variance[1]
print(f"score function, d = 1 to d = 64: variance x{growth:.0f} (x64 would be linear in d)")
# Both asserts hold for any seed: over torch seeds 1-300 the growth was 1207 on average with a
# standard deviation of 53 (1084 to 1393; the bound below is 5.6 standard deviations away), and
# the ratio to the d^2 law 1.024 with a standard deviation of 0.004 (results/seed_robustness.json).
assert 64 * 4 < growth < 64**2 and abs(growth - 1200) < 300  # "about 1 200"
assert abs(sf_variance[64] / ((1.25 * 64) ** 2 / (SIGMA**2 * 16)) - 1) < 0.1

# %%
styles = {
    ESTIMATORS[0]: dict(color="C3", marker="o"),
    ESTIMATORS[1]: dict(color="C1", marker="s"),
    ESTIMATORS[2]: dict(color="C4", marker="^"),
    ESTIMATORS[3]: dict(color="C0", marker="D"),
}
fig, axes = plt.subplots(2, 2, figsize=(11.5, 7.5), sharex="col")
for col, (sweep, xs, xlabel) in enumerate(
    [
        (by_samples, SAMPLE_SIZES, "number of samples $N$   ($d = 4$)"),
        (by_dimension, DIMENSIONS, "action dimension $d$   ($N = 16$)"),
    ]
):
    ax_var, ax_bias = axes[0, col], axes[1, col]
    for name in ESTIMATORS:
        bias = np.array([sweep[x][name][0] for x in xs])
        variance = np.array([sweep[x][name][1] for x in xs])
        variance[variance == 0] = np.nan  # the batch-mean baseline returns exactly 0 at N = 1
        ax_var.plot(xs, variance, label=name, ms=4, **styles[name])
        ax_bias.plot(xs, bias, ms=4, **styles[name])
        # Monte-Carlo floor: an unbiased estimator's measured bias is about sqrt(var / R).
        ax_bias.plot(xs, np.sqrt(variance / REPEATS), ls=":", lw=1, color=styles[name]["color"])
    n_axis = np.array(xs, dtype=float)
    theory = 4 * SIGMA**2 / (n_axis if col == 0 else 16.0) * np.ones_like(n_axis)
    ax_var.plot(xs, theory, "k--", lw=1, label=r"theory, reparameterised: $4\sigma^2/N$")
    batch_mean_bias = 2 / (n_axis if col == 0 else 16.0) * np.ones_like(n_axis)
    ax_bias.plot(xs, batch_mean_bias, "k--", lw=1, label="theory, batch-mean baseline: $2/N$")
    ax_bias.legend(loc="upper right" if col == 0 else "lower right")
    for ax in (ax_var, ax_bias):
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
    ax_var.set(ylabel="variance per coordinate", title=f"Variance vs {xlabel.split('   ')[0]}")
    ax_bias.set(
        xlabel=xlabel,
        ylabel="|bias| (RMS over coordinates)",
        title="Bias (dotted: Monte-Carlo noise floor of 2000 repeats)",
    )
axes[0, 0].legend(fontsize=8, loc="lower left")
plt.tight_layout()
plt.show()

# %% [markdown]
# **What the figure says.**
#
# * **Bias.** Three of the four estimators lie on their dotted noise floors: they are
#   unbiased at every $N$ and $d$, and what we see is only the finite number of repeats.
#   The batch-mean baseline is the exception: it shrinks the gradient by the factor
#   $(1-1/N)$, so its bias is $2/N$ (the dashed line; at $N=1$ it always returns 0).
# * **Variance.** All of them fall like $1/N$, but at very different levels. The
#   reparameterised estimator matches its theory $4\sigma^2/N$ and **does not depend on the
#   action dimension**: coordinate $j$ of $\hat g_{\text{RP}}$ only sees the noise of
#   coordinate $j$. The score-function estimator multiplies each coordinate's score by the
#   *whole* $f(a)$, which carries the noise of all $d$ coordinates and whose size grows with
#   $d$ (its mean is $1.25\,d$ here), so its variance grows faster than $d$: from $d = 1$ to
#   $d = 64$ by a factor of about 1 200 rather than 64, on its way to the $d^2$ growth of
#   $(1.25\,d)^2/(\sigma^2 N)$, which it is within 10 % of at $d = 64$. The oracle baseline
#   helps a lot, yet at $d = 64$ it is still hundreds of times noisier than the pathwise
#   gradient.
#
# This is the design choice behind SAC's actor update. SAC has a differentiable critic, so it
# can use the low-variance pathwise gradient: sample
# $a = \tanh(\mu_\theta(s)+\sigma_\theta(s)\,\xi)$, evaluate $\alpha\log\pi_\theta(a\mid s) -
# Q(s,a)$, and backpropagate through $Q$ *into the action* and from there into $\theta$. In
# code that means `rsample` (with gradient), never `sample`. DDPG and TD3 differentiate
# through their critic in the same way. REINFORCE and PPO use the score function.

# %% [markdown]
# ## 3. Entropy
#
# ### 3.1 The Gaussian in closed form
#
# The differential entropy $H(\pi) = -\mathbb E_{a\sim\pi}[\log\pi(a)]$ of a diagonal
# Gaussian does not depend on the mean:
#
# $$H\big(\mathcal N(\mu,\operatorname{diag}\sigma^2)\big) = \sum_{j=1}^d \tfrac12\log\big(2\pi e\,\sigma_j^2\big)
# = \sum_{j=1}^d\Big[\tfrac12\log(2\pi e) + \log\sigma_j\Big].$$
#
# It is negative once $\sigma_j < 1/\sqrt{2\pi e}\approx 0.242$. Differential entropy
# measures spread relative to the unit of the action, not a count of bits, so a negative
# value is fine. That is also why the *units* of the action matter (section 4). Below, the
# closed form is compared with `torch.distributions` and with a Monte-Carlo estimate
# $-\frac1N\sum_i\log\pi(a_i)$:

# %% tolerance={"abs": 2e-05}
print(f"{'σ':>6s} {'closed form':>12s} {'torch':>8s} {'Monte Carlo':>12s}")
for s in [0.1, 0.242, 1.0, 3.0]:
    std = torch.tensor([s])
    closed = gaussian_entropy(std).item()
    reference = torch.distributions.Normal(0.0, s).entropy().item()
    a = 0.7 + std * torch.randn(100_000, 1)
    monte_carlo = -gaussian_log_prob(a, torch.tensor([0.7]), std).mean().item()
    # the 100 000 samples drift by up to 5.7e-6 between CPUs (tools/portability.py --values)
    print(f"{s:6.3f} {closed:12.4f} {reference:8.4f} {stable(monte_carlo, 2e-5, '12.3f')}")

# %% [markdown]
# ### 3.2 What $\tanh$ does to density and entropy
#
# SAC acts with $a=\tanh(u)$, $u\sim\mathcal N(\mu,\sigma^2)$, so actions stay in $(-1,1)$.
# $\tanh$ is smooth and invertible, so the density of $a$ follows from the change of
# variables, one coordinate at a time, with $\frac{da}{du} = 1-\tanh^2 u$:
#
# $$\log\pi(a) = \log\mathcal N(u;\mu,\sigma) - \sum_{j=1}^{d}\log\big(1-\tanh^2 u_j\big),
# \qquad u = \operatorname{atanh}(a).$$
#
# Taking $-\mathbb E[\cdot]$ of both sides gives the entropy of the squashed action:
#
# $$H(a) = H(u) + \mathbb E_u\Big[\sum_j\log\big(1-\tanh^2 u_j\big)\Big] \;\le\; H(u),$$
#
# because $1-\tanh^2 u\le 1$: squashing can only remove entropy. There is no closed form
# for the expectation, so minisac estimates it by Monte Carlo
# (`TanhNormal.entropy_estimate`). The histograms below are samples of `TanhNormal`; the
# curves are its density `log_prob(a).exp()`. When $\sigma$ is large, most of the Gaussian's
# mass lands where $\tanh$ is flat, and the density piles up against $\pm1$.

# %%
a_grid = torch.linspace(-0.999, 0.999, 1999)[:, None]  # (G, 1) actions
cases = [(0.0, 0.4), (0.8, 0.8), (0.0, 2.5)]
fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
for ax, (loc, scale) in zip(axes, cases, strict=True):
    policy = TanhNormal(torch.tensor([loc]), torch.tensor([scale]))
    samples = policy.sample((50_000,))  # (n, 1)
    entropy = policy.entropy_estimate(50_000).item()
    gaussian_h = gaussian_entropy(torch.tensor([scale])).item()
    density = policy.log_prob(a_grid).exp()  # (G,)
    ax.hist(
        samples[:, 0].numpy(), bins=100, range=(-1, 1), density=True, color="0.8", label="samples"
    )
    ax.plot(a_grid[:, 0], density, color="C0", lw=2, label="density")
    ax.set(
        xlabel="action $a = \\tanh(u)$",
        ylim=(0, min(4.5, 1.15 * density.max().item())),
        title=f"μ={loc}, σ={scale}:  H(a)≈{entropy:.2f}, H(u)={gaussian_h:.2f}",
    )
axes[0].set_ylabel("density")
axes[0].legend()
plt.tight_layout()
plt.show()

# %% [markdown]
# How does the entropy of the squashed action depend on $\sigma$? For one dimension we can
# compute $H(a) = H(u) + \mathbb E[\log(1-\tanh^2u)]$ accurately by Gauss–Hermite
# quadrature and compare it with the Monte-Carlo estimate. The Gaussian's entropy grows
# without limit. The squashed one rises, peaks, and then **falls**: past a point, more spread
# only pushes mass against the walls. The largest entropy any density on $(-1,1)$ can have
# is $\log 2$ (the uniform), and the best $\tanh$-Gaussian comes close. So when SAC pushes
# up the entropy of its policy, it does not send $\sigma\to\infty$.

# %%
hermite_nodes, hermite_weights = np.polynomial.hermite_e.hermegauss(100)  # ∫ g(x) e^(−x²/2) dx


def tanh_normal_entropy_1d(loc: float, scale: float) -> float:
    """H(tanh(u)) for u ~ N(loc, scale²) by quadrature: H(u) + E[log(1 − tanh²u)]."""
    u = torch.as_tensor(loc + scale * hermite_nodes)
    log_jacobian = log1m_tanh_sq(u).numpy()
    expected_log_jacobian = (log_jacobian * hermite_weights).sum() / math.sqrt(2 * math.pi)
    return 0.5 * math.log(2 * math.pi * math.e * scale**2) + expected_log_jacobian


scales = np.geomspace(0.05, 20, 200)
fig, ax = plt.subplots(figsize=(7.5, 4))
ax.plot(
    scales,
    [gaussian_entropy(torch.tensor([s])).item() for s in scales],
    "k--",
    lw=1,
    label="Gaussian $u$ (closed form)",
)
for loc, color in [(0.0, "C0"), (1.5, "C1")]:
    curve = [tanh_normal_entropy_1d(loc, s) for s in scales]
    ax.plot(scales, curve, color=color, lw=2, label=f"tanh(u), μ = {loc} (quadrature)")
    check_scales = [0.1, 0.5, 1.0, 3.0, 10.0]
    monte_carlo = [
        TanhNormal(torch.tensor([loc]), torch.tensor([s])).entropy_estimate(20_000).item()
        for s in check_scales
    ]
    ax.plot(check_scales, monte_carlo, "o", color=color, ms=5, mfc="white")
ax.axhline(math.log(2), color="C2", lw=1, label="log 2 (uniform on (−1, 1))")
ax.set(
    xscale="log",
    ylim=(-3.5, 2.5),
    xlabel="σ of the pre-tanh Gaussian",
    ylabel="entropy (nats)",
    title="Entropy of a squashed Gaussian (circles: Monte Carlo, 20 000 samples)",
)
ax.legend(fontsize=9, loc="lower left")
plt.tight_layout()
plt.show()

curve_0 = np.array([tanh_normal_entropy_1d(0.0, s) for s in scales])
best = int(curve_0.argmax())
print(
    f"μ = 0: the entropy peaks at σ ≈ {scales[best]:.2f} with H ≈ {curve_0[best]:.3f} nats "
    f"(log 2 = {math.log(2):.3f})"
)

# %% [markdown]
# ### 3.3 Computing $\log(1-\tanh^2u)$ without $-\infty$
#
# In float32, $\tanh(u)$ rounds to exactly $1.0$ once $u\gtrsim 9$. From then on the literal
# formula computes $\log(1 - 1) = -\infty$. The true value is perfectly ordinary: about
# $2\log 2 - 2|u|$, for example $-38.6$ at $u=20$. A policy with a large mean produces such $u$
# all the time. The log-probability becomes $+\infty$, the actor loss $\alpha\log\pi - Q$
# follows, and the next gradient step writes NaN into the network.
#
# The cure is to never form $1-\tanh^2 u$. Since
# $1-\tanh^2u = \frac{4}{(e^{u}+e^{-u})^2} = \frac{4e^{-2u}}{(1+e^{-2u})^2}$,
#
# $$\log(1-\tanh^2u) = 2\big(\log 2 - u - \operatorname{softplus}(-2u)\big),
# \qquad \operatorname{softplus}(x) = \log(1+e^{x}),$$
#
# and `softplus` is evaluated without overflow for any $x$. This is
# `minisac.distributions.log1m_tanh_sq`. The value and the gradient, literal versus stable,
# in float32:

# %%
u = torch.tensor([0.0, 2.0, 5.0, 9.0, 10.0, 20.0, 50.0], requires_grad=True)
naive = torch.log(1 - torch.tanh(u) ** 2)
stable = log1m_tanh_sq(u)
(naive_grad,) = torch.autograd.grad(naive.sum(), u)
(stable_grad,) = torch.autograd.grad(stable.sum(), u)
exact = [math.log(4) - 2 * x - 2 * math.log1p(math.exp(-2 * x)) for x in u.tolist()]

header = ["u", "literal", "stable", "exact (float64)", "literal grad", "stable grad"]
print(f"{header[0]:>5s}" + "".join(f" {h:>15s}" for h in header[1:]))
for i in range(len(u)):
    row = [naive[i].item(), stable[i].item(), exact[i], naive_grad[i].item(), stable_grad[i].item()]
    print(f"{u[i].item():5.0f}" + "".join(f" {x + 0.0:15.3f}" for x in row))  # + 0.0: no "-0.000"

# %% [markdown]
# Look at the row $u = 9$ as well: the literal form is still finite there, but already
# wrong by 0.7 nats, because $1-\tanh^2 u$ has lost most of its digits.
#
# The same problem hits `log_prob(action)` when it has to invert the squashing,
# $u=\operatorname{atanh}(a)$: a float32 action that has rounded to $1.0$ has lost its $u$.
# That is why SAC computes $\log\pi$ from the pre-tanh sample it just drew
# (`rsample_with_log_prob`), and why `log_prob` clamps $a$ to $[-1+\epsilon, 1-\epsilon]$
# (it stays finite, but is only exact for the nearby action it clamped to):

# %%
policy = TanhNormal(torch.tensor([15.0]), torch.tensor([2.0]))
u_big = torch.tensor([20.0])
a_big = torch.tanh(u_big)
from_u = gaussian_log_prob(u_big, policy.loc, policy.scale) - log1m_tanh_sq(u_big).sum(-1)
literal = gaussian_log_prob(u_big, policy.loc, policy.scale) - torch.log(1 - a_big**2).sum(-1)
print(f"a = tanh(20) in float32: {a_big.item()}")
print(f"log π from u, stable correction:    {from_u.item():8.3f}")
print(f"log π from u, literal correction:   {literal.item():8.3f}")
via_atanh = policy.log_prob(a_big).item()
print(f"log π via atanh(clamp(a)):          {via_atanh:8.3f}   (finite, but for a ≈ 1 − 1e-6)")

# %% [markdown]
# ## 4. From $[-1, 1]$ to the environment's bounds
#
# Inside minisac every action lies in $[-1,1]^d$: the actor, the critics, the replay buffer
# and the temperature update all use these units. The environment may want other bounds.
# `minisac.distributions.ActionBounds` is the single place that converts, right before
# `env.step`:
#
# $$x = c + h\odot a, \qquad c = \tfrac{\text{high}+\text{low}}{2},\quad h = \tfrac{\text{high}-\text{low}}{2}.$$
#
# The map is affine with a constant diagonal Jacobian, so densities and entropies shift by
# constants:
#
# $$\log p_{\text{env}}(x) = \log\pi(a) - \sum_j\log h_j, \qquad H_{\text{env}} = H(\pi) + \sum_j \log h_j .$$
#
# HumanoidStandup has $d = 17$ actuators with bounds $\pm0.4$, so $h_j = 0.4$ and
# $\sum_j\log h_j = 17\log 0.4 \approx -15.58$ nats. The same policy has 15.58 nats less
# entropy when measured in the environment's units than in minisac units. We check the
# shift against a direct change of variables for $x_j = 0.4\tanh(u_j)$:

# %%
low, high = -0.4 * np.ones(17), 0.4 * np.ones(17)  # HumanoidStandup-v5's action box
bounds = ActionBounds(low, high)  # or ActionBounds.from_space(env.action_space)
print(bounds)
print(f"17 · log 0.4 = {17 * math.log(0.4):.4f}")

policy = TanhNormal(torch.zeros(17), torch.full((17,), 0.5))
u_sample, a_sample = policy.rsample_with_pre_tanh((4,))  # (4, 17) each
log_pi = gaussian_log_prob(u_sample, policy.loc, policy.scale) - log1m_tanh_sq(u_sample).sum(-1)
x_sample = bounds.to_env(a_sample)  # (4, 17) in [−0.4, 0.4]
log_p_env = bounds.env_log_prob(log_pi)  # (4,)
# Direct change of variables for x = 0.4 · tanh(u):  dx/du = 0.4 · (1 − tanh²u)
log_dx_du = math.log(0.4) + log1m_tanh_sq(u_sample)  # (4, 17)
direct = gaussian_log_prob(u_sample, policy.loc, policy.scale) - log_dx_du.sum(-1)
assert torch.allclose(log_p_env, direct, atol=1e-4)
assert torch.allclose(bounds.from_env(x_sample), a_sample, atol=1e-6)
print("largest |x|:           ", round(x_sample.abs().max().item(), 3))
print("log π(a), minisac units:", log_pi.numpy().round(2))
print("log p(x), env units:    ", log_p_env.numpy().round(2))

entropy = policy.entropy_estimate(20_000).item()
print(
    f"entropy: {entropy:.2f} nats in minisac units, {bounds.env_entropy(entropy):.2f} in env units"
)

# %% [markdown]
# Which one does the temperature see? SAC tunes $\alpha$ so that the policy's entropy stays
# near a target, by default $-d$ (minus one nat per action dimension).
# **minisac tunes against the entropy in $[-1,1]$ units**, so $-17$ means the same spread for
# every environment, whatever its bounds. Stable-Baselines3 does the same: its SAC computes
# $\log\pi$ of the squashed Gaussian in $[-1,1]$ and rescales actions only to step the
# environment (version 2.9: `SquashedDiagGaussianDistribution.log_prob` in
# `stable_baselines3/common/distributions.py`, and `_sample_action` in
# `stable_baselines3/common/off_policy_algorithm.py`, which stores the [−1, 1] action in the
# buffer and unscales it for `env.step`). CleanRL does not: its
# `cleanrl/sac_continuous_action.py` (commit `004f8a0`) subtracts
# `log(action_scale * (1 - y²) + 1e-6)` from the Gaussian log-density, which is the log-density
# of the action in the environment's units, and targets $-d$ with it. That is the case this cell
# warns about (`tests/test_nb01_claims.py` checks that this formula gives our environment-unit
# log-density). Had we measured entropy in HumanoidStandup's units, the
# target $-17$ would correspond to $-17 + 15.58 = -1.42$ nats in $[-1,1]$ units: a far wider
# policy, chosen by an accident of units. In one dimension the picture is just a rescaling
# of the axis; the density gets taller by $1/0.4$ because the same probability sits on a
# narrower interval:

# %%
one_dim = TanhNormal(torch.tensor([0.3]), torch.tensor([0.6]))
one_bounds = ActionBounds([-0.4], [0.4])
a_axis = torch.linspace(-0.999, 0.999, 999)[:, None]
density_a = one_dim.log_prob(a_axis).exp()
density_x = one_bounds.env_log_prob(one_dim.log_prob(a_axis)).exp()
fig, ax = plt.subplots(figsize=(7.5, 3.4))
ax.plot(a_axis[:, 0], density_a, lw=2, label="π(a), minisac units [−1, 1]")
ax.plot(one_bounds.to_env(a_axis)[:, 0], density_x, lw=2, label="p(x), env units [−0.4, 0.4]")
ax.set(xlabel="action", ylabel="density", title="The same policy in two units (areas are both 1)")
ax.legend()
plt.tight_layout()
plt.show()


# %% [markdown]
# ## 5. Why entropy, and why a softmax policy
#
# For a fixed soft $Q$, the best policy in the maximum-entropy sense is the **Boltzmann**
# (softmax) policy (notebook 02 derives it on finite MDPs and checks it exactly)
#
# $$p_\alpha(a) = \frac{\exp\big(Q(a)/\alpha\big)}{Z_\alpha}, \qquad Z_\alpha = \int\exp\big(Q(a)/\alpha\big)\,da .$$
#
# The temperature $\alpha$ sets the trade-off: as $\alpha\to0$ it collapses onto the best
# action, and as $\alpha$ grows it spreads over every action that is nearly as good. It
# hedges between several good options instead of betting on the one that happens to look
# best now. With continuous actions the actor cannot represent $p_\alpha$ exactly. SAC
# projects it onto its family of squashed Gaussians by minimising a KL divergence, and that
# KL *is* the actor loss up to a constant:
#
# $$\mathrm{KL}(\pi\,\Vert\,p_\alpha) = \mathbb E_{a\sim\pi}\big[\log\pi(a) - Q(a)/\alpha\big] + \log Z_\alpha
# = \frac1\alpha\,\mathbb E_{a\sim\pi}\big[\alpha\log\pi(a) - Q(a)\big] + \log Z_\alpha .$$
#
# $\log Z_\alpha$ does not depend on $\pi$, so minimising $\mathbb E_\pi[\alpha\log\pi - Q]$
# (what `minisac.losses.actor_loss` computes, with reparameterised samples) minimises the
# KL. We try this on a one-dimensional $Q$ with two peaks: a narrow tall one at $a = 0.6$
# (height 1, width 0.05) and a broad lower one at $a=-0.4$ (height 0.8, width 0.15). We
# compute $p_\alpha$ exactly on a fine grid and fit a `TanhNormal` (its `loc` and
# log-scale) with Adam from three starting points: inside each peak, and broad at 0. All temperatures and starts run as one batch, since every row is
# an independent problem. For contrast we also fit the other direction,
# $\mathrm{KL}(p_\alpha\Vert\pi) = -\mathbb E_{p_\alpha}[\log\pi] + \text{const}$, which we
# *can* minimise here because the grid gives us $p_\alpha$ (SAC never has it).


# %%
def q_function(a: torch.Tensor) -> torch.Tensor:
    """A soft Q with a narrow tall peak at 0.6 and a broad lower one at −0.4."""
    narrow = torch.exp(-0.5 * ((a - 0.6) / 0.05) ** 2)
    broad = 0.8 * torch.exp(-0.5 * ((a + 0.4) / 0.15) ** 2)
    return narrow + broad


N_GRID = 8000
edges = torch.linspace(-1, 1, N_GRID + 1, dtype=torch.float64)
grid = 0.5 * (edges[1:] + edges[:-1])  # (G,) cell midpoints in (−1, 1)
da = 2.0 / N_GRID
ALPHAS = [0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0]
STARTS = {
    "starts in the left peak": (math.atanh(-0.4), 0.05),
    "starts in the right peak": (math.atanh(0.6), 0.05),
    "starts broad at 0": (0.0, 1.0),
}


def boltzmann(alpha: float) -> tuple[torch.Tensor, float]:
    """The density exp(Q/α)/Z on the grid (G,), and log Z."""
    logits = q_function(grid) / alpha
    log_z = torch.logsumexp(logits, 0).item() + math.log(da)
    return (logits - log_z).exp(), log_z


fig, (ax_q, ax_p) = plt.subplots(1, 2, figsize=(12, 3.6))
ax_q.plot(grid, q_function(grid), color="k", lw=2)
ax_q.set(xlabel="action $a$", ylabel="$Q(a)$", title="A soft Q with two peaks")
colors = plt.cm.viridis(np.linspace(0, 0.9, len(ALPHAS)))
for alpha, color in zip(ALPHAS, colors, strict=True):
    ax_p.plot(grid, boltzmann(alpha)[0], color=color, lw=1.5, label=f"α = {alpha:g}")
ax_p.set(
    xlabel="action $a$",
    ylabel="density",
    yscale="log",
    ylim=(1e-3, 3e3),
    title=r"Boltzmann policies $e^{Q/\alpha}/Z$ (log scale)",
)
ax_p.legend(fontsize=8, ncol=4, loc="upper center")
plt.tight_layout()
plt.show()

# %% [markdown]
# For small $\alpha$ nearly all of $p_\alpha$ sits on the tall narrow peak; as $\alpha$ grows
# the broad peak catches up, because it has many more nearly-as-good actions; for large
# $\alpha$ the policy is almost uniform. Now the fits, 800 Adam steps with 256 reparameterised
# samples each:

# %%
# Reverse KL (SAC's actor objective): rows = (alpha, start), one independent fit per row.
n_alpha, n_start = len(ALPHAS), len(STARTS)
alpha_rows = torch.tensor(ALPHAS).repeat_interleave(n_start)  # (K,)
start_loc = torch.tensor([s[0] for s in STARTS.values()]).repeat(n_alpha)
start_scale = torch.tensor([s[1] for s in STARTS.values()]).repeat(n_alpha)
loc = start_loc[:, None].clone().requires_grad_(True)  # (K, 1)
log_scale = start_scale.log()[:, None].clone().requires_grad_(True)  # (K, 1)
optimiser = torch.optim.Adam([loc, log_scale], lr=0.02)
for _ in range(800):
    policy = TanhNormal(loc, log_scale.exp())
    action, log_prob = policy.rsample_with_log_prob((256,))  # (n, K, 1) and (n, K)
    # SAC's actor loss per row, E[α log π(a) − Q(a)], with gradients through the action:
    actor_loss = (alpha_rows * log_prob - q_function(action)[..., 0]).mean(0)  # (K,)
    optimiser.zero_grad()
    actor_loss.sum().backward()
    optimiser.step()

# Forward KL (mass-covering), for contrast: minimise −E_p[log π] on the grid.
p_rows = torch.stack([boltzmann(alpha)[0] for alpha in ALPHAS]).float()  # (A, G)
forward_loc = torch.zeros(n_alpha, 1, requires_grad=True)
forward_log_scale = torch.zeros(n_alpha, 1, requires_grad=True)
optimiser = torch.optim.Adam([forward_loc, forward_log_scale], lr=0.02)
grid_actions = grid.float()[:, None, None]  # (G, 1, 1)
for _ in range(800):
    log_pi_grid = TanhNormal(forward_loc, forward_log_scale.exp()).log_prob(grid_actions)  # (G, A)
    cross_entropy = -(p_rows.T * log_pi_grid).sum(0) * da  # (A,)
    optimiser.zero_grad()
    cross_entropy.sum().backward()
    optimiser.step()


def fitted_density(loc_value: float, log_scale_value: float) -> torch.Tensor:
    """The TanhNormal density on the grid (G,), in float64."""
    dist = TanhNormal(
        torch.tensor([loc_value], dtype=torch.float64),
        torch.tensor([math.exp(log_scale_value)], dtype=torch.float64),
    )
    return dist.log_prob(grid[:, None]).exp()


def reverse_kl(pi: torch.Tensor, p: torch.Tensor) -> float:
    """KL(π ‖ p) = ∫ π log(π / p) da on the grid."""
    return float((pi * (pi.clamp_min(1e-300).log() - p.log())).sum() * da)


fits = {}  # alpha -> {label: (density on the grid, KL(π ‖ p))}
for i, alpha in enumerate(ALPHAS):
    p, _ = boltzmann(alpha)
    fits[alpha] = {}
    for j, label in enumerate(STARTS):
        pi = fitted_density(loc[i * n_start + j].item(), log_scale[i * n_start + j].item())
        fits[alpha][label] = (pi, reverse_kl(pi, p))
    pi = fitted_density(forward_loc[i].item(), forward_log_scale[i].item())
    fits[alpha]["forward KL fit"] = (pi, reverse_kl(pi, p))

# %% [markdown]
# First a check of the identity above. For each fit, the KL computed on the grid should
# equal the Monte-Carlo actor loss divided by $\alpha$ plus $\log Z_\alpha$. Then a summary:
# where each fit put its mode action ($\tanh$ of `loc`, the action SAC evaluates with; the
# squashed density's own peak is never nearer to 0: `TanhNormal.mode`'s docstring) and its
# $\mathrm{KL}(\pi\Vert p_\alpha)$. The column "mass right" is the share of $p_\alpha$ on the
# right peak ($a>0.1$).

# %%
with torch.no_grad():
    action, log_prob = TanhNormal(loc, log_scale.exp()).rsample_with_log_prob((200_000,))
    monte_carlo_loss = (alpha_rows * log_prob - q_function(action)[..., 0]).mean(0)  # (K,)
for k in range(len(alpha_rows)):
    alpha, label = ALPHAS[k // n_start], list(STARTS)[k % n_start]
    identity = monte_carlo_loss[k].item() / alpha + boltzmann(alpha)[1]
    kl_on_grid = fits[alpha][label][1]
    assert abs(identity - kl_on_grid) < 0.02 + 0.01 * kl_on_grid, (alpha, label)
print("KL(π ‖ p) on the grid = E_π[α log π − Q] / α + log Z, for all 21 fits\n")

columns = [label.removeprefix("starts ") for label in STARTS] + ["forward-KL fit"]
print(f"{'α':>5s} {'mass right':>10s}" + "".join(f" | {c:>20s}" for c in columns))
for i, alpha in enumerate(ALPHAS):
    p, _ = boltzmann(alpha)
    mass_right = float(p[grid > 0.1].sum() * da)
    modes = [math.tanh(loc[i * n_start + j].item()) for j in range(n_start)]
    modes.append(math.tanh(forward_loc[i].item()))
    kls = [kl for _, kl in fits[alpha].values()]  # same order: the starts, then forward
    cells = [f"mode {m:+.2f}, KL {kl:5.2f}" for m, kl in zip(modes, kls, strict=True)]
    print(f"{alpha:5.2f} {mass_right:10.2f}" + "".join(f" | {c:>20s}" for c in cells))


# %%
# The claims of "What the fits show" below, with margins far wider than the fits' drift between
# CPUs (the table's last digit).
def fit_mode(alpha, label):
    i, labels = ALPHAS.index(alpha), list(STARTS)
    if label == "forward KL fit":
        return math.tanh(forward_loc[i].item())
    return math.tanh(loc[i * n_start + labels.index(label)].item())


def fit_kl(alpha, label):
    return fits[alpha][label][1]


def best_fit(alpha):  # the reverse-KL fit with the lowest KL
    return min(STARTS, key=lambda label: fit_kl(alpha, label))


def left_share(alpha):  # the share of p_alpha on the broad left peak
    p, _ = boltzmann(alpha)
    return 1.0 - float(p[grid > 0.1].sum() * da)


# forward against reverse at alpha = 0.1 ("4.64 against 0.39")
assert fit_kl(0.1, "forward KL fit") > 10 * fit_kl(0.1, best_fit(0.1))
assert all(fit_mode(a, best_fit(a)) > 0.5 for a in (0.02, 0.05, 0.1))  # the narrow peak wins
assert 0.5 < left_share(0.2) < 0.6 and fit_mode(0.2, best_fit(0.2)) < -0.3  # the broad one wins
assert fit_kl(0.2, "starts in the right peak") > fit_kl(0.2, best_fit(0.2)) + 0.1
assert abs(fit_mode(0.3, best_fit(0.3))) < 0.2  # from alpha = 0.3 the best fit spreads over both
for a in (0.5, 1.0):  # ... and for alpha >= 0.5 all fits are the same broad distribution
    assert max(abs(fit_mode(a, label)) for label in STARTS) < 0.15
    assert (
        max(fit_kl(a, label) for label in STARTS) - min(fit_kl(a, label) for label in STARTS) < 0.02
    )
# gradient descent keeps the peak it finds: broad at 0 slides into the broad peak at alpha <= 0.2
assert all(fit_mode(a, "starts broad at 0") < -0.3 for a in (0.02, 0.05, 0.1, 0.2))
assert fit_kl(0.02, "starts in the right peak") < 0.01 and fit_kl(0.02, "starts broad at 0") > 5


# %%
FIT_STYLES = {
    "starts in the left peak": dict(color="C3", lw=2),
    "starts in the right peak": dict(color="C1", lw=2, ls="--"),
    "starts broad at 0": dict(color="C2", lw=1.5, ls="-."),
    "forward KL fit": dict(color="C0", lw=2, ls=":"),
}


def draw_alpha(alpha: float, ax=None):
    """One panel: the Boltzmann policy for this α and the fitted TanhNormals, with their KL."""
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(8, 4.2))
    p, _ = boltzmann(alpha)
    top = 1.1 * max(p.max().item(), max(pi.max().item() for pi, _ in fits[alpha].values()))
    ax.fill_between(
        grid, p, color="0.8", edgecolor="0.45", lw=0.8, label=r"Boltzmann $e^{Q/\alpha}/Z$"
    )
    for label, (pi, kl) in fits[alpha].items():
        ax.plot(grid, pi, label=f"{label}: {kl:.2f}", **FIT_STYLES[label])
    ax.set(
        xlim=(-1, 1), ylim=(0, top), xlabel="action $a$", ylabel="density", title=f"α = {alpha:g}"
    )
    ax.legend(fontsize=8, loc="upper left", title="fit: KL(π‖p)", title_fontsize=8)
    return fig


fig, axes = plt.subplots(2, 2, figsize=(12, 7.5))
for ax, alpha in zip(axes.flat, [0.05, 0.1, 0.2, 0.5], strict=True):
    draw_alpha(alpha, ax)
fig.suptitle(
    "Reverse-KL fits (SAC's actor objective) against the Boltzmann policy, for four temperatures"
)
plt.tight_layout()
plt.show()

# %% [markdown]
# In JupyterLab, move the slider to step through all seven temperatures (the figure above
# is the static version):

# %%
slider(draw_alpha, name="alpha", values=ALPHAS, value=0.2)

# %% [markdown]
# **What the fits show.**
#
# * **The reverse KL seeks modes.** $\mathrm{KL}(\pi\Vert p) = \mathbb E_\pi[\log\pi - \log p]$
#   is an average *under $\pi$*. It punishes $\pi$ heavily for putting mass where $p$ has
#   almost none (the valley between the peaks), and barely notices a peak of $p$ that
#   $\pi$ ignores. So each fit settles on one peak, and the fits started in different
#   peaks are separate local optima with different KL. The forward-KL fit spreads over both
#   peaks and the valley: it is the *mass-covering* answer, good under $\mathrm{KL}(p\Vert\pi)$
#   and poor under the KL that SAC minimises (4.64 against 0.39 at $\alpha=0.1$).
# * **Which peak is best changes with $\alpha$.** Up to $\alpha = 0.1$ the tall narrow peak
#   holds most of $p_\alpha$, and the fit on it has the lowest KL. At $\alpha=0.2$ the broad
#   peak holds 55% of $p_\alpha$ and wins (0.66 against 0.89): with enough weight on
#   entropy, a wide region of good actions beats a sharp optimum. From $\alpha\approx0.3$
#   the best fit spreads over both peaks, and for $\alpha\ge0.5$ all fits are the same
#   broad distribution.
# * **Gradient descent keeps the peak it finds.** The fit started broad at 0 slides into the
#   broad peak at every $\alpha\le0.2$. It does so even at $\alpha=0.02$, where the narrow
#   peak holds all the mass (KL 8.79 against 0.00). The actor follows the local slope of
#   its loss, and a unimodal actor can represent only one peak at a time. That is a real
#   limitation of SAC's Gaussian policies (soft Q-learning, Haarnoja et al., 2017,
#   "Reinforcement Learning with Deep Energy-Based Policies", ICML, Section 3.3, sampled from
#   an energy-based policy with a network trained by amortised Stein variational gradient
#   descent, which can keep several). The entropy term keeps the chosen peak wide, and a wide policy keeps
#   exploring while $Q$ changes during learning.

# %% [markdown]
# ## 6. Quiz
#
# Nine questions about this notebook: five written for it here, four more from the course's
# question bank (`minisac/questions`). In JupyterLab, choose an answer and press *Check*; every
# option, right or wrong, comes with an explanation.

# %%
quiz = Quiz(
    [
        Question(
            "SAC updates its actor by backpropagating E[α log π(a|s) − Q(s, a)] through the "
            "sampled action a = tanh(μ + σξ). What does this need from the critic?",
            [
                "Only the values Q(s, a) at the sampled actions.",
                "The gradient ∇_a Q(s, a) at the sampled action.",
                "The Q-values of every action on a fine grid.",
                "Nothing: the actor's gradient comes from the log π term alone.",
            ],
            answer=1,
            explanations=[
                "Values alone are what the score-function (REINFORCE) estimator uses. The "
                "reparameterised gradient differentiates Q with respect to its action input.",
                "The pathwise gradient is ∇_a Q · ∂a/∂θ: the critic must be differentiable in "
                "a, and autograd provides ∇_a Q. That is why actions are sampled with rsample.",
                "Only the toy of section 5 (or a discrete action space) has Q on a grid; "
                "SAC evaluates Q at one sampled action per state.",
                "The log π term alone would just make the policy as random as possible; the "
                "−Q term, differentiated through the action, is what makes it good.",
            ],
        ),
        Question(
            "In section 2 (N = 16 samples), the score-function estimator's variance grows "
            "with the action dimension d and the reparameterised one's does not. Why?",
            [
                "The score-function estimator becomes biased in high dimension.",
                "Each coordinate of the score-function estimate multiplies its score by the whole "
                "f(a), which carries the noise of all d coordinates.",
                "The reparameterised estimator uses more samples in high dimension.",
                "The policy's σ shrinks as d grows.",
            ],
            answer=1,
            explanations=[
                "It stays unbiased at every d (its measured bias sits on the Monte-Carlo "
                "noise floor); the difference is all variance.",
                "Yes: coordinate j of f(a)∇log π(a) picks up the fluctuations of every "
                "coordinate through f, while ∂f/∂a_j only involves a_j.",
                "Both estimators used the same N = 16 samples in every run.",
                "σ = 0.5 in every dimension and every run.",
            ],
        ),
        Question(
            "What happens to the entropy of a = tanh(u), u ~ N(0, σ²), as σ grows very large?",
            [
                "It grows like log σ, like the Gaussian's.",
                "It approaches log 2, the entropy of the uniform distribution on (−1, 1).",
                "It decreases without bound: the mass piles up against ±1.",
                "It stays equal to the Gaussian's entropy, because tanh is invertible.",
            ],
            answer=2,
            explanations=[
                "H(a) = H(u) + E[log(1 − tanh²u)] and the correction falls like −2E|u| ∝ −σ, "
                "much faster than log σ grows.",
                "log 2 is the upper limit for any density on (−1, 1); the squashed Gaussian "
                "gets close to it near σ ≈ 0.9, then falls away as σ keeps growing.",
                "For large σ almost all samples have |u| ≫ 1, where tanh is flat: the density "
                "concentrates near ±1 and the entropy tends to −∞.",
                "Invertible maps keep discrete entropy, not differential entropy: it changes by "
                "E[log |da/du|], which is negative for tanh.",
            ],
        ),
        Question(
            "A TanhNormal is fitted to a two-peaked Boltzmann policy by minimising KL(π ‖ p), "
            "SAC's actor objective. What does the fit do?",
            [
                "It spreads over both peaks and the valley between them.",
                "It settles on one peak; which one depends on where it starts and on α.",
                "It becomes a spike at the highest Q, whatever α is.",
                "It reproduces p exactly, since a KL divergence can always reach zero.",
            ],
            answer=1,
            explanations=[
                "That is the mass-covering fit of the other direction, KL(p ‖ π) (the "
                "forward-KL curve of section 5).",
                "The reverse KL averages under π and heavily punishes mass where p has little, "
                "so π seeks a mode; the fits from the two peaks are separate local optima.",
                "Only as α → 0. For larger α the best fit has real width, and the broad peak "
                "can even win because it holds more of p's mass.",
                "The family is unimodal and p has two peaks, so KL(π ‖ p) stays above zero.",
            ],
        ),
        Question(
            "HumanoidStandup has 17 actuators with bounds ±0.4. A policy has entropy H in "
            "minisac's [−1, 1] units. What is its entropy in the environment's units?",
            [
                "H: entropy does not depend on units.",
                "H + 17·log 0.4 ≈ H − 15.58 nats.",
                "H − 17·log 0.4 ≈ H + 15.58 nats.",
                "0.4 · H.",
            ],
            answer=1,
            explanations=[
                "Differential entropy does depend on units: rescaling by h adds log h per dimension.",
                "x = 0.4·a has log p(x) = log π(a) − 17·log 0.4, so H_env = H + 17·log 0.4. "
                "minisac tunes α against H, in [−1, 1] units.",
                "The sign is reversed: squeezing the actions into a narrower box lowers the entropy.",
                "Scaling the action adds a constant to the entropy; it does not multiply it.",
            ],
        ),
    ]
    + bank_quiz(
        ids=["gp-score-dimension", "gp-tanh-correction", "gp-target-entropy-units", "gp-rsample"]
    ).questions,
    title="Notebook 01 quiz: Gaussian policies and entropy",
)
quiz.show()

# %% [markdown]
# The feedback a student who picks option A of question 4 would see:

# %%
print(quiz.check(3, 0))

# %% [markdown]
# ## Summary
#
# * A Gaussian policy samples $a=\mu+\sigma\xi$. Its log-likelihood is a sum over action
#   dimensions, and its score has a closed form, $z/\sigma$ for $\mu$ and $z^2-1$ for $\log\sigma$.
# * Both the score-function and the reparameterised estimator are unbiased. The
#   reparameterised one has far less variance, and its variance does not grow with the
#   action dimension. SAC can use it because its critic is differentiable in the action.
# * $\tanh$ keeps actions in $(-1,1)$, lowers the entropy by $\mathbb E[-\log(1-\tanh^2u)]$,
#   and needs the stable form $2(\log2-u-\operatorname{softplus}(-2u))$.
# * Rescaling to an environment's bounds shifts log-densities and entropies by a constant.
#   minisac measures entropy in $[-1,1]$ units.
# * The actor objective $\mathbb E_\pi[\alpha\log\pi-Q]$ is $\alpha\,\mathrm{KL}(\pi\Vert
#   e^{Q/\alpha}/Z)$ up to a constant. It projects the Boltzmann policy onto the squashed
#   Gaussians, and that projection is mode-seeking.
#
# **Next:** the exercise sheet `exercises/01_gaussian_policies_exercises.ipynb`, where you
# write the log-likelihood, the reparameterised sample, the $\tanh$ correction, the squashed
# log-prob and the entropy estimate yourself. Then notebook 03 trains this policy against a
# critic.
