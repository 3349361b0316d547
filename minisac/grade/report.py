"""Grades out: a long CSV, a wide CSV for the learning platform, one HTML page per student.

* ``grades_long.csv``: one row per student and exercise: student, notebook, exercise, points,
  max_points, status, message, duration.
* ``grades_wide.csv``: one row per student: a column ``<notebook>/<exercise>`` per exercise,
  then total, max_total and percent.
* ``feedback/<student>.html``: the score table first, then every message in full.

An overrides CSV (columns ``student, exercise, points`` and optionally ``notebook`` and
``comment``; ``exercise`` may be ``<notebook>/<exercise>``) is merged last, so manual grades
always win; the row keeps its automatic status and the message says what was overridden.
A row for an exercise the grader did not grade (an explanatory question graded by hand, as
``python -m minisac.questions`` releases them) adds that exercise when it gives ``max_points``:
status ``manual``, counted in the totals, a column of its own in the wide CSV; points outside
0 to ``max_points`` are refused.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

from minisac.grade.release import ReleasedNotebook
from minisac.grade.runner import Result, ungraded_rows
from minisac.grade.submission import safe_name

__all__ = [
    "apply_overrides",
    "curve_png",
    "feedback_html",
    "format_student",
    "load_results",
    "write_reports",
]

LONG_COLUMNS = [
    "student",
    "notebook",
    "exercise",
    "points",
    "max_points",
    "status",
    "message",
    "duration",
]

MANUAL_STATUS = "manual"  # an exercise graded only by hand, added by a row of the overrides CSV
MANUAL_NOTEBOOK = "explanatory"  # its notebook when the row names none (as minisac.questions)


class OverrideError(ValueError):
    """An overrides CSV that cannot be applied."""


def load_results(out: Path) -> dict[str, list[Result]]:
    """The cached results of the students of the last ``grade`` run in ``out``."""
    out = Path(out)
    meta_path = out / "run.json"
    if not meta_path.exists():
        raise FileNotFoundError(f"no grades in {out}; run `python -m minisac.grade grade` first")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    results = {}
    for student in meta["students"]:
        path = out / "results" / f"{safe_name(student)}.json"
        if path.exists():
            data = json.loads(path.read_text(encoding="utf-8"))
            results[student] = [Result(**row) for row in data["rows"]]
    return results


def apply_overrides(
    results: dict[str, list[Result]], overrides: Path | None
) -> tuple[dict[str, list[Result]], list[str]]:
    """Merge a manual-grades CSV last. Returns the new results and warnings."""
    if overrides is None:
        return results, []
    warnings: list[str] = []
    merged = {student: list(rows) for student, rows in results.items()}
    with open(overrides, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        missing = {"student", "exercise", "points"} - set(reader.fieldnames or [])
        if missing:
            raise OverrideError(
                f"{overrides} needs the columns student, exercise, points; missing {sorted(missing)}"
            )
        for number, row in enumerate(reader, start=2):
            student = (row.get("student") or "").strip()
            exercise = (row.get("exercise") or "").strip()
            notebook = (row.get("notebook") or "").strip()
            comment = (row.get("comment") or "").strip()
            if "/" in exercise and not notebook:
                notebook, exercise = exercise.split("/", 1)
            try:
                points = float(row["points"])
            except (TypeError, ValueError):
                raise OverrideError(
                    f"{overrides}, line {number}: points {row['points']!r} is not a number"
                ) from None
            if student not in merged:
                warnings.append(f"{overrides}, line {number}: no results for student {student!r}")
                continue
            hits = [
                i
                for i, r in enumerate(merged[student])
                if r.exercise == exercise and (not notebook or r.notebook == notebook)
            ]
            where = f"{overrides}, line {number}"
            max_points = _max_points(row, overrides, number)
            if not hits and max_points is not None:  # graded only by hand: a row of its own
                merged[student].append(
                    _manual_result(
                        student,
                        notebook or MANUAL_NOTEBOOK,
                        exercise,
                        points,
                        max_points,
                        comment,
                        where,
                    )
                )
                continue
            if len(hits) != 1:
                what = (
                    "no such exercise (a question graded only by hand needs a max_points column)"
                    if not hits
                    else "ambiguous; add a notebook column"
                )
                warnings.append(f"{overrides}, line {number}: {exercise!r} for {student!r}: {what}")
                continue
            old = merged[student][hits[0]]
            if old.status == MANUAL_STATUS:  # a later row for the same question wins
                merged[student][hits[0]] = _manual_result(
                    student, old.notebook, exercise, points, old.max_points, comment, where
                )
                continue
            note = f"Manual grade: {points:g}/{old.max_points:g}" + (
                f" ({comment})" if comment else ""
            )
            message = f"{note}. Automatic grade was {old.points:g} ({old.status}): {old.message}"
            merged[student][hits[0]] = replace(old, points=points, message=message)
    return merged, warnings


def _max_points(row: dict, overrides: Path, number: int) -> float | None:
    """The row's ``max_points`` (a positive number), or None where the column is empty or absent."""
    text = (row.get("max_points") or "").strip()
    if not text:
        return None
    try:
        value = float(text)
    except ValueError:
        raise OverrideError(
            f"{overrides}, line {number}: max_points {text!r} is not a number"
        ) from None
    if not value > 0:
        raise OverrideError(f"{overrides}, line {number}: max_points must be positive, got {text}")
    return value


