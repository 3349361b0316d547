"""The Ray backend of :mod:`minisac.sweep`: one plain Ray task per run (or per population), on
any node of a cluster.

:class:`RayBackend` is what ``run_sweep(..., backend=RayBackend(address, storage))`` is given
(``minisac sweep --backend ray`` does this); this module builds on :mod:`minisac.sweep`, which
never imports it.

How a run travels, assuming no folder that every node shares:

1. **Code and versions.** The sweep's Ray job carries minisac's code (``runtime_env`` with
   ``py_modules=[minisac]``), and each task the versions the driver runs (:func:`versions`). A worker whose
   Python, torch, numpy, gymnasium or minisac source differ refuses the run with a message: an
   exact resume needs the same versions everywhere.
2. **Storage.** Run folders live in the sweep's *storage* (:class:`RunStore`): ``out`` itself by
   default, or any fsspec URI (``s3://bucket/sweeps/x``, ``gs://...``, a folder all nodes mount).
   A task copies its run folder from storage to a temporary folder on its own node, works out
   there whether to start or resume it, and trains there.
3. **Checkpoints reach storage.** While the run trains, :class:`FolderSync` copies the folder to
   storage after each new checkpoint, and once more when the run ends; ``checkpoint.pt`` is
   written last, so storage never holds a checkpoint without the logs before it.
4. **A lost worker or node.** Ray runs the task again elsewhere (``max_retries``); the new
   attempt finds the last checkpoint in storage and resumes from it. When the retries are used
   up, the run fails with Ray's own cause ("the worker died ...") and the node it was on.
5. **Ctrl-C.** A small actor, :class:`SweepControl`, holds the sweep's stop level; each task
   passes ``train`` a :class:`RemoteStopLevel` as ``should_stop``, which reads the actor every
   :data:`READ_EVERY` steps, so a stop reaches a run within that many steps.
6. **Back to out/.** The driver copies storage into ``out/`` before and after the runs
   (:meth:`RunStore.pull`), so ``out/`` ends up holding ordinary run folders.
7. **Populations** (``RayBackend(population=True)``, ``--population on``): the runs that can
   share a population are grouped as on the local backend (:func:`minisac.sweep.population_groups`,
   one population per CPU of the cluster at most), and each population is one task
   (:func:`train_population_on_worker`). Its checkpoint lives in storage beside the run folders,
   at ``populations/<id>/population.pt``; the task fetches it and its members' folders, and a
   retry or a rerun resumes it from there.

Tune was not used: a minisac run folder already is a resumable trial (checkpoints with RNG,
optimiser and buffer, incremental reruns, ``sweep.csv``), and Tune's SIGINT handling stops
trials without letting them checkpoint at their episode end.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
import platform
import posixpath
import shutil
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

import fsspec

import minisac
from minisac import faults
from minisac.population_train import POPULATION_CHECKPOINT
from minisac.runio import BUFFER, CHECKPOINT, TEMPORARY_SUFFIX
from minisac.sweep import (
    PopulationGroup,
    RunOutcome,
    RunPlan,
    Sweep,
    SweepError,
    execute_population,
    execute_run,
    last_eval_step,
    population_groups,
    run_state,
)
from minisac.train import STOP_AT_EPISODE_END, TrainConfig

MAX_RETRIES = 3  # attempts after a lost worker or node, each resuming from the last checkpoint
READ_EVERY = 20  # steps between two reads of the sweep's stop level by a run (one remote call)
RAY_MISSING = "--backend ray needs Ray, an optional extra: pip install 'minisac[ray]'"
PARTIAL = ".uploading"  # suffix of a file being written to storage


def import_ray():
    """The ``ray`` module, or a SweepError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise SweepError(RAY_MISSING) from None
    return ray


# ----------------------------------------------------------------------------------------------
# Versions: the driver's and a worker's must agree
# ----------------------------------------------------------------------------------------------
class VersionMismatch(RuntimeError):
    """A worker runs other versions than the driver; the message lists them."""


