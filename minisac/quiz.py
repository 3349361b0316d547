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
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["Question", "Quiz"]

CORRECT = "✅ Correct."
WRONG = "❌ Not quite."


@dataclass(frozen=True)
class Question:
    """One multiple-choice question with an explanation for every option."""

    prompt: str
    options: Sequence[str]
    answer: int
    explanations: Sequence[str]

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
        return Question(
            self.prompt,
            [self.options[i] for i in order],
            order.index(self.answer),
            [self.explanations[i] for i in order],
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
