"""Writes solutions/00_soft_backups.ipynb (the foundation exercise notebook)."""

from pathlib import Path

from nbformat.v4 import new_code_cell, new_markdown_cell
from nbgen import write_notebook

cells = [
    new_markdown_cell(
        "# Exercise 00: two soft backups\n\n"
        "This first exercise sheet has two small functions, so that the write-then-check loop is "
        "familiar before the real stages start. Fill in each cell marked `# YOUR CODE HERE`, run "
        "it, then run the check cell below it. A check prints ✅ when your function agrees with "
        "minisac's exact reference, and otherwise tells you which input it used, what it expected, "
        "what it got, and the mistake that most likely explains the difference.\n\n"
        "Conventions (the SAC paper's): the soft Q-value leaves out the current step's entropy,\n\n"
        "$$Q(s,a) = R(s,a) + \\gamma \\sum_{s'} P(s'\\mid s,a)\\, V(s'), \\qquad "
        "V(s) = \\sum_a \\pi(a\\mid s)\\,[Q(s,a) - \\alpha \\log \\pi(a\\mid s)].$$"
    ),
    new_code_cell("import numpy as np\n\nimport minisac.check.tabular as check"),
    new_markdown_cell(
        "## 1. Soft policy improvement\n\n"
        "Given a table `Q` of shape `(S, A)` and a temperature `alpha > 0`, return the Boltzmann "
        "policy $\\pi(a\\mid s) = \\exp(Q(s,a)/\\alpha) / \\sum_b \\exp(Q(s,b)/\\alpha)$, shape `(S, A)`. "
        "It must not overflow for tiny `alpha` and huge `Q`."
    ),
    new_code_cell(
        "def soft_policy_improvement(Q, alpha):\n"
        "    ### BEGIN SOLUTION\n"
        "    logits = Q / alpha\n"
        "    logits = logits - logits.max(axis=1, keepdims=True)  # same softmax, no overflow\n"
        "    weights = np.exp(logits)\n"
        "    return weights / weights.sum(axis=1, keepdims=True)\n"
        "    ### END SOLUTION",
        metadata={"minisac": {"exercise": "soft_policy_improvement", "points": 2}},
    ),
    new_code_cell(
        "check.check_soft_policy_improvement(soft_policy_improvement)",
        metadata={"minisac": {"check": "soft_policy_improvement"}},
    ),
    new_markdown_cell(
        "## 2. One soft Bellman backup\n\n"
        "Given the dynamics `P` `(S, A, S)`, rewards `R` `(S, A)`, discount `gamma`, a current "
        "estimate `Q` `(S, A)` and a policy `pi` `(S, A)`, return the backed-up table\n\n"
        "$$(\\mathcal{T}^\\pi Q)(s,a) = R(s,a) + \\gamma \\sum_{s'} P(s'\\mid s,a) "
        "\\sum_{a'} \\pi(a'\\mid s')\\,[Q(s',a') - \\alpha\\log\\pi(a'\\mid s')].$$"
    ),
    new_code_cell(
        "def soft_bellman_backup(P, R, gamma, Q, pi, alpha):\n"
        "    ### BEGIN SOLUTION\n"
        "    V_next = (pi * (Q - alpha * np.log(pi))).sum(axis=1)  # (S,)\n"
        "    return R + gamma * P @ V_next  # (S, A, S) @ (S,) -> (S, A)\n"
        "    ### END SOLUTION",
        metadata={"minisac": {"exercise": "soft_bellman_backup", "points": 3}},
    ),
    new_code_cell(
        "check.check_soft_bellman_backup(soft_bellman_backup)",
        metadata={"minisac": {"check": "soft_bellman_backup"}},
    ),
]
out = Path(__file__).resolve().parent.parent / "solutions" / "00_soft_backups.ipynb"
write_notebook(cells, out)
print("wrote", out)