@functools.cache
def source_digest() -> str:
    """A short hash of minisac's Python source, the same wherever the same code runs."""
    root = Path(minisac.__file__).parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def versions() -> dict[str, str]:
    """What a run's numbers depend on: Python, torch, numpy, gymnasium and minisac's source."""
    import gymnasium
    import numpy
    import torch

    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": numpy.__version__,
        "gymnasium": gymnasium.__version__,
        "minisac": f"{minisac.__version__} (source {source_digest()})",
    }


def check_versions(driver: dict[str, str], where: str = "this worker") -> None:
    """Raise VersionMismatch when this process's :func:`versions` differ from ``driver``."""
    mine = versions()
    differences = [
        f"{key} {value} on the driver, {mine.get(key)} here"
        for key, value in driver.items()
        if mine.get(key) != value
    ]
    if differences:
        raise VersionMismatch(
            f"{where} runs other versions than the driver: {'; '.join(differences)}. Install "
            f"the same ones on every node (pip install -r environment.lock -r "
            f"requirements-ray.lock); a run resumed elsewhere must compute the same numbers."
        )


def runtime_env() -> dict:
    """Ship minisac's code with every task, and keep each run single-threaded.

    A fault-injection gate set on the driver (``MINISAC_FAULT_GATE``, tests only: see
    :mod:`minisac.faults`) reaches the workers too.
    """
    env_vars = {"OMP_NUM_THREADS": "1"}
    if os.environ.get(faults.GATE_VARIABLE):
        env_vars[faults.GATE_VARIABLE] = os.environ[faults.GATE_VARIABLE]
    return {
        "py_modules": [str(Path(minisac.__file__).parent)],
        "excludes": ["__pycache__"],
        "env_vars": env_vars,
    }


# ----------------------------------------------------------------------------------------------
# Storage: one folder per run, at a path or fsspec URI
# ----------------------------------------------------------------------------------------------
class RunStore:
    """The sweep's storage: ``<uri>/<run name>/`` holds each run folder, as ``out/`` does."""

    def __init__(self, uri: str | Path) -> None:
        self.uri = str(uri)
        self.fs, self.root = fsspec.core.url_to_fs(self.uri)

    def __reduce__(self):  # a task gets the URI and opens the filesystem itself
        return (RunStore, (self.uri,))

    def where(self, name: str) -> str:
        return posixpath.join(self.uri, name)

    def is_folder(self, path: Path) -> bool:
        """The storage is this local folder (then nothing needs copying to or from it)."""
        protocols = self.fs.protocol if isinstance(self.fs.protocol, tuple) else (self.fs.protocol,)
        return "file" in protocols and Path(self.root).resolve() == Path(path).resolve()

    def files(self, name: str) -> list[str]:
        """The paths, relative to the run folder, of the files the run has in storage."""
        folder = posixpath.join(self.root, name)
        if not self.fs.isdir(folder):
            return []
        found = self.fs.find(folder)
        prefix = self.fs._strip_protocol(folder).rstrip("/") + "/"  # noqa: SLF001
        return sorted(p[len(prefix) :] for p in found if not p.endswith(PARTIAL))

    def download(self, name: str, dest: Path) -> list[str]:
        """Copy the run's folder from storage into ``dest`` (created; files overwritten)."""
        dest.mkdir(parents=True, exist_ok=True)
        files = self.files(name)
        for rel in files:
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            self.fs.get_file(posixpath.join(self.root, name, rel), str(dest / rel))
        return files

    def upload(self, src: Path, name: str, rel_paths: list[str]) -> None:
        """Copy files of ``src`` to the run's folder, each one whole or not at all: first every
        file under a temporary name, then each renamed into place, in order."""
        remotes = [posixpath.join(self.root, name, rel) for rel in rel_paths]
        for rel, remote in zip(rel_paths, remotes, strict=True):
            self.fs.makedirs(posixpath.dirname(remote), exist_ok=True)
            self.fs.put_file(str(src / rel), remote + PARTIAL)
        for remote in remotes:
            self.fs.mv(remote + PARTIAL, remote)

    def pull(self, sweep: Sweep) -> None:
        """Copy every run folder from storage into ``out/`` (nothing to do when storage is out)."""
        if self.is_folder(sweep.out):
            return
        for plan in sweep.runs:
            self.download(plan.name, plan.run_dir)


