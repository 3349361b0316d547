"""Run-folder I/O (minisac.runio) and the machine record (minisac.machine)."""

import json
import math
import subprocess

import numpy as np
import pytest
import torch

import minisac.machine
import minisac.runio
from minisac.machine import default_threads, instruction_set_level, machine_info
from minisac.runio import (
    CsvLog,
    atomic_save,
    config_record,
    read_csv,
    snapshot_path,
    snapshot_steps,
    truncate_csv,
    write_command_file,
    write_config,
)

FIELDS = ["step", "value", "note"]


# ----------------------------------------------------------------------------------------------
# CSV logs
# ----------------------------------------------------------------------------------------------
def test_csv_floats_come_back_exactly_and_empty_cells_as_nan(tmp_path):
    path = tmp_path / "log.csv"
    log = CsvLog(path, FIELDS)
    values = [0.1 + 0.2, -1e-300, math.pi]
    for step, value in enumerate(values):
        log.write({"step": step, "value": value, "note": ""})
    log.close()
    table = read_csv(path)
    assert table["value"].tolist() == values  # repr round-trips every bit
    assert table["step"].tolist() == [0.0, 1.0, 2.0] and np.isnan(table["note"]).all()


def test_csv_log_appends_without_a_second_header(tmp_path):
    path = tmp_path / "log.csv"
    for step in (1, 2):
        log = CsvLog(path, FIELDS)
        log.write({"step": step, "value": 0.5, "note": 7})
        log.close()
    assert path.read_text().splitlines()[0] == "step,value,note"
    assert read_csv(path)["step"].tolist() == [1.0, 2.0]


def test_truncate_keeps_the_rows_up_to_a_step(tmp_path):
    path = tmp_path / "log.csv"
    log = CsvLog(path, FIELDS)
    for step in (100, 200, 300):
        log.write({"step": step, "value": 1.0, "note": ""})
    log.close()
    truncate_csv(path, FIELDS, max_step=200)
    assert read_csv(path)["step"].tolist() == [100.0, 200.0]
    truncate_csv(tmp_path / "missing.csv", FIELDS, max_step=0)  # a header only
    assert read_csv(tmp_path / "missing.csv") == {}


# ----------------------------------------------------------------------------------------------
# Checkpoints, snapshots, records
# ----------------------------------------------------------------------------------------------
def test_atomic_save_leaves_only_the_file(tmp_path):
    atomic_save({"x": torch.arange(3)}, tmp_path / "checkpoint.pt")
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]
    assert torch.equal(torch.load(tmp_path / "checkpoint.pt")["x"], torch.arange(3))


def test_snapshot_paths_and_steps(tmp_path):
    assert snapshot_path(tmp_path, 2500).name == "step_0002500.pt"
    for step in (20000, 500):
        snapshot_path(tmp_path, step).parent.mkdir(exist_ok=True)
        snapshot_path(tmp_path, step).write_bytes(b"")
    assert snapshot_steps(tmp_path) == [500, 20000] and snapshot_steps(tmp_path / "no") == []


def test_config_record_and_command_file(tmp_path):
    record = config_record({"seed": 4, "env_id": "Pendulum-v1"}, ["python", "-m", "x", "a b"])
    write_config(tmp_path, record)
    assert json.loads((tmp_path / "config.json").read_text())["machine"] == record["machine"]
    command = tmp_path / "COMMAND.txt"
    write_command_file(command, record, resumed_at=None)
    write_command_file(command, record, resumed_at=300, buffer_restored=True)
    lines = command.read_text().splitlines()
    assert lines[0] == "python -m x 'a b'" and lines[1] == "seed: 4"
    assert lines[4].startswith("resumed at step 300: python -m x") and lines[4].endswith(
        "; buffer: restored"
    )


def _commit_all(repo):
    for command in (["add", "-A"], ["commit", "-qm", "c"]):
        identity = ["-c", "user.name=t", "-c", "user.email=t@example.org"]
        subprocess.run(["git", *identity, *command], cwd=repo, check=True, capture_output=True)


