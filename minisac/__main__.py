"""Command line: ``python -m minisac <verb> ...`` (also installed as ``minisac``).

Verbs live in :data:`COMMANDS`: each entry maps a name to ``(add_arguments, run)``. To add a
verb, write those two functions and call :func:`register` (see ``train`` and ``evaluate``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from minisac.sweep import Backend

COMMANDS: dict[str, tuple[Callable, Callable, str]] = {}


def register(name: str, add_arguments: Callable, run: Callable, help: str) -> None:
    """Add a subcommand: ``add_arguments(parser)`` declares it, ``run(args) -> int`` runs it."""
    COMMANDS[name] = (add_arguments, run, help)


# ----------------------------------------------------------------------------------------------
# train
# ----------------------------------------------------------------------------------------------
def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


def _env_kwargs(text: str) -> dict:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise argparse.ArgumentTypeError(f"--env-kwargs must be a JSON object: {err}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("--env-kwargs must be a JSON object, e.g. '{\"a\": 1}'")
    return value


def add_train_arguments(p: argparse.ArgumentParser) -> None:
    """The train options. They only parse (int, float, str): TrainConfig and SACConfig check
    the ranges, so a setting has one rule and one message whether it comes from here, a sweep
    spec or Python."""
    p.add_argument("--env", required=True, help="Gymnasium id, e.g. Pendulum-v1")
    p.add_argument("--steps", required=True, type=int, help="environment steps")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument(
        "--learning-starts",
        type=int,
        default=10_000,
        help="random-action warm-up steps before learning (default 10000)",
    )
    p.add_argument("--her", action="store_true", help="HER 'future' relabelling (goal envs)")
    p.add_argument("--her-k", type=int, default=4)
    p.add_argument("--alpha", default="auto", help="'auto' or a fixed float >= 0")
    p.add_argument("--target-entropy", type=float, default=None, help="default −dim(A)")
    p.add_argument("--tau", type=float, default=0.005, help="in (0, 1]; 1 = no target network")
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--single-critic", action="store_true")
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--buffer-size", type=int, default=1_000_000)
    p.add_argument("--lr", type=float, default=3e-4, help="learning rate of all three")
    p.add_argument("--hidden", type=int, nargs="+", default=[256, 256])
    p.add_argument("--updates-per-step", type=int, default=1)
    p.add_argument(
        "--update-every",
        type=int,
        default=1,
        help="steps per block of updates: N steps, then N x --updates-per-step updates",
    )
    p.add_argument(
        "--eval-every",
        type=int,
        default=10_000,
        help="steps between evaluations (0: only at the end)",
    )
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--checkpoint-every", type=int, default=10_000)
    p.add_argument("--save-buffer", action="store_true", help="also checkpoint the buffer")
    p.add_argument(
        "--snapshot-every",
        type=int,
        default=0,
        help="keep the agent every N steps in DIR/snapshots/ (0: never)",
    )
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--device", choices=["auto", "cpu", "cuda"], default="cpu")
    p.add_argument(
        "--precision",
        choices=["float32", "bfloat16"],
        default="float32",
        help="matmul precision of the update (bfloat16: autocast, faster on CPUs "
        "with bf16 support)",
    )
    p.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch CPU threads (default: the usable CPUs, at most "
        "minisac.machine.THREADS_CAP, or OMP_NUM_THREADS when set)",
    )
    p.add_argument("--env-kwargs", type=_env_kwargs, default={}, help="JSON passed to gym.make")
    p.add_argument("--no-progress", action="store_true", help="never show a progress bar")
    p.add_argument(
        "--population",
        type=_positive_int,
        default=None,
        help="train N seeds (--seed, --seed + 1, …) together in one process: --out holds "
        "population.pt and one run folder per member, OUT/seed_S (minisac.population_train)",
    )


def resolve_device(name: str) -> str:
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: no CUDA device is available; use --device cpu.")
    return name


def config_from_args(args: argparse.Namespace):
    """The TrainConfig the train options describe (which validates them)."""
    from minisac.machine import default_threads
    from minisac.sac import SACConfig
    from minisac.train import TrainConfig

    sac = SACConfig(
        hidden=tuple(args.hidden),
        actor_lr=args.lr,
        critic_lr=args.lr,
        alpha_lr=args.lr,
        batch_size=args.batch_size,
        buffer_size=args.buffer_size,
        tau=args.tau,
        gamma=args.gamma,
        updates_per_step=args.updates_per_step,
        update_every=args.update_every,
        learning_starts=args.learning_starts,
        alpha=args.alpha,
        target_entropy=args.target_entropy,
        n_critics=1 if args.single_critic else 2,
        device=resolve_device(args.device),
        precision=args.precision,
    )
    return TrainConfig(
        env_id=args.env,
        steps=args.steps,
        seed=args.seed,
        out=args.out,
        her=args.her,
        her_k=args.her_k,
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        checkpoint_every=args.checkpoint_every,
        save_buffer=args.save_buffer,
        snapshot_every=args.snapshot_every,
        torch_threads=default_threads() if args.threads is None else args.threads,
        progress_bar=False if args.no_progress else None,
        env_kwargs=args.env_kwargs,
        sac=sac,
    )


@contextlib.contextmanager
def sigterm_as_ctrl_c():
    """While training, SIGTERM (``kill``, ``docker stop``, a batch system's time limit) does what
    the first Ctrl-C does: the run (or, in ``sweep``, every run) stops at the end of its episode
    with a checkpoint. The handler raises SIGINT, so that the SIGINT handler of train (or of
    the sweep) decides what happens."""

    def forward(signum, frame) -> None:
        signal.raise_signal(signal.SIGINT)

    previous = signal.signal(signal.SIGTERM, forward)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_population(args: argparse.Namespace) -> int:
    """``train --population N``: N seeds in one process (see minisac.population_train)."""
    from minisac.population_train import CtrlC, member_configs, train_population

    configs = member_configs(config_from_args(args), args.population)
    command = ["python", "-m", "minisac", *sys.argv[1:]]
    with sigterm_as_ctrl_c(), CtrlC() as ctrl_c:
        result = train_population(configs, args.out, args.resume, command, ctrl_c.asked)
    print(json.dumps({k: result[k] for k in ("folder", "status", "step", "members")}))
    return 0 if result["status"] == "finished" else 130


def run_train(args: argparse.Namespace) -> int:
    from minisac.train import train

    if args.population is not None:
        return run_population(args)
    config = config_from_args(args)
    with sigterm_as_ctrl_c():
        result = train(
            config, resume=args.resume, command=["python", "-m", "minisac", *sys.argv[1:]]
        )
    print(
        json.dumps(
            {k: result[k] for k in ("run_dir", "status", "step")}
            | {
                "final_eval": {
                    k: v for k, v in (result["final_eval"] or {}).items() if k != "returns"
                }
            }
        )
    )
    return 0 if result["status"] == "finished" else 130


# ----------------------------------------------------------------------------------------------
# evaluate
# ----------------------------------------------------------------------------------------------
def add_evaluate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", help="a run folder written by `minisac train`")
    p.add_argument("--episodes", type=_positive_int, default=10)
    p.add_argument(
        "--seed",
        type=_non_negative_int,
        default=None,
        help="default: the seed the run's evaluations used",
    )
    p.add_argument("--video", default=None, help="FILE.mp4 or FILE.gif (offscreen render)")
    p.add_argument("--device", choices=["auto", "cpu", "cuda"], default="cpu")
    p.add_argument(
        "--env-kwargs",
        type=_env_kwargs,
        default=None,
        help="JSON passed to gym.make in place of the run's own (default: the run's)",
    )


def run_evaluate(args: argparse.Namespace) -> int:
    import torch

    from minisac.train import evaluate

    torch.set_num_threads(1)
    result = evaluate(
        args.run_dir,
        episodes=args.episodes,
        seed=args.seed,
        video=args.video,
        device=resolve_device(args.device),
        env_kwargs=args.env_kwargs,
    )
    keys = ("episodes", "mean_return", "std_return", "success_rate", "mean_length")
    print(json.dumps({k: result[k] for k in keys}))
    return 0


# ----------------------------------------------------------------------------------------------
# plot
# ----------------------------------------------------------------------------------------------
def add_plot_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", help="a run folder written by `minisac train`")
    p.add_argument(
        "--out",
        default=None,
        help="image file to write, e.g. run.png or run.pdf (default: RUN_DIR/plot.png)",
    )
    p.add_argument(
        "--smoothing", type=_positive_int, default=10, help="episodes per moving average"
    )


def run_plot(args: argparse.Namespace) -> int:
    """Draw a run with :func:`minisac.plots.plot_run` into an image file (no window)."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")  # a file, never a window: works over ssh and in containers
    from minisac.plots import plot_run

    run_dir = Path(args.run_dir)
    if not (run_dir / "progress.csv").exists():
        raise ValueError(f"{run_dir} is not a run folder (no progress.csv); train one first.")
    out = Path(args.out) if args.out is not None else run_dir / "plot.png"
    figure = plot_run(run_dir, smoothing=args.smoothing)
    figure.savefig(out, dpi=100, bbox_inches="tight")
    print(f"wrote {out}")
    return 0


