r"""The machinery a training run shares with every other: :class:`Run`.

A :class:`Run` is entered once per training run (``with Run(...) as run:``).  It runs torch on one thread, holds
the exact :class:`~reinforce_edu.scoring.Scorer`, the :class:`~reinforce_edu.records.Recorder`, the clock and
the progress bar, turns a diverged policy into a clear error (:func:`check_finite_policy`), and
:meth:`Run.finish` returns the :class:`~reinforce_edu.records.TrainingResult`.  The records and the scoring
live in :mod:`reinforce_edu.records` and :mod:`reinforce_edu.scoring` (no torch); this module is the torch and
tqdm side.
"""

from __future__ import annotations

import contextlib
import dataclasses
import sys
import time
from typing import Any

import numpy as np

from .extras import require

try:
    import torch
    from tqdm import tqdm
except ModuleNotFoundError as missing:  # the torch extra (tqdm comes with it)
    require(missing.name, "torch")

from .mdp import TabularMDP
from .policy_models import PolicyModel
from .records import Recorder, TrainingResult
from .scoring import Scorer, relative_gap


class Run:
    """One training run: one torch thread, the exact scorer, the recorder, the clock, the progress bar.

    Parameters
    ----------
    world, mdp
        The world as given and its MDP (converted once, at the trainer's door).
    config : TrainerConfig or NotesLoopConfig
        Read for ``gamma`` (the scorer's training discount), ``learning_rate`` (quoted when training diverges),
        ``stop_within`` and ``progress``.
    trainer : str
        ``"batched"`` or ``"notes"``.
    total : int
        Rows the progress bar counts (updates or episodes).
    what : str
        ``"update"`` or ``"episode"``: what a row is, in the messages and on the bar.
    record_tables : bool
        Keep the policy table of every row.
    desc : str
        The progress bar's label.
    """

    def __init__(self, world: Any, mdp: TabularMDP, config: Any, trainer: str, *, total: int, what: str = "update",
                 record_tables: bool = True, desc: str = "REINFORCE"):
        self.world, self.mdp, self.config, self.trainer, self.what = world, mdp, config, trainer, what
        self.scorer = Scorer(mdp, config.gamma)
        self.recorder = Recorder(record_tables)
        self.start = time.perf_counter()
        self.bar = progress_bar(config.progress, total=total, desc=desc, unit=what, leave=False)
        self._threads: int | None = None

    def __enter__(self) -> "Run":
        # The trainers' tensors are tiny: one thread is fastest (see torch_single_thread).
        self._threads = torch.get_num_threads()
        torch.set_num_threads(1)
        return self

    def __exit__(self, *exc_info) -> None:
        self.bar.close()
        torch.set_num_threads(self._threads)

    @property
    def seconds(self) -> float:
        """Wall time since the run began."""
        return time.perf_counter() - self.start

    def check(self, table: np.ndarray, row: int) -> None:
        """A ``ValueError`` naming the row when the policy's probabilities are not finite."""
        check_finite_policy(table, row, self.config.learning_rate, what=self.what)

    def score(self, table: np.ndarray) -> tuple[float, float]:
        """``(J, J_gamma)`` of a policy table, exactly (:meth:`~reinforce_edu.scoring.Scorer.score`), shown on
        the progress bar."""
        exact = self.scorer.score(table)
        self.bar.set_postfix(J=f"{exact[0]:.3f}", optimum=f"{self.scorer.optimal_return:.3f}")
        return exact

    def reached(self, exact: float) -> bool:
        """Whether ``config.stop_within`` is set and ``exact`` is within it of the optimum."""
        stop = self.config.stop_within
        return stop is not None and relative_gap(exact, self.scorer.optimal_return) <= stop

    def finish(self, model: PolicyModel, config: Any = None) -> TrainingResult:
        """The :class:`~reinforce_edu.records.TrainingResult`: the final policy checked, scored exactly, the
        optima and the recorded history (``config``: the settings to report, default the run's)."""
        policy = model.table()
        self.check(policy, len(self.recorder))
        final, final_discounted = self.scorer.score(policy)
        return TrainingResult(
            model=model, policy=policy, final_return=final, final_discounted_return=final_discounted,
            optimal_return=self.scorer.optimal_return, optimal_discounted_return=self.scorer.optimal_discounted_return,
            history=self.recorder.history((self.mdp.n_states, self.mdp.n_actions)),
            config=self.config if config is None else config, trainer=self.trainer, seconds=self.seconds,
            world=self.world,
        )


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
