"""The `make stress` records in bench/stress/, and the figures docs/test-timing.md quotes from
them. Each record is the JSON that ``tools/stress.py --out`` wrote: the commit it tested, the
sessions that added repeats, and every repeat's outcome and time per test."""

import json
from itertools import pairwise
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


def record_at(commit: str, idle: int, loaded: int) -> dict:
    """``stress-<commit>.json``, checked to be that commit's, beside two burners, with ``idle``
    and ``loaded`` repeats."""
    stress = record(f"stress-{commit}.json")
    assert stress["commit"].startswith(commit) and stress["burners"] == 2
    assert {kind: len(runs) for kind, runs in stress["runs"].items()} == {"idle": idle, "loaded": loaded}  # fmt: skip
    return stress


def ray_rows(stress: dict, kind: str) -> list[dict]:
    """The two Ray tests' rows of one kind of repeat (passes, median, min and max seconds)."""
    return [stress["summary"][kind][test] for test in RAY_TESTS]


def test_the_record_at_ea99d77_passed_every_repeat_and_shows_the_ray_slowdown():
    """docs/test-timing.md: before the Ray nodes ran workers at nice 0, the two Ray tests took
    6 to 11 minutes each beside two burners, under a minute without them."""
    stress = record_at("ea99d77", idle=6, loaded=5)
    assert every_repeat_passed(stress["summary"])
    loaded, idle = ray_rows(stress, "loaded"), ray_rows(stress, "idle")
    assert round(min(r["min_s"] for r in loaded) / 60) == 6
    assert round(max(r["max_s"] for r in loaded) / 60) == 11
    assert max(r["max_s"] for r in idle) < 60


SIGNAL_TESTS = (  # the marked tests that send a signal to a process or kill one (issue 23)
    "tests.test_cli::test_sigint_then_resume_continues_exactly",
    "tests.test_cli_no_silent_runs::test_sigterm_writes_a_checkpoint_like_the_first_ctrl_c",
    "tests.test_hostile::test_a_grader_killed_mid_class_resumes_and_grades_everyone_once",
    "tests.test_hostile::test_a_worker_that_dies_stops_no_other_student",
    "tests.test_sweep_population::test_ctrl_c_stops_the_held_population_at_its_next_step_and_the_rerun_resumes_it_exactly",
    "tests.test_sweep_stop::test_ctrl_c_checkpoints_the_running_run_and_starts_no_new_one",
    "tests.test_population_train::test_a_population_interrupted_while_held_at_a_checkpoint_resumes_bit_identically[SIGINT]",
    "tests.test_population_train::test_a_population_interrupted_while_held_at_a_checkpoint_resumes_bit_identically[SIGKILL]",
    *RAY_TESTS,
)


def test_the_record_at_14fa48d_caught_the_storage_sync_race_once_in_six_loaded_repeats():
    """docs/test-timing.md: at 14fa48d every marked test passed all 6 idle and 6 loaded repeats
    but one, the two-node Ray fault test, which failed once loaded: a worker's storage sync had
    died (the race fixed after it), so its run's checkpoint never reached storage while held."""
    stress = record_at("14fa48d", idle=6, loaded=6)
    failed = {
        (kind, test)
        for kind, rows in stress["summary"].items()
        for test, row in rows.items()
        if row["passed"] < row["runs"]
    }
    assert failed == {("loaded", RAY_TESTS[0])}
    assert stress["summary"]["loaded"][RAY_TESTS[0]]["passed"] == 5
    assert round(stress["summary"]["loaded"][RAY_TESTS[0]]["max_s"]) == 963
    for rows in stress["summary"].values():
        assert len(rows) == 65 and set(SIGNAL_TESTS) <= set(rows)
    assert "freezer" in stress["sessions"][0]["load_note"]
    ray_idle = ray_rows(stress, "idle")
    assert round(min(r["min_s"] for r in ray_idle)) == 37 and round(max(r["max_s"] for r in ray_idle)) == 55  # fmt: skip
    minutes = repeat_minutes((STRESS / "stress-14fa48d.governor.log").read_text())
    assert [round(min(m), 1) for m in minutes.values()] == [3.8, 6.5]
    assert [round(max(m), 1) for m in minutes.values()] == [4.4, 23.1]


def repeat_minutes(governor_log: str) -> dict[str, list[float]]:
    """The idle and loaded repeats' lengths in minutes, from the freezer governor's log.

    Each line is ``HH:MM:SS STATE (burners=N)``, written when the state changes (and once more
    when the governor restarts). A loaded repeat runs from a line with two burners to the next
    line with none; an idle one the other way round. A line that begins with ``#`` starts a
    new session of the run (a ``--resume``): no window spans it. A session's last window
    (idle, after its last loaded repeat) is the end of that session, not a repeat.
    """
    windows = {"idle": [], "loaded": []}
    for session in _sessions(governor_log):
        marks = []  # (seconds since midnight, loaded?)
        for line in session:
            clock, _, burners = line.split()
            h, m, s = (int(part) for part in clock.split(":"))
            marks.append((3600 * h + 60 * m + s, burners == "(burners=2)"))
        changes = [marks[0]] + [b for a, b in pairwise(marks) if a[1] != b[1]]
        for (start, loaded), (end, _) in pairwise(changes):
            windows["loaded" if loaded else "idle"].append((end - start) / 60)
    return windows


def _sessions(governor_log: str) -> list[list[str]]:
    """The log's lines, cut into sessions at each ``#`` line."""
    sessions = [[]]
    for line in governor_log.splitlines():
        if line.startswith("#"):
            sessions.append([])
        else:
            sessions[-1].append(line)
    return [lines for lines in sessions if lines]


def test_the_record_at_c893c82_after_the_fix_passed_all_ten_idle_and_ten_loaded_repeats():
    """docs/test-timing.md: after the storage-sync fix every marked test passed in all 10 idle
    and 10 loaded repeats, made in two sessions (the second a ``tools/stress.py --resume``),
    both with the freezer governor, whose log gives each repeat's length."""
    stress = record_at("c893c82", idle=10, loaded=10)
    assert every_repeat_passed(stress["summary"])
    for rows in stress["summary"].values():
        assert len(rows) == 65 and set(SIGNAL_TESTS) <= set(rows)
        assert all(row["runs"] == 10 for row in rows.values())
    assert len(stress["sessions"]) == 2
    assert all("freezer" in session["load_note"] for session in stress["sessions"])
    ray = {kind: ray_rows(stress, kind) for kind in ("idle", "loaded")}
    assert [min(r["min_s"] for r in ray[k]) for k in ray] == [33.7, 64.5]
    assert [max(r["max_s"] for r in ray[k]) for k in ray] == [48.4, 140.9]
    minutes = repeat_minutes((STRESS / "stress-c893c82.governor.log").read_text())
    assert {kind: len(m) for kind, m in minutes.items()} == {"idle": 10, "loaded": 10}
    assert [round(min(m), 1) for m in minutes.values()] == [3.6, 6.3]
    assert [round(max(m), 1) for m in minutes.values()] == [4.9, 10.9]
