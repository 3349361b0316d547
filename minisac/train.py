"""Training and evaluation loops, with run folders that can be resumed exactly.

A run folder holds::

    config.json      every setting, package version, git commit, command line, date
    COMMAND.txt      the command line, seed, git commit and date, for people (a line per resume)
    progress.csv     one row per finished training episode (losses averaged over its updates)
    eval.csv         one row per evaluation (deterministic actions tanh(mean))
    checkpoint.pt    agent + optimisers + RNG states + counters (written at episode ends)
    buffer.pt        the replay buffer, only with ``save_buffer=True``
    snapshots/       step_0010000.pt, ...: the agent's networks (no optimiser state) every
                     ``snapshot_every`` steps, to analyse training after it; see ``load_agent``

**Exact resume.** Checkpoints are written at episode boundaries (after the last transition of
an episode is stored, before the next reset), so the environment's only state is its random
generator, which the checkpoint stores. Resuming restores the agent, the optimisers, the numpy
and torch generators and (with ``save_buffer``) the buffer, truncates the CSVs to the
checkpoint's step, and continues exactly as the uninterrupted run would (same machine and
thread count). SIGINT asks the run to stop at the end of the current episode with a checkpoint;
a second SIGINT stops at once (the last checkpoint remains). Only ``time_s`` differs between
two identical runs.
"""

from __future__ import annotations

import csv
import datetime
import importlib.metadata
import json
import os
import shlex
import signal
import subprocess
import sys
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from minisac.buffer import ReplayBuffer
from minisac.distributions import ActionBounds
from minisac.envs import check_env_id, goal_reward_function, make_env
from minisac.sac import SAC, NonFiniteLossError, SACConfig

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


@dataclass
class TrainConfig:
    """Everything a run needs. ``sac`` holds the agent's hyper-parameters."""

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
        for name in ("steps", "eval_episodes", "checkpoint_every", "torch_threads", "her_k"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}.")
        if not isinstance(self.eval_every, int | np.integer) or self.eval_every < 0:
            raise ValueError(
                f"eval_every must be >= 0 (0 = only at the end), got {self.eval_every}."
            )
        if not isinstance(self.snapshot_every, int | np.integer) or self.snapshot_every < 0:
            raise ValueError(
                f"snapshot_every must be >= 0 (0 = no snapshots), got {self.snapshot_every}."
            )
        if not isinstance(self.seed, int | np.integer) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}.")
        check_env_id(self.env_id)

    def to_dict(self) -> dict:
        return asdict(self)


# ----------------------------------------------------------------------------------------------
# Small helpers
# ----------------------------------------------------------------------------------------------
def package_version() -> str | None:
    try:
        return importlib.metadata.version("minisac")
    except importlib.metadata.PackageNotFoundError:
        return None


def git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parent.parent
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _env_generators(env) -> list:
    """The numpy generators that drive an env's resets (the env and any inner env)."""
    base = env.unwrapped
    gens = [base]
    for value in vars(base).values():
        if hasattr(value, "unwrapped") and hasattr(value, "_np_random") and value is not base:
            gens.append(value)
    return gens


def env_rng_state(env) -> list:
    return [
        None if g._np_random is None else g._np_random.bit_generator.state
        for g in _env_generators(env)
    ]


def set_env_rng_state(env, states: list) -> None:
    for g, state in zip(_env_generators(env), states, strict=True):
        if state is not None:
            gen = np.random.Generator(np.random.PCG64())
            gen.bit_generator.state = state
            g._np_random = gen


def _atomic_save(obj, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _truncate_csv(path: Path, fields: list[str], max_step: int) -> None:
    """Keep the header and the rows with step <= max_step (used when resuming)."""
    rows = []
    if path.exists():
        with path.open() as f:
            rows = [r for r in csv.DictReader(f) if int(r["step"]) <= max_step]
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


class CsvLog:
    def __init__(self, path: Path, fields: list[str]) -> None:
        new = not path.exists()
        self.file = path.open("a", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=fields)
        if new:
            self.writer.writeheader()

    def write(self, row: dict) -> None:
        self.writer.writerow({k: _fmt(v) for k, v in row.items()})
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def _fmt(value):
    if isinstance(value, float):
        return repr(value)
    return value


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """A CSV written by the trainer as a dict of float arrays (empty cells -> nan)."""
    with Path(path).open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    return {
        k: np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows])
        for k in rows[0]
    }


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


