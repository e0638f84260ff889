r"""The batched REINFORCE trainer: many episodes per update, sampled in lockstep.

The notes' loop (:func:`reinforce_edu.reinforce.train_notes_loop`) rolls out one
trajectory, takes one gradient step, and repeats.  This module runs the same
algorithm with a batch of ``N`` episodes per step, which averages the noise of
``N`` single-trajectory estimates (chapter 13):

.. math::

    L(\theta) = -\frac1N \sum_{i=1}^N \sum_{t=0}^{T_i - 1} w_t\, \Psi^{(i)}_t \log \pi_\theta(a^{(i)}_t \mid s^{(i)}_t)
    \;-\; \frac{c}{N} \sum_{i=1}^N \sum_{t=0}^{T_i - 1} H\big(\pi_\theta(\cdot \mid s^{(i)}_t)\big),

a loss whose gradient, for episodes sampled from :math:`\pi_\theta`, is minus
the policy-gradient estimate.  The options choose the pieces:

=====================  =====================================================================
option                 meaning
=====================  =====================================================================
``reward_to_go``       :math:`\Psi_t` starts from :math:`G_t` (the notes) or from :math:`G_0` (the full return)
``baseline``           subtract :math:`b_t` from it (:mod:`reinforce_edu.baselines`)
``normalize``          standardise :math:`\Psi` over the batch (mean 0, standard deviation 1)
``gamma_t``            :math:`w_t = \gamma^t` (the true gradient of :math:`J`) or 1 (the notes)
``entropy_coef``       :math:`c`, the weight of the entropy bonus
=====================  =====================================================================

How one update runs, with no Python loop over episodes:

1. the policy's log-probabilities for *every* state, an (S, A) tensor, are
   computed once; their exponential is the numpy table ``policy[s, a]``;
2. :func:`~reinforce_edu.envs.rollout_batch` samples ``N`` episodes from that
   table in lockstep (a numpy loop over time only);
3. the returns, baseline and weights are numpy arrays of shape (N, T);
4. ``log_probs[i, t]`` is gathered from the (S, A) tensor, the loss formed and
   differentiated, and Adam takes one step.

Scoring.  Every policy the trainer produces is a table, so it is scored
*exactly* by :func:`~reinforce_edu.objective.expected_return`: no sampling noise
in "how good is it".  Two numbers are kept: :math:`J` with the world's own
discount (``gamma = 1`` for the notes' world, where the optimum is
:math:`J^* = 2`, the return of a shortest path to +5) and :math:`J_\gamma` with
the training discount (``gamma = 0.99`` by default, optimum
:math:`5\gamma^3 - 1 - \gamma - \gamma^2 = 1.8814`).  Both are in the history;
"within 1% of the optimum" means :math:`(J^* - J) / |J^*| \le 0.01`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import torch

from .baselines import (
    BASELINES,
    StateValueBaseline,
    batch_mean_baseline,
    overall_mean_baseline,
    rloo_baseline,
    rloo_group_advantages,
)
from .envs import TrajectoryBatch, rollout_batch
from .gridworld import WORLDS, make_world
from .mdp import TabularMDP, as_mdp
from .policy_models import ACTIVATIONS, POLICY_KINDS, PolicyModel, PolicyNetwork, TabularSoftmaxPolicy, greedy_path
from .returns import discounted_returns_batch
from .values import optimal_return

#: Gymnasium toy-text environments the trainer and the command line accept by name.
GYMNASIUM_WORLDS = ("FrozenLake-v1", "CliffWalking-v1")


# ---------------------------------------------------------------- validation
def check_positive_int(name: str, value: Any) -> int:
    """``value`` as an int, or a ``TypeError``/``ValueError`` that names ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be a positive integer, got {value!r}")
    if value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value}")
    return int(value)


def check_learning_rate(value: Any, name: str = "learning_rate") -> float:
    """A finite, positive learning rate, or a clear error."""
    if isinstance(value, bool):
        raise TypeError(f"{name} must be a number, got {value!r}")
    try:
        rate = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(rate):
        raise ValueError(f"{name} must be finite, got {rate}")
    if rate <= 0:
        raise ValueError(f"{name} must be positive, got {rate}")
    return rate


def check_gamma(value: Any) -> float:
    """A discount factor in [0, 1]."""
    try:
        gamma = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"gamma must be a number, got {value!r}") from None
    if not 0.0 <= gamma <= 1.0:  # also rejects NaN
        raise ValueError(f"gamma must lie in [0, 1], got {value}")
    return gamma


def check_finite_policy(table: np.ndarray, update: int, config: "TrainerConfig | None" = None, what: str = "update") -> None:
    """Raise a ``ValueError`` naming the update when the policy's probabilities are not finite.

    Without this check a diverged policy fails deep inside torch (``multinomial``)
    or numpy with a message that says nothing about training.
    """
    bad = ~np.isfinite(table)
    if bad.any():
        s, a = (int(i) for i in np.argwhere(bad)[0])
        rate = f" (now {config.learning_rate:g})" if config is not None else ""
        raise ValueError(
            f"training diverged at {what} {update} (after {update} gradient steps): the policy's probabilities are not finite "
            f"(pi(a={a} | s={s}) = {table[s, a]}). Try a lower learning_rate{rate}, gradient clipping "
            "(max_grad_norm=1.0), normalize=True, or a baseline"
        )


