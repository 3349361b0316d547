"""Every command that README.md and docs/*.md tell a reader to run works as written, in a fresh
clone, as root and as a normal user.

The commands are the pages' ```` ```bash ```` blocks (tests/docs_commands.py collects them; a
``docs-commands`` comment above a block lowers a budget, names what to prepare, or skips a
command with a reason). They run one by one from the clone's root, in the order of the pages,
in a clean environment, as a reader who followed README would have it: the venv activated
(``PATH`` and ``VIRTUAL_ENV``), ``OMP_NUM_THREADS=1`` (README's advice on a busy machine),
nothing else. ``make course`` runs headless: JupyterLab is started, ``/api/status`` answered,
then it is stopped.

* **root** (what a container or a lab image is): a fresh clone whose ``make course`` builds its
  venv from the lock with the ``python3.11`` of a login shell's PATH (Debian 12's is 3.11.2), or
  of this process's PATH when a login shell has none.
* **a normal user**: as root, a throwaway user made with ``useradd`` (removed at the end) runs
  them with ``runuser``, in a fresh clone of their own whose ``make course`` builds their own
  venv; run as a normal user, that user, and there is no root half. Root and the user run at
  the same time, each in their own clone, to keep the test within minutes. (One venv shared
  read-only through a link does not do: the grader's sandbox runs ``sys.executable`` by the
  linked path, which it does not mount.)
* The machine's package-index settings (``PIP_*`` variables, pip's configuration) are passed
  on, as any user of the machine has them.

The clone is ``git clone`` of this repository with the working tree's changes to tracked files
copied over it (and untracked files git does not ignore), so what is tested is what would be
committed. Select with ``-m docs_commands``, leave out with ``-m "not docs_commands"``.
"""

from __future__ import annotations

import json
import os
import pwd
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from docs_commands import Command, MarkerError, collect, collect_page  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
LOGIN_PATH = "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"
COMMAND_TIMEOUT = 900  # seconds, one command (make setup on a slow mirror included)


# ----------------------------------------------------------------------------------------------
# The collector (fast: runs in every test session)
# ----------------------------------------------------------------------------------------------
def test_every_marker_names_commands_of_its_block():
    blocks = collect(ROOT)
    commands = [c for b in blocks for c in b.commands]
    assert any(c.text.startswith("make course") and c.serve for c in commands)
    assert all(c.skip is None or c.skip.strip() for c in commands)


def test_the_collector_reads_markers_and_continuations(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "Text.\n\n"
        "<!-- docs-commands\n"
        "replace: --steps 20000 => --steps 10\n"
        "skip: make test -- the whole suite\n"
        "before: mkdir -p x\n"
        "-->\n"
        "```bash\n"
        "# a comment\n"
        "python -m minisac train --steps 20000 \\\n"
        "    --out x   # trailing\n"
        "make test\n"
        "```\n\n"
        "```python\nprint(1)\n```\n\n"
        "```bash\nmake lint\n```\n",
        encoding="utf-8",
    )
    first, second = collect_page(page)
    train, test = first.commands
    assert train.text == "python -m minisac train --steps 20000 --out x   # trailing"
    assert train.run == "python -m minisac train --steps 10 --out x   # trailing"
    assert train.line == 10 and train.skip is None
    assert test.skip == "the whole suite"
    assert first.before == ["mkdir -p x"]
    assert [c.run for c in second.commands] == ["make lint"] and second.before == []


def test_a_marker_that_matches_nothing_is_refused(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "<!-- docs-commands\nreplace: --steps 5 => --steps 1\n-->\n```bash\nmake lint\n```\n"
    )
    with pytest.raises(MarkerError, match="no command of the block has it"):
        collect_page(page)


# ----------------------------------------------------------------------------------------------
# Running them
# ----------------------------------------------------------------------------------------------
@dataclass
class Reader:
    """Who runs the commands: a name, a home, and how to run a command as them."""

    name: str
    home: Path
    as_root: bool  # the test runs as root and the reader is someone else: runuser
    path: str

    def argv(self, env: dict[str, str], script: str) -> list[str]:
        prefix = ["runuser", "-u", self.name, "--"] if self.as_root else []
        return [*prefix, "env", "-i", *(f"{k}={v}" for k, v in env.items()), "bash", "-c", script]


@dataclass
class Outcome:
    command: Command
    seconds: float
    returncode: int | None  # None: skipped
    output: str


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _machine_pip_settings() -> dict[str, str]:
    """This machine's package-index settings (``PIP_*`` variables and pip's configuration, e.g.
    a local wheel folder), as ``PIP_*`` variables: a reader of this machine has them too, and a
    throwaway user's fresh home would not."""
    settings = {k: v for k, v in os.environ.items() if k.startswith("PIP_")}
    listed = subprocess.run(
        [sys.executable, "-m", "pip", "config", "list"], capture_output=True, text=True
    ).stdout
    for line in listed.splitlines():
        key, sep, value = line.partition("=")
        if sep and "." in key:
            name = "PIP_" + key.split(".", 1)[1].upper().replace("-", "_")
            settings.setdefault(name, value.strip().strip("'\""))
    return settings


