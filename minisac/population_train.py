"""Training a population: N SAC runs in one process, one run folder per member.

:func:`train_population` is :func:`minisac.train.train` with a member dimension::

    run = _open(...)                    # fresh, or restored from population.pt
    while run.step < steps:
        done = _act_and_step(run)       # N environments, one step each, into the N buffers
        _learn(run)                     # the population updates due at this step (all members)
        _evaluate_if_due(run)           # every member's evaluation falls on the same step
        _snapshot_if_due(run)           # and its snapshot (networks only), when asked for
        _end_episodes(run, done)        # a progress.csv row per member whose episode ended
        _checkpoint_if_due(run, done)   # (or stop with a checkpoint, when asked)
        _reset_ended(run, done)         # a new episode for those members

**The folders.** The population folder holds ``population.pt`` (the checkpoint of all
members) and ``population.json`` (which members it trains). Each member writes its own run
folder, the one its :class:`TrainConfig` names in ``out``, with the layout of a single run
(:mod:`minisac.runio`): ``config.json`` (with a ``population`` entry), ``COMMAND.txt``,
``progress.csv``, ``eval.csv``, ``snapshots/`` (with ``snapshot_every``) and, at the end,
``checkpoint.pt``; the last two hold the member's networks in :class:`minisac.sac.SAC`'s
format, so ``minisac.train.evaluate(member_dir)``, ``load_agent`` and :mod:`minisac.analysis`
read a member as they read a single run. A member
folder cannot be resumed on its own (its checkpoint has no optimiser state): resume the
population.

**Exact resume.** ``population.pt`` holds the population agent and its optimisers, the
buffers, every member's generator, torch's generator, the counters, the unfinished episodes'
tallies and the environments. An environment whose pickle holds its state (Pendulum and the
other classic-control envs) is pickled, so a checkpoint may fall in the middle of an episode:
on the first step at or after each multiple of ``checkpoint_every``. An environment that
pickles only its constructor's arguments (``gymnasium.utils.EzPickle``: MuJoCo envs, the mazes)
is saved as a single run saves it, by its generator's state at an episode end: such a
population checkpoints at the first step at or after each multiple on which EVERY member's
episode ends (always the case for fixed-length episodes; envs that terminate early may wait
long). A resumed population continues as the uninterrupted one would, bit for bit on the same
machine and thread count; its CSVs are cut back to the checkpoint's step. On the command line
a Ctrl-C (or SIGTERM) stops the population at the next step that can take a checkpoint, with
one (:class:`CtrlC`); a second one stops it at once.

**Random numbers.** Member k's generator ``numpy.random.default_rng(seed_k)`` draws its
warm-up actions and its minibatch rows; its environment's first reset takes ``seed_k``.
Torch's one generator (seeded with member 0's seed) draws the initial weights and the policy
samples of all members together, so a member is not bit-identical to a single run with its
seed; it is the same agent in distribution (tests/test_population.py).
"""

from __future__ import annotations

import dataclasses
import json
import pickle
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from gymnasium.utils import EzPickle

from minisac import faults
from minisac.distributions import ActionBounds
from minisac.envs import make_env
from minisac.population import Population, PopulationBuffer
from minisac.runio import (
    CHECKPOINT,
    CsvLog,
    atomic_save,
    config_record,
    snapshot_path,
    truncate_csv,
    write_command_file,
    write_config,
)
from minisac.sac import SAC
from minisac.train import (
    EVAL_FIELDS,
    EVAL_SEED_OFFSET,
    PROGRESS_FIELDS,
    STAT_KEYS,
    TrainConfig,
    env_rng_state,
    run_episodes,
    set_env_rng_state,
    updates_due,
    warn_if_no_update,
)

__all__ = ["POPULATION_CHECKPOINT", "check_population_configs", "train_population"]

POPULATION_CHECKPOINT = "population.pt"
# TrainConfig fields every member must share (the loop runs them together).
SHARED_TRAIN_SETTINGS = (
    "env_id",
    "steps",
    "eval_every",
    "eval_episodes",
    "checkpoint_every",
    "snapshot_every",
    "torch_threads",
    "env_kwargs",
)


