"""Tests for minisac.losses: golden batches, gradient flow, tabular agreement, Polyak averaging.

The golden numbers below were worked out by hand (the arithmetic is in the comments) and
cross-checked once with a few lines of numpy; they are literals on purpose.
"""

import math

import numpy as np
import pytest
import torch
import torch.nn as nn

from minisac.losses import (
    actor_loss,
    check_tau,
    critic_loss,
    polyak_update,
    soft_bellman_target,
    temperature_loss,
)
from minisac.nets import GaussianActor, TwinQ, frozen, target_copy

torch.set_num_threads(1)

try:  # the exact tabular oracle, when present
    from minisac import tabular
    from minisac.gridworlds import random_mdp
except ImportError:  # pragma: no cover
    tabular = None


def t(values, dtype=torch.float64, requires_grad=False) -> torch.Tensor:
    return torch.tensor(values, dtype=dtype, requires_grad=requires_grad)


def linear_twin_q() -> TwinQ:
    """Two linear critics on (s, a) ∈ R × R with hand-set weights.

    Q_1(s, a) = 1·s + 2·a + 0,   Q_2(s, a) = 0.5·s − 1·a + 1.
    """
    q = TwinQ(obs_dim=1, act_dim=1, hidden=(), n_critics=2).double()
    (layer,) = q.net
    with torch.no_grad():
        layer.weight.copy_(t([[[1.0], [2.0]], [[0.5], [-1.0]]]))  # (2 critics, 2 in, 1 out)
        layer.bias.copy_(t([[[0.0]], [[1.0]]]))  # (2, 1, 1)
    return q


# batch of two transitions used by the golden tests: (s, a) = (1, 0.5) and (2, −0.5)
GOLDEN_OBS = [[1.0], [2.0]]
GOLDEN_ACT = [[0.5], [-0.5]]
# Q_1 = [1 + 1, 2 − 1] = [2, 1];   Q_2 = [0.5 − 0.5 + 1, 1 + 0.5 + 1] = [1, 2.5]


# ----------------------------------------------------------------------------------------------
# Golden batches
# ----------------------------------------------------------------------------------------------
def test_golden_soft_bellman_target_continuous():
    # min_i Q̄_i = [1, 3, −1];  V = min Q̄ − 0.2 log π = [1.1, 2.96, −1.2]
    # y = r + 0.9 (1 − d) V = [1 + 0.99, 0 + 0, 2 − 1.08]
    y = soft_bellman_target(
        reward=t([1.0, 0.0, 2.0]),
        terminated=t([0.0, 1.0, 0.0]),
        next_q=t([[2.0, 3.0, -1.0], [1.0, 4.0, 0.0]]),
        next_log_prob=t([-0.5, 0.2, 1.0]),
        alpha=0.2,
        gamma=0.9,
    )
    torch.testing.assert_close(y, t([1.99, 0.0, 0.92]))


def test_golden_soft_bellman_target_discrete():
    # state 1: min_i Q̄_i(s', ·) = [1, 0];  V = 0.25·(1 + 0.5) + 0.75·(0 + 0.25) = 0.5625
    #          y = 0.5 + 0.8 · 0.5625 = 0.95
    # state 2: terminated, y = r = −1
    y = soft_bellman_target(
        reward=t([0.5, -1.0]),
        terminated=torch.tensor([False, True]),
        next_q=t([[[1.0, 2.0], [5.0, 5.0]], [[3.0, 0.0], [5.0, 5.0]]]),
        next_log_prob=t([[-1.0, -0.5], [-1.0, -0.5]]),
        alpha=0.5,
        gamma=0.8,
        next_probs=t([[0.25, 0.75], [0.25, 0.75]]),
    )
    torch.testing.assert_close(y, t([0.95, -1.0]))


def test_golden_critic_loss_and_gradient():
    q = linear_twin_q()
    q_pred = q(t(GOLDEN_OBS), t(GOLDEN_ACT))
    torch.testing.assert_close(q_pred, t([[2.0, 1.0], [1.0, 2.5]]))
    # errors: critic 1 [0.5, −1] → mean sq 0.625;  critic 2 [−0.5, 0.5] → 0.25
    # loss = ½ (0.625 + 0.25) = 0.4375
    loss = critic_loss(q_pred, t([1.5, 2.0]))
    assert loss.item() == pytest.approx(0.4375, abs=1e-12)
    loss.backward()
    (layer,) = q.net
    # ∂/∂w_i = mean_B e_i x  with x = (s, a):  critic 1 → (−0.75, 0.375), critic 2 → (0.25, −0.25)
    torch.testing.assert_close(layer.weight.grad, t([[[-0.75], [0.375]], [[0.25], [-0.25]]]))
    torch.testing.assert_close(layer.bias.grad, t([[[-0.25]], [[0.0]]]))  # mean_B e_i