def _environment(reader: Reader, clone: Path) -> dict[str, str]:
    venv = clone / ".venv"
    return {
        **_machine_pip_settings(),
        "PATH": f"{venv}/bin:{reader.path}",
        "VIRTUAL_ENV": str(venv),
        "HOME": str(reader.home),
        "USER": reader.name,
        "LOGNAME": reader.name,
        "SHELL": "/bin/bash",
        "LANG": "C.UTF-8",
        "OMP_NUM_THREADS": "1",
        "BROWSER": "true",  # JupyterLab opens no browser window here
        "JUPYTER_PORT": str(_free_port()),
        "JUPYTER_TOKEN": secrets.token_hex(16),
    }


def _fresh_clone(target: Path) -> None:
    """`git clone` of this repository, with the working tree's uncommitted changes over it."""
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(target)], check=True)

    def git(*args: str) -> list[str]:
        done = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)
        return [line for line in done.stdout.splitlines() if line]

    changed = git("diff", "--name-only", "HEAD") + git("ls-files", "--others", "--exclude-standard")
    for name in changed:
        source, copy = ROOT / name, target / name
        if source.is_file():
            copy.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, copy)
        elif copy.exists():
            copy.unlink()


def _script(command: str) -> str:
    """The command, and for one that starts a job in the background (`nohup … &`), a wait for
    that job: the exit status is the command's, or its background job's."""
    return f'{command}\nstatus=$?\nif [ -n "$!" ]; then wait "$!"; status=$?; fi\nexit $status\n'


def _run(reader: Reader, env: dict[str, str], clone: Path, command: Command) -> Outcome:
    start = time.monotonic()
    done = subprocess.run(
        reader.argv(env, _script(command.run)),
        cwd=clone,
        capture_output=True,
        text=True,
        timeout=COMMAND_TIMEOUT,
    )
    output = (done.stdout + done.stderr)[-3000:]
    return Outcome(command, time.monotonic() - start, done.returncode, output)


def _serve(reader: Reader, env: dict[str, str], clone: Path, command: Command) -> Outcome:
    """Start the server command, wait for /api/status to answer, stop it."""
    start = time.monotonic()
    log = tempfile.TemporaryFile(mode="w+")
    process = subprocess.Popen(
        reader.argv(env, command.run),
        cwd=clone,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,  # its own process group: make, jupyter and the kernels
    )
    url = f"http://127.0.0.1:{env['JUPYTER_PORT']}/api/status"
    headers = {"Authorization": f"token {env['JUPYTER_TOKEN']}"}
    answered = None
    try:
        while time.monotonic() - start < COMMAND_TIMEOUT and process.poll() is None:
            try:
                request = urllib.request.Request(url, headers=headers)
                with urllib.request.urlopen(request, timeout=10) as response:
                    answered = json.loads(response.read())
                    break
            except OSError:
                time.sleep(0.5)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGTERM)
            try:
                process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
    log.seek(0)
    output = log.read()[-3000:]
    code = 0 if answered is not None and "started" in answered else (process.returncode or 1)
    return Outcome(command, time.monotonic() - start, code, output)


def _run_all(reader: Reader, clone: Path) -> list[Outcome]:
    """Every command of the clone's pages, in order, as ``reader``."""
    env = _environment(reader, clone)
    outcomes = []
    for block in collect(clone):
        for script in block.before:
            prepare = _run(reader, env, clone, Command(block.page, block.line, script, script))
            if prepare.returncode != 0:
                outcomes.append(prepare)
        for command in block.commands:
            if command.skip:
                outcomes.append(Outcome(command, 0.0, None, ""))
                continue
            outcomes.append((_serve if command.serve else _run)(reader, env, clone, command))
    return outcomes


def _throwaway_user() -> tuple[Reader | None, str]:
    if shutil.which("useradd") is None or shutil.which("runuser") is None:
        return None, "useradd or runuser is missing"
    if shutil.which("python3.11", path=LOGIN_PATH) is None:
        return None, f"a normal user has no python3.11 on {LOGIN_PATH}"
    name = f"minisacdocs{secrets.token_hex(3)}"
    made = subprocess.run(
        ["useradd", "--create-home", "--shell", "/bin/bash", name], capture_output=True, text=True
    )
    if made.returncode != 0:
        return None, f"useradd failed: {made.stderr.strip()}"
    return Reader(name, Path(pwd.getpwnam(name).pw_dir), as_root=True, path=LOGIN_PATH), ""