def _stamp(path: Path) -> tuple[int, int] | None:
    """Identifies one version of a file written atomically (a new inode each time)."""
    try:
        info = path.stat()
    except FileNotFoundError:
        return None
    return (info.st_ino, info.st_mtime_ns)


class FolderSync:
    """Copies a training run's folder to storage after each new checkpoint, when ``train``
    starts (its COMMAND.txt line), and when it ends.

    ``train`` writes ``checkpoint.pt`` and then ``buffer.pt`` at an episode end, each atomically,
    while the CSVs only grow (a resume truncates them to the checkpoint's step). So a copy of the
    folder is one consistent state when neither file changed while it was taken and the buffer
    is not older than the checkpoint. The copy goes to storage with ``checkpoint.pt`` last.

    A population's task syncs a tree laid out as storage is (``name`` ""): its members' run
    folders and ``populations/<id>/``, with ``checkpoint`` that population's
    ``population.pt`` (it holds the buffers: no ``buffer.pt``) and ``started`` its first
    member's COMMAND.txt.
    """

    def __init__(
        self,
        store: RunStore,
        name: str,
        run_dir: Path,
        save_buffer: bool,
        in_storage: tuple[str, ...] = (),
        checkpoint: str = CHECKPOINT,
        started: str = "COMMAND.txt",
    ) -> None:
        self.store, self.name, self.run_dir = store, name, run_dir
        self.save_buffer = save_buffer
        self.checkpoint, self.started = checkpoint, started  # paths relative to run_dir
        self.staging = run_dir.parent / f"{run_dir.name}.staging"
        self.sent = {  # file -> (size, mtime) as storage has it (``in_storage``: just fetched)
            rel: stamp for rel, stamp in self._files(run_dir).items() if rel in in_storage
        }
        self.sent_trigger = self._trigger()
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="folder-sync", daemon=True)

    def __enter__(self) -> FolderSync:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._done.set()
        self._thread.join()
        while not self.push():  # the run has ended: nothing changes the folder any more
            pass

    def _trigger(self) -> tuple:
        """A new checkpoint, or a new COMMAND.txt (train has (re)started: a resume shows)."""
        return (_stamp(self.run_dir / self.checkpoint), _stamp(self.run_dir / self.started))

    @staticmethod
    def _files(folder: Path) -> dict[str, tuple[int, int]]:
        found = {}
        for path in sorted(p for p in folder.rglob("*") if p.is_file()):
            info = path.stat()
            found[path.relative_to(folder).as_posix()] = (info.st_size, info.st_mtime_ns)
        return found

    def _watch(self) -> None:
        while not self._done.wait(0.5):
            if self._trigger() != self.sent_trigger:
                self.push()

    def _checkpoint_pair(self) -> tuple | None:
        """The stamps of checkpoint.pt and buffer.pt, None while train is between the two."""
        checkpoint = _stamp(self.run_dir / self.checkpoint)
        buffer = _stamp(self.run_dir / BUFFER)
        if self.save_buffer and checkpoint is not None:
            if buffer is None or buffer[1] < checkpoint[1]:
                return None
        return (checkpoint, buffer)

    def _stage(self) -> tuple | None:
        """Copy the folder to ``staging``; the checkpoint pair's stamps, or None to try again.

        ``atomic_save``'s temporary files (``*.tmp``, ``runio.TEMPORARY_SUFFIX``) stay behind:
        train renames one into place at any moment, and a copy that listed it would find it
        gone. A file that vanishes during the copy all the same means train wrote meanwhile, so
        it is a try again, not an error.
        """
        before = self._checkpoint_pair()
        if before is None:
            return None
        shutil.rmtree(self.staging, ignore_errors=True)
        try:
            temporary = shutil.ignore_patterns("*" + TEMPORARY_SUFFIX)
            shutil.copytree(self.run_dir, self.staging, ignore=temporary)
        except shutil.Error as error:  # (source, destination, why) for each file not copied
            if any(Path(source).exists() for source, _, _ in error.args[0]):
                raise  # a file that is still there could not be copied: not train's doing
            return None
        return before if self._checkpoint_pair() == before else None

    def push(self) -> bool:
        """Send the folder's changed files to storage; False if train wrote during the copy."""
        trigger = self._trigger()
        if self._stage() is None:
            return False
        files = self._files(self.staging)  # copytree keeps mtimes: unchanged files compare equal
        changed = [rel for rel, stamp in files.items() if self.sent.get(rel) != stamp]
        last = [rel for rel in (BUFFER, self.checkpoint) if rel in changed]
        self.store.upload(self.staging, self.name, [r for r in changed if r not in last] + last)
        self.sent.update(files)
        self.sent_trigger = trigger
        return True


