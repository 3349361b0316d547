"""The stage-2 checks accept minisac's reference, name each typical mistake, and greet a stub
with "not implemented yet"; the stage-2 solution notebook passes its checks and its stub fails."""

from pathlib import Path

import pytest
import torch
from notebook_checks import (
    assert_sheet_checked_by,
    assert_solution_passes_and_stub_fails,
    check_contract_tests,
    sheet_exercises,
)

from minisac import losses
from minisac.check import CheckFailed
from minisac.check import sheet03_soft_bellman as checks

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parent.parent
SOLUTION = ROOT / "solutions" / "03_soft_bellman_critics_exercises.ipynb"
SEEDS = [0, 1, 2, 3]


# ----------------------------------------------------------------------------------------------
# Reference answers in the exercise signatures, written with minisac.losses
# ----------------------------------------------------------------------------------------------
def ref_target(batch, next_q, next_probs, next_log_probs, alpha, gamma):
    return losses.soft_bellman_target(
        batch["reward"], batch["terminated"], next_q, next_log_probs, alpha, gamma, next_probs
    )


def _gather(q_all, action):
    return q_all.gather(2, action.view(1, -1, 1).expand(q_all.shape[0], -1, 1)).squeeze(-1)


def ref_critic(q_all, action, target):
    return losses.critic_loss(_gather(q_all, action), target)


def ref_polyak(target, source, tau):
    losses.polyak_update(target, source, tau)


def ref_actor(probs, log_probs, q_values, alpha):
    return losses.actor_loss(log_probs, q_values, alpha, probs=probs)


def ref_temperature(log_alpha, probs, log_probs, target_entropy):
    return losses.temperature_loss(log_alpha, log_probs, target_entropy, probs=probs)


REFERENCES = [
    (checks.check_soft_bellman_target, ref_target),
    (checks.check_critic_loss, ref_critic),
    (checks.check_polyak_update, ref_polyak),
    (checks.check_actor_loss, ref_actor),
    (checks.check_temperature_loss, ref_temperature),
]


test_check_accepts_reference, test_stub_is_not_implemented_yet, test_crash_is_reported = (
    check_contract_tests(REFERENCES, SEEDS)
)


# ----------------------------------------------------------------------------------------------
# Wrong answers: each must be named
# ----------------------------------------------------------------------------------------------
def _v(next_q, probs, log_probs, alpha, reduce_critics=lambda q: q.min(0).values, sign=-1.0):
    return (probs * (reduce_critics(next_q) + sign * alpha * log_probs)).sum(-1)


def _target_with(next_v, batch, gamma, not_done=None):
    if not_done is None:
        not_done = 1.0 - batch["terminated"]
    return batch["reward"] + gamma * not_done * next_v


def target_entropy_sign(batch, q, p, lp, alpha, gamma):
    with torch.no_grad():
        return _target_with(_v(q, p, lp, alpha, sign=+1.0), batch, gamma)


def target_max_critics(batch, q, p, lp, alpha, gamma):
    with torch.no_grad():
        return _target_with(_v(q, p, lp, alpha, lambda x: x.max(0).values), batch, gamma)


def target_buffer_action(batch, q, p, lp, alpha, gamma):
    with torch.no_grad():
        a = batch["action"][:, None]
        q_a = q.min(0).values.gather(1, a).squeeze(1)
        return _target_with(q_a - alpha * lp.gather(1, a).squeeze(1), batch, gamma)


def target_no_done_mask(batch, q, p, lp, alpha, gamma):
    with torch.no_grad():
        return batch["reward"] + gamma * _v(q, p, lp, alpha)


def target_truncation_cuts(batch, q, p, lp, alpha, gamma):
    with torch.no_grad():
        done = torch.maximum(batch["terminated"], batch["truncated"])
        return _target_with(_v(q, p, lp, alpha), batch, gamma, 1.0 - done)


def target_alpha_not_detached(batch, q, p, lp, alpha, gamma):
    next_v = (p.detach() * (q.detach().min(0).values - alpha * lp.detach())).sum(-1)
    return _target_with(next_v, batch, gamma)


def target_q_not_detached(batch, q, p, lp, alpha, gamma):
    return _target_with(_v(q, p.detach(), lp.detach(), alpha.detach()), batch, gamma)


def target_sum_unweighted(batch, q, p, lp, alpha, gamma):
    with torch.no_grad():
        return _target_with((q.min(0).values - alpha * lp).sum(-1), batch, gamma)


