"""Training and evaluation loops, with run folders that can be resumed exactly.

The run folder's files are described in :mod:`minisac.runio`. :func:`train` reads as the SAC
paper's Algorithm 1 with bookkeeping around it::

    run = _open_run(...)              # a fresh run, or one restored from its checkpoint
    while run.step < steps:
        done = _act_and_step(run)     # one environment step into the replay buffer
        _learn(run)                   # the SAC updates due at this step (updates_due)
        _scheduled_work(run)          # evaluations and snapshots that fall on this step
        if done:
            _end_episode(run, ...)    # a progress.csv row; a checkpoint when one is due
            obs = env.reset()

**Exact resume.** Checkpoints are written at episode boundaries (after the last transition of
an episode is stored, before the next reset), so the environment's only state is its random
generator, which the checkpoint stores. Resuming restores the agent, the optimisers, the numpy
and torch generators and (with ``save_buffer``) the buffer, truncates the CSVs to the
checkpoint's step, and continues exactly as the uninterrupted run would (same machine and
thread count: ``config.json`` records both). SIGINT asks the run to stop at the end of the
current episode with a checkpoint; a second SIGINT stops at once (the last checkpoint remains).
Code that drives ``train`` (a sweep's worker) asks the same through ``should_stop``, a callable
the loop calls after every step. Only ``time_s`` differs between two identical runs.

**Random numbers.** ``torch.manual_seed(seed)`` seeds the network initialisation and the
policy's samples; ``numpy.random.default_rng(seed)`` draws the warm-up actions and the
minibatches; the environment's first reset takes ``seed``.
"""

from __future__ import annotations

import json
import signal
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from minisac import faults
from minisac.buffer import ReplayBuffer
from minisac.distributions import ActionBounds
from minisac.envs import check_env_id, goal_reward_function, make_env
from minisac.runio import (
    BUFFER,
    CHECKPOINT,
    CsvLog,
    atomic_save,
    config_record,
    find_results_dir,
    read_csv,
    snapshot_path,
    snapshot_steps,
    truncate_csv,
    write_command_file,
    write_config,
)
from minisac.sac import SAC, NonFiniteLossError, SACConfig

if TYPE_CHECKING:
    import gymnasium as gym
    from tqdm import tqdm

# What the notebooks import from here; find_results_dir, read_csv and snapshot_steps live in
# minisac.runio and are re-exported for them.
__all__ = [
    "TrainConfig",
    "evaluate",
    "find_results_dir",
    "load_agent",
    "read_csv",
    "run_episodes",
    "snapshot_steps",
    "train",
]

PROGRESS_FIELDS = [
    "step",
    "time_s",
    "episode",
    "episode_return",
    "episode_length",
    "success",
    "alpha",
    "entropy",
    "q_loss",
    "actor_loss",
    "alpha_loss",
    "q_mean",
    "updates",
]
EVAL_FIELDS = ["step", "time_s", "mean_return", "std_return", "success_rate", "mean_length"]
STAT_KEYS = ["alpha", "entropy", "q_loss", "actor_loss", "alpha_loss", "q_mean"]
EVAL_SEED_OFFSET = 100_000  # evaluation episodes use seed + this, never the training seed
# Stop levels, what ``should_stop()`` answers (see :func:`train`); a sweep passes its own on.
KEEP_GOING = 0
STOP_AT_EPISODE_END = 1  # at the end of this episode, with a checkpoint (True means this)
STOP_NOW = 2  # after this step, without a new checkpoint: the last one remains
STOP_LEVELS = (KEEP_GOING, STOP_AT_EPISODE_END, STOP_NOW)


