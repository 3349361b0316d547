"""The claims ledger, docs/claims.toml: every checkable claim of the course names its evidence.

CONTRIBUTING.md (Claims) states the rules; this test enforces what a machine can check:

1. Every entry has an ``id`` (unique), a ``file`` and a ``snippet`` quoted from that file, a
   ``says`` (the claim in a sentence) and ``evidence`` of one of three kinds:

   * ``assert``: ``notebook`` (an .ipynb), ``code`` (a substring of an ``assert`` statement of
     one of its code cells) and ``tolerance`` (what the assert holds the claim to);
   * ``test``: ``test = "tests/file.py::test_name"``, a test function defined in that file;
   * ``citation``: either ``paper`` with ``locator`` (a section, equation, figure, table, theorem
     or appendix), or ``library`` with ``version`` and ``path`` (the file read).
2. The snippet is still in its file (whitespace and, in .py and .toml files, comment markers
   aside), so a claim that was edited away or reworded fails until its entry follows it.
3. **The number rule.** A number in a markdown cell of a course notebook that could be a result
   of this project is accounted for: it appears in the source of a code cell of the notebook (a
   setting), in the stored outputs of a code cell of its section (from one ``##`` heading to
   the next) or within ``WINDOW`` cells of it, or in the ``snippet`` or ``numbers`` of a ledger
   entry for that notebook (whose evidence then backs it). A percentage is also accounted for by
   a printed fraction that rounds to it (55 % by 0.548). "Could be a result" means: written with
   a decimal point (``0.75``), as a percentage (``55%``), or with a sign and at least two digits
   (``−1200``). Exempt: headings (section numbers), numbers inside ``$...$`` mathematics (an
   equation, a parameter in a formula) unless the mathematics is a bare number such as
   ``$-1600$``, inline code, arXiv identifiers and references such as "section 1.6". Integers
   without a sign (step counts, seeds, sizes) are not checked: the rule would drown in
   settings. The rule is a net for numbers, not a proof of a sentence: a claim without a number
   ("X helps") is found by review (CONTRIBUTING.md).
"""

from __future__ import annotations

import ast
import json
import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LEDGER = ROOT / "docs" / "claims.toml"
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
WINDOW = 3  # code cells this many cells before or after a markdown cell count as its outputs

KINDS = {"assert", "test", "citation"}
LOCATOR = re.compile(
    r"\b(section|sec\.|§|eq\.|eqs\.|equation|fig\.|figure|table|theorem|lemma|appendix"
    r"|algorithm|proposition|corollary|chapter|page|p\.)",
    re.IGNORECASE,
)

MATH = re.compile(r"\$\$.*?\$\$|\$[^$\n]*\$", re.DOTALL)
BARE_NUMBER_MATH = re.compile(r"^\$\s*[-−+]?\s*\d[\d.,]*\s*\$$")
INLINE_CODE = re.compile(r"`[^`]*`")
NUMBER = re.compile(r"(?<![\w.,])[-−]?\d+(?:,\d{3})*(?:\.\d+)?(?:\s?%)?(?![\w.]\d)")
REFERENCE = re.compile(
    r"(section|sections|§|notebook|notebooks|theorem|eq\.|equation|figure|fig\.|table|version"
    r"|lemma|chapter|arxiv:|v|and|step)\s*$",
    re.IGNORECASE,
)


def load_ledger() -> list[dict]:
    return tomllib.loads(LEDGER.read_text(encoding="utf-8"))["claim"]


def normalise(text: str) -> str:
    """Collapse whitespace and unify minus signs and quotes, for substring comparisons."""
    text = text.replace("−", "-").replace("’", "'").replace("“", '"').replace("”", '"')
    return " ".join(text.split())


def file_text(path: Path) -> str:
    """The text a snippet is looked for in: cell sources of a notebook, else the file itself
    with the comment markers of .py and .toml files removed (so a snippet may span lines)."""
    if path.suffix == ".ipynb":
        cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
        return "\n".join("".join(c["source"]) for c in cells)
    lines = path.read_text(encoding="utf-8").splitlines()
    if path.suffix in {".py", ".toml"}:
        lines = [re.sub(r"^\s*#\s?", "", line) for line in lines]
    return "\n".join(lines)


def assert_sources(notebook: Path) -> list[str]:
    """The source of every assert statement in the notebook's code cells, whitespace-normalised."""
    found = []
    for cell in json.loads(notebook.read_text(encoding="utf-8"))["cells"]:
        if cell["cell_type"] != "code":
            continue
        source = "".join(cell["source"])
        code = "\n".join(
            "" if line.lstrip().startswith(("%", "!")) else line for line in source.splitlines()
        )
        for node in ast.walk(ast.parse(code)):
            if isinstance(node, ast.Assert):
                found.append(normalise(ast.get_source_segment(code, node) or ""))
    return found


