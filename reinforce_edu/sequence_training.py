r"""Training a tiny language model with group estimators (REINFORCE, RLOO, GRPO) on a verifiable task.

Two policies over the prefix states of a :class:`~reinforce_edu.sequences.SequenceTask`:

* :class:`~reinforce_edu.policy_models.TabularSoftmaxPolicy` -- one logits row
  per prefix (a policy "over prefixes");
* :class:`TinyLanguageModel` -- an autoregressive model: an embedding of the
  prompt, embeddings of the tokens written so far (each with its position),
  summed and passed through a small MLP to next-token logits.  The log
  probability of an answer is the sum of its token log probabilities.

Both are :class:`~reinforce_edu.policy_models.PolicyModel`\ s indexed by the
task's prefix states, so ``model.table()`` is an (S, V) array that the exact
tools score: :func:`~reinforce_edu.objective.expected_return` of the task's
MDP is the exact expected reward.

One update (:func:`train_on_task`): for each prompt sample a group of
``group_size`` (:math:`K`) answers in lockstep (:func:`~reinforce_edu.sampling.rollout_batch`, one policy
evaluation per update), compute advantages with a group estimator, and take
an optimiser step on

.. math::

    L(\theta) = -\frac{1}{K} \sum_i A_i w_i \sum_t \log \pi_\theta(o_{i,t} \mid o_{i,<t})
    + \beta \frac{1}{K} \sum_i w_i \sum_t
      \mathrm{KL}\big(\pi_\theta(\cdot \mid o_{i,<t}) \,\|\, \pi_{\mathrm{ref}}(\cdot \mid o_{i,<t})\big),

whose negative gradient (without the KL term) is the update ``u`` of
:mod:`reinforce_edu.group_estimators` (equation ``eq-group-update``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .extras import require

try:
    import torch
    from torch import nn
except ModuleNotFoundError:  # the torch extra
    require("torch", "torch")

from .group_estimators import ESTIMATORS, answer_weights, get_estimator, group_advantages
from .loss import weighted_loss
from .mdp import TabularMDP
from .objective import expected_return
from .policy_models import DTYPE, PolicyModel, make_generator, make_policy
from .sampling import rollout_batch
from .sequences import SequenceTask
from .validation import check_choice, check_positive_float, check_positive_int


class TinyLanguageModel(PolicyModel):
    r"""A tiny autoregressive model: prompt and prefix embeddings, summed, then an MLP to next-token logits.

    .. math:: z_\theta(p, o_{<t}) = W_2 \tanh\Big(W_1 \big[e_p + \textstyle\sum_{k<t} E[o_k, k]\big] + b_1\Big) + b_2

    Parameters
    ----------
    task : SequenceTask
    embedding_size, hidden_size : int
    seed : int or torch.Generator
    """

    def __init__(
        self, task: SequenceTask, embedding_size: int = 16, hidden_size: int = 32,
        seed: int | torch.Generator | None = 0,
    ):
        super().__init__(task.n_states, task.n_actions)
        for name, value in (("embedding_size", embedding_size), ("hidden_size", hidden_size)):
            check_positive_int(value, name)
        generator = make_generator(seed)
        L, V = task.max_length, task.n_actions
        self.prompt_embedding = nn.Parameter(
            torch.randn(len(task.prompts), embedding_size, generator=generator, dtype=DTYPE) * 0.5
        )
        # token_embedding[k, v]: token v written at position k
        self.token_embedding = nn.Parameter(torch.randn(L, V, embedding_size, generator=generator, dtype=DTYPE) * 0.5)
        self.hidden = nn.Linear(embedding_size, hidden_size, dtype=DTYPE)
        self.out = nn.Linear(hidden_size, V, dtype=DTYPE)
        with torch.no_grad():
            for layer in (self.hidden, self.out):
                bound = 1.0 / math.sqrt(layer.in_features)
                layer.weight.uniform_(-bound, bound, generator=generator)
                layer.bias.uniform_(-bound, bound, generator=generator)
        # For every prefix state: its prompt and its tokens, padded with -1.
        prompt_ids = np.zeros(task.n_states, dtype=np.int64)
        tokens = -np.ones((task.n_states, max(L - 1, 1)), dtype=np.int64)
        for s, (prompt_id, prefix) in enumerate(task.prefixes):
            prompt_ids[s] = prompt_id
            tokens[s, : len(prefix)] = prefix
        self.register_buffer("_prompt_ids", torch.as_tensor(prompt_ids))
        self.register_buffer("_tokens", torch.as_tensor(tokens))

    def forward(self, states) -> torch.Tensor:
        states = self.state_tensor(states)
        tokens = self._tokens[states]  # (..., L - 1), -1 = padding
        positions = torch.arange(tokens.shape[-1]).expand_as(tokens)
        written = self.token_embedding[positions, tokens.clamp(min=0)] * (tokens >= 0).unsqueeze(-1)
        context = self.prompt_embedding[self._prompt_ids[states]] + written.sum(dim=-2)
        return self.out(torch.tanh(self.hidden(context)))


MODELS = ("tabular", "tiny_lm")


def make_sequence_policy(task: SequenceTask, model: str = "tiny_lm", seed: int = 0) -> PolicyModel:
    """A tabular prefix policy (``"tabular"``, uniform start) or a :class:`TinyLanguageModel` (``"tiny_lm"``).

    The tabular one comes from :func:`~reinforce_edu.policy_models.make_policy`, as the trainers' models do.
    """
    check_choice(model, "model", MODELS)
    if model == "tabular":
        return make_policy(task.n_states, "tabular", seed=seed, n_actions=task.n_actions)  # zero logits: uniform
    return TinyLanguageModel(task, seed=seed)


@dataclass(frozen=True)
class SequenceTrainingConfig:
    """Settings of :func:`train_on_task`, one field each."""

    estimator: str = "rloo"
    """One of :data:`reinforce_edu.group_estimators.NAMED_ESTIMATORS` (the book's estimators and ``"dr_grpo"``,
    whose answers are weighted 1/L)."""

    group_size: int = 8
    """Answers sampled per prompt per update (:math:`K`). Positive."""

    num_updates: int = 200
    """Optimiser steps. Positive."""

    learning_rate: float = 0.05
    """Adam step size. Finite and positive."""

    kl_coef: float = 0.0
    """Weight :math:`\\beta \\ge 0` of the KL penalty to the frozen initial policy (0 = off)."""

    model: str = "tiny_lm"
    """``"tabular"`` (a logits row per prefix) or ``"tiny_lm"`` (:class:`TinyLanguageModel`)."""

    seed: int = 0
    """Seeds the model's initial weights and the sampling."""

    def __post_init__(self) -> None:
        get_estimator(self.estimator)
        check_positive_int(self.group_size, "group_size")
        check_positive_int(self.num_updates, "num_updates")
        check_positive_float(self.learning_rate, "learning_rate")
        if not (math.isfinite(self.kl_coef) and self.kl_coef >= 0):  # a non-negative float
            raise ValueError(f"kl_coef must be a finite non-negative number, got {self.kl_coef}")
        check_choice(self.model, "model", MODELS)