@dataclass
class TrainConfig:
    """Everything a run needs. ``sac`` holds the agent's hyper-parameters.

    ``torch_threads`` defaults to 1 so that runs started from Python (notebooks, sweeps) are
    single-threaded; the command line's default is :func:`minisac.machine.default_threads`.
    """

    env_id: str
    steps: int
    seed: int = 0
    out: str | None = None
    her: bool = False
    her_k: int = 4
    eval_every: int = 10_000
    eval_episodes: int = 10
    checkpoint_every: int = 10_000
    save_buffer: bool = False
    snapshot_every: int = 0  # 0: no snapshots
    torch_threads: int = 1
    progress_bar: bool | None = None  # None: only when stderr is a terminal
    env_kwargs: dict = field(default_factory=dict)
    sac: SACConfig = field(default_factory=SACConfig)

    def __post_init__(self) -> None:
        if isinstance(self.sac, dict):
            self.sac = SACConfig(**self.sac)
        self.validate()

    def validate(self) -> None:
        """Raise ValueError, naming the setting, unless every field is in range."""
        for name in ("steps", "eval_episodes", "checkpoint_every", "torch_threads", "her_k"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}.")
        for name, zero in (("eval_every", "only at the end"), ("snapshot_every", "no snapshots")):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or value < 0:
                raise ValueError(f"{name} must be an integer >= 0 (0 = {zero}), got {value!r}.")
        if not isinstance(self.seed, int | np.integer) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}.")
        check_env_id(self.env_id)

    def to_dict(self) -> dict:
        return asdict(self)


# ----------------------------------------------------------------------------------------------
# Environment random state (what a checkpoint needs to resume an environment exactly)
# ----------------------------------------------------------------------------------------------
def _env_generators(env) -> list:
    """The numpy generators that drive an env's resets (the env and any inner env)."""
    base = env.unwrapped
    gens = [base]
    for value in vars(base).values():
        if hasattr(value, "unwrapped") and hasattr(value, "_np_random") and value is not base:
            gens.append(value)
    return gens


def env_rng_state(env) -> list:
    """The bit-generator states of :func:`_env_generators` (None where not yet seeded)."""
    return [
        None if g._np_random is None else g._np_random.bit_generator.state
        for g in _env_generators(env)
    ]


def set_env_rng_state(env, states: list) -> None:
    """Put back states taken by :func:`env_rng_state`."""
    for g, state in zip(_env_generators(env), states, strict=True):
        if state is not None:
            gen = np.random.Generator(np.random.PCG64())
            gen.bit_generator.state = state
            g._np_random = gen


# ----------------------------------------------------------------------------------------------
# Evaluation
# ----------------------------------------------------------------------------------------------
def run_episodes(
    agent: SAC,
    env_id: str,
    episodes: int,
    seed: int,
    env_kwargs: dict | None = None,
    video: str | None = None,
) -> dict:
    """Deterministic episodes (action tanh(mean)); returns plain data."""
    if int(episodes) < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes}.")
    env = make_env(
        env_id, seed=None, render_mode="rgb_array" if video else None, **(env_kwargs or {})
    )
    bounds = ActionBounds.from_space(env.action_space)
    returns, lengths, successes, frames = [], [], [], []
    for episode in range(int(episodes)):
        obs, info = env.reset(seed=int(seed) + episode)
        done, ret, length, success = False, 0.0, 0, False
        while not done:
            if video:
                frames.append(_render(env, env_id))
            action = agent.act(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(bounds.to_env(action))
            ret += float(reward)
            length += 1
            success = success or bool(info.get("success", info.get("is_success", False)))
            done = terminated or truncated
        returns.append(ret)
        lengths.append(length)
        successes.append(success)
    env.close()
    if video:
        _write_video(video, frames, fps=env.metadata.get("render_fps", 30))
    return {
        "episodes": int(episodes),
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "success_rate": float(np.mean(successes)),
        "mean_length": float(np.mean(lengths)),
        "returns": [float(r) for r in returns],
    }


def _render(env, env_id: str):
    try:
        return env.render()
    except Exception as err:  # noqa: BLE001  (e.g. pygame missing for classic-control envs)
        raise ValueError(f"cannot render {env_id} offscreen for --video: {err}") from err


def _write_video(path: str, frames: list, fps: int) -> None:
    import imageio.v2 as imageio

    suffix = Path(path).suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"--video must end in .mp4 or .gif, got {path!r}.")
    try:
        if suffix == ".gif":
            imageio.mimsave(path, frames, duration=1000 / fps, loop=0)
        else:
            imageio.mimsave(path, frames, fps=fps)
    except Exception as err:  # noqa: BLE001  (missing ffmpeg backend, typically)
        raise ValueError(
            f"could not write {path}: {err}. For .mp4 install imageio-ffmpeg, or use a .gif."
        ) from err