def test_git_dirty_marks_package_code_that_is_not_the_commits(tmp_path, monkeypatch):
    """The commit named beside a run vouches for its code only when git_dirty() is False."""
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path.parent))  # no repo above
    subprocess.run(["git", "init", "-q", str(tmp_path / "repo")], check=True)
    repo = tmp_path / "repo"
    (repo / "minisac").mkdir()
    (repo / "minisac/train.py").write_text("STEPS = 1\n")
    _commit_all(repo)
    monkeypatch.setattr(minisac.runio, "PACKAGE_ROOT", repo)
    commit = minisac.runio.git_commit()
    assert len(commit) == 40 and minisac.runio.git_dirty() is False
    (repo / "results").mkdir()
    (repo / "results/eval.csv").write_text("step\n")  # a run's outputs are not its code
    assert minisac.runio.git_dirty() is False and minisac.runio.git_description() == commit
    (repo / "minisac/train.py").write_text("STEPS = 2\n")  # an edit not committed
    assert minisac.runio.git_description() == f"{commit} (with uncommitted changes)"
    record = config_record({"seed": 0}, ["python"])
    assert record["git_commit"] == commit and record["git_dirty"] is True
    write_command_file(tmp_path / "COMMAND.txt", record, resumed_at=None)
    line = (tmp_path / "COMMAND.txt").read_text().splitlines()[2]
    assert line == f"git commit: {commit} (with uncommitted changes)"
    _commit_all(repo)
    (repo / "minisac/new_module.py").write_text("")  # a file git does not track yet
    assert minisac.runio.git_dirty() is True and minisac.runio.git_commit() != commit
    monkeypatch.setattr(minisac.runio, "PACKAGE_ROOT", tmp_path)  # not a checkout
    assert minisac.runio.git_commit() is None and minisac.runio.git_dirty() is None
    assert minisac.runio.git_description() == "unknown"


# ----------------------------------------------------------------------------------------------
# The machine
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "flags, level",
    [
        ({"sse4_2", "avx", "avx2", "avx512f", "avx512bw"}, "avx512"),
        ({"sse4_2", "avx", "avx2", "fma"}, "avx2"),  # e.g. AMD EPYC before Zen 4
        ({"sse4_2"}, "sse4.2"),
        ({"fp", "asimd"}, "neon"),  # aarch64, e.g. a Linux VM on Apple silicon
        (set(), "unknown"),
    ],
)
def test_instruction_set_level(flags, level):
    assert instruction_set_level(flags) == level


def test_cpuinfo_parses_model_and_flags(tmp_path):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nmodel name\t: Some CPU 9000\nflags\t\t: fpu avx2 sse4_2\n")
    assert minisac.machine._cpuinfo(cpuinfo) == ("Some CPU 9000", {"fpu", "avx2", "sse4_2"})
    assert minisac.machine._cpuinfo(tmp_path / "absent") == (None, set())


def test_machine_info_records_cpu_threads_and_versions(monkeypatch):
    monkeypatch.setenv("MKL_CBWR", "COMPATIBLE")
    info = machine_info()
    assert info["torch_threads"] == torch.get_num_threads()
    assert info["torch_version"] == torch.__version__
    assert info["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert info["mkl_version"] is None or info["mkl_version"][0].isdigit()
    assert info["mujoco_version"] and info["cpu_model"] and info["usable_cpus"] >= 1
    assert info["numeric_env"]["MKL_CBWR"] == "COMPATIBLE"
    json.dumps(info)  # plain data


def test_default_threads_caps_the_usable_cpus_and_obeys_omp_num_threads(monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    for cpus in (1, 2, 3, 16):
        monkeypatch.setattr(minisac.machine, "usable_cpus", lambda cpus=cpus: cpus)
        assert default_threads() == min(cpus, minisac.machine.THREADS_CAP)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert default_threads() == 3
    monkeypatch.setenv("OMP_NUM_THREADS", "")  # set but empty: ignored, as torch ignores it
    assert default_threads() == min(16, minisac.machine.THREADS_CAP)
