"""Manual grades for questions the grader cannot grade: the overrides template that
``python -m minisac.questions`` releases, filled in, is accepted by the grader's report.

A row for an exercise that was graded automatically overrides its points (tests/test_grade.py);
a row for a question graded only by hand (an explanatory question, with ``max_points``) adds a
row of its own, status ``manual``, to the student's grades: in the long and wide CSVs, in the
totals and on the feedback page, with no "no such exercise" warning.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from minisac.grade.release import load_release
from minisac.grade.report import OverrideError, apply_overrides, format_student, write_reports
from minisac.grade.runner import Result
from minisac.questions.__main__ import write_release

ROOT = Path(__file__).resolve().parents[1]
QUESTIONS = ("ex-ablation-evidence", "ex-ablation-mechanism")


def graded() -> dict[str, list[Result]]:
    """What a grade run left for two students: the capstone's learning check, automatic."""
    return {
        "ana": [Result("ana", "05_capstone", "run_capstone", 5, 5, "passed", "✅ correct.", 90)],
        "ben": [Result("ben", "05_capstone", "run_capstone", 0, 5, "failed", "too low.", 80)],
    }


def fill_in(tmp_path: Path, grades: dict[str, tuple[float, str]]) -> Path:
    """The released template (notebook 08's questions), one block of rows per student."""
    template = write_release(tmp_path / "release", ["08"])[2]
    with open(template, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        columns, rows = reader.fieldnames, list(reader)
    filled = tmp_path / "manual.csv"
    with open(filled, "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        for student, (points, comment) in grades.items():
            for row in rows:
                writer.writerow({**row, "student": student, "points": points, "comment": comment})
    return filled


def test_the_released_template_filled_in_adds_manual_rows(tmp_path):
    overrides = fill_in(tmp_path, {"ana": (3, "names the spread"), "ben": (1.5, "no numbers")})
    results, warnings = apply_overrides(graded(), overrides)
    assert warnings == []
    for student, points in (("ana", 3.0), ("ben", 1.5)):
        manual = [r for r in results[student] if r.status == "manual"]
        assert [(r.notebook, r.exercise) for r in manual] == [("explanatory", q) for q in QUESTIONS]
        assert all(r.points == points and r.max_points == 4.0 for r in manual)
    assert results["ana"][0] == graded()["ana"][0]  # the automatic grade is untouched
    release = load_release(ROOT / "exercises")
    write_reports(results, tmp_path / "out", release)
    with open(tmp_path / "out" / "grades_wide.csv", encoding="utf-8") as f:
        wide = {row["student"]: row for row in csv.DictReader(f)}
    assert wide["ana"]["explanatory/ex-ablation-evidence"] == "3"
    assert wide["ana"]["total"] == "11" and wide["ana"]["max_total"] == "13"
    assert wide["ben"]["explanatory/ex-ablation-mechanism"] == "1.5"
    with open(tmp_path / "out" / "grades_long.csv", encoding="utf-8") as f:
        long = [row for row in csv.DictReader(f) if row["status"] == "manual"]
    assert len(long) == 4 and {row["max_points"] for row in long} == {"4"}
    page = (tmp_path / "out" / "feedback" / "ben.html").read_text(encoding="utf-8")
    assert "Manual grade: 1.5/4 (no numbers)" in page
    assert "Manual grade: 3/4 (names the spread)" in format_student("ana", results["ana"])


def test_a_second_row_for_the_same_question_replaces_the_first(tmp_path):
    overrides = tmp_path / "manual.csv"
    overrides.write_text(
        "student,notebook,exercise,points,comment,max_points\n"
        "ana,explanatory,ex-ablation-evidence,2,first reading,4\n"
        "ana,explanatory,ex-ablation-evidence,3.5,after the appeal,4\n",
        encoding="utf-8",
    )
    results, warnings = apply_overrides(graded(), overrides)
    manual = [r for r in results["ana"] if r.status == "manual"]
    assert warnings == [] and len(manual) == 1
    assert manual[0].points == 3.5 and "after the appeal" in manual[0].message


def test_an_unknown_exercise_without_max_points_still_warns(tmp_path):
    overrides = tmp_path / "manual.csv"
    overrides.write_text(
        "student,exercise,points\nana,no_such_exercise,1\nnobody,run_capstone,1\n",
        encoding="utf-8",
    )
    results, warnings = apply_overrides(graded(), overrides)
    assert len(warnings) == 2
    assert "'no_such_exercise' for 'ana': no such exercise" in warnings[0]
    assert "max_points" in warnings[0]  # says how to grade a question by hand
    assert "no results for student 'nobody'" in warnings[1]
    assert results == graded()


@pytest.mark.parametrize(
    "points, max_points, refused",
    [("5", "4", "outside 0 to 4"), ("-1", "4", "outside 0 to 4"), ("1", "many", "not a number")],
)
def test_impossible_manual_grades_are_refused(tmp_path, points, max_points, refused):
    overrides = tmp_path / "manual.csv"
    overrides.write_text(
        "student,notebook,exercise,points,max_points\n"
        f"ana,explanatory,ex-ablation-evidence,{points},{max_points}\n",
        encoding="utf-8",
    )
    with pytest.raises(OverrideError, match=refused):
        apply_overrides(graded(), overrides)
