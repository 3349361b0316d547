"""Every exercise of the course, declared once: the contract between a sheet, its check and the
grader.

One :class:`ExerciseSpec` per exercise says

* where it is: its sheet (the notebook's stem in ``solutions/`` and ``exercises/``) and its tag
  (the exercise id: the graded cell's tag is ``exercise:<tag>``);
* how it is graded: its check (the dotted name of a ``check_...`` function in
  ``minisac.check``), its points, and its time budget (seconds for one grading run, and how
  many seeds ``validate`` tries) where the grader's defaults are not enough;
* what the student must not call: its references (minisac functions and classes that solve it;
  besides these, any public function of a minisac core module with the exercise's or the
  student function's name is a reference too, see :mod:`minisac.grade.references`);
* what it may do to its inputs: ``in_place`` when its contract changes its arguments (the
  grader then copies the changes back into the check's objects; otherwise a change in place
  fails the exercise);
* what the grader's sandbox needs: ``sandbox_helpers``, the dotted names of the check's own
  functions and classes that the student's code calls there (they stay intact in the sandbox's
  copy of minisac.check, where everything else is a stub), and ``sandbox_preimports``,
  libraries those helpers import lazily, which the sandbox imports before any student code
  runs (the first import of MuJoCo uses ctypes, which the sandbox refuses to student code);
* its stub docstring: the contract the sheet states, word for word the docstring of the
  function or class the student writes (the sheet builder refuses a sheet that differs).

The grader (:mod:`minisac.grade.release`, ``references``, ``stubs``, ``runner``, ``validate``)
and the sheet builder (:mod:`minisac.exercises`) read this table and nothing else about an
exercise. Adding an exercise: its cell on the sheet, its check in the sheet's check module, one
entry here (CONTRIBUTING.md, "Adding an exercise").

This module is data only: nothing here runs at import but the table itself (the grader's
sandbox stubs every function of minisac.check).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "EXERCISES",
    "ExerciseSpec",
    "markdown_table",
    "on_sheet",
    "problems",
    "sandbox_helpers",
    "sheet_points",
    "sheets",
    "spec_for",
]


@dataclass(frozen=True)
class ExerciseSpec:
    """One exercise's contract. See the module's docstring for what each field means."""

    sheet: str
    tag: str
    check: str
    points: float
    stub_docstring: str
    references: tuple[str, ...] = ()
    in_place: bool = False
    sandbox_helpers: tuple[str, ...] = ()
    sandbox_preimports: tuple[str, ...] = ()
    timeout_s: float | None = None  # seconds for one grading run; None: the grader's --timeout
    seeds: int | None = None  # how many seeds `validate` tries; None: its --seeds

    @property
    def key(self) -> str:
        """``sheet/tag``, as the grader names the exercise."""
        return f"{self.sheet}/{self.tag}"


_CHECK = "minisac.check"
_SHEET00 = "00_soft_backups"
_SHEET01 = "01_gaussian_policies_exercises"
_SHEET03 = "03_soft_bellman_critics_exercises"
_SHEET04 = "04_sac_pieces_exercises"
_SHEET05 = "05_capstone"

# What an agent built from the student's own pieces must not use (the capstone's agents).
_AGENT_PIECES = (
    "minisac.nets.GaussianActor",
    "minisac.nets.TwinQ",
    "minisac.losses.soft_bellman_target",
    "minisac.losses.critic_loss",
    "minisac.losses.actor_loss",
    "minisac.losses.temperature_loss",
    "minisac.losses.polyak_update",
)

# The checks' own objects that the student's code calls in the sandbox.
_SAC_UPDATE_FAKES = (  # optimisers that log each step, with the gradients held then
    f"{_CHECK}.sheet04_sac_pieces._LoggingSGD",
    f"{_CHECK}.sheet04_sac_pieces._gradients",
)
_CAPSTONE = f"{_CHECK}.sheet05_capstone"
_NETWORKS = (f"{_CAPSTONE}._mlp", f"{_CAPSTONE}._Actor", f"{_CAPSTONE}._Critics")
_LOOP_FAKES = tuple(  # the scripted environment, agent and buffer of evaluate and train
    f"{_CAPSTONE}.{name}"
    for name in ("_Box", "_ScriptedEnv", "_ScriptedAgent", "_RecordingBuffer", "_Recorder")
)
_PIECE_FAKES = (*_NETWORKS, *_LOOP_FAKES)  # an agent's check re-checks every piece
_RUN_FAKES = (  # the environments of a learning run, which record what was played
    *_PIECE_FAKES,
    *(
        f"{_CHECK}.learning_runs.{name}"
        for name in (
            "ProbeSpace",
            "ProbeEnv",
            "ProbeFactory",
            "Pendulum",
            "Maze",
            "RecordedEnv",
            "flat_observation",
        )
    ),
)
_GOAL_FAKES = (f"{_CHECK}.sheet05_maze._negative_distance",)  # the goal buffer's reward

# In place by contract (``in_place=True``): polyak_update moves its target; sac_update steps
# its networks and optimisers; a (goal) replay buffer's sample advances its rng; evaluate,
# train and the learning runs (run_capstone, run_ablation, run_maze) step the check's recording
# environments, agents and buffers, whose records the check reads afterwards.
EXERCISES: tuple[ExerciseSpec, ...] = (
    ExerciseSpec(
        sheet=_SHEET00,
        tag="soft_policy_improvement",
        check=f"{_CHECK}.sheet00_soft_backups.check_soft_policy_improvement",
        points=2,
        references=("minisac.tabular.soft_policy_improvement", "scipy.special.softmax"),
        stub_docstring=(
            "The Boltzmann policy softmax(Q / alpha) over actions, shape (S, A), float64.\n"
            "\n"
            "Q: float64 array (S, A); alpha > 0. Within 1e-6 of the exact policy, and finite for\n"
            "every |Q / alpha| up to 1e6 (no overflow, no 0/0). Q is not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET00,
        tag="soft_bellman_backup",
        check=f"{_CHECK}.sheet00_soft_backups.check_soft_bellman_backup",
        points=3,
        references=(
            "minisac.tabular.soft_bellman_operator",
            "minisac.tabular.soft_value",
            "minisac.tabular.soft_policy_evaluation",
        ),
        stub_docstring=(
            "One soft Bellman backup of Q for the policy pi, shape (S, A), float64.\n"
            "\n"
            "P (S, A, S), R (S, A), Q (S, A), pi (S, A) with every pi > 0: float64 arrays, within\n"
            "1e-6 of the exact backup. The inputs are not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET01,
        tag="gaussian_log_prob",
        check=f"{_CHECK}.sheet01_gaussian.check_gaussian_log_prob",
        points=2,
        stub_docstring=(
            "log N(x; mean, exp(log_std)²), summed over the last (action) dimension.\n"
            "\n"
            "x, mean, log_std: float64 tensors that broadcast to (*batch, d). Returns shape (*batch,),\n"
            "float64, within 1e-6 of the exact value (a float32 constant for log 2π is accurate\n"
            "enough). Gradients flow to x, mean and log_std. The inputs are not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET01,
        tag="reparameterised_sample",
        check=f"{_CHECK}.sheet01_gaussian.check_reparameterised_sample",
        points=2,
        references=(
            "minisac.distributions.TanhNormal",
            "minisac.distributions.TanhNormal.rsample_with_pre_tanh",
            "minisac.distributions.TanhNormal.rsample_with_log_prob",
        ),
        stub_docstring=(
            "u = loc + exp(log_std) · ε with ε ~ N(0, I), shape (*sample_shape, *loc.shape).\n"
            "\n"
            "ε is drawn fresh from torch's global generator (torch.randn or .rsample()). Gradients\n"
            "flow from u to loc and log_std. The inputs are not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET01,
        tag="tanh_log_jacobian",
        check=f"{_CHECK}.sheet01_gaussian.check_tanh_log_jacobian",
        points=2,
        references=("minisac.distributions.log1m_tanh_sq",),
        stub_docstring=(
            "log(1 − tanh(u)²) elementwise, same shape as u.\n"
            "\n"
            "Finite, value and gradient, for every float32 u with |u| ≤ 1e30 (tanh(u) rounds to\n"
            "±1 from |u| ≈ 9 on); within 1e-6 of the exact value in float64. u is not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET01,
        tag="squashed_log_prob",
        check=f"{_CHECK}.sheet01_gaussian.check_squashed_log_prob",
        points=2,
        references=(
            "minisac.distributions.TanhNormal",
            "minisac.distributions.TanhNormal.log_prob",
        ),
        stub_docstring=(
            "log π(a) for the action a = tanh(u), with u ~ N(loc, exp(log_std)²).\n"
            "\n"
            "u, loc, log_std broadcast to (*batch, d). Returns shape (*batch,), within 1e-6 in\n"
            "float64; finite, with finite gradients, in float32 for |u| ≤ 100 (where tanh(u) rounds\n"
            "to ±1). Gradients flow to u, loc and log_std. The inputs are not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET01,
        tag="entropy_estimate",
        check=f"{_CHECK}.sheet01_gaussian.check_entropy_estimate",
        points=2,
        references=(
            "minisac.distributions.TanhNormal",
            "minisac.distributions.TanhNormal.entropy_estimate",
        ),
        stub_docstring=(
            "−E[log π(a)] estimated from exactly n_samples reparameterised samples, shape\n"
            "loc.shape[:-1].\n"
            "\n"
            "Unbiased, with the spread of an n_samples average; its gradient with respect to loc and\n"
            "log_std is an unbiased estimate of the entropy's gradient. The inputs are not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET03,
        tag="soft_bellman_target",
        check=f"{_CHECK}.sheet03_soft_bellman.check_soft_bellman_target",
        points=3,
        stub_docstring=(
            "y = r + γ (1 − terminated) Σ_a' π(a'|s') [min_i Q̄_i(s', a') − α log π(a'|s')], shape (B,).\n"
            "\n"
            "float64 throughout, compared at 1e-8 (absolute and relative). A truncated\n"
            "transition still bootstraps. No gradient flows from y into next_q, the policy or α.\n"
            "The inputs are not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET03,
        tag="critic_loss",
        check=f"{_CHECK}.sheet03_soft_bellman.check_critic_loss",
        points=2,
        stub_docstring=(
            "½ Σ_i mean_B (Q_i(s, a) − y)², a scalar; the gradient flows only into q_all.\n"
            "\n"
            "float64 throughout, value and gradient compared at 1e-8 (absolute and relative).\n"
            "The inputs are not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET03,
        tag="polyak_update",
        check=f"{_CHECK}.sheet03_soft_bellman.check_polyak_update",
        points=2,
        in_place=True,
        stub_docstring=(
            "θ̄ ← (1 − τ) θ̄ + τ θ for every parameter, in place, without autograd.\n"
            "\n"
            "Every parameter, biases included; the target's parameters stay the same tensor\n"
            "objects; the source is not modified. Returns None."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET03,
        tag="actor_loss",
        check=f"{_CHECK}.sheet03_soft_bellman.check_actor_loss",
        points=2,
        stub_docstring=(
            "mean_B Σ_a π(a|s) [α log π(a|s) − min_i Q_i(s, a)], a scalar; α is detached.\n"
            "\n"
            "float64, value and gradient (through both probs and log_probs) compared at 1e-8\n"
            "(absolute and relative). The inputs are not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET03,
        tag="temperature_loss",
        check=f"{_CHECK}.sheet03_soft_bellman.check_temperature_loss",
        points=2,
        stub_docstring=(
            "−log α · mean_B[Σ_a π log π + H̄], a scalar; the gradient flows only into log_alpha.\n"
            "\n"
            "The α-form −α · mean_B[Σ_a π log π + H̄] is accepted too (CleanRL's continuous SAC\n"
            "uses it; its sac_atari.py also averages over the actions, which divides it by their\n"
            "number): the same zero of the gradient, where the mean entropy equals H̄, and a\n"
            "gradient α times the log-α form's. float64, compared at 1e-8 (absolute and\n"
            "relative). The inputs are not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET04,
        tag="sac_update",
        check=f"{_CHECK}.sheet04_sac_pieces.check_sac_update",
        points=4,
        references=("minisac.sac.SAC", "minisac.sac.SAC.update"),
        in_place=True,
        sandbox_helpers=_SAC_UPDATE_FAKES,
        stub_docstring=(
            "One SAC update: critic -> actor -> temperature -> Polyak. Returns the three losses.\n"
            "\n"
            "Each step is optimizer.zero_grad(), loss.backward(), optimizer.step(); the parameters\n"
            "may hold a previous update's gradients. Draw a' ~ π(·|s') first, then ã ~ π(·|s). In\n"
            "the actor step the critic must not move; any of these keeps it still: Q(s, ã) inside\n"
            "frozen(critic), or between critic.requires_grad_(False) and (True), or letting the\n"
            "gradient reach the critic's .grad, which the critic optimizer's zero_grad() clears before the\n"
            "critic's next backward(). Losses and every parameter compared in float64."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET04,
        tag="relabel_future",
        check=f"{_CHECK}.sheet04_sac_pieces.check_relabel_future",
        points=3,
        references=("minisac.her.relabel_future", "minisac.buffer.ReplayBuffer._relabel"),
        stub_docstring=(
            "HER 'future': new goal ag[e, t'+1] with t' in t … L_e − 1, w.p. k/(k+1); new reward.\n"
            "\n"
            "Returns new arrays (desired_goal (B, g), reward (B,)), compared at 1e-10; batch and\n"
            "the other inputs are not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET04,
        tag="soft_returns",
        check=f"{_CHECK}.sheet04_sac_pieces.check_soft_returns",
        points=2,
        references=("minisac.returns.soft_returns", "minisac.analysis.soft_returns"),
        stub_docstring=(
            "G_t = r_t + γ [G_{t+1} − α log π(a_{t+1}|s_{t+1})], shape (T,); bootstrap = V̂(s_T).\n"
            "\n"
            "float64, compared at 1e-9; rewards and log_probs are not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="to_env_bounds",
        check=f"{_CHECK}.sheet05_capstone.check_to_env_bounds",
        points=1,
        references=("minisac.distributions.ActionBounds",),
        stub_docstring=(
            "Affine map of ``action`` in [−1, 1]^d onto [low, high] (−1 → low, 1 → high)."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="gaussian_actor",
        check=f"{_CHECK}.sheet05_capstone.check_gaussian_actor",
        points=3,
        references=("minisac.nets.GaussianActor",),
        stub_docstring=(
            "π(·|s) = tanh(N(μ(s), σ(s)²)) with μ and log σ from one MLP trunk, log σ clamped."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="twin_q",
        check=f"{_CHECK}.sheet05_capstone.check_twin_q",
        points=2,
        references=("minisac.nets.TwinQ",),
        stub_docstring=(
            "Two independent critics Q_1, Q_2 on concat(obs, act); forward returns (2, B)."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="critic_loss",
        check=f"{_CHECK}.sheet05_capstone.check_critic_loss",
        points=3,
        references=("minisac.losses.critic_loss", "minisac.losses.soft_bellman_target"),
        sandbox_helpers=_NETWORKS,
        stub_docstring=(
            "½ Σ_i mean_B (Q_i(s, a) − y)², y = r + γ(1 − terminated)[min_i Q̄_i(s', a') − α log π]."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="actor_loss",
        check=f"{_CHECK}.sheet05_capstone.check_actor_loss",
        points=2,
        references=("minisac.losses.actor_loss",),
        sandbox_helpers=_NETWORKS,
        stub_docstring=(
            "(mean_B[α log π(ã|s) − min_i Q_i(s, ã)], log π(ã|s) of shape (B,)), ã reparameterised."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="temperature_loss",
        check=f"{_CHECK}.sheet05_capstone.check_temperature_loss",
        points=1,
        references=("minisac.losses.temperature_loss",),
        stub_docstring=("−log α · mean_B[log π + H̄], the bracket detached (a scalar)."),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="polyak_update",
        check=f"{_CHECK}.sheet05_capstone.check_polyak_update",
        points=1,
        references=("minisac.losses.polyak_update",),
        in_place=True,
        sandbox_helpers=_NETWORKS,
        stub_docstring=("θ̄ ← (1 − τ) θ̄ + τ θ, in place, parameter by parameter."),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="replay_buffer",
        check=f"{_CHECK}.sheet05_capstone.check_replay_buffer",
        points=3,
        references=("minisac.buffer.ReplayBuffer",),
        in_place=True,
        stub_docstring=(
            "A ring of ``capacity`` transitions; terminated and truncated apart; own next_obs."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="evaluate",
        check=f"{_CHECK}.sheet05_capstone.check_evaluate",
        points=1,
        references=("minisac.train.evaluate",),
        in_place=True,
        sandbox_helpers=_LOOP_FAKES,
        stub_docstring=(
            "Mean summed reward of ``episodes`` deterministic episodes (action tanh(μ(s)))."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="train",
        check=f"{_CHECK}.sheet05_capstone.check_train",
        points=3,
        references=("minisac.train.train",),
        in_place=True,
        sandbox_helpers=_LOOP_FAKES,
        stub_docstring=(
            "Warm-up, then act → store → one update per step; deterministic evaluation every so often."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="agent",
        check=f"{_CHECK}.sheet05_capstone.check_agent",
        points=3,
        references=("minisac.sac.SAC", *_AGENT_PIECES),
        sandbox_helpers=_PIECE_FAKES,
        stub_docstring=(
            "Your SAC agent: networks, temperature and optimisers, ``act`` and one ``update``."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="run_capstone",
        check=f"{_CHECK}.sheet05_capstone.check_run_capstone",
        points=5,
        references=(
            "minisac.sac.SAC",
            "minisac.train.train",
            "minisac.train.evaluate",
            "minisac.buffer.ReplayBuffer",
            *_AGENT_PIECES,
        ),
        in_place=True,
        sandbox_helpers=_RUN_FAKES,
        timeout_s=600,
        seeds=1,
        stub_docstring=(
            "Your agent, trained ``steps`` steps on ``make_env()``; returns (agent, evaluations)."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="ablated_agent",
        check=f"{_CHECK}.sheet05_ablation.check_ablated_agent",
        points=3,
        references=("minisac.sac.SAC", *_AGENT_PIECES),
        sandbox_helpers=_PIECE_FAKES,
        stub_docstring=(
            'Your Agent with one ingredient switched off: "alpha_0", "tau_1" or "one_critic".'
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="run_ablation",
        check=f"{_CHECK}.sheet05_ablation.check_run_ablation",
        points=2,
        references=(
            "minisac.sac.SAC",
            "minisac.train.train",
            "minisac.train.evaluate",
            "minisac.buffer.ReplayBuffer",
            *_AGENT_PIECES,
        ),
        in_place=True,
        sandbox_helpers=_RUN_FAKES,
        stub_docstring=(
            "Your Agent (``ablation`` None) or AblatedAgent, trained; returns (agent, evaluations)."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="relabel_future",
        check=f"{_CHECK}.sheet04_sac_pieces.check_relabel_future",
        points=1,
        references=("minisac.her.relabel_future", "minisac.buffer.ReplayBuffer._relabel"),
        stub_docstring=(
            "HER 'future': new goal ag[e, t'+1] with t' in t … L_e − 1, w.p. k/(k+1); new reward.\n"
            "\n"
            "Your function from exercise sheet 04, section 2: returns new arrays (desired_goal (B, g),\n"
            "reward (B,)); batch and the other inputs are not modified."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="goal_replay_buffer",
        check=f"{_CHECK}.sheet05_maze.check_goal_replay_buffer",
        points=3,
        references=("minisac.buffer.ReplayBuffer", "minisac.her.relabel_future"),
        in_place=True,
        sandbox_helpers=_GOAL_FAKES,
        stub_docstring=(
            "Whole episodes of dict observations; samples relabelled by your relabel_future."
        ),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="goal_agent",
        check=f"{_CHECK}.sheet05_maze.check_goal_agent",
        points=1,
        references=("minisac.sac.SAC", *_AGENT_PIECES),
        sandbox_helpers=(*_PIECE_FAKES, *_GOAL_FAKES),
        stub_docstring=("Your Agent, acting on a goal environment's dict observation."),
    ),
    ExerciseSpec(
        sheet=_SHEET05,
        tag="run_maze",
        check=f"{_CHECK}.sheet05_maze.check_run_maze",
        points=3,
        references=(
            "minisac.train.train",
            "minisac.train.evaluate",
            "minisac.buffer.ReplayBuffer",
            "minisac.her.relabel_future",
            "minisac.sac.SAC",
            *_AGENT_PIECES,
        ),
        in_place=True,
        sandbox_helpers=(*_RUN_FAKES, *_GOAL_FAKES),
        sandbox_preimports=("gymnasium_robotics",),
        timeout_s=900,
        seeds=1,
        stub_docstring=(
            "Your GoalAgent with your HER, trained ``steps`` steps; returns (agent, evaluations)."
        ),
    ),
)


def spec_for(sheet: str, tag: str) -> ExerciseSpec | None:
    """The entry of exercise ``tag`` on ``sheet`` (a notebook stem), or None."""
    for spec in EXERCISES:
        if spec.sheet == sheet and spec.tag == tag:
            return spec
    return None


def sheets() -> tuple[str, ...]:
    """The sheets (notebook stems) that have exercises, in the table's order."""
    return tuple(dict.fromkeys(spec.sheet for spec in EXERCISES))