def resolve_world(world: Any) -> tuple[Any, TabularMDP]:
    """``(world, mdp)`` from a world object or a name.

    Names: the grid worlds of :data:`~reinforce_edu.gridworld.WORLDS`
    (``"figure1"``, ``"figure1-slippery"``, ``"maze"``) and the Gymnasium
    environments :data:`GYMNASIUM_WORLDS` (read through ``env.unwrapped.P``).
    """
    if isinstance(world, str):
        if world in WORLDS:
            world = make_world(world)
        elif world in GYMNASIUM_WORLDS:
            from .gym_training import gymnasium_world

            world = gymnasium_world(world)
        else:
            raise ValueError(f"unknown world {world!r}; known worlds are {sorted(WORLDS) + list(GYMNASIUM_WORLDS)}")
    return world, as_mdp(world)


# -------------------------------------------------------------------- config
@dataclass(frozen=True)
class TrainerConfig:
    """Every setting of a REINFORCE run, one field each (CleanRL style).

    The defaults are the notes' algorithm (reward-to-go returns :math:`G_t`, no
    :math:`\\gamma^t` factor, no baseline, Adam, ``gamma = 0.99``) with a batch
    of episodes per update and a learning rate suited to it.
    """

    num_updates: int = 300
    """Number of gradient steps. Positive."""

    episodes_per_update: int = 32
    """Episodes sampled (in lockstep) for each gradient step, ``N``. Positive. The notes use 1."""

    learning_rate: float = 0.02
    """Adam step size. Finite and positive. The notes' 1e-3 suits one episode per step; a batch
    averages away much of the noise, so a larger step is safe."""

    gamma: float = 0.99
    """Discount of the returns used for training, in [0, 1] (the notes' 0.99). The exact score is also
    reported with the world's own discount."""

    max_steps: int = 100
    """Truncate every episode after this many steps (Gymnasium's ``truncated``). Positive."""

    model: str = "network"
    """Policy model when none is passed: ``"network"`` (the notes' :class:`PolicyNetwork`) or
    ``"tabular"`` (:class:`TabularSoftmaxPolicy`, a logits table)."""

    hidden_sizes: tuple[int, ...] = (32,)
    """Hidden layer widths of the :class:`PolicyNetwork`."""

    activation: str = "tanh"
    """Nonlinearity of the :class:`PolicyNetwork`: ``"tanh"`` or ``"relu"``."""

    reward_to_go: bool = True
    """Weight step ``t`` by :math:`G_t` (reward-to-go, the notes) instead of the full return :math:`G_0`."""

    gamma_t: bool = False
    """Multiply step ``t``'s weight by :math:`\\gamma^t`: the exact gradient of the discounted :math:`J`.
    The notes leave it out (chapter 14 discusses what that changes)."""

    baseline: str = "none"
    """What to subtract from the returns: ``"none"``, ``"mean"`` (per time step batch mean),
    ``"mean-overall"`` (one batch mean), ``"learned"`` (state-value table fitted by regression) or
    ``"rloo"`` (leave-one-out group baseline). See :mod:`reinforce_edu.baselines`."""

    group_size: int | None = None
    """Group size of the ``"rloo"`` baseline (a divisor of ``episodes_per_update``, at least 2); ``None`` is
    one group of the whole batch."""

    value_learning_rate: float = 0.5
    """Step :math:`\\alpha \\in (0, 1]` of the ``"learned"`` baseline's regression toward each batch's returns."""

    normalize: bool = False
    """Standardise the weights :math:`\\Psi` over the batch (subtract the mean, divide by the standard
    deviation) before the :math:`\\gamma^t` factor."""

    entropy_coef: float = 0.0
    """Weight :math:`c \\ge 0` of the entropy bonus :math:`\\frac{c}{N} \\sum_i \\sum_t H(\\pi(\\cdot|s_t))`, summed over
    time and averaged over episodes like the REINFORCE term."""

    max_grad_norm: float | None = None
    """Clip the gradient to this Euclidean norm before the step; ``None`` does not clip."""

    evaluate_every: int = 1
    """Compute the exact :math:`J` of the current policy every this many updates (cheap for tabular MDPs)."""

    stop_within: float | None = None
    """Stop early at the first evaluation whose exact :math:`J` (world discount) is within this fraction of
    the optimum, e.g. 0.01; ``None`` always runs ``num_updates`` updates."""

    record_tables: bool = True
    """Keep the (S, A) policy table of every update in the history (for action-probability plots)."""

    seed: int = 0
    """Seed of everything random: the initial weights and the sampled episodes. Same seed, same run."""

    progress: bool | None = None
    """Show a tqdm progress bar: ``True``, ``False``, or ``None`` for "when stderr is a terminal"."""

    def __post_init__(self) -> None:
        check_positive_int("num_updates", self.num_updates)
        check_positive_int("episodes_per_update", self.episodes_per_update)
        check_learning_rate(self.learning_rate)
        check_gamma(self.gamma)
        check_positive_int("max_steps", self.max_steps)
        check_positive_int("evaluate_every", self.evaluate_every)
        if self.model not in POLICY_KINDS:
            raise ValueError(f"unknown model {self.model!r}; valid models are {POLICY_KINDS}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {self.activation!r}; valid activations are {sorted(ACTIVATIONS)}")
        if self.baseline not in BASELINES:
            raise ValueError(f"unknown baseline {self.baseline!r}; valid baselines are {BASELINES}")
        if self.baseline == "rloo":
            size = self.episodes_per_update if self.group_size is None else self.group_size
            if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 2:
                raise ValueError(f"the rloo baseline needs groups of at least 2 episodes, got group size {size!r}")
            if self.episodes_per_update % size:
                raise ValueError(
                    f"episodes_per_update ({self.episodes_per_update}) must be a multiple of group_size ({size})"
                )
        check_learning_rate(self.value_learning_rate, "value_learning_rate")
        if self.value_learning_rate > 1:
            raise ValueError(f"value_learning_rate must lie in (0, 1], got {self.value_learning_rate}")
        if not (math.isfinite(float(self.entropy_coef)) and self.entropy_coef >= 0):
            raise ValueError(f"entropy_coef must be a finite non-negative number, got {self.entropy_coef}")
        if self.max_grad_norm is not None:
            check_learning_rate(self.max_grad_norm, "max_grad_norm")
        if self.stop_within is not None and not (0 <= float(self.stop_within) < 1):
            raise ValueError(f"stop_within must lie in [0, 1) or be None, got {self.stop_within}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        object.__setattr__(self, "hidden_sizes", tuple(int(h) for h in self.hidden_sizes))


#: Settings that train reliably on each named world (measured over seeds 0-9 or 0-4; benchmarks/README.md
#: has the numbers).  The Figure 1 world needs nothing beyond the defaults.  The slippery variant is
#: noisier: with the leave-one-out baseline every seed we tried ends within 2% of the optimum.  On the
#: maze, FrozenLake and CliffWalking the network's shared coordinates tend to collapse onto a nearby
#: trap (the maze's pit, a hole, walking in circles); a logits table with a learned baseline does not.
#: With Adam, a logits table also needs a small step on FrozenLake (Adam rescales the rare, noisy
#: gradients of seldom-visited states to full-size steps) and an entropy bonus on CliffWalking (without
#: it half the seeds learn to walk in circles instead of reaching the goal).
RECOMMENDED = {
    "figure1": {},
    "figure1-slippery": {"baseline": "rloo"},
    "maze": {"model": "tabular", "learning_rate": 0.1, "baseline": "learned", "num_updates": 500},
    "FrozenLake-v1": {"model": "tabular", "learning_rate": 0.03, "baseline": "learned", "episodes_per_update": 64,
                      "num_updates": 500},
    "CliffWalking-v1": {"model": "tabular", "learning_rate": 0.1, "baseline": "learned", "entropy_coef": 0.05,
                        "num_updates": 400},
}


def recommended_config(world: str, **overrides: Any) -> TrainerConfig:
    """The :class:`TrainerConfig` of :data:`RECOMMENDED` for a named world, with ``overrides`` applied.

    Unknown names get the plain defaults.
    """
    return make_config(TrainerConfig(**RECOMMENDED.get(world, {})), **overrides)


def make_config(config: TrainerConfig | None = None, **overrides: Any) -> TrainerConfig:
    """``config`` (default :class:`TrainerConfig`) with some fields replaced; unknown names are an error."""
    config = TrainerConfig() if config is None else config
    names = [f.name for f in dataclasses.fields(TrainerConfig)]
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise TypeError(f"unknown trainer option(s) {unknown}; valid options are {names}")
    return dataclasses.replace(config, **overrides) if overrides else config


# ------------------------------------------------------------------- records
@dataclass(frozen=True, eq=False)
class TrainingHistory:
    """Per-update figures of a run: row ``k`` describes the policy :math:`\\pi_{\\theta_k}` after ``k`` updates.

    Every array has one entry per update ``k = 0 .. K - 1`` (for the notes'
    loop, one per episode).  Row ``k`` is about the policy that sampled the
    ``k``-th batch, *before* the ``k``-th gradient step, so ``mean_return[k]``
    is an unbiased estimate of ``exact_return[k]`` (up to truncation at
    ``max_steps``).  The final policy is scored in :class:`TrainingResult`.

    Attributes
    ----------
    update : ndarray of int, shape (K,)
        ``k``.
    episodes : ndarray of int, shape (K,)
        Episodes trained on before row ``k``'s policy (``k * N``).
    steps : ndarray of int, shape (K,)
        Environment steps sampled before row ``k``'s policy.
    seconds : ndarray, shape (K,)
        Wall time since the start of training when row ``k`` began.
    mean_return : ndarray, shape (K,)
        Mean sampled return :math:`G_0` of the batch (world discount).
    exact_return : ndarray, shape (K,)
        Exact :math:`J(\\pi_{\\theta_k})` with the world's discount; NaN where not evaluated.
    exact_discounted_return : ndarray, shape (K,)
        Exact :math:`J_\\gamma(\\pi_{\\theta_k})` with the training discount; NaN where not evaluated.
    grad_norm : ndarray, shape (K,)
        Euclidean norm of the loss gradient of the ``k``-th step (before clipping).
    entropy : ndarray, shape (K,)
        Mean entropy of :math:`\\pi_{\\theta_k}(\\cdot \\mid s_t)` over the batch's steps (nats).
    loss : ndarray, shape (K,)
        The loss that was differentiated.
    tables : ndarray, shape (K, S, A), or None
        ``tables[k]`` is the policy table of row ``k`` (NaN where not recorded).
    """

    update: np.ndarray
    episodes: np.ndarray
    steps: np.ndarray
    seconds: np.ndarray
    mean_return: np.ndarray
    exact_return: np.ndarray
    exact_discounted_return: np.ndarray
    grad_norm: np.ndarray
    entropy: np.ndarray
    loss: np.ndarray
    tables: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.update)

    def __repr__(self) -> str:
        tables = "no tables" if self.tables is None else f"tables {self.tables.shape}"
        return f"TrainingHistory({len(self)} rows, {tables})"

    def action_probabilities(self, state: int) -> np.ndarray:
        """``probabilities[k, a]`` :math:`= \\pi_{\\theta_k}(a \\mid s)` for one state, shape (K, A)."""
        if self.tables is None:
            raise ValueError("this history has no policy tables; train with record_tables=True")
        if not 0 <= int(state) < self.tables.shape[1]:
            raise ValueError(f"state must be in [0, {self.tables.shape[1]}), got {state}")
        return self.tables[:, int(state), :]


