"""The mutation suite (tests/mutations/): every correct variant passes its exercise's check on
every seed, and every plausible bug fails on every seed with a message that names its cause."""

import contextlib
import io
import re

import numpy as np
import pytest
import torch
from mutations import stage1, stage2, stage3, tabular

from minisac.check import CheckFailed

torch.set_num_threads(1)
SUITES = [*tabular.SUITES, *stage1.SUITES, *stage2.SUITES, *stage3.SUITES]
CORRECT = [
    (s, name, s.correct[name], seed) for s in SUITES for name in s.correct for seed in s.seeds
]
BUGS = [(s, name, s.bugs[name], seed) for s in SUITES for name in s.bugs for seed in s.seeds]


def _id(case) -> str:
    suite, name, _, seed = case
    return f"{suite.exercise}-{name}-seed{seed}"


@pytest.mark.parametrize("case", CORRECT, ids=_id)
def test_correct_variant_passes(case):
    suite, _, fn, seed = case
    out = io.StringIO()
    with contextlib.redirect_stdout(out), np.errstate(all="ignore"):
        suite.check(fn, seed=seed)
    assert out.getvalue().startswith("✅")


@pytest.mark.parametrize("case", BUGS, ids=_id)
def test_bug_fails_and_its_cause_is_named(case):
    suite, _, bug, seed = case
    with (
        contextlib.redirect_stdout(io.StringIO()),
        np.errstate(all="ignore"),
        pytest.raises(CheckFailed) as info,
    ):
        suite.check(bug.fn, seed=seed)
    assert re.search(bug.cause, str(info.value)), str(info.value)


@pytest.mark.parametrize("suite", SUITES, ids=lambda s: s.exercise)
def test_every_exercise_has_enough_variants_and_bugs(suite):
    assert len(suite.correct) >= 3
    assert len(suite.bugs) >= 5
    assert 0 in suite.seeds and len(suite.seeds) >= 3
    if suite.differentiable:
        assert any(bug.gradient_only for bug in suite.bugs.values())


def test_every_exercise_is_in_the_suite():
    assert len({s.exercise for s in SUITES}) == len(SUITES) == 15