def check_population_configs(configs: Sequence[TrainConfig]) -> None:
    """Raise ValueError unless the members can train together (one loop, one structure)."""
    if len(configs) < 1:
        raise ValueError("a population needs at least one member TrainConfig.")
    first = configs[0]
    for k, cfg in enumerate(configs):
        for name in SHARED_TRAIN_SETTINGS:
            if getattr(cfg, name) != getattr(first, name):
                raise ValueError(
                    f"member {k} has {name}={getattr(cfg, name)!r} but member 0 has "
                    f"{getattr(first, name)!r}: the members of a population share {name}."
                )
        if cfg.her:
            raise ValueError(
                f"member {k}: a population trains without HER; train that run on its own "
                "with minisac.train."
            )
        if cfg.out is None:
            raise ValueError(f"member {k} has no out folder; every member writes its own.")
    outs = [str(Path(c.out).resolve()) for c in configs]
    if len(set(outs)) != len(outs):
        raise ValueError("two members write the same out folder; give each its own.")


# ----------------------------------------------------------------------------------------------
# The state one call of train_population() advances
# ----------------------------------------------------------------------------------------------
@dataclass(eq=False)
class _Tallies:
    """The unfinished episodes of N members: returns, lengths and summed update statistics.

    ``sums[key]`` is an (N,) tensor; member k's entries restart when its episode ends.
    """

    n: int
    ret: np.ndarray = field(init=False)
    length: np.ndarray = field(init=False)
    success: np.ndarray = field(init=False)
    updates: np.ndarray = field(init=False)
    sums: dict[str, torch.Tensor] = field(init=False)

    def __post_init__(self) -> None:
        self.ret = np.zeros(self.n)
        self.length = np.zeros(self.n, dtype=np.int64)
        self.success = np.zeros(self.n, dtype=bool)
        self.updates = np.zeros(self.n, dtype=np.int64)
        self.sums = {key: torch.zeros(self.n) for key in STAT_KEYS}

    def add_update(self, stats: dict[str, torch.Tensor]) -> None:
        self.updates += 1
        for key in STAT_KEYS:
            self.sums[key] += stats[key]  # (N,)

    def means(self, k: int) -> dict[str, float | str]:
        """Member k's statistics averaged over its episode's updates ("" when none)."""
        n = int(self.updates[k])
        return {key: float(self.sums[key][k]) / n if n else "" for key in STAT_KEYS}

    def restart(self, k: int) -> None:
        self.ret[k], self.length[k], self.success[k], self.updates[k] = 0.0, 0, False, 0
        for key in STAT_KEYS:
            self.sums[key][k] = 0.0


@dataclass(eq=False)
class _PopulationRun:
    """Everything :func:`train_population` advances, for N members at once."""

    configs: list[TrainConfig]
    folder: Path
    envs: list
    bounds: ActionBounds
    agent: Population
    buffer: PopulationBuffer
    rngs: list[np.random.Generator]
    tallies: _Tallies
    obs: np.ndarray | None = None  # (N, obs_dim)
    step: int = 0
    episodes: np.ndarray | None = None  # (N,) finished episodes per member
    updates: int = 0
    t0: float = 0.0
    next_checkpoint: int = 0
    last_eval_step: int = -1
    ended: np.ndarray | None = None  # (N,) episodes that ended this step, not yet reset
    progress: list[CsvLog] = field(default_factory=list)
    evals: list[CsvLog] = field(default_factory=list)
    eval_agents: list[SAC] = field(default_factory=list)  # (N,) built at the first evaluation

    @property
    def n(self) -> int:
        return len(self.configs)

    def seconds(self) -> float:
        return time.perf_counter() - self.t0

    def close(self) -> None:
        for log in [*self.progress, *self.evals]:
            log.close()
        for env in self.envs:
            env.close()


def _build(configs: list[TrainConfig], folder: Path) -> _PopulationRun:
    """N environments, the population agent (torch seeded with member 0's seed), the buffers."""
    first = configs[0]
    envs = [make_env(c.env_id, seed=None, **c.env_kwargs) for c in configs]
    obs_dim = int(envs[0].observation_space.shape[0])
    act_dim = int(envs[0].action_space.shape[0])
    torch.manual_seed(first.seed)  # all members' initial weights and policy samples
    agent = Population(obs_dim, act_dim, [c.sac for c in configs])
    capacity = min(first.sac.buffer_size, first.steps)
    buffer = PopulationBuffer(len(configs), capacity, obs_dim, act_dim)
    rngs = [np.random.default_rng(c.seed) for c in configs]
    bounds = ActionBounds.from_space(envs[0].action_space)
    run = _PopulationRun(configs, folder, envs, bounds, agent, buffer, rngs, _Tallies(len(configs)))
    run.episodes = np.zeros(len(configs), dtype=np.int64)
    return run