class _Recorder:
    """Collects the rows of a :class:`TrainingHistory` (kept private: the record is the interface)."""

    def __init__(self, record_tables: bool):
        self.rows: dict[str, list] = {name: [] for name in (
            "update", "episodes", "steps", "seconds", "mean_return", "exact_return",
            "exact_discounted_return", "grad_norm", "entropy", "loss")}
        self.tables: list[np.ndarray] | None = [] if record_tables else None

    def add(self, table: np.ndarray | None, **values: Any) -> None:
        for name, value in values.items():
            self.rows[name].append(value)
        if self.tables is not None:
            self.tables.append(table)

    def history(self, shape: tuple[int, int]) -> TrainingHistory:
        arrays = {name: np.asarray(values) for name, values in self.rows.items()}
        for name in ("update", "episodes", "steps"):
            arrays[name] = arrays[name].astype(np.int64)
        tables = None
        if self.tables is not None:
            blank = np.full(shape, np.nan)
            tables = np.stack([blank if t is None else t for t in self.tables]) if self.tables else np.zeros((0,) + shape)
        return TrainingHistory(**arrays, tables=tables)


class Scorer:
    """Exact scores of tabular policies on one MDP, with the world's and the training discount.

    ``optimal_return`` and ``optimal_discounted_return`` come from value
    iteration (:func:`~reinforce_edu.values.optimal_return`).
    """

    #: Above this condition number of :math:`I - \gamma P_\pi` the solve is not trusted and J is reported as NaN.
    MAX_CONDITION = 1e10

    def __init__(self, mdp: TabularMDP, gamma: float):
        self.mdp = mdp
        self.gamma = float(gamma)
        self.optimal_return = optimal_return(mdp)
        self.optimal_discounted_return = optimal_return(mdp.with_gamma(gamma))
        self._live = np.flatnonzero(~mdp.terminal)
        self._rewards = mdp.expected_rewards[self._live]  # r(s, a) on live states, (L, A)
        self._transitions = mdp.transitions[self._live][:, :, self._live]  # P(s'|s,a) between live states, (L, A, L)
        self._initial = mdp.initial[self._live]

    def _exact(self, table: np.ndarray, gamma: float) -> float:
        r"""Exact :math:`J = \rho_0^\top V` with :math:`(I - \gamma P_\pi) V = r_\pi` on the live states.

        The same linear system as :func:`~reinforce_edu.objective.expected_return`
        (tested equal to it), solved directly: the trainer scores every update,
        so it skips the reachability analysis.  With ``gamma = 1`` a policy that
        almost never finishes makes the system nearly singular; then the value
        is not trustworthy and NaN is returned instead.
        """
        policy = table[self._live]
        reward_pi = (policy * self._rewards).sum(axis=1)  # r_pi(s)
        transition_pi = np.einsum("sa,sak->sk", policy, self._transitions)  # P_pi(s, s') between live states
        system = np.eye(len(self._live)) - gamma * transition_pi
        if gamma == 1.0 and np.linalg.cond(system) > self.MAX_CONDITION:
            return float("nan")
        try:
            values = np.linalg.solve(system, reward_pi)  # V = (I - gamma P_pi)^{-1} r_pi
        except np.linalg.LinAlgError:
            return float("nan")
        return float(self._initial @ values)

    def score(self, table: np.ndarray) -> tuple[float, float]:
        """``(J, J_gamma)`` of a policy table: the exact expected return with each discount."""
        return self._exact(table, self.mdp.gamma), self._exact(table, self.gamma)


