"""Claims of notebooks/07_review_quiz: its explanations quote what the other notebooks measured,
and its last quiz samples every notebook."""

import json
import re
from pathlib import Path

from minisac.quiz import sample_bank

ROOT = Path(__file__).resolve().parents[1]
NB07 = (ROOT / "notebooks" / "07_review_quiz.py").read_text(encoding="utf-8")


def _stored_text(name: str) -> str:
    cells = json.loads((ROOT / "notebooks" / name).read_text(encoding="utf-8"))["cells"]
    return "".join(
        "".join(out.get("text", ""))
        for c in cells
        if c["cell_type"] == "code"
        for out in c.get("outputs", [])
    )


def test_q1_quotes_notebook_01s_measured_variances():
    row = re.search(
        r"^score function\s+([\d.]+)\s+([\d.]+)$", _stored_text("01_gaussian_policies.ipynb"), re.M
    )
    d1, d64 = row.groups()
    assert f"from {d1} at d = 1 to {d64} at d = 64" in NB07
    assert 64 * 4 < float(d64) / float(d1) < 64**2  # "faster than linear growth"
    assert round(float(d64) / float(d1), -2) == 1200 and "about 1 200" in NB07
    assert "linearly with d" not in NB07 and "sum of d independent terms" not in NB07


def test_the_last_quiz_samples_every_notebook_with_questions():
    notebooks = sorted(
        p.name.split("_")[0]
        for p in (ROOT / "notebooks").glob("[0-9]*_*.py")
        if not p.name.startswith("00_") and p.name < "07"  # the notebooks before the review
    )
    assert "sample_bank(per_notebook=2, seed=7)" in NB07
    assert sorted({q.notebook for q in sample_bank(2, seed=7)}) == notebooks
