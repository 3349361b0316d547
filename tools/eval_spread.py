"""Measure how far each shipped checkpoint's evaluation moves under the numeric profiles.

For every run under results/, evaluates its checkpoint (the episodes of its last evaluation) in a
fresh process per profile of tools/portability.py, and prints the relative difference from the
value stored in its eval.csv, which was recorded on another CPU. The tolerances of
tests/test_shipped_results.py and notebook 05 come from this table.

    python tools/eval_spread.py [--profile NAME ...] [--runs NAME ...] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from portability import PROFILES, profile_environment  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
EVALUATE = """
import json, os, sys, torch
from minisac.train import evaluate, read_csv
torch.set_num_threads(int(os.environ.get("MINISAC_TEST_THREADS", "1")))
run = sys.argv[1]
config = json.load(open(run + "/config.json"))
result = evaluate(run, episodes=config["eval_episodes"])
stored = read_csv(run + "/eval.csv")
print(json.dumps({"mean_return": result["mean_return"], "success_rate": result["success_rate"],
                  "stored_return": float(stored["mean_return"][-1]),
                  "stored_success": float(stored["success_rate"][-1])}))
"""


def evaluate_under(profile: str, run: Path) -> dict:
    """One evaluation of a shipped run in a fresh process with the profile's environment."""
    result = subprocess.run(
        [sys.executable, "-c", EVALUATE, str(run)],
        cwd=ROOT,
        env=profile_environment(profile),
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(result.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", action="append", choices=sorted(PROFILES))
    parser.add_argument("--runs", nargs="+")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    runs = (
        [ROOT / "results" / r for r in args.runs]
        if args.runs
        else sorted(p.parent for p in (ROOT / "results").glob("*/checkpoint.pt"))
    )
    table = {}
    for run in runs:
        for profile in args.profile or list(PROFILES):
            r = evaluate_under(profile, run)
            rel = abs(r["mean_return"] - r["stored_return"]) / abs(r["stored_return"])
            table.setdefault(run.name, {})[profile] = {**r, "rel_diff": rel}
            print(
                f"{run.name:28s} {profile:15s} return {r['mean_return']:.6g} "
                f"(stored {r['stored_return']:.6g}, rel diff {rel:.1e}) "
                f"success {r['success_rate']} (stored {r['stored_success']})",
                flush=True,
            )
    if args.json:
        args.json.write_text(json.dumps(table, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
