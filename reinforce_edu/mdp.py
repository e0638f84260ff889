r"""Finite Markov decision processes stored as arrays.

A finite MDP is the tuple :math:`(\mathcal{S}, \mathcal{A}, P, R, \gamma, \rho_0)`
of the book's chapter on the MDP (:ref:`chapter 2 <ch-mdp>`):

``transitions[s, a, s_next]``
    :math:`P(s' \mid s, a)`, the probability that taking action ``a`` in state
    ``s`` moves the agent to ``s_next``.  Every row ``transitions[s, a]`` is a
    probability distribution.
``rewards[s, a, s_next]``
    :math:`R(s, a, s')`, the reward paid for that transition.  A reward that
    does not depend on the next state may be given as an ``(S, A)`` array; it is
    broadcast to ``(S, A, S)``.
``gamma``
    The discount factor :math:`\gamma \in [0, 1]`.  ``gamma = 1`` is allowed:
    the notes' returns are undiscounted.
``initial[s]``
    :math:`\rho_0(s)`, the probability that an episode starts in ``s``.
``terminal[s]``
    ``True`` for the states where an episode ends.

The terminal convention (a choice the project makes and the book states): a
terminal state is *absorbing with zero reward* -- every action leaves it where
it is and pays nothing.  An episode is over as soon as it enters one, so the
reward for *entering* a terminal is paid on the transition into it.  With this
convention the value of every terminal state is zero, and a finite MDP with
terminals is an ordinary MDP, so the linear-algebra solvers need no special
case.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

#: Tolerance for "a row of probabilities sums to one".
PROBABILITY_TOLERANCE = 1e-9


def _as_float_array(name: str, value: Any) -> np.ndarray:
    """Convert ``value`` to a float64 array, with an error that names ``name``."""
    try:
        array = np.array(value, dtype=np.float64)  # a copy: the MDP freezes its arrays, not the caller's
    except (TypeError, ValueError) as error:
        raise TypeError(f"{name} must be an array of numbers, got {type(value).__name__}: {error}") from None
    return array


def _first_index(mask: np.ndarray) -> tuple[int, ...]:
    """The first index (in C order) at which a boolean array is True."""
    return tuple(int(i) for i in np.argwhere(mask)[0])


@dataclass(frozen=True, eq=False)
class TabularMDP:
    r"""A finite MDP :math:`(\mathcal{S}, \mathcal{A}, P, R, \gamma, \rho_0)` with terminal states.

    Parameters
    ----------
    transitions : array_like, shape (S, A, S)
        ``transitions[s, a, s_next]`` is :math:`P(s' \mid s, a)`.
    rewards : array_like, shape (S, A, S) or (S, A)
        ``rewards[s, a, s_next]`` is :math:`R(s, a, s')`; an ``(S, A)`` array
        means the reward does not depend on the next state.
    gamma : float
        Discount factor, between 0 and 1 inclusive.
    initial : array_like, shape (S,)
        Start distribution :math:`\rho_0`.
    terminal : array_like of bool, shape (S,)
        Terminal mask.  Terminal states must be absorbing with zero reward.
    state_names, action_names : sequence of str, optional
        Readable names used when printing (defaults ``"s0"``, ``"a0"``, ...).

    Raises
    ------
    ValueError
        When a rule is broken; the message states the rule, the offending
        state/action and the numbers.
    TypeError
        When an argument is not numeric at all.
    """

    transitions: np.ndarray
    rewards: np.ndarray
    gamma: float
    initial: np.ndarray
    terminal: np.ndarray
    state_names: tuple[str, ...] = field(default=())
    action_names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        transitions = _as_float_array("transitions", self.transitions)
        rewards = _as_float_array("rewards", self.rewards)
        initial = _as_float_array("initial", self.initial)
        terminal_raw = np.asarray(self.terminal)
        if terminal_raw.dtype != bool:
            if not np.issubdtype(terminal_raw.dtype, np.number) or not np.isin(terminal_raw, (0, 1)).all():
                raise TypeError(f"terminal must be a boolean mask of shape (S,), got dtype {terminal_raw.dtype}")
        terminal = terminal_raw.astype(bool)

        if transitions.ndim != 3 or transitions.shape[0] != transitions.shape[2]:
            raise ValueError(f"transitions must have shape (S, A, S), got {transitions.shape}")
        n_states, n_actions, _ = transitions.shape
        if n_states == 0 or n_actions == 0:
            raise ValueError(f"an MDP needs at least one state and one action, got shape {transitions.shape}")
        if rewards.shape == (n_states, n_actions):
            rewards = np.broadcast_to(rewards[:, :, None], transitions.shape).copy()
        if rewards.shape != transitions.shape:
            raise ValueError(
                f"rewards must have shape (S, A, S) = {transitions.shape} or (S, A) = {(n_states, n_actions)}, "
                f"got {rewards.shape}"
            )
        if initial.shape != (n_states,):
            raise ValueError(f"initial must have shape (S,) = ({n_states},), got {initial.shape}")
        if terminal.shape != (n_states,):
            raise ValueError(f"terminal must have shape (S,) = ({n_states},), got {terminal.shape}")

        try:
            gamma = float(self.gamma)
        except (TypeError, ValueError):
            raise TypeError(f"gamma must be a number, got {self.gamma!r}") from None
        if not (0.0 <= gamma <= 1.0):  # also rejects NaN
            raise ValueError(f"gamma must lie in [0, 1], got {gamma}")

        for name, array in (("transitions", transitions), ("rewards", rewards), ("initial", initial)):
            bad = ~np.isfinite(array)
            if bad.any():
                index = _first_index(bad)
                raise ValueError(f"{name} must be finite, but {name}[{', '.join(map(str, index))}] = {array[index]}")

        state_names = tuple(str(n) for n in self.state_names) or tuple(f"s{i}" for i in range(n_states))
        action_names = tuple(str(n) for n in self.action_names) or tuple(f"a{i}" for i in range(n_actions))
        if len(state_names) != n_states:
            raise ValueError(f"state_names must have {n_states} entries, got {len(state_names)}")
        if len(action_names) != n_actions:
            raise ValueError(f"action_names must have {n_actions} entries, got {len(action_names)}")

        negative = transitions < 0
        if negative.any():
            s, a, s_next = _first_index(negative)
            raise ValueError(
                "transition probabilities must be non-negative, but "
                f"P({state_names[s_next]} | {state_names[s]}, {action_names[a]}) = transitions[{s}, {a}, {s_next}] "
                f"= {transitions[s, a, s_next]}"
            )
        row_sums = transitions.sum(axis=2)
        off = np.abs(row_sums - 1.0) > PROBABILITY_TOLERANCE
        if off.any():
            s, a = _first_index(off)
            raise ValueError(
                f"each row transitions[s, a, :] must sum to 1 (within {PROBABILITY_TOLERANCE:g}), but the row for "
                f"state {state_names[s]} (index {s}), action {action_names[a]} (index {a}) sums to {float(row_sums[s, a])!r}"
            )
        if (initial < 0).any():
            s = int(np.argmax(initial < 0))
            raise ValueError(f"initial probabilities must be non-negative, but initial[{s}] ({state_names[s]}) = {initial[s]}")
        if initial.sum() == 0:
            raise ValueError("initial distribution is empty: all entries are 0, so no episode can start")
        if abs(initial.sum() - 1.0) > PROBABILITY_TOLERANCE:
            raise ValueError(
                f"initial must sum to 1 (within {PROBABILITY_TOLERANCE:g}), got a sum of {float(initial.sum())!r}"
            )
        for s in np.flatnonzero(terminal):
            for a in range(n_actions):
                if abs(transitions[s, a, s] - 1.0) > PROBABILITY_TOLERANCE:
                    leaves_to = int(np.argmax(np.where(np.arange(n_states) == s, -1.0, transitions[s, a])))
                    raise ValueError(
                        f"a terminal state must be absorbing (P(s | s, a) = 1 for every a), but terminal state "
                        f"{state_names[s]} (index {s}) under action {action_names[a]} (index {a}) stays with "
                        f"probability {transitions[s, a, s]} and moves to {state_names[leaves_to]} with probability "
                        f"{transitions[s, a, leaves_to]}"
                    )
                if rewards[s, a, s] != 0.0:
                    raise ValueError(
                        f"a terminal state must pay zero reward once reached, but rewards[{s}, {a}, {s}] for terminal "
                        f"state {state_names[s]} under action {action_names[a]} is {rewards[s, a, s]}"
                    )

        for array in (transitions, rewards, initial, terminal):
            array.setflags(write=False)
        object.__setattr__(self, "transitions", transitions)
        object.__setattr__(self, "rewards", rewards)
        object.__setattr__(self, "initial", initial)
        object.__setattr__(self, "terminal", terminal)
        object.__setattr__(self, "gamma", gamma)
        object.__setattr__(self, "state_names", state_names)
        object.__setattr__(self, "action_names", action_names)

    # ------------------------------------------------------------------ sizes
    @property
    def n_states(self) -> int:
        """Number of states :math:`|\\mathcal{S}|`."""
        return self.transitions.shape[0]

    @property
    def n_actions(self) -> int:
        """Number of actions :math:`|\\mathcal{A}|`."""
        return self.transitions.shape[1]

    @property
    def expected_rewards(self) -> np.ndarray:
        r"""``expected_rewards[s, a]`` :math:`= \sum_{s'} P(s' \mid s, a) R(s, a, s')`, shape (S, A)."""
        return np.einsum("ijk,ijk->ij", self.transitions, self.rewards)

    @property
    def is_deterministic(self) -> bool:
        """True when every ``transitions[s, a]`` puts all its mass on one next state."""
        return bool(np.all(np.isclose(self.transitions.max(axis=2), 1.0, atol=PROBABILITY_TOLERANCE, rtol=0)))

    def with_gamma(self, gamma: float) -> "TabularMDP":
        """The same MDP with another discount factor."""
        return TabularMDP(
            self.transitions, self.rewards, gamma, self.initial, self.terminal, self.state_names, self.action_names
        )

    def __repr__(self) -> str:
        return (
            f"TabularMDP(n_states={self.n_states}, n_actions={self.n_actions}, gamma={self.gamma}, "
            f"terminal={[self.state_names[s] for s in np.flatnonzero(self.terminal)]})"
        )

    # ---------------------------------------------------------------- policies
    def check_policy(self, policy: Any, name: str = "policy") -> np.ndarray:
        r"""Validate a tabular policy and return it as a float64 ``(S, A)`` array.

        ``policy[s, a]`` is :math:`\pi(a \mid s)`.  Every row of a non-terminal
        state must be a probability distribution (rows of terminal states are
        never used and are not checked beyond being finite and non-negative).
        """
        array = _as_float_array(name, policy)
        if array.shape != (self.n_states, self.n_actions):
            raise ValueError(
                f"{name} must have shape (S, A) = ({self.n_states}, {self.n_actions}), got {array.shape}"
            )
        bad = ~np.isfinite(array)
        if bad.any():
            s, a = _first_index(bad)
            raise ValueError(
                f"{name} must be finite, but {name}[{s}, {a}] = pi({self.action_names[a]} | {self.state_names[s]}) "
                f"= {array[s, a]}"
            )
        negative = array < 0
        if negative.any():
            s, a = _first_index(negative)
            raise ValueError(
                f"{name} probabilities must be non-negative, but pi({self.action_names[a]} | {self.state_names[s]}) "
                f"= {name}[{s}, {a}] = {array[s, a]}"
            )
        sums = array.sum(axis=1)
        off = (np.abs(sums - 1.0) > 1e-6) & ~self.terminal
        if off.any():
            s = int(np.argmax(off))
            raise ValueError(
                f"each row {name}[s, :] of a non-terminal state must sum to 1, but the row of state "
                f"{self.state_names[s]} (index {s}) sums to {float(sums[s])!r}"
            )
        return array

    # ----------------------------------------------------------- gymnasium
    @classmethod
    def from_gymnasium(
        cls,
        env: Any,
        gamma: float = 1.0,
        initial: Any = None,
    ) -> "TabularMDP":
        """Read a Gymnasium toy-text environment's transition table ``env.unwrapped.P``.

        ``P[s][a]`` is a list of ``(probability, next_state, reward, terminated)``
        tuples (FrozenLake, CliffWalking, Taxi).  Outcomes that repeat the same
        next state are merged (their probabilities added; their rewards must
        agree, or the probability-weighted mean is used when they differ).  A
        state reached by a transition flagged ``terminated`` is made terminal:
        absorbing, with zero reward, whatever its own row says.

        Parameters
        ----------
        env : gymnasium.Env
            An environment whose ``unwrapped`` has a ``P`` table.
        gamma : float
            Discount factor of the resulting MDP.
        initial : array_like, optional
            Start distribution; defaults to ``env.unwrapped.initial_state_distrib``.
        """
        unwrapped = getattr(env, "unwrapped", env)
        table = getattr(unwrapped, "P", None)
        if table is None:
            raise TypeError(
                f"{type(unwrapped).__name__} has no transition table 'P'; from_gymnasium reads toy-text "
                "environments such as FrozenLake-v1 and CliffWalking-v1"
            )
        n_states = int(unwrapped.observation_space.n)
        n_actions = int(unwrapped.action_space.n)
        transitions = np.zeros((n_states, n_actions, n_states))
        reward_mass = np.zeros((n_states, n_actions, n_states))
        terminal = np.zeros(n_states, dtype=bool)
        for s in range(n_states):
            for a in range(n_actions):
                for probability, next_state, reward, terminated in table[s][a]:
                    transitions[s, a, next_state] += probability
                    reward_mass[s, a, next_state] += probability * reward
                    if terminated:
                        terminal[next_state] = True
        with np.errstate(invalid="ignore", divide="ignore"):
            rewards = np.where(transitions > 0, reward_mass / np.where(transitions > 0, transitions, 1.0), 0.0)
        for s in np.flatnonzero(terminal):
            transitions[s] = 0.0
            transitions[s, :, s] = 1.0
            rewards[s] = 0.0
        if initial is None:
            initial = getattr(unwrapped, "initial_state_distrib", None)
            if initial is None:
                raise ValueError(
                    f"{type(unwrapped).__name__} has no initial_state_distrib; pass initial= (shape ({n_states},))"
                )
        initial = np.asarray(initial, dtype=np.float64)
        if initial.sum() > 0:
            initial = initial / initial.sum()
        return cls(transitions, rewards, gamma, initial, terminal)


def as_mdp(world: Any) -> TabularMDP:
    """Accept a :class:`TabularMDP` or anything with a ``to_mdp()`` method (a grid world)."""
    if isinstance(world, TabularMDP):
        return world
    to_mdp = getattr(world, "to_mdp", None)
    if callable(to_mdp):
        return to_mdp()
    raise TypeError(f"expected a TabularMDP or a GridWorld, got {type(world).__name__}")


def reachable_states(mdp: TabularMDP, policy: np.ndarray, sources: Sequence[int] | np.ndarray | None = None) -> np.ndarray:
    """Boolean mask of the states reachable with positive probability from ``sources``.

    ``sources`` defaults to the support of the start distribution.  A policy
    only moves through actions it gives positive probability.
    """
    step = np.einsum("sa,sak->sk", policy > 0, mdp.transitions > 0) > 0
    reached = np.zeros(mdp.n_states, dtype=bool)
    frontier = list(np.flatnonzero(mdp.initial > 0) if sources is None else sources)
    reached[frontier] = True
    while frontier:
        s = frontier.pop()
        if mdp.terminal[s]:
            continue
        for s_next in np.flatnonzero(step[s] & ~reached):
            reached[s_next] = True
            frontier.append(int(s_next))
    return reached


def non_terminating_states(mdp: TabularMDP, policy: np.ndarray) -> np.ndarray:
    """Mask of non-terminal states from which the policy fails to terminate with probability 1.

    In a finite Markov chain an episode started in ``s`` ends with probability
    one exactly when every state reachable from ``s`` can itself reach a
    terminal state.  We compute the states that *cannot* reach a terminal
    (``stuck``), then every state that can reach a stuck state.
    """
    step = np.einsum("sa,sak->sk", policy > 0, mdp.transitions > 0) > 0
    step[mdp.terminal] = False
    # States that can reach a terminal: backward search from the terminals.
    can_finish = mdp.terminal.copy()
    changed = True
    while changed:
        new = can_finish | (step & can_finish[None, :]).any(axis=1)
        changed = bool((new != can_finish).any())
        can_finish = new
    stuck = ~can_finish
    # States that can reach a stuck state never finish for sure.
    doomed = stuck.copy()
    changed = True
    while changed:
        new = doomed | (step & doomed[None, :]).any(axis=1)
        changed = bool((new != doomed).any())
        doomed = new
    return doomed & ~mdp.terminal


def describe_loop(mdp: TabularMDP, policy: np.ndarray, start: int) -> str:
    """A readable cycle the policy can follow forever from ``start`` (for error messages)."""
    doomed = non_terminating_states(mdp, policy)
    path = [start]
    seen = {start: 0}
    state = start
    while True:
        options = [
            (a, s_next)
            for a in np.flatnonzero(policy[state] > 0)
            for s_next in np.flatnonzero(mdp.transitions[state, a] > 0)
            if doomed[s_next]
        ]
        if not options:  # cannot happen for a doomed state, but never loop forever
            break
        action, state = int(options[0][0]), int(options[0][1])
        path.append(f"--{mdp.action_names[action]}-->")
        if state in seen:
            path.append(state)
            break
        seen[state] = len(path)
        path.append(state)
    return " ".join(mdp.state_names[p] if isinstance(p, int) else p for p in path)
