# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 00 · Setup check
#
# Run this notebook first (*Run → Run All Cells*). It checks that every package the course needs is installed, that the two environments of notebooks 04 and 05 can be created, and that MuJoCo can render offscreen. Every line says `ok` or `FIX`; a `FIX` line is followed by what to do. When the last line says *All good*, go on to notebook 01.

# %%
import os

# MuJoCo picks its OpenGL backend when it is first imported: choose offscreen EGL before that.
os.environ.setdefault("MUJOCO_GL", "egl")

import sys

import matplotlib.pyplot as plt

from minisac import setup_check

print("Python", sys.version.split()[0])
packages = setup_check.check_packages()
print(setup_check.report(packages))

# %% [markdown]
# ## The environments
#
# * **PointMaze_UMaze-v3** (Gymnasium-Robotics): a ball rolls through a U-shaped maze towards a goal. Its observation is a dictionary, `observation` (position and velocity), `achieved_goal` and `desired_goal`; the reward is sparse, 1 on reaching the goal.
# * **HumanoidStandup-v5** (MuJoCo): a humanoid lying on the floor must stand up; 348 observations, 17 joint torques bounded to ±0.4.

# %%
maze, maze_frame = setup_check.check_environment("PointMaze_UMaze-v3")
humanoid, humanoid_frame = setup_check.check_environment("HumanoidStandup-v5")
print(setup_check.report([maze, humanoid]))

# %%
frames = [("PointMaze_UMaze-v3", maze_frame), ("HumanoidStandup-v5", humanoid_frame)]
fig, axes = plt.subplots(1, 2, figsize=(8, 4))
for ax, (name, frame) in zip(axes, frames):
    if frame is not None:
        ax.imshow(frame)
    ax.set_title(name)
    ax.axis("off")
plt.show()

# %%
# The whole check in one line, for the record (and for the automated tests):
problems = [f.name for f in packages + [maze, humanoid] if not f.ok]
assert not problems, f"fix these first: {problems}"
print("All good: go on to notebook 01.")