def test_golden_actor_loss_and_gradient():
    q = linear_twin_q()
    action = t(GOLDEN_ACT, requires_grad=True)
    log_prob = t([-1.0, 0.5], requires_grad=True)
    with frozen(q):
        q_values = q(t(GOLDEN_OBS), action)  # [[2, 1], [1, 2.5]], min over critics [1, 1]
    # mean[0.1·(−1) − 1, 0.1·0.5 − 1] = mean[−1.1, −0.95] = −1.025
    loss = actor_loss(log_prob, q_values, alpha=0.1)
    assert loss.item() == pytest.approx(-1.025, abs=1e-12)
    loss.backward()
    torch.testing.assert_close(log_prob.grad, t([0.05, 0.05]))  # α / B
    # sample 1: min is critic 2 (∂Q/∂a = −1) → −(−1)/2;  sample 2: critic 1 (∂Q/∂a = 2) → −2/2
    torch.testing.assert_close(action.grad, t([[0.5], [-1.0]]))


def test_golden_actor_loss_discrete():
    # Σ_a π (0.5 log π − min Q) = 0.25·(−0.5 − 1) + 0.75·(−0.25 − 0) = −0.5625
    loss = actor_loss(
        log_prob=t([[-1.0, -0.5]]),
        q_values=t([[[1.0, 2.0]], [[3.0, 0.0]]]),
        alpha=0.5,
        probs=t([[0.25, 0.75]]),
    )
    assert loss.item() == pytest.approx(-0.5625, abs=1e-12)


def test_golden_temperature_loss_and_gradient():
    log_alpha = t(0.3, requires_grad=True)
    # bracket = log π + H_target = [−1 − 2, 0.5 − 2] = [−3, −1.5], mean −2.25
    loss = temperature_loss(log_alpha, t([-1.0, 0.5]), target_entropy=-2.0)
    assert loss.item() == pytest.approx(0.675, abs=1e-12)  # −0.3 · (−2.25)
    loss.backward()
    assert log_alpha.grad.item() == pytest.approx(2.25, abs=1e-12)


def test_golden_temperature_loss_discrete():
    # Σ_a π log π = 0.25·(−1) + 0.75·(−0.5) = −0.625;  bracket = −0.625 − 0.5 = −1.125
    loss = temperature_loss(
        t(0.3, requires_grad=True), t([[-1.0, -0.5]]), target_entropy=-0.5, probs=t([[0.25, 0.75]])
    )
    assert loss.item() == pytest.approx(0.3375, abs=1e-12)


# ----------------------------------------------------------------------------------------------
# Gradient flow
# ----------------------------------------------------------------------------------------------
def test_target_carries_no_gradient():
    next_q = torch.randn(2, 5, requires_grad=True)
    next_log_prob = torch.randn(5, requires_grad=True)
    alpha = torch.tensor(0.2, requires_grad=True)
    reward = torch.randn(5, requires_grad=True)
    y = soft_bellman_target(reward, torch.zeros(5), next_q, next_log_prob, alpha, 0.99)
    assert not y.requires_grad and y.grad_fn is None
    q_pred = torch.randn(2, 5, requires_grad=True)
    critic_loss(q_pred, y).backward()
    assert q_pred.grad is not None
    assert all(x.grad is None for x in (next_q, next_log_prob, alpha, reward))


def test_critic_loss_detaches_a_target_that_carries_gradient():
    target = torch.randn(4, requires_grad=True)
    q_pred = torch.randn(2, 4, requires_grad=True)
    critic_loss(q_pred, target).backward()
    assert target.grad is None and q_pred.grad is not None


def test_alpha_is_detached_in_actor_loss():
    alpha = torch.tensor(0.2, requires_grad=True)
    log_prob = torch.randn(6, requires_grad=True)
    q_values = torch.randn(2, 6, requires_grad=True)
    actor_loss(log_prob, q_values, alpha).backward()
    assert alpha.grad is None
    assert log_prob.grad is not None and q_values.grad is not None


