r"""Monte Carlo estimates of the objective, with their standard errors (the book's chapter 10).

From ``N`` sampled trajectories :math:`\tau_1, \dots, \tau_N` (equation ``eq-monte-carlo``)

.. math:: \hat J_N = \frac1N \sum_{i=1}^N G_0(\tau_i), \qquad
          \widehat{\mathrm{se}} = \frac{s}{\sqrt N}

with :math:`s` the sample standard deviation (equation ``eq-standard-error``).  The same is done for
the notes' surrogate.  The exact values these estimates close in on come from
:mod:`reinforce_edu.objective` (dynamic programming) and the exact spread of :math:`G_0` from
:func:`reinforce_edu.occupancy.return_variance`; :func:`monte_carlo_study` puts the three together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .mdp import as_mdp
from .objective import expected_return
from .occupancy import return_variance
from .sampling import rollout_batch
from .trajectories import DEFAULT_MAX_STEPS
from .validation import check_positive_int


@dataclass(frozen=True)
class Estimate:
    r"""A Monte Carlo estimate: ``value`` :math:`\pm` ``standard_error`` from ``n`` samples.

    ``standard_error`` is the sample standard deviation (``ddof=1``) over
    :math:`\sqrt{n}`; ``samples`` holds the per-trajectory values.

    Examples
    --------
    >>> import numpy as np
    >>> estimate = Estimate(2.0, 0.5, 4, np.array([1.0, 2.0, 2.0, 3.0]))
    >>> estimate, estimate.interval(2.0)
    (Estimate(2 ± 0.5, n=4), (1.0, 3.0))
    """

    value: float
    standard_error: float
    n: int
    samples: np.ndarray

    def interval(self, z: float = 1.96) -> tuple[float, float]:
        """``value -+ z * standard_error``."""
        return self.value - z * self.standard_error, self.value + z * self.standard_error

    def __repr__(self) -> str:
        return f"Estimate({self.value:.6g} ± {self.standard_error:.3g}, n={self.n})"


def _estimate(samples: np.ndarray) -> Estimate:
    n = len(samples)
    se = float(np.std(samples, ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    return Estimate(float(np.mean(samples)), se, n, samples)


def estimate_expected_return(
    world, policy, n: int, seed: int | np.random.Generator | None = None, horizon: int | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> Estimate:
    r"""Monte Carlo :math:`\hat J = \frac1N \sum_i G_0(\tau_i)` from ``n`` sampled trajectories.

    Equations ``eq-monte-carlo`` and ``eq-standard-error``.

    Examples
    --------
    The uniform policy on the Figure 1 world: 10,000 episodes land within a few standard errors of the exact
    :math:`J = -12.9446`:

    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> policy = rl.uniform_policy(world)
    >>> estimate = estimate_expected_return(world, policy, 10_000, seed=0)
    >>> exact = rl.expected_return(world, policy)
    >>> round(exact, 4), abs(estimate.value - exact) < 6 * estimate.standard_error
    (-12.9446, True)

    The optimal policy's return is the same in every episode, 2, with no spread:

    >>> estimate_expected_return(world, rl.value_iteration(world).policy, 100, seed=0)
    Estimate(2 ± 0, n=100)
    """
    mdp = as_mdp(world)
    batch = rollout_batch(mdp, policy, n, seed=seed, horizon=horizon, max_steps=max_steps)
    returns = batch.returns(mdp.gamma)
    samples = returns[:, 0] if returns.shape[1] else np.zeros(batch.n)
    return _estimate(samples)


def estimate_surrogate_objective(
    world, policy, n: int, seed: int | np.random.Generator | None = None, horizon: int | None = None,
    gamma_t: bool = False, max_steps: int = DEFAULT_MAX_STEPS,
) -> Estimate:
    r"""Monte Carlo estimate of :math:`\mathbb{E}[\sum_t G_t \log \pi(a_t|s_t)]` from ``n`` trajectories.

    Equations ``eq-notes-objective-expectation`` and ``eq-standard-error``.

    Examples
    --------
    >>> import reinforce_edu as rl
    >>> world = rl.figure1_world()
    >>> policy = rl.uniform_policy(world)
    >>> estimate = estimate_surrogate_objective(world, policy, 10_000, seed=0, horizon=6)
    >>> abs(estimate.value - rl.surrogate_objective(world, policy, 6)) < 6 * estimate.standard_error
    True
    """
    mdp = as_mdp(world)
    policy = mdp.check_policy(policy)
    batch = rollout_batch(mdp, policy, n, seed=seed, horizon=horizon, max_steps=max_steps)
    returns = batch.returns(mdp.gamma)
    weights = mdp.gamma ** np.arange(returns.shape[1]) if gamma_t else np.ones(returns.shape[1])
    samples = (weights[None, :] * returns * batch.log_probs(policy)).sum(axis=1)
    return _estimate(samples)


# ------------------------------------------------------------ Monte Carlo study
@dataclass(frozen=True)
class MonteCarloStudy:
    r"""Many Monte Carlo estimates :math:`\hat J_N` of the expected return, for several ``N``.

    Equation ``eq-monte-carlo``.

    Attributes
    ----------
    ns : tuple of int
        The sample sizes ``N``.
    seeds : tuple of int
        One independent run per seed and per ``N``.
    estimates : ndarray, shape (len(ns), len(seeds))
        ``estimates[i, k]`` is :math:`\hat J_N = \frac1N \sum_j G_0(\tau_j)` with ``N = ns[i]``, seed ``seeds[k]``.
    standard_errors : ndarray, shape (len(ns), len(seeds))
        The estimated standard error (sample std over :math:`\sqrt N`) of each estimate.
    exact : float
        The exact :math:`J` (:func:`reinforce_edu.objective.expected_return`).
    std : float
        The exact standard deviation :math:`\sigma` of :math:`G_0` (:func:`reinforce_edu.occupancy.return_variance`).
    """

    ns: tuple[int, ...]
    seeds: tuple[int, ...]
    estimates: np.ndarray
    standard_errors: np.ndarray
    exact: float
    std: float

    @property
    def predicted_standard_errors(self) -> np.ndarray:
        r""":math:`\sigma / \sqrt{N}` for each ``N``, shape (len(ns),): the exact spread of :math:`\hat J_N`.

        Equation ``eq-standard-error``.
        """
        return self.std / np.sqrt(np.asarray(self.ns, dtype=np.float64))

    @property
    def errors(self) -> np.ndarray:
        r""":math:`\hat J_N - J`, shape (len(ns), len(seeds))."""
        return self.estimates - self.exact

    @property
    def rms_errors(self) -> np.ndarray:
        r"""Root-mean-square error :math:`\sqrt{\mathrm{mean}_k (\hat J_N - J)^2}` for each ``N``, shape (len(ns),)."""
        return np.sqrt(np.mean(self.errors ** 2, axis=1))

    def select(self, ns: Sequence[int]) -> "MonteCarloStudy":
        """The same study restricted to some of its sample sizes (e.g. three of them for a histogram)."""
        rows = []
        for n in ns:
            if int(n) not in self.ns:
                raise ValueError(f"N = {n} is not one of the study's sample sizes {self.ns}")
            rows.append(self.ns.index(int(n)))
        return MonteCarloStudy(tuple(self.ns[i] for i in rows), self.seeds, self.estimates[rows],
                               self.standard_errors[rows], self.exact, self.std)

    def fraction_within(self, z: float = 2.0) -> np.ndarray:
        r"""Fraction of the runs with :math:`|\hat J_N - J| \le z \sigma / \sqrt N`, for each ``N``.

        Equation ``eq-standard-error``.
        """
        return np.mean(np.abs(self.errors) <= z * self.predicted_standard_errors[:, None], axis=1)


def monte_carlo_study(
    world, policy, ns: Sequence[int], seeds: int | Sequence[int], horizon: int | None = None
) -> MonteCarloStudy:
    r"""Run :func:`estimate_expected_return` for every ``N`` in ``ns`` and every seed.

    Equation ``eq-monte-carlo``.

    Parameters
    ----------
    world : TabularMDP or GridWorld
    policy : array_like, shape (S, A)
    ns : sequence of int
        Sample sizes, e.g. ``(10, 100, 1000)``.
    seeds : int or sequence of int
        The seeds, or how many (``seeds=200`` means ``range(200)``).  Run
        ``(N, seed)`` draws from ``numpy.random.default_rng([seed, N])``, so
        runs of different ``N`` are independent of each other.
    horizon : int, optional
        Passed on to the estimator and to the exact solvers.

    Returns
    -------
    MonteCarloStudy
        Estimates with the exact :math:`J` and :math:`\sigma` to compare them with.
    """
    mdp = as_mdp(world)
    ns = tuple(check_positive_int(n, f"ns[{i}]") for i, n in enumerate(ns))
    if not ns:
        raise ValueError("ns must be a non-empty sequence of positive sample sizes, got ()")
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):  # a count of seeds
        seeds = tuple(range(check_positive_int(seeds, "seeds (a count)")))
    else:
        seeds = tuple(int(s) for s in seeds)
        if not seeds:
            raise ValueError("seeds must not be empty")
    estimates = np.empty((len(ns), len(seeds)))
    standard_errors = np.empty((len(ns), len(seeds)))
    for i, n in enumerate(ns):
        for k, seed in enumerate(seeds):
            estimate = estimate_expected_return(mdp, policy, n, seed=np.random.default_rng([seed, n]), horizon=horizon)
            estimates[i, k] = estimate.value
            standard_errors[i, k] = estimate.standard_error
    exact = float(expected_return(mdp, policy, horizon))
    std = math.sqrt(return_variance(mdp, policy, horizon))
    return MonteCarloStudy(ns, seeds, estimates, standard_errors, exact, std)
