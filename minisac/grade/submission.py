"""Students' submissions: find them, read them leniently, and find their graded cells.

``SUBMISSIONS_DIR`` holds one entry per student: a folder (any ``*.ipynb`` inside it, at any
depth, counts) or a single notebook file (the student is the file's stem). Each student file is
matched to a released notebook by name first (``00_soft_backups.ipynb``, also inside names
such as ``alice_00_soft_backups (1).ipynb``), then by the exercise tags it holds.

A student's cell for exercise ``<id>`` is found by its tag ``exercise:<id>`` anywhere in the
notebook, whatever its position or cell id; failing that by the metadata
``minisac.exercise``; failing that, the last code cell that defines the exercise's function.
When several cells qualify, the last one wins, as it would when running the notebook.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path

from minisac.exercises import EXERCISE_TAG_PREFIX
from minisac.grade.release import ReleasedNotebook

__all__ = [
    "StudentNotebook",
    "LinkedSubmission",
    "discover",
    "read_notebook",
    "read_submission_file",
    "match_notebooks",
    "find_cells",
]


@dataclass
class StudentNotebook:
    path: Path
    cells: list[dict] = field(default_factory=list)  # code cells: source, tags, exercise
    error: str | None = None  # set when the file cannot be read as a notebook

    @property
    def exercise_ids(self) -> set[str]:
        found = set()
        for cell in self.cells:
            found.update(
                t[len(EXERCISE_TAG_PREFIX) :]
                for t in cell["tags"]
                if t.startswith(EXERCISE_TAG_PREFIX)
            )
            if cell["exercise"]:
                found.add(cell["exercise"])
        return found


_SAFE = re.compile(r"[^A-Za-z0-9._-]+")
_MAX_BYTES = 50 * 1024 * 1024


def safe_name(name: str) -> str:
    """A file-name-safe version of a student's name, distinct for distinct names."""
    safe = _SAFE.sub("_", name).strip("._") or "student"
    if safe != name:  # "a b" and "a_b" must not share a results file
        safe += "-" + hashlib.sha256(name.encode()).hexdigest()[:8]
    return safe


class LinkedSubmission(OSError):
    """A submitted file is a symbolic or hard link: it may be someone else's work."""


def read_submission_file(path: Path, limit: int = _MAX_BYTES) -> bytes:
    """The bytes of a submitted file, refusing links (``O_NOFOLLOW``, one link count).

    A symbolic link (to another student's notebook, to solutions/, to the hidden tests), which
    an extracted zip or tar file may hold, is refused with a message naming it; so is a hard
    link. The file is read through the one descriptor opened here.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise LinkedSubmission(
                f"{path.name} is a symbolic link, not a notebook of yours: it is not graded. "
                "Hand in the notebook file itself"
            ) from None
        raise
    with os.fdopen(fd, "rb") as f:
        info = os.fstat(f.fileno())
        if not stat.S_ISREG(info.st_mode):
            raise LinkedSubmission(f"{path.name} is not a regular file: it is not graded")
        if info.st_nlink > 1:
            raise LinkedSubmission(
                f"{path.name} is a hard link to another file: it is not graded. "
                "Hand in your own copy of the notebook"
            )
        return f.read(limit + 1)


def discover(submissions: Path) -> dict[str, list[Path]]:
    """Student name -> their notebook files (sorted), for every entry of ``submissions``.

    An entry that is a symbolic link is listed as it is, so that reading it reports the link.
    """
    submissions = Path(submissions)
    if not submissions.is_dir():
        raise FileNotFoundError(f"{submissions} is not a folder of submissions")
    students: dict[str, list[Path]] = {}
    for entry in sorted(submissions.iterdir()):
        if entry.name.startswith("."):
            continue
        if entry.is_symlink():
            students[entry.stem if entry.suffix == ".ipynb" else entry.name] = [entry]
        elif entry.is_dir():
            files = sorted(
                p
                for p in entry.rglob("*.ipynb")
                if ".ipynb_checkpoints" not in p.parts and not p.name.startswith(".")
            )
            students[entry.name] = files
        elif entry.suffix == ".ipynb":
            students[entry.stem] = [entry]
    return students


def submission_hash(files: list[Path], root: Path | None = None) -> str:
    digest = hashlib.sha256()
    for path in files:
        digest.update(str(path.relative_to(root) if root else path.name).encode())
        digest.update(b"\0")
        try:
            digest.update(read_submission_file(path))
        except OSError as err:
            digest.update(str(err).encode())
        digest.update(b"\0")
    return digest.hexdigest()


def read_notebook(path: Path) -> StudentNotebook:
    """Read a student's notebook without trusting it to be valid (JSON errors are reported)."""
    try:
        raw = read_submission_file(Path(path))
    except LinkedSubmission as err:
        return StudentNotebook(path, error=str(err))
    except OSError as err:
        return StudentNotebook(path, error=f"{path.name} cannot be read: {err}")
    if len(raw) > _MAX_BYTES:
        return StudentNotebook(path, error=f"{path.name} is larger than 50 MB")
    try:
        nb = json.loads(raw.decode("utf-8", "replace"))
    except json.JSONDecodeError as err:
        return StudentNotebook(
            path,
            error=(
                f"{path.name} is not a valid notebook: its JSON is broken at line {err.lineno}, "
                f"column {err.colno} ({err.msg}). Open it in JupyterLab, fix or re-download it."
            ),
        )
    if not isinstance(nb, dict) or not isinstance(nb.get("cells"), list):
        return StudentNotebook(path, error=f"{path.name} is not a Jupyter notebook (no cells)")
    cells = []
    for cell in nb["cells"]:
        if not isinstance(cell, dict) or cell.get("cell_type") != "code":
            continue
        source = cell.get("source", "")
        source = "".join(str(s) for s in source) if isinstance(source, list) else str(source)
        meta = cell.get("metadata", {})
        meta = meta if isinstance(meta, dict) else {}
        tags = meta.get("tags", [])
        tags = [str(t) for t in tags] if isinstance(tags, list) else []
        minisac_meta = meta.get("minisac", {})
        exercise = minisac_meta.get("exercise") if isinstance(minisac_meta, dict) else None
        cells.append(
            {"source": source, "tags": tags, "exercise": str(exercise) if exercise else None}
        )
    return StudentNotebook(path, cells)


