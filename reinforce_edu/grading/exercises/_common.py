r"""What several exercises share: worked numbers of the notes, the check builders, step weights, stable softmax.

Everything here is used by two or more exercise modules (the value table of the Figure 1 world by ex04 and ex06,
the notes' log-probabilities by ex08 and ex12, the per-step weights of log pi by ex08 and ex12, the contract
check of every exercise, ...); what only one exercise needs lives in that exercise's module.
"""

from __future__ import annotations

import math

import numpy as np

from ...returns import discounted_returns
from ..spec import Check, FunctionSpec, Mistake

#: V* of the Figure 1 world (gamma = 1); tests/test_grading.py checks it against the library's value iteration.
FIGURE1_VALUES = [2.0, 3.0, 4.0, 5.0, 3.0, 4.0, 5.0, 0.0, 3.0, 4.0, 4.0, 5.0, 0.0, 0.0, 4.0, 4.0]
#: log pi(a_t | s_t) along the notes' path: log 0.4, log 0.3, log 0.5, log 0.7.
NOTES_LOG_PROBS = [math.log(0.4), math.log(0.3), math.log(0.5), math.log(0.7)]
#: An episode of 1,500 steps: deeper than Python's recursion limit, and gamma^t underflows for gamma <= 0.6.
LONG_REWARDS = [-1.0] * 1499 + [5.0]
#: Generated cases per check of the exercises whose cases are worlds (each is built into an MDP: the cost of a case).
WORLD_COUNT = 12
#: Finite numbers that padded entries may hold ("arbitrary numbers: ignore them").
PADDING = (0.0, 7.5, -2.0, 1e300, -1e300)


def contract(function: FunctionSpec, chapter, generator=None, examples: tuple = (), name: str = "contract",
             hidden: bool = False, count: int = 20) -> Check:
    """The check of the whole contract: the right numbers, of the documented type, every argument left unchanged."""
    documented = function.returns.documented()
    return Check(name, f"{function.name} returns what the task says, of the documented type, and leaves its "
                 "arguments unchanged", 1, function,
                 f"{function.name} returns {documented} (the shape the task states), and never changes the arrays or "
                 "lists it is given (the caller still needs them).", chapter, examples=examples, generator=generator,
                 contract=True, hidden=hidden, count=count)


def given_as(container: str, function: FunctionSpec, chapter, generator) -> Check:
    """The hidden check of one documented container: the same rules with every array argument given as
    ``container`` (``"list"``: ``list_input``, ``"ndarray"``: ``numpy_input``)."""
    names = [p.name for p in function.params if p.kind == "array" and container in p.containers]
    what = {"list": "Python lists", "ndarray": "numpy arrays"}[container]
    return Check(f"{'list' if container == 'list' else 'numpy'}_input", f"{' and '.join(names)} given as {what}", 1,
                 function, f"{' and '.join(names)} may be {what}.", chapter, hidden=True,
                 generator=lambda d: {**generator(d), "types": dict.fromkeys(names, container)})


def returns_forward(rewards, gamma):
    """The backward recursion run forward: ``G = r + gamma * G`` from t = 0 upward (a classic mistake)."""
    out, running = [], 0.0
    for r in rewards:
        running = float(r) + gamma * running
        out.append(running)
    return out


def returns_over_gamma_power(rewards, gamma):
    r""":math:`G_t = \gamma^{-t} \sum_{k \ge t} \gamma^k r_k`: exact in real numbers, but :math:`\gamma^t`
    underflows to 0 on long episodes (and is 0 for gamma = 0), which gives inf or nan."""
    r = np.asarray(rewards, dtype=np.float64)
    with np.errstate(all="ignore"):
        powers = float(gamma) ** np.arange(len(r), dtype=np.float64)
        return list(np.cumsum((powers * r)[::-1])[::-1] / powers)


def step_multipliers(rewards, gamma, kind):
    """Per-step multipliers of log pi: G_t, r_t, forward sums, G_0 everywhere or G_t through gamma^-t."""
    rewards = [float(r) for r in rewards]
    if kind == "G":
        return discounted_returns(rewards, gamma)
    if kind == "r":
        return rewards
    if kind == "forward":
        return returns_forward(rewards, gamma)
    if kind == "over_power":
        return returns_over_gamma_power(rewards, gamma)
    full = discounted_returns(rewards, gamma)  # "G0"
    return [full[0]] * len(rewards) if full else []


def softmax_shifted(logits, shift="max"):
    """exp(z - c) / sum exp(z - c) with c the max (right), the min, the mean, the last logit or 0 (no shift)."""
    z = np.asarray(logits, dtype=np.float64)
    c = {"max": z.max(), "min": z.min(), "mean": z.mean(), "last": z[-1], "none": 0.0}[shift]
    with np.errstate(over="ignore", invalid="ignore"):
        e = np.exp(z - c)
        return e / e.sum()


