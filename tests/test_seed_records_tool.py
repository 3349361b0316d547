"""tools/seed_records.py: one entry of results/seed_robustness.json rewritten, the others kept."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import seed_records  # noqa: E402


@pytest.fixture
def tool(tmp_path, monkeypatch):
    record = tmp_path / "seed_robustness.json"
    record.write_text(json.dumps({"other": {"how": "kept", "runs": []}}))
    monkeypatch.setattr(seed_records, "RECORD", record)
    monkeypatch.setattr(seed_records, "ROOT", tmp_path)
    monkeypatch.setattr(
        seed_records.replay, "margins_of", lambda seed: {"m": seed / 10}, raising=False
    )
    monkeypatch.setattr(
        seed_records.replay, "ratios_of", lambda seeds: [{"r": s} for s in seeds], raising=False
    )
    monkeypatch.setitem(seed_records.ENTRIES, "per_seed", ("margins_of", range(3, 5), "per seed"))
    monkeypatch.setitem(seed_records.ENTRIES, "batch", ("ratios_of", range(7, 9), "all seeds"))
    return record


def test_an_entry_holds_every_seed_and_says_how_it_was_made(tool):
    assert seed_records.main(["per_seed", "--machine-note", "a quiet machine"]) == 0
    record = json.loads(tool.read_text())
    assert record["other"] == {"how": "kept", "runs": []}
    entry = record["per_seed"]
    assert entry["runs"] == [{"seed": 3, "m": 0.3}, {"seed": 4, "m": 0.4}]
    how = entry["how"]
    assert "margins_of for seeds 3-4" in how and "seed_records.py per_seed" in how
    assert "at commit " in how and how.endswith("a quiet machine")


def test_a_replay_of_the_whole_list_is_split_by_seed(tool):
    seed_records.main(["batch"])
    assert json.loads(tool.read_text())["batch"]["runs"] == [
        {"seed": 7, "r": 7},
        {"seed": 8, "r": 8},
    ]


def test_an_unknown_entry_is_refused_with_the_known_ones(tool, capsys):
    with pytest.raises(SystemExit):
        seed_records.main(["nb99_nothing"])
    assert "nb03_training_margins" in capsys.readouterr().err
