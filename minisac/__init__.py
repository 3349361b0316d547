"""minisac: Soft Actor-Critic built stage by stage, checked against exact tabular soft policy iteration.

Modules, lowest first (lower ones never import higher ones):
``tabular`` (the oracle), ``gridworlds``, ``distributions``, ``nets``, ``losses``, ``buffer``,
``envs``, ``sac``, ``train``, ``sweep``; notebook helpers ``plots``, ``widgets``, ``quiz``;
``check`` (exercise checks), ``exercises`` and ``grade`` (for instructors).
"""

__version__ = "0.1.0"