#: How a softmax can overflow: the shift, and what to say (ex07, ex11, ex17).
UNSTABLE_SHIFTS = (
    ("shift_by_min", "min", "exp(z - min(z)) overflowed: subtract max(z), so that every exponent is <= 0"),
    ("centred_on_mean", "mean", "exp(z - mean(z)) overflowed when one logit is far above the others: subtract "
     "max(z), so that every exponent is <= 0"),
    ("centred_on_last", "last", "exp(z - z[-1]) overflowed when the largest logit is not the last: subtract max(z)"),
    ("overflow", "none", "exp(z) overflowed: subtract max(z) first; softmax(z) = softmax(z - c) for any constant c"),
)


def spread_logits(d, *, low=2, high=5) -> list[float]:
    """Logits far apart (exp(z - min z), exp(z - mean z) and exp(z - z[-1]) overflow), the largest anywhere."""
    size = d.integer(low, high)
    logits = d.numbers(size, -3, 3)
    logits[d.integer(0, size - 1)] += d.choice((1500.0, 800.0, 2000.0))
    return [z + d.choice((0.0, -1000.0, 700.0)) for z in logits]


def most_likely_mdp(mdp):
    """The same MDP with every move sent to its most likely next state (the slip branches dropped)."""
    # here, not at the top: an exercise that builds no world grades without loading the MDP (and scipy)
    from ...mdp import TabularMDP

    most_likely = np.argmax(mdp.transitions, axis=2)
    transitions = np.zeros_like(mdp.transitions)
    s_idx, a_idx = np.indices(most_likely.shape)
    transitions[s_idx, a_idx, most_likely] = 1.0
    return TabularMDP(transitions, np.array(mdp.rewards), mdp.gamma, mdp.initial, mdp.terminal)


def return_mistakes(variant) -> tuple[Mistake, ...]:
    """The mistakes in G_t that the objective (ex08) and the loss (ex12) share; ``variant(**switches)`` builds each
    wrong computation (``weights``, ``gamma_t``, ``discount``, ``returns_of``)."""
    return (
        Mistake("r_t_instead_of_G_t", "r_t was used instead of G_t: each log pi(a_t|s_t) is weighted by the return "
                "from t onward, G_t = r_t + gamma G_{t+1}, not by the single reward r_t", variant(weights="r")),
        Mistake("forward_returns", "the returns were accumulated forward (G = r + gamma G from t = 0 upward sums the "
                "past); G_t must be computed backward from the end of each episode", variant(weights="forward")),
        Mistake("gamma_t", "each step was multiplied by gamma^t: the notes' sum_t G_t log pi(a_t|s_t) has no gamma^t "
                "factor (chapter 14 discusses it)", variant(gamma_t=True)),
        Mistake("forgotten_gamma", "gamma was forgotten in G_t", variant(discount=False)),
        Mistake("gamma_power_plus_one", "gamma^(t+1) was used where gamma^t is meant inside G_t: every reward is "
                "discounted once too often; G_t = r_t + gamma r_{t+1} + ...",
                variant(returns_of=shifted_power_returns)),
        Mistake("normalised_returns", "the returns G_t were normalised (mean 0, standard deviation 1); the task asks "
                "for the raw returns", variant(returns_of=lambda r, g: normalised(discounted_returns(r, g)))),
        Mistake("over_gamma_power", "G_t was computed as (sum_k gamma^k r_k) / gamma^t: gamma^t underflows to 0 on a "
                "long episode (or is 0 when gamma = 0), which gives inf or nan; run G_t = r_t + gamma G_{t+1} backward",
                variant(weights="over_power")),
    )


def shifted_power_returns(rewards, gamma):
    r""":math:`G_t = \sum_k \gamma^{k+1} r_{t+k}`: gamma^(t+1) where gamma^t is meant (every reward discounted once
    too often).  That is gamma G_t, computed so (in one backward pass: the sum written out is quadratic in T, a
    fifth of a second on the 3,000-step inputs, paid on every wrong answer the grader tries to name)."""
    return [gamma * g for g in discounted_returns([float(r) for r in rewards], gamma)]


def normalised(values):
    """(x - mean) / std of a list (std 0: centred only)."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        return []
    spread = x.std()
    return list((x - x.mean()) / spread) if spread > 0 else list(x - x.mean())


def group(d, *, sizes=(2, 8), low=-3, high=5, equal=True) -> dict:
    """A group of rewards (ints or quarters); with ``equal``, one group in five has all rewards equal (no spread)."""
    size = d.integer(*sizes)
    scale = d.choice((1, 0.25))
    rewards = [v if scale == 0.25 else int(v) for v in d.numbers(size, int(low / scale), int(high / scale), scale)]
    if equal and d.integer(0, 4) == 0:
        rewards = [rewards[0]] * size
    return {"rewards": rewards}