def load_agent(
    run_dir: str | Path, device: str = "cpu", step: int | None = None
) -> tuple[SAC, TrainConfig]:
    """The agent saved in ``run_dir/checkpoint.pt`` (or its snapshot at ``step``) and the config."""
    run_dir = Path(run_dir)
    ckpt_path = run_dir / CHECKPOINT if step is None else snapshot_path(run_dir, step)
    if step is not None and not ckpt_path.exists():
        steps = snapshot_steps(run_dir)
        raise ValueError(
            f"{run_dir} has no snapshot at step {step}; it has "
            + (f"snapshots at steps {steps}." if steps else "none (train with snapshot_every).")
        )
    if not ckpt_path.exists():
        raise ValueError(f"{run_dir} has no checkpoint.pt; is it a minisac run folder?")
    ckpt = torch.load(ckpt_path, map_location=device, weights_only=False)
    cfg_dict = dict(ckpt["config"])
    cfg_dict["sac"] = {**cfg_dict["sac"], "device": device}
    config = TrainConfig(**cfg_dict)
    agent = SAC(ckpt["obs_dim"], ckpt["act_dim"], config.sac)
    agent.load_state_dict(ckpt["agent"])
    return agent, config


def evaluate(
    run: str | Path | SAC,
    episodes: int = 10,
    seed: int | None = None,
    env_id: str | None = None,
    video: str | None = None,
    device: str = "cpu",
    env_kwargs: dict | None = None,
) -> dict:
    """Evaluate a run folder (its checkpoint) or an agent; returns plain data.

    For a run folder the default seed is the one its evaluations used (training seed + 100000),
    and the default ``env_kwargs`` the ones it trained with, so ``evaluate(run_dir,
    episodes=K)`` reproduces the final row of ``eval.csv``. Given ``env_kwargs`` replace the
    run's (they are not merged): ``{}`` is the environment's own defaults.
    """
    if isinstance(run, SAC):
        if env_id is None:
            raise ValueError("evaluate(agent, ...) needs env_id=...")
        agent = run
        seed = 0 if seed is None else seed
    else:
        agent, config = load_agent(run, device=device)
        env_id = env_id or config.env_id
        env_kwargs = config.env_kwargs if env_kwargs is None else env_kwargs
        seed = config.seed + EVAL_SEED_OFFSET if seed is None else seed
    return run_episodes(agent, env_id, episodes, seed, env_kwargs, video)


# ----------------------------------------------------------------------------------------------
# Training: the state one call of train() advances
# ----------------------------------------------------------------------------------------------
def _stop_level(answer: object) -> int:
    """``should_stop()``'s answer as a stop level; anything but 0/1/2 (or a bool) is refused."""
    if isinstance(answer, int | np.integer) and answer in STOP_LEVELS:
        return int(answer)
    raise ValueError(
        f"should_stop() returned {answer!r}; it must return False or 0 (go on), True or 1 (stop "
        f"at the end of this episode, with a checkpoint) or 2 (stop now)."
    )


class _StopRequest:
    """The run's stop level, raised by SIGINT and by ``should_stop()``; it never goes down.

    The first SIGINT asks for STOP_AT_EPISODE_END; a second raises KeyboardInterrupt at once,
    wherever the run is. :meth:`poll` asks ``should_stop()`` (once per step). ``on_request()``
    runs when the first stop is asked for, by either (the trainer reports it to the
    fault-injection gate, :mod:`minisac.faults`).
    """

    def __init__(self, should_stop: Callable[[], int] | None = None, on_request=None) -> None:
        self.level = KEEP_GOING
        self.interrupted = False  # a SIGINT has come
        self.should_stop = should_stop
        self.on_request = on_request
        self.previous = None

    def __enter__(self):
        try:
            self.previous = signal.signal(signal.SIGINT, self._handle)
        except ValueError:  # not the main thread
            self.previous = None
        return self

    def _handle(self, signum, frame) -> None:
        if self.interrupted:
            raise KeyboardInterrupt
        self.interrupted = True
        print("\nstopping at the end of this episode (Ctrl-C again to stop now)", file=sys.stderr)
        self._raise_to(STOP_AT_EPISODE_END)

    def poll(self) -> int:
        """The level after asking ``should_stop()`` (if given)."""
        if self.should_stop is not None:
            self._raise_to(_stop_level(self.should_stop()))
        return self.level

    def _raise_to(self, level: int) -> None:
        if level > self.level:
            first = self.level == KEEP_GOING
            self.level = level
            if first and self.on_request is not None:
                self.on_request()

    def __exit__(self, *exc) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


