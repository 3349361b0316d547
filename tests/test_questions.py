"""The question bank (minisac/questions): counts, coverage of the reference bank's topic areas,
well-formed questions, and the release of the explanatory questions for grading by hand."""

import csv
import re
from collections import Counter
from pathlib import Path

import pytest

from minisac.questions.__main__ import main as release_main
from minisac.quiz import Question, Quiz, bank_questions, bank_quiz, load_bank, sample_bank

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = {p.name.split("_")[0] for p in (ROOT / "notebooks").glob("[0-9]*_*.py")}


@pytest.fixture(scope="module")
def bank():
    return load_bank()


def test_counts(bank):
    assert len(bank.questions) >= 100
    assert len(bank.explanatory) >= 25


def test_ids_are_unique(bank):
    ids = [q.id for q in bank.questions] + [e.id for e in bank.explanatory]
    assert len(ids) == len(set(ids)), [i for i, n in Counter(ids).items() if n > 1]


def test_every_reference_question_has_an_area():
    """The areas' 004 lists cover the reference bank: MC 1-75 (76-80 have no questions there),
    explanatory 1-25, each number once."""
    areas = load_bank().areas.values()
    mc = [n for a in areas for n in a.mc_004]
    explanatory = [n for a in areas for n in a.explanatory_004]
    assert sorted(mc) == list(range(1, 76))
    assert sorted(explanatory) == list(range(1, 26))


def test_every_area_has_questions(bank):
    mc_areas = Counter(q.area for q in bank.questions)
    for area in bank.areas.values():
        assert mc_areas[area.id] >= 2, f"area {area.id!r} has {mc_areas[area.id]} questions"
        if area.explanatory_004:
            assert any(e.area == area.id for e in bank.explanatory), area.id


@pytest.mark.parametrize(
    "area",
    ["pdl", "trpo", "importance-sampling", "advantage", "reward-to-go", "value-network"],
)
def test_areas_the_course_lacked_are_covered(bank, area):
    assert sum(q.area == area for q in bank.questions) >= 3
    assert any(e.area == area for e in bank.explanatory)


def test_every_option_has_an_explanation(bank):
    for q in bank.questions:
        assert isinstance(q, Question) and q.area in bank.areas
        assert len(q.options) >= 3, q.id
        assert len(q.explanations) == len(q.options), q.id
        assert all(text.strip() for text in q.options), q.id
        assert all(len(text.strip()) > 10 for text in q.explanations), q.id
        assert len(set(q.options)) == len(q.options), q.id
        assert q.explanations[q.answer].startswith("Right"), q.id


def test_every_question_belongs_to_a_notebook(bank):
    for q in list(bank.questions) + list(bank.explanatory):
        assert q.notebook in NOTEBOOKS, (q.id, q.notebook)


def test_explanatory_questions_have_a_model_answer_and_a_rubric(bank):
    for e in bank.explanatory:
        assert len(e.model_answer.split()) >= 60, e.id
        assert len(e.rubric) >= 3, e.id
        assert all(p.points > 0 and p.text.strip() for p in e.rubric), e.id
        assert e.max_points == sum(p.points for p in e.rubric)


def test_bank_quiz_and_sampling():
    quiz = bank_quiz("00b", title="t")
    assert isinstance(quiz, Quiz) and len(quiz.questions) == len(bank_questions("00b"))
    # Shuffled options keep the metadata and the right answer.
    original = {q.id: q for q in bank_questions("00b")}
    for q in quiz.questions:
        assert q.options[q.answer] == original[q.id].options[original[q.id].answer]
    picked = sample_bank(2, seed=0)
    assert {q.notebook for q in picked} == {q.notebook for q in load_bank().questions}
    assert picked == sample_bank(2, seed=0)
    with pytest.raises(KeyError, match="no such"):
        bank_questions(ids=["not-a-question"])


def test_release_writes_sheets_and_an_overrides_template(tmp_path):
    assert release_main(["--out", str(tmp_path)]) == 0
    questions = (tmp_path / "explanatory_questions.md").read_text(encoding="utf-8")
    answers = (tmp_path / "explanatory_answers.md").read_text(encoding="utf-8")
    bank = load_bank()
    for e in bank.explanatory:
        assert e.id in questions and e.id in answers
        assert e.model_answer.split()[0] in answers
    # The students' sheet gives no model answers away.
    assert "Model answer" not in questions and "Model answer" in answers
    with open(tmp_path / "overrides_template.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert {"student", "notebook", "exercise", "points", "comment"} <= set(rows[0])
    assert [r["exercise"] for r in rows] == [e.id for e in bank.explanatory]
    assert all(r["notebook"] == "explanatory" and r["points"] == "" for r in rows)
    assert re.search(r"max \d+ points", answers)