# ----------------------------------------------------------------------------------------------
# The task and its controller
# ----------------------------------------------------------------------------------------------
class SweepControl:
    """A Ray actor beside the driver: the stop level the tasks poll, and where each run is."""

    def __init__(self) -> None:
        self.stop_level = 0
        self.places: dict[str, str] = {}

    def started(self, name: str, where: str) -> None:
        self.places[name] = where

    def where(self, name: str) -> str:
        return self.places.get(name, "a worker that never reported")

    def set_level(self, level: int) -> None:
        self.stop_level = level

    def level(self) -> int:
        return self.stop_level


class RemoteStopLevel:
    """The sweep's stop level as a run sees it: ``train``'s ``should_stop``, inside a task.

    ``train`` asks once per step; a remote call per step would cost a round trip each, so this
    reads the :class:`SweepControl` actor on the first call and on every ``every``-th call
    after, and answers the last level read in between. A stop thus reaches the run within
    ``every`` steps of the sweep setting it (counted in calls, not seconds). A read that raises
    one of ``gone`` (the actor died with its driver, whose job Ray then ends) keeps the last level.
    """

    def __init__(
        self, read: Callable[[], int], every: int = READ_EVERY, gone: tuple[type, ...] = ()
    ) -> None:
        self.read, self.every, self.gone = read, every, gone
        self.calls, self.level = 0, 0

    def __call__(self) -> int:
        if self.calls % self.every == 0:
            try:
                self.level = self.read()
            except self.gone:  # no controller: nothing new to pass on
                pass
        self.calls += 1
        return self.level


def _this_worker() -> str:
    ray = import_ray()
    node = ray.get_runtime_context().get_node_id()
    return f"node {ray.util.get_node_ip_address()} ({node[:8]}), pid {os.getpid()}"


def train_on_worker(
    name: str, config: TrainConfig, command: list[str], store: RunStore, driver: dict, control
) -> RunOutcome:
    """One run inside a Ray task: check versions, fetch the folder, train it, send it back."""
    ray = import_ray()
    where = _this_worker()
    control.started.remote(name, where)
    check_versions(driver, f"The worker at {where}")

    stop_level = RemoteStopLevel(
        lambda: ray.get(control.level.remote()), gone=(ray.exceptions.RayActorError,)
    )
    if stop_level():
        return RunOutcome(name, "not started", node=where)
    with tempfile.TemporaryDirectory(prefix="minisac-run-") as scratch:
        run_dir = Path(scratch) / name
        fetched = tuple(store.download(name, run_dir))
        local = dataclasses.replace(config, out=str(run_dir))
        state = run_state(RunPlan(name, {}, config.seed, local))  # what storage holds now
        if state == "done":
            return RunOutcome(name, "skipped", node=where)
        with FolderSync(store, name, run_dir, config.save_buffer, fetched):
            outcome = execute_run(local, state, command, stop_level)
    if outcome.error:
        outcome.error = outcome.error.replace(str(run_dir), store.where(name))
    outcome.node = where
    return outcome


def population_storage_name(group: PopulationGroup) -> str:
    """Where a population's folder lives in storage: ``populations/<id>``, as in ``out/``."""
    return f"populations/{group.folder.name}"


