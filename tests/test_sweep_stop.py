"""Stopping a sweep: Ctrl-C on the local backend, and the Ray backend's parts that need no Ray
(storage, version checks). The Ray backend itself is tested on a real cluster in
test_sweep_ray.py."""

import dataclasses
import shutil
from pathlib import Path

import pytest
import torch
from sweep_support import (
    STEPS,
    exit_status,
    last_eval_step,
    press_ctrl_c,
    progress_steps,
    progress_without_time,
    run_sweep_command,
    start_sweep,
    wait_for,
    write_spec,
)

from minisac.faults import Gate
from minisac.population_train import POPULATION_CHECKPOINT, train_population
from minisac.sweep import STOP_MESSAGES, load_spec, population_groups
from minisac.sweep_ray import (
    FolderSync,
    RemoteStopLevel,
    RunStore,
    VersionMismatch,
    check_versions,
    population_storage_name,
    train_population_from_storage,
    versions,
)
from minisac.train import STOP_AT_EPISODE_END, train

torch.set_num_threads(1)


@pytest.mark.interrupts
def test_ctrl_c_checkpoints_the_running_run_and_starts_no_new_one(tmp_path):
    spec = write_spec(tmp_path / "seeds.toml", tmp_path / "out", [0, 1], {"alpha": ["auto"]})
    sweep = load_spec(spec)
    log = tmp_path / "sweep.log"
    first = sweep.runs[0].run_dir
    # The first run is held just after its first checkpoint (step 200 of 800) while Ctrl-C is
    # pressed, and released once the sweep has passed the stop on (it says so after the level is
    # in the workers' shared memory): the run reads it at its next step and stops at its next
    # episode end (400), however fast this machine is.
    gate = Gate(tmp_path / "gate")
    gate.hold("checkpoint", 200)
    process = start_sweep(spec, log, "--workers", "1", gate=gate)
    gate.wait("checkpoint", 200, process=process, log=log, runs={first.name})
    press_ctrl_c(process)
    passed_on = STOP_MESSAGES[STOP_AT_EPISODE_END]
    wait_for(lambda: passed_on in log.read_text(), "the sweep passing the stop on", process, log)
    gate.release_all()
    gate.wait("stop", 201, process=process, log=log, runs={first.name})  # seen at once
    status, delay = exit_status(process)
    print(f"local backend: exit {delay:.1f} s after the release")
    assert status == 130, log.read_text()
    assert last_eval_step(first) < STEPS and progress_steps(first) == 400
    assert (first / "checkpoint.pt").exists() and (first / "buffer.pt").exists()
    started = sorted(p.name for p in (tmp_path / "out").iterdir() if p.is_dir())
    assert started == [sweep.runs[0].name], "a queued run started after Ctrl-C"
    assert "not started (the sweep was stopped)" in log.read_text()

    assert run_sweep_command(spec, log, "--workers", "1") == 0, log.read_text()
    assert "resumed at step 400" in (first / "COMMAND.txt").read_text()
    for plan in sweep.runs:  # each run exactly as if never interrupted
        reference = tmp_path / "reference" / plan.name
        train(dataclasses.replace(plan.config, out=str(reference)))
        assert progress_without_time(plan.run_dir) == progress_without_time(reference)


def test_a_ray_run_reads_the_stop_level_at_its_first_step_and_every_few_steps():
    levels = iter([1, 2, 0])  # what the sweep's control actor answers, read after read
    reads = []

    def read() -> int:
        reads.append(len(reads))
        return next(levels)

    level = RemoteStopLevel(read, every=4, gone=(StopIteration,))
    answers = [level() for _ in range(13)]
    assert reads == [0, 1, 2, 3]  # on calls 0, 4, 8 and 12: one remote read per `every` steps
    assert answers == [1, 1, 1, 1, 2, 2, 2, 2, 0, 0, 0, 0, 0]  # in between, the last level read
    # the fourth read raised StopIteration, here the controller being gone: the last level holds
    with pytest.raises(KeyError):  # any other error is the run's
        RemoteStopLevel(lambda: {}["level"])()


def test_a_worker_with_other_versions_is_refused_with_a_message():
    driver = {**versions(), "torch": "1.0.0"}
    with pytest.raises(VersionMismatch) as info:
        check_versions(driver, "The worker at node 10.0.0.7")
    message = str(info.value)
    assert "The worker at node 10.0.0.7 runs other versions than the driver" in message
    assert "torch 1.0.0 on the driver" in message and "requirements-ray.lock" in message
    check_versions(versions())  # the same versions pass


