"""Writes notebooks/00_setup_check.ipynb. Execute it afterwards (see README, Contributing)."""

from pathlib import Path

from nbformat.v4 import new_code_cell, new_markdown_cell
from nbgen import write_notebook

cells = [
    new_markdown_cell(
        "# 00 · Setup check\n\n"
        "Run this notebook first (*Run → Run All Cells*). It checks that every package the course "
        "needs is installed, that the two environments of Stage 3 can be created, and that MuJoCo "
        "can render offscreen. Every line says `ok` or `FIX`; a `FIX` line is followed by what to "
        "do. When the last line says *All good*, go on to notebook 01."
    ),
    new_code_cell(
        "import os\n\n"
        "# MuJoCo picks its OpenGL backend when it is first imported: choose offscreen EGL before that.\n"
        'os.environ.setdefault("MUJOCO_GL", "egl")\n\n'
        "import sys\n\n"
        "import matplotlib.pyplot as plt\n\n"
        "from minisac import setup_check\n\n"
        'print("Python", sys.version.split()[0])\n'
        "packages = setup_check.check_packages()\n"
        "print(setup_check.report(packages))"
    ),
    new_markdown_cell(
        "## The environments\n\n"
        "* **PointMaze_UMaze-v3** (Gymnasium-Robotics): a ball rolls through a U-shaped maze towards "
        "a goal. Its observation is a dictionary, `observation` (position and velocity), "
        "`achieved_goal` and `desired_goal`; the reward is sparse, 1 on reaching the goal.\n"
        "* **HumanoidStandup-v5** (MuJoCo): a humanoid lying on the floor must stand up; 348 "
        "observations, 17 joint torques bounded to ±0.4."
    ),
    new_code_cell(
        'maze, maze_frame = setup_check.check_environment("PointMaze_UMaze-v3")\n'
        'humanoid, humanoid_frame = setup_check.check_environment("HumanoidStandup-v5")\n'
        "print(setup_check.report([maze, humanoid]))"
    ),
    new_code_cell(
        'frames = [("PointMaze_UMaze-v3", maze_frame), ("HumanoidStandup-v5", humanoid_frame)]\n'
        "fig, axes = plt.subplots(1, 2, figsize=(8, 4))\n"
        "for ax, (name, frame) in zip(axes, frames):\n"
        "    if frame is not None:\n"
        "        ax.imshow(frame)\n"
        "    ax.set_title(name)\n"
        '    ax.axis("off")\n'
        "plt.show()"
    ),
    new_code_cell(
        "# The whole check in one line, for the record (and for the automated tests):\n"
        "problems = [f.name for f in packages + [maze, humanoid] if not f.ok]\n"
        'assert not problems, f"fix these first: {problems}"\n'
        'print("Setup complete.")'
    ),
]
out = Path(__file__).resolve().parent.parent / "notebooks" / "00_setup_check.ipynb"
write_notebook(cells, out)
print("wrote", out)
