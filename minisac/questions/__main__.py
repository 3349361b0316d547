"""Release the explanatory questions for grading by hand.

    python -m minisac.questions --out DIR [--notebook 00b ...]

writes three files into DIR:

* ``explanatory_questions.md``: the questions for students, with their ids, notebooks and
  maximum points, and no answers;
* ``explanatory_answers.md``: for instructors only, each question with its model answer and its
  rubric (what an answer must say for each point);
* ``overrides_template.csv``: one row per question with the grader's overrides columns
  ``student, notebook, exercise, points, comment`` (``notebook`` is ``explanatory``,
  ``exercise`` the question id) and ``max_points`` beside them. Copy a block of rows per
  student, fill in ``student`` and ``points`` (and a ``comment``, shown to the student), and
  pass it to ``python -m minisac.grade report --overrides FILE``.

The grader's ``apply_overrides`` (minisac/grade/report.py) adds each such row to the student's
grades as an exercise graded by hand (status ``manual``, its ``max_points`` counted in the
total), since the grader has no automatic grade for it; a row without ``max_points`` for an
exercise the grader did not grade is still reported as "no such exercise".

The capstone's ablation questions (``--notebook 08``) are answered in the capstone sheet itself
(exercises/05_capstone, section 12), in the markdown cells whose metadata ``minisac.answer`` is
the question's id.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from minisac.quiz import Explanatory, load_bank

OVERRIDE_COLUMNS = ["student", "notebook", "exercise", "points", "comment", "max_points"]
GRADER_NOTEBOOK = "explanatory"


def _points(x: float) -> str:
    return f"{x:g}"


def questions_sheet(questions: list[Explanatory]) -> str:
    lines = [
        "# Explanatory questions",
        "",
        "Answer each question in a few paragraphs, in your own words. Equations are welcome;",
        "say what each symbol means. Each question names the notebook it belongs to.",
        "",
    ]
    for n, e in enumerate(questions, start=1):
        lines += [
            f"## {n}. `{e.id}` (notebook {e.notebook}, max {_points(e.max_points)} points)",
            "",
            e.prompt,
            "",
        ]
    return "\n".join(lines)


def answers_sheet(questions: list[Explanatory], areas: dict) -> str:
    lines = [
        "# Explanatory questions: model answers and rubrics (instructors only)",
        "",
        "Award each rubric point when the answer makes that point, in any words; the model",
        "answer shows one way to make them all. Record the total in the overrides CSV.",
        "",
    ]
    for n, e in enumerate(questions, start=1):
        lines += [
            f"## {n}. `{e.id}` (notebook {e.notebook}, {areas[e.area].title}; "
            f"max {_points(e.max_points)} points)",
            "",
            e.prompt,
            "",
            "**Model answer.**",
            "",
            e.model_answer,
            "",
            "**Rubric.**",
            "",
        ]
        lines += [f"- {_points(p.points)} point(s): {p.text}" for p in e.rubric]
        lines.append("")
    return "\n".join(lines)


def write_release(out: Path, notebooks: list[str] | None = None) -> list[Path]:
    """Write the three release files into ``out``; returns their paths."""
    bank = load_bank()
    questions = [e for e in bank.explanatory if not notebooks or e.notebook in notebooks]
    if not questions:
        raise ValueError(f"no explanatory questions for notebooks {notebooks}")
    out.mkdir(parents=True, exist_ok=True)
    paths = [
        out / "explanatory_questions.md",
        out / "explanatory_answers.md",
        out / "overrides_template.csv",
    ]
    paths[0].write_text(questions_sheet(questions), encoding="utf-8")
    paths[1].write_text(answers_sheet(questions, bank.areas), encoding="utf-8")
    with open(paths[2], "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=OVERRIDE_COLUMNS)
        writer.writeheader()
        for e in questions:
            writer.writerow(
                {
                    "student": "",
                    "notebook": GRADER_NOTEBOOK,
                    "exercise": e.id,
                    "points": "",
                    "comment": "",
                    "max_points": _points(e.max_points),
                }
            )
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m minisac.questions",
        description="Release the explanatory questions: a student sheet, an instructors' sheet "
        "with model answers and rubrics, and an overrides CSV template for the grader.",
    )
    parser.add_argument("--out", type=Path, required=True, help="folder to write into")
    parser.add_argument(
        "--notebook", action="append", help="only this notebook's questions (repeatable)"
    )
    args = parser.parse_args(argv)
    try:
        paths = write_release(args.out, args.notebook)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    for path in paths:
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
