"""What the tests do in JupyterLab, in the words of the UI: open a notebook, use the menus,
read what the cells show, move a slider, answer a quiz, read the log console.

Everything goes through clicks and keys, as a student would. The notebook *model* (outputs with
their ``output_type``, cell metadata) is read through ``window.jupyterapp``, which the server
exposes for the tests (``--LabApp.expose_app_in_browser``): the DOM shows an error and a stderr
warning the same way, the model tells them apart.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field

from playwright.sync_api import BrowserContext, Locator, Page

CORRECT = "✅ Correct."
WRONG = "❌ Not quite."
STDERR = '.jp-OutputArea-output[data-mime-type="application/vnd.jupyter.stderr"]'
# Console messages that point at the widget machinery (front-end widget errors).
WIDGET_WORDS = re.compile(r"widget|ipywidgets|jupyter-widgets|\bcomm\b|model not found", re.I)
# How an exception reads in a stderr output or in the log console.
EXCEPTION_TEXT = re.compile(r"Traceback|\b[A-Z]\w*(Error|Exception)\b")

# JavaScript: find the open notebook panel for a path (relative to the server root).
_FIND_PANEL = """
const findPanel = (path) => {
  for (const w of window.jupyterapp.shell.widgets('main')) {
    if (w.context && w.context.path === path && w.content && w.content.model) return w;
  }
  return null;
};
"""

# Summary of every cell of the notebook model: type, metadata, execution count, outputs (no data).
_CELLS_JS = (
    "(path) => {"
    + _FIND_PANEL
    + """
  const panel = findPanel(path);
  if (!panel) return null;
  const cells = [];
  for (const cell of panel.content.model.cells) {
    const json = cell.toJSON();
    const outputs = (json.outputs || []).map(o => ({
      output_type: o.output_type, name: o.name || null, ename: o.ename || null,
      evalue: o.evalue || null,
      text: Array.isArray(o.text) ? o.text.join('') : (o.text || ''),
      plain: o.data && o.data['text/plain'] ? [].concat(o.data['text/plain']).join('') : '',
    }));
    cells.push({type: json.cell_type, source: [].concat(json.source).join(''),
                metadata: json.metadata || {}, execution_count: json.execution_count ?? null,
                outputs});
  }
  return cells;
}"""
)

# True when a "Run All" has finished: kernel idle, nothing queued ([*]), and every non-empty code
# cell has an execution count -- or an error stopped the run (the kernel aborts the rest).
_RUN_FINISHED_JS = (
    "(path) => {"
    + _FIND_PANEL
    + """
  const panel = findPanel(path);
  if (!panel) return false;
  const kernel = panel.sessionContext.session && panel.sessionContext.session.kernel;
  if (!kernel || kernel.status !== 'idle') return false;
  const prompts = [...panel.node.querySelectorAll('.jp-CodeCell .jp-InputPrompt')];
  if (prompts.some(p => p.textContent.includes('*'))) return false;
  let pending = 0, errored = false;
  for (const cell of panel.content.model.cells) {
    if (cell.type !== 'code') continue;
    const json = cell.toJSON();
    if ((json.outputs || []).some(o => o.output_type === 'error')) errored = true;
    if ([].concat(json.source).join('').trim() && json.execution_count == null) pending += 1;
  }
  return pending === 0 || errored;
}"""
)

_IMAGE_DIGEST_JS = """async (img) => {
  const bytes = await (await fetch(img.src)).arrayBuffer();
  const digest = await crypto.subtle.digest('SHA-256', bytes);
  return Array.from(new Uint8Array(digest)).map(b => b.toString(16).padStart(2, '0')).join('');
}"""


@dataclass
class CellError:
    index: int  # 0-based cell index in the notebook
    kind: str  # "error output" or "traceback on stderr"
    text: str

    def __str__(self) -> str:
        return f"cell {self.index} ({self.kind}): {self.text}"


@dataclass
class NotebookPage:
    """One browser tab showing one notebook in JupyterLab."""

    page: Page
    path: str  # relative to the server root, e.g. "notebooks/02_maximum_entropy_rl.ipynb"
    console_errors: list[str] = field(default_factory=list)
    page_errors: list[str] = field(default_factory=list)
    console_all: list[str] = field(default_factory=list)

    @classmethod
    def open(cls, context: BrowserContext, lab, path: str) -> NotebookPage:
        """Open ``path`` in a new tab, in a fresh workspace, and wait until its kernel is idle."""
        page = context.new_page()
        notebook = cls(page, path)
        page.on("console", notebook._on_console)
        page.on("pageerror", lambda err: notebook.page_errors.append(str(err)))
        # ?reset: a fresh workspace holding only this notebook.
        page.goto(lab.url(f"/lab/tree/{path}?token={lab.token}&reset"))
        page.wait_for_selector(".jp-NotebookPanel", timeout=90_000)
        page.wait_for_function("() => !!window.jupyterapp", timeout=60_000)
        page.wait_for_function(
            "(path) => {"
            + _FIND_PANEL
            + """const p = findPanel(path);
               const k = p && p.sessionContext.session && p.sessionContext.session.kernel;
               return !!k && k.status === 'idle'; }""",
            arg=path,
            timeout=120_000,
            polling=250,
        )
        notebook.panel.locator(".jp-Notebook-ExecutionIndicator[data-status='idle']").wait_for()
        return notebook

    def _on_console(self, message) -> None:
        line = f"[{message.type}] {message.text}"
        self.console_all.append(line)
        if message.type == "error":
            self.console_errors.append(message.text)

    @property
    def panel(self) -> Locator:
        return self.page.locator(".jp-NotebookPanel:visible").first

    # -- menus ---------------------------------------------------------------------------
    def menu(self, menu: str, item: str) -> None:
        """Click ``menu`` in the menu bar, then ``item`` in it (exact labels)."""
        self.page.locator(
            ".lm-MenuBar-itemLabel", has_text=re.compile(f"^{re.escape(menu)}$")
        ).click()
        self.page.locator(
            ".lm-Menu-itemLabel:visible", has_text=re.compile(f"^{re.escape(item)}$")
        ).click()

    def hide_left_sidebar(self) -> None:
        """Collapse the file browser, so that the notebook gets the width (for screenshots)."""
        if self.page.locator("#jp-left-stack:visible").count():
            self.page.evaluate(
                "() => window.jupyterapp.commands.execute('application:toggle-left-area')"
            )
            self.page.locator("#jp-left-stack").wait_for(state="hidden")

    # -- running ---------------------------------------------------------------------------
    def clear_and_run_all(self, timeout_s: float) -> float:
        """Edit ▸ Clear Outputs of All Cells, then Run ▸ Run All Cells; wait until it is done.

        Clearing first makes "done" unambiguous: every cell shows a fresh execution count (or an
        error stopped the run). Returns the seconds the run took.
        """
        self.menu("Edit", "Clear Outputs of All Cells")
        self.page.wait_for_function(
            "(path) => {"
            + _FIND_PANEL
            + """const p = findPanel(path);
            return [...p.content.model.cells].every(c => c.type !== 'code'
              || (c.toJSON().outputs.length === 0 && c.toJSON().execution_count == null)); }""",
            arg=self.path,
        )
        start = time.monotonic()
        self.menu("Run", "Run All Cells")
        self.page.wait_for_function(
            _RUN_FINISHED_JS, arg=self.path, timeout=timeout_s * 1000, polling=500
        )
        return time.monotonic() - start

    def cells(self) -> list[dict]:
        cells = self.page.evaluate(_CELLS_JS, self.path)
        assert cells is not None, f"{self.path} is not open in JupyterLab"
        return cells

    def unexecuted_cells(self) -> list[int]:
        return [
            i
            for i, c in enumerate(self.cells())
            if c["type"] == "code" and c["source"].strip() and c["execution_count"] is None
        ]

    def cell_errors(self) -> list[CellError]:
        """Errors the student would see: error outputs, and tracebacks printed to stderr anywhere
        in a cell's output (including inside widgets such as ipywidgets.Output)."""
        errors = []
        for i, cell in enumerate(self.cells()):
            for out in cell["outputs"]:
                if out["output_type"] == "error":
                    errors.append(CellError(i, "error output", f"{out['ename']}: {out['evalue']}"))
        cell_nodes = self.panel.locator(".jp-Notebook .jp-Cell")
        for i in range(cell_nodes.count()):
            for text in cell_nodes.nth(i).locator(STDERR).all_inner_texts():
                if "Traceback" in text and not any(e.index == i for e in errors):
                    errors.append(CellError(i, "traceback on stderr", _last_line(text)))
        return errors

    # -- reading ---------------------------------------------------------------------------
    def cell(self, index: int) -> Locator:
        return self.panel.locator(".jp-Notebook .jp-Cell").nth(index)

    def widget_console_errors(self) -> list[str]:
        """Browser console errors that mention widgets, and uncaught page errors."""
        widget = [m for m in self.console_errors if WIDGET_WORDS.search(m)]
        return widget + [f"uncaught: {e}" for e in self.page_errors]

    def log_console_errors(self, until=None, timeout_s: float = 120) -> list[str]:
        """Exceptions in the log console (View ▸ Show Log Console).

        An exception in a widget callback (a button's on_click, a slider's observer) belongs to
        no cell: JupyterLab's widget manager sends the traceback to the log console.

        ``until(lines)``: read again until it holds, failing after ``timeout_s`` (a positive
        control waits for the errors it caused, which arrive whenever the kernel sends them).
        Without it, one read after a short pause: a check that nothing was logged, which an
        entry later than the pause could only make pass, never fail.
        """
        if not self.page.locator(".jp-LogConsole:visible").count():
            self.menu("View", "Show Log Console")
        console = self.page.locator(".jp-LogConsole:visible").first
        console.wait_for()

        def read() -> list[str]:
            texts = console.locator(".jp-OutputArea-output").all_inner_texts()
            return [_last_line(t) for t in texts if EXCEPTION_TEXT.search(t)]

        if until is None:
            self.page.wait_for_timeout(500)  # let queued log entries render
            return read()
        deadline = time.monotonic() + timeout_s
        while not until(lines := read()):
            if time.monotonic() > deadline:
                raise AssertionError(f"the log console did not show what was expected: {lines}")
            self.page.wait_for_timeout(250)
        return lines

    def diagnostics(self) -> str:
        parts = [f"notebook: {self.path}", "", "browser console:"]
        parts += self.console_all or ["(nothing)"]
        parts += ["", "uncaught page errors:"] + (self.page_errors or ["(none)"])
        try:
            parts += ["", "cell errors:"] + [str(e) for e in self.cell_errors()]
        except Exception as err:
            parts += ["", f"(could not read the cells: {err})"]
        return "\n".join(parts) + "\n"

    def close(self) -> None:
        self.page.close()

    # -- widgets ---------------------------------------------------------------------------
    def slider_box(self, label: re.Pattern) -> Locator | None:
        """The first minisac slider (control + figure) whose label matches ``label``."""
        boxes = self.panel.locator(".minisac-slider-box")
        for i in range(boxes.count()):
            box = boxes.nth(i)
            if label.search(box.locator(".minisac-slider .widget-label").inner_text()):
                return box
        return None

    def image_digest(self, image: Locator) -> str:
        image.wait_for()
        self.page.wait_for_function(
            "(img) => img.complete && img.naturalWidth > 0", arg=image.element_handle()
        )
        return image.evaluate(_IMAGE_DIGEST_JS)

    def move_slider(self, box: Locator) -> tuple[str, str]:
        """Press → (or ← at the right end) on the slider's handle; return (old, new) readouts."""
        handle = box.locator(".minisac-slider .noUi-handle").first
        readout = box.locator(".minisac-slider .widget-readout")
        before = readout.inner_text()
        at_end = handle.get_attribute("aria-valuenow") == handle.get_attribute("aria-valuemax")
        handle.scroll_into_view_if_needed()
        handle.focus()
        self.page.keyboard.press("ArrowLeft" if at_end else "ArrowRight")
        self.page.wait_for_function(
            "([el, old]) => el.textContent !== old", arg=[readout.element_handle(), before]
        )
        return before, readout.inner_text()

    def unclickable_options(self, question: Locator) -> list[str]:
        """Options of a quiz question that a student cannot see or click properly: a radio button
        covered by something else, or option text overflowing into the next option."""
        return question.evaluate(
            """(q) => {
              const problems = [];
              const inputs = [...q.querySelectorAll('input[type=radio]')];
              inputs.forEach((input, i) => {
                const name = 'option ' + String.fromCharCode(65 + i);
                input.scrollIntoView({block: 'center'});
                const r = input.getBoundingClientRect();
                const hit = document.elementFromPoint(r.x + r.width / 2, r.y + r.height / 2);
                if (hit !== input) {
                  const j = inputs.indexOf(hit);
                  const what = j >= 0 ? "option " + String.fromCharCode(65 + j) + "'s radio button"
                    : hit ? '"' + (hit.textContent || hit.tagName).trim().slice(0, 50) + '"' : 'nothing';
                  problems.push(name + ': its radio button is covered by ' + what);
                }
                const label = input.closest('label');
                if (label && label.scrollHeight > label.clientHeight + 2) {
                  problems.push(name + ': its text (' + label.scrollHeight + ' px) overflows its '
                                + label.clientHeight + ' px line into the next option');
                }
              });
              return problems;
            }"""
        )

    def answer(self, question: Locator, option: int, timeout_ms: float = 20_000) -> str:
        """Choose ``option`` (0-based) in a quiz question, press Check, return the feedback."""
        feedback = question.locator(".minisac-quiz-feedback")
        question.locator("input[type=radio]").nth(option).check()
        self.page.evaluate(
            "(el) => { el.dataset.e2eOld = el.textContent; }", feedback.element_handle()
        )
        question.get_by_role("button", name="Check").click()
        # The kernel's reply changes the feedback text (answer different options in a row).
        try:
            self.page.wait_for_function(
                "(el) => el.textContent.trim() && el.textContent !== el.dataset.e2eOld",
                arg=feedback.element_handle(),
                timeout=timeout_ms,
            )
        except Exception as err:
            raise AssertionError(
                f"no quiz feedback {timeout_ms / 1000:g} s after pressing Check "
                f"(option {option}); log console: {self.log_console_errors() or 'empty'}"
            ) from err
        return feedback.inner_text().strip()


def _last_line(text: str) -> str:
    """The line of a traceback that names the exception (or the text, shortened)."""
    lines = [line.strip() for line in text.strip().splitlines() if line.strip()]
    for line in reversed(lines):
        if EXCEPTION_TEXT.search(line) and not line.startswith("File "):
            return line[:300]
    return (lines[-1] if lines else "")[:300]
