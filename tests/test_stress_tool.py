"""tools/stress.py (`make stress`): one idle and one loaded run of a small selection, counted."""

import importlib.util
import json
from pathlib import Path

STRESS = Path(__file__).resolve().parents[1] / "tools" / "stress.py"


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
