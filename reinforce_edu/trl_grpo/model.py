"""The tiny GPT-2 of chapter 16, its word-level tokenizer, and the exact sums over a task's answers.

The exact sums (:func:`exact_expected_reward`, :func:`answer_scores`, :func:`reward_moments`) run a float64 copy of
the model (:func:`float64_model`), whatever the model's own dtype: the parameters are the same numbers, and every
probability, J and score is then exact to float64 rounding, also for the float32 model that TRL trains.

:func:`make_tokenizer` (task -> ``PreTrainedTokenizerFast``): word-level, one word per character of a prompt.
Token id ``k`` *is* the task's token ``task.vocabulary[k]`` for ``k < V``; ``<pad>``, ``<unk>`` and the prompts'
other characters follow.  :func:`make_model` (task, seed) -> :class:`AnswerMaskedGPT2LMHeadModel`, a tiny GPT-2
made from a config, whose output layer has a frozen bias of :data:`MASK_LOGIT` on every non-answer token, so that
those tokens have probability exactly 0 (float32 and float64 underflow) in generation, in TRL's fused log-probs and
in the exact sums.  Every prompt of a task must have the same number of tokens (no left padding).
"""

from __future__ import annotations

import copy
from dataclasses import field

import numpy as np
import torch
from tokenizers import Regex, Tokenizer, decoders, models, pre_tokenizers
from transformers import AutoConfig, AutoModelForCausalLM, GPT2Config, GPT2LMHeadModel, PreTrainedTokenizerFast

from ..group_analysis import prompt_weights
from ..group_estimators import STD_EPS as GROUP_STD_EPS
from ..loss_aggregation import LOSS_TYPES  # noqa: F401  (the loss types checked here; re-exported)
from ..sequences import EOS, SequenceTask

#: TRL's values of ``scale_rewards`` (``True`` means ``"group"`` and ``False`` means ``"none"`` in TRL).
SCALE_REWARDS = ("group", "batch", "none")
#: Added to the reward standard deviation, as in TRL: :data:`reinforce_edu.group_estimators.STD_EPS`.
STD_EPS = GROUP_STD_EPS
#: Logit bias of the tokens an answer may not use: exp(-1e9) is exactly 0 in float32 and float64.
MASK_LOGIT = -1e9
PAD = "<pad>"
UNK = "<unk>"
MODEL_TYPE = "reinforce_edu_gpt2"


class AnswerMaskedGPT2Config(GPT2Config):
    """A :class:`~transformers.GPT2Config` that also lists the token ids an answer may use."""

    model_type = MODEL_TYPE
    answer_token_ids: list[int] | None = None
    #: Read by TRL when it loads the reference model (the class is registered, not remote code: none).
    auto_map: dict = field(default_factory=dict)


class AnswerMaskedGPT2LMHeadModel(GPT2LMHeadModel):
    """GPT-2 whose output layer has a frozen bias: 0 on the answer tokens, :data:`MASK_LOGIT` elsewhere.

    TRL's fused log-probabilities read ``lm_head.weight`` and ``lm_head.bias`` directly, and generation calls the
    forward pass, so both see the same distribution over the answer tokens.
    """

    config_class = AnswerMaskedGPT2Config

    def __init__(self, config):
        super().__init__(config)
        self.lm_head = torch.nn.Linear(config.n_embd, config.vocab_size, bias=True)
        self.post_init()
        mask = torch.full((config.vocab_size,), MASK_LOGIT)
        mask[list(config.answer_token_ids)] = 0.0
        with torch.no_grad():
            self.lm_head.bias.copy_(mask)
        self.lm_head.bias.requires_grad_(False)


AutoConfig.register(MODEL_TYPE, AnswerMaskedGPT2Config, exist_ok=True)
AutoModelForCausalLM.register(AnswerMaskedGPT2Config, AnswerMaskedGPT2LMHeadModel, exist_ok=True)


def token_list(task: SequenceTask) -> list[str]:
    """The model's tokens: the task's vocabulary (same ids), then ``<pad>``, ``<unk>``, the prompts' characters."""
    tokens = list(task.vocabulary)
    extra = sorted({c for p in task.prompts for c in p.text} - set(tokens))
    return tokens + [PAD, UNK] + extra


def make_tokenizer(task: SequenceTask) -> PreTrainedTokenizerFast:
    """A word-level tokenizer (``tokenizers``) for the task: a prompt's words are its characters."""
    tokens = token_list(task)
    word_level = Tokenizer(models.WordLevel({t: i for i, t in enumerate(tokens)}, unk_token=UNK))
    word_level.pre_tokenizer = pre_tokenizers.Split(Regex("."), behavior="isolated")
    word_level.decoder = decoders.Fuse()
    tokenizer = PreTrainedTokenizerFast(tokenizer_object=word_level, pad_token=PAD, unk_token=UNK)
    if EOS in task.vocabulary:
        tokenizer.eos_token = EOS
    lengths = {len(tokenizer(p.text, add_special_tokens=False)["input_ids"]) for p in task.prompts}
    if len(lengths) != 1:
        raise ValueError(f"every prompt must have the same number of tokens (no left padding), got lengths {lengths}")
    return tokenizer


