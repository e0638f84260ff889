r"""What a training run records, with no torch: the per-update :class:`TrainingHistory`, the :class:`Recorder`
that collects it, and the :class:`TrainingResult` every trainer returns.

The notes' loop (:mod:`reinforce_edu.reinforce`), the batched trainer (:mod:`reinforce_edu.trainer`) and the
Gymnasium trainer all produce these records; the plotting code (:mod:`reinforce_edu.plotting.training`) reads
them without importing torch.  "Within 1% of the optimum" means :func:`~reinforce_edu.scoring.relative_gap`
:math:`(J^* - J) / |J^*| \le 0.01`, with :math:`J` scored exactly (:class:`~reinforce_edu.scoring.Scorer`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .scoring import relative_gap


@dataclass(frozen=True, eq=False)
class TrainingHistory:
    """Per-update figures of a run: row ``k`` describes the policy :math:`\\pi_{\\theta_k}` after ``k`` updates.

    Every array has one entry per update ``k = 0 .. U - 1``, ``U`` the number of updates (for the notes'
    loop, one per episode).  Row ``k`` is about the policy that sampled the
    ``k``-th batch, *before* the ``k``-th gradient step, so ``mean_return[k]``
    is an unbiased estimate of ``exact_return[k]`` (up to truncation at
    ``max_steps``).  The final policy is scored in :class:`TrainingResult`.

    Attributes
    ----------
    update : ndarray of int, shape (U,)
        ``k``.
    episodes : ndarray of int, shape (U,)
        Episodes trained on before row ``k``'s policy (``k * N``).
    steps : ndarray of int, shape (U,)
        Environment steps sampled before row ``k``'s policy.
    seconds : ndarray, shape (U,)
        Wall time since the start of training when row ``k`` began.
    mean_return : ndarray, shape (U,)
        Mean sampled return :math:`G_0` of the batch (world discount).
    exact_return : ndarray, shape (U,)
        Exact :math:`J(\\pi_{\\theta_k})` with the world's discount; NaN where not evaluated.
    exact_discounted_return : ndarray, shape (U,)
        Exact :math:`J_\\gamma(\\pi_{\\theta_k})` with the training discount; NaN where not evaluated.
    grad_norm : ndarray, shape (U,)
        Euclidean norm of the loss gradient of the ``k``-th step (before clipping).
    entropy : ndarray, shape (U,)
        Mean entropy of :math:`\\pi_{\\theta_k}(\\cdot \\mid s_t)` over the batch's steps (nats).
    loss : ndarray, shape (U,)
        The loss that was differentiated.
    tables : ndarray, shape (U, S, A), or None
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
        """``probabilities[k, a]`` :math:`= \\pi_{\\theta_k}(a \\mid s)` for one state, shape (U, A)."""
        if self.tables is None:
            raise ValueError("this history has no policy tables; train with record_tables=True")
        if not 0 <= int(state) < self.tables.shape[1]:
            raise ValueError(f"state must be in [0, {self.tables.shape[1]}), got {state}")
        return self.tables[:, int(state), :]


#: The columns of a :class:`TrainingHistory` (every field but ``tables``), in order.
HISTORY_COLUMNS = (
    "update", "episodes", "steps", "seconds", "mean_return", "exact_return", "exact_discounted_return",
    "grad_norm", "entropy", "loss",
)


class Recorder:
    """Collects the rows of a :class:`TrainingHistory`, one :meth:`add` per update.

    Parameters
    ----------
    record_tables : bool
        Keep the (S, A) policy table of each row (``None`` rows become NaN tables).
    """

    def __init__(self, record_tables: bool):
        self.rows: dict[str, list] = {name: [] for name in HISTORY_COLUMNS}
        self.tables: list[np.ndarray | None] | None = [] if record_tables else None

    def __len__(self) -> int:
        return len(self.rows["update"])

    def add(self, table: np.ndarray | None, **values: Any) -> None:
        """One row: every column of :data:`HISTORY_COLUMNS` by name, and the policy table (or None)."""
        for name, value in values.items():
            self.rows[name].append(value)
        if self.tables is not None:
            self.tables.append(table)

    def history(self, shape: tuple[int, int]) -> TrainingHistory:
        """The rows so far as a :class:`TrainingHistory`; ``shape`` is (S, A) of the tables."""
        arrays = {name: np.asarray(values) for name, values in self.rows.items()}
        for name in ("update", "episodes", "steps"):
            arrays[name] = arrays[name].astype(np.int64)
        tables = None
        if self.tables is not None:
            blank = np.full(shape, np.nan)
            rows = [blank if t is None else t for t in self.tables]
            tables = np.stack(rows) if rows else np.zeros((0,) + shape)
        return TrainingHistory(**arrays, tables=tables)


def episode_returns(rewards: Any, gamma: float) -> np.ndarray:
    r"""The sampled return :math:`G_0 = \sum_t \gamma^t r_t` of each episode (equation ``eq-return``).

    Parameters
    ----------
    rewards : array_like, shape (..., T)
        ``rewards[..., t]``, zero on padding.
    gamma : float

    Returns
    -------
    ndarray, shape (...)
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    return rewards @ (gamma ** np.arange(rewards.shape[-1]))


@dataclass(frozen=True, eq=False)
class TrainingResult:
    r"""What a training run returns: the trained model, its policy, its exact score, and the history.

    Attributes
    ----------
    model : PolicyModel
        The trained policy model (torch).
    policy : ndarray, shape (S, A)
        ``model.table()``: the trained policy :math:`\pi(a \mid s)` as the array the exact solvers take.
    final_return, final_discounted_return : float
        Exact :math:`J` of the trained policy with the world's and the training discount.
    optimal_return, optimal_discounted_return : float
        The optima :math:`J^*` from value iteration, same two discounts.
    history : TrainingHistory
    config : TrainerConfig or NotesLoopConfig
        The settings (:class:`~reinforce_edu.trainer.TrainerConfig`, or for the notes' loop
        :class:`~reinforce_edu.reinforce.NotesLoopConfig`: one episode per update).
    trainer : str
        ``"batched"`` or ``"notes"``.
    seconds : float
        Wall time of the run.
    world : GridWorld or TabularMDP
    """

    model: Any
    policy: np.ndarray
    final_return: float
    final_discounted_return: float
    optimal_return: float
    optimal_discounted_return: float
    history: TrainingHistory
    config: Any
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
        from .policy_models import greedy_path  # torch; a result exists only where a trainer (and torch) ran

        return greedy_path(self.world, self.policy)

    def summary(self) -> str:
        """Two lines: the exact return against the optimum, with both discounts."""
        gamma = self.config.gamma
        return (
            f"exact expected return J = {self.final_return:.4f}   optimum J* = {self.optimal_return:.4f}   "
            f"(gap {100 * self.gap:.2f}%)\n"
            f"with the training discount gamma = {gamma:g}: J = {self.final_discounted_return:.4f}   "
            f"optimum = {self.optimal_discounted_return:.4f}   (gap {100 * self.discounted_gap:.2f}%)"
        )