@dataclass(eq=False)
class _EpisodeTally:
    """What one training episode adds up: its progress.csv row.

    The update statistics are summed as 0-d tensors on the agent's device, so logging costs no
    host-device sync per update; they become floats once, at the episode's end.
    """

    device: torch.device
    ret: float = 0.0
    length: int = 0
    success: bool = False
    updates: int = 0
    sums: dict[str, torch.Tensor] = field(init=False)

    def __post_init__(self) -> None:
        self.sums = {k: torch.zeros((), device=self.device) for k in STAT_KEYS}

    def add_step(self, reward: float, info: dict) -> None:
        self.ret += float(reward)
        self.length += 1
        self.success = self.success or bool(info.get("success", info.get("is_success", False)))

    def add_update(self, stats: dict[str, torch.Tensor]) -> None:
        self.updates += 1
        for k in STAT_KEYS:
            self.sums[k] += stats[k]

    def means(self) -> dict[str, float | str]:
        """Each statistic averaged over the episode's updates ("" when it had none)."""
        return {k: float(self.sums[k]) / self.updates if self.updates else "" for k in STAT_KEYS}


@dataclass(eq=False)
class _Run:
    """Everything :func:`train` advances: the objects, the counters and the open log files.

    ``rng`` draws the warm-up actions and the minibatches; torch's global generator (seeded
    once, before the agent is built) draws the initial weights and the policy's samples.
    """

    config: TrainConfig
    run_dir: Path
    env: gym.Env
    bounds: ActionBounds
    agent: SAC
    buffer: ReplayBuffer
    rng: np.random.Generator
    tally: _EpisodeTally
    obs: np.ndarray | None = None
    step: int = 0
    episode: int = 0
    updates: int = 0
    start_step: int = 0  # the step this session started at (0 unless resumed)
    t0: float = 0.0  # perf_counter() at step 0, as if the run had never stopped
    next_checkpoint: int = 0
    last_eval: dict | None = None
    progress: CsvLog | None = None
    evals: CsvLog | None = None
    bar: tqdm | None = None

    def seconds(self) -> float:
        """Training seconds so far, summed over sessions."""
        return time.perf_counter() - self.t0

    def close(self) -> None:
        for resource in (self.progress, self.evals, self.bar, self.env):
            if resource is not None:
                resource.close()


def _build_run(config: TrainConfig) -> _Run:
    """The environment, the agent (seeded initial weights), the buffer and the generator."""
    env = make_env(config.env_id, seed=None, **config.env_kwargs)
    if config.her and env.goal_layout is None:
        raise ValueError(
            f"--her needs a goal environment (Dict observation with achieved_goal and "
            f"desired_goal); {config.env_id} has a {env.observation_space}. Drop --her."
        )
    obs_dim = int(env.observation_space.shape[0])
    act_dim = int(env.action_space.shape[0])
    bounds = ActionBounds.from_space(env.action_space)
    torch.manual_seed(config.seed)  # network initialisation and policy sampling
    agent = SAC(obs_dim, act_dim, config.sac)
    buffer = ReplayBuffer(
        min(config.sac.buffer_size, config.steps),
        obs_dim,
        act_dim,
        goal_layout=env.goal_layout if config.her else None,
        compute_reward=goal_reward_function(env) if config.her else None,
        her_k=config.her_k,
    )
    rng = np.random.default_rng(config.seed)  # warm-up actions and minibatch sampling
    return _Run(
        config, Path(config.out), env, bounds, agent, buffer, rng, _EpisodeTally(agent.device)
    )