register("train", add_train_arguments, run_train, "train SAC and write a run folder")
register("evaluate", add_evaluate_arguments, run_evaluate, "evaluate a run folder")
register("plot", add_plot_arguments, run_plot, "plot a run folder's curves into an image")


# ----------------------------------------------------------------------------------------------
# sweep
# ----------------------------------------------------------------------------------------------
def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", help="a sweep spec, SPEC.toml or SPEC.json (see minisac.sweep)")
    p.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        help="local worker processes, one run each (default: one per CPU)",
    )
    p.add_argument("--backend", choices=["local", "ray"], default="local")
    p.add_argument(
        "--address", default=None, help="Ray cluster address (default: start Ray locally)"
    )
    p.add_argument(
        "--storage",
        default=None,
        help="Ray: where the runs keep their folders, a path or fsspec URI such as "
        "s3://bucket/sweeps/x (default: out itself); out/ gets a copy",
    )
    p.add_argument(
        "--population",
        choices=["on", "off"],
        default="off",
        help="on: the runs that share a structure train together as one population in one "
        "worker (or one Ray task; see minisac.sweep); off (default): one process per run",
    )
    p.add_argument("--dry-run", action="store_true", help="print the runs and their state")
    p.add_argument(
        "--aggregate", action="store_true", help="only (re)write out/sweep.csv from the runs"
    )


