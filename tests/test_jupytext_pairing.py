"""An edit saved in JupyterLab reaches the notebook's .py source through the jupytext pairing.

JupyterLab saves a notebook through the Jupyter server's contents API. This test starts the real
server from the course's environment (with the jupytext server extension that `make course`
installs) on a throwaway copy of notebooks/, saves an edited notebook through that API exactly as
the browser does, and reads the paired .py that the server wrote beside it.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

pytestmark = pytest.mark.interrupts  # a process it starts is held, killed or stopped

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = "07_review_quiz"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def request(url: str, token: str, method: str = "GET", body: dict | None = None) -> dict:
    data = json.dumps(body).encode() if body is not None else None
    req = urllib.request.Request(url, data=data, method=method)
    req.add_header("Authorization", f"token {token}")
    req.add_header("Content-Type", "application/json")
    with urllib.request.urlopen(req, timeout=30) as response:
        return json.loads(response.read() or b"{}")


@pytest.fixture
def server(tmp_path):
    course = tmp_path / "notebooks"
    course.mkdir()
    for suffix in (".ipynb", ".py"):
        shutil.copy(ROOT / "notebooks" / f"{NOTEBOOK}{suffix}", course)
    shutil.copy(ROOT / "notebooks" / "jupytext.toml", course)
    port, token = free_port(), secrets.token_hex(16)
    command = [sys.executable, "-m", "jupyter", "server", "--no-browser", f"--port={port}"]
    command += [f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={course}"]
    command += ["--allow-root"] if os.geteuid() == 0 else []  # CI runs as root
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    base = f"http://127.0.0.1:{port}"
    for _ in range(600):  # 5 minutes: a heavily loaded machine starts the server slowly
        try:
            request(f"{base}/api/status", token)
            break
        except OSError:
            if process.poll() is not None:
                pytest.fail(f"jupyter server exited: {process.stderr.read().decode()[-2000:]}")
            time.sleep(0.5)
    else:
        process.kill()
        pytest.fail("jupyter server did not start within 5 minutes")
    yield base, token, course
    process.terminate()
    process.wait(timeout=30)


def test_a_sentence_saved_in_jupyterlab_lands_in_the_py_source(server):
    base, token, course = server
    url = f"{base}/api/contents/{NOTEBOOK}.ipynb"
    model = request(url, token)
    cells = model["content"]["cells"]
    markdown = next(c for c in cells if c["cell_type"] == "markdown")
    sentence = "A sentence written in JupyterLab."
    markdown["source"] = markdown["source"] + "\n\n" + sentence
    request(url, token, "PUT", {"type": "notebook", "format": "json", "content": model["content"]})
    source = (course / f"{NOTEBOOK}.py").read_text(encoding="utf-8")
    assert f"# {sentence}" in source, "the paired .py was not rewritten with the edit"
    saved = json.loads((course / f"{NOTEBOOK}.ipynb").read_text(encoding="utf-8"))
    assert [c.get("id") for c in saved["cells"]] == [c.get("id") for c in cells], "cell ids changed"


def test_the_file_browser_lists_the_notebook_and_hides_its_py_pair(server):
    """`make setup` ships a server config (tools/jupyter/) that hides the jupytext sources,
    so a student opens the .ipynb and cannot work in its .py by mistake."""
    base, token, course = server
    listed = {entry["name"] for entry in request(f"{base}/api/contents/", token)["content"]}
    assert f"{NOTEBOOK}.ipynb" in listed
    assert (course / f"{NOTEBOOK}.py").exists()
    assert f"{NOTEBOOK}.py" not in listed, f"the file browser lists the pair: {sorted(listed)}"


def test_jupyterlab_never_asks_to_fetch_news(server):
    """The settings overrides `make setup` writes into the venv answer the news prompt."""
    base, token, _ = server
    plugin = "@jupyterlab/apputils-extension:notification"
    defaults = request(f"{base}/lab/api/settings/{plugin}", token)["schema"]["properties"]
    assert defaults["fetchNews"]["default"] == "false"  # "Never"
    assert defaults["checkForUpdates"]["default"] is False


def test_the_kernel_specs_are_the_clones_own():
    """The notebooks' kernel (python3) and the course's "Python (minisac)" both resolve to this
    clone's venv, never to a spec in the home folder that another clone installed."""
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager

    notebook = json.loads((ROOT / "notebooks" / f"{NOTEBOOK}.ipynb").read_text(encoding="utf-8"))
    for name in (notebook["metadata"]["kernelspec"]["name"], "minisac"):
        command = KernelManager(kernel_name=name).format_kernel_cmd()  # what Jupyter would run
        assert command[0] == sys.executable, (name, command)
    resource_dir = Path(KernelSpecManager().get_kernel_spec("minisac").resource_dir).resolve()
    assert resource_dir.is_relative_to(Path(sys.prefix).resolve()), resource_dir
