r"""Environments over any :class:`~reinforce_edu.mdp.TabularMDP`.

:class:`TabularEnv` speaks the Gymnasium API (``reset(seed=...)`` returns
``(obs, info)``, ``step(a)`` returns ``(obs, reward, terminated, truncated,
info)``), so code written for Gymnasium runs on the book's worlds, and the
notes' training loop can be written against it.  When ``gymnasium`` is
installed it is a real ``gymnasium.Env`` (``check_env`` passes); the package
works without it.

Its draws are :func:`reinforce_edu.sampling.sample_action`, the package's one inverse-CDF draw; the
batched rollout of ``N`` episodes in lockstep is :func:`reinforce_edu.sampling.rollout_batch`.

:func:`check_env_against_table` is the way to trust a transition table read
from somewhere else: it samples many steps from an environment and runs a
chi-square goodness-of-fit test of the observed next states and rewards
against the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import chdtrc

from .mdp import TabularMDP, as_mdp
from .sampling import sample_actions
from .validation import check_positive_int


class _Discrete:
    """Minimal stand-in for ``gymnasium.spaces.Discrete`` (``n`` values ``0 .. n - 1``) when gymnasium is absent."""

    def __init__(self, n: int, seed: int | None = None):
        self.n = int(n)
        self.start = 0
        self._rng = np.random.default_rng(seed)

    def sample(self) -> int:
        return int(self._rng.integers(self.n))

    def contains(self, x) -> bool:
        return isinstance(x, (int, np.integer)) and 0 <= int(x) < self.n

    def seed(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)

    def __repr__(self) -> str:
        return f"Discrete({self.n})"


def _gymnasium():
    """``gymnasium``, or ``None`` when it is not installed (the environment then works without it)."""
    try:
        import gymnasium  # optional (the gym extra), and imported only when an environment is first asked for
    except ModuleNotFoundError:
        return None
    return gymnasium


class _TabularEnv:
    """A Gymnasium environment that samples from a :class:`TabularMDP`.

    Equation ``eq-mdp-step``.

    Description
        One episode starts in a state drawn from :math:`\\rho_0` and moves by
        :math:`P(s' \\mid s, a)`; each step pays :math:`R(s, a, s')`.
    Observation space
        ``Discrete(S)``: the state index.
    Action space
        ``Discrete(A)``: the action index (for a grid world ``0 → 1 ↑ 2 ← 3 ↓``).
    Episode end
        *terminated* when a terminal state is entered; *truncated* after
        ``max_steps`` steps.
    Arguments
        ``world`` (a TabularMDP or GridWorld), ``max_steps`` (default 100).
    """

    # render_fps: Gymnasium's checker expects it for every declared render mode.
    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(self, world, max_steps: int = 100, render_mode: str | None = None):
        self.world = world
        self.mdp = as_mdp(world)
        self.max_steps = check_positive_int(max_steps, "max_steps")
        if render_mode not in (None, "ansi"):
            raise ValueError(f"render_mode must be None or 'ansi', got {render_mode!r}")
        self.render_mode = render_mode
        discrete = _gym.spaces.Discrete if _gym is not None else _Discrete
        self.observation_space = discrete(self.mdp.n_states)
        self.action_space = discrete(self.mdp.n_actions)
        self._initial_cdf = np.cumsum(self.mdp.initial)
        self._state: int | None = None
        self._steps = 0
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if _gym is not None:
            super().reset(seed=seed)
            self._rng = self.np_random
        elif seed is not None:
            self._rng = np.random.default_rng(seed)
        self._state = int(sample_actions(self._initial_cdf, self._rng.random()))  # s_0 ~ rho_0
        self._steps = 0
        return self._state, {"prob": float(self.mdp.initial[self._state])}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action.item()
        is_index = not isinstance(action, bool) and isinstance(action, (int, np.integer))
        if not is_index or not 0 <= int(action) < self.mdp.n_actions:
            raise ValueError(f"action must be an integer in [0, {self.mdp.n_actions}), got {action!r}")
        if self.mdp.terminal[self._state]:
            raise RuntimeError("the episode has terminated; call reset() to start a new one")
        # s' ~ P(.|s, a) over its support, in next-state order: the zero-probability next states leave the
        # cumulative sums unchanged, so this is the draw over the whole row (no dense (S, A, S) array needed).
        next_states, probabilities, rewards = self.mdp.outcomes(self._state, int(action))
        k = int(sample_actions(np.cumsum(probabilities), self._rng.random()))
        s_next = int(next_states[k])
        self._state = s_next
        self._steps += 1
        terminated = bool(self.mdp.terminal[s_next])
        truncated = not terminated and self._steps >= self.max_steps
        return s_next, float(rewards[k]), terminated, truncated, {"prob": float(probabilities[k])}

    def render(self):
        if self.render_mode != "ansi":
            return None
        render = getattr(self.world, "render", None)
        if callable(render):
            return render(path=[self._state] if self._state is not None else None)
        return f"state {self.mdp.state_names[self._state]}"


#: Gymnasium id of :class:`TabularEnv`, e.g.
#: ``gymnasium.make(TABULAR_ENV_ID, world=figure1_world())``.  An environment
#: made this way has a ``spec``, which ``gymnasium.utils.env_checker.check_env``
#: needs to check the render modes.
TABULAR_ENV_ID = "reinforce_edu/Tabular-v0"

_gym: Any = None  # gymnasium once TabularEnv has been built with it


def _build_tabular_env() -> type:
    """The class :class:`TabularEnv`: a ``gymnasium.Env`` when gymnasium is installed (and the id
    :data:`TABULAR_ENV_ID` registered), a plain class with the same methods otherwise."""
    global _gym
    _gym = _gymnasium()
    bases = (_TabularEnv,) if _gym is None else (_TabularEnv, _gym.Env)
    namespace = {"__module__": __name__, "__doc__": _TabularEnv.__doc__, "__qualname__": "TabularEnv"}
    cls = type("TabularEnv", bases, namespace)
    if _gym is not None and TABULAR_ENV_ID not in _gym.registry:
        _gym.register(id=TABULAR_ENV_ID, entry_point="reinforce_edu.envs:TabularEnv")
    return cls


def __getattr__(name: str):
    """``TabularEnv`` is built on first use, so that importing this module does not import gymnasium."""
    if name == "TabularEnv":
        cls = _build_tabular_env()
        globals()["TabularEnv"] = cls
        return cls
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class TableCheck:
    """Result of :func:`check_env_against_table`: chi-square statistic, degrees of freedom, p-value."""

    statistic: float
    dof: int
    p_value: float
    steps: int
    pairs_tested: int

    @property
    def passed(self) -> bool:
        return self.p_value >= 1e-6


def check_env_against_table(
    env, mdp: TabularMDP, steps: int = 20_000, seed: int = 0, min_expected: float = 5.0
) -> TableCheck:
    """Chi-square test that an environment's sampled ``step`` agrees with a transition table.

    Runs ``steps`` steps with uniformly random actions (resetting when an
    episode ends), counts the observed ``(s, a) -> (s', r)`` outcomes, and
    compares them with the table's probabilities.  Outcomes the table says are
    impossible but that occur make the p-value 0.  Cells with an expected count
    below ``min_expected`` are pooled per ``(s, a)`` so the chi-square
    approximation holds.
    """
    rng = np.random.default_rng(seed)
    counts: dict[tuple[int, int], dict[tuple[int, float], int]] = {}
    obs, _ = env.reset(seed=seed)
    for _ in range(int(steps)):
        s = int(obs)
        a = int(rng.integers(mdp.n_actions))
        obs, reward, terminated, truncated, _ = env.step(a)
        key = (int(obs), round(float(reward), 9))
        counts.setdefault((s, a), {}).setdefault(key, 0)
        counts[(s, a)][key] += 1
        if terminated or truncated:
            obs, _ = env.reset()
    statistic, dof, pairs = 0.0, 0, 0
    for (s, a), outcomes in counts.items():
        total = sum(outcomes.values())
        expected = {  # the support of P(.|s, a) (no stored zeros), in next-state order
            (int(k), round(float(r), 9)): total * p for k, p, r in zip(*mdp.outcomes(s, a))
        }
        if any(key not in expected for key in outcomes):
            return TableCheck(float("inf"), dof, 0.0, int(steps), pairs)
        if len(expected) < 2:
            continue
        observed_small = expected_small = 0.0
        cells = 0
        for key, e in expected.items():
            o = outcomes.get(key, 0)
            if e < min_expected:
                observed_small += o
                expected_small += e
            else:
                statistic += (o - e) ** 2 / e
                cells += 1
        if expected_small > 0:
            statistic += (observed_small - expected_small) ** 2 / expected_small
            cells += 1
        if cells >= 2:
            dof += cells - 1
            pairs += 1
    p_value = float(chdtrc(dof, statistic)) if dof > 0 else 1.0  # the chi-square survival function
    return TableCheck(float(statistic), dof, p_value, int(steps), pairs)
