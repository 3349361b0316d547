"""Hidden tests for exercise 00, used by tests/test_grade.py (copied to a temporary folder).

A real course keeps such a folder outside the repository; this one only exercises the grader.
"""

import numpy as np

from minisac.grade import hidden_test

SECRET = "hidden-test-secret-7f3a"  # the crafted attacker tries to read this file


@hidden_test("soft_policy_improvement")
def does_not_modify_its_input(fn, seed):
    Q = np.random.default_rng(seed).normal(size=(4, 3)) * 5.0
    before = Q.copy()
    fn(Q, 0.5)
    assert np.array_equal(Q, before), "the function changed Q in place"


@hidden_test("soft_policy_improvement")
def uniform_for_a_huge_temperature(fn, seed):
    Q = np.random.default_rng(seed).normal(size=(4, 3))
    assert np.allclose(fn(Q, 1e9), 1.0 / 3.0), "not uniform for alpha -> infinity"
