r"""What a training run records and how it is scored: shared by every trainer.

The notes' loop (:mod:`reinforce_edu.reinforce`), the batched trainer
(:mod:`reinforce_edu.trainer`) and the Gymnasium trainer all produce the same
record:

* a :class:`TrainingHistory`, one row per update (for the notes' loop, per
  episode), collected by a :class:`Recorder`;
* a :class:`TrainingResult`, the trained model, its policy table and its
  *exact* score.

Scoring.  Every policy a trainer produces is a table ``policy[s, a]``, so the
:class:`Scorer` scores it exactly with :func:`~reinforce_edu.values.policy_evaluation`
(:math:`J = \rho_0^\top V^\pi`, equation ``eq-expected-return``): no sampling noise in
"how good is it".  Two numbers are kept: :math:`J` with the world's own discount
(``gamma = 1`` for the notes' world, where the optimum is :math:`J^* = 2`) and
:math:`J_\gamma` with the training discount.  "Within 1% of the optimum" means
:func:`relative_gap` :math:`(J^* - J) / |J^*| \le 0.01`.

The rest is plumbing the trainers share: a clear error when a policy diverges
(:func:`check_finite_policy`), a progress bar (:func:`progress_bar`) and
single-threaded torch (:func:`torch_single_thread`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .extras import require

try:
    import torch
    from tqdm import tqdm
except ModuleNotFoundError as missing:  # the torch extra (tqdm comes with it)
    require(missing.name, "torch")

from .mdp import TabularMDP
from .policy_models import PolicyModel, greedy_path
from .solvers import optimal_return
from .values import check_terminates, policy_evaluation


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


# ------------------------------------------------------------------- scoring
class Scorer:
    r"""Exact scores of tabular policies on one MDP, with the world's and the training discount.

    ``optimal_return`` and ``optimal_discounted_return`` come from value
    iteration (:func:`~reinforce_edu.solvers.optimal_return`); the score of a
    policy is :math:`J = \rho_0^\top V^\pi` (equation ``eq-expected-return``) with
    :math:`V^\pi` from :func:`~reinforce_edu.values.policy_evaluation` on the live states (the trainers
    score every update, so there is no reachability pass).  Everything runs on the sparse transition
    matrix, so a world too big for dense ``(S, A, S)`` arrays is scored too.

    With ``gamma = 1`` the score is NaN, not a number, when it cannot be trusted: when from some live state
    the policy can loop forever (the value is undefined), and, on a world of at most :attr:`CONDITION_LIMIT`
    states, when it almost never finishes, so that :math:`(I - P_\pi) V = r_\pi` is nearly singular
    (condition number above :attr:`MAX_CONDITION`).  On a bigger world the condition number is not
    computed (exactly it needs a dense SVD); only the first rule applies there.
    """

    #: Above this condition number of :math:`I - P_\pi` (``gamma = 1``) the solve is not trusted and J is NaN.
    MAX_CONDITION = 1e10
    #: The condition number is computed (exactly, from a dense SVD) on worlds of at most this many states.
    CONDITION_LIMIT = 500

    def __init__(self, mdp: TabularMDP, gamma: float):
        self.mdp = mdp
        self.gamma = float(gamma)
        self.discounted_mdp = mdp.with_gamma(gamma)
        self.optimal_return = optimal_return(mdp)
        self.optimal_discounted_return = optimal_return(self.discounted_mdp)
        self._live = np.flatnonzero(~mdp.terminal)

    def condition(self, policy: np.ndarray) -> float:
        r"""The condition number (2-norm) of :math:`I - P_\pi` between the live states.

        From :meth:`~reinforce_edu.mdp.TabularMDP.policy_matrix`, made dense: only for worlds of at most
        :attr:`CONDITION_LIMIT` states.
        """
        if self.mdp.n_states > self.CONDITION_LIMIT:
            raise ValueError(f"the condition number needs a dense SVD: at most {self.CONDITION_LIMIT} states, "
                             f"got {self.mdp.n_states}")
        transition_pi = self.mdp.policy_matrix(policy).toarray()[np.ix_(self._live, self._live)]  # P_pi, (L, L)
        return float(np.linalg.cond(np.eye(len(self._live)) - transition_pi))

    def _exact(self, policy: np.ndarray, mdp: TabularMDP) -> float:
        r"""Exact :math:`J = \rho_0^\top V^\pi` on the live states, or NaN when it is not trustworthy (see
        :class:`Scorer`)."""
        try:
            if mdp.gamma == 1.0 and mdp.n_states <= self.CONDITION_LIMIT:
                if self.condition(policy) > self.MAX_CONDITION:  # almost never ends (or never: infinite)
                    return float("nan")
            elif mdp.gamma == 1.0:  # a big world: only a policy that can loop forever is caught
                check_terminates(mdp, policy, "scoring with gamma = 1", self._live)
            values = policy_evaluation(mdp, policy, states=self._live)  # checked above: no reachability pass
        except (ValueError, RuntimeError, np.linalg.LinAlgError):  # a policy that loops forever; a singular system
            return float("nan")
        return float(mdp.initial @ values)

    def score(self, policy: np.ndarray) -> tuple[float, float]:
        """``(J, J_gamma)`` of a policy table: the exact expected return with each discount.

        Equations ``eq-expected-return`` and ``eq-v-def``.
        """
        return self._exact(policy, self.mdp), self._exact(policy, self.discounted_mdp)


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
    config : TrainerConfig or NotesLoopConfig
        The settings (:class:`~reinforce_edu.trainer.TrainerConfig`, or for the notes' loop
        :class:`~reinforce_edu.reinforce.NotesLoopConfig`: one episode per update).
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


# ------------------------------------------------------------------ plumbing
def replace_fields(config: Any, overrides: dict[str, Any], what: str) -> Any:
    """``config`` (a frozen dataclass) with the fields named in ``overrides`` replaced; ``config`` itself when
    there are none.

    Raises
    ------
    TypeError
        A name is not a field: "unknown ``what`` [...]; valid options are [...]", e.g. ``what`` =
        ``"trainer option(s)"``.
    """
    names = [f.name for f in dataclasses.fields(config)]
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise TypeError(f"unknown {what} {unknown}; valid options are {names}")
    return dataclasses.replace(config, **overrides) if overrides else config


def finish_run(
    policy: PolicyModel, scorer: Scorer, recorder: Recorder, config: Any, trainer: str, start: float, world: Any,
    what: str = "update",
) -> TrainingResult:
    """The :class:`TrainingResult` of a run that began at ``start`` (``time.perf_counter()``): the final
    policy table checked (:func:`check_finite_policy`, ``what`` = ``"update"`` or ``"episode"``) and scored
    exactly, the optima, and the recorded history."""
    table = policy.table()
    check_finite_policy(table, len(recorder), config.learning_rate, what=what)
    final, final_discounted = scorer.score(table)
    return TrainingResult(
        policy=policy, table=table, final_return=final, final_discounted_return=final_discounted,
        optimal_return=scorer.optimal_return, optimal_discounted_return=scorer.optimal_discounted_return,
        history=recorder.history((scorer.mdp.n_states, scorer.mdp.n_actions)), config=config, trainer=trainer,
        seconds=time.perf_counter() - start, world=world,
    )


def check_finite_policy(policy: np.ndarray, update: int, learning_rate: float | None = None,
                        what: str = "update") -> None:
    """Raise a ``ValueError`` naming the update when the policy's probabilities are not finite.

    Without this check a diverged policy fails deep inside torch (``multinomial``)
    or numpy with a message that says nothing about training.

    Parameters
    ----------
    policy : ndarray, shape (S, A)
    update : int
        The update (or episode) that produced it.
    learning_rate : float, optional
        Quoted in the message.
    what : str
        ``"update"`` or ``"episode"``.
    """
    bad = ~np.isfinite(policy)
    if bad.any():
        s, a = (int(i) for i in np.argwhere(bad)[0])
        rate = f" (now {learning_rate:g})" if learning_rate is not None else ""
        raise ValueError(
            f"training diverged at {what} {update} (after {update} gradient steps): the policy's probabilities are "
            f"not finite (pi(a={a} | s={s}) = {policy[s, a]}). Try a lower learning_rate{rate}, gradient clipping "
            "(max_grad_norm=1.0), normalize=True, or a baseline"
        )


def check_model_fits(model: Any, mdp: TabularMDP) -> PolicyModel:
    """``model`` if it is a :class:`PolicyModel` with the world's (S, A), else a ``TypeError``/``ValueError``."""
    if not isinstance(model, PolicyModel):
        raise TypeError(
            f"policy must be a PolicyModel (TabularSoftmaxPolicy or PolicyNetwork), got {type(model).__name__}"
        )
    if (model.n_states, model.n_actions) != (mdp.n_states, mdp.n_actions):
        raise ValueError(
            f"the policy has (S, A) = ({model.n_states}, {model.n_actions}) but the world has "
            f"({mdp.n_states}, {mdp.n_actions})"
        )
    return model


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


def show_progress(progress: bool | None) -> bool:
    """Whether to draw a progress bar: ``progress``, or when unset, whether stderr is a terminal."""
    if progress is None:
        return bool(getattr(sys.stderr, "isatty", lambda: False)())
    return bool(progress)


def progress_bar(progress: bool | None, iterable=None, **kwargs):
    """A tqdm bar, shown per :func:`show_progress` (a disabled plain ``tqdm`` otherwise)."""
    if show_progress(progress):
        # imported only when shown: in a kernel without ipywidgets importing tqdm.auto prints a warning
        from tqdm.auto import tqdm as shown_bar

        return shown_bar(iterable, disable=False, **kwargs)
    return tqdm(iterable, disable=True, **kwargs)