def test_storage_holds_ordinary_run_folders_at_any_fsspec_uri(tmp_path):
    spec = write_spec(tmp_path / "s.toml", tmp_path / "out", [0], {"alpha": [0.2]})
    plan = load_spec(spec).runs[0]
    train(plan.config, stop_after=200)  # a checkpoint and a buffer at step 200
    store = RunStore((tmp_path / "storage").as_uri())
    with FolderSync(store, plan.name, plan.run_dir, save_buffer=True):
        pass  # leaving it sends the folder
    assert store.files(plan.name) == sorted(
        p.relative_to(plan.run_dir).as_posix() for p in plan.run_dir.rglob("*") if p.is_file()
    )
    shutil.rmtree(plan.run_dir)
    store.pull(load_spec(spec))  # storage back into out/
    assert (plan.run_dir / "checkpoint.pt").exists() and (plan.run_dir / "buffer.pt").exists()
    assert train(plan.config, resume=True)["status"] == "finished"
    assert RunStore(tmp_path / "out").is_folder(tmp_path / "out")
    assert not store.is_folder(tmp_path / "out")


def test_a_temporary_file_renamed_during_the_copy_is_a_try_again_not_a_dead_sync(
    tmp_path, monkeypatch
):
    """The race the stress record at 14fa48d caught (docs/test-timing.md): ``atomic_save``
    renamed ``checkpoint.pt.tmp`` into place while the sync copied the run folder, the copy had
    listed the temporary file, ``copytree`` raised, and the sync thread died, so storage had no
    checkpoint until the run ended. Here the temporary file goes away inside every copy, by
    construction: it is not copied, and a file that vanishes mid-copy means "try again"."""
    spec = write_spec(tmp_path / "s.toml", tmp_path / "out", [0], {"alpha": [0.2]})
    plan = load_spec(spec).runs[0]
    train(plan.config, stop_after=200)
    temporary, log = plan.run_dir / "checkpoint.pt.tmp", plan.run_dir / "progress.csv"
    copytree = shutil.copytree

    def copy_while_train_writes(src, dst, *, vanishing, **options):
        def copy(source, destination, **kw):
            temporary.unlink(missing_ok=True)  # train's os.replace, between listing and copy
            if Path(source) == vanishing:
                vanishing.unlink()
            return shutil.copy2(source, destination, **kw)

        return copytree(src, dst, copy_function=copy, **options)

    store = RunStore((tmp_path / "storage").as_uri())
    sync = FolderSync(store, plan.name, plan.run_dir, save_buffer=True)
    temporary.write_bytes(b"half a checkpoint")
    monkeypatch.setattr(shutil, "copytree", lambda *a, **k: copy_while_train_writes(*a, vanishing=None, **k))  # fmt: skip
    assert sync.push()  # the temporary file was never in the copy
    assert "checkpoint.pt" in store.files(plan.name)
    assert not [name for name in store.files(plan.name) if name.endswith(".tmp")]
    monkeypatch.setattr(shutil, "copytree", lambda *a, **k: copy_while_train_writes(*a, vanishing=log, **k))  # fmt: skip
    assert sync.push() is False  # a file gone mid-copy: try again, not an exception
    log.write_text("step\n")
    monkeypatch.setattr(shutil, "copytree", copytree)
    assert sync.push()


def test_a_population_reaches_storage_and_resumes_from_it_in_a_fresh_folder(tmp_path):
    """What a Ray task does with a population (no Ray needed): fetch it from storage into a
    temporary folder, train it, send it back. Stopped at step 300, storage holds its
    checkpoint; the next call, in a new temporary folder (as a retry on another node),
    resumes from storage, and the runs end as an uninterrupted population's do."""
    spec = write_spec(tmp_path / "s.toml", tmp_path / "out", [0, 1], {"alpha": ["auto"]})
    sweep = load_spec(spec)
    (group,), alone = population_groups(sweep, [(plan, "new") for plan in sweep.runs])
    assert alone == []
    folder, configs = population_storage_name(group), [plan.config for plan in group.plans]
    store = RunStore((tmp_path / "storage").as_uri())
    calls = []

    def stop_from_step_300() -> int:  # once in each of two checks before the start, then per step
        calls.append(1)
        return int(len(calls) >= 302)  # asked after step 300

    command = ["python", "-m", "minisac", "sweep", "x", "--population", "on"]
    stopped = train_population_from_storage(
        folder, group.names, configs, command, store, stop_from_step_300
    )
    assert [o.status for o in stopped] == ["interrupted"] * 2
    assert POPULATION_CHECKPOINT in store.files(folder)
    assert "checkpoint.pt" not in store.files(group.names[0])  # a member's: only at the end
    assert not (tmp_path / "out").exists()  # nothing trained in out/: only storage has it
    again = train_population_from_storage(folder, group.names, configs, command, store, lambda: 0)
    assert [o.status for o in again] == ["finished"] * 2
    store.pull(sweep)
    reference = tmp_path / "reference"
    train_population(
        [dataclasses.replace(c, out=str(reference / Path(c.out).name)) for c in configs],
        reference,
    )
    for plan in sweep.runs:
        assert "resumed at step 300" in (plan.run_dir / "COMMAND.txt").read_text()
        assert progress_without_time(plan.run_dir) == progress_without_time(reference / plan.name)
        assert (plan.run_dir / "checkpoint.pt").exists()
