r"""The twenty graded exercises, one module per exercise.

``exNN_<slug>.py`` holds everything the grader knows about the starter file
``exercises/exNN_<slug>.py``: its :class:`~reinforce_edu.grading.spec.FunctionSpec`\ s,
the reference answer (the library's own function where it has the same
signature, a plain loop otherwise; the tests check each against the library or
torch autograd), the catalogue of *mistakes* (each wrong variant computes what a
submission with that one mistake returns, so the grader can say "your numbers
are exactly what you get when you use :math:`r_t` instead of :math:`G_t`") and
the checks.  What two or more exercises share is in ``_common``.

Each check tests one rule, so that a failed check points at one mistake: the
"discounted" check of an exercise is the only one (besides hidden ones) whose
inputs have :math:`\gamma < 1`, the "slippery" check the only one with slip,
and so on.  Checks marked ``hidden=True`` are counted but their names, inputs
and hints are not shown to students.  All of this runs only in the grader's
own process.
"""

from __future__ import annotations

from ..spec import Exercise
from .ex01_grid_step import EX01
from .ex02_returns import EX02
from .ex03_trajectory_probability import EX03
from .ex04_bellman_backup import EX04
from .ex05_value_iteration import EX05
from .ex06_q_and_v import EX06
from .ex07_softmax_policy import EX07
from .ex08_single_trajectory_objective import EX08
from .ex09_exact_objective import EX09
from .ex10_monte_carlo import EX10
from .ex11_log_softmax_gradient import EX11
from .ex12_reinforce_loss import EX12
from .ex13_rloo_baseline import EX13
from .ex14_grpo_advantage import EX14
from .ex15_dr_grpo_loss import EX15
from .ex16_k3_kl import EX16
from .ex17_optimal_baseline import EX17
from .ex18_trl_token_loss import EX18
from .ex19_k3_with_ratio import EX19
from .ex20_clipped_group_update import EX20

#: Every exercise, in order.
EXERCISES: tuple[Exercise, ...] = (EX01, EX02, EX03, EX04, EX05, EX06, EX07, EX08, EX09, EX10, EX11, EX12, EX13, EX14,
                                   EX15, EX16, EX17, EX18, EX19, EX20)

__all__ = ["EXERCISES"]