def defined_tests(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and node.name.startswith("test"):
            names.add(node.name)
    return names


def evidence_problems(entry: dict) -> list[str]:
    """What is missing from an entry's evidence, as sentences; empty when it is complete."""
    evidence = entry.get("evidence") or {}
    kind = evidence.get("kind")
    if kind not in KINDS:
        return [f"evidence kind {kind!r} is not one of {sorted(KINDS)}"]
    if kind == "assert":
        notebook = ROOT / evidence.get("notebook", "")
        if notebook.suffix != ".ipynb" or not notebook.is_file():
            return [f"assert evidence names no existing .ipynb: {evidence.get('notebook')!r}"]
        if not str(evidence.get("tolerance", "")).strip():
            return ["assert evidence states no tolerance"]
        code = normalise(evidence.get("code", ""))
        if not code or not any(code in a for a in assert_sources(notebook)):
            return [f"no assert in {notebook.name} contains {evidence.get('code')!r}"]
    elif kind == "test":
        file, _, name = str(evidence.get("test", "")).partition("::")
        path = ROOT / file
        if not (file.startswith("tests/") and path.is_file() and name):
            return [f"test evidence {evidence.get('test')!r} is not tests/FILE.py::test_name"]
        if name not in defined_tests(path):
            return [f"{file} defines no test function {name!r}"]
    else:
        if "paper" in evidence:
            if not LOCATOR.search(str(evidence.get("locator", ""))):
                return ["a paper citation needs a locator: section, equation, figure, table..."]
        elif "library" in evidence:
            if not (str(evidence.get("version", "")).strip() and evidence.get("path")):
                return ["a library citation needs its version and the path of the file read"]
        else:
            return ["a citation names neither a paper nor a library"]
    return []


def markdown_numbers(source: str) -> list[tuple[str, str]]:
    """(number, context) for each number of ``source`` (a markdown cell) the number rule checks."""
    lines = [line for line in source.splitlines() if not line.lstrip().startswith("#")]
    text = "\n".join(lines)
    text = MATH.sub(
        lambda m: m.group(0).strip("$") if BARE_NUMBER_MATH.match(m.group(0)) else " ", text
    )
    text = INLINE_CODE.sub(" ", text)
    found = []
    for m in NUMBER.finditer(text):
        token = m.group(0)
        plain = token.replace("−", "-").replace(",", "")
        checked = "." in plain or plain.endswith("%") or (plain.startswith("-") and len(plain) >= 3)
        if not checked or REFERENCE.search(text[max(0, m.start() - 12) : m.start()]):
            continue
        found.append((token, " ".join(text[max(0, m.start() - 60) : m.end() + 20].split())))
    return found


def percent_printed(percent: float, text: str) -> bool:
    """Whether ``text`` prints a fraction in [0, 1] that rounds to ``percent`` %."""
    fractions = (float(m) for m in re.findall(r"(?<![\d.])[01]\.\d+", text))
    return any(round(100 * f) == round(percent) for f in fractions if f <= 1)


def number_key(token: str) -> str:
    return token.replace("−", "-").replace(",", "").rstrip("%").strip()


def section_bounds(cells: list[dict], index: int) -> tuple[int, int]:
    """The cells [first, last) of the section (from one ``##`` heading to the next) holding
    cell ``index``."""

    def starts_section(cell: dict) -> bool:
        source = "".join(cell["source"]).lstrip()
        return cell["cell_type"] == "markdown" and re.match(r"#{1,2} ", source) is not None

    first = next((i for i in range(index, -1, -1) if starts_section(cells[i])), 0)
    last = next((i for i in range(index + 1, len(cells)) if starts_section(cells[i])), len(cells))
    return first, last


def accounted_text(cells: list[dict], index: int, ledger_text: str) -> str:
    """What can account for the numbers of markdown cell ``index``: the stored outputs of its
    neighbouring code cells, the source of every code cell of the notebook (a setting), and the
    ledger's snippets and numbers for the notebook."""
    parts = [ledger_text] + ["".join(c["source"]) for c in cells if c["cell_type"] == "code"]
    first, last = section_bounds(cells, index)
    for cell in cells[max(0, min(first, index - WINDOW)) : max(last, index + WINDOW + 1)]:
        if cell["cell_type"] != "code":
            continue
        parts.append("".join(cell["source"]))
        for output in cell.get("outputs", []):
            parts.append("".join(output.get("text", "")))
            parts.append("".join(output.get("data", {}).get("text/plain", "")))
    return normalise("\n".join(parts)).replace(",", "")


def unaccounted_numbers(notebook: Path, ledger: list[dict]) -> list[str]:
    cells = json.loads(notebook.read_text(encoding="utf-8"))["cells"]
    relative = notebook.relative_to(ROOT).as_posix()
    mine = [e for e in ledger if e.get("file") == relative]
    ledger_text = "\n".join(
        [e.get("snippet", "") for e in mine] + [n for e in mine for n in e.get("numbers", [])]
    )
    problems = []
    for index, cell in enumerate(cells):
        if cell["cell_type"] != "markdown":
            continue
        available = accounted_text(cells, index, ledger_text)
        for token, context in markdown_numbers("".join(cell["source"])):
            key = number_key(token)
            if token.endswith("%") and percent_printed(float(key), available):
                continue  # 55% is accounted for by a printed fraction 0.55 or 0.548
            if not re.search(rf"(?<![\d.]){re.escape(key)}(?!\d)", available):
                problems.append(f"cell {index}: {token!r} in '...{context}...'")
    return problems


LEDGER_ENTRIES = load_ledger()


def test_ids_are_unique_and_entries_complete():
    ids = [e.get("id") for e in LEDGER_ENTRIES]
    assert len(ids) == len(set(ids)), "duplicate ids in docs/claims.toml"
    for entry in LEDGER_ENTRIES:
        missing = [k for k in ("id", "file", "snippet", "says", "evidence") if not entry.get(k)]
        assert not missing, f"{entry.get('id')}: missing {missing}"


@pytest.mark.parametrize("entry", LEDGER_ENTRIES, ids=[e.get("id", "?") for e in LEDGER_ENTRIES])
def test_evidence_is_present(entry):
    problems = evidence_problems(entry)
    assert not problems, f"{entry['id']}: " + "; ".join(problems)


@pytest.mark.parametrize("entry", LEDGER_ENTRIES, ids=[e.get("id", "?") for e in LEDGER_ENTRIES])
def test_snippet_is_still_in_its_file(entry):
    path = ROOT / entry["file"]
    assert path.is_file(), f"{entry['id']}: no file {entry['file']}"
    assert normalise(entry["snippet"]) in normalise(file_text(path)), (
        f"{entry['id']}: the snippet is no longer in {entry['file']}: update the entry with the text"
    )


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=[n.name for n in NOTEBOOKS])
def test_every_number_in_the_prose_is_accounted_for(notebook):
    problems = unaccounted_numbers(notebook, LEDGER_ENTRIES)
    assert not problems, (
        f"{notebook.name}: numbers in the prose that no nearby output and no ledger entry account"
        " for (print them beside the text, or add an entry to docs/claims.toml):\n  "
        + "\n  ".join(problems)
    )


