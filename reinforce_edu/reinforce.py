r"""The notes' REINFORCE training loop, as the notes wrote it (chapter 11).

One trajectory per gradient step, Adam with learning rate :math:`10^{-3}`,
:math:`\gamma = 0.99`, the loss

.. math:: L(\theta) = -\sum_t G_t \log \pi_\theta(a_t \mid s_t),

returns computed backward, and the notes' ``PolicyNetwork``
(:class:`~reinforce_edu.policy_models.PolicyNetwork`).  The environment is a
:class:`~reinforce_edu.envs.TabularEnv` driven through the Gymnasium API
(``reset`` returns ``(state, info)``, ``step`` returns ``(state, reward,
terminated, truncated, info)``), truncated after ``max_steps`` steps so an
episode can never run forever.

:func:`train_notes_loop` is meant to be read: its body follows the notes' code
line for line (steps 1 to 4), in the project's names.  Everything the notes'
loop does not do -- recording a history, scoring the policy exactly every few
episodes, stopping early, noticing divergence -- is delegated to
:class:`NotesLoopLog` (with the run records of :mod:`reinforce_edu.runs`), so the
loop stays the notes' loop.  Its settings are one :class:`NotesLoopConfig`.  Two small changes,
neither of which changes a number: sampling runs under ``torch.no_grad()`` (the
notes build a gradient graph for the sampled action and throw it away), and
randomness comes from seeds passed in (a ``torch.Generator`` for the actions,
``env.reset(seed=...)`` for the environment), so a run is reproducible.

How long it takes.  Measured on the Figure 1 world with the defaults
(``evaluate_every=50``, so counts are multiples of 50; ``benchmarks/bench_reinforce.py``
reproduces seed 0): the exact expected return comes within 1% of the optimum
:math:`J^* = 2` after 6,700 episodes for seed 0 (:data:`FIGURE1_EPISODES_TO_1_PERCENT`
rounds it up to 7,000, the number the tests train for).  Over seeds 0-9, nine
seeds get there within the notes' 10,000 episodes (5,000 to 9,450 episodes,
median 6,700); seed 7 instead settles on the +4 terminal, the exploration trap
of the notes' section 8 (:math:`J = 1`).  On an idle 2-core machine seed 0
takes about 8 seconds (two to five times that when the machine is busy); the
batched trainer (:mod:`reinforce_edu.trainer`) gets there in a fraction of a
second.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .extras import require

try:
    import torch
except ModuleNotFoundError:  # the torch extra
    torch = require("torch", "torch")

from . import envs
from .policy_models import POLICY_KINDS, PolicyModel, TabularSoftmaxPolicy, make_policy
from .records import TrainingResult, episode_returns
from .runs import Run, check_model_fits, replace_fields
from .validation import check_choice, check_gamma, check_non_negative_int, check_positive_float, check_positive_int
from .worlds import resolve_world

#: Episodes within which the notes' loop comes within 1% of the optimum on the Figure 1 world with seed 0
#: (measured 6,700; see the module docstring).  The tests train for at most this many episodes.
FIGURE1_EPISODES_TO_1_PERCENT = 7_000


@dataclass(frozen=True)
class NotesLoopConfig:
    """Every setting of :func:`train_notes_loop`, one field each; the defaults are the notes'."""

    num_episodes: int = 10_000
    """Number of episodes, hence of gradient steps (the notes' 10,000). Positive."""

    learning_rate: float = 1e-3
    """Adam's step size (the notes' :math:`10^{-3}`). Finite and positive."""

    gamma: float = 0.99
    """Discount of the returns :math:`G_t` (the notes' 0.99), in [0, 1]."""

    seed: int = 0
    """Seeds the initial weights, the action draws and the environment."""

    max_steps: int = 100
    """The environment truncates an episode after this many steps. Positive."""

    model: str = "network"
    """The policy model when none is passed: ``"network"`` (the notes' ``PolicyNetwork``) or ``"tabular"``.
    When a model is passed, the kind of that model."""

    evaluate_every: int = 50
    """Score the policy exactly (:class:`~reinforce_edu.scoring.Scorer`) every this many episodes, for the
    learning curve. Positive."""

    stop_within: float | None = None
    """Stop at the first evaluation within this fraction of the optimum (e.g. 0.01); the notes' loop has no
    such test, so the default ``None`` never stops."""

    progress: bool | None = None
    """tqdm progress bar: ``True``, ``False``, or ``None`` for "when stderr is a terminal"."""

    time_limit: float | None = None
    """Stop after this many seconds of wall time (benchmarks use it as a budget); ``None``: no limit."""

    def __post_init__(self) -> None:
        check_positive_int(self.num_episodes, "num_episodes")
        check_positive_float(self.learning_rate, "learning_rate")
        check_gamma(self.gamma)
        check_positive_int(self.max_steps, "max_steps")
        check_choice(self.model, "model", POLICY_KINDS)
        check_positive_int(self.evaluate_every, "evaluate_every")
        if self.stop_within is not None and not (0 <= float(self.stop_within) < 1):
            raise ValueError(f"stop_within must lie in [0, 1) or be None, got {self.stop_within}")
        check_non_negative_int(self.seed, "seed")
        if self.time_limit is not None and not (float(self.time_limit) > 0):
            raise ValueError(f"time_limit must be a positive number of seconds or None, got {self.time_limit}")

    @property
    def num_updates(self) -> int:
        """One gradient step per episode: ``num_episodes``."""
        return self.num_episodes

    @property
    def episodes_per_update(self) -> int:
        """The notes' loop trains on one episode per update."""
        return 1