def _root_path() -> str:
    """A login shell's PATH when it has a python3.11 (a container's root), else this one's."""
    if shutil.which("python3.11", path=LOGIN_PATH):
        return LOGIN_PATH
    return os.environ.get("PATH", LOGIN_PATH)


def _report(name: str, outcomes: list[Outcome]) -> str:
    lines = [f"as {name}:"]
    for o in outcomes:
        if o.returncode is None:
            state = "skipped"
        else:
            state = "ok" if o.returncode == 0 else f"FAILED ({o.returncode})"
        why = f": {o.command.skip}" if o.command.skip else ""
        lines.append(f"{o.seconds:7.1f} s  {state:12} {o.command.where}  {o.command.run[:80]}{why}")
    return "\n".join(lines)


@pytest.mark.docs_commands
@pytest.mark.timeout(3600)
def test_every_documented_command_runs_as_written_as_root_and_as_a_user():
    """As root and as a throwaway normal user at the same time, each in a fresh clone whose
    `make course` builds its own venv. Run as a normal user, only that user's half runs."""
    me = pwd.getpwuid(os.geteuid())
    work = Path(tempfile.mkdtemp(prefix="minisac-docs-", dir="/tmp"))
    user, why_no_user = None, ""
    try:
        work.chmod(0o755)
        if os.geteuid() == 0:
            root = Reader("root", Path(me.pw_dir), as_root=False, path=_root_path())
            user, why_no_user = _throwaway_user()
        else:
            root = None
            user = Reader(me.pw_name, Path(me.pw_dir), as_root=False, path=LOGIN_PATH)
        clones = {}
        for reader in filter(None, (root, user)):
            clones[reader.name] = work / reader.name / "minisac"
            _fresh_clone(clones[reader.name])
        if user is not None and user.as_root:
            subprocess.run(["chown", "-R", f"{user.name}:", str(work / user.name)], check=True)
        readers = [r for r in (root, user) if r is not None]
        with ThreadPoolExecutor(max_workers=len(readers)) as pool:  # both at the same time
            jobs = {r.name: pool.submit(_run_all, r, clones[r.name]) for r in readers}
            results = {name: job.result() for name, job in jobs.items()}
        report = "\n\n".join(_report(name, outcomes) for name, outcomes in results.items())
        print(f"\ndocumented commands\n{report}")
        if user is None:
            print(f"not run as a normal user: {why_no_user}")
        failed = [
            (n, o) for n, outs in results.items() for o in outs if o.returncode not in (0, None)
        ]
        details = "\n\n".join(
            f"as {n}, {o.command.where}: {o.command.run}\n{o.output}" for n, o in failed
        )
        assert not failed, f"{len(failed)} documented command(s) failed:\n{report}\n\n{details}"
        if user is None:
            pytest.skip(f"every command passed as root; not run as a normal user: {why_no_user}")
    finally:
        shutil.rmtree(work, ignore_errors=True)
        if user is not None and user.as_root:  # its processes ended with their commands
            subprocess.run(["userdel", "--remove", user.name], capture_output=True)


@pytest.mark.parametrize(
    "text, status",
    [("true", 0), ("false", 1), ("sh -c 'exit 3'", 3), ("sh -c 'sleep 0.2; exit 4' &", 4)],
)
def test_a_command_fails_when_it_or_its_background_job_fails(tmp_path, text, status):
    me = pwd.getpwuid(os.geteuid())
    reader = Reader(me.pw_name, Path(me.pw_dir), as_root=False, path=LOGIN_PATH)
    env = _environment(reader, tmp_path)
    outcome = _run(reader, env, tmp_path, Command("page.md", 1, text, text))
    assert outcome.returncode == status


# ----------------------------------------------------------------------------------------------
# The pages' links (fast)
# ----------------------------------------------------------------------------------------------
def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


@pytest.mark.parametrize(
    "page", ["README.md", "CONTRIBUTING.md", *sorted(p.name for p in (ROOT / "docs").glob("*.md"))]
)
def test_every_link_of_a_page_leads_somewhere(page):
    path = ROOT / page if page in ("README.md", "CONTRIBUTING.md") else ROOT / "docs" / page
    text = path.read_text(encoding="utf-8")
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target):
            continue  # a web address
        file_part, _, anchor = target.partition("#")
        linked = (path.parent / file_part).resolve() if file_part else path
        assert linked.exists(), f"{page}: link to {target}: {linked} does not exist"
        if anchor and linked.suffix == ".md":
            headings = re.findall(r"^#+ (.+)$", linked.read_text(encoding="utf-8"), re.M)
            slugs = {_slug(h) for h in headings}
            assert anchor in slugs, f"{page}: link to {target}: no such heading in {linked.name}"
