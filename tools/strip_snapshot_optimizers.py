"""Drop optimiser states from agent snapshots written before snapshots were networks-only.

The networks and log α are copied unchanged (bit for bit), so everything a snapshot is used for
(acting, querying the critic) gives the same numbers; the files shrink to about a third:

    .venv/bin/python tools/strip_snapshot_optimizers.py results/sweeps
"""

import sys
from pathlib import Path

import torch

from minisac.runio import atomic_save

for root in map(Path, sys.argv[1:]):
    for path in sorted(root.rglob("snapshots/step_*.pt")):
        snapshot = torch.load(path, weights_only=False)
        agent = snapshot["agent"]
        if not any(k.endswith("_optimizer") for k in agent):
            continue
        snapshot["agent"] = {k: v for k, v in agent.items() if not k.endswith("_optimizer")}
        atomic_save(snapshot, path)
        print("stripped", path)