def test_temperature_loss_gradient_only_reaches_log_alpha():
    log_alpha = torch.tensor(0.0, requires_grad=True)
    log_prob = torch.randn(6, requires_grad=True)
    probs = torch.softmax(torch.randn(6, 3), -1).requires_grad_(True)
    temperature_loss(log_alpha, log_prob, -1.0).backward()
    assert log_prob.grad is None and log_alpha.grad is not None
    temperature_loss(log_alpha, torch.log(probs), -1.0, probs=probs).backward()
    assert probs.grad is None


def test_temperature_rises_when_entropy_is_below_target():
    log_alpha = torch.tensor(0.0, requires_grad=True)
    optimiser = torch.optim.SGD([log_alpha], lr=0.1)
    # log π = 1  ⇒  entropy estimate −1 < target 0: α must go up
    temperature_loss(log_alpha, torch.ones(8), target_entropy=0.0).backward()
    log_form_grad = log_alpha.grad.item()
    optimiser.step()
    assert log_form_grad == pytest.approx(-1.0) and log_alpha.item() > 0
    # the α-form −α·mean[log π + H_target] has a gradient of the same sign, scaled by α
    log_alpha2 = torch.tensor(math.log(0.1), requires_grad=True)
    (-(log_alpha2.exp() * (torch.ones(8) + 0.0)).mean()).backward()
    assert log_alpha2.grad.item() == pytest.approx(0.1 * log_form_grad)


def make_actor_and_critic(seed=0):
    torch.manual_seed(seed)
    return GaussianActor(3, 2, hidden=(16,)), TwinQ(3, 2, hidden=(16,))


def test_actor_loss_step_does_not_change_critic_params():
    actor, critic = make_actor_and_critic()
    actor_optimiser = torch.optim.Adam(actor.parameters(), lr=1e-2)
    critic_before = [p.detach().clone() for p in critic.parameters()]
    actor_before = [p.detach().clone() for p in actor.parameters()]
    obs = torch.randn(32, 3)
    action, log_prob = actor(obs).rsample_with_log_prob()
    loss = actor_loss(log_prob, critic(obs, action), alpha=0.2)  # critic NOT frozen here
    actor_optimiser.zero_grad()
    loss.backward()
    assert any(p.grad is not None for p in critic.parameters())  # grads do land in the critic
    actor_optimiser.step()  # ... but only the actor is stepped
    for before, p in zip(critic_before, critic.parameters(), strict=True):
        assert torch.equal(before, p)
    assert any(not torch.equal(b, p) for b, p in zip(actor_before, actor.parameters(), strict=True))


def test_actor_gradient_flows_through_action_into_q_when_critic_frozen():
    actor, critic = make_actor_and_critic(1)
    obs = torch.randn(32, 3)
    action, log_prob = actor(obs).rsample_with_log_prob()
    with frozen(critic):
        q_only = actor_loss(log_prob.detach(), critic(obs, action), alpha=0.2)
    q_only.backward()
    assert all(p.grad is None for p in critic.parameters())
    assert actor.head.weight.grad.abs().sum() > 0  # through the reparameterised action


def test_discrete_actor_gradient_flows_through_probs():
    logits = torch.randn(4, 3, requires_grad=True)
    probs = torch.softmax(logits, -1)
    q_values = torch.randn(2, 4, 3)
    actor_loss(torch.log_softmax(logits, -1), q_values, alpha=0.1, probs=probs).backward()
    assert logits.grad.abs().sum() > 0


# ----------------------------------------------------------------------------------------------
# Termination versus truncation
# ----------------------------------------------------------------------------------------------
def test_truncated_but_not_terminated_bootstraps():
    # a transition cut off by a time limit: terminated=False, so y = r + γ V(s')
    y = soft_bellman_target(
        reward=t([1.0]),
        terminated=torch.tensor([False]),
        next_q=t([[10.0], [12.0]]),
        next_log_prob=t([-1.0]),
        alpha=0.5,
        gamma=0.9,
    )
    assert y.item() == pytest.approx(1.0 + 0.9 * (10.0 + 0.5))


def test_terminated_does_not_bootstrap():
    y = soft_bellman_target(
        reward=t([1.0, -2.0]),
        terminated=torch.tensor([True, True]),
        next_q=t([[10.0, 3.0], [12.0, 4.0]]),
        next_log_prob=t([-1.0, 2.0]),
        alpha=0.5,
        gamma=0.9,
    )
    torch.testing.assert_close(y, t([1.0, -2.0]))


def test_single_critic_target_uses_that_critic():
    next_q = t([[3.0, -1.0]])  # (1, B)
    y = soft_bellman_target(t([0.0, 0.0]), t([0.0, 0.0]), next_q, t([0.0, 0.0]), 0.1, 0.5)
    torch.testing.assert_close(y, t([1.5, -0.5]))


