r"""Exact moments of the REINFORCE estimator by enumerating every trajectory: the mean and variance of
:math:`\hat g`, of a group estimator (batch mean and leave-one-out baselines), and the variance-optimal baseline.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..baselines import GROUP_BASELINES
from ..loss import step_returns
from ..mdp import as_mdp
from ..policies import softmax_policy, softmax_score
from ..trajectories import ENUMERATION_LIMIT
from ..validation import check_choice, check_int_at_least
from .estimators import batch_gradients, check_logits, enumerated_batch


@dataclass(frozen=True)
class GradientMoments:
    r"""Exact mean and variance of a gradient estimator.

    Attributes
    ----------
    mean : ndarray, shape (S, A)
        :math:`\mathbb{E}[\hat g]`.
    variance : ndarray, shape (S, A)
        Per-component variance :math:`\mathrm{Var}[\hat g_{s,a}]`.
    count : int
        Number of trajectories enumerated.
    """

    mean: np.ndarray
    variance: np.ndarray
    count: int

    @property
    def total_variance(self) -> float:
        r""":math:`\mathbb{E}\|\hat g - \mathbb{E}\hat g\|^2`, the trace of the covariance (sum of ``variance``)."""
        return float(self.variance.sum())


def gradient_moments(
    world, logits, horizon: int, *, reward_to_go: bool = True, gamma_t: bool = False, baseline=None,
    limit: int = ENUMERATION_LIMIT,
) -> GradientMoments:
    r"""Exact mean and variance of :math:`\hat g(\tau)` by enumerating every trajectory.

    Equation ``eq-policy-gradient``.

    .. math:: \mathbb{E}[\hat g] = \sum_\tau P(\tau)\, \hat g(\tau), \qquad
              \mathrm{Var}[\hat g_{s,a}]
              = \sum_\tau P(\tau)\, \big(\hat g_{s,a}(\tau) - \mathbb{E}[\hat g_{s,a}]\big)^2 .

    Episodes are truncated after ``horizon`` steps.  With ``gamma_t=True`` (or
    :math:`\gamma = 1`) and any baseline the mean is the exact gradient of the
    truncated expected return, ``expected_return_gradient(world, logits, horizon)``.
    Options as in :func:`trajectory_gradient`.
    """
    mdp = as_mdp(world)
    batch, probabilities = enumerated_batch(mdp, logits, horizon, limit)
    estimates = batch_gradients(
        mdp, logits, batch, reward_to_go=reward_to_go, gamma_t=gamma_t, baseline=baseline, horizon=horizon,
    ).reshape(batch.n, -1)
    shape = (mdp.n_states, mdp.n_actions)
    mean = probabilities @ estimates
    variance = probabilities @ (estimates - mean) ** 2
    return GradientMoments(mean.reshape(shape), np.maximum(variance, 0.0).reshape(shape), len(probabilities))


def group_gradient_moments(
    world, logits, horizon: int, group_size: int, group_baseline: str = "rloo", *,
    reward_to_go: bool = True, gamma_t: bool = False, limit: int = ENUMERATION_LIMIT,
) -> GradientMoments:
    r"""Exact mean and variance of a group estimator over ``K = group_size`` independent trajectories.

    Equation ``eq-group-update``.

    The group estimator subtracts from each episode's :math:`\Psi_t` a baseline
    made of the *other* episodes of its group:

    .. math:: \hat g = \frac1K \sum_{i=1}^K \sum_t w_t \big(\Psi^i_t - B^i_t\big) \nabla \log \pi(a^i_t \mid s^i_t),

    with :math:`B^i_t = \frac{1}{K-1} \sum_{j \ne i} \Psi^j_t` (``"rloo"``,
    RLOO) or :math:`B^i_t = \frac1K \sum_j \Psi^j_t` (``"mean"``, the batch
    mean, which includes episode ``i`` itself).  :math:`\Psi^j_t` is
    :math:`G_t` of episode ``j`` (zero after it ended) with reward-to-go, and
    its :math:`G_0` for every ``t`` without.

    Returns the moments of :math:`\hat g` (for a fair comparison with
    single-trajectory estimators, multiply the variance by ``K``).

    Derivation (so that no sum over :math:`|\tau|^K` groups is needed).  Write
    :math:`Y = \sum_t w_t \Psi_t x_t`, :math:`Z_t = w_t x_t` with
    :math:`x_t = \nabla \log \pi(a_t \mid s_t)` (zero after the end), and
    :math:`R_t = \Psi_t`.  For RLOO, :math:`\hat g = \frac1K \sum_i (Y_i -
    \sum_t M^i_t Z^i_t)` with :math:`M^i_t` the mean of :math:`R^j_t` over the
    ``K - 1`` others, independent of episode ``i``.  Because the score has
    zero mean, :math:`\mathbb{E}[Z_t] = 0`, every cross term between
    independent episodes in which one episode contributes only :math:`Z_t`
    vanishes, leaving

    .. math:: \mathbb{E}\|\hat g\|^2 = \frac1K \Big(\mathbb{E}\|Y\|^2 - 2\sum_t \mu_t\, \mathbb{E}[Y \cdot Z_t]
              + \sum_{t,u} \big(\mu_t \mu_u + \tfrac{C_{tu}}{K - 1}\big)\, \mathbb{E}[Z_t \cdot Z_u]\Big)
              + \frac{K-1}{K} \Big(\|m\|^2 + \tfrac{1}{(K-1)^2} \sum_{t,u} n_{ut} \cdot n_{tu}\Big),

    with :math:`\mu_t = \mathbb{E}[R_t]`, :math:`C` their covariance,
    :math:`m = \mathbb{E}[Y]` and :math:`n_{ut} = \mathbb{E}[R_u Z_t]`; the
    mean is :math:`m` (unbiased).  The batch mean is
    :math:`\hat g = \frac1K \sum_i (Y'_i - \frac{K-1}{K} \sum_t M^i_t Z^i_t)`
    with :math:`Y' = Y - \frac1K \sum_t R_t Z_t`: the same computation with
    :math:`Y'` and the baseline scaled by :math:`(K-1)/K`; its mean
    :math:`m - \frac1K \sum_t n_{tt}` is biased (the baseline uses the
    episode's own return).  The tests check both against a brute-force sum
    over every group of a tiny world.
    """
    mdp = as_mdp(world)
    logits = check_logits(mdp, logits)
    k = check_int_at_least(group_size, "group_size", 2, "a leave-one-out baseline needs another episode")
    check_choice(group_baseline, "group_baseline", GROUP_BASELINES)
    batch, probabilities = enumerated_batch(mdp, logits, horizon, limit)
    policy = softmax_policy(logits)
    n, steps = batch.actions.shape
    dim = mdp.n_states * mdp.n_actions
    states = batch.states[:, :-1]
    # x_t = grad log pi(a_t|s_t) (eq-softmax-gradient); zero on padding.
    scores = softmax_score(policy, states, batch.actions)
    scores = np.where(batch.mask[:, :, None, None], scores, 0.0).reshape(n, steps, dim)
    discount = mdp.gamma ** np.arange(steps) if gamma_t else np.ones(steps)
    weighted_scores = discount[None, :, None] * scores  # Z_t = w_t x_t
    returns = batch.returns(mdp.gamma)  # G_t, zero after the end
    # R_t = G_t, or G_0 for every t (also after the end: the others' baseline at t uses it)
    psi = returns if reward_to_go else np.repeat(returns[:, :1], steps, axis=1)
    estimate = np.einsum("it,itd->id", psi, weighted_scores)  # Y = sum_t w_t Psi_t x_t
    # Single-trajectory moments (exact, weighted by P(tau)).
    return_score = np.einsum("i,iu,itd->utd", probabilities, psi, weighted_scores)  # n_{ut} = E[R_u Z_t]
    if group_baseline == "mean":
        estimate = estimate - np.einsum("it,itd->id", psi, weighted_scores) / k  # Y' = Y - (1/K) sum_t R_t Z_t
        scale = (k - 1) / k
    else:
        scale = 1.0
    psi_mean = probabilities @ psi  # mu_t
    psi_cov = np.einsum("i,it,iu->tu", probabilities, psi - psi_mean, psi - psi_mean)  # C_tu
    mean = probabilities @ estimate  # m
    # E||g||^2 = own / k + (k - 1) / k * cross; the same identities hold coordinate by coordinate:
    own = (probabilities @ (estimate * estimate)
           - 2 * scale * np.einsum("t,i,id,itd->d", psi_mean, probabilities, estimate, weighted_scores)
           + scale ** 2 * np.einsum("tu,i,itd,iud->d", np.outer(psi_mean, psi_mean) + psi_cov / (k - 1),
                                    probabilities, weighted_scores, weighted_scores, optimize=True))
    cross = mean * mean + scale ** 2 / (k - 1) ** 2 * np.einsum("utd,tud->d", return_score, return_score)
    variance = own / k + (k - 1) / k * cross - mean * mean
    shape = (mdp.n_states, mdp.n_actions)
    return GradientMoments(mean.reshape(shape), np.maximum(variance, 0.0).reshape(shape), len(probabilities))


def optimal_baseline(
    world, logits, horizon: int, *, reward_to_go: bool = True, gamma_t: bool = False, cross_terms: bool = True,
    limit: int = ENUMERATION_LIMIT,
) -> np.ndarray:
    r"""The variance-optimal baseline :math:`b^*(s)` among baselines constant in time, shape (S,), exactly.

    The estimator with a baseline :math:`b` (one number per state, the same at every step) is
    :math:`\hat g_b = \hat g_0 - \sum_s b(s)\, Y_s` with
    :math:`Y_s(\tau) = \sum_{t:\, s_t = s} w_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)`
    (:math:`w_t = \gamma^t` or 1). Every :math:`Y_s` has mean zero (equation ``eq-baseline``), so the mean does
    not depend on :math:`b`, and the :math:`Y_s` of different states live in different rows of the
    tabular score, so they are orthogonal. The total variance is therefore a sum of one-dimensional
    quadratics, minimised state by state at

    .. math:: b^*(s) = \frac{\mathbb{E}[\hat g_0 \cdot Y_s]}{\mathbb{E}\,\lVert Y_s \rVert^2}.

    With ``cross_terms=False`` the products between two visits of the same state are left out, which
    gives the textbook formula
    :math:`\mathbb{E}\big[\sum_{t: s_t = s} w_t^2\, \Psi_t \lVert \nabla \log \pi_t \rVert^2\big] /
    \mathbb{E}\big[\sum_{t: s_t = s} w_t^2 \lVert \nabla \log \pi_t \rVert^2\big]`
    (with :math:`\gamma = 1`: :math:`\mathbb{E}[G_t \lVert\nabla\log\pi\rVert^2 \mid s]
    / \mathbb{E}[\lVert\nabla\log\pi\rVert^2 \mid s]`, visits weighted by their probability). The two agree
    when no state is visited twice in an episode.

    Both are computed by enumerating every trajectory of at most ``horizon`` steps
    (:func:`enumerated_batch`). A state that is never left before the horizon (or only with a
    deterministic policy row) has :math:`\lVert Y_s \rVert = 0`: any baseline value is optimal there and
    0 is returned.
    """
    mdp = as_mdp(world)
    logits = check_logits(mdp, logits)
    batch, probabilities = enumerated_batch(mdp, logits, horizon, limit)
    options = {"reward_to_go": reward_to_go, "gamma_t": gamma_t, "horizon": horizon}
    plain = batch_gradients(mdp, logits, batch, **options)  # g_0(tau), (n, S, A)
    best = np.zeros(mdp.n_states)
    if not cross_terms:
        policy = softmax_policy(logits)
        returns = step_returns(batch.rewards, batch.mask, mdp.gamma, reward_to_go)  # Psi_t, (n, T)
        steps = batch.actions.shape[1]
        states = batch.states[:, :steps]
        squared = 1.0 - 2.0 * policy[states, batch.actions] + (policy[states] ** 2).sum(axis=2)  # |onehot - pi|^2
        weight = (mdp.gamma ** np.arange(steps) if gamma_t else np.ones(steps))[None, :] ** 2 * squared * batch.mask
        numerator = np.zeros(mdp.n_states)
        denominator = np.zeros(mdp.n_states)
        np.add.at(numerator, states, probabilities[:, None] * weight * returns)
        np.add.at(denominator, states, probabilities[:, None] * weight)
        return np.divide(numerator, denominator, out=best, where=denominator > 0)
    for s in range(mdp.n_states):
        unit = np.zeros(mdp.n_states)
        unit[s] = 1.0
        y = plain - batch_gradients(mdp, logits, batch, baseline=unit, **options)  # Y_s(tau)
        second = float(probabilities @ (y * y).sum(axis=(1, 2)))
        if second > 0:
            best[s] = float(probabilities @ (plain * y).sum(axis=(1, 2))) / second
    return best
