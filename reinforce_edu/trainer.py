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
2. :func:`~reinforce_edu.sampling.rollout_batch` samples ``N`` episodes from that
   table in lockstep (a numpy loop over time only);
3. the returns :math:`R_t` are computed once, and the baseline and the weights
   from them (:mod:`reinforce_edu.loss`), numpy arrays of shape (N, T);
4. ``log_probs[i, t]`` is gathered from the (S, A) tensor, the loss formed and
   differentiated, and Adam takes one step.

Scoring.  Every policy the trainer produces is a table, so it is scored
*exactly* (:class:`~reinforce_edu.scoring.Scorer`, through
:func:`~reinforce_edu.values.policy_evaluation`): no sampling noise
in "how good is it".  Two numbers are kept: :math:`J` with the world's own
discount (``gamma = 1`` for the notes' world, where the optimum is
:math:`J^* = 2`, the return of a shortest path to +5) and :math:`J_\gamma` with
the training discount (``gamma = 0.99`` by default, optimum
:math:`5\gamma^3 - 1 - \gamma - \gamma^2 = 1.8814`).  Both are in the history;
"within 1% of the optimum" means :math:`(J^* - J) / |J^*| \le 0.01`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .extras import require

try:
    import torch
except ModuleNotFoundError:  # the torch extra
    torch = require("torch", "torch")

from .baselines import StateValueBaseline
from .loss import EstimatorOptions, batch_weights, weighted_loss
from .policy_models import ACTIVATIONS, POLICY_KINDS, PolicyModel, make_policy
from .records import TrainingResult, episode_returns
from .runs import Run, check_model_fits, replace_fields
from .sampling import rollout_batch
from .trajectories import TrajectoryBatch
from .validation import (
    check_choice,
    check_gamma,
    check_int_at_least,
    check_non_negative_int,
    check_positive_float,
    check_positive_int,
)
from .worlds import resolve_world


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
    """Weight :math:`c \\ge 0` of the entropy bonus :math:`\\frac{c}{N} \\sum_i \\sum_t H(\\pi(\\cdot|s_t))`,
    summed over time and averaged over episodes like the REINFORCE term."""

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
        check_positive_int(self.num_updates, "num_updates")
        check_positive_int(self.episodes_per_update, "episodes_per_update")
        check_positive_float(self.learning_rate, "learning_rate")
        check_gamma(self.gamma)
        check_positive_int(self.max_steps, "max_steps")
        check_positive_int(self.evaluate_every, "evaluate_every")
        check_choice(self.model, "model", POLICY_KINDS)
        check_choice(self.activation, "activation", sorted(ACTIVATIONS))
        self.estimator_options  # the estimator's own rules: gamma, the baseline's name, the group size
        if self.baseline == "rloo":
            size = self.episodes_per_update if self.group_size is None else self.group_size
            check_int_at_least(size, "group_size", 2, "the rloo baseline needs groups of at least 2 episodes")
            if self.episodes_per_update % size:
                raise ValueError(
                    f"episodes_per_update ({self.episodes_per_update}) must be a multiple of group_size ({size})"
                )
        check_positive_float(self.value_learning_rate, "value_learning_rate")
        if self.value_learning_rate > 1:
            raise ValueError(f"value_learning_rate must lie in (0, 1], got {self.value_learning_rate}")
        if not (math.isfinite(float(self.entropy_coef)) and self.entropy_coef >= 0):
            raise ValueError(f"entropy_coef must be a finite non-negative number, got {self.entropy_coef}")
        if self.max_grad_norm is not None:
            check_positive_float(self.max_grad_norm, "max_grad_norm")
        if self.stop_within is not None and not (0 <= float(self.stop_within) < 1):
            raise ValueError(f"stop_within must lie in [0, 1) or be None, got {self.stop_within}")
        check_non_negative_int(self.seed, "seed")
        object.__setattr__(self, "hidden_sizes", tuple(int(h) for h in self.hidden_sizes))

    @property
    def estimator_options(self) -> EstimatorOptions:
        """The estimator's choices among these settings (:class:`reinforce_edu.loss.EstimatorOptions`), which the
        loss takes."""
        return EstimatorOptions(self.gamma, self.reward_to_go, self.baseline, self.group_size, self.gamma_t,
                                self.normalize)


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
    return replace_fields(TrainerConfig() if config is None else config, overrides, "trainer option(s)")


# ------------------------------------------------------------------ training
#: ``sampler(policy, n, rng) -> TrajectoryBatch``: the episodes of one update from the (S, A) policy table.
Sampler = Callable[[np.ndarray, int, np.random.Generator], TrajectoryBatch]


def new_policy(world: Any, config: TrainerConfig) -> PolicyModel:
    """The fresh policy model ``config.model`` names, initialised from ``config.seed`` (:func:`make_policy`)."""
    if config.model == "tabular":
        return make_policy(world, "tabular", seed=config.seed)
    return make_policy(world, "network", seed=config.seed, hidden_sizes=config.hidden_sizes,
                       activation=config.activation)


