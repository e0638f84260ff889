r"""Token sequences as an MDP: the language-model view of REINFORCE.

Description
-----------
A language model answering a prompt writes one token at a time.  Seen as an
MDP (chapter 15 of the book):

* the *state* is the prompt together with the tokens written so far (the
  prefix);
* the *action* is the next token, one of a vocabulary of ``V`` tokens, one of
  which may be the end token ``<eos>``;
* the *transition* is deterministic: the chosen token is appended;
* the episode ends when ``<eos>`` is written or the answer reaches
  ``max_length`` tokens;
* the *reward* is paid only at the end, by a verifier that reads the whole
  answer (reinforcement learning from verifiable rewards).

The states form a tree of prefixes, so every answer is one trajectory and the
exact tools of the library (enumeration, dynamic programming, value
iteration) apply unchanged.  With ``V = 3`` and ``max_length = 4`` there are
31 possible answers per prompt.

State indexing: for each prompt, the prefixes of length ``0 .. max_length - 1``
that contain no ``<eos>`` (in breadth-first order), followed by one shared
absorbing terminal state ``END``.  The reward of the last move into ``END``
is the verifier's score of the finished answer.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import scipy.sparse as sp

from .mdp import TabularMDP
from .validation import check_choice, check_positive_int

EOS = "<eos>"


def exact_match_reward(target: str, answer: str) -> float:
    """1 if the answer spells the target exactly, else 0."""
    return 1.0 if answer == target else 0.0


def partial_credit_reward(target: str, answer: str) -> float:
    r"""Partial credit: the fraction of positions where answer and target agree, over the longer of the two.

    ``"12"`` against ``"12"`` scores 1; ``"1"`` scores 1/2; ``"13"`` scores 1/2;
    ``"122"`` scores 2/3; the empty answer scores 0.
    """
    if not answer and not target:
        return 1.0
    matches = sum(1 for a, b in zip(answer, target) if a == b)
    return matches / max(len(answer), len(target))


VERIFIERS: dict[str, Callable[[str, str], float]] = {
    "exact": exact_match_reward,
    "partial": partial_credit_reward,
}


@dataclass(frozen=True)
class Prompt:
    """A prompt such as ``"1+1="`` and the answer its verifier expects (``"2"``)."""

    text: str
    target: str


def addition_prompts(pairs: Sequence[tuple[int, int]]) -> tuple[Prompt, ...]:
    """Prompts ``"a+b="`` with target ``str(a + b)``."""
    return tuple(Prompt(f"{a}+{b}=", str(a + b)) for a, b in pairs)


@dataclass(frozen=True)
class SequenceTask:
    r"""Answer prompts token by token; a verifier scores the finished answer.

    Parameters
    ----------
    prompts : sequence of Prompt
        The prompts; an episode starts at one of them, uniformly at random
        (or by ``prompt_weights``).
    vocabulary : sequence of str
        The tokens, ``V`` of them.  Include ``"<eos>"`` to let the model stop
        early; without it every answer has exactly ``max_length`` tokens.
    max_length : int
        The longest answer ``L`` (in tokens, ``<eos>`` not counted).
    verifier : {"exact", "partial"} or callable
        ``verifier(target, answer) -> reward`` with ``answer`` the concatenated
        tokens before ``<eos>``.
    prompt_weights : sequence of float, optional
        Start distribution over prompts.

    Examples
    --------
    >>> task = SequenceTask(addition_prompts([(1, 1)]), ("1", "2", "<eos>"), max_length=4)
    >>> task.n_answers_per_prompt
    31
    """

    prompts: tuple[Prompt, ...]
    vocabulary: tuple[str, ...] = ("1", "2", EOS)
    max_length: int = 4
    verifier: str | Callable[[str, str], float] = "exact"
    prompt_weights: tuple[float, ...] | None = None
    prefixes: tuple[tuple[int, tuple[int, ...]], ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        prompts = tuple(self.prompts)
        if not prompts:
            raise ValueError("a SequenceTask needs at least one prompt")
        for i, p in enumerate(prompts):
            if not isinstance(p, Prompt):
                raise TypeError(f"prompts[{i}] must be a Prompt, got {type(p).__name__}")
        vocabulary = tuple(str(t) for t in self.vocabulary)
        if len(vocabulary) < 2:
            raise ValueError(f"the vocabulary needs at least 2 tokens, got {vocabulary}")
        if len(set(vocabulary)) != len(vocabulary):
            raise ValueError(f"vocabulary tokens must be distinct, got {vocabulary}")
        check_positive_int(self.max_length, "max_length")
        if isinstance(self.verifier, str):  # a callable is a verifier too
            check_choice(self.verifier, "verifier", sorted(VERIFIERS))
        weights = self.prompt_weights
        if weights is not None:
            weights = tuple(float(w) for w in weights)
            if len(weights) != len(prompts) or min(weights) < 0 or sum(weights) <= 0:
                raise ValueError(
                    f"prompt_weights must be {len(prompts)} non-negative numbers with a positive sum, got {weights}"
                )
        n_words = len(vocabulary) - (1 if EOS in vocabulary else 0)
        if len(prompts) * sum(n_words ** k for k in range(self.max_length)) > 200_000:
            raise ValueError(
                "the prefix tree would have more than 200,000 states; use fewer tokens or a shorter max_length"
            )
        word_ids = [i for i, t in enumerate(vocabulary) if t != EOS]
        prefixes = []
        for prompt_id in range(len(prompts)):
            for length in range(self.max_length):
                for prefix in itertools.product(word_ids, repeat=length):
                    prefixes.append((prompt_id, prefix))
        object.__setattr__(self, "prompts", prompts)
        object.__setattr__(self, "vocabulary", vocabulary)
        object.__setattr__(self, "prompt_weights", weights)
        object.__setattr__(self, "prefixes", tuple(prefixes))
        object.__setattr__(self, "_index", {p: i for i, p in enumerate(prefixes)})

    # ------------------------------------------------------------ structure
    @property
    def eos(self) -> int | None:
        """Index of ``<eos>`` in the vocabulary, or None."""
        return self.vocabulary.index(EOS) if EOS in self.vocabulary else None

    @property
    def n_states(self) -> int:
        """Prefix states plus the one terminal ``END``."""
        return len(self.prefixes) + 1

    @property
    def end_state(self) -> int:
        return len(self.prefixes)

    @property
    def n_actions(self) -> int:
        return len(self.vocabulary)

    @property
    def n_answers_per_prompt(self) -> int:
        """Number of distinct finished answers to one prompt."""
        words = len(self.vocabulary) - (1 if self.eos is not None else 0)
        if self.eos is None:
            return words ** self.max_length
        return sum(words ** k for k in range(self.max_length)) + words ** self.max_length

    def state_index(self, prompt_id: int, prefix: Sequence[int]) -> int:
        key = (int(prompt_id), tuple(int(t) for t in prefix))
        if key not in self._index:  # type: ignore[attr-defined]
            raise ValueError(
                f"({prompt_id}, {tuple(prefix)}) is not a prefix state (length < {self.max_length}, no <eos>)"
            )
        return self._index[key]  # type: ignore[attr-defined]

    def decode(self, tokens: Sequence[int]) -> str:
        """The answer text: the tokens before ``<eos>``, concatenated."""
        out = []
        for t in tokens:
            if self.vocabulary[int(t)] == EOS:
                break
            out.append(self.vocabulary[int(t)])
        return "".join(out)

    def reward(self, prompt_id: int, tokens: Sequence[int]) -> float:
        """The verifier's score of a finished answer to prompt ``prompt_id``."""
        verify = VERIFIERS[self.verifier] if isinstance(self.verifier, str) else self.verifier
        return float(verify(self.prompts[prompt_id].target, self.decode(tokens)))

    def _step(self, state: int, token: int) -> tuple[int, float]:
        prompt_id, prefix = self.prefixes[state]
        finished = token == self.eos or len(prefix) + 1 == self.max_length
        if finished:
            return self.end_state, self.reward(prompt_id, prefix + (token,))
        return self.state_index(prompt_id, prefix + (token,)), 0.0

    def to_mdp(self) -> TabularMDP:
        """The prefix tree as a :class:`TabularMDP` (deterministic, reward only on the final move, gamma = 1).

        Built in its sparse form (:meth:`TabularMDP.from_sparse <reinforce_edu.mdp.TabularMDP.from_sparse>`): each
        row ``s*V + token`` has the one next prefix (or ``END``), so a task of :math:`10^4` prefixes needs a few
        hundred kilobytes, not the :math:`S^2 V` entries of dense arrays.

        Examples
        --------
        >>> mdp = arithmetic_task().to_mdp()
        >>> mdp.n_states, mdp.n_actions, mdp.transition_matrix.nnz  # 15 prefixes and END; one entry a row
        (16, 3, 48)
        >>> float(mdp.expected_rewards[arithmetic_task().state_index(0, (1,)), 2])  # "2" then <eos>: right
        1.0
        """
        n, v = self.n_states, self.n_actions
        next_states = np.full((n, v), self.end_state, dtype=np.int64)  # END's row: absorbing
        rewards = np.zeros((n, v))
        for s in range(len(self.prefixes)):
            for token in range(v):
                next_states[s, token], rewards[s, token] = self._step(s, token)
        matrix = sp.csr_array((np.ones(n * v), next_states.reshape(-1), np.arange(n * v + 1)), shape=(n * v, n))
        terminal = np.zeros(n, dtype=bool)
        terminal[self.end_state] = True
        weights = np.ones(len(self.prompts)) if self.prompt_weights is None else np.asarray(self.prompt_weights)
        initial = np.zeros(n)
        for prompt_id, w in enumerate(weights / weights.sum()):
            initial[self.state_index(prompt_id, ())] = w
        names = tuple(
            f"{self.prompts[p].text}{''.join(self.vocabulary[t] for t in prefix)}" for p, prefix in self.prefixes
        ) + ("END",)
        return TabularMDP.from_sparse(matrix, None, 1.0, initial, terminal, state_names=names,
                                      action_names=self.vocabulary, transition_rewards=rewards.reshape(-1))

    # -------------------------------------------------------------- answers
    def answers(self, prompt_id: int) -> list[tuple[int, ...]]:
        """Every finished answer to a prompt, as token tuples (with the final ``<eos>`` where there is one)."""
        words = [i for i, t in enumerate(self.vocabulary) if t != EOS]
        out = []
        for length in range(self.max_length + 1):
            for body in itertools.product(words, repeat=length):
                if length == self.max_length:
                    out.append(body)
                elif self.eos is not None:
                    out.append(body + (self.eos,))
        return out

    def answer_states(self, prompt_id: int, tokens: Sequence[int]) -> list[int]:
        """The prefix states visited while writing ``tokens`` (one per token)."""
        return [self.state_index(prompt_id, tuple(tokens[:t])) for t in range(len(tokens))]


