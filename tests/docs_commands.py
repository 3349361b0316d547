"""Collect the shell commands that README.md and docs/*.md tell a reader to run.

Every fenced ```` ```bash ```` block is collected. Each logical line (``\\`` continuations joined,
comment lines dropped) is one command, run as written from the clone's root folder. An HTML
comment just above a block (invisible on the rendered page) can say how the test runs it::

    <!-- docs-commands
    skip: make test -- the whole suite, which runs this test too
    replace: --steps 20000 => --steps 1100
    before: mkdir -p submissions/alice
    serve: make course
    -->

* ``skip: PREFIX -- reason``: commands starting with PREFIX are not run (``*``: the whole
  block); the reason is required and is reported.
* ``replace: OLD => NEW``: a budget lowered where the text says it can be (steps, episodes),
  applied to every command of the block.
* ``before: COMMAND``: run first, for what the text asks the reader to have (a folder of
  submissions).
* ``serve: PREFIX``: the command starts a server (JupyterLab): the test waits until
  ``/api/status`` answers, then stops it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

MARKER = "docs-commands"
FENCE = re.compile(r"^(\s*)```(\S*)\s*$")
COMMENT = re.compile(r"<!--\s*" + MARKER + r"\b(.*?)-->", re.DOTALL)


@dataclass
class Command:
    """One command as the page writes it, and how the test runs it."""

    page: str  # e.g. README.md
    line: int  # line of the command's first line in the page
    text: str  # as written (continuations joined)
    run: str  # with the block's replacements made
    skip: str | None = None  # the reason it is not run
    serve: bool = False  # starts a server: wait for /api/status, then stop it

    @property
    def where(self) -> str:
        return f"{self.page}:{self.line}"


@dataclass
class Block:
    page: str
    line: int
    commands: list[Command] = field(default_factory=list)
    before: list[str] = field(default_factory=list)


class MarkerError(ValueError):
    """A docs-commands comment that cannot be read, or that names no command of its block."""


def _directives(comment: str, where: str) -> dict[str, list[str]]:
    found: dict[str, list[str]] = {"skip": [], "replace": [], "before": [], "serve": []}
    for raw in comment.strip().splitlines():
        line = raw.strip()
        if not line:
            continue
        key, sep, value = line.partition(":")
        if not sep or key.strip() not in found:
            raise MarkerError(f"{where}: unknown docs-commands directive {line!r}")
        found[key.strip()].append(value.strip())
    return found


def _logical_lines(lines: list[tuple[int, str]]) -> list[tuple[int, str]]:
    """Join ``\\`` continuations; drop blank and comment-only lines."""
    commands, current, start = [], "", 0
    for number, text in lines:
        if not current:
            start = number
            if not text.strip() or text.lstrip().startswith("#"):
                continue
        if text.rstrip().endswith("\\"):
            current += text.strip()[:-1].rstrip() + " "
            continue
        commands.append((start, (current + text.strip()).strip()))
        current = ""
    if current:
        commands.append((start, current.strip()))
    return commands


def _apply(block: Block, directives: dict[str, list[str]], where: str) -> None:
    for spec in directives["replace"]:
        old, sep, new = spec.partition("=>")
        old, new = old.strip(), new.strip()
        if not sep or not old:
            raise MarkerError(f"{where}: replace needs 'OLD => NEW', got {spec!r}")
        hits = [c for c in block.commands if old in c.run]
        if not hits:
            raise MarkerError(f"{where}: replace {old!r}: no command of the block has it")
        for command in hits:
            command.run = command.run.replace(old, new)
    for spec in directives["skip"]:
        prefix, sep, reason = spec.partition(" -- ")
        prefix, reason = prefix.strip(), reason.strip()
        if not sep or not reason:
            raise MarkerError(f"{where}: skip needs 'PREFIX -- reason', got {spec!r}")
        hits = [c for c in block.commands if prefix == "*" or c.text.startswith(prefix)]
        if not hits:
            raise MarkerError(f"{where}: skip {prefix!r}: no command of the block starts so")
        for command in hits:
            command.skip = reason
    for prefix in directives["serve"]:
        hits = [c for c in block.commands if c.text.startswith(prefix)]
        if not hits:
            raise MarkerError(f"{where}: serve {prefix!r}: no command of the block starts so")
        for command in hits:
            command.serve = True
    block.before = directives["before"]


def collect_page(path: Path, name: str | None = None) -> list[Block]:
    """The bash blocks of one Markdown page, with their docs-commands directives applied."""
    name = name or path.name
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks, i, pending, pending_end = [], 0, None, -1
    text = "\n".join(lines)
    comments = {text[: m.end()].count("\n"): m for m in COMMENT.finditer(text)}
    while i < len(lines):
        if i in comments:
            pending, pending_end = comments[i], i
        fence = FENCE.match(lines[i])
        if not fence:
            i += 1
            continue
        indent, language = fence.groups()
        body, j = [], i + 1
        while j < len(lines) and not re.match(r"^\s*```\s*$", lines[j]):
            body.append(
                (j + 1, lines[j][len(indent) :] if lines[j].startswith(indent) else lines[j])
            )
            j += 1
        if language == "bash":
            block = Block(name, i + 1)
            for number, command in _logical_lines(body):
                block.commands.append(Command(name, number, command, command))
            between = lines[pending_end + 1 : i] if pending is not None else []
            if pending is not None and all(not line.strip() for line in between):
                where = f"{name}:{pending_end + 1}"
                _apply(block, _directives(pending.group(1), where), where)
            blocks.append(block)
        pending = None
        i = j + 1
    return blocks


def collect(root: Path) -> list[Block]:
    """Every bash block of README.md, CONTRIBUTING.md and docs/*.md under ``root``."""
    pages = [root / "README.md", root / "CONTRIBUTING.md", *sorted((root / "docs").glob("*.md"))]
    return [b for page in pages for b in collect_page(page, str(page.relative_to(root)))]
