"""A small multiple-choice quiz for the notebooks.

In JupyterLab a :class:`Quiz` shows one block per question: radio buttons, a *Check* button and
a feedback line that explains the chosen option, right or wrong. Without a kernel (a notebook
viewer, a printout) the same cell shows a plain-text and HTML version of the questions, with no
answers revealed. The fallback is a pure function of the questions, so strict nbval sees the
same stored output on every run.

Example::

    quiz = Quiz([
        Question("What does tanh do to a Gaussian sample?",
                 ["Squashes it into (-1, 1)", "Nothing"], answer=0,
                 explanations=["Right: tanh maps the real line onto (-1, 1).",
                               "It does: tanh is not the identity."]),
    ], title="Stage 1")
    quiz.show()
    print(quiz.check(0, 1))   # the feedback a student choosing option 1 would see

The course's question bank (``minisac/questions/*.toml``: multiple-choice questions with an id,
a topic area and a notebook, and explanatory questions with a model answer and a rubric) is
read by :func:`load_bank`; :func:`bank_quiz` makes a notebook's quiz from it::

    bank_quiz("00b", title="Notebook 00b quiz", shuffle=0).show()
"""

from __future__ import annotations

import html
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cache
from importlib import resources

__all__ = [
    "Question",
    "Quiz",
    "Area",
    "RubricPoint",
    "Explanatory",
    "Bank",
    "load_bank",
    "bank_questions",
    "bank_quiz",
    "sample_bank",
]

CORRECT = "✅ Correct."
WRONG = "❌ Not quite."


@dataclass(frozen=True)
class Question:
    """One multiple-choice question with an explanation for every option."""

    prompt: str
    options: Sequence[str]
    answer: int
    explanations: Sequence[str]
    # Set for questions of the bank (minisac/questions): a unique id, the topic area, the notebook.
    id: str = ""
    area: str = ""
    notebook: str = ""

    def __post_init__(self) -> None:
        if len(self.options) < 2:
            raise ValueError(f"a question needs at least two options: {self.prompt!r}")
        if len(self.explanations) != len(self.options):
            raise ValueError(
                f"give one explanation per option ({len(self.options)} options, "
                f"{len(self.explanations)} explanations) for {self.prompt!r}"
            )
        if not 0 <= self.answer < len(self.options):
            raise ValueError(f"answer index {self.answer} is not an option of {self.prompt!r}")

    def shuffled(self, rng) -> Question:
        """The same question with its options in a random order (``rng``: numpy Generator)."""
        order = [int(i) for i in rng.permutation(len(self.options))]
        return replace(
            self,
            options=[self.options[i] for i in order],
            answer=order.index(self.answer),
            explanations=[self.explanations[i] for i in order],
        )

    def feedback(self, choice: int) -> str:
        """The text shown after choosing option ``choice`` (0-based)."""
        if not 0 <= choice < len(self.options):
            raise ValueError(f"choice must be 0..{len(self.options) - 1}; got {choice}")
        verdict = CORRECT if choice == self.answer else WRONG
        return f"{verdict} {self.explanations[choice]}"


_LETTERS = "ABCDEFGHIJ"
# ipywidgets gives every radio option a one-line, fixed-height label: a long option wraps onto
# the next one and hides its radio button. Let the quiz's options grow with their text.
_QUIZ_CSS = (
    "<style>"
    ".minisac-quiz .widget-radio-box label {height: auto; line-height: 1.4; white-space: normal;"
    " display: flex; align-items: flex-start; margin: 3px 0;}"
    ".minisac-quiz .widget-radio-box input {order: -1; flex: none; float: none; margin-top: 0.2em;}"
    ".minisac-quiz .minisac-quiz-feedback .widget-html-content {line-height: 1.4;}"
    "</style>"
)


