r"""Gradient variance: exact statistics of the REINFORCE gradient estimator (chapters 12 to 14 of the book).

The object of study is the *per-trajectory estimator* of the policy gradient of
a tabular softmax policy :math:`\pi_\theta(a \mid s) = \mathrm{softmax}(\theta_s)_a`
(``logits`` of shape (S, A), one row per state):

.. math::

    \hat g(\tau) = \sum_{t=0}^{T-1} w_t\, \big(\Psi_t - b_t(s_t)\big)\, \nabla_\theta \log \pi_\theta(a_t \mid s_t),

with

* :math:`\Psi_t = G_t` (reward-to-go, equation ``eq-reward-to-go``) or
  :math:`\Psi_t = G_0` (the full return of the episode);
* :math:`w_t = \gamma^t` (the factor the policy gradient theorem has,
  ``eq-policy-gradient``) or :math:`w_t = 1` (what the notes' loop does);
* a baseline :math:`b_t(s)` (equation ``eq-baseline``): ``"none"``, ``"value"``
  (the state value of the current policy), or any array the caller gives; group
  estimators subtract ``"mean"`` or ``"rloo"`` (the names of :mod:`reinforce_edu.baselines`).

The score of a softmax row is (equation ``eq-softmax-gradient``)

.. math::

    \frac{\partial \log \pi_\theta(a \mid s)}{\partial \theta_{s', b}}
    = [s' = s]\,\big([a = b] - \pi_\theta(b \mid s)\big),

so :math:`\hat g` is a sum of rows ``onehot(a_t) - policy[s_t]`` placed in row
``s_t`` and weighted by :math:`w_t(\Psi_t - b_t(s_t))`.

On a world small enough to enumerate every trajectory (with its exact
probability, :func:`reinforce_edu.trajectories.enumerate_trajectories`) the
mean and the variance of :math:`\hat g` are exact numbers, not estimates:
:func:`gradient_moments`.  The *group* estimators used with batches (the batch
mean baseline and the leave-one-out baseline, RLOO) average ``K = group_size`` independent
trajectories; their exact moments follow from single-trajectory moments
(:func:`group_gradient_moments`, derivation in its docstring).

Everything here is measured against the exact gradients of
:mod:`reinforce_edu.objective` (autograd through the dynamic programme).  The
weights :math:`w_t(\Psi_t - b_t)` of a batch are those of the training loss,
:func:`reinforce_edu.loss.weights_from_returns`; :func:`estimator_weights` is the
plain per-trajectory loop, tested equal to it.

The package has four modules, each one idea, standing on the ones before it:

=======================  =============================================================================================
module                   what it holds
=======================  =============================================================================================
:mod:`.estimators`       :math:`\hat g` on one trajectory and on a padded batch, its weights, the baseline as a table,
                         every trajectory as one batch, and the Monte Carlo mean (:func:`estimate_gradient`)
:mod:`.moments`          exact mean and variance, single (:func:`gradient_moments`) and of a group
                         (:func:`group_gradient_moments`), and the variance-optimal baseline
:mod:`.exact`            the exact policy gradient, by autograd (:func:`exact_gradient`) and in closed form
                         (:func:`tabular_softmax_gradient`), and how far another direction is from it
:mod:`.surrogate`        chapter 14: the notes' expected update as a vector field, its Jacobian and asymmetry, the
                         surrogate with the sampling frozen, and the total gradient of the surrogate
=======================  =============================================================================================

Every name is also importable from the package itself (``gradient_variance.gradient_moments``), as the book does.
"""

from ..baselines import GROUP_BASELINES
from .estimators import (
    GradientEstimate,
    baseline_table,
    batch_gradients,
    batch_of,
    enumerated_batch,
    estimate_gradient,
    estimator_weights,
    log_softmax_gradients,
    trajectory_gradient,
)
from .exact import DirectionComparison, compare_directions, discounted_visits, exact_gradient, tabular_softmax_gradient
from .moments import GradientMoments, gradient_moments, group_gradient_moments, optimal_baseline
from .surrogate import (
    asymmetry,
    fixed_sample_surrogate_of_logits,
    total_surrogate_gradient,
    update_field,
    update_field_jacobian,
)

__all__ = [
    "GROUP_BASELINES", "DirectionComparison", "GradientEstimate", "GradientMoments", "asymmetry", "baseline_table",
    "batch_gradients", "batch_of", "compare_directions", "discounted_visits", "enumerated_batch", "estimate_gradient",
    "estimator_weights", "exact_gradient", "fixed_sample_surrogate_of_logits", "gradient_moments",
    "group_gradient_moments", "log_softmax_gradients", "optimal_baseline", "tabular_softmax_gradient",
    "total_surrogate_gradient", "trajectory_gradient", "update_field", "update_field_jacobian",
]