def arithmetic_task(verifier: str = "exact", max_length: int = 4) -> SequenceTask:
    """The book's running task: answer ``1+1=`` with tokens ``1``, ``2``, ``<eos>`` (the right answer is ``2<eos>``)."""
    return SequenceTask(addition_prompts([(1, 1)]), ("1", "2", EOS), max_length=max_length, verifier=verifier)


def two_prompt_task(verifier: str = "partial", max_length: int = 3) -> SequenceTask:
    """Two prompts, ``1+1=`` (answer ``2``) and ``5+7=`` (answer ``12``), tokens ``1``, ``2``, ``<eos>``."""
    return SequenceTask(addition_prompts([(1, 1), (5, 7)]), ("1", "2", EOS), max_length=max_length, verifier=verifier)


def reward_table_task(rewards) -> SequenceTask:
    r"""One prompt whose answers are all the strings of ``L`` tokens, scored by a table ``rewards[o_1, ..., o_L]``.

    ``rewards`` is an array of shape (V,) * L (``L = rewards.ndim``, V >= 2 tokens ``"a"``, ``"b"``, ...; no
    ``<eos>``), so the verifier can be any function of the answer.  The prefix states are the task's usual ones:
    for ``L = 2``, state 0 is the empty prefix and state ``1 + a`` the prefix ``(a,)``; state ``1 + V`` is ``END``.
    The graded exercise ex20 (the exact expected clipped update of one group) uses the two-token form.

    Examples
    --------
    >>> task = reward_table_task([[1.0, 0.0], [0.5, 2.0]])
    >>> task.n_states, task.answers(0), task.reward(0, (1, 1)), task.answer_states(0, (1, 0))
    (4, [(0, 0), (0, 1), (1, 0), (1, 1)], 2.0, [0, 2])
    """
    table = np.asarray(rewards, dtype=np.float64)
    size = table.shape[0] if table.ndim else 0
    if table.ndim < 1 or size < 2 or any(n != size for n in table.shape):
        raise ValueError(f"rewards must have shape (V,) * L with V >= 2 tokens, got shape {table.shape}")
    if size > 26:
        raise ValueError(f"a reward table has at most 26 tokens (a to z), got V = {size}")
    if not np.isfinite(table).all():
        raise ValueError(f"rewards must be finite, got {table[~np.isfinite(table)][0]} at index "
                         f"{tuple(int(k) for k in np.argwhere(~np.isfinite(table))[0])}")
    vocabulary = tuple(chr(ord("a") + k) for k in range(size))
    scores = {"".join(vocabulary[k] for k in index): float(table[index]) for index in np.ndindex(table.shape)}

    def table_reward(target: str, answer: str) -> float:
        """The table's entry of the answer (the prompt's target is not used)."""
        return scores[answer]

    return SequenceTask((Prompt("?", ""),), vocabulary, max_length=table.ndim, verifier=table_reward)