def target_no_entropy(batch, q, p, lp, alpha, gamma):
    with torch.no_grad():
        return _target_with((p * q.min(0).values).sum(-1), batch, gamma)


@pytest.mark.parametrize(
    ("wrong", "named"),
    [
        (target_entropy_sign, "entropy sign is flipped"),
        (target_max_critics, "max over the two critics"),
        (target_buffer_action, "taken from the replay buffer"),
        (target_no_done_mask, "no done mask"),
        (target_truncation_cuts, "TRUNCATED transition"),
        (target_alpha_not_detached, "α is not detached"),
        (target_q_not_detached, "the target is not detached"),
        (target_sum_unweighted, "π-weights are missing"),
        (target_no_entropy, "entropy bonus −α log π is missing"),
    ],
    ids=lambda x: getattr(x, "__name__", ""),
)
@pytest.mark.parametrize("seed", [0, 1])
def test_target_mistakes_are_named(wrong, named, seed):
    with pytest.raises(CheckFailed, match="Likely mistake") as info:
        checks.check_soft_bellman_target(wrong, seed=seed)
    assert named in str(info.value)


def critic_mean_over_critics(q_all, action, target):
    return 0.5 * (_gather(q_all, action) - target.detach()).pow(2).mean()


def critic_unhalved(q_all, action, target):
    return (_gather(q_all, action) - target.detach()).pow(2).mean(1).sum()


def critic_sum_over_batch(q_all, action, target):
    return 0.5 * (_gather(q_all, action) - target.detach()).pow(2).sum()


def critic_min(q_all, action, target):
    return 0.5 * (_gather(q_all, action).min(0).values - target.detach()).pow(2).mean()


def critic_target_not_detached(q_all, action, target):
    return 0.5 * (_gather(q_all, action) - target).pow(2).mean(1).sum()


def critic_per_critic(q_all, action, target):
    return 0.5 * (_gather(q_all, action) - target.detach()).pow(2).mean(1)


def critic_all_actions(q_all, action, target):
    return 0.5 * (q_all - target.detach()[None, :, None]).pow(2).mean((1, 2)).sum()


@pytest.mark.parametrize(
    ("wrong", "named"),
    [
        (critic_mean_over_critics, "averaged over the critics"),
        (critic_unhalved, "the ½ is missing"),
        (critic_sum_over_batch, "summed over the batch"),
        (critic_min, "regressed min_i Q_i"),
        (critic_target_not_detached, "target is not detached"),
        (critic_per_critic, "one loss per critic"),
        (critic_all_actions, "EVERY action"),
    ],
    ids=lambda x: getattr(x, "__name__", ""),
)
def test_critic_mistakes_are_named(wrong, named):
    with pytest.raises(CheckFailed, match="Likely mistake") as info:
        checks.check_critic_loss(wrong)
    assert named in str(info.value)


def polyak_reversed(target, source, tau):
    with torch.no_grad():
        for t, s in zip(target.parameters(), source.parameters(), strict=True):
            t.copy_(tau * t + (1 - tau) * s)


def polyak_hard_copy(target, source, tau):
    target.load_state_dict(source.state_dict())


def polyak_rebinds_name(target, source, tau):
    for t, s in zip(target.parameters(), source.parameters(), strict=True):
        t = (1 - tau) * t + tau * s  # noqa: F841  (the mistake: rebinding a local name)


def polyak_moves_source(target, source, tau):
    with torch.no_grad():
        for t, s in zip(target.parameters(), source.parameters(), strict=True):
            s.copy_((1 - tau) * s + tau * t)


def polyak_no_grad_missing(target, source, tau):
    for t, s in zip(target.parameters(), source.parameters(), strict=True):
        t.mul_(1 - tau).add_(tau * s)


def polyak_unscaled_target(target, source, tau):
    with torch.no_grad():
        for t, s in zip(target.parameters(), source.parameters(), strict=True):
            t.add_(tau * s)


@pytest.mark.parametrize(
    ("wrong", "named"),
    [
        (polyak_reversed, "τ is reversed"),
        (polyak_hard_copy, "hard copy"),
        (polyak_rebinds_name, "only rebinds a name"),
        (polyak_moves_source, "roles are swapped"),
        (polyak_no_grad_missing, "recorded by autograd"),
        (polyak_unscaled_target, "not scaled by (1 − τ)"),
    ],
    ids=lambda x: getattr(x, "__name__", ""),
)
def test_polyak_mistakes_are_named(wrong, named):
    with pytest.raises(CheckFailed, match="Likely mistake") as info:
        checks.check_polyak_update(wrong)
    assert named in str(info.value)


