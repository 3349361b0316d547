"""The fault-injection gate (minisac.faults): runs report their points, are held until released,
and a wait on a process that has exited fails at once."""

import json
import os
import subprocess
import sys

import pytest

from minisac import faults
from minisac.faults import Gate

pytestmark = pytest.mark.interrupts  # a process it starts is held, killed or stopped

# A process that reaches the checkpoint point of a run called "run_a" at step 200, then exits.
REACH = "from minisac import faults; faults.reached('checkpoint', 'out/run_a', 200)"


def start(code: str, gate: Gate, **extra: str) -> subprocess.Popen:
    env = {**os.environ, **gate.env(), **extra}
    return subprocess.Popen([sys.executable, "-c", code], env=env, stderr=subprocess.PIPE)


def test_without_the_variable_nothing_is_written_and_nothing_waits(tmp_path, monkeypatch):
    monkeypatch.delenv(faults.GATE_VARIABLE, raising=False)
    gate = Gate(tmp_path / "gate")
    gate.hold("checkpoint", 200)  # a hold nobody reports to
    faults.reached("checkpoint", tmp_path / "run_a", 200)  # returns at once
    assert sorted(p.name for p in gate.folder.iterdir()) == ["hold@checkpoint@200"]


def test_a_held_run_waits_until_released_and_reports_its_pid(tmp_path):
    gate = Gate(tmp_path / "gate")
    gate.hold("checkpoint", 200)
    process = start(REACH, gate)
    [marker] = gate.wait("checkpoint", 200, process=process)
    assert marker == {"run": "run_a", "point": "checkpoint", "step": 200, "pid": process.pid}
    assert process.poll() is None  # held: it cannot exit before the release
    gate.release("checkpoint", 200)
    assert process.wait(timeout=900) == 0
    assert gate.markers("stop") == []


def test_an_unheld_point_only_leaves_its_marker(tmp_path):
    gate = Gate(tmp_path / "gate")
    gate.hold("checkpoint", 400)  # another step: not this one
    process = start(REACH, gate)
    assert process.wait(timeout=900) == 0
    assert json.loads((gate.folder / "run_a@checkpoint@200.json").read_text())["step"] == 200


def test_a_wait_on_a_process_that_exited_fails_at_once_with_its_log(tmp_path):
    gate = Gate(tmp_path / "gate")
    log = tmp_path / "log.txt"
    log.write_text("the run's last words")
    process = start("raise SystemExit(3)", gate)
    process.wait(timeout=900)
    with pytest.raises(AssertionError, match="(?s)exited with 3.*the run's last words"):
        gate.wait("checkpoint", 200, process=process, log=log, timeout=900)


def test_a_run_held_past_its_limit_gives_up_with_a_message(tmp_path):
    gate = Gate(tmp_path / "gate")
    gate.hold("checkpoint", 200)
    process = start(REACH, gate, **{faults.MAX_HOLD_VARIABLE: "0"})
    _, err = process.communicate(timeout=900)
    assert process.returncode == 1
    assert "was held at checkpoint step 200" in err.decode()


def test_unknown_points_are_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown fault-injection point 'reset'"):
        Gate(tmp_path).hold("reset", 1)