def _manual_result(
    student: str,
    notebook: str,
    exercise: str,
    points: float,
    max_points: float,
    comment: str,
    where: str,
) -> Result:
    """The row of an exercise graded only by hand; points outside 0 to max_points are refused."""
    if not 0 <= points <= max_points:
        raise OverrideError(
            f"{where}: {points:g} points for {exercise!r} is outside 0 to {max_points:g} "
            "(its max_points)"
        )
    message = f"Manual grade: {points:g}/{max_points:g}" + (f" ({comment})" if comment else "")
    return Result(student, notebook, exercise, points, max_points, MANUAL_STATUS, message, 0.0)


UNGRADED = (
    "not graded: the grading run stopped before this submission was graded; run the same "
    "`grade` command again (it grades only the students without results)."
)


def with_ungraded(
    results: dict[str, list[Result]], out: Path, release: list[ReleasedNotebook] | None
) -> dict[str, list[Result]]:
    """Every student of the last run: those without results get ``ungraded`` rows (0 points)."""
    meta = json.loads((Path(out) / "run.json").read_text(encoding="utf-8"))
    everyone = dict(results)
    for student in meta["students"]:
        if student not in everyone:
            rows = ungraded_rows(student, release or [], UNGRADED)
            everyone[student] = rows or [
                Result(student, "", "(all)", 0.0, 0.0, "ungraded", UNGRADED, 0.0)
            ]
    return everyone


def _replace_atomically(path: Path, write) -> None:
    """``write(f)`` into a sibling temporary file, then rename it over ``path``: a reader
    sees the old file or the new one, never half of one."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        write(f)
    tmp.replace(path)


def _column(r: Result) -> str:
    return f"{r.notebook}/{r.exercise}"


def _columns(release: list[ReleasedNotebook] | None, results: dict[str, list[Result]]) -> list[str]:
    """The released exercises in release order (if given), then any other graded column (the
    exercises graded only by hand), in the order first seen."""
    seen: dict[str, None] = dict.fromkeys(ex.key for rnb in release or [] for ex in rnb.exercises)
    for rows in results.values():
        for r in rows:
            seen.setdefault(_column(r))
    return list(seen)


def write_reports(
    results: dict[str, list[Result]], out: Path, release: list[ReleasedNotebook] | None = None
) -> list[Path]:
    """Write the long and wide CSVs and the feedback pages. Returns the paths written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    long_path = out / "grades_long.csv"

    def write_long(f) -> None:
        writer = csv.DictWriter(f, fieldnames=LONG_COLUMNS)
        writer.writeheader()
        for student in sorted(results):
            for r in results[student]:
                row = {key: value for key, value in r.row().items() if key in LONG_COLUMNS}
                writer.writerow(
                    {**row, "points": f"{r.points:g}", "max_points": f"{r.max_points:g}"}
                )

    _replace_atomically(long_path, write_long)
    written.append(long_path)
    columns = _columns(release, results)
    wide_path = out / "grades_wide.csv"

    def write_wide(f) -> None:
        writer = csv.writer(f)
        writer.writerow(["student", *columns, "total", "max_total", "percent"])
        for student in sorted(results):
            by_column = {_column(r): r for r in results[student]}
            total = sum(r.points for r in results[student])
            max_total = sum(r.max_points for r in results[student])
            percent = 100.0 * total / max_total if max_total else 0.0
            cells = [f"{by_column[c].points:g}" if c in by_column else "" for c in columns]
            writer.writerow([student, *cells, f"{total:g}", f"{max_total:g}", f"{percent:.2f}"])

    _replace_atomically(wide_path, write_wide)
    written.append(wide_path)
    feedback = out / "feedback"
    feedback.mkdir(exist_ok=True)
    for student, rows in results.items():
        page = feedback / f"{safe_name(student)}.html"
        _replace_atomically(page, lambda f, s=student, r=rows: f.write(feedback_html(s, r)))
        written.append(page)
    return written


