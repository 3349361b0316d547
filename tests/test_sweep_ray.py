"""The Ray backend on a real two-node Ray cluster on this machine (`ray start --head` and a
second `ray start --address`): a lost worker, Ctrl-C and a rerun give the same results as an
uninterrupted local sweep. Skipped without Ray, an optional extra."""

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from sweep_support import (
    environment,
    last_eval_step,
    press_ctrl_c,
    progress_steps,
    progress_without_time,
    resume_lines,
    run_sweep_command,
    start_sweep,
    wait_for,
    write_spec,
)

from minisac.sweep import load_spec
from minisac.sweep_ray import describe_failure

try:
    import ray
except ImportError:
    pytest.skip(
        "Ray is not installed: it is an optional extra (pip install -r requirements-ray.lock); "
        "the Ray backend's real-cluster test needs it",
        allow_module_level=True,
    )

RAY = str(Path(sys.executable).with_name("ray"))
NODE = ["--num-cpus=1", "--object-store-memory=100000000", "--node-ip-address=127.0.0.1"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def ray_cli(*args: str) -> None:
    done = subprocess.run([RAY, *args], env=environment(), capture_output=True, text=True)
    assert done.returncode == 0, f"ray {' '.join(args)} failed:\n{done.stdout}\n{done.stderr}"


@pytest.fixture(scope="module")
def cluster():
    """A head node and a worker node, one CPU each: the address to pass as --address."""
    port = free_port()
    ray_cli("stop", "--force")  # `ray start --head` refuses while another Ray runs here
    try:
        ray_cli("start", "--head", f"--port={port}", "--include-dashboard=false", *NODE)
        ray_cli("start", f"--address=127.0.0.1:{port}", *NODE)
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([RAY, "stop", "--force"], env=environment(), capture_output=True)


def training_workers() -> dict[int, str]:
    """Ray workers training a run now: pid -> run name (from the files the run holds open
    in its temporary folder, ``.../minisac-run-*/<run name>/progress.csv``)."""
    found = {}
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            if b"ray::train_on_worker" not in (proc / "cmdline").read_bytes():
                continue
            for fd in (proc / "fd").iterdir():
                target = Path(os.readlink(fd))
                if target.name == "progress.csv" and target.parent.parent.name.startswith(
                    "minisac-run-"
                ):
                    found[int(proc.name)] = target.parent.name
        except OSError:
            continue
    return found


# Ten episodes of 200 steps: a run resumed from its first checkpoint has nine to go, so the
# Ctrl-C that follows its resume lands well before its last episode. (With four, on an idle
# machine, the resumed run was in its last episode when the stop reached it, and it finished:
# exit 0, nothing left to resume.)
STEPS = 2000


def just_checkpointed(storage: Path) -> set[str]:
    """The runs whose first checkpoint (step 200) is their last in storage."""
    return {
        p.parent.name for p in storage.glob("*/checkpoint.pt") if progress_steps(p.parent) == 200
    }


def test_a_lost_worker_and_ctrl_c_lose_nothing(cluster, tmp_path):
    grid = {"alpha": ["auto", 0.2]}
    local_spec = write_spec(tmp_path / "local.toml", tmp_path / "local", [0, 1], grid, STEPS)
    ray_spec = write_spec(tmp_path / "ray.toml", tmp_path / "ray", [0, 1], grid, STEPS)
    log = tmp_path / "sweep.log"
    assert run_sweep_command(local_spec, log, "--workers", "2") == 0, log.read_text()

    storage = tmp_path / "storage"  # not out/: the runs' files reach out/ only through it
    options = ["--backend", "ray", "--address", cluster, "--storage", storage.as_uri()]
    process = start_sweep(ray_spec, log, *options)
    # Once every run has started (a retry would otherwise queue behind the runs not started),
    # a worker dies just after its run's first checkpoint: Ray runs its task again, which
    # resumes from storage with three episodes to go.
    sweep = load_spec(ray_spec)
    victims = wait_for(
        lambda: (
            storage.exists()
            and len(list(storage.iterdir())) == len(sweep.runs)
            and [
                pid for pid, run in training_workers().items() if run in just_checkpointed(storage)
            ]
        ),
        "a worker of the last runs, just after its first checkpoint",
        timeout=600,
    )
    os.kill(victims[0], signal.SIGKILL)
    resumed = wait_for(
        lambda: [d for d in storage.iterdir() if resume_lines(d)], "a run resumed after the kill"
    )
    assert "buffer: restored" in resume_lines(resumed[0])[0]
    # Ctrl-C: the running runs checkpoint at their episode end, no new run starts.
    status, delay = press_ctrl_c(process)
    print(f"two-node Ray: Ctrl-C to exit {delay:.1f} s")
    assert status == 130, log.read_text()
    assert any(last_eval_step(plan.run_dir) < STEPS for plan in sweep.runs), "nothing left to do"
    # The same command again finishes every run, exactly as the uninterrupted local sweep.
    assert run_sweep_command(ray_spec, log, *options) == 0, log.read_text()
    assert (tmp_path / "ray/sweep.csv").read_bytes() == (tmp_path / "local/sweep.csv").read_bytes()
    for plan in sweep.runs:
        local = tmp_path / "local" / plan.name
        assert progress_without_time(plan.run_dir) == progress_without_time(local), plan.name
        assert (plan.run_dir / "checkpoint.pt").exists()  # out/ holds complete run folders


def test_a_run_whose_workers_keep_dying_fails_with_that_cause_and_the_node():
    lost = ray.exceptions.WorkerCrashedError()
    message = describe_failure(lost, "node 10.0.0.7 (3be944b1), pid 4242")
    assert message.startswith(
        "worker died on node 10.0.0.7 (3be944b1), pid 4242 (3 retries used up): "
        "WorkerCrashedError: The worker died unexpectedly"
    )
    assert "already holds a run" not in message