def notes_loop_config(config: NotesLoopConfig | None = None, **overrides: Any) -> NotesLoopConfig:
    """``config`` (default :class:`NotesLoopConfig`) with some fields replaced; unknown names are an error."""
    return replace_fields(NotesLoopConfig() if config is None else config, overrides, "option(s) of the notes' loop")


def train_notes_loop(
    world: Any = "figure1",
    config: NotesLoopConfig | None = None,
    *,
    policy: PolicyModel | None = None,
    **overrides: Any,
) -> TrainingResult:
    r"""REINFORCE exactly as the notes' loop: one trajectory, one Adam step, repeat.

    Equations ``eq-return`` and ``eq-reinforce-loss``.

    Parameters
    ----------
    world : GridWorld, TabularMDP or str
        Where to train (a name such as ``"figure1"`` works too).
    config : NotesLoopConfig, optional
        The settings (default the notes'); keyword ``overrides`` replace single fields
        (``train_notes_loop("figure1", num_episodes=3000, seed=0)``).
    policy : PolicyModel, optional
        Start from this model (trained in place); default ``make_policy(world, config.model, seed)``,
        the notes' ``PolicyNetwork(world, seed=seed)``.

    Returns
    -------
    TrainingResult
        ``trainer == "notes"``; the history has one row per episode.
    """
    config = notes_loop_config(config, **overrides)
    learning_rate, seed, max_steps = config.learning_rate, config.seed, config.max_steps
    gamma = config.gamma
    world, mdp = resolve_world(world)
    log = NotesLoopLog(world, mdp, config, policy)
    env = envs.TabularEnv(world, max_steps=max_steps)  # the Gymnasium API (gymnasium is optional)
    policy = make_policy(world, config.model, seed=seed) if policy is None else policy  # state -> action logits
    optimizer = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    generator = torch.Generator().manual_seed(seed)  # the randomness of the sampled actions

    with log.run:  # one torch thread (tiny tensors), the scorer, the recorder, the progress bar
        for episode in log.episodes(policy):  # stops early only if stop_within is set
            # 1. Roll out a trajectory
            states, actions, rewards = [], [], []
            state, _ = env.reset(seed=seed if episode == 0 else None)
            done = False
            while not done:
                with torch.no_grad():  # sampling needs no gradient
                    logits = policy(state)  # action logits for this state
                    probs = torch.softmax(logits, dim=-1)  # action probabilities
                action = torch.multinomial(probs, 1, generator=generator).item()  # sample an action
                next_state, reward, terminated, truncated, _ = env.step(action)
                done = terminated or truncated

                states.append(state)
                actions.append(action)
                rewards.append(reward)
                state = next_state

            # 2. Compute the returns G_t for each timestep, working backward: G_t = r_t + gamma G_{t+1}
            returns = []
            G = 0.0
            for r in reversed(rewards):
                G = r + gamma * G
                returns.insert(0, G)
            returns = torch.tensor(returns, dtype=torch.float64)

            # 3. Form the loss L = -sum_t G_t log pi(a_t | s_t) (optimizers minimise, so we negate J)
            loss = 0
            for s_t, a_t, G_t in zip(states, actions, returns):
                logits = policy(s_t)
                log_probs = torch.log_softmax(logits, dim=-1)
                loss = loss - G_t * log_probs[a_t]

            # 4. Update the parameters
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            log.record(episode, policy, states, rewards, loss)  # history; a clear error if training diverged
    return log.result(policy)


