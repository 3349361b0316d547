"""The course in a real browser: every notebook runs clean in JupyterLab, the α sliders redraw
their figures, the quizzes answer, and an exercise stub's check explains what to do.

Each notebook is opened and run once (a module-scoped fixture per notebook); the tests after the
run look at what that run left on the page, in order: cells, slider, quiz, then the consoles
(last, so that they also see anything the slider and quiz interactions logged).
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import pytest
from e2e_config import (
    BROKEN_MESSAGE,
    BROKEN_NOTEBOOK,
    DEMO_NOTEBOOK,
    GALLERY,
    REPO,
    RUN_SECONDS,
    gallery_enabled,
    run_timeout_s,
    save_failure_artifacts,
)

pytestmark = pytest.mark.e2e

ALPHA_LABEL = re.compile(r"alpha|α", re.I)
NOT_IMPLEMENTED = "not implemented yet"
# Notebooks whose α slider the issue asks for: their slider tests fail, not skip, without one.
SLIDER_REQUIRED = ("01_", "02_")
# The gallery (docs/gallery.md): which notebook gives which picture.
GALLERY_NOTEBOOK = "notebooks/02_maximum_entropy_rl.ipynb"
GALLERY_SETUP = "notebooks/00_setup_check.ipynb"
GALLERY_EXERCISE = "exercises/00_soft_backups.ipynb"


def _rel(path: Path) -> str:
    return path.relative_to(REPO).as_posix()


COURSE_NOTEBOOKS = sorted(_rel(p) for p in (REPO / "notebooks").glob("*.ipynb"))
EXERCISES = sorted(_rel(p) for p in (REPO / "exercises").glob("*.ipynb"))
NOTEBOOKS = COURSE_NOTEBOOKS + [DEMO_NOTEBOOK]


def _code(path: str) -> str:
    if path == DEMO_NOTEBOOK:
        return "slider( Quiz("  # written by conftest.write_demo_notebook: one of each
    cells = json.loads((REPO / path).read_text(encoding="utf-8"))["cells"]
    return "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")


SLIDER_NOTEBOOKS = [
    p for p in NOTEBOOKS if "slider(" in _code(p) or Path(p).name.startswith(SLIDER_REQUIRED)
]
QUIZ_NOTEBOOKS = [p for p in NOTEBOOKS if "Quiz(" in _code(p)]


def _id(path: str) -> str:
    return {DEMO_NOTEBOOK: "widget_demo", BROKEN_NOTEBOOK: "broken_callbacks"}.get(
        path, Path(path).stem
    )


def gallery_shot(notebook, name: str, target=None, above: int = 0) -> None:
    """Save docs/gallery/<name>.png (only with MINISAC_GALLERY=1): the JupyterLab window with
    ``target`` at the top of the notebook, ``above`` pixels of what precedes it still in view."""
    if not gallery_enabled():
        return
    GALLERY.mkdir(parents=True, exist_ok=True)
    notebook.hide_left_sidebar()
    if target is not None:
        target.evaluate(
            """(el, above) => {
              el.scrollIntoView({block: 'start'});
              let box = el.parentElement;
              while (box && box.scrollHeight <= box.clientHeight + 1) box = box.parentElement;
              if (box) box.scrollTop = Math.max(0, box.scrollTop - above);
            }""",
            above,
        )
    notebook.page.mouse.move(0, 0)  # no hover highlight in the picture
    notebook.page.wait_for_timeout(300)
    notebook.page.screenshot(path=str(GALLERY / f"{name}.png"))


@pytest.fixture(scope="module")
def ran(request, lab, browser_context):
    """The notebook ``request.param``, opened in JupyterLab and run with Run ▸ Run All Cells."""
    from lab_ui import NotebookPage

    path = request.param
    notebook = NotebookPage.open(browser_context, lab, path)
    try:
        RUN_SECONDS[path] = notebook.clear_and_run_all(timeout_s=run_timeout_s())
    except Exception:
        save_failure_artifacts(notebook, f"{path}-run-all")
        notebook.close()
        lab.shut_down_sessions()
        raise
    yield notebook
    notebook.close()
    lab.shut_down_sessions()


@pytest.mark.parametrize("ran", NOTEBOOKS, ids=_id, indirect=True)
def test_every_cell_runs_without_error(ran):
    errors = ran.cell_errors()
    assert not errors, f"{ran.path} shows errors after Run All:\n" + "\n".join(map(str, errors))
    unexecuted = ran.unexecuted_cells()
    assert not unexecuted, f"{ran.path}: Run All left code cells {unexecuted} unexecuted"
    if ran.path == GALLERY_SETUP:
        gallery_shot(
            ran, "00-setup-check", ran.panel.locator(".jp-OutputArea-output img").last, 260
        )


@pytest.mark.parametrize("ran", SLIDER_NOTEBOOKS, ids=_id, indirect=True)
def test_alpha_slider_redraws_the_figure(ran):
    box = ran.slider_box(ALPHA_LABEL)
    assert box is not None, f"{ran.path} shows no minisac slider labelled alpha/α after Run All"
    figure = box.locator(".minisac-slider-figure")
    before = ran.image_digest(figure)
    old, new = ran.move_slider(box)
    # The kernel re-renders the figure and sends the new PNG back: poll the image's bytes. The
    # redraw takes about a second here; 120 s is only against a hang (see docs/test-timing.md).
    deadline = time.monotonic() + 120
    while (after := ran.image_digest(figure)) == before and time.monotonic() < deadline:
        ran.page.wait_for_timeout(250)
    assert after != before, (
        f"alpha {old} -> {new}: the figure did not change within 120 s; "
        f"log console: {ran.log_console_errors() or 'empty'}"
    )
    if ran.path == GALLERY_NOTEBOOK:
        gallery_shot(ran, "02-alpha-slider", box, 70)


@pytest.mark.parametrize("ran", QUIZ_NOTEBOOKS, ids=_id, indirect=True)
def test_quiz_feedback_for_right_and_wrong_answers(ran):
    from lab_ui import CORRECT, WRONG

    quiz = ran.panel.locator(".minisac-quiz").first
    quiz.wait_for()
    questions = quiz.locator(".minisac-quiz-question")
    for q in range(questions.count()):
        problems = ran.unclickable_options(questions.nth(q))
        assert not problems, f"quiz question {q + 1} in {ran.path}:\n" + "\n".join(problems)
    first = questions.first
    n_options = first.locator("input[type=radio]").count()
    assert n_options >= 2, "a quiz question needs at least two options"
    # Every option of question 1: exactly one is right, and each answer explains itself.
    feedback = [ran.answer(first, i) for i in range(n_options)]
    for i, text in enumerate(feedback):
        assert text.startswith((CORRECT, WRONG)), f"option {i}: unexpected feedback {text!r}"
        assert len(text) > len(CORRECT) + 3, f"option {i}: feedback without explanation {text!r}"
    right = [i for i, text in enumerate(feedback) if text.startswith(CORRECT)]
    assert len(right) == 1, f"question 1 should have one right option, got {right}: {feedback}"
    wrong = next(i for i in range(n_options) if i not in right)
    assert ran.answer(first, right[0]).startswith(CORRECT)  # back to the right one, for the record
    # A second question (if any) answered wrong, so that the picture shows both kinds.
    if questions.count() > 1:
        second = questions.nth(1)
        text = ran.answer(second, 0)
        if text.startswith(CORRECT):
            text = ran.answer(second, 1)
        assert text.startswith(WRONG), f"question 2: expected {WRONG!r}, got {text!r}"
    else:
        assert ran.answer(first, wrong).startswith(WRONG)
    if ran.path == GALLERY_NOTEBOOK:
        gallery_shot(ran, "02-quiz", quiz, 40)


@pytest.mark.parametrize("ran", NOTEBOOKS, ids=_id, indirect=True)
def test_no_widget_errors_in_the_consoles(ran):
    """Runs after the slider and quiz tests of the same notebook: sees what they caused too."""
    browser = ran.widget_console_errors()
    assert not browser, f"{ran.path}: the browser console logged widget errors:\n" + "\n".join(
        browser
    )
    kernel = ran.log_console_errors()
    assert not kernel, (
        f"{ran.path}: exceptions in the log console (a widget callback raised?):\n"
        + "\n".join(kernel)
    )


@pytest.mark.parametrize("ran", EXERCISES, ids=_id, indirect=True)
def test_exercise_stub_check_says_what_to_do(ran):
    cells = ran.cells()
    checks = [i for i, c in enumerate(cells) if "check" in c["metadata"].get("minisac", {})]
    assert checks, f"{ran.path} has no check cell (metadata minisac.check)"
    first = checks[0]
    output = ran.cell(first).locator(".jp-OutputArea").inner_text()
    assert NOT_IMPLEMENTED in output and "Fill in the cell above" in output, (
        f"{ran.path}: the check in cell {first} should say {NOT_IMPLEMENTED!r}; it shows:\n"
        f"{output[-800:]}"
    )
    # The stub's check is the only thing that fails: no import errors, no crash of the check.
    others = [e for e in ran.cell_errors() if e.index != first]
    assert not others, "other errors:\n" + "\n".join(map(str, others))
    stub_errors = [o for o in cells[first]["outputs"] if o["output_type"] == "error"]
    assert [o["ename"] for o in stub_errors] == ["NotImplementedYet"], stub_errors
    if ran.path == GALLERY_EXERCISE:
        gallery_shot(ran, "exercise-check", ran.cell(first - 1), 10)
    assert not ran.widget_console_errors()


@pytest.mark.parametrize("ran", [BROKEN_NOTEBOOK], ids=_id, indirect=True)
def test_the_suite_catches_raising_widget_callbacks(ran):
    """Positive control: a quiz and a slider whose callbacks raise must fail the checks above."""
    assert not ran.cell_errors(), "the broken callbacks must not raise while the cells run"
    box = ran.slider_box(ALPHA_LABEL)
    figure = box.locator(".minisac-slider-figure")
    before = ran.image_digest(figure)
    ran.move_slider(box)
    with pytest.raises(AssertionError, match="no quiz feedback"):
        ran.answer(ran.panel.locator(".minisac-quiz-question").first, 0, timeout_ms=5_000)
    assert ran.image_digest(figure) == before, "the slider's draw raised: no new figure"
    expected = [f"{BROKEN_MESSAGE} (quiz)", f"{BROKEN_MESSAGE} (slider)"]

    def both_caught(lines: list[str]) -> bool:  # the kernel sends them when it gets to them
        return all(any(message in line for line in lines) for message in expected)

    assert both_caught(ran.log_console_errors(until=both_caught))
