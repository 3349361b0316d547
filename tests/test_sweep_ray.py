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
    STEPS,
    environment,
    exit_status,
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

from minisac.faults import Gate
from minisac.sweep import STOP_MESSAGES, load_spec, population_groups
from minisac.sweep_ray import describe_failure
from minisac.train import STOP_AT_EPISODE_END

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
# Ray runs its workers at nice 15 (worker_niceness, src/ray/common/ray_config_def.h), so that
# its own processes keep the CPU. Beside busy nice-0 processes such a worker gets about 3 % of
# a core (CFS weights 36 against 1024), and this test's runs took 6 to 11 minutes beside two
# CPU burners instead of under one. Its nodes give their workers the priority of every other
# process here, as the local sweep's workers have.
NODE_ENVIRONMENT = {"RAY_worker_niceness": "0"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def ray_cli(*args: str) -> None:
    env = {**environment(), **NODE_ENVIRONMENT}
    done = subprocess.run([RAY, *args], env=env, capture_output=True, text=True)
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


def just_checkpointed(storage: Path, step: int) -> set[str]:
    """The runs whose checkpoint in storage is the one of ``step``."""
    return {
        p.parent.name for p in storage.glob("*/checkpoint.pt") if progress_steps(p.parent) == step
    }


def assert_the_rerun_equals_the_local_sweep(ray_spec, sweep, log, options, tmp_path):
    """The interrupted sweep's command again finishes every run: its sweep.csv is byte-equal to
    the uninterrupted local sweep's in tmp_path/local, each progress.csv equal but for time,
    and out/ holds complete run folders."""
    assert run_sweep_command(ray_spec, log, *options) == 0, log.read_text()
    assert (tmp_path / "ray/sweep.csv").read_bytes() == (tmp_path / "local/sweep.csv").read_bytes()
    for plan in sweep.runs:
        local = tmp_path / "local" / plan.name
        assert progress_without_time(plan.run_dir) == progress_without_time(local), plan.name
        assert (plan.run_dir / "checkpoint.pt").exists()


@pytest.mark.interrupts
def test_a_lost_worker_and_ctrl_c_lose_nothing(cluster, tmp_path):
    """Two runs of four 200-step episodes, one per node, each held by the fault gate
    (minisac.faults) just after a checkpoint while the test acts, so nothing here races the
    clock: a worker is killed while held, its retry resumes from storage and is held again,
    then Ctrl-C, and the runs are released only once the sweep has passed the stop on."""
    grid = {"alpha": ["auto", 0.2]}
    local_spec = write_spec(tmp_path / "local.toml", tmp_path / "local", [0], grid)
    ray_spec = write_spec(tmp_path / "ray.toml", tmp_path / "ray", [0], grid)
    log = tmp_path / "sweep.log"
    assert run_sweep_command(local_spec, log, "--workers", "2") == 0, log.read_text()

    storage = tmp_path / "storage"  # not out/: the runs' files reach out/ only through it
    options = ["--backend", "ray", "--address", cluster, "--storage", storage.as_uri()]
    sweep = load_spec(ray_spec)
    names = {plan.name for plan in sweep.runs}
    gate = Gate(tmp_path / "gate")
    gate.hold("checkpoint", 200)
    gate.hold("checkpoint", 400)
    process = start_sweep(ray_spec, log, *options, gate=gate)
    # Both runs held after their first checkpoint, and that checkpoint in storage: kill one.
    held = gate.wait("checkpoint", 200, count=2, process=process, log=log)
    wait_for(lambda: just_checkpointed(storage, 200) == names, "both checkpoints in storage",
             process=process, log=log)  # fmt: skip
    victim = held[0]
    os.kill(victim["pid"], signal.SIGKILL)
    # Ray runs its task again, which resumes from storage (buffer and all) and is held at 400.
    gate.wait("checkpoint", 400, process=process, log=log, runs={victim["run"]})
    resumed = wait_for(lambda: resume_lines(storage / victim["run"]), "the resume in storage",
                       process=process, log=log)  # fmt: skip
    assert "buffer: restored" in resumed[0]
    # Ctrl-C while both are held; released once the sweep says the control actor holds the stop,
    # each run reads it within READ_EVERY steps and stops at its next episode end.
    press_ctrl_c(process)
    passed_on = STOP_MESSAGES[STOP_AT_EPISODE_END]
    wait_for(lambda: passed_on in log.read_text(), "the sweep passing the stop on",
             process=process, log=log)  # fmt: skip
    gate.release_all()
    gate.wait("stop", count=2, process=process, log=log)
    status, delay = exit_status(process)
    print(f"two-node Ray: exit {delay:.1f} s after the release")
    assert status == 130, log.read_text()
    assert all(last_eval_step(plan.run_dir) < STEPS for plan in sweep.runs), "nothing left to do"
    # The same command again finishes every run, exactly as the uninterrupted local sweep.
    assert_the_rerun_equals_the_local_sweep(ray_spec, sweep, log, options, tmp_path)


def population_checkpoints(storage: Path) -> set[str]:
    """The populations (folder names) whose checkpoint is in storage."""
    return {p.parent.name for p in storage.glob("populations/*/population.pt")}


@pytest.mark.interrupts
def test_populations_on_ray_lose_nothing_to_a_lost_worker_or_ctrl_c(cluster, tmp_path):
    """``--population on``: two structures of two seeds, so two populations, one Ray task
    each (one per node). Both are held by the fault gate just after their first checkpoint
    (step 200), and once both checkpoints are in storage one worker is killed; Ray runs its
    task again, which resumes that population from storage and is held at 400. Then Ctrl-C,
    released once the sweep has passed the stop on: each population stops with a checkpoint
    within READ_EVERY steps. The same command again ends every run as the uninterrupted local
    population sweep does."""
    grid = {"single_critic": [True, False]}
    local_spec = write_spec(tmp_path / "local.toml", tmp_path / "local", [0, 1], grid)
    ray_spec = write_spec(tmp_path / "ray.toml", tmp_path / "ray", [0, 1], grid)
    log = tmp_path / "sweep.log"
    local_options = ("--workers", "2", "--population", "on")
    assert run_sweep_command(local_spec, log, *local_options) == 0, log.read_text()

    storage = tmp_path / "storage"  # not out/: the runs' files reach out/ only through it
    options = ["--backend", "ray", "--address", cluster, "--storage", storage.as_uri()]
    options += ["--population", "on"]
    sweep = load_spec(ray_spec)
    groups, alone = population_groups(sweep, [(p, "new") for p in sweep.runs], workers=2)
    assert len(groups) == 2 and alone == []  # two CPUs in the cluster, one per population
    members = {group.folder.name: group.names for group in groups}
    gate = Gate(tmp_path / "gate")
    gate.hold("checkpoint", 200)
    gate.hold("checkpoint", 400)
    process = start_sweep(ray_spec, log, *options, gate=gate)
    try:
        held = gate.wait("checkpoint", 200, count=2, process=process, log=log)
        wait_for(lambda: population_checkpoints(storage) == set(members),
                 "both population checkpoints in storage", process=process, log=log)  # fmt: skip
        victim = held[0]
        os.kill(victim["pid"], signal.SIGKILL)
        # Ray runs the task again; it resumes the population from storage and is held at 400.
        gate.wait("checkpoint", 400, process=process, log=log, runs={victim["run"]})
        first_member = storage / members[victim["run"]][0]
        resumed = wait_for(lambda: resume_lines(first_member), "the resume in storage",
                           process=process, log=log)  # fmt: skip
        assert resumed[0].startswith("resumed at step 200")
        press_ctrl_c(process)
        passed_on = STOP_MESSAGES[STOP_AT_EPISODE_END]
        wait_for(lambda: passed_on in log.read_text(), "the sweep passing the stop on",
                 process=process, log=log)  # fmt: skip
        gate.release_all()
        status, delay = exit_status(process)
    finally:
        gate.release_all()
        if process.poll() is None:
            process.kill()
    print(f"two-node Ray, populations: exit {delay:.1f} s after the release")
    assert status == 130, log.read_text()
    assert all(last_eval_step(plan.run_dir) < STEPS for plan in sweep.runs), "nothing left to do"
    assert_the_rerun_equals_the_local_sweep(ray_spec, sweep, log, options, tmp_path)


def test_a_run_whose_workers_keep_dying_fails_with_that_cause_and_the_node():
    lost = ray.exceptions.WorkerCrashedError()
    message = describe_failure(lost, "node 10.0.0.7 (3be944b1), pid 4242")
    assert message.startswith(
        "worker died on node 10.0.0.7 (3be944b1), pid 4242 (3 retries used up): "
        "WorkerCrashedError: The worker died unexpectedly"
    )
    assert "already holds a run" not in message