def _actor(p, lp, q, alpha, reduce=lambda q: q.min(0).values, sign=1.0):
    return (p * (sign * alpha * lp - reduce(q))).sum(-1).mean()


def actor_entropy_sign(p, lp, q, alpha):
    return _actor(p, lp, q, alpha.detach(), sign=-1.0)


def actor_max(p, lp, q, alpha):
    return _actor(p, lp, q, alpha.detach(), reduce=lambda x: x.max(0).values)


def actor_objective(p, lp, q, alpha):
    return -_actor(p, lp, q, alpha.detach())


def actor_alpha_not_detached(p, lp, q, alpha):
    return _actor(p, lp, q, alpha)


def actor_probs_detached(p, lp, q, alpha):
    return _actor(p.detach(), lp, q, alpha.detach())


def actor_unweighted(p, lp, q, alpha):
    return (alpha.detach() * lp - q.min(0).values).sum(-1).mean()


@pytest.mark.parametrize(
    ("wrong", "named"),
    [
        (actor_entropy_sign, "entropy sign is flipped"),
        (actor_max, "max over the two critics"),
        (actor_objective, "overall sign is flipped"),
        (actor_alpha_not_detached, "α is not detached"),
        (actor_probs_detached, "probs was detached"),
        (actor_unweighted, "π-weights are missing"),
    ],
    ids=lambda x: getattr(x, "__name__", ""),
)
@pytest.mark.parametrize("seed", [0, 1])
def test_actor_mistakes_are_named(wrong, named, seed):
    with pytest.raises(CheckFailed, match="Likely mistake") as info:
        checks.check_actor_loss(wrong, seed=seed)
    assert named in str(info.value)


def _bracket(p, lp, target_entropy):
    return (p.detach() * lp.detach()).sum(-1) + target_entropy


def temperature_sign(log_alpha, p, lp, h):
    return (log_alpha * _bracket(p, lp, h)).mean()


def temperature_alpha_form(log_alpha, p, lp, h):
    return -(log_alpha.exp() * _bracket(p, lp, h)).mean()


def temperature_not_detached(log_alpha, p, lp, h):
    return -(log_alpha * ((p * lp).sum(-1) + h)).mean()


def temperature_entropy_for_log_prob(log_alpha, p, lp, h):
    return -(log_alpha * (-(p * lp).sum(-1).detach() + h)).mean()


def temperature_sum_over_batch(log_alpha, p, lp, h):
    return -(log_alpha * _bracket(p, lp, h)).sum()


def temperature_cleanrl_atari(log_alpha, p, lp, h):
    """cleanrl/sac_atari.py at fe8d8a0: (π · (−α · (log π + H̄))).mean() over states AND actions."""
    return (p.detach() * (-log_alpha.exp() * (lp + h).detach())).mean()


@pytest.mark.parametrize(
    ("wrong", "named"),
    [
        (temperature_sign, "the sign is flipped"),
        (temperature_not_detached, "not detached"),
        (temperature_entropy_for_log_prob, "you used the entropy where"),
        (temperature_sum_over_batch, "summed over the batch"),
        (temperature_cleanrl_atari, "averaged over the actions too, in the α-form"),
    ],
    ids=lambda x: getattr(x, "__name__", ""),
)
def test_temperature_mistakes_are_named(wrong, named):
    with pytest.raises(CheckFailed, match="Likely mistake") as info:
        checks.check_temperature_loss(wrong)
    assert named in str(info.value)


@pytest.mark.parametrize("seed", [0, 3])
def test_temperature_alpha_form_is_accepted_and_its_gradient_explained(seed, capsys):
    checks.check_temperature_loss(temperature_alpha_form, seed=seed)
    out = capsys.readouterr().out
    assert out.startswith("✅") and "α-form" in out and "times the log-α form's" in out


# ----------------------------------------------------------------------------------------------
# The solution notebook and its generated stub
# ----------------------------------------------------------------------------------------------
EXERCISES = sheet_exercises(SOLUTION.stem)


def test_solution_notebook_passes_every_check_and_stub_fails_each():
    assert_solution_passes_and_stub_fails(SOLUTION, EXERCISES)


def test_every_exercise_states_its_contract():
    """Each exercise of the sheet is checked here and has its registry entry's contract."""
    assert_sheet_checked_by(SOLUTION.stem, checks)