class Quiz:
    """A list of questions shown as widgets in JupyterLab, with a static fallback."""

    def __init__(
        self, questions: Sequence[Question], title: str = "Quiz", shuffle: int | None = None
    ) -> None:
        """``shuffle``: a seed to put each question's options in a fixed random order (so that
        questions written with the right answer first do not all have answer A)."""
        if not questions:
            raise ValueError("a quiz needs at least one question")
        self.questions = list(questions)
        if shuffle is not None:
            import numpy as np

            rng = np.random.default_rng(shuffle)
            self.questions = [q.shuffled(rng) for q in self.questions]
        self.title = title

    def check(self, index: int, choice: int) -> str:
        """Feedback for answering question ``index`` with option ``choice`` (both 0-based)."""
        return self.questions[index].feedback(choice)

    # -- static fallback ------------------------------------------------------------------
    def __repr__(self) -> str:
        lines = [self.title, "=" * len(self.title)]
        for n, q in enumerate(self.questions, start=1):
            lines.append(f"{n}. {q.prompt}")
            lines.extend(f"   {_LETTERS[i]}) {opt}" for i, opt in enumerate(q.options))
        lines.append("(Run this cell in JupyterLab to answer and get feedback.)")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        parts = [f'<div class="minisac-quiz-static"><h4>{html.escape(self.title)}</h4><ol>']
        for q in self.questions:
            items = "".join(f"<li>{html.escape(o)}</li>" for o in q.options)
            parts.append(f'<li>{html.escape(q.prompt)}<ol type="A">{items}</ol></li>')
        parts.append(
            "</ol><p><em>Run this cell in JupyterLab to answer and get feedback.</em></p></div>"
        )
        return "".join(parts)

    # -- widgets --------------------------------------------------------------------------
    def widget(self):
        """The interactive quiz as one ipywidgets ``VBox``."""
        import ipywidgets as w

        blocks = [w.HTML(f"<h4>{html.escape(self.title)}</h4>{_QUIZ_CSS}")]
        for n, q in enumerate(self.questions):
            blocks.append(self._question_widget(w, n, q))
        box = w.VBox(blocks)
        box.add_class("minisac-quiz")
        return box

    def _question_widget(self, w, n: int, q: Question):
        prompt = w.HTML(f"<b>{n + 1}. {html.escape(q.prompt)}</b>")
        choices = w.RadioButtons(
            options=[(f"{_LETTERS[i]}) {o}", i) for i, o in enumerate(q.options)],
            value=None,
            layout=w.Layout(width="auto"),
        )
        button = w.Button(description="Check", button_style="primary")
        feedback = w.HTML("")
        feedback.add_class("minisac-quiz-feedback")

        def on_click(_):
            if choices.value is None:
                feedback.value = "Choose an option first."
            else:
                feedback.value = html.escape(q.feedback(choices.value))

        button.on_click(on_click)
        block = w.VBox([prompt, choices, button, feedback])
        block.add_class("minisac-quiz-question")
        return block

    def show(self):
        """Display the quiz: widgets in a live kernel, with the text/HTML fallback stored beside."""
        from IPython.display import display

        try:
            widget = self.widget()
        except ImportError:  # no ipywidgets: the static version is all there is
            display(self)
            return None
        bundle = widget._repr_mimebundle_() if hasattr(widget, "_repr_mimebundle_") else {}
        bundle = dict(bundle or {})
        bundle["text/plain"] = repr(self)
        bundle["text/html"] = self._repr_html_()
        display(bundle, raw=True)
        return None


# -- the question bank --------------------------------------------------------------------


@dataclass(frozen=True)
class Area:
    """A topic area. ``mc_004`` and ``explanatory_004``: the numbers of the reference question
    bank's (seeds/004) multiple-choice and explanatory questions on it; both empty for an area
    that only this course has."""

    id: str
    title: str
    mc_004: tuple[int, ...] = ()
    explanatory_004: tuple[int, ...] = ()


@dataclass(frozen=True)
class RubricPoint:
    """One point of a rubric: what an answer must say to earn ``points``."""

    points: float
    text: str


@dataclass(frozen=True)
class Explanatory:
    """A question answered in prose and graded by hand against a model answer and a rubric."""

    id: str
    area: str
    notebook: str
    prompt: str
    model_answer: str
    rubric: tuple[RubricPoint, ...]

    @property
    def max_points(self) -> float:
        return float(sum(p.points for p in self.rubric))


@dataclass(frozen=True)
class Bank:
    """Everything in ``minisac/questions``: areas by id, multiple-choice and explanatory questions."""

    areas: dict[str, Area]
    questions: tuple[Question, ...]
    explanatory: tuple[Explanatory, ...]


