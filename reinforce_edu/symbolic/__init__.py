r"""Verified derivations: the book's identities checked by SymPy on tiny worlds.

Every identity the book leans on is checked here by a computer algebra system,
on worlds small enough to write every trajectory down.  Each check returns a
:class:`Derivation`: the two sides as SymPy expressions, a boolean ``holds``
that SymPy proved (the difference simplifies to exactly zero, or, for a claim
that two things *differ*, an exact point where they differ), and a few lines
of LaTeX (``.latex()``) or plain text (``str()``) that the book prints.

The package has seven modules, each standing on the ones before it:

=====================  =====================================================================================
module                 what it holds
=====================  =====================================================================================
:mod:`.identities`     the symbols, :func:`is_zero`, :class:`Derivation`, :func:`verify_identity`, :func:`to_latex`
:mod:`.worlds`         :class:`SymbolicMDP` and :func:`tiny_world`
:mod:`.policies`       :class:`SymbolicPolicy`: softmax, probability and constant policies
:mod:`.trajectories`   :class:`SymbolicTrajectory`, every trajectory of a tiny world with its exact probability
:mod:`.exact`          exact rational Bellman values, value iteration and expected return
:mod:`.derivations`    the checks of chapters 10, 12 and 14 (the table below)
:mod:`.causality`      the checks of chapter 13: reward-to-go, baselines, the discount weight
=====================  =====================================================================================

Symbols
-------
``theta_{s,a}``
    The logit :math:`\theta_{s,a}` of a softmax policy,
    :math:`\pi_\theta(a \mid s) = e^{\theta_{s,a}} / \sum_b e^{\theta_{s,b}}`
    (:func:`symbolic_softmax_policy`).  Internally the positive symbol
    :math:`e^{\theta_{s,a}}` is used, so that every probability is a rational
    function and "simplifies to zero" is decided by polynomial arithmetic; a
    derivative with respect to :math:`\theta_{s,a}` is
    :math:`e^{\theta_{s,a}}\,\partial / \partial e^{\theta_{s,a}}` (the chain
    rule, exact).
``pi(a|s)``
    One probability symbol per state and action (:func:`probability_policy`);
    the last action of each state takes what is left,
    :math:`1 - \sum_{b < A-1} \pi(b \mid s)`.
:data:`EPSILON`
    A symbolic slip probability :math:`\epsilon` of a grid world
    (:meth:`SymbolicMDP.from_grid`).
:data:`GAMMA`
    A symbolic discount factor :math:`\gamma`.

The worlds
----------
:class:`SymbolicMDP` is the symbolic twin of
:class:`~reinforce_edu.mdp.TabularMDP`: ``transitions[s][a][s_next]`` is
:math:`P(s' \mid s, a)` as a SymPy expression, ``rewards[s][a][s_next]`` is
:math:`R(s, a, s')`.  :func:`tiny_world` is the default of every derivation: a
1 x 3 corridor ``S . G`` (start left, +5 on entering the right cell, step cost
-1) with the two actions right and left and a symbolic perpendicular slip: a
slipped move tries up or down and bumps, so the agent stays where it is.

The derivations (chapters 10, 12, 13, 14)
-----------------------------------------
============================================  ======================================================================
function                                      identity
============================================  ======================================================================
:func:`sum_of_trajectory_probabilities`       :math:`\sum_\tau P(\tau \mid \theta) = 1` (truncated at a horizon)
:func:`deterministic_trajectory_probability`  :math:`P(\tau \mid \theta) = \prod_t \pi_\theta(a_t \mid s_t)` without
                                              slip
:func:`log_derivative_trick`                  :math:`\nabla \sum_\tau P R = \sum_\tau P R \nabla \log P`, no dynamics
                                              in :math:`\nabla \log P`
:func:`softmax_log_derivative`                :math:`\partial \log \mathrm{softmax}(z)_a / \partial z_b
                                              = [a = b] - \mathrm{softmax}(z)_b`
:func:`softmax_loss_gradient`                 :math:`\nabla_z (-G \log \pi(a \mid s)) = G(\pi - \mathrm{onehot}(a))`
:func:`reward_to_go`                          :math:`\mathbb{E}[\sum_t G_0 \nabla \log \pi_t]
                                              = \mathbb{E}[\sum_t \gamma^t G_t \nabla \log \pi_t]
                                              = \nabla \mathbb{E}[G_0]`
:func:`baseline_has_zero_mean`                :math:`\mathbb{E}[\sum_t b(s_t) \nabla \log \pi(a_t \mid s_t)] = 0`
:func:`missing_discount_weight`               the notes' loop (no :math:`\gamma^t`) is exact at :math:`\gamma = 1`
                                              only
:func:`figure1_discount_gap`                  the size of that gap on the Figure 1 world (numbers)
:func:`surrogate_gradient`                    fixed-sample gradient of the notes' :math:`J` is
                                              :math:`\nabla \mathbb{E}[G_0]`, its total gradient is not
:func:`bellman_check`                         exact rational Bellman values equal the floating-point solvers
============================================  ======================================================================

Everything is kept small (horizons 2-3, two actions) so that each check runs
in well under a second; the Figure 1 world is handled by exact linear algebra,
never by enumeration.

In the book::

    from IPython.display import Math
    from reinforce_edu import symbolic

    derivation = symbolic.log_derivative_trick()   # tiny world, symbolic slip, softmax policy
    print(derivation)                              # title, claim, what was checked
    Math(derivation.latex())                       # the derivation, ending in a check mark
    derivation.holds                               # True: SymPy proved the identity
"""