def find_results_dir(start: str | Path | None = None) -> Path:
    """The course's ``results/`` folder: the nearest one in ``start`` (default: cwd) or above.

    Notebooks run in ``notebooks/``, so this finds ``results/`` beside it, in a clone of the
    course or in any copy of it.
    """
    start = Path.cwd() if start is None else Path(start)
    for folder in [start, *start.resolve().parents]:
        if (folder / "results").is_dir():
            return folder / "results"
    raise FileNotFoundError(
        f"no results/ folder in {start} or above it: open the notebook from the course's "
        f"notebooks/ folder (the shipped runs live in results/ beside it)."
    )


def snapshot_path(run_dir: str | Path, step: int) -> Path:
    """Where the snapshot of ``run_dir`` at ``step`` lives (``snapshot_every`` runs only)."""
    return Path(run_dir) / "snapshots" / f"step_{step:07d}.pt"


def snapshot_steps(run_dir: str | Path) -> list[int]:
    """The steps at which ``run_dir`` holds snapshots, in increasing order."""
    return sorted(int(p.stem.removeprefix("step_")) for p in Path(run_dir).glob("snapshots/*.pt"))


def load_agent(
    run_dir: str | Path, device: str = "cpu", step: int | None = None
) -> tuple[SAC, TrainConfig]:
    """The agent saved in ``run_dir/checkpoint.pt`` (or its snapshot at ``step``) and the config."""
    run_dir = Path(run_dir)
    ckpt_path = run_dir / "checkpoint.pt" if step is None else snapshot_path(run_dir, step)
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
) -> dict:
    """Evaluate a run folder (its checkpoint) or an agent; returns plain data.

    For a run folder the default seed is the one its evaluations used (training seed + 100000),
    so ``evaluate(run_dir, episodes=K)`` reproduces the final row of ``eval.csv``.
    """
    env_kwargs = {}
    if isinstance(run, SAC):
        if env_id is None:
            raise ValueError("evaluate(agent, ...) needs env_id=...")
        agent = run
        seed = 0 if seed is None else seed
    else:
        agent, config = load_agent(run, device=device)
        env_id = env_id or config.env_id
        env_kwargs = config.env_kwargs
        seed = config.seed + EVAL_SEED_OFFSET if seed is None else seed
    return run_episodes(agent, env_id, episodes, seed, env_kwargs, video)


# ----------------------------------------------------------------------------------------------
# Training
# ----------------------------------------------------------------------------------------------
class _StopRequest:
    """SIGINT handler: the first Ctrl-C stops at the next episode end, the second at once."""

    def __init__(self) -> None:
        self.requested = False
        self.previous = None

    def __enter__(self):
        try:
            self.previous = signal.signal(signal.SIGINT, self._handle)
        except ValueError:  # not the main thread
            self.previous = None
        return self

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print("\nstopping at the end of this episode (Ctrl-C again to stop now)", file=sys.stderr)

    def __exit__(self, *exc) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