def relative_gap(value: float, optimum: float) -> float:
    """:math:`(J^* - J) / |J^*|`: 0 at the optimum, 0.01 when 1% short (the absolute gap when :math:`J^* = 0`)."""
    scale = abs(optimum) if optimum != 0 else 1.0
    return (optimum - value) / scale


@dataclass(frozen=True, eq=False)
class TrainingResult:
    """What a training run returns: the trained policy, its exact score, and the history.

    Attributes
    ----------
    policy : PolicyModel
        The trained policy model (torch).
    table : ndarray, shape (S, A)
        ``policy.table()``: the trained policy as the array the exact solvers take.
    final_return, final_discounted_return : float
        Exact :math:`J` of the trained policy with the world's and the training discount.
    optimal_return, optimal_discounted_return : float
        The optima :math:`J^*` from value iteration, same two discounts.
    history : TrainingHistory
    config : TrainerConfig
        The settings (for the notes' loop: one episode per update, lr 1e-3, no baseline).
    trainer : str
        ``"batched"`` or ``"notes"``.
    seconds : float
        Wall time of the run.
    world : GridWorld or TabularMDP
    """

    policy: PolicyModel
    table: np.ndarray
    final_return: float
    final_discounted_return: float
    optimal_return: float
    optimal_discounted_return: float
    history: TrainingHistory
    config: TrainerConfig
    trainer: str
    seconds: float
    world: Any = field(repr=False, default=None)

    def __repr__(self) -> str:
        return (
            f"TrainingResult(trainer={self.trainer!r}, updates={len(self.history)}, J={self.final_return:.4f}, "
            f"optimum={self.optimal_return:.4f}, J_gamma={self.final_discounted_return:.4f}, "
            f"optimum_gamma={self.optimal_discounted_return:.4f}, seconds={self.seconds:.2f})"
        )

    @property
    def gap(self) -> float:
        """Relative gap of the trained policy to the optimum, world discount."""
        return relative_gap(self.final_return, self.optimal_return)

    @property
    def discounted_gap(self) -> float:
        """Relative gap of the trained policy to the optimum, training discount."""
        return relative_gap(self.final_discounted_return, self.optimal_discounted_return)

    def first_within(self, tolerance: float = 0.01, discounted: bool = False) -> int | None:
        """The first row ``k`` of the history whose exact :math:`J` is within ``tolerance`` of the optimum.

        Returns ``len(history)`` when only the final policy is, and ``None`` when
        none is.  ``discounted`` uses the training discount.
        """
        exact = self.history.exact_discounted_return if discounted else self.history.exact_return
        optimum = self.optimal_discounted_return if discounted else self.optimal_return
        with np.errstate(invalid="ignore"):
            hits = np.flatnonzero(relative_gap(exact, optimum) <= tolerance)
        if len(hits):
            return int(hits[0])
        final = self.discounted_gap if discounted else self.gap
        return len(self.history) if final <= tolerance else None

    def episodes_to_within(self, tolerance: float = 0.01, discounted: bool = False) -> int | None:
        """Episodes trained on before the policy first came within ``tolerance`` of the optimum (or None)."""
        k = self.first_within(tolerance, discounted)
        if k is None:
            return None
        if k < len(self.history):
            return int(self.history.episodes[k])
        return int(self.history.episodes[-1]) + self.config.episodes_per_update if len(self.history) else 0

    def seconds_to_within(self, tolerance: float = 0.01, discounted: bool = False) -> float | None:
        """Wall time until the policy first came within ``tolerance`` of the optimum (or None)."""
        k = self.first_within(tolerance, discounted)
        if k is None:
            return None
        return float(self.history.seconds[k]) if k < len(self.history) else self.seconds

    def greedy_path(self) -> list[int]:
        """States of the trained policy's greedy path (:func:`~reinforce_edu.policy_models.greedy_path`)."""
        return greedy_path(self.world, self.table)

    def summary(self) -> str:
        """Two lines: the exact return against the optimum, with both discounts."""
        gamma = self.config.gamma
        return (
            f"exact expected return J = {self.final_return:.4f}   optimum J* = {self.optimal_return:.4f}   "
            f"(gap {100 * self.gap:.2f}%)\n"
            f"with the training discount gamma = {gamma:g}: J = {self.final_discounted_return:.4f}   "
            f"optimum = {self.optimal_discounted_return:.4f}   (gap {100 * self.discounted_gap:.2f}%)"
        )


