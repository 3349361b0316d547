"""Drop the optimiser states from agent snapshots and from shipped run checkpoints.

The networks, log α and everything else in the file are copied unchanged (bit for bit), so
everything a shipped file is used for (acting, evaluating, querying the critic) gives the same
numbers, and the files shrink to about a third. A stripped ``checkpoint.pt`` can still be
resumed: ``train --resume`` warns that Adam restarts from zero (the run then differs from an
uninterrupted one), as it does for a run saved without its replay buffer.

    .venv/bin/python tools/strip_snapshot_optimizers.py results
"""

import sys
from pathlib import Path

import torch

from minisac.runio import atomic_save


def networks_only(agent: dict) -> dict:
    """The agent's state without its ``*_optimizer`` entries."""
    return {k: v for k, v in agent.items() if not k.endswith("_optimizer")}


def strip(path: Path) -> bool:
    """Strip one snapshot or checkpoint in place (the agent's state is under ``"agent"``)."""
    state = torch.load(path, weights_only=False)
    if not any(k.endswith("_optimizer") for k in state["agent"]):
        return False
    state["agent"] = networks_only(state["agent"])
    atomic_save(state, path)
    return True


if __name__ == "__main__":
    for root in map(Path, sys.argv[1:]):
        for path in sorted([*root.rglob("snapshots/step_*.pt"), *root.rglob("checkpoint.pt")]):
            before = path.stat().st_size
            if strip(path):
                print(f"stripped {path}: {before / 1e6:.1f} -> {path.stat().st_size / 1e6:.1f} MB")