# ----------------------------------------------------------------------------------------------
# Training: start or restore
# ----------------------------------------------------------------------------------------------
def _check_run_folder(run_dir: Path, resume: bool) -> bool:
    """Refuse to start over an existing run, or to resume without a run; returns whether the
    folder holds a run that stopped before its first checkpoint and so starts over.

    Such a run (killed before ``checkpoint_every`` steps) has nothing to resume from: with or
    without ``resume`` it starts again from step 0, and a warning says so.
    """
    ckpt_path = run_dir / CHECKPOINT
    if ckpt_path.exists():
        if not resume:
            raise ValueError(
                f"{run_dir} already holds a run; pass --resume to continue it or choose a new "
                f"--out."
            )
        return False
    if (run_dir / "progress.csv").exists():
        if (run_dir / "checkpoint_nonfinite.pt").exists():
            raise ValueError(
                f"{run_dir} holds a run stopped by a non-finite loss (nonfinite.json); choose "
                f"a new --out, or delete the folder to start this run again."
            )
        warnings.warn(
            f"{run_dir} holds a run that stopped before its first checkpoint (no {CHECKPOINT}), "
            f"so there is nothing to resume: starting it again from step 0 (its progress.csv, "
            f"eval.csv and config.json are replaced).",
            stacklevel=4,  # the caller of train()
        )
        return True
    if resume:
        raise ValueError(f"--resume: {ckpt_path} does not exist; start the run without --resume.")
    return False


def _clear_logs(run_dir: Path) -> None:
    """Remove the logs of a run that never reached a checkpoint, so that it starts over."""
    for name in ("progress.csv", "eval.csv", "config.json"):
        (run_dir / name).unlink(missing_ok=True)


def updates_due(step: int, buffered: int, sac: SACConfig) -> int:
    """The number of SAC updates that follow environment step ``step`` (steps count from 1).

    No updates before ``learning_starts`` or while fewer than ``batch_size`` transitions are
    ``buffered``. After that, ``updates_per_step`` after every step, or, with
    ``update_every = k``, ``k × updates_per_step`` after every k-th step and none between
    (blocks of k environment steps, then k updates: the same ratio of updates to steps).
    """
    if step < sac.learning_starts or buffered < sac.batch_size:
        return 0
    if step % sac.update_every:
        return 0
    return sac.update_every * sac.updates_per_step