# ------------------------------------------------------------------ the loss
def _as_array(value: Any) -> np.ndarray:
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    return np.asarray(value)


def step_weights(
    rewards: Any,
    mask: Any,
    gamma: float,
    reward_to_go: bool = True,
    baseline: Any = None,
    gamma_t: bool = False,
    normalize: bool = False,
) -> np.ndarray:
    r"""The weight :math:`w_t \Psi_t` of every :math:`\log \pi(a_t|s_t)` in the loss, shape (N, T).

    .. math:: \Psi^{(i)}_t = R^{(i)}_t - b^{(i)}_t, \qquad R_t = G_t \text{ (reward-to-go) or } G_0,

    optionally standardised over the batch, then multiplied by
    :math:`w_t = \gamma^t` when ``gamma_t``.

    Parameters
    ----------
    rewards : array_like, shape (N, T)
        ``rewards[i, t]`` of a padded batch.
    mask : array_like of bool, shape (N, T)
        Real steps (a prefix of each row).
    gamma : float
        Discount of the returns.
    reward_to_go : bool
        :math:`G_t` (True) or :math:`G_0` on every step (False).
    baseline : None, float, or array_like of shape (N,) or (N, T)
        :math:`b`: one number, one per episode, or one per step.
    gamma_t : bool
        Multiply by :math:`\gamma^t`.
    normalize : bool
        Standardise :math:`\Psi` over the real steps (mean 0, standard deviation 1).

    Returns
    -------
    weights : ndarray, shape (N, T)
        Zero on padding.
    """
    rewards = np.asarray(_as_array(rewards), dtype=np.float64)
    mask = np.asarray(_as_array(mask)).astype(bool)
    returns = discounted_returns_batch(rewards, mask, gamma)  # G_t, computed backward
    if not reward_to_go:
        first = returns[:, :1] if returns.shape[1] else np.zeros((returns.shape[0], 1))
        returns = np.where(mask, first, 0.0)  # G_0 on every step
    psi = returns
    if baseline is not None:
        b = np.asarray(_as_array(baseline), dtype=np.float64)
        if b.ndim == 1:
            if b.shape != (returns.shape[0],):
                raise ValueError(f"a per-episode baseline must have shape (N,) = ({returns.shape[0]},), got {b.shape}")
            b = b[:, None]
        elif b.ndim == 2 and b.shape != returns.shape:
            raise ValueError(f"a per-step baseline must have shape (N, T) = {returns.shape}, got {b.shape}")
        elif b.ndim > 2:
            raise ValueError(f"baseline must be a number, shape (N,) or (N, T), got shape {b.shape}")
        psi = returns - b  # Psi_t = R_t - b_t
    if normalize and mask.any():
        values = psi[mask]
        psi = (psi - values.mean()) / (values.std() + 1e-8)
    if gamma_t:
        psi = psi * gamma ** np.arange(psi.shape[1])[None, :]  # w_t = gamma^t
    return np.where(mask, psi, 0.0)