def on_sheet(sheet: str) -> tuple[ExerciseSpec, ...]:
    """The entries of ``sheet`` (a notebook stem), in the table's order; empty if none."""
    return tuple(spec for spec in EXERCISES if spec.sheet == sheet)


def sheet_points(sheet: str) -> float:
    """The most points ``sheet`` gives: the sum of its exercises' points."""
    return sum(spec.points for spec in on_sheet(sheet))


def markdown_table() -> str:
    """Each sheet's exercises and points, as a Markdown table (docs/course.md shows it)."""
    rows = ["| exercise sheet | exercises (points) | points |", "|---|---|---|"]
    for sheet in sheets():
        specs = on_sheet(sheet)
        listed = ", ".join(f"`{spec.tag}` ({spec.points:g})" for spec in specs)
        rows.append(f"| `{sheet}` | {len(specs)}: {listed} | {sheet_points(sheet):g} |")
    return "\n".join(rows) + "\n"


def sandbox_helpers() -> set[str]:
    """Every exercise's sandbox helpers: what the sandbox's copy of minisac.check keeps."""
    return {name for spec in EXERCISES for name in spec.sandbox_helpers}


def _positive(value: float | None, kind: type) -> bool:
    return value is None or (isinstance(value, kind) and not isinstance(value, bool) and value > 0)