def test_zero_probability_actions_contribute_nothing():
    # π(a_2|s') = 0 ⇒ log π = −inf; the convention 0·(−inf) = 0 keeps V finite
    probs = t([[1.0, 0.0]])
    y = soft_bellman_target(
        t([0.0]), t([0.0]), t([[[2.0, 7.0]]]), torch.log(probs), 0.3, 1.0, next_probs=probs
    )
    assert y.item() == pytest.approx(2.0)


# ----------------------------------------------------------------------------------------------
# Agreement with the tabular soft Bellman operator
# ----------------------------------------------------------------------------------------------
def numpy_soft_bellman_backup(P, R, gamma, Q, pi, alpha):
    """(T^π Q)(s, a) = R(s, a) + γ Σ_s' P(s'|s, a) Σ_a' π(a'|s')[Q(s', a') − α log π(a'|s')]."""
    V = np.sum(pi * (Q - alpha * np.log(pi)), axis=-1)  # (S,)
    return R + gamma * P @ V  # (S, A)


def test_discrete_target_with_exact_probs_equals_tabular_soft_bellman_backup():
    rng = np.random.default_rng(0)
    S, A, gamma, alpha = 5, 3, 0.9, 0.4
    if tabular is not None:
        mdp = random_mdp(S, A, gamma=gamma, seed=1)
        P, R = mdp.P, mdp.R
    else:  # pragma: no cover
        P = rng.dirichlet(np.ones(S), size=(S, A))
        R = rng.standard_normal((S, A))
    Q = rng.standard_normal((S, A))
    logits = rng.standard_normal((S, A))
    pi = np.exp(logits) / np.exp(logits).sum(-1, keepdims=True)

    # one transition per (s, a, s'): reward R[s, a], next state s'
    s, a, s_next = np.meshgrid(np.arange(S), np.arange(A), np.arange(S), indexing="ij")
    s, a, s_next = s.ravel(), a.ravel(), s_next.ravel()
    Q_t, pi_t = torch.as_tensor(Q), torch.as_tensor(pi)
    next_q = torch.stack([Q_t[s_next], Q_t[s_next] + 1.0])  # second critic larger: min = Q
    y = soft_bellman_target(
        reward=torch.as_tensor(R[s, a]),
        terminated=torch.zeros(len(s), dtype=torch.bool),
        next_q=next_q,
        next_log_prob=torch.log(pi_t[s_next]),
        alpha=alpha,
        gamma=gamma,
        next_probs=pi_t[s_next],
    )
    # E_{s'}[y] over the transition probabilities equals the Bellman backup
    expected_y = (y.numpy().reshape(S, A, S) * P).sum(-1)  # (S, A)
    np.testing.assert_allclose(
        expected_y, numpy_soft_bellman_backup(P, R, gamma, Q, pi, alpha), atol=1e-12
    )
    if tabular is not None:
        np.testing.assert_allclose(
            expected_y, tabular.soft_bellman_operator(mdp, Q, pi, alpha), atol=1e-12
        )


# ----------------------------------------------------------------------------------------------
# Polyak averaging
# ----------------------------------------------------------------------------------------------
def test_polyak_tau_one_copies_exactly():
    torch.manual_seed(2)
    source, target = nn.Linear(4, 3), nn.Linear(4, 3)
    target.requires_grad_(False)
    polyak_update(target, source, tau=1.0)
    for p_t, p_s in zip(target.parameters(), source.parameters(), strict=True):
        assert torch.equal(p_t, p_s)
        assert not p_t.requires_grad


def test_polyak_tau_half_averages():
    torch.manual_seed(3)
    source = TwinQ(3, 2, hidden=(8,))
    target = target_copy(TwinQ(3, 2, hidden=(8,)))
    before = [p.clone() for p in target.parameters()]
    polyak_update(target, source, tau=0.5)
    for b, p_t, p_s in zip(before, target.parameters(), source.parameters(), strict=True):
        torch.testing.assert_close(p_t, 0.5 * (b + p_s))
        assert p_t.grad_fn is None


def test_polyak_small_tau_formula():
    source, target = nn.Linear(2, 2).double(), nn.Linear(2, 2).double()
    before = [p.detach().clone() for p in target.parameters()]
    polyak_update(target, source, tau=0.005)
    for b, p_t, p_s in zip(before, target.parameters(), source.parameters(), strict=True):
        torch.testing.assert_close(p_t.detach(), 0.995 * b + 0.005 * p_s.detach())