def _read_toml(name: str) -> dict:
    return tomllib.loads(resources.files("minisac.questions").joinpath(name).read_text("utf-8"))


@cache
def load_bank() -> Bank:
    """Read and check the question bank (cached). ``areas.toml`` lists the topic areas; every
    other ``*.toml`` file holds ``[[question]]`` and ``[[explanatory]]`` tables, with a file-level
    ``notebook`` that a question may override."""
    folder = resources.files("minisac.questions")
    areas = {
        row["id"]: Area(
            row["id"],
            row["title"],
            tuple(row.get("mc_004", ())),
            tuple(row.get("explanatory_004", ())),
        )
        for row in _read_toml("areas.toml")["area"]
    }
    questions: list[Question] = []
    explanatory: list[Explanatory] = []
    seen: set[str] = set()
    names = sorted(p.name for p in folder.iterdir() if p.name.endswith(".toml"))
    for name in names:
        if name == "areas.toml":
            continue
        data = _read_toml(name)
        default_notebook = data.get("notebook", "")
        for kind, rows in (
            ("question", data.get("question", [])),
            ("explanatory", data.get("explanatory", [])),
        ):
            for row in rows:
                qid = row.get("id", "")
                where = f"{name}: {kind} {qid!r}"
                if not qid or qid in seen:
                    raise ValueError(f"{where}: every question needs a unique id")
                seen.add(qid)
                if row.get("area") not in areas:
                    raise ValueError(f"{where}: unknown area {row.get('area')!r}")
                notebook = row.get("notebook", default_notebook)
                if kind == "question":
                    questions.append(
                        Question(
                            row["prompt"],
                            list(row["options"]),
                            int(row["answer"]),
                            list(row["explanations"]),
                            id=qid,
                            area=row["area"],
                            notebook=notebook,
                        )
                    )
                else:
                    rubric = tuple(RubricPoint(float(p), t) for p, t in row["rubric"])
                    if not rubric or not row.get("model_answer", "").strip():
                        raise ValueError(f"{where}: needs a model_answer and a rubric")
                    explanatory.append(
                        Explanatory(
                            qid,
                            row["area"],
                            notebook,
                            row["prompt"],
                            row["model_answer"].strip(),
                            rubric,
                        )
                    )
    return Bank(areas, tuple(questions), tuple(explanatory))


def bank_questions(
    notebook: str | None = None, area: str | None = None, ids: Sequence[str] | None = None
) -> list[Question]:
    """The bank's multiple-choice questions of one notebook and/or area, in bank order, or the
    ones named by ``ids`` in that order."""
    bank = load_bank()
    if ids is not None:
        by_id = {q.id: q for q in bank.questions}
        missing = [i for i in ids if i not in by_id]
        if missing:
            raise KeyError(f"no such questions in the bank: {missing}")
        return [by_id[i] for i in ids]
    return [
        q
        for q in bank.questions
        if (notebook is None or q.notebook == notebook) and (area is None or q.area == area)
    ]


def bank_quiz(
    notebook: str | None = None,
    title: str = "Quiz",
    shuffle: int | None = 0,
    ids: Sequence[str] | None = None,
    area: str | None = None,
) -> Quiz:
    """A :class:`Quiz` of the bank's questions (see :func:`bank_questions`). The bank writes the
    right answer first; ``shuffle`` (a seed, default 0) puts the options in a fixed random order."""
    return Quiz(bank_questions(notebook, area, ids), title=title, shuffle=shuffle)


def sample_bank(per_notebook: int, seed: int) -> list[Question]:
    """``per_notebook`` questions drawn without replacement from each notebook's questions (all
    of them where a notebook has fewer), notebooks in course order, with a fixed seed."""
    import numpy as np

    rng = np.random.default_rng(seed)
    picked: list[Question] = []
    notebooks = sorted({q.notebook for q in load_bank().questions})
    for nb in notebooks:
        pool = bank_questions(notebook=nb)
        take = sorted(rng.choice(len(pool), size=min(per_notebook, len(pool)), replace=False))
        picked.extend(pool[int(i)] for i in take)
    return picked