def problems(specs: tuple[ExerciseSpec, ...] | None = None) -> list[str]:
    """What is wrong with the table (empty: nothing): each line names the entry and the fix."""
    found = []
    seen: set[str] = set()
    for spec in EXERCISES if specs is None else specs:
        if spec.key in seen:
            found.append(f"{spec.key}: declared twice; keep one entry")
        seen.add(spec.key)
        for name in (spec.check, *spec.sandbox_helpers):
            if not name.startswith(f"{_CHECK}."):
                found.append(f"{spec.key}: {name!r} is not a name in minisac.check")
        if not spec.check.rsplit(".", 1)[-1].startswith("check_"):
            found.append(f"{spec.key}: its check {spec.check!r} must be a check_... function")
        if not _positive(spec.points, (int, float)) or spec.points is None:
            found.append(f"{spec.key}: points must be a positive number, got {spec.points!r}")
        if not _positive(spec.timeout_s, (int, float)):
            found.append(f"{spec.key}: timeout_s must be a positive number, got {spec.timeout_s!r}")
        if not _positive(spec.seeds, int):
            found.append(f"{spec.key}: seeds must be a positive integer, got {spec.seeds!r}")
        if not spec.stub_docstring.strip():
            found.append(f"{spec.key}: its stub docstring is empty; state the contract")
    return found


if __name__ == "__main__":  # python -m minisac.check.registry: the table docs/course.md shows
    print(markdown_table(), end="")
