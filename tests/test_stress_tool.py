"""tools/stress.py (`make stress`): one idle and one loaded run of a small selection, counted;
a stopped run resumed, and refused when the code it tested has changed."""

import importlib.util
import json
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STRESS = ROOT / "tools" / "stress.py"


def load_tool():
    spec = importlib.util.spec_from_file_location("stress", STRESS)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_one_repeat_counts_each_test_idle_and_loaded(tmp_path):
    out = tmp_path / "stress.json"
    selection = ["tests/test_faults.py", "-k", "unknown_points or without_the_variable"]
    status = load_tool().main(
        ["--repeats", "1", "--burners", "1", "--out", str(out), "--", *selection]
    )
    assert status == 0
    summary = json.loads(out.read_text())["summary"]
    for kind in ("idle", "loaded"):
        assert len(summary[kind]) == 2, summary[kind]
        assert all(row["passed"] == row["runs"] == 1 for row in summary[kind].values())


def test_a_failing_test_is_counted_with_its_reason():
    tool = load_tool()
    runs = [{"t::a": (True, 1.0, "")}, {"t::a": (False, 3.0, "AssertionError: no")}]
    row = tool.summarise(runs)["t::a"]
    assert (row["passed"], row["runs"], row["median_s"]) == (1, 2, 2.0)
    assert row["failures"] == ["AssertionError: no"]


SELECTION = ["--", "tests/test_faults.py", "-k", "unknown_points"]


def test_a_stopped_run_resumes_up_to_the_repeats_asked_for(tmp_path, monkeypatch):
    out = tmp_path / "stress.json"
    tool = load_tool()
    # as if the working tree were its commit (a contributor's uncommitted edits would differ)
    monkeypatch.setattr(tool, "changed_since", lambda commit, tests: [])
    assert tool.main(["--repeats", "1", "--burners", "1", "--out", str(out), *SELECTION]) == 0
    assert (
        tool.main(["--repeats", "2", "--burners", "1", "--out", str(out), "--resume", *SELECTION])
        == 0
    )
    record = json.loads(out.read_text())
    assert [len(record["runs"][kind]) for kind in ("idle", "loaded")] == [2, 2]
    assert len(record["sessions"]) == 2
    assert all(
        row["runs"] == 2 for kind in ("idle", "loaded") for row in record["summary"][kind].values()
    )


def test_resuming_refuses_a_record_of_other_code(tmp_path):
    tool = load_tool()
    first = subprocess.run(
        ["git", "rev-list", "--max-parents=0", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.split()
    if not first:
        pytest.skip("a shallow clone has no first commit to compare with")
    record = {
        "commit": first[0],
        "sessions": [],
        "runs": {"idle": [{"tests.test_faults::t": [True, 1.0, ""]}], "loaded": []},
    }
    out = tmp_path / "stress.json"
    out.write_text(json.dumps(record))
    with pytest.raises(SystemExit, match="cannot resume .* minisac/"):
        tool.main(["--repeats", "1", "--out", str(out), "--resume", *SELECTION])


def test_the_file_of_a_test_id():
    tool = load_tool()
    assert tool.file_of_test("tests.test_cli::test_x") == "tests/test_cli.py"
    assert tool.file_of_test("tests.e2e.test_site::test_y") == "tests/e2e/test_site.py"


def test_resuming_refuses_another_number_of_burners(tmp_path, monkeypatch, capsys):
    out = tmp_path / "stress.json"
    tool = load_tool()
    monkeypatch.setattr(tool, "changed_since", lambda commit, tests: [])
    out.write_text(json.dumps({"commit": "abc", "burners": 2, "sessions": [], "runs": {
        "idle": [], "loaded": []}}))  # fmt: skip
    with pytest.raises(SystemExit):
        tool.main(["--repeats", "1", "--burners", "1", "--out", str(out), "--resume", *SELECTION])
    assert "was loaded with --burners 2, not 1" in capsys.readouterr().err
