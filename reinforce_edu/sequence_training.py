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

One update (:func:`train_on_task`): for each prompt sample a group of ``G``
answers in lockstep (:func:`~reinforce_edu.envs.rollout_batch`, one policy
evaluation per update), compute advantages with a group estimator, and take
an optimiser step on

.. math:: L(\theta) = -\frac{1}{G} \sum_i A_i w_i \sum_t \log \pi_\theta(o_{i,t} \mid o_{i,<t})
          + \beta \frac{1}{G} \sum_i w_i \sum_t \mathrm{KL}\big(\pi_\theta(\cdot \mid o_{i,<t}) \,\|\, \pi_{\mathrm{ref}}(\cdot \mid o_{i,<t})\big),

whose negative gradient (without the KL term) is the update ``u`` of
:mod:`reinforce_edu.group_estimators`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from .envs import rollout_batch
from .group_estimators import ESTIMATORS, get_estimator, group_advantages
from .mdp import TabularMDP
from .objective import expected_return
from .policy_models import DTYPE, PolicyModel, TabularSoftmaxPolicy, make_generator
from .sequences import SequenceTask


class TinyLanguageModel(PolicyModel):
    r"""A tiny autoregressive model: prompt and prefix embeddings, summed, then an MLP to next-token logits.

    .. math:: z_\theta(p, o_{<t}) = W_2 \tanh\Big(W_1 \big[e_p + \textstyle\sum_{k<t} E[o_k, k]\big] + b_1\Big) + b_2

    Parameters
    ----------
    task : SequenceTask
    embedding_size, hidden_size : int
    seed : int or torch.Generator
    """

    def __init__(self, task: SequenceTask, embedding_size: int = 16, hidden_size: int = 32, seed: int | torch.Generator | None = 0):
        super().__init__(task.n_states, task.n_actions)
        for name, value in (("embedding_size", embedding_size), ("hidden_size", hidden_size)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        generator = make_generator(seed)
        L, V = task.max_length, task.n_actions
        self.prompt_embedding = nn.Parameter(torch.randn(len(task.prompts), embedding_size, generator=generator, dtype=DTYPE) * 0.5)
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
    """A tabular prefix policy (``"tabular"``, uniform start) or a :class:`TinyLanguageModel` (``"tiny_lm"``)."""
    if model == "tabular":
        return TabularSoftmaxPolicy(task.n_states, task.n_actions)
    if model == "tiny_lm":
        return TinyLanguageModel(task, seed=seed)
    raise ValueError(f"unknown model {model!r}; valid models are {MODELS}")


@dataclass(frozen=True)
class SequenceTrainingConfig:
    """Settings of :func:`train_on_task`.

    Attributes
    ----------
    estimator : str
        One of :data:`reinforce_edu.group_estimators.ESTIMATORS`.
    group_size : int
        Answers sampled per prompt per update (``G``).
    num_updates : int
        Optimiser steps.
    learning_rate : float
        Adam step size.
    kl_coef : float
        Weight :math:`\\beta` of the KL penalty to the frozen initial policy (0 = off).
    model : {"tabular", "tiny_lm"}
    seed : int
        Seeds the model's initial weights and the sampling.
    """

    estimator: str = "rloo"
    group_size: int = 8
    num_updates: int = 200
    learning_rate: float = 0.05
    kl_coef: float = 0.0
    model: str = "tiny_lm"
    seed: int = 0

    def __post_init__(self) -> None:
        get_estimator(self.estimator)
        for name in ("group_size", "num_updates"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not (math.isfinite(self.learning_rate) and self.learning_rate > 0):
            raise ValueError(f"learning_rate must be a finite positive number, got {self.learning_rate}")
        if not (math.isfinite(self.kl_coef) and self.kl_coef >= 0):
            raise ValueError(f"kl_coef must be a finite non-negative number, got {self.kl_coef}")
        if self.model not in MODELS:
            raise ValueError(f"unknown model {self.model!r}; valid models are {MODELS}")


@dataclass
class SequenceTrainingResult:
    """What :func:`train_on_task` returns: the trained ``policy`` and per-update ``history`` lists."""

    config: SequenceTrainingConfig
    policy: PolicyModel
    history: dict = field(default_factory=dict)

    @property
    def final_expected_reward(self) -> float:
        return self.history["expected_reward"][-1]


def _prompt_mdps(task: SequenceTask, mdp: TabularMDP) -> list[TabularMDP]:
    """One MDP per prompt, starting at that prompt (the same tree, another rho_0)."""
    out = []
    for prompt_id in range(len(task.prompts)):
        initial = np.zeros(mdp.n_states)
        initial[task.state_index(prompt_id, ())] = 1.0
        out.append(TabularMDP(mdp.transitions, mdp.rewards, 1.0, initial, mdp.terminal, mdp.state_names, mdp.action_names))
    return out


def train_on_task(task: SequenceTask, config: SequenceTrainingConfig = SequenceTrainingConfig()) -> SequenceTrainingResult:
    """Train a sequence policy with a group estimator; the history records the exact expected reward after each update."""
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
    G = config.group_size
    history = {"expected_reward": [expected_return(mdp, policy.table())], "mean_reward": [], "grad_norm": []}
    for update in range(config.num_updates):
        table = policy.table()
        if not np.isfinite(table).all():
            raise ValueError(f"the policy's probabilities became NaN or infinite at update {update}; lower learning_rate")
        log_policy = torch.log_softmax(policy(torch.arange(task.n_states)), dim=-1)  # (S, V), one model call
        loss = torch.zeros((), dtype=DTYPE)
        rewards_seen = []
        for prompt_mdp in prompt_mdps:
            batch = rollout_batch(prompt_mdp, table, G, seed=rng)
            rewards = batch.rewards.sum(axis=1)  # the verifier's reward is paid once, at the end
            rewards_seen.append(rewards)
            advantages = torch.as_tensor(group_advantages(rewards, estimator), dtype=DTYPE)
            lengths = batch.lengths.astype(np.float64)
            weights = torch.as_tensor(1.0 / lengths if estimator.length_normalise else np.ones(G), dtype=DTYPE)
            mask = torch.as_tensor(batch.mask, dtype=DTYPE)
            states = torch.as_tensor(batch.states[:, :-1])
            actions = torch.as_tensor(batch.actions)
            token_log_probs = log_policy[states, actions] * mask  # log pi(o_t | o_<t), zero on padding
            sequence_log_probs = token_log_probs.sum(dim=1)  # log pi(o) = sum_t log pi(o_t | o_<t)
            loss = loss - (advantages * weights * sequence_log_probs).sum() / G
            if reference is not None:
                # Exact per-token KL(pi || pi_ref) at the visited prefixes.
                kl = (log_policy.exp() * (log_policy - reference)).sum(dim=-1)[states] * mask
                loss = loss + config.kl_coef * (weights * kl.sum(dim=1)).sum() / G
        optimizer.zero_grad()
        loss.backward()
        grad_norm = math.sqrt(sum(float((p.grad ** 2).sum()) for p in policy.parameters() if p.grad is not None))
        optimizer.step()
        history["mean_reward"].append(float(np.mean(np.concatenate(rewards_seen))))
        history["grad_norm"].append(grad_norm)
        history["expected_reward"].append(expected_return(mdp, policy.table()))
    return SequenceTrainingResult(config, policy, history)


def compare_estimators(task: SequenceTask, estimators=None, seeds=(0, 1, 2), **config_kwargs) -> dict[str, np.ndarray]:
    """Exact expected-reward curves, shape (len(seeds), num_updates + 1), for each estimator."""
    curves = {}
    for name in estimators or ESTIMATORS:
        runs = [train_on_task(task, SequenceTrainingConfig(estimator=name, seed=seed, **config_kwargs)).history["expected_reward"]
                for seed in seeds]
        curves[name] = np.array(runs)
    return curves
