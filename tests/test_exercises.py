"""The exercise convention: solutions/ → exercises/ is generated, stubs hold no solution text,
markers are validated, and every check passes on the solution and fails helpfully on the stub."""

from pathlib import Path

import nbformat
import pytest
from notebook_checks import assert_solution_passes_and_stub_fails

from minisac.exercises import BEGIN, END, MarkerError, build_all, build_notebook, strip_solution

ROOT = Path(__file__).resolve().parent.parent
SOLUTIONS = sorted((ROOT / "solutions").glob("*.ipynb"))


def test_exercises_are_up_to_date():
    stale = build_all(check_only=True)
    assert not stale, f"exercises/ is stale, run `python -m minisac.exercises build`: {stale}"


def _solution_lines(cell_source: str) -> list[str]:
    lines, inside = [], False
    for line in cell_source.splitlines():
        if line.strip() == BEGIN:
            inside = True
        elif line.strip() == END:
            inside = False
        elif inside and line.strip() and not line.strip().startswith("#"):
            lines.append(line.strip())
    return lines


@pytest.mark.parametrize("solution", SOLUTIONS, ids=lambda p: p.name)
def test_no_solution_text_survives_in_stub(solution):
    stub = nbformat.read(ROOT / "exercises" / solution.name, as_version=4)
    stub_text = "\n".join(c.source for c in stub.cells)
    assert BEGIN not in stub_text and END not in stub_text
    for cell in nbformat.read(solution, as_version=4).cells:
        for line in _solution_lines(cell.source):
            if len(line) > 12:  # short lines like "return x" may legitimately appear elsewhere
                assert line not in stub_text, f"solution line leaked into the stub: {line!r}"


@pytest.mark.parametrize("solution", SOLUTIONS, ids=lambda p: p.name)
def test_graded_cells_have_stable_tags_and_outputs_are_cleared(solution):
    stub = build_notebook(solution)
    graded = [
        c for c in stub.cells if any(t.startswith("exercise:") for t in c.metadata.get("tags", []))
    ]
    assert graded, "a solution notebook must contain at least one exercise"
    solution_ids = [c.id for c in nbformat.read(solution, as_version=4).cells]
    assert [c.id for c in stub.cells] == solution_ids  # cell ids kept
    for cell in stub.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None


def test_stub_keeps_indentation():
    source = (
        "def f(x):\n    y = 1\n    ### BEGIN SOLUTION\n    return x + y\n    ### END SOLUTION\n"
    )
    stub, regions = strip_solution(source)
    assert regions == 1
    assert stub == "def f(x):\n    y = 1\n    # YOUR CODE HERE\n    raise NotImplementedError()"


@pytest.mark.parametrize(
    ("source", "message"),
    [
        ("### BEGIN SOLUTION\nx = 1\n", "never closed"),
        ("### BEGIN SOLUTION\n### BEGIN SOLUTION\n### END SOLUTION\n", "nested"),
        ("x = 1\n### END SOLUTION\n", "without a matching"),
        ("x = 1  ### BEGIN SOLUTION\n", "alone on its line"),
    ],
)
def test_bad_markers_are_refused_with_file_and_line(source, message, tmp_path):
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(source)])
    path = tmp_path / "bad.ipynb"
    nbformat.write(nb, path)
    with pytest.raises(MarkerError, match=message) as info:
        build_notebook(path)
    assert "bad.ipynb, cell 0, line" in str(info.value)


def test_foundation_checks_pass_on_solution_and_fail_on_stub():
    assert_solution_passes_and_stub_fails(ROOT / "solutions" / "00_soft_backups.ipynb")