def match_notebooks(
    release: list[ReleasedNotebook], files: list[Path]
) -> dict[str, StudentNotebook | None]:
    """Released notebook stem -> the student's notebook for it (None: not submitted)."""
    notebooks = [read_notebook(p) for p in files]
    matched: dict[str, StudentNotebook | None] = {}
    used: set[int] = set()

    def pick(candidates: list[int]) -> int | None:
        free = [i for i in candidates if i not in used]
        return free[-1] if free else None

    for rnb in release:  # 1. by exact file name
        index = pick([i for i, nb in enumerate(notebooks) if nb.path.name == rnb.name])
        if index is not None:
            matched[rnb.stem] = notebooks[index]
            used.add(index)
    for rnb in release:  # 2. by the exercise tags it holds
        if rnb.stem in matched:
            continue
        wanted = {ex.id for ex in rnb.exercises}
        scores = [
            (len(wanted & nb.exercise_ids), i) for i, nb in enumerate(notebooks) if i not in used
        ]
        scores = [s for s in scores if s[0] > 0]
        if scores:
            index = max(scores)[1]
            matched[rnb.stem] = notebooks[index]
            used.add(index)
    for rnb in release:  # 3. by a name that contains the notebook's name
        if rnb.stem in matched:
            continue
        index = pick([i for i, nb in enumerate(notebooks) if rnb.stem in nb.path.stem])
        if index is None and len(release) == 1:  # one notebook: any unreadable file is it
            index = pick([i for i, nb in enumerate(notebooks) if nb.error])
        if index is not None:
            matched[rnb.stem] = notebooks[index]
            used.add(index)
    unreadable = [nb for i, nb in enumerate(notebooks) if nb.error and i not in used]
    for rnb in release:
        if rnb.stem not in matched:
            matched[rnb.stem] = unreadable[0] if unreadable else None
    return matched


def _defines(source: str, name: str) -> bool:
    return re.search(rf"^(?:def|class)\s+{re.escape(name)}\b", source, re.MULTILINE) is not None


def find_cells(nb: StudentNotebook, rnb: ReleasedNotebook) -> dict[str, tuple[str, str]]:
    """Exercise id -> (the student's source, how it was found: tag / metadata / definition)."""
    found: dict[str, tuple[str, str]] = {}
    for ex in rnb.exercises:
        tag = EXERCISE_TAG_PREFIX + ex.id
        by_tag = [c for c in nb.cells if tag in c["tags"]]
        by_meta = [c for c in nb.cells if c["exercise"] == ex.id]
        name = ex.function.split(".")[0].split("(")[0]
        by_def = [c for c in nb.cells if name.isidentifier() and _defines(c["source"], name)]
        for how, cells in (("tag", by_tag), ("metadata", by_meta), ("definition", by_def)):
            if cells:
                found[ex.id] = (cells[-1]["source"], how)
                break
    return found