def reinforce_loss(
    log_probs: torch.Tensor,
    rewards: Any,
    mask: Any,
    gamma: float,
    reward_to_go: bool = True,
    baseline: Any = None,
    gamma_t: bool = False,
    normalize: bool = False,
) -> torch.Tensor:
    r"""The REINFORCE loss of a batch, :math:`L = -\frac1N \sum_i \sum_t w_t \Psi^{(i)}_t \log \pi(a^{(i)}_t|s^{(i)}_t)`.

    A loss whose gradient, for episodes sampled from the current policy, is
    minus the policy-gradient estimate: the notes'
    :math:`-\sum_t G_t \log \pi_\theta(a_t|s_t)`, summed over time and averaged
    over the ``N`` episodes.  With ``N = 1``, ``reward_to_go=True``, no baseline
    and no :math:`\gamma^t` it is exactly the notes' loss.

    Parameters
    ----------
    log_probs : torch.Tensor, shape (N, T)
        ``log_probs[i, t]`` :math:`= \log \pi_\theta(a_t \mid s_t)` (differentiable).
    rewards, mask, gamma, reward_to_go, baseline, gamma_t, normalize
        As for :func:`step_weights`.

    Returns
    -------
    loss : torch.Tensor, shape ()
    """
    weights = step_weights(rewards, mask, gamma, reward_to_go, baseline, gamma_t, normalize)
    if tuple(log_probs.shape) != weights.shape:
        raise ValueError(f"log_probs must have the shape of rewards {weights.shape}, got {tuple(log_probs.shape)}")
    weights_t = torch.as_tensor(weights, dtype=log_probs.dtype)
    mask_t = torch.as_tensor(np.asarray(_as_array(mask)).astype(bool))
    terms = torch.where(mask_t, weights_t * log_probs, torch.zeros_like(log_probs))
    return -terms.sum() / max(log_probs.shape[0], 1)