def sweep_backend(args: argparse.Namespace) -> Backend:
    """The backend ``--backend`` names: the local one, or Ray's (a SweepError without Ray)."""
    from minisac.sweep import LocalBackend

    for option in ("address", "storage"):
        if getattr(args, option) is not None and args.backend != "ray":
            raise ValueError(f"--{option} is for --backend ray.")
    if args.backend == "ray":  # --workers is for the local backend: Ray has its own CPUs
        from minisac.sweep_ray import RayBackend

        return RayBackend(args.address, args.storage, population=args.population == "on")
    return LocalBackend(args.workers, population=args.population == "on")


def run_sweep_command(args: argparse.Namespace) -> int:
    """Exit status: 0 all runs finished, 1 some failed, 130 interrupted (Ctrl-C)."""
    from minisac.sweep import aggregate, describe_plan, load_spec, run_sweep

    sweep = load_spec(args.spec)
    if args.dry_run:
        print(describe_plan(sweep))
        return 0
    if args.aggregate:
        print(f"wrote {aggregate(sweep)}")
        return 0
    backend = sweep_backend(args)
    command = ["python", "-m", "minisac", *sys.argv[1:]]
    try:
        with sigterm_as_ctrl_c():  # else `kill` ends the sweep and leaves its workers running
            outcomes = run_sweep(sweep, command=command, backend=backend)
    except KeyboardInterrupt:
        print("interrupted; run the same command again to resume.", file=sys.stderr)
        return 130
    failed = [o for o in outcomes if o.status == "failed"]
    stopped = [o for o in outcomes if o.status in ("interrupted", "not started")]
    print(f"wrote {sweep.out / 'sweep.csv'}")
    for outcome in failed:
        print(f"failed: {outcome.name}: {outcome.error}", file=sys.stderr)
    if failed:
        print(f"{len(failed)} of {len(outcomes)} runs failed.", file=sys.stderr)
        return 1
    if stopped:
        print(
            f"interrupted: {len(stopped)} of {len(outcomes)} runs unfinished; run the same "
            f"command again to continue them.",
            file=sys.stderr,
        )
        return 130
    return 0


register("sweep", add_sweep_arguments, run_sweep_command, "run a grid of settings x seeds")


# ----------------------------------------------------------------------------------------------
# provenance: the line beside a file that a command wrote
# ----------------------------------------------------------------------------------------------
def _write_provenance(path, argv: list[str]) -> None:
    """One line, date, git commit and command line, for a file the command just wrote."""
    import datetime
    import shlex

    from minisac.runio import git_description

    date = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    command = shlex.join(["python", "-m", "minisac", *argv])
    path.write_text(f"{date}  git {git_description()}  {command}\n")


# ----------------------------------------------------------------------------------------------
# critic-bias
# ----------------------------------------------------------------------------------------------
def add_critic_bias_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("sweep_dir", help="a sweep folder written by `minisac sweep`")
    p.add_argument("--steps", type=_positive_int, nargs="+", required=True, help="snapshots")
    p.add_argument("--rollout-seeds", type=_non_negative_int, nargs="+", required=True)
    p.add_argument("--start-steps", type=_positive_int, required=True, help="test points/rollout")
    p.add_argument("--horizon", type=_positive_int, required=True, help="steps summed after each")