def train_population_on_worker(
    folder_name: str,
    names: list[str],
    configs: list[TrainConfig],
    command: list[str],
    store: RunStore,
    driver: dict,
    control,
) -> list[RunOutcome]:
    """One population inside a Ray task: check versions, then
    :func:`train_population_from_storage` with the sweep's stop level; one outcome per member."""
    ray = import_ray()
    where = _this_worker()
    for name in names:
        control.started.remote(name, where)
    check_versions(driver, f"The worker at {where}")
    stop_level = RemoteStopLevel(
        lambda: ray.get(control.level.remote()), gone=(ray.exceptions.RayActorError,)
    )
    outcomes = train_population_from_storage(
        folder_name, names, configs, command, store, stop_level
    )
    for outcome in outcomes:
        outcome.node = where
    return outcomes


def train_population_from_storage(
    folder_name: str,
    names: list[str],
    configs: list[TrainConfig],
    command: list[str],
    store: RunStore,
    stop_level: Callable[[], int],
) -> list[RunOutcome]:
    """Fetch a population (its members' folders ``names`` and its own, ``folder_name``) from
    storage into a temporary tree on this node, train it there, send it all back.

    The tree is laid out as storage is, so one :class:`FolderSync` sends it back with
    ``population.pt`` last. A population checkpoint in storage means a resume (after a lost
    worker, or a stopped sweep run again); without one the members start from scratch.
    """
    if stop_level():
        return [RunOutcome(name, "not started") for name in names]
    with tempfile.TemporaryDirectory(prefix="minisac-population-") as scratch:
        tree = Path(scratch) / "storage"
        fetched = [
            f"{folder}/{rel}"
            for folder in [*names, folder_name]
            for rel in store.download(folder, tree / folder)
        ]
        local = [
            dataclasses.replace(c, out=str(tree / n)) for c, n in zip(configs, names, strict=True)
        ]
        folder = tree / folder_name
        resume = (folder / POPULATION_CHECKPOINT).exists()
        checkpoint, started = f"{folder_name}/{POPULATION_CHECKPOINT}", f"{names[0]}/COMMAND.txt"
        with FolderSync(store, "", tree, False, tuple(fetched), checkpoint, started):
            outcomes = execute_population(local, folder, resume, command, stop_level)
    for outcome in outcomes:
        if outcome.error:
            outcome.error = outcome.error.replace(str(tree), store.uri)
    return outcomes


def cluster_cpus(ray) -> int:
    """The CPUs of the Ray cluster this driver is connected to (at least 1)."""
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def describe_failure(err: Exception, where: str) -> str:
    """Ray's reason for a task that did not return (first line), and where it last ran."""
    ray = import_ray()
    cause = getattr(err, "cause", None)
    if isinstance(err, ray.exceptions.RayTaskError) and cause is not None:
        return f"{type(cause).__name__}: {cause}"
    first = str(err).strip().splitlines()[0] if str(err).strip() else ""
    lost = (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError)
    if isinstance(err, lost):
        return (
            f"worker died on {where} ({MAX_RETRIES} retries used up): {type(err).__name__}: {first}"
        )
    return f"Ray task failed on {where}: {type(err).__name__}: {first}"


class RayBackend:
    """The sweep's Ray backend (:class:`minisac.sweep.Backend`): one task per run on the Ray
    cluster at ``address`` (None: start Ray on this machine), run folders kept in ``storage``
    (a path or fsspec URI; None: the sweep's ``out`` itself). With ``population``, one task
    per population of the runs that share a structure (module docstring, point 7).

    Raises SweepError at once when Ray is not installed, before anything is written.
    """

    def __init__(
        self, address: str | None = None, storage: str | None = None, population: bool = False
    ) -> None:
        import_ray()
        self.address, self.storage, self.population = address, storage, population
        self.store: RunStore | None = None
        self.sweep: Sweep | None = None

    def prepare(self, sweep: Sweep) -> None:
        """Open the storage and copy its run folders into ``out/``."""
        self.sweep = sweep
        self.store = RunStore(self.storage if self.storage is not None else sweep.out)
        self.store.pull(sweep)

    def start(self, pending: list[tuple[RunPlan, str]], command: list[str]) -> RayRuns:
        grouping = self.sweep if self.population else None
        return RayRuns(pending, self.address, self._store(), command, grouping)

    def settle(self, sweep: Sweep, outcomes: list[RunOutcome]) -> list[RunOutcome]:
        return check_arrival(sweep, self._store(), outcomes)

    def _store(self) -> RunStore:
        if self.store is None:
            raise RuntimeError("RayBackend.prepare(sweep) must come first (run_sweep calls it).")
        return self.store