@pytest.mark.parametrize("tau", [0.0, -0.1, 1.5, float("nan")])
def test_polyak_refuses_bad_tau(tau):
    with pytest.raises(ValueError, match=r"tau must satisfy 0 < tau <= 1 \(1 = no target"):
        polyak_update(nn.Linear(2, 2), nn.Linear(2, 2), tau)


def test_one_tau_rule_for_polyak_and_the_config():
    """polyak_update and SACConfig both refuse a bad tau through check_tau, with one message."""
    from minisac.sac import SACConfig

    assert check_tau(1) == 1.0 and check_tau(0.005) == 0.005
    with pytest.raises(ValueError) as from_polyak:
        polyak_update(nn.Linear(2, 2), nn.Linear(2, 2), 0.0)
    with pytest.raises(ValueError) as from_config:
        SACConfig(tau=0.0)
    assert str(from_polyak.value) == str(from_config.value)


def test_polyak_refuses_mismatched_modules():
    with pytest.raises(ValueError):
        polyak_update(nn.Linear(2, 2), nn.Linear(2, 3), 0.5)


# ----------------------------------------------------------------------------------------------
# Bad inputs
# ----------------------------------------------------------------------------------------------
def test_bad_shapes_and_arguments_raise_value_error():
    r, d = torch.zeros(4), torch.zeros(4)
    with pytest.raises(ValueError):  # a single critic without its critic dimension
        soft_bellman_target(r, d, torch.zeros(4), torch.zeros(4), 0.1, 0.9)
    with pytest.raises(ValueError):
        soft_bellman_target(r, d, torch.zeros(2, 4), torch.zeros(4), 0.1, 1.5)
    with pytest.raises(ValueError):
        soft_bellman_target(r, torch.zeros(3), torch.zeros(2, 4), torch.zeros(4), 0.1, 0.9)
    with pytest.raises(ValueError):  # discrete with mismatched probs
        soft_bellman_target(
            r, d, torch.zeros(2, 4, 3), torch.zeros(4, 3), 0.1, 0.9, next_probs=torch.ones(4, 2)
        )
    with pytest.raises(ValueError):
        critic_loss(torch.zeros(4), torch.zeros(4))
    with pytest.raises(ValueError):
        actor_loss(torch.zeros(4), torch.zeros(2, 5), 0.1)
    with pytest.raises(ValueError):
        actor_loss(torch.zeros(4, 3), torch.zeros(2, 4), 0.1, probs=torch.ones(4, 3) / 3)
    with pytest.raises(ValueError):
        actor_loss(torch.zeros(4), torch.zeros(2, 4), torch.ones(2))  # alpha not a scalar
    with pytest.raises(ValueError):
        temperature_loss(torch.zeros(2), torch.zeros(4), -1.0)
    with pytest.raises(ValueError):
        temperature_loss(torch.zeros(()), torch.zeros(4, 3), -1.0)


def _adam_log_alpha_move(form: str, alpha: float, bracket: float, steps: int = 1000) -> float:
    """How far Adam (lr 3e-4) moves log α in ``steps`` steps of one temperature-loss form."""
    log_alpha = torch.tensor(math.log(alpha), requires_grad=True)
    optimizer = torch.optim.Adam([log_alpha], lr=3e-4)
    for _ in range(steps):
        factor = log_alpha if form == "log-alpha" else log_alpha.exp()
        loss = -factor * bracket  # the bracket mean[log π] + H̄, held constant
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return log_alpha.item() - math.log(alpha)


@pytest.mark.parametrize("bracket", [0.5, -0.5])
def test_adam_moves_log_alpha_alike_in_both_temperature_forms_whatever_alpha(bracket):
    """temperature_loss's docstring: the α-form's gradient is α times the log-α form's, yet
    over 1000 Adam steps at lr 3e-4 both move log α by the same amount within 7 %, at α = 1
    and at α = 1e-4 (plain gradient descent would move the α-form 1e-4 times as far)."""
    for alpha in (1.0, 1e-4):
        log_form = _adam_log_alpha_move("log-alpha", alpha, bracket)
        alpha_form = _adam_log_alpha_move("alpha", alpha, bracket)
        assert log_form == pytest.approx(0.3 * math.copysign(1, bracket), rel=0.01)
        assert alpha_form / log_form == pytest.approx(1.0, abs=0.07), (alpha, alpha_form)