@dataclass(frozen=True, eq=False)
class SequenceTrainingHistory:
    """Per-update figures of :func:`train_on_task` (like :class:`~reinforce_edu.runs.TrainingHistory`).

    Attributes
    ----------
    expected_reward : ndarray, shape (U + 1,)
        Exact :math:`J` of the policy before the first update and after each of the ``U`` updates.
    mean_reward : ndarray, shape (U,)
        Mean sampled reward of update ``k``'s answers (every prompt's group).
    grad_norm : ndarray, shape (U,)
        Euclidean norm of update ``k``'s loss gradient.
    """

    expected_reward: np.ndarray
    mean_reward: np.ndarray
    grad_norm: np.ndarray

    def __len__(self) -> int:
        return len(self.mean_reward)


@dataclass(frozen=True, eq=False)
class SequenceTrainingResult:
    """What :func:`train_on_task` returns: the settings, the trained ``model`` and its history.

    Named as :class:`~reinforce_edu.records.TrainingResult`: ``model`` is the torch model, ``policy`` its table
    :math:`\\pi(o_t \\mid o_{<t})`.
    """

    config: SequenceTrainingConfig
    model: PolicyModel
    history: SequenceTrainingHistory

    @property
    def policy(self) -> np.ndarray:
        """The trained policy's table ``model.table()``, shape (S, V)."""
        return self.model.table()

    @property
    def final_expected_reward(self) -> float:
        """Exact :math:`J` of the trained policy."""
        return float(self.history.expected_reward[-1])