def _config_record(config: TrainConfig, command: list[str] | None) -> dict:
    return {
        **config.to_dict(),
        "minisac_version": package_version(),
        "torch_version": torch.__version__,
        "git_commit": git_commit(),
        "command": command if command is not None else sys.argv,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def _write_command_file(
    path: Path, record: dict, resumed_at: int | None, buffer_restored: bool = False
) -> None:
    """COMMAND.txt: how the run was made, for a person reading results/ (config.json has all).

    A resume appends one line that also says whether the replay buffer came back with it.
    """
    lines = [
        shlex.join(str(part) for part in record["command"]),
        f"seed: {record['seed']}",
        f"git commit: {record['git_commit']}",
        f"date: {record['date']}",
    ]
    if resumed_at is None or not path.exists():
        path.write_text("\n".join(lines) + "\n")
    else:
        with path.open("a") as f:
            buffer = "buffer: restored" if buffer_restored else "buffer: empty (none saved)"
            f.write(f"resumed at step {resumed_at}: " + "; ".join([*lines, buffer]) + "\n")


def train(
    config: TrainConfig,
    resume: bool = False,
    command: list[str] | None = None,
    stop_after: int | None = None,
) -> dict:
    """Train SAC as ``config`` says; returns plain data (run_dir, final evaluation, status).

    Args:
        config: the run's settings (``config.out`` is the run folder; required).
        resume: continue from ``out/checkpoint.pt`` instead of starting afresh.
        command: the command line recorded in config.json (default ``sys.argv``).
        stop_after: stop (with a checkpoint) at the first episode end at or after this step;
            the tests use it to simulate an interruption.
    """
    if config.out is None:
        raise ValueError("config.out must name the run folder.")
    torch.set_num_threads(config.torch_threads)
    run_dir = Path(config.out)
    ckpt_path = run_dir / "checkpoint.pt"
    if resume and not ckpt_path.exists():
        raise ValueError(f"--resume: {ckpt_path} does not exist; start the run without --resume.")
    if not resume and (run_dir / "progress.csv").exists():
        raise ValueError(
            f"{run_dir} already holds a run; pass --resume to continue it or choose a new --out."
        )
    run_dir.mkdir(parents=True, exist_ok=True)

    # Environment, agent, buffer.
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
    cfg = config.sac
    buffer = ReplayBuffer(
        min(cfg.buffer_size, config.steps),
        obs_dim,
        act_dim,
        goal_layout=env.goal_layout if config.her else None,
        compute_reward=goal_reward_function(env) if config.her else None,
        her_k=config.her_k,
    )
    rng = np.random.default_rng(config.seed)  # warm-up actions and minibatch sampling

    step, episode, elapsed, updates = 0, 0, 0.0, 0
    buffer_restored = False
    if resume:
        ckpt = torch.load(ckpt_path, map_location=cfg.device, weights_only=False)
        if ckpt["config"]["env_id"] != config.env_id or ckpt["config"]["seed"] != config.seed:
            raise ValueError(
                f"{ckpt_path} is a run of {ckpt['config']['env_id']} seed "
                f"{ckpt['config']['seed']}; resume it with the same --env and --seed."
            )
        agent.load_state_dict(ckpt["agent"])
        step, episode, elapsed = ckpt["step"], ckpt["episode"], ckpt["time_s"]
        updates = ckpt["updates"]
        rng.bit_generator.state = ckpt["numpy_rng"]
        torch.set_rng_state(ckpt["torch_rng"])
        set_env_rng_state(env, ckpt["env_rng"])
        buffer_path = run_dir / "buffer.pt"
        if ckpt.get("buffer_saved") and buffer_path.exists():
            buffer.load_state_dict(torch.load(buffer_path, weights_only=False))
            buffer_restored = True
        else:
            warnings.warn(
                f"{run_dir} has no saved replay buffer (train with --save-buffer to keep it): "
                f"resuming at step {step} with an empty buffer, so updates wait for "
                f"{cfg.batch_size} new transitions and the run will not match an uninterrupted "
                f"one exactly.",
                stacklevel=2,
            )
        _truncate_csv(run_dir / "progress.csv", PROGRESS_FIELDS, step)
        _truncate_csv(run_dir / "eval.csv", EVAL_FIELDS, step)
        obs, _ = env.reset()
    else:
        obs, _ = env.reset(seed=config.seed)
        env.action_space.seed(config.seed)
    record = _config_record(config, command)
    with (run_dir / "config.json").open("w") as f:
        json.dump(record, f, indent=2, default=str)
    _write_command_file(run_dir / "COMMAND.txt", record, step if resume else None, buffer_restored)

    progress = CsvLog(run_dir / "progress.csv", PROGRESS_FIELDS)
    evals = CsvLog(run_dir / "eval.csv", EVAL_FIELDS)
    eval_seed = config.seed + EVAL_SEED_OFFSET
    start_step = step
    t0 = time.perf_counter() - elapsed

    def save_checkpoint(path: Path = ckpt_path) -> None:
        _atomic_save(
            {
                "config": config.to_dict(),
                "obs_dim": obs_dim,
                "act_dim": act_dim,
                "agent": agent.state_dict(),
                "step": step,
                "episode": episode,
                "updates": updates,
                "time_s": time.perf_counter() - t0,
                "numpy_rng": rng.bit_generator.state,
                "torch_rng": torch.get_rng_state(),
                "env_rng": env_rng_state(env),
                "buffer_saved": config.save_buffer,
            },
            path,
        )
        if config.save_buffer and path == ckpt_path:
            _atomic_save(buffer.state_dict(), run_dir / "buffer.pt")

    def save_snapshot() -> None:
        path = snapshot_path(run_dir, step)
        path.parent.mkdir(exist_ok=True)
        snapshot = {"config": config.to_dict(), "obs_dim": obs_dim, "act_dim": act_dim}
        _atomic_save({**snapshot, "step": step, "agent": agent.network_state_dict()}, path)

    def run_eval() -> dict:
        result = run_episodes(
            agent, config.env_id, config.eval_episodes, eval_seed, config.env_kwargs
        )
        row = {"step": step, "time_s": round(time.perf_counter() - t0, 3)}
        row.update({k: result[k] for k in EVAL_FIELDS[2:]})
        evals.write(row)
        return result

    bar = None
    show_bar = config.progress_bar if config.progress_bar is not None else sys.stderr.isatty()
    if show_bar:
        from tqdm import tqdm

        bar = tqdm(total=config.steps, initial=step, unit="step", dynamic_ncols=True)

    ep_return, ep_length, ep_success = 0.0, 0, False
    sums = {k: torch.zeros((), device=agent.device) for k in STAT_KEYS}
    ep_updates = 0
    last_eval: dict | None = None
    status = "finished"
    next_checkpoint = (step // config.checkpoint_every + 1) * config.checkpoint_every
    try:
        with _StopRequest() as stop:
            while step < config.steps:
                # Act: uniform random actions during warm-up, then samples from π.
                if step < cfg.learning_starts:
                    action = rng.uniform(-1.0, 1.0, size=act_dim).astype(np.float32)
                else:
                    action = agent.act(obs)
                next_obs, reward, terminated, truncated, info = env.step(bounds.to_env(action))
                buffer.add(obs, action, reward, next_obs, terminated, truncated)
                obs = next_obs
                step += 1
                ep_return += float(reward)
                ep_length += 1
                ep_success = ep_success or bool(info.get("success", info.get("is_success", False)))

                # Learn: updates_per_step gradient steps once warm-up is over.
                if step >= cfg.learning_starts and len(buffer) >= cfg.batch_size:
                    for _ in range(cfg.updates_per_step):
                        batch = buffer.sample(cfg.batch_size, rng, agent.device)
                        try:
                            stats = agent.update(batch, return_floats=False)
                        except NonFiniteLossError as err:
                            save_checkpoint(run_dir / "checkpoint_nonfinite.pt")
                            report = {"step": step, "update": updates, **err.report}
                            (run_dir / "nonfinite.json").write_text(json.dumps(report, indent=2))
                            raise RuntimeError(
                                f"non-finite loss at step {step} (update {updates}): {err}. "
                                f"Batch statistics: {json.dumps(err.report['batch'])}. Saved "
                                f"{run_dir / 'checkpoint_nonfinite.pt'} and nonfinite.json."
                            ) from err
                        updates += 1
                        ep_updates += 1
                        for k in STAT_KEYS:
                            sums[k] += stats[k]  # stays on the device: no sync per step

                if config.eval_every and step % config.eval_every == 0:
                    last_eval = run_eval()
                if config.snapshot_every and step % config.snapshot_every == 0:
                    save_snapshot()
                if bar is not None:
                    bar.update(1)

                if terminated or truncated:
                    episode += 1
                    row = {
                        "step": step,
                        "time_s": round(time.perf_counter() - t0, 3),
                        "episode": episode,
                        "episode_return": ep_return,
                        "episode_length": ep_length,
                        "success": int(ep_success) if env.goal_layout is not None else "",
                        "updates": updates,
                    }
                    for k in STAT_KEYS:
                        row[k] = float(sums[k]) / ep_updates if ep_updates else ""
                    progress.write(row)
                    if bar is not None:
                        bar.set_postfix(ret=f"{ep_return:.4g}")
                    ep_return, ep_length, ep_success, ep_updates = 0.0, 0, False, 0
                    sums = {k: torch.zeros((), device=agent.device) for k in STAT_KEYS}
                    want_stop = stop.requested or (stop_after is not None and step >= stop_after)
                    if step >= next_checkpoint or want_stop:
                        save_checkpoint()
                        next_checkpoint = (
                            step // config.checkpoint_every + 1
                        ) * config.checkpoint_every
                    if want_stop and step < config.steps:
                        status = "interrupted"
                        break
                    obs, _ = env.reset()
            if status == "finished":
                if last_eval is None or not config.eval_every or step % config.eval_every:
                    last_eval = run_eval()
                save_checkpoint()
    finally:
        progress.close()
        evals.close()
        if bar is not None:
            bar.close()
        env.close()
    return {
        "run_dir": str(run_dir),
        "status": status,
        "step": step,
        "steps_this_session": step - start_step,
        "time_s": time.perf_counter() - t0,
        "final_eval": last_eval,
    }