def run_critic_bias(args: argparse.Namespace) -> int:
    """Write ``critic_bias.csv`` (one row per snapshot step) into every finished run's folder,
    and the command line, commit and date into the sweep's ``critic_bias.COMMAND.txt``."""
    import csv
    from pathlib import Path

    import torch

    from minisac.analysis import BIAS_COLUMNS, critic_bias_table, finished_runs

    torch.set_num_threads(1)
    sweep_dir = Path(args.sweep_dir)
    names = finished_runs(sweep_dir)
    if not names:
        raise ValueError(f"{sweep_dir} has no finished runs; run `minisac sweep` first.")
    for name in names:
        rows = critic_bias_table(
            sweep_dir / name, args.steps, args.rollout_seeds, args.start_steps, args.horizon
        )
        with (sweep_dir / name / "critic_bias.csv").open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=BIAS_COLUMNS)
            writer.writeheader()
            writer.writerows(rows)
        print(f"{name}: bias_min at steps {args.steps}:", [round(r["bias_min"], 2) for r in rows])
    provenance = sweep_dir / "critic_bias.COMMAND.txt"
    _write_provenance(provenance, args.argv)
    print(f"wrote critic_bias.csv in {len(names)} runs of {sweep_dir}, and {provenance}")
    return 0


register(
    "critic-bias",
    add_critic_bias_arguments,
    run_critic_bias,
    "measure a sweep's critics against Monte-Carlo soft returns",
)


# ----------------------------------------------------------------------------------------------
# evaluate-sweep
# ----------------------------------------------------------------------------------------------
def add_evaluate_sweep_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("sweep_dir", help="a sweep folder written by `minisac sweep`")
    p.add_argument("--name", required=True, help="writes SWEEP_DIR/evaluate_NAME.csv")
    p.add_argument("--episodes", type=_positive_int, required=True)
    p.add_argument(
        "--env-kwargs", type=_env_kwargs, required=True, help="JSON in place of the runs' own"
    )
    p.add_argument(
        "--seed", type=_non_negative_int, default=None, help="default: each run's eval seed"
    )


def run_evaluate_sweep(args: argparse.Namespace) -> int:
    """Write ``evaluate_NAME.csv`` (one row per finished run) into the sweep folder, and the
    command line, commit and date into ``evaluate_NAME.COMMAND.txt`` beside it."""
    import csv
    import re
    from pathlib import Path

    import torch

    from minisac.analysis import EVALUATION_COLUMNS, evaluation_table, finished_runs

    if not re.fullmatch(r"[A-Za-z0-9_-]+", args.name):
        raise ValueError(f"--name {args.name!r}: use letters, digits, '_' and '-' only.")
    torch.set_num_threads(1)
    sweep_dir = Path(args.sweep_dir)
    if not finished_runs(sweep_dir):
        raise ValueError(f"{sweep_dir} has no finished runs; run `minisac sweep` first.")
    rows = evaluation_table(sweep_dir, args.episodes, args.env_kwargs, args.seed)
    table = sweep_dir / f"evaluate_{args.name}.csv"
    with table.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=EVALUATION_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    for row in rows:
        print(f"{row['run']}: return {row['mean_return']:.2f}, success {row['success_rate']:.2f}")
    _write_provenance(sweep_dir / f"evaluate_{args.name}.COMMAND.txt", args.argv)
    print(f"wrote {table} ({len(rows)} runs)")
    return 0


register(
    "evaluate-sweep",
    add_evaluate_sweep_arguments,
    run_evaluate_sweep,
    "evaluate a sweep's finished runs on a variant of their environment",
)


# ----------------------------------------------------------------------------------------------
# strip-snapshots
# ----------------------------------------------------------------------------------------------
def add_strip_snapshots_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("folders", nargs="+", help="run folders, or folders of runs (e.g. results)")


def run_strip_snapshots(args: argparse.Namespace) -> int:
    """Drop the optimiser states from every snapshot and checkpoint under the folders."""
    from minisac.runio import files_to_strip, strip_optimizer_states

    paths = [path for folder in args.folders for path in files_to_strip(folder)]
    stripped = 0
    for path in paths:
        before = path.stat().st_size
        if strip_optimizer_states(path):
            stripped += 1
            print(f"stripped {path}: {before / 1e6:.1f} -> {path.stat().st_size / 1e6:.1f} MB")
    print(f"{stripped} of {len(paths)} snapshots and checkpoints stripped (the others had none)")
    return 0


register(
    "strip-snapshots",
    add_strip_snapshots_arguments,
    run_strip_snapshots,
    "drop the optimiser states from a run's snapshots and checkpoint, before shipping it",
)


# ----------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="minisac", description="minisac: Soft Actor-Critic")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (add_arguments, _, help_text) in COMMANDS.items():
        add_arguments(sub.add_parser(name, help=help_text, description=help_text))
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # for provenance files
    _, run, _ = COMMANDS[args.command]
    try:
        return run(args)
    except ValueError as err:
        parser.exit(2, f"minisac {args.command}: error: {err}\n")


if __name__ == "__main__":
    sys.exit(main())