def _prompt_mdps(task: SequenceTask, mdp: TabularMDP) -> list[TabularMDP]:
    """One MDP per prompt, starting at that prompt (the same tree, another rho_0; undiscounted)."""
    undiscounted = mdp.with_gamma(1.0)
    return [undiscounted.with_initial(task.state_index(prompt_id, ())) for prompt_id in range(len(task.prompts))]


def train_on_task(
    task: SequenceTask, config: SequenceTrainingConfig = SequenceTrainingConfig(),
) -> SequenceTrainingResult:
    """Train a sequence policy with a group estimator (equation ``eq-group-update``).

    The history records the exact expected reward after each update.
    """
    estimator = get_estimator(config.estimator)
    mdp = task.to_mdp()
    prompt_mdps = _prompt_mdps(task, mdp)
    policy = make_sequence_policy(task, config.model, config.seed)
    reference = None
    if config.kl_coef > 0:
        with torch.no_grad():
            reference = torch.log_softmax(policy(torch.arange(task.n_states)), dim=-1).detach()
    optimizer = torch.optim.Adam(policy.parameters(), lr=config.learning_rate)
    rng = np.random.default_rng(config.seed)
    group_size = config.group_size
    expected_rewards, mean_rewards, grad_norms = [expected_return(mdp, policy.table())], [], []
    for update in range(config.num_updates):
        table = policy.table()
        if not np.isfinite(table).all():
            raise ValueError(
                f"the policy's probabilities became NaN or infinite at update {update}; lower learning_rate"
            )
        log_policy = torch.log_softmax(policy(torch.arange(task.n_states)), dim=-1)  # (S, V), one model call
        loss = torch.zeros((), dtype=DTYPE)
        rewards_seen = []
        for prompt_mdp in prompt_mdps:
            batch = rollout_batch(prompt_mdp, table, group_size, seed=rng)
            rewards = batch.rewards.sum(axis=1)  # the verifier's reward is paid once, at the end
            rewards_seen.append(rewards)
            advantages = group_advantages(rewards, estimator)  # A_i
            # w_i: 1, 1/|o_i| or Dr. GRPO's 1/L (group_estimators.answer_weights, the one rule)
            answer = answer_weights(estimator, batch.lengths, task.max_length)
            states = torch.as_tensor(batch.states[:, :-1])
            actions = torch.as_tensor(batch.actions)
            token_log_probs = log_policy[states, actions]  # log pi(o_t | o_<t), (K, T)
            # -(1/K) sum_i w_i A_i sum_t log pi(o_t | o_<t): loss.weighted_loss, the package's one loss formula,
            # with the weight w_i A_i on every token of answer i.
            loss = loss + weighted_loss(token_log_probs, np.where(batch.mask, (answer * advantages)[:, None], 0.0),
                                        batch.mask)
            if reference is not None:
                # Exact per-token KL(pi || pi_ref) at the visited prefixes.
                mask = torch.as_tensor(batch.mask, dtype=DTYPE)
                kl = (log_policy.exp() * (log_policy - reference)).sum(dim=-1)[states] * mask
                weights = torch.as_tensor(answer, dtype=DTYPE)
                loss = loss + config.kl_coef * (weights * kl.sum(dim=1)).sum() / group_size
        optimizer.zero_grad()
        loss.backward()
        grad_norm = math.sqrt(sum(float((p.grad ** 2).sum()) for p in policy.parameters() if p.grad is not None))
        optimizer.step()
        mean_rewards.append(float(np.mean(np.concatenate(rewards_seen))))
        grad_norms.append(grad_norm)
        expected_rewards.append(expected_return(mdp, policy.table()))
    history = SequenceTrainingHistory(np.asarray(expected_rewards, dtype=np.float64),
                                      np.asarray(mean_rewards, dtype=np.float64), np.asarray(grad_norms))
    return SequenceTrainingResult(config, policy, history)


def compare_estimators(
    task: SequenceTask, estimators=None, seeds=(0, 1, 2), **config_kwargs,
) -> dict[str, np.ndarray]:
    """Exact expected-reward curves, shape (len(seeds), num_updates + 1), for each estimator."""
    curves = {}
    for name in estimators or ESTIMATORS:
        runs = [train_on_task(task, SequenceTrainingConfig(estimator=name, seed=seed, **config_kwargs))
                .history.expected_reward for seed in seeds]
        curves[name] = np.array(runs)
    return curves