def warn_if_no_update(config: TrainConfig) -> None:
    """A run whose warm-up fills all its steps never trains the agent: say so, and how.

    The first updates come at the first step that :func:`updates_due` allows: ``step >=
    learning_starts`` with a full batch in the buffer, so such a run makes at most one block.
    """
    sac = config.sac
    if config.steps <= sac.learning_starts:
        first = max(sac.learning_starts, sac.batch_size, 1)
        updates = sum(updates_due(t, t, sac) for t in range(first, config.steps + 1))
        suggestion = min(1000, config.steps // 2)
        warnings.warn(
            f"--steps {config.steps} <= --learning-starts {sac.learning_starts}: the run is all "
            f"random warm-up and makes {updates} updates, so the agent learns nothing. Pass a "
            f"smaller --learning-starts (e.g. --learning-starts {suggestion}) or more --steps.",
            stacklevel=4,  # the caller of train()
        )


def _start_fresh(run: _Run) -> None:
    """Seed the first reset and the action space with the run's seed."""
    run.obs, _ = run.env.reset(seed=run.config.seed)
    run.env.action_space.seed(run.config.seed)


def _restore(run: _Run) -> bool:
    """Continue from ``checkpoint.pt``; returns whether the replay buffer came back too.

    Restores the agent and its optimisers, the counters, the numpy, torch and environment
    generators and, when saved, the buffer; truncates the CSVs to the checkpoint's step.
    """
    config, run_dir = run.config, run.run_dir
    ckpt = torch.load(run_dir / CHECKPOINT, map_location=config.sac.device, weights_only=False)
    if ckpt["config"]["env_id"] != config.env_id or ckpt["config"]["seed"] != config.seed:
        raise ValueError(
            f"{run_dir / CHECKPOINT} is a run of {ckpt['config']['env_id']} seed "
            f"{ckpt['config']['seed']}; resume it with the same --env and --seed."
        )
    run.agent.load_state_dict(ckpt["agent"])
    if "actor_optimizer" not in ckpt["agent"]:
        warnings.warn(
            f"{run_dir / CHECKPOINT} holds the networks only, no optimiser state (a shipped "
            f"checkpoint, stripped by `minisac strip-snapshots`): resuming at step "
            f"{ckpt['step']} restarts Adam's moment estimates from zero, so the run will not "
            f"match an uninterrupted one exactly.",
            stacklevel=4,  # the caller of train()
        )
    run.step, run.episode, run.updates = ckpt["step"], ckpt["episode"], ckpt["updates"]
    run.t0 = -ckpt["time_s"]  # seconds already trained; _open_run adds the clock
    run.rng.bit_generator.state = ckpt["numpy_rng"]
    torch.set_rng_state(ckpt["torch_rng"])
    set_env_rng_state(run.env, ckpt["env_rng"])
    restored = bool(ckpt.get("buffer_saved")) and (run_dir / BUFFER).exists()
    if restored:
        run.buffer.load_state_dict(torch.load(run_dir / BUFFER, weights_only=False))
    else:
        warnings.warn(
            f"{run_dir} has no saved replay buffer (train with --save-buffer to keep it): "
            f"resuming at step {run.step} with an empty buffer, so updates wait for "
            f"{config.sac.batch_size} new transitions and the run will not match an "
            f"uninterrupted one exactly.",
            stacklevel=4,  # the caller of train()
        )
    truncate_csv(run_dir / "progress.csv", PROGRESS_FIELDS, run.step)
    truncate_csv(run_dir / "eval.csv", EVAL_FIELDS, run.step)
    run.obs, _ = run.env.reset()
    return restored


def _open_run(config: TrainConfig, resume: bool, command: list[str] | None) -> _Run:
    """Build or restore the run, record how it was made, and open its logs."""
    if config.out is None:
        raise ValueError("config.out must name the run folder.")
    torch.set_num_threads(config.torch_threads)
    run_dir = Path(config.out)
    if _check_run_folder(run_dir, resume):
        _clear_logs(run_dir)
        resume = False
    warn_if_no_update(config)
    run_dir.mkdir(parents=True, exist_ok=True)
    run = _build_run(config)
    if resume:
        buffer_restored = _restore(run)
    else:
        _start_fresh(run)
        buffer_restored = False
    record = config_record(config.to_dict(), command)
    write_config(run_dir, record)
    resumed_at = run.step if resume else None
    write_command_file(run_dir / "COMMAND.txt", record, resumed_at, buffer_restored)
    run.progress = CsvLog(run_dir / "progress.csv", PROGRESS_FIELDS)
    run.evals = CsvLog(run_dir / "eval.csv", EVAL_FIELDS)
    run.start_step = run.step
    run.t0 += time.perf_counter()
    run.next_checkpoint = _next_multiple(run.step, config.checkpoint_every)
    run.bar = _progress_bar(config, run.step)
    return run


def _next_multiple(step: int, every: int) -> int:
    """The first multiple of ``every`` after ``step``."""
    return (step // every + 1) * every


def _progress_bar(config: TrainConfig, step: int) -> tqdm | None:
    """A tqdm bar starting at ``step`` (by default only when stderr is a terminal), or None."""
    show = config.progress_bar if config.progress_bar is not None else sys.stderr.isatty()
    if not show:
        return None
    from tqdm import tqdm

    return tqdm(total=config.steps, initial=step, unit="step", dynamic_ncols=True)


# ----------------------------------------------------------------------------------------------
# Training: the pieces of one step
# ----------------------------------------------------------------------------------------------
def _act_and_step(run: _Run) -> bool:
    """Act, step the environment, store the transition; returns whether the episode ended.

    Uniform random actions in [-1, 1] during the warm-up (``learning_starts`` steps), then
    samples from π. ``terminated`` and ``truncated`` are stored apart: only ``terminated``
    stops bootstrapping.
    """
    if run.step < run.config.sac.learning_starts:
        action = run.rng.uniform(-1.0, 1.0, size=run.agent.act_dim).astype(np.float32)
    else:
        action = run.agent.act(run.obs)
    next_obs, reward, terminated, truncated, info = run.env.step(run.bounds.to_env(action))
    run.buffer.add(run.obs, action, reward, next_obs, terminated, truncated)
    run.obs = next_obs
    run.step += 1
    run.tally.add_step(reward, info)
    return terminated or truncated


def _learn(run: _Run) -> None:
    """The SAC updates due after this step (:func:`updates_due`), each on its own minibatch."""
    cfg = run.config.sac
    for _ in range(updates_due(run.step, len(run.buffer), cfg)):
        batch = run.buffer.sample(cfg.batch_size, run.rng, run.agent.device)
        try:
            stats = run.agent.update(batch, return_floats=False)
        except NonFiniteLossError as err:
            raise _report_non_finite(run, err) from err
        run.updates += 1
        run.tally.add_update(stats)


def _report_non_finite(run: _Run, err: NonFiniteLossError) -> RuntimeError:
    """Save the state and a report of a non-finite loss; returns the error to raise."""
    nonfinite_ckpt = run.run_dir / "checkpoint_nonfinite.pt"
    atomic_save(_checkpoint_state(run), nonfinite_ckpt)
    report = {"step": run.step, "update": run.updates, **err.report}
    (run.run_dir / "nonfinite.json").write_text(json.dumps(report, indent=2))
    return RuntimeError(
        f"non-finite loss at step {run.step} (update {run.updates}): {err}. "
        f"Batch statistics: {json.dumps(err.report['batch'])}. Saved "
        f"{nonfinite_ckpt} and nonfinite.json."
    )


def _scheduled_work(run: _Run) -> None:
    """The evaluation and snapshot that fall on this step, and the progress bar's tick."""
    config = run.config
    if config.eval_every and run.step % config.eval_every == 0:
        run.last_eval = _evaluate(run)
    if config.snapshot_every and run.step % config.snapshot_every == 0:
        _save_snapshot(run)
    if run.bar is not None:
        run.bar.update(1)


def _end_episode(run: _Run, checkpoint: bool) -> None:
    """Write the episode's progress.csv row, start a new tally, checkpoint when due.

    A checkpoint is due every ``checkpoint_every`` steps (at the first episode end at or after
    each multiple) and whenever ``checkpoint`` is true (a stop was asked for).
    """
    run.episode += 1
    row = {
        "step": run.step,
        "time_s": round(run.seconds(), 3),
        "episode": run.episode,
        "episode_return": run.tally.ret,
        "episode_length": run.tally.length,
        "success": int(run.tally.success) if run.env.goal_layout is not None else "",
        "updates": run.updates,
        **run.tally.means(),
    }
    run.progress.write(row)
    if run.bar is not None:
        run.bar.set_postfix(ret=f"{run.tally.ret:.4g}")
    run.tally = _EpisodeTally(run.agent.device)
    if run.step >= run.next_checkpoint or checkpoint:
        _save_checkpoint(run)
        run.next_checkpoint = _next_multiple(run.step, run.config.checkpoint_every)


# ----------------------------------------------------------------------------------------------
# Training: evaluation, checkpoints, snapshots
# ----------------------------------------------------------------------------------------------
def _evaluate(run: _Run) -> dict:
    """Deterministic evaluation episodes (seeds seed + EVAL_SEED_OFFSET + i): an eval.csv row."""
    config = run.config
    result = run_episodes(
        run.agent,
        config.env_id,
        config.eval_episodes,
        config.seed + EVAL_SEED_OFFSET,
        config.env_kwargs,
    )
    row = {"step": run.step, "time_s": round(run.seconds(), 3)}
    row.update({k: result[k] for k in EVAL_FIELDS[2:]})
    run.evals.write(row)
    return result


def _checkpoint_state(run: _Run) -> dict:
    """Everything a resume needs except the buffer (see the module docstring)."""
    return {
        "config": run.config.to_dict(),
        "obs_dim": run.agent.obs_dim,
        "act_dim": run.agent.act_dim,
        "agent": run.agent.state_dict(),
        "step": run.step,
        "episode": run.episode,
        "updates": run.updates,
        "time_s": run.seconds(),
        "numpy_rng": run.rng.bit_generator.state,
        "torch_rng": torch.get_rng_state(),
        "env_rng": env_rng_state(run.env),
        "buffer_saved": run.config.save_buffer,
    }


def _save_checkpoint(run: _Run) -> None:
    """Write checkpoint.pt (and buffer.pt with ``save_buffer``), each atomically."""
    atomic_save(_checkpoint_state(run), run.run_dir / CHECKPOINT)
    if run.config.save_buffer:
        atomic_save(run.buffer.state_dict(), run.run_dir / BUFFER)
    faults.reached("checkpoint", run.run_dir, run.step)  # a test may hold the run here


def _save_snapshot(run: _Run) -> None:
    """The agent's networks (no optimiser state) at this step, in snapshots/."""
    path = snapshot_path(run.run_dir, run.step)
    path.parent.mkdir(exist_ok=True)
    snapshot = {
        "config": run.config.to_dict(),
        "obs_dim": run.agent.obs_dim,
        "act_dim": run.agent.act_dim,
        "step": run.step,
        "agent": run.agent.network_state_dict(),
    }
    atomic_save(snapshot, path)


def _finish(run: _Run) -> None:
    """A final evaluation (unless one fell on the last step) and the final checkpoint."""
    config = run.config
    if run.last_eval is None or not config.eval_every or run.step % config.eval_every:
        run.last_eval = _evaluate(run)
    _save_checkpoint(run)


# ----------------------------------------------------------------------------------------------
# Training: the loop
# ----------------------------------------------------------------------------------------------
def _run_until_stopped(run: _Run, stop: _StopRequest, stop_after: int | None) -> str:
    """The loop of Algorithm 1 until ``config.steps`` or a stop: "finished" or "interrupted"."""
    steps = run.config.steps
    while run.step < steps:
        done = _act_and_step(run)
        _learn(run)
        _scheduled_work(run)
        level = stop.poll()
        if level >= STOP_NOW:
            return "interrupted"
        if done:
            asked = level >= STOP_AT_EPISODE_END or (
                stop_after is not None and run.step >= stop_after
            )
            _end_episode(run, checkpoint=asked)
            if asked and run.step < steps:
                return "interrupted"
            run.obs, _ = run.env.reset()
    _finish(run)
    return "finished"


def train(
    config: TrainConfig,
    resume: bool = False,
    command: list[str] | None = None,
    stop_after: int | None = None,
    should_stop: Callable[[], int] | None = None,
) -> dict:
    """Train SAC as ``config`` says; returns plain data (run_dir, final evaluation, status).

    Args:
        config: the run's settings (``config.out`` is the run folder; required).
        resume: continue from ``out/checkpoint.pt`` instead of starting afresh.
        command: the command line recorded in config.json (default ``sys.argv``).
        stop_after: stop (with a checkpoint) at the first episode end at or after this step;
            the tests use it to simulate an interruption.
        should_stop: asked after **every environment step** (after its updates and any
            evaluation due), so keep it cheap (read a flag, not a remote service). It answers a
            stop level: ``0``/False go on; ``1``/True (:data:`STOP_AT_EPISODE_END`) stop at the
            end of this episode with a checkpoint, as the first Ctrl-C does; ``2``
            (:data:`STOP_NOW`) stop after this step without a new checkpoint, as the second
            Ctrl-C does (the last checkpoint remains; a resume starts from it). A level once
            answered holds even if a later answer is lower. Either stop returns with status
            ``"interrupted"``.
    """
    run = _open_run(config, resume, command)

    def report_stop() -> None:  # to the fault-injection gate, where a test has set one
        faults.reached("stop", run.run_dir, run.step)

    try:
        with _StopRequest(should_stop, on_request=report_stop) as stop:
            status = _run_until_stopped(run, stop, stop_after)
    finally:
        run.close()
    return {
        "run_dir": str(run.run_dir),
        "status": status,
        "step": run.step,
        "steps_this_session": run.step - run.start_step,
        "time_s": run.seconds(),
        "final_eval": run.last_eval,
    }
