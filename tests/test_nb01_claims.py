"""Claims of notebooks/01_gaussian_policies that are not asserted in the notebook itself."""

import json
import math
import re
from pathlib import Path

import torch

from minisac.distributions import ActionBounds, TanhNormal, gaussian_log_prob

NB01 = Path(__file__).resolve().parents[1] / "notebooks" / "01_gaussian_policies.ipynb"


def test_cleanrl_log_prob_is_the_environment_unit_density():
    """CleanRL's sac_continuous_action.py (commit 004f8a0) computes
    log N(u) − Σ log(action_scale · (1 − tanh²u) + 1e-6): that is the log-density of
    x = action_scale · tanh(u) in the environment's units (up to its 1e-6), not of a = tanh(u)
    in [−1, 1], so its target −d is an environment-unit entropy target."""
    torch.manual_seed(0)
    bounds = ActionBounds([-0.4] * 17, [0.4] * 17)
    policy = TanhNormal(torch.zeros(17), torch.full((17,), 0.5))
    u, a = policy.rsample_with_pre_tanh((64,))
    y = torch.tanh(u)
    scale = torch.full((17,), 0.4)
    cleanrl = gaussian_log_prob(u, policy.loc, policy.scale) - torch.log(
        scale * (1 - y.pow(2)) + 1e-6
    ).sum(-1)
    ours_env = bounds.env_log_prob(policy.log_prob(a))
    ours_unit = policy.log_prob(a)
    # Away from the saturated tails (where CleanRL's 1e-6 matters) the two agree.
    keep = (1 - y.pow(2)).min(-1).values > 1e-3
    assert keep.sum() > 32
    assert torch.allclose(cleanrl[keep], ours_env[keep], atol=1e-2)
    gap = (cleanrl - ours_unit)[keep]
    assert torch.allclose(gap, torch.full_like(gap, -17 * math.log(0.4)), atol=1e-2)


def test_score_function_variance_grows_faster_than_linearly_in_d():
    """NB01's stored table: 1.393 at d = 1 and 1643.387 at d = 64, a factor of about 1 200, far
    above the 64 of linear growth (notebook 07's explanations must say the same)."""
    cells = json.loads(NB01.read_text(encoding="utf-8"))["cells"]
    text = "".join(
        "".join(out.get("text", ""))
        for c in cells
        if c["cell_type"] == "code"
        for out in c.get("outputs", [])
    )
    row = re.search(r"^score function\s+([\d.]+)\s+([\d.]+)$", text, re.M)
    assert row, "the variance table of section 2 is missing from the stored outputs"
    d1, d64 = map(float, row.groups())
    assert 64 * 4 < d64 / d1 < 64**2


def test_the_bank_quotes_the_same_variances():
    from minisac.quiz import bank_questions

    cells = json.loads(NB01.read_text(encoding="utf-8"))["cells"]
    text = "".join(
        "".join(out.get("text", ""))
        for c in cells
        if c["cell_type"] == "code"
        for out in c.get("outputs", [])
    )
    d1, d64 = re.search(r"^score function\s+([\d.]+)\s+([\d.]+)$", text, re.M).groups()
    (question,) = bank_questions(ids=["gp-score-dimension"])
    assert f"({d1} to {d64})" in question.options[question.answer]
