"""Chapter 14: what the gradient of the notes' surrogate is.  The notes' expected update as a vector field
:math:`u(\theta)`, its Jacobian and how far from symmetric it is, the surrogate with the sampling frozen, and the
*total* gradient of the surrogate (sampling distribution included).
"""

from __future__ import annotations

import numpy as np

from .. import objective
from ..arrays import is_tensor
from ..extras import require
from ..mdp import as_mdp
from ..objective import surrogate_gradient_fixed_sampling
from ..policies import softmax_policy
from .estimators import check_logits


def update_field(world, logits, gamma_t: bool = False, horizon: int | None = None) -> np.ndarray:
    r"""The expected update :math:`u(\theta) = \mathbb{E}[\sum_t w_t G_t \nabla \log \pi_\theta(a_t|s_t)]`, (S, A).

    Equation ``eq-policy-gradient``.

    With ``gamma_t=True`` this is :math:`\nabla_\theta J`; without (the notes'
    loop) it is a vector field that need not be the gradient of any function
    when :math:`\gamma < 1` (Nota and Thomas, 2020).
    """
    return surrogate_gradient_fixed_sampling(world, logits, horizon=horizon, gamma_t=gamma_t).numpy()


def update_field_jacobian(
    world, logits, gamma_t: bool = False, horizon: int | None = None, step: float = 1e-5, indices=None,
) -> np.ndarray:
    r"""Jacobian :math:`\partial u_i / \partial \theta_j` of :func:`update_field` by central differences.

    Returns shape (S*A, S*A), or (K, K) for the ``K`` flattened parameter
    ``indices`` given (rows and columns restricted to them, which is much
    cheaper: two evaluations of the field per column).  A smooth vector field
    is the gradient of a function exactly when its Jacobian is symmetric (it
    is then the Hessian), and a non-symmetric block is enough to show that it
    is not; :func:`asymmetry` measures how far from symmetric a matrix is.
    """
    mdp = as_mdp(world)
    logits = check_logits(mdp, logits)
    flat = logits.ravel()
    chosen = np.arange(flat.size) if indices is None else np.asarray(indices, dtype=int).ravel()
    if chosen.size == 0 or chosen.min() < 0 or chosen.max() >= flat.size:
        raise ValueError(f"indices must be flattened parameter indices in [0, {flat.size}), got {chosen.tolist()}")
    columns = []
    for j in chosen:
        up, down = flat.copy(), flat.copy()
        up[j] += step
        down[j] -= step
        plus = update_field(mdp, up.reshape(logits.shape), gamma_t, horizon).ravel()[chosen]
        minus = update_field(mdp, down.reshape(logits.shape), gamma_t, horizon).ravel()[chosen]
        columns.append((plus - minus) / (2 * step))  # d u / d theta_j
    return np.array(columns).T


def asymmetry(matrix) -> float:
    r""":math:`\|M - M^\top\| / \|M + M^\top\|` (Frobenius norms): 0 for a Hessian."""
    matrix = np.asarray(matrix, dtype=np.float64)
    symmetric = np.linalg.norm(matrix + matrix.T)
    return float(np.linalg.norm(matrix - matrix.T) / symmetric) if symmetric > 0 else 0.0


def fixed_sample_surrogate_of_logits(world, sampling_logits, logits):
    r"""The notes' surrogate with the sampling frozen at :math:`\bar\theta`, as a function of :math:`\theta`.

    .. math:: \tilde J(\theta; \bar\theta)
              = \mathbb{E}_{\tau \sim \pi_{\bar\theta}}\Big[\sum_t G_t \log \pi_\theta(a_t \mid s_t)\Big]

    (equation ``eq-notes-objective``): :func:`reinforce_edu.objective.fixed_sample_surrogate` for
    softmax logits.  This is what one gradient step of the notes' loop differentiates (in
    expectation): at :math:`\theta = \bar\theta` its value is the surrogate
    :func:`~reinforce_edu.objective.surrogate_objective` and its gradient the notes' expected
    update.  ``logits`` may be a ``torch.Tensor`` (then the result is a differentiable tensor).
    Infinite horizon, no :math:`\gamma^t`.
    """
    mdp = as_mdp(world)
    sampling = softmax_policy(check_logits(mdp, sampling_logits))
    if is_tensor(logits):
        log_policy = logits.log_softmax(dim=1)
    else:
        log_policy = np.log(softmax_policy(check_logits(mdp, logits)))
    return objective.fixed_sample_surrogate(mdp, sampling, log_policy)


def total_surrogate_gradient(world, logits, horizon: int | None = None) -> np.ndarray:
    r"""The *total* gradient of the notes' surrogate, sampling distribution included, shape (S, A).

    Equation ``eq-notes-objective-expectation``.

    .. math:: \nabla_\theta \tilde J(\theta; \theta), \qquad
              \tilde J(\theta; \bar\theta)
              = \mathbb{E}_{\tau \sim \pi_{\bar\theta}}\Big[\sum_t G_t \log \pi_\theta(a_t \mid s_t)\Big],

    computed by autograd through the exact dynamic programme of
    :func:`~reinforce_edu.objective.surrogate_objective` with the policy
    :math:`\mathrm{softmax}(\theta)` as a tensor.  This is what "differentiating
    the value of :math:`\tilde J`" gives; chapter 14 shows it is not the policy
    gradient (the fixed-sample gradient,
    :func:`~reinforce_edu.objective.surrogate_gradient_fixed_sampling`, is).
    """
    torch = require("torch", "torch")  # autograd
    mdp = as_mdp(world)
    theta = torch.tensor(check_logits(mdp, logits), requires_grad=True)
    value = objective.surrogate_objective(mdp, torch.softmax(theta, dim=1), horizon=horizon)
    (gradient,) = torch.autograd.grad(value, theta)
    return gradient.numpy()
