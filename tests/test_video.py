"""`evaluate --video` works, from the lock, on the environments the course uses: Pendulum-v1
(classic control, drawn by pygame) and a MuJoCo one (PointMaze), on shipped checkpoints."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize(
    "run, steps",
    [("pendulum_sac_s0", 200), ("pointmaze_umaze_her_s0", 300)],
)
def test_evaluate_writes_a_video_of_the_episode(tmp_path, run, steps):
    video = tmp_path / f"{run}.gif"
    command = [sys.executable, "-m", "minisac", "evaluate", str(ROOT / "results" / run)]
    command += ["--episodes", "1", "--video", str(video)]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 1, f"evaluate printed more than its JSON line: {lines}"
    assert json.loads(lines[0])["episodes"] == 1
    frames = imageio.mimread(video, memtest=False)
    assert len(frames) > 1 and len(frames) <= steps + 1
    height, width, channels = frames[0].shape
    assert height > 32 and width > 32 and channels in (3, 4)
    assert any((frame != frames[0]).any() for frame in frames[1:]), "every frame is the same"