from ..extras import require

try:
    import sympy  # noqa: F401 (only its presence is checked here)
except ModuleNotFoundError:  # the symbolic extra
    require("sympy", "symbolic")

from .causality import (
    DiscountGap,
    DiscountGapReport,
    baseline_has_zero_mean,
    figure1_discount_gap,
    missing_discount_weight,
    reward_to_go,
)
from .derivations import (
    bellman_check,
    deterministic_trajectory_probability,
    log_derivative_trick,
    softmax_log_derivative,
    softmax_loss_gradient,
    sum_of_trajectory_probabilities,
    surrogate_gradient,
)
from .exact import (
    ExactOptimum,
    exact_action_values,
    exact_expected_return,
    exact_optimal_values,
    exact_policy_values,
    exact_value_iteration,
    expected_return_expr,
)
from .identities import EPSILON, GAMMA, Derivation, is_zero, to_latex, verify_identity
from .policies import SymbolicPolicy, constant_policy, probability_policy, symbolic_softmax_policy
from .trajectories import (
    SYMBOLIC_ENUMERATION_LIMIT,
    SymbolicTrajectory,
    count_symbolic_trajectories,
    enumerate_symbolic_trajectories,
    trajectory_probability_expr,
)
from .worlds import SymbolicMDP, tiny_world

__all__ = [
    # identities
    "EPSILON", "GAMMA", "Derivation", "is_zero", "to_latex", "verify_identity",
    # worlds
    "SYMBOLIC_ENUMERATION_LIMIT", "SymbolicMDP", "SymbolicPolicy", "SymbolicTrajectory", "constant_policy",
    "count_symbolic_trajectories", "enumerate_symbolic_trajectories", "probability_policy", "symbolic_softmax_policy",
    "tiny_world", "trajectory_probability_expr",
    # exact
    "ExactOptimum", "exact_action_values", "exact_expected_return", "exact_optimal_values", "exact_policy_values",
    "exact_value_iteration", "expected_return_expr",
    # derivations
    "DiscountGap", "DiscountGapReport", "baseline_has_zero_mean", "bellman_check",
    "deterministic_trajectory_probability", "figure1_discount_gap", "log_derivative_trick", "missing_discount_weight",
    "reward_to_go", "softmax_log_derivative", "softmax_loss_gradient", "sum_of_trajectory_probabilities",
    "surrogate_gradient",
]
