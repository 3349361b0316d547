"""Write one entry of results/seed_robustness.json: a notebook cell replayed for many seeds.

    python tools/seed_records.py nb03_training_margins

Each entry is the output of a replay function of ``tests/test_seed_robustness.py`` for a fixed
list of seeds, with the command, the commit, the date and the machine beside it, and the
checks of ``tests/test_seed_robustness_record.py`` recompute from it every figure that a
notebook quotes. The entries for notebooks 04 and 05 (``nb04_*``, ``nb05_*``) predate this
tool and keep their own layout.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "results" / "seed_robustness.json"
sys.path.insert(0, str(ROOT / "tests"))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import test_seed_robustness as replay  # noqa: E402
import torch  # noqa: E402

# entry -> (replay function's name, its seeds, whether it takes one seed or the whole list)
ENTRIES = {
    "nb03_training_margins": ("nb03_training_margins", range(40), "per seed"),
    "nb03_target_network": ("nb03_target_network_ratios", range(30), "per seed"),
    "nb00b_variance": ("nb00b_variance_ratios", range(1000, 1100), "all seeds"),
    "nb01_score_function": ("nb01_score_function_growth", range(1, 301), "all seeds"),
}


def replayed_runs(entry: str) -> list[dict]:
    """The replay function's results, one dict per seed, each with its ``seed``."""
    name, seeds, calling = ENTRIES[entry]
    function = getattr(replay, name)
    if calling == "per seed":
        results = []
        for seed in seeds:
            results.append(function(seed))
            print(f"{entry}: seed {seed} done", file=sys.stderr, flush=True)
    else:
        results = function(list(seeds))
    return [{"seed": seed, **result} for seed, result in zip(seeds, results, strict=True)]


def provenance(entry: str, started: str) -> str:
    name, seeds, _ = ENTRIES[entry]
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    return (
        f"tests/test_seed_robustness.py::{name} for seeds {seeds.start}-{seeds.stop - 1}, by "
        f"`python tools/seed_records.py {entry}` at commit {commit}, started {started}, one "
        "torch thread"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("entry", choices=sorted(ENTRIES), help="which entry to (re)write")
    parser.add_argument("--machine-note", default="", help="what else ran on the machine")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    runs = replayed_runs(args.entry)
    how = provenance(args.entry, started)
    if args.machine_note:
        how += f"; {args.machine_note}"
    record = json.loads(RECORD.read_text())  # read after the runs: other entries may have changed
    record[args.entry] = {"how": how, "runs": runs}
    RECORD.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {args.entry} ({len(runs)} seeds) to {RECORD.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