def train(
    world: Any,
    config: TrainerConfig | None = None,
    *,
    policy: PolicyModel | None = None,
    sampler: Sampler | None = None,
    **overrides: Any,
) -> TrainingResult:
    r"""Train a softmax policy with batched REINFORCE.

    Equations ``eq-reinforce-loss`` and ``eq-policy-gradient``.

    Parameters
    ----------
    world : GridWorld, TabularMDP or str
        Where to train; a name from :data:`~reinforce_edu.worlds.WORLD_NAMES` also works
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
        :func:`~reinforce_edu.sampling.rollout_batch` on the world's MDP with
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
    world, mdp = resolve_world(world)  # converted once, at the door
    policy = check_model_fits(new_policy(world, config) if policy is None else policy, mdp)
    with Run(world, mdp, config, "batched", total=config.num_updates, record_tables=config.record_tables) as run:
        _train(run, config, policy, sampler)
        return run.finish(policy)


def _train(run: Run, config: TrainerConfig, policy: PolicyModel, sampler: Sampler | None) -> None:
    """The body of :func:`train` (arguments already checked): the updates, recorded in ``run``."""
    mdp = run.mdp
    if sampler is None:
        def sampler(table: np.ndarray, n: int, rng: np.random.Generator) -> TrajectoryBatch:
            return rollout_batch(mdp, table, n, seed=rng, horizon=config.max_steps)

    optimizer = torch.optim.Adam(policy.parameters(), lr=config.learning_rate)
    rng = np.random.default_rng(config.seed)
    learned = config.baseline == "learned"
    value_baseline = StateValueBaseline(mdp.n_states, config.value_learning_rate) if learned else None
    all_states = torch.arange(mdp.n_states)
    clip = float("inf") if config.max_grad_norm is None else float(config.max_grad_norm)
    episodes = steps = 0
    for update in range(config.num_updates):
        seconds = run.seconds
        # 1. log pi(a|s) for every state at once; its exponential is the table the sampler takes.
        log_table = policy.log_probs(all_states)
        table = log_table.detach().exp().numpy()
        run.check(table, update)
        exact = discounted_exact = float("nan")
        if update % config.evaluate_every == 0:
            exact, discounted_exact = run.score(table)
            if run.reached(exact):
                break
        # 2. N episodes in lockstep.
        batch = sampler(table, config.episodes_per_update, rng)
        # 3. R_t (G_t or G_0), once; the baseline b_t of every step (the learned one is read before it sees
        #    this batch, then fitted on R_t).
        #    The weights w_t Psi_t come from them (loss.batch_weights, with the config's estimator options).
        returns, weights = batch_weights(config.estimator_options, batch, value_baseline)
        if value_baseline is not None:
            value_baseline.fit(batch.states[:, :-1], returns, batch.mask)  # after use
        # 4. The loss: -(1/N) sum_i sum_t w_t Psi_t log pi(a_t|s_t), minus the entropy bonus.
        mask_t = torch.as_tensor(batch.mask)
        visited = torch.as_tensor(batch.states[:, :-1])
        log_probs = log_table[visited, torch.as_tensor(batch.actions)]  # log pi(a_t|s_t), (N, T)
        loss = weighted_loss(log_probs, weights, batch.mask)
        entropy_per_state = -(log_table.exp() * log_table).sum(dim=1)  # H(pi(.|s)), (S,)
        entropy_sum = torch.where(mask_t, entropy_per_state[visited], 0.0).sum()  # sum_i sum_t H(pi(.|s_t))
        mean_entropy = entropy_sum / max(int(batch.mask.sum()), 1)
        if config.entropy_coef:  # -(c/N) sum_i sum_t H(pi(.|s_t)): scaled like the REINFORCE term
            loss = loss - config.entropy_coef * entropy_sum / batch.n
        optimizer.zero_grad()
        loss.backward()
        grad_norm = float(torch.nn.utils.clip_grad_norm_(policy.parameters(), clip))
        if not (math.isfinite(grad_norm) and math.isfinite(loss.item())):
            raise ValueError(
                f"training diverged at update {update}: the loss is {loss.item()} and the gradient norm "
                f"{grad_norm}. Try a lower learning_rate (now {config.learning_rate:g}), gradient clipping "
                "(max_grad_norm=1.0), normalize=True, or a baseline"
            )
        optimizer.step()
        sampled = episode_returns(batch.rewards, mdp.gamma)  # G_0 of each episode, world discount
        run.recorder.add(
            table if config.record_tables else None,
            update=update, episodes=episodes, steps=steps, seconds=seconds, mean_return=float(sampled.mean()),
            exact_return=exact, exact_discounted_return=discounted_exact, grad_norm=grad_norm,
            entropy=mean_entropy.item(), loss=loss.item(),
        )
        episodes += batch.n
        steps += int(batch.mask.sum())
        run.bar.update(1)