def test_the_number_rule_catches_what_it_should():
    found = [
        t
        for t, _ in markdown_numbers(
            "## 3.1 A heading\nRandom torques score about −1200, success 0.70 of runs, 55% of the mass;"
            " returns lie between $-1600$ and $0$; in section 1.6 and $\\gamma = 0.99$, `lr=0.001`,"
            " 6000 steps, arXiv:1707.06347, below 22 %."
        )
    ]
    assert found == ["−1200", "0.70", "55%", "-1600", "22 %"]


def test_the_evidence_rule_catches_what_it_should():
    assert evidence_problems({"evidence": {"kind": "citation", "paper": "Haarnoja 2018"}})
    assert not evidence_problems(
        {"evidence": {"kind": "citation", "paper": "Haarnoja 2018", "locator": "Section 5, eq. 18"}}
    )
    assert evidence_problems({"evidence": {"kind": "citation", "library": "gymnasium"}})
    assert evidence_problems(
        {"evidence": {"kind": "test", "test": "tests/test_claims.py::test_nope"}}
    )
    assert not evidence_problems(
        {
            "evidence": {
                "kind": "test",
                "test": "tests/test_claims.py::test_ids_are_unique_and_entries_complete",
            }
        }
    )
    assert evidence_problems(
        {
            "evidence": {
                "kind": "assert",
                "notebook": "notebooks/00b_policy_gradients.ipynb",
                "code": "this is in no assert",
                "tolerance": "none",
            }
        }
    )
    assert evidence_problems({"evidence": {"kind": "opinion"}})