def _start_fresh(run: _PopulationRun) -> None:
    """Each member's first reset and action space take its own seed."""
    observations = []
    for env, cfg in zip(run.envs, run.configs, strict=True):
        obs, _ = env.reset(seed=cfg.seed)
        env.action_space.seed(cfg.seed)
        observations.append(obs)
    run.obs = np.stack(observations)


# ----------------------------------------------------------------------------------------------
# Checkpoints
# ----------------------------------------------------------------------------------------------
def _checkpoint_state(run: _PopulationRun) -> dict:
    """Everything an exact resume needs (see the module docstring)."""
    tallies = run.tallies
    return {
        "configs": [c.to_dict() for c in run.configs],
        "agent": run.agent.state_dict(),
        "buffer": run.buffer.state_dict(),
        "step": run.step,
        "episodes": run.episodes.copy(),
        "updates": run.updates,
        "time_s": run.seconds(),
        "last_eval_step": run.last_eval_step,
        "obs": run.obs.copy(),
        "numpy_rngs": [rng.bit_generator.state for rng in run.rngs],
        "torch_rng": torch.get_rng_state(),
        "envs": _env_states(run.envs),
        "ended": run.ended.copy(),
        "tallies": {
            "ret": tallies.ret.copy(),
            "length": tallies.length.copy(),
            "success": tallies.success.copy(),
            "updates": tallies.updates.copy(),
            "sums": {k: v.clone() for k, v in tallies.sums.items()},
        },
    }


def _restore(run: _PopulationRun) -> None:
    """Continue from population.pt: agent, buffers, generators, environments, CSVs cut back.

    Members are matched by env, seed and run folder *name*, so a copy of the population and
    its members' folders elsewhere (a Ray task's folder on another node) resumes too.
    """
    ckpt = torch.load(run.folder / POPULATION_CHECKPOINT, weights_only=False)
    saved = [(c["env_id"], c["seed"], Path(c["out"]).name) for c in ckpt["configs"]]
    wanted = [(c.env_id, c.seed, Path(c.out).name) for c in run.configs]
    if saved != wanted:
        raise ValueError(
            f"{run.folder / POPULATION_CHECKPOINT} trains members {saved}; resume it with the "
            f"same members (env, seed, run folder name), not {wanted}."
        )
    run.agent.load_state_dict(ckpt["agent"])
    run.buffer.load_state_dict(ckpt["buffer"])
    run.step, run.updates = ckpt["step"], ckpt["updates"]
    run.episodes = ckpt["episodes"].copy()
    run.t0 = -ckpt["time_s"]
    run.last_eval_step = ckpt["last_eval_step"]
    run.obs = ckpt["obs"].copy()
    for rng, state in zip(run.rngs, ckpt["numpy_rngs"], strict=True):
        rng.bit_generator.state = state
    torch.set_rng_state(ckpt["torch_rng"])
    _restore_envs(run, ckpt["envs"])
    run.ended = ckpt["ended"].copy()
    _reset_ended(run, run.ended)  # as the uninterrupted run did right after its checkpoint
    saved_tallies = ckpt["tallies"]
    for name in ("ret", "length", "success", "updates"):
        setattr(run.tallies, name, saved_tallies[name].copy())
    run.tallies.sums = {k: v.clone() for k, v in saved_tallies["sums"].items()}
    for cfg in run.configs:
        truncate_csv(Path(cfg.out) / "progress.csv", PROGRESS_FIELDS, run.step)
        truncate_csv(Path(cfg.out) / "eval.csv", EVAL_FIELDS, run.step)


def pickles_its_state(env) -> bool:
    """Whether pickling ``env`` keeps its state (False for ``EzPickle`` envs, whose pickle
    holds their constructor's arguments only, so unpickling builds a fresh env)."""
    return not isinstance(env.unwrapped, EzPickle)


def _env_states(envs: list) -> dict:
    """The environments' states: pickled where that keeps them, else their generators' states
    (only taken when every episode has just ended; see :func:`_can_checkpoint`)."""
    if all(pickles_its_state(env) for env in envs):
        return {"pickled": [pickle.dumps(env) for env in envs]}
    return {"generators": [env_rng_state(env) for env in envs]}


def _restore_envs(run: _PopulationRun, states: dict) -> None:
    if "pickled" in states:
        for env in run.envs:
            env.close()
        run.envs = [pickle.loads(blob) for blob in states["pickled"]]
    else:  # every episode had ended: the next reset draws from the restored generator
        for env, state in zip(run.envs, states["generators"], strict=True):
            set_env_rng_state(env, state)


