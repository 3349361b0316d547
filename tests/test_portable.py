"""minisac.portable: live numbers print the same on every machine whose drift stays in its spread."""

from __future__ import annotations

import pytest

from minisac.portable import TooCloseToRounding, rounded, significant, stable


def test_formats_without_checking_outside_recording(monkeypatch):
    monkeypatch.delenv("MINISAC_RECORDING", raising=False)
    assert stable(0.449, spread=0.01, fmt=".1f") == "0.4"  # near a boundary, but not recording


def test_refuses_a_value_near_a_rounding_boundary_while_recording(monkeypatch):
    monkeypatch.setenv("MINISAC_RECORDING", "1")
    with pytest.raises(TooCloseToRounding, match="fewer digits"):
        stable(0.449, spread=0.001, fmt=".1f")  # 0.449 + 0.002 prints as 0.5


def test_accepts_a_value_twice_its_spread_from_any_boundary(monkeypatch):
    monkeypatch.setenv("MINISAC_RECORDING", "1")
    assert stable(0.48, spread=0.01, fmt=".1f") == "0.5"
    assert stable(155_939.1, spread=160.0, fmt=significant(2)) == "160000"


def test_what_it_accepts_prints_the_same_after_any_drift_within_the_spread(monkeypatch):
    """The guarantee itself: accepted at recording => identical text for every drift <= spread."""
    monkeypatch.setenv("MINISAC_RECORDING", "1")
    spread = 0.003
    for i in range(2000):
        value = -1.0 + i * 0.00137
        try:
            text = stable(value, spread=spread, fmt=".2f")
        except TooCloseToRounding:
            continue
        for drift in (-spread, -spread / 3, spread / 2, spread):
            assert format(value + drift, ".2f") == text


def test_a_negative_spread_is_refused():
    with pytest.raises(ValueError, match="spread must be >= 0"):
        stable(1.0, spread=-1e-3)


def test_significant_writes_no_exponent():
    assert significant(3)(30_912.4) == "30900"
    assert significant(3)(0.26249) == "0.262"


def test_rounded_matches_numpy_and_refuses_an_entry_near_a_boundary(monkeypatch):
    import numpy as np
    import torch

    monkeypatch.setenv("MINISAC_RECORDING", "1")
    values = torch.tensor([0.1234, -2.5, 3.14159])
    assert np.array_equal(rounded(values, 3, spread=1e-6), values.numpy().round(3))
    with pytest.raises(TooCloseToRounding, match=r"entry \(1,\)"):
        rounded(np.array([0.1, 0.12345, 0.3]), 4, spread=1e-5)