def batch_baseline(config: TrainerConfig, batch: TrajectoryBatch, value_baseline: StateValueBaseline | None) -> np.ndarray | None:
    """The baseline ``config.baseline`` asks for, for one batch: shape (N, T), or None for ``"none"``.

    The ``"learned"`` table is read here and fitted afterwards (see :func:`train`).
    """
    name = config.baseline
    if name == "none":
        return None
    returns = batch.returns(config.gamma)
    if not config.reward_to_go:
        returns = np.where(batch.mask, returns[:, :1] if returns.shape[1] else 0.0, 0.0)
    if name == "mean":
        return batch_mean_baseline(returns, batch.mask)
    if name == "mean-overall":
        return overall_mean_baseline(returns, batch.mask)
    if name == "rloo":
        if config.reward_to_go:
            return rloo_baseline(returns, batch.mask, config.group_size)
        first = returns[:, 0] if returns.shape[1] else np.zeros(batch.n)
        advantages = rloo_group_advantages(first, config.group_size)  # the language-model form on G_0
        return np.where(batch.mask, (first - advantages)[:, None], 0.0)
    if value_baseline is None:  # "learned" is the only name left
        raise ValueError("the 'learned' baseline needs a StateValueBaseline to read")
    return value_baseline(batch.states[:, :-1], batch.mask)


def baseline_targets(config: TrainerConfig, batch: TrajectoryBatch) -> np.ndarray:
    """The returns a learned baseline regresses on: :math:`G_t` (reward-to-go) or :math:`G_0`, shape (N, T)."""
    returns = batch.returns(config.gamma)
    if not config.reward_to_go and returns.shape[1]:
        returns = np.where(batch.mask, returns[:, :1], 0.0)
    return returns


# ------------------------------------------------------------------ training
@contextlib.contextmanager
def torch_single_thread():
    """Run torch on one thread inside the block, then restore the previous setting.

    The trainers' tensors are tiny (an (S, A) table, a 32-unit layer): splitting
    them across threads costs more in synchronisation than it saves, and on a
    busy 2-core machine OpenMP's waiting made one update 10x slower in our
    measurements.  The setting is process-wide, so it is put back on exit.
    """
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


Sampler = Callable[[np.ndarray, int, np.random.Generator], TrajectoryBatch]


def show_progress(progress: bool | None) -> bool:
    """Whether to draw a progress bar: ``progress``, or when unset, whether stderr is a terminal."""
    if progress is None:
        return bool(getattr(sys.stderr, "isatty", lambda: False)())
    return bool(progress)


def progress_bar(progress: bool | None, iterable=None, **kwargs):
    """A tqdm bar, shown per :func:`show_progress`.

    ``tqdm.auto`` (the notebook widget) is imported only when the bar is shown:
    importing it in a kernel without ipywidgets prints a warning even for a
    disabled bar.
    """
    if show_progress(progress):
        from tqdm.auto import tqdm
    else:
        from tqdm import tqdm
    return tqdm(iterable, disable=not show_progress(progress), **kwargs)


def new_policy(world: Any, config: TrainerConfig) -> PolicyModel:
    """The fresh policy model ``config.model`` names, initialised from ``config.seed``."""
    if config.model == "tabular":
        return TabularSoftmaxPolicy(world, seed=config.seed)
    return PolicyNetwork(world, hidden_sizes=config.hidden_sizes, activation=config.activation, seed=config.seed)


def train(
    world: Any,
    config: TrainerConfig | None = None,
    *,
    policy: PolicyModel | None = None,
    sampler: Sampler | None = None,
    **overrides: Any,
) -> TrainingResult:
    r"""Train a softmax policy with batched REINFORCE.

    Parameters
    ----------
    world : GridWorld, TabularMDP or str
        Where to train; a name from :func:`resolve_world` also works
        (``"figure1"``, ``"figure1-slippery"``, ``"maze"``, ``"FrozenLake-v1"``, ``"CliffWalking-v1"``).
    config : TrainerConfig, optional
        The settings; keyword ``overrides`` replace single fields
        (``train("figure1", num_updates=100, baseline="rloo")``).
    policy : PolicyModel, optional
        Start from this model (it is trained in place); default a fresh one
        from ``config.model`` and ``config.seed``.
    sampler : callable, optional
        ``sampler(table, n, rng) -> TrajectoryBatch`` draws the episodes of one
        update from the (S, A) policy table; default
        :func:`~reinforce_edu.envs.rollout_batch` on the world's MDP with
        ``horizon=config.max_steps``.  :mod:`reinforce_edu.gym_training` passes
        one that steps a Gymnasium vector environment.

    Returns
    -------
    TrainingResult
        With the trained policy, its exact score and the optimum.

    Raises
    ------
    ValueError
        For bad settings, and when the policy's probabilities stop being
        finite (the message names the update and what to try).
    """
    config = make_config(config, **overrides)
    world, mdp = resolve_world(world)
    with torch_single_thread():
        return _train(world, mdp, config, policy, sampler)