def _can_checkpoint(run: _PopulationRun, done: np.ndarray) -> bool:
    """Mid-episode where every env pickles its state; else only when every episode ended."""
    return bool(done.all()) or all(pickles_its_state(env) for env in run.envs)


def _save_checkpoint(run: _PopulationRun) -> None:
    """population.pt (atomically), then the fault gate's "checkpoint" point."""
    atomic_save(_checkpoint_state(run), run.folder / POPULATION_CHECKPOINT)
    faults.reached("checkpoint", run.folder, run.step)  # a test may hold (or kill) us here


def _checkpoint_if_due(run: _PopulationRun, done: np.ndarray, asked: bool = False) -> bool:
    """Checkpoint when one is due (or ``asked``) and possible; returns whether it did."""
    if not (asked or run.step >= run.next_checkpoint) or not _can_checkpoint(run, done):
        return False
    run.ended = done.copy()
    _save_checkpoint(run)
    run.next_checkpoint = _next_multiple(run.step, run.configs[0].checkpoint_every)
    return True


def _next_multiple(step: int, every: int) -> int:
    return (step // every + 1) * every


def member_agent(agent: Population, k: int) -> SAC:
    """Member k as a single :class:`SAC` agent (its networks and log α; fresh optimisers).

    Built under ``torch.random.fork_rng`` so that making it draws nothing from the
    population's torch generator (the run stays exactly resumable).
    """
    with torch.random.fork_rng(devices=[]):
        single = SAC(agent.obs_dim, agent.act_dim, agent.configs[k])
    single.load_state_dict(agent.member_network_state(k))
    return single


def _save_member_checkpoints(run: _PopulationRun) -> None:
    """Each member's checkpoint.pt in a single run's format (networks only, no optimisers)."""
    for k, cfg in enumerate(run.configs):
        state = {
            "config": cfg.to_dict(),
            "obs_dim": run.agent.obs_dim,
            "act_dim": run.agent.act_dim,
            "agent": run.agent.member_network_state(k),
            "step": run.step,
            "episode": int(run.episodes[k]),
            "updates": run.updates,
            "time_s": run.seconds(),
            "population": str(run.folder),
        }
        atomic_save(state, Path(cfg.out) / CHECKPOINT)


# ----------------------------------------------------------------------------------------------
# Starting: folders, records, logs
# ----------------------------------------------------------------------------------------------
def _check_folders(folder: Path, configs: list[TrainConfig], resume: bool) -> None:
    """Refuse to start over an existing population or run, or to resume without a population."""
    exists = (folder / POPULATION_CHECKPOINT).exists()
    if exists and not resume:
        raise ValueError(
            f"{folder} already holds a population; pass --resume (resume=True) to continue it "
            "or choose a new --out."
        )
    if resume and not exists:
        raise ValueError(
            f"--resume: {folder / POPULATION_CHECKPOINT} does not exist; start the population "
            "without --resume."
        )
    for cfg in configs:
        if not resume and (Path(cfg.out) / CHECKPOINT).exists():
            raise ValueError(
                f"{cfg.out} already holds a run (its {CHECKPOINT}); a population does not "
                "write over it: choose a new --out."
            )


def _write_records(run: _PopulationRun, command: list[str] | None, resumed: bool) -> None:
    """Each member's config.json and COMMAND.txt; the population's population.json."""
    members = [{"seed": c.seed, "out": str(c.out)} for c in run.configs]
    for k, cfg in enumerate(run.configs):
        out = Path(cfg.out)
        out.mkdir(parents=True, exist_ok=True)
        record = config_record(cfg.to_dict(), command)
        record["population"] = {"folder": str(run.folder), "member": k, "size": run.n}
        write_config(out, record)
        write_command_file(out / "COMMAND.txt", record, run.step if resumed else None, resumed)
    (run.folder / "population.json").write_text(json.dumps({"members": members}, indent=2))


def _open(configs: list[TrainConfig], folder: Path, resume: bool, command) -> _PopulationRun:
    _check_folders(folder, configs, resume)
    warn_if_no_update(configs[0])  # a single run's warning: the members share these steps
    torch.set_num_threads(configs[0].torch_threads)
    folder.mkdir(parents=True, exist_ok=True)
    run = _build(configs, folder)
    if resume:
        _restore(run)
    else:
        for cfg in configs:
            for name in ("progress.csv", "eval.csv"):
                (Path(cfg.out) / name).unlink(missing_ok=True)
        _start_fresh(run)
    _write_records(run, command, resume)
    run.progress = [CsvLog(Path(c.out) / "progress.csv", PROGRESS_FIELDS) for c in configs]
    run.evals = [CsvLog(Path(c.out) / "eval.csv", EVAL_FIELDS) for c in configs]
    run.t0 += time.perf_counter()
    run.next_checkpoint = _next_multiple(run.step, configs[0].checkpoint_every)
    return run


# ----------------------------------------------------------------------------------------------
# The pieces of one step
# ----------------------------------------------------------------------------------------------
def _act_and_step(run: _PopulationRun) -> np.ndarray:
    """Every member acts and steps its environment; returns which episodes ended, (N,) bool.

    Warm-up: uniform actions from each member's generator; then samples from π_k.
    """
    if run.step < run.configs[0].sac.learning_starts:
        act_dim = run.agent.act_dim
        actions = np.stack([rng.uniform(-1.0, 1.0, size=act_dim) for rng in run.rngs])
        actions = actions.astype(np.float32)  # (N, act_dim)
    else:
        actions = run.agent.act(run.obs)  # (N, act_dim)
    next_obs, rewards, terminated, done = [], [], [], []
    for k, env in enumerate(run.envs):
        obs, reward, term, trunc, info = env.step(run.bounds.to_env(actions[k]))
        next_obs.append(obs)
        rewards.append(reward)
        terminated.append(term)
        done.append(term or trunc)
        run.tallies.ret[k] += float(reward)
        run.tallies.success[k] |= bool(info.get("success", info.get("is_success", False)))
    next_obs = np.stack(next_obs)
    run.buffer.add(run.obs, actions, np.array(rewards), next_obs, np.array(terminated))
    run.obs = next_obs
    run.tallies.length += 1
    run.step += 1
    return np.array(done)


def _learn(run: _PopulationRun) -> None:
    """The population updates due after this step (:func:`minisac.train.updates_due`)."""
    sac = run.configs[0].sac
    for _ in range(updates_due(run.step, len(run.buffer), sac)):
        batch = run.buffer.sample(sac.batch_size, run.rngs)
        stats = run.agent.update(batch, return_floats=False)
        run.updates += 1
        run.tallies.add_update(stats)


def _evaluation_agents(run: _PopulationRun) -> list[SAC]:
    """Every member as a single :class:`SAC` holding its networks of this step.

    Built once (:func:`member_agent`) and then reloaded at each evaluation: building a SAC
    costs far more than copying its weights in, and the copy acts exactly as a fresh one.
    """
    if not run.eval_agents:
        run.eval_agents = [member_agent(run.agent, k) for k in range(run.n)]
        return run.eval_agents
    for k, single in enumerate(run.eval_agents):
        single.load_state_dict(run.agent.member_network_state(k))
    return run.eval_agents


def _evaluate_all(run: _PopulationRun) -> None:
    """Every member's deterministic evaluation (seeds seed_k + EVAL_SEED_OFFSET + i)."""
    first = run.configs[0]
    for k, (cfg, agent) in enumerate(zip(run.configs, _evaluation_agents(run), strict=True)):
        result = run_episodes(
            agent, cfg.env_id, first.eval_episodes, cfg.seed + EVAL_SEED_OFFSET, cfg.env_kwargs
        )
        row = {"step": run.step, "time_s": round(run.seconds(), 3)}
        row.update({key: result[key] for key in EVAL_FIELDS[2:]})
        run.evals[k].write(row)
    run.last_eval_step = run.step


def _evaluate_if_due(run: _PopulationRun) -> None:
    every = run.configs[0].eval_every
    if every and run.step % every == 0:
        _evaluate_all(run)


def _snapshot_if_due(run: _PopulationRun) -> None:
    """Every member's networks at this step in its snapshots/ (a single run's snapshot format)."""
    every = run.configs[0].snapshot_every
    if not every or run.step % every:
        return
    for k, cfg in enumerate(run.configs):
        path = snapshot_path(cfg.out, run.step)
        path.parent.mkdir(exist_ok=True)
        snapshot = {
            "config": cfg.to_dict(),
            "obs_dim": run.agent.obs_dim,
            "act_dim": run.agent.act_dim,
            "step": run.step,
            "agent": run.agent.member_network_state(k),
        }
        atomic_save(snapshot, path)


def _end_episodes(run: _PopulationRun, done: np.ndarray) -> None:
    """A progress.csv row for each member whose episode ended."""
    for k in np.flatnonzero(done):
        run.episodes[k] += 1
        tallies = run.tallies
        row = {
            "step": run.step,
            "time_s": round(run.seconds(), 3),
            "episode": int(run.episodes[k]),
            "episode_return": float(tallies.ret[k]),
            "episode_length": int(tallies.length[k]),
            "success": int(tallies.success[k]) if run.envs[k].goal_layout is not None else "",
            "updates": run.updates,
            **tallies.means(k),
        }
        run.progress[k].write(row)
        tallies.restart(k)


def _reset_ended(run: _PopulationRun, done: np.ndarray) -> None:
    """A new episode for every member whose episode ended (after any checkpoint)."""
    for k in np.flatnonzero(done):
        run.obs[k], _ = run.envs[k].reset()


# ----------------------------------------------------------------------------------------------
# The loop
# ----------------------------------------------------------------------------------------------
def train_population(
    configs: Sequence[TrainConfig],
    folder: str | Path,
    resume: bool = False,
    command: list[str] | None = None,
    stop_requested: Callable[[], bool] | None = None,
    on_episodes_end: Callable[[int], None] | None = None,
) -> dict:
    """Train the members ``configs`` together; ``folder`` holds the population's checkpoint.

    Each ``configs[k]`` is a single run's settings (its own ``seed`` and ``out``); they must
    share the loop's settings (:data:`SHARED_TRAIN_SETTINGS`) and the agent's structure
    (:data:`minisac.population.SHARED_SETTINGS`). ``stop_requested()``, asked after every
    step, stops the population at the next step that can take a checkpoint, with one (status
    ``interrupted``; resume continues exactly); a sweep passes its stop request here.
    ``on_episodes_end(step)`` is called after every step on which some member's episode
    ended, once those members' ``progress.csv`` rows are written (a notebook redraws its
    figure there); it should only read, since anything it draws from torch's generator
    changes the run. Returns plain data: the folder, the status, the step and the members'
    run folders.
    """
    configs = list(configs)
    check_population_configs(configs)
    run = _open(configs, Path(folder), resume, command)
    steps, status = configs[0].steps, "finished"
    try:
        while run.step < steps:
            done = _act_and_step(run)
            _learn(run)
            _evaluate_if_due(run)
            _snapshot_if_due(run)
            _end_episodes(run, done)
            if on_episodes_end is not None and done.any():
                on_episodes_end(run.step)
            asked = stop_requested is not None and stop_requested() and run.step < steps
            if _checkpoint_if_due(run, done, asked) and asked:
                status = "interrupted"
                break
            _reset_ended(run, done)
        if status == "finished":
            _finish(run)
    finally:
        run.close()
    return {
        "folder": str(run.folder),
        "status": status,
        "step": run.step,
        "time_s": run.seconds(),
        "members": [str(c.out) for c in configs],
    }


class CtrlC:
    """SIGINT while training a population: the first asks it to stop at the next step with a
    checkpoint (``asked()`` becomes True; ``--resume`` continues exactly), the second stops
    at once (the last checkpoint remains)."""

    def __init__(self) -> None:
        self.requested = False
        self.previous = None

    def asked(self) -> bool:
        return self.requested

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print(
            "\nstopping at the next checkpoint that can be taken (Ctrl-C again: now)",
            file=sys.stderr,
        )

    def __enter__(self) -> CtrlC:
        self.previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        signal.signal(signal.SIGINT, self.previous)


def _finish(run: _PopulationRun) -> None:
    """A final evaluation (unless one fell on the last step), the members' checkpoint.pt files
    and the population's last checkpoint."""
    if run.last_eval_step != run.step:
        _evaluate_all(run)
    _save_member_checkpoints(run)
    run.ended = np.zeros(run.n, dtype=bool)
    if _can_checkpoint(run, run.ended):
        _save_checkpoint(run)


def member_configs(config: TrainConfig, n_members: int) -> list[TrainConfig]:
    """N copies of ``config`` with seeds seed, seed + 1, … and run folders ``out/seed_<s>``."""
    if int(n_members) < 1:
        raise ValueError(f"--population must be a positive integer, got {n_members}.")
    return [
        dataclasses.replace(
            config, seed=config.seed + k, out=str(Path(config.out) / f"seed_{config.seed + k}")
        )
        for k in range(int(n_members))
    ]
