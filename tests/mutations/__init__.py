"""The mutation suite: for every exercise, correct answers written in other styles than the
reference's, and plausible bugs, each with the words its check's message must contain.

``tests/test_mutations.py`` runs every correct variant on several seeds (0 included) and
asserts it passes, and every bug on the same seeds and asserts it fails with a message that
names its cause. A bug marked ``gradient_only`` returns the right values; only its gradient
(or where its gradient flows) is wrong.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Bug:
    """A plausible wrong answer and a regular expression its check's message must match."""

    fn: Callable
    cause: str
    gradient_only: bool = False


@dataclass(frozen=True)
class Suite:
    """One exercise: its check, correct variants and bugs, by name."""

    exercise: str
    check: Callable
    correct: dict[str, Callable]
    bugs: dict[str, Bug]
    differentiable: bool = True
    seeds: tuple[int, ...] = field(default=(0, 1, 2))