def _train(world: Any, mdp: TabularMDP, config: TrainerConfig, policy: PolicyModel | None, sampler: Sampler | None) -> TrainingResult:
    """The body of :func:`train` (arguments already checked)."""
    policy = new_policy(world, config) if policy is None else policy
    if not isinstance(policy, PolicyModel):
        raise TypeError(f"policy must be a PolicyModel (TabularSoftmaxPolicy or PolicyNetwork), got {type(policy).__name__}")
    if (policy.n_states, policy.n_actions) != (mdp.n_states, mdp.n_actions):
        raise ValueError(
            f"the policy has (S, A) = ({policy.n_states}, {policy.n_actions}) but the world has "
            f"({mdp.n_states}, {mdp.n_actions})"
        )
    if sampler is None:
        def sampler(table: np.ndarray, n: int, rng: np.random.Generator) -> TrajectoryBatch:
            return rollout_batch(mdp, table, n, seed=rng, horizon=config.max_steps)

    scorer = Scorer(mdp, config.gamma)
    optimizer = torch.optim.Adam(policy.parameters(), lr=config.learning_rate)
    rng = np.random.default_rng(config.seed)
    value_baseline = StateValueBaseline(mdp.n_states, config.value_learning_rate) if config.baseline == "learned" else None
    recorder = _Recorder(config.record_tables)
    all_states = torch.arange(mdp.n_states)
    clip = float("inf") if config.max_grad_norm is None else float(config.max_grad_norm)
    episodes = steps = 0
    start = time.perf_counter()
    bar = progress_bar(config.progress, total=config.num_updates, desc="REINFORCE", unit="update", leave=False)
    for update in range(config.num_updates):
        seconds = time.perf_counter() - start
        # 1. log pi(a|s) for every state at once; its exponential is the table the sampler takes.
        log_table = policy.log_probs(all_states)
        table = log_table.detach().exp().numpy()
        check_finite_policy(table, update, config)
        exact = discounted_exact = float("nan")
        if update % config.evaluate_every == 0:
            exact, discounted_exact = scorer.score(table)
            if config.stop_within is not None and relative_gap(exact, scorer.optimal_return) <= config.stop_within:
                break
        # 2. N episodes in lockstep.
        batch = sampler(table, config.episodes_per_update, rng)
        # 3. The baseline b_t of every step (the learned one is read before it sees this batch).
        baseline = batch_baseline(config, batch, value_baseline)
        if value_baseline is not None:
            value_baseline.fit(batch.states[:, :-1], baseline_targets(config, batch), batch.mask)  # after use
        # 4. The loss: -(1/N) sum_i sum_t w_t Psi_t log pi(a_t|s_t), minus the entropy bonus.
        mask_t = torch.as_tensor(batch.mask)
        visited = torch.as_tensor(batch.states[:, :-1])
        log_probs = log_table[visited, torch.as_tensor(batch.actions)]  # log pi(a_t|s_t), (N, T)
        loss = reinforce_loss(log_probs, batch.rewards, batch.mask, config.gamma, config.reward_to_go, baseline,
                              config.gamma_t, config.normalize)
        entropy_per_state = -(log_table.exp() * log_table).sum(dim=1)  # H(pi(.|s)), (S,)
        n_steps = max(int(batch.mask.sum()), 1)
        mean_entropy = torch.where(mask_t, entropy_per_state[visited], 0.0).sum() / n_steps
        if config.entropy_coef:  # -(c/N) sum_i sum_t H(pi(.|s_t)): scaled like the REINFORCE term
            loss = loss - config.entropy_coef * torch.where(mask_t, entropy_per_state[visited], 0.0).sum() / batch.n
        optimizer.zero_grad()
        loss.backward()
        grad_norm = float(torch.nn.utils.clip_grad_norm_(policy.parameters(), clip))
        if not (math.isfinite(grad_norm) and math.isfinite(loss.item())):
            raise ValueError(
                f"training diverged at update {update}: the loss is {loss.item()} and the gradient norm {grad_norm}. "
                f"Try a lower learning_rate (now {config.learning_rate:g}), gradient clipping (max_grad_norm=1.0), "
                "normalize=True, or a baseline"
            )
        optimizer.step()
        length = batch.rewards.shape[1]
        sampled = batch.rewards @ (mdp.gamma ** np.arange(length))  # G_0 of each episode, world discount
        recorder.add(
            table if config.record_tables else None,
            update=update, episodes=episodes, steps=steps, seconds=seconds, mean_return=float(sampled.mean()),
            exact_return=exact, exact_discounted_return=discounted_exact, grad_norm=grad_norm,
            entropy=mean_entropy.item(), loss=loss.item(),
        )
        episodes += batch.n
        steps += int(batch.mask.sum())
        bar.update(1)
        if update % 10 == 0 and math.isfinite(exact):
            bar.set_postfix(J=f"{exact:.3f}", optimum=f"{scorer.optimal_return:.3f}")
    bar.close()
    final_table = policy.table()
    check_finite_policy(final_table, len(recorder.rows["update"]), config)
    final, final_discounted = scorer.score(final_table)
    return TrainingResult(
        policy=policy, table=final_table, final_return=final, final_discounted_return=final_discounted,
        optimal_return=scorer.optimal_return, optimal_discounted_return=scorer.optimal_discounted_return,
        history=recorder.history((mdp.n_states, mdp.n_actions)), config=config, trainer="batched",
        seconds=time.perf_counter() - start, world=world,
    )