def make_model(task: SequenceTask, seed: int = 0, n_embd: int = 16, n_layer: int = 1, n_head: int = 2,
               dtype=torch.float32) -> AnswerMaskedGPT2LMHeadModel:
    """A tiny GPT-2 made from a config (no download), its weights drawn with ``seed`` (global RNG untouched)."""
    prompt_length = max(len(p.text) for p in task.prompts)
    config = AnswerMaskedGPT2Config(
        answer_token_ids=list(range(task.n_actions)), vocab_size=len(token_list(task)),
        n_positions=prompt_length + task.max_length + 1, n_embd=n_embd, n_layer=n_layer, n_head=n_head,
        resid_pdrop=0.0, embd_pdrop=0.0, attn_pdrop=0.0, tie_word_embeddings=False,
        bos_token_id=None, eos_token_id=task.eos, pad_token_id=task.n_actions,
    )
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = AnswerMaskedGPT2LMHeadModel(config)
    return model.to(dtype).eval()


def prompt_token_ids(tokenizer, task: SequenceTask, prompt_id: int) -> list[int]:
    return list(tokenizer(task.prompts[prompt_id].text, add_special_tokens=False)["input_ids"])


# ---------------------------------------------------------------------------------------------- exact sums
def sequence_log_probs(model, prompt_ids, completions, pad_id: int):
    r"""Per-token :math:`\log \pi_\theta` of each completion after its prompt, shape (B, T), zero past the end.

    ``prompt_ids`` is one list of ids per row (all of one length); ``completions`` one list of ids per row.
    Computed in the model's dtype from its ordinary forward pass (logits, log-softmax), differentiable.
    """
    length = max(len(c) for c in completions)
    p = len(prompt_ids[0])
    ids = torch.full((len(completions), p + length), pad_id, dtype=torch.long)
    mask = torch.zeros((len(completions), length), dtype=torch.long)
    for row, (prompt, completion) in enumerate(zip(prompt_ids, completions)):
        ids[row, :p] = torch.tensor(prompt)
        ids[row, p:p + len(completion)] = torch.tensor(completion, dtype=torch.long)
        mask[row, :len(completion)] = 1
    attention = torch.cat([torch.ones((len(completions), p), dtype=torch.long), mask], dim=1)
    logits = model(input_ids=ids, attention_mask=attention).logits[:, p - 1:-1]
    logps = torch.log_softmax(logits, dim=-1).gather(-1, ids[:, p:, None])[..., 0]
    return logps * mask, mask


def answer_log_probs(model, tokenizer, task: SequenceTask, prompt_id: int = 0):
    r""":math:`\log \pi_\theta(o \mid x)` for every answer ``o`` in ``task.answers(prompt_id)`` (differentiable), in the
    model's dtype."""
    answers = [list(a) for a in task.answers(prompt_id)]
    prompt = prompt_token_ids(tokenizer, task, prompt_id)
    logps, _ = sequence_log_probs(model, [prompt] * len(answers), answers, tokenizer.pad_token_id)
    return logps.sum(dim=1)


def float64_model(model):
    """The model itself when its parameters are float64, else a float64 model with the same parameter values.

    The copy is a new instance of the model's class built from its config, with the weights loaded: a deep copy
    would keep what a trainer attached to the instance (``accelerate`` wraps ``forward`` so that its outputs are
    cast to float32), and the sums would silently be float32 again.  The global random state is left untouched.
    """
    if all(p.dtype == torch.float64 for p in model.parameters()) and "forward" not in vars(model):
        return model
    with torch.random.fork_rng(devices=[]):
        double = type(model)(copy.deepcopy(model.config))
    double.load_state_dict(model.state_dict())
    return double.to(torch.float64).eval()


def answer_probabilities(model, tokenizer, task: SequenceTask, prompt_id: int = 0) -> np.ndarray:
    r""":math:`\pi_\theta(o \mid x)` of every answer, computed in float64 (:func:`float64_model`)."""
    with torch.no_grad():
        return answer_log_probs(float64_model(model), tokenizer, task, prompt_id).exp().numpy()


def exact_expected_reward(model, tokenizer, task: SequenceTask) -> float:
    r"""Exact :math:`J = \sum_x w_x \sum_o \pi_\theta(o \mid x) R(x, o)`: every answer enumerated, no sampling, in
    float64 (:func:`float64_model`)."""
    model = float64_model(model)
    total = 0.0
    for prompt_id, weight in enumerate(prompt_weights(task)):
        probabilities = answer_probabilities(model, tokenizer, task, prompt_id)
        rewards = np.array([task.reward(prompt_id, a) for a in task.answers(prompt_id)])
        total += weight * float(probabilities @ rewards)
    return total


def trainable_parameters(model) -> list[torch.nn.Parameter]:
    return [p for p in model.parameters() if p.requires_grad]


def answer_scores(model, tokenizer, task: SequenceTask, prompt_id: int = 0):
    r"""Every answer's probability, reward, length (tokens, ``<eos>`` included) and score vector.

    Returns ``(probabilities, rewards, lengths, scores)``: arrays (n,), (n,), (n,) and (n, P) with
    ``scores[o]`` the flattened :math:`\nabla_\theta \log \pi_\theta(o)` over the trainable parameters, all computed
    in float64 (:func:`float64_model`).
    """
    model = float64_model(model)
    params = trainable_parameters(model)
    logps = answer_log_probs(model, tokenizer, task, prompt_id)
    # one backward pass per answer, batched: the rows of the identity pick the answers
    grads = torch.autograd.grad(logps, params, grad_outputs=torch.eye(len(logps), dtype=logps.dtype),
                                is_grads_batched=True)
    scores = torch.cat([g.reshape(len(logps), -1) for g in grads], dim=1).numpy()
    answers = task.answers(prompt_id)
    rewards = np.array([task.reward(prompt_id, a) for a in answers])
    lengths = np.array([len(a) for a in answers], dtype=float)
    return logps.detach().exp().numpy(), rewards, lengths, scores


