"""The `make stress` records in bench/stress/, and the figures docs/test-timing.md quotes from
them. Each record is the JSON that ``tools/stress.py --out`` wrote: the commit it tested, the
sessions that added repeats, and every repeat's outcome and time per test."""

import json
from pathlib import Path

STRESS = Path(__file__).resolve().parents[1] / "bench" / "stress"
RAY_TESTS = (
    "tests.test_sweep_ray::test_a_lost_worker_and_ctrl_c_lose_nothing",
    "tests.test_sweep_ray::test_populations_on_ray_lose_nothing_to_a_lost_worker_or_ctrl_c",
)


def record(name: str) -> dict:
    return json.loads((STRESS / name).read_text())


def every_repeat_passed(summary: dict) -> bool:
    return all(row["passed"] == row["runs"] for kind in summary.values() for row in kind.values())


def test_the_record_at_ea99d77_passed_every_repeat_and_shows_the_ray_slowdown():
    """docs/test-timing.md: before the Ray nodes ran workers at nice 0, the two Ray tests took
    6 to 11 minutes each beside two burners, under a minute without them."""
    stress = record("stress-ea99d77.json")
    assert stress["commit"].startswith("ea99d77") and stress["burners"] == 2
    assert {kind: len(runs) for kind, runs in stress["runs"].items()} == {"idle": 6, "loaded": 5}
    assert every_repeat_passed(stress["summary"])
    loaded = [stress["summary"]["loaded"][test] for test in RAY_TESTS]
    idle = [stress["summary"]["idle"][test] for test in RAY_TESTS]
    assert round(min(r["min_s"] for r in loaded) / 60) == 6
    assert round(max(r["max_s"] for r in loaded) / 60) == 11
    assert max(r["max_s"] for r in idle) < 60