class RayRuns:
    """One Ray task per run (``num_cpus=1``) on ``ray.init(address=...)`` (None: a local Ray);
    with ``populations_of`` (the sweep), one task per population of its pending runs, and one
    per run that goes alone."""

    def __init__(
        self,
        pending: list[tuple[RunPlan, str]],
        address: str | None,
        store: RunStore,
        command,
        populations_of: Sweep | None = None,
    ) -> None:
        self.ray = ray = import_ray()
        self.started_here = not ray.is_initialized()
        driver = versions()  # taken with the code that ray.init ships
        if self.started_here:  # a job-level runtime_env (py_modules cannot be given per task)
            try:
                ray.init(address=address, runtime_env=runtime_env(), log_to_driver=False)
            except ConnectionError as err:
                raise SweepError(f"cannot reach a Ray cluster at {address!r}: {err}") from None
        here = ray.get_runtime_context().get_node_id()
        near_driver = ray.util.scheduling_strategies.NodeAffinitySchedulingStrategy(here, soft=True)
        control = ray.remote(SweepControl).options(num_cpus=0, scheduling_strategy=near_driver)
        self.control = control.remote()
        options = {"num_cpus": 1, "max_retries": MAX_RETRIES, "retry_exceptions": False}
        task = ray.remote(train_on_worker).options(**options)
        groups, alone = [], pending
        if populations_of is not None:
            groups, alone = population_groups(populations_of, pending, cluster_cpus(ray))
        population_task = ray.remote(train_population_on_worker).options(**options)
        self.running: dict = {}  # a task's reference -> its run's name, or its members' names
        for group in groups:
            configs = [plan.config for plan in group.plans]
            ref = population_task.remote(
                population_storage_name(group),
                group.names,
                configs,
                command,
                store,
                driver,
                self.control,
            )
            self.running[ref] = group.names
        for plan, _ in alone:
            ref = task.remote(plan.name, plan.config, command, store, driver, self.control)
            self.running[ref] = [plan.name]

    def busy(self) -> bool:
        return bool(self.running)

    def poll(self, timeout: float) -> list[RunOutcome]:
        ready, _ = self.ray.wait(list(self.running), num_returns=1, timeout=timeout)
        return [o for ref in ready for o in self._outcomes(ref, self.running.pop(ref))]

    def _outcomes(self, ref, names: list[str]) -> list[RunOutcome]:
        try:
            result = self.ray.get(ref)
        except Exception as err:  # noqa: BLE001  (the task's worker died or it raised)
            where = self.ray.get(self.control.where.remote(names[0]))
            error = describe_failure(err, where)
            return [RunOutcome(name, "failed", error=error, node=where) for name in names]
        return result if isinstance(result, list) else [result]

    def request_stop(self, level: int) -> None:
        """Set the level in the control actor, and wait until it holds it."""
        self.ray.get(self.control.set_level.remote(max(level, STOP_AT_EPISODE_END)))

    def close(self, now: bool = False) -> None:
        if now:
            for ref in self.running:
                self.ray.cancel(ref, force=True)
        if self.started_here:
            self.ray.shutdown()


def check_arrival(sweep: Sweep, store: RunStore, outcomes: list[RunOutcome]) -> list[RunOutcome]:
    """Copy storage into out/, and fail each finished run whose results did not arrive there."""
    store.pull(sweep)
    plans = {plan.name: plan for plan in sweep.runs}
    checked = []
    for outcome in outcomes:
        last = last_eval_step(plans[outcome.name].run_dir)
        if outcome.status == "finished" and (last is None or last < sweep.steps):
            outcome = RunOutcome(
                outcome.name,
                "failed",
                outcome.seconds,
                error=f"it finished on {outcome.node}, but its results are not in "
                f"{plans[outcome.name].run_dir}: the storage {store.uri} is a folder this "
                f"machine does not share with that node. Pass --storage with a URI every node "
                f"reaches (s3://..., gs://..., a shared mount).",
                node=outcome.node,
            )
        checked.append(outcome)
    return checked