class NotesLoopLog:
    """The bookkeeping of :func:`train_notes_loop`, kept out of the loop so the loop reads like the notes.

    Checks the policy, yields episode numbers (with a progress bar), scores
    the policy exactly every ``evaluate_every`` episodes, records one history
    row per episode, stops early when asked, and turns a diverged policy into a
    ``ValueError`` that names the episode.

    Parameters
    ----------
    world : GridWorld, TabularMDP or GymnasiumGrid
    mdp : TabularMDP
        ``world``'s MDP.
    config : NotesLoopConfig
    policy : PolicyModel or None
        The model passed to :func:`train_notes_loop`; its kind becomes ``config.model``.
    """

    def __init__(self, world: Any, mdp, config: NotesLoopConfig, policy: PolicyModel | None = None):
        if policy is not None:
            check_model_fits(policy, mdp)
            kind = "tabular" if isinstance(policy, TabularSoftmaxPolicy) else "network"
            config = dataclasses.replace(config, model=kind)
        self.config = config
        self.num_episodes = config.num_episodes
        self.time_limit = None if config.time_limit is None else float(config.time_limit)
        self.world, self.mdp = world, mdp
        self.run = Run(world, mdp, config, "notes", total=config.num_episodes, what="episode", desc="notes' loop")
        self.score_gamma = mdp.gamma
        self.steps = 0
        self.exact = (float("nan"), float("nan"))
        self.table: np.ndarray | None = None
        self.row_seconds = 0.0

    def episodes(self, policy: PolicyModel):
        """Episode numbers ``0, 1, ...``; scores the policy before each evaluated episode."""
        config, run = self.config, self.run
        for episode in range(self.num_episodes):
            self.row_seconds = run.seconds
            if self.time_limit is not None and self.row_seconds > self.time_limit:
                break
            self.exact, self.table = (float("nan"), float("nan")), None
            if episode % config.evaluate_every == 0:
                self.table = policy.table()
                run.check(self.table, episode)
                self.exact = run.score(self.table)
                if run.reached(self.exact[0]):
                    break
            yield episode
            run.bar.update(1)

    def record(self, episode: int, policy: PolicyModel, states: list, rewards: list, loss: torch.Tensor) -> None:
        """One history row for the episode just used; raises ``ValueError`` if the step diverged."""
        squares = [float((p.grad ** 2).sum()) for p in policy.parameters() if p.grad is not None]
        grad_norm = math.sqrt(sum(squares))
        loss_value = float(loss.detach()) if isinstance(loss, torch.Tensor) else float(loss)
        finite_parameters = all(bool(torch.isfinite(p).all()) for p in policy.parameters())
        if not (math.isfinite(grad_norm) and math.isfinite(loss_value) and finite_parameters):
            raise ValueError(
                f"training diverged at episode {episode}: loss {loss_value}, gradient norm {grad_norm}, "
                f"parameters finite: {finite_parameters}. Try a lower learning_rate (now "
                f"{self.config.learning_rate:g}), gradient clipping, or normalised returns (the batched trainer "
                "has max_grad_norm= and normalize=)"
            )
        with torch.no_grad():
            entropy = float(policy.entropy(np.asarray(states, dtype=np.int64)).mean())
        sampled = float(episode_returns(rewards, self.score_gamma))  # G_0, world discount
        self.run.recorder.add(
            self.table, update=episode, episodes=episode, steps=self.steps, seconds=self.row_seconds,
            mean_return=sampled, exact_return=self.exact[0], exact_discounted_return=self.exact[1],
            grad_norm=grad_norm, entropy=entropy, loss=loss_value,
        )
        self.steps += len(rewards)

    def result(self, policy: PolicyModel) -> TrainingResult:
        """The :class:`~reinforce_edu.records.TrainingResult` of the run: the final policy scored exactly."""
        return self.run.finish(policy)
