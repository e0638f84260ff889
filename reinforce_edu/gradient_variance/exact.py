"""The exact policy gradient :math:`\nabla_\theta J` of a tabular softmax policy: by autograd through the
dynamic programme and in closed form (the policy gradient theorem), and how far another direction is from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..mdp import as_mdp
from ..objective import expected_return_gradient
from ..occupancy import expected_visits
from ..policies import softmax_policy
from ..values import action_values, policy_evaluation
from .estimators import check_logits


def exact_gradient(world, logits, horizon: int | None = None) -> np.ndarray:
    r""":math:`\nabla_\theta J` as a numpy array (S, A): autograd through the exact expected return.

    Equation ``eq-expected-return``.
    """
    return expected_return_gradient(world, logits, horizon).numpy()


def discounted_visits(world, logits) -> np.ndarray:
    r"""Discounted expected visits :math:`\eta_\gamma(s) = \sum_{t \ge 0} \gamma^t d_t(s)`, shape (S,).

    Equation ``eq-tabular-softmax-gradient``.

    :math:`d_t(s) = P(s_t = s,\ t < T)` is the probability that the episode is
    at the live state ``s`` at time ``t`` and acts there (terminal states get 0).
    With the world's :math:`\gamma = 1` this is
    :func:`~reinforce_edu.occupancy.expected_visits`; with :math:`\gamma < 1` it
    solves :math:`\eta_\gamma^\top (I - \gamma P_\pi) = \rho_0^\top` on the live
    states, where :math:`P_\pi` stops at terminal states.
    """
    mdp = as_mdp(world)
    policy = softmax_policy(check_logits(mdp, logits))
    return expected_visits(mdp, policy, discount=mdp.gamma)  # the package's one visits computation


def tabular_softmax_gradient(world, logits) -> np.ndarray:
    r"""The policy gradient of a tabular softmax policy in closed form, shape (S, A).

    .. math:: \frac{\partial J_\gamma}{\partial \theta_{s,a}}
              = \sum_{t \ge 0} \gamma^t d_t(s)\; \pi_\theta(a \mid s)\, \big(Q^\pi(s, a) - V^\pi(s)\big),

    the policy gradient theorem (``eq-policy-gradient``) with
    :math:`\mathbb{E}[G_t \mid s_t, a_t] = Q^\pi(s_t, a_t)` and the softmax score
    ``onehot(a) - policy[s]`` (``eq-softmax-gradient``): row ``s`` collects
    :math:`\sum_b \pi(b|s) Q(s,b) ([b = a] - \pi(a|s)) = \pi(a|s)(Q(s,a) - V(s))`.
    Infinite horizon, the world's own discount; every episode must end with
    probability one when :math:`\gamma = 1`.  The tests check it against
    :func:`exact_gradient` (autograd through the dynamic programme).
    """
    mdp = as_mdp(world)
    logits = check_logits(mdp, logits)
    policy = softmax_policy(logits)
    visits = discounted_visits(mdp, logits)  # sum_t gamma^t d_t(s)
    q = action_values(mdp, policy)  # Q^pi(s, a)
    v = policy_evaluation(mdp, policy)  # V^pi(s) = sum_a pi(a|s) Q^pi(s, a)
    return visits[:, None] * policy * (q - v[:, None])


@dataclass(frozen=True)
class DirectionComparison:
    """How two vectors of the same shape differ: norms, the norm of the difference, the angle."""

    norm_a: float
    norm_b: float
    difference_norm: float
    cosine: float

    @property
    def angle_degrees(self) -> float:
        return math.degrees(math.acos(max(-1.0, min(1.0, self.cosine))))

    @property
    def relative_difference(self) -> float:
        """``|a - b| / |a|``."""
        return self.difference_norm / self.norm_a if self.norm_a > 0 else math.inf


def compare_directions(a, b) -> DirectionComparison:
    """Compare two gradients (any shape, flattened): ``|a|``, ``|b|``, ``|a - b|`` and the cosine of the angle."""
    a = np.asarray(a, dtype=np.float64).ravel()
    b = np.asarray(b, dtype=np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"a and b must have the same number of entries, got {a.size} and {b.size}")
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    cosine = float(a @ b / (na * nb)) if na > 0 and nb > 0 else math.nan
    return DirectionComparison(na, nb, float(np.linalg.norm(a - b)), cosine)