_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 60rem; margin: 2rem auto; color: #222; }
table { border-collapse: collapse; width: 100%; margin-bottom: 2rem; }
th, td { border-bottom: 1px solid #ddd; padding: .4rem .6rem; text-align: left; vertical-align: top; }
td.num { text-align: right; white-space: nowrap; }
.passed { color: #1a7f37; } .failed, .error, .timeout, .missing, .ungraded { color: #b42318; }
pre { background: #f6f8fa; padding: .8rem; white-space: pre-wrap; border-radius: 4px; }
figure.curve img { max-width: 100%; }
"""


def curve_png(curve: dict[str, Any]) -> bytes:
    """A PNG of a learning check's curve: the student's evaluations, the reference, the threshold.

    Drawn with matplotlib's Agg canvas on its own figure (no pyplot, no global state).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 3.5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    reference = curve.get("reference") or {}
    if reference.get("steps"):
        label = reference.get("label", "reference")
        ax.plot(reference["steps"], reference["returns"], "o-", color="0.6", label=label)
    ax.plot(
        curve.get("steps", []),
        curve.get("returns", []),
        "o-",
        color="C0",
        label="your agent, as your run reported it",
    )
    if curve.get("threshold") is not None:
        ax.axhline(curve["threshold"], color="C3", ls=":", label="pass threshold")
    ax.set(xlabel="environment steps", ylabel=curve.get("ylabel", "mean evaluation return"))
    ax.legend(loc="lower right")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    return buffer.getvalue()


def _curve_html(curve: dict[str, Any] | None) -> str:
    """An inline ``<img>`` (data: URI) of the curve, with its points as text beside it."""
    if not curve or not curve.get("steps"):
        return ""
    data = base64.b64encode(curve_png(curve)).decode("ascii")
    points = ", ".join(
        f"{step}: {value:.0f}"
        for step, value in zip(curve["steps"], curve["returns"], strict=False)
    )
    alt = f"Learning curve of your agent (mean evaluation return by step): {points}"
    return (
        f"<figure class='curve'><img src='data:image/png;base64,{data}' alt='{html.escape(alt)}'>"
        f"<figcaption>Your agent's evaluations: {html.escape(points)}</figcaption></figure>"
    )


def feedback_html(student: str, rows: list[Result]) -> str:
    """A self-contained feedback page: the score table first, then the messages."""
    esc = html.escape
    total = sum(r.points for r in rows)
    max_total = sum(r.max_points for r in rows)
    lines = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>Feedback for {esc(student)}</title><style>{_STYLE}</style></head><body>",
        f"<h1>Feedback for {esc(student)}</h1>",
        f"<p><strong>Total: {total:g} / {max_total:g}</strong></p>",
        "<table><tr><th>notebook</th><th>exercise</th><th>points</th><th>status</th><th>summary</th></tr>",
    ]
    for i, r in enumerate(rows):
        first = r.message.splitlines()[0] if r.message else ""
        lines.append(
            f"<tr><td>{esc(r.notebook)}</td><td><a href='#m{i}'>{esc(r.exercise)}</a></td>"
            f"<td class='num'>{r.points:g} / {r.max_points:g}</td>"
            f"<td class='{esc(r.status)}'>{esc(r.status)}</td><td>{esc(first[:160])}</td></tr>"
        )
    lines.append("</table><h2>Messages</h2>")
    for i, r in enumerate(rows):
        lines.append(
            f"<h3 id='m{i}'>{esc(r.notebook)} / {esc(r.exercise)}: "
            f"<span class='{esc(r.status)}'>{esc(r.status)}</span></h3>"
            f"<pre>{esc(r.message)}</pre>{_curve_html(r.curve)}"
        )
    lines.append("</body></html>")
    return "\n".join(lines) + "\n"


def format_student(student: str, rows: list[Result]) -> str:
    """Plain-text version of a student's feedback (for ``show``)."""
    total = sum(r.points for r in rows)
    max_total = sum(r.max_points for r in rows)
    width = max([len(f"{r.notebook}/{r.exercise}") for r in rows] + [8])
    out = [f"{student}: {total:g} / {max_total:g}", ""]
    for r in rows:
        out.append(
            f"  {r.notebook + '/' + r.exercise:<{width}}  {r.points:>5g} / {r.max_points:<5g} {r.status}"
        )
    for r in rows:
        if r.status == "passed" and not r.message.startswith("Manual"):
            continue
        out += ["", f"--- {r.notebook}/{r.exercise} ({r.status})", r.message]
    return "\n".join(out)
