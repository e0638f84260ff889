r"""Reference answers of the exercises, and the classic wrong answers.

Most references are the library's own functions
(:func:`reinforce_edu.returns.discounted_returns`,
:func:`reinforce_edu.trajectories.trajectory_probability`,
:func:`reinforce_edu.values.value_iteration`, ...).  The few exercises whose
function has a different signature in the library get a plain-loop reference
here; the tests check each one against the library (or against torch autograd).

The second half of the module is the catalogue of *mistakes*: each wrong
variant computes what a submission with that one mistake returns, so the
grader can say "your numbers are exactly what you get when you use
:math:`r_t` instead of :math:`G_t`".  All of this runs only in the grader's
own process.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ..gridworld import GridWorld
from ..objective import expected_return
from ..policies import softmax as library_softmax
from ..returns import discounted_returns

# ---------------------------------------------------------------- references


@lru_cache(maxsize=64)
def open_grid(width: int, height: int) -> GridWorld:
    """A ``width`` x ``height`` grid without walls or terminals (the start cell is only a marker)."""
    rows = ["." * width for _ in range(height)]
    rows[-1] = "S" + rows[-1][1:]
    return GridWorld(tuple(rows), {}, name=f"open {width}x{height}")


def next_cell(cell, action, width, height):
    """Where ``action`` moves from ``cell`` on an open grid: :meth:`GridWorld.intended_next_cell`."""
    return open_grid(int(width), int(height)).intended_next_cell(tuple(cell), int(action))


def sample_action(probs, u):
    r"""Inverse-CDF sampling: the first action :math:`a` with :math:`u < \sum_{b \le a} \pi(b)`.

    The same rule as the library's samplers (``numpy.searchsorted(cdf, u, side="right")``);
    the last action is returned when rounding leaves the total just below ``u``.
    """
    total = 0.0
    for action, p in enumerate(probs):
        total += float(p)
        if u < total:
            return action
    return len(probs) - 1


def trajectory_objective(rewards, log_probs, gamma):
    r"""The notes' single-trajectory objective :math:`J = \sum_t G_t \log \pi_\theta(a_t \mid s_t)`."""
    returns = discounted_returns(list(rewards), gamma)
    return math.fsum(g * lp for g, lp in zip(returns, log_probs))


def exact_expected_return(mdp, policy, horizon):
    r""":math:`J = \sum_\tau P(\tau) G_0(\tau)` over trajectories of at most ``horizon`` steps (by the DP)."""
    return expected_return(mdp, policy, horizon)


def monte_carlo_estimate(samples):
    r"""``(mean, standard_error)`` with the unbiased sample standard deviation: :math:`s / \sqrt{n}`, ``ddof=1``."""
    x = np.asarray(samples, dtype=np.float64)
    n = len(x)
    mean = math.fsum(x) / n
    variance = math.fsum((v - mean) ** 2 for v in x) / (n - 1)
    return mean, math.sqrt(variance) / math.sqrt(n)


def log_softmax_gradient(logits, action):
    r""":math:`\partial \log \mathrm{softmax}(z)_a / \partial z = \mathrm{onehot}(a) - \mathrm{softmax}(z)`."""
    probs = library_softmax(np.asarray(logits, dtype=np.float64))
    gradient = -probs
    gradient[int(action)] += 1.0
    return gradient


def reinforce_loss(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None):
    r"""The batch REINFORCE loss :math:`L = -\frac1N \sum_i \sum_{t < T_i} (\Psi^{(i)}_t - b^{(i)}_t) \log \pi(a^{(i)}_t|s^{(i)}_t)`.

    :math:`\Psi_t = G_t` with reward-to-go, :math:`G_0` without; padded steps
    (``mask`` false) are ignored.  A plain double loop: the same number as
    :func:`reinforce_edu.trainer.reinforce_loss` (the tests check it).
    """
    return _loss(log_probs, rewards, mask, gamma, reward_to_go, baseline)


def rloo_advantages(rewards):
    r"""Leave-one-out advantages :math:`A_i = r_i - \frac{1}{G-1} \sum_{j \ne i} r_j` of one group."""
    r = [float(x) for x in rewards]
    size = len(r)
    return np.array([r[i] - math.fsum(r[j] for j in range(size) if j != i) / (size - 1) for i in range(size)])


def grpo_advantages(rewards):
    r"""GRPO's group-normalised advantages :math:`(r_i - \bar r) / (\mathrm{std}(r) + 10^{-4})` (sample std).

    The library's implementation, :func:`reinforce_edu.group_estimators.grpo_advantages`.
    """
    from ..group_estimators import grpo_advantages as library_grpo_advantages

    return library_grpo_advantages(np.asarray([float(x) for x in rewards]))


# ------------------------------------------------------------------ mistakes
# Returns.


def returns_forward(rewards, gamma):
    """The backward recursion run forward: ``G = r + gamma * G`` from t = 0 upward."""
    out, running = [], 0.0
    for r in rewards:
        running = float(r) + gamma * running
        out.append(running)
    return out


def returns_without_current(rewards, gamma):
    """G_{t+1} stored as G_t: the current reward r_t left out (an off-by-one)."""
    full = discounted_returns(list(rewards), gamma)
    return full[1:] + [0.0] if full else []


def returns_absolute_discount(rewards, gamma):
    r""":math:`\sum_{k \ge t} \gamma^k r_k`: the discount counted from the start of the episode."""
    rewards = [float(r) for r in rewards]
    return [math.fsum(gamma ** k * rewards[k] for k in range(t, len(rewards))) for t in range(len(rewards))]


def returns_reversed(rewards, gamma):
    """The right returns in reverse order (returns[0] holds G_{T-1})."""
    return list(reversed(discounted_returns(list(rewards), gamma)))


def forgotten_gamma_returns(rewards, gamma):
    return discounted_returns(list(rewards), 1.0)


# Trajectory probability.


def probability_without_transitions(mdp, policy, trajectory):
    r""":math:`\rho_0(s_0) \prod_t \pi(a_t|s_t)`: the factor :math:`P(s_{t+1}|s_t,a_t)` (the slip) left out."""
    policy = np.asarray(policy, dtype=np.float64)
    p = float(mdp.initial[trajectory.states[0]])
    for s, a in zip(trajectory.states[:-1], trajectory.actions):
        p *= policy[s, a]
    return p


def probability_without_start(mdp, policy, trajectory):
    r"""The product over steps without :math:`\rho_0(s_0)`."""
    policy = np.asarray(policy, dtype=np.float64)
    p = 1.0
    for t, a in enumerate(trajectory.actions):
        s, s_next = trajectory.states[t], trajectory.states[t + 1]
        p *= policy[s, a] * mdp.transitions[s, a, s_next]
    return p


def probability_skipping_last_step(mdp, policy, trajectory):
    """The product stops one step early (an off-by-one in the loop over t)."""
    policy = np.asarray(policy, dtype=np.float64)
    p = float(mdp.initial[trajectory.states[0]])
    for t in range(len(trajectory.actions) - 1):
        s, a, s_next = trajectory.states[t], trajectory.actions[t], trajectory.states[t + 1]
        p *= policy[s, a] * mdp.transitions[s, a, s_next]
    return p


def probability_as_log(mdp, policy, trajectory):
    r""":math:`\log P(\tau)` returned instead of :math:`P(\tau)`."""
    from ..trajectories import trajectory_log_probability

    return trajectory_log_probability(mdp, policy, trajectory)


# Bellman backups and value iteration.


def backup_most_likely(mdp, values, state, action):
    """Only the most likely next state, as if the move never slipped."""
    if mdp.terminal[state]:
        return 0.0
    s_next = int(np.argmax(mdp.transitions[state, action]))
    return float(mdp.rewards[state, action, s_next] + mdp.gamma * values[s_next])


def backup_undiscounted(mdp, values, state, action):
    from ..values import bellman_backup

    return bellman_backup(mdp.with_gamma(1.0), values, state, action)


def backup_mean_reward(mdp, values, state, action):
    r""":math:`R` averaged over next states but :math:`V(s')` of the most likely one."""
    if mdp.terminal[state]:
        return 0.0
    s_next = int(np.argmax(mdp.transitions[state, action]))
    return float(mdp.expected_rewards[state, action] + mdp.gamma * values[s_next])


def value_iteration_undiscounted(mdp, tol=1e-10):
    from ..values import value_iteration

    return value_iteration(mdp.with_gamma(1.0), tol=tol).values


def value_iteration_mean_over_actions(mdp, tol=1e-10):
    """Averages over actions instead of maximising (that evaluates the uniform policy)."""
    from ..policies import uniform_policy
    from ..values import policy_evaluation

    return policy_evaluation(mdp, uniform_policy(mdp))


def value_iteration_most_likely(mdp, tol=1e-10):
    """Value iteration that only follows the most likely next state (the slip ignored)."""
    from ..mdp import TabularMDP
    from ..values import value_iteration

    most_likely = np.argmax(mdp.transitions, axis=2)
    transitions = np.zeros_like(mdp.transitions)
    s_idx, a_idx = np.indices(most_likely.shape)
    transitions[s_idx, a_idx, most_likely] = 1.0
    rewards = np.array(mdp.rewards)
    return value_iteration(
        TabularMDP(transitions, rewards, mdp.gamma, mdp.initial, mdp.terminal), tol=tol
    ).values


def q_from_v_undiscounted(mdp, values):
    from ..values import q_from_v

    return q_from_v(mdp.with_gamma(1.0), values)


def q_from_v_terminal_rows(mdp, values):
    """The backup formula also applied to terminal rows (they must be 0)."""
    values = np.asarray(values, dtype=np.float64)
    return mdp.expected_rewards + mdp.gamma * mdp.transitions @ values


def q_from_v_without_reward(mdp, values):
    from ..values import q_from_v

    q = q_from_v(mdp, values) - mdp.expected_rewards
    q[mdp.terminal] = 0.0
    return q


def v_from_q_greedy(policy, action_values):
    r""":math:`\max_a Q(s, a)` instead of :math:`\sum_a \pi(a|s) Q(s, a)`."""
    return np.asarray(action_values, dtype=np.float64).max(axis=1)


def v_from_q_unweighted_mean(policy, action_values):
    return np.asarray(action_values, dtype=np.float64).mean(axis=1)


# Softmax and sampling.


def softmax_naive(logits):
    """exp(z) / sum exp(z) without subtracting the maximum (overflows for large logits)."""
    with np.errstate(over="ignore", invalid="ignore"):
        e = np.exp(np.asarray(logits, dtype=np.float64))
        return e / e.sum()


def softmax_without_normalising(logits):
    return np.exp(np.asarray(logits, dtype=np.float64) - np.max(logits))


def sample_action_inclusive(probs, u):
    """``u <= cdf`` instead of ``u < cdf``: wrong exactly on the boundaries."""
    total = 0.0
    for action, p in enumerate(probs):
        total += float(p)
        if u <= total:
            return action
    return len(probs) - 1


def sample_action_off_by_one(probs, u):
    """The action after the right one (the index of the first cdf value above u, plus one)."""
    return min(sample_action(probs, u) + 1, len(probs) - 1)


# The single-trajectory objective and the REINFORCE loss: one parametrised
# wrong computation, each classic mistake one flag.


def _weights(rewards, gamma, kind):
    """Per-step multipliers of log pi: G_t, r_t, forward sums, or G_0 everywhere."""
    rewards = [float(r) for r in rewards]
    if kind == "G":
        return discounted_returns(rewards, gamma)
    if kind == "r":
        return rewards
    if kind == "forward":
        return returns_forward(rewards, gamma)
    if kind == "G0":
        full = discounted_returns(rewards, gamma)
        return [full[0]] * len(rewards) if full else []
    raise ValueError(kind)


def objective_variant(rewards, log_probs, gamma, *, sign=1.0, weights="G", reduce="sum", gamma_t=False, discount=True):
    """The single-trajectory objective with one mistake switched on."""
    g = gamma if discount else 1.0
    psi = _weights(rewards, g, weights)
    terms = [(g ** t if gamma_t else 1.0) * w * float(lp) for t, (w, lp) in enumerate(zip(psi, log_probs))]
    total = math.fsum(terms)
    if reduce == "mean":
        total = total / len(terms)
    return sign * total


def _loss(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None, *, sign=1.0, weights=None,
          time_reduce="sum", batch_reduce="mean", gamma_t=False, use_mask=True, baseline_mode="subtract",
          discount=True):
    """The REINFORCE loss, with switches for each classic mistake (the defaults give the right loss)."""
    log_probs = np.asarray(log_probs, dtype=np.float64)
    rewards = np.asarray(rewards, dtype=np.float64)
    mask = np.asarray(mask).astype(bool)
    n, horizon = rewards.shape
    g = gamma if discount else 1.0
    kind = weights or ("G" if reward_to_go else "G0")
    total = 0.0
    for i in range(n):
        length = int(mask[i].sum()) if use_mask else horizon
        psi = _weights(rewards[i, :length], g, kind)
        episode = 0.0
        for t in range(length):
            weight = psi[t]
            if baseline is not None and baseline_mode != "ignore":
                b = float(np.asarray(baseline, dtype=np.float64)[i, t])
                weight = weight - b if baseline_mode == "subtract" else weight + b
            if gamma_t:
                weight *= g ** t
            episode += weight * log_probs[i, t]
        if time_reduce == "mean":
            episode /= max(length, 1)
        total += episode
    if batch_reduce == "mean":
        total /= n
    return -sign * total


def loss_variant(**switches):
    """A wrong REINFORCE loss: :func:`reinforce_loss` with ``switches`` (see ``_loss``)."""

    def variant(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None):
        return _loss(log_probs, rewards, mask, gamma, reward_to_go, baseline, **switches)

    return variant


def loss_other_return(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None):
    """G_0 where G_t was asked for, and G_t where G_0 was asked for (reward_to_go read backwards)."""
    return _loss(log_probs, rewards, mask, gamma, not reward_to_go, baseline)


# Monte Carlo, gradients, RLOO.


def monte_carlo_biased(samples):
    """The standard deviation with ddof=0 (dividing by n, not n - 1)."""
    x = np.asarray(samples, dtype=np.float64)
    return float(x.mean()), float(x.std(ddof=0) / math.sqrt(len(x)))


def monte_carlo_over_n(samples):
    """s / n instead of s / sqrt(n)."""
    x = np.asarray(samples, dtype=np.float64)
    return float(x.mean()), float(x.std(ddof=1) / len(x))


def monte_carlo_std(samples):
    """The sample standard deviation s itself, not divided by sqrt(n)."""
    x = np.asarray(samples, dtype=np.float64)
    return float(x.mean()), float(x.std(ddof=1))


def monte_carlo_variance(samples):
    """The variance of the mean s^2 / n (no square root)."""
    x = np.asarray(samples, dtype=np.float64)
    return float(x.mean()), float(x.var(ddof=1) / len(x))


def log_softmax_gradient_sign(logits, action):
    """softmax(z) - onehot(a): the gradient of -log pi."""
    return -log_softmax_gradient(logits, action)


def log_softmax_gradient_no_onehot(logits, action):
    return -library_softmax(np.asarray(logits, dtype=np.float64))


def softmax_gradient(logits, action):
    r""":math:`\partial\, \mathrm{softmax}(z)_a / \partial z = \pi_a(\mathrm{onehot}(a) - \pi)`: the log was forgotten."""
    probs = library_softmax(np.asarray(logits, dtype=np.float64))
    return probs[int(action)] * log_softmax_gradient(logits, action)


def log_softmax_gradient_naive(logits, action):
    """onehot - exp(z)/sum exp(z) without subtracting the maximum."""
    gradient = -softmax_naive(logits)
    gradient[int(action)] += 1.0
    return gradient


def rloo_including_self(rewards):
    """r_i - mean of the whole group (the episode's own reward included)."""
    r = np.asarray(rewards, dtype=np.float64)
    return r - r.mean()


def rloo_divide_by_group(rewards):
    r""":math:`r_i - \frac{1}{G}\sum_{j \ne i} r_j`: divided by G instead of G - 1."""
    r = np.asarray(rewards, dtype=np.float64)
    return r - (r.sum() - r) / len(r)


def rloo_sign(rewards):
    return -rloo_advantages(rewards)


def rloo_baseline_only(rewards):
    """The baseline mean_{j != i} r_j itself instead of the advantage."""
    r = np.asarray(rewards, dtype=np.float64)
    return (r.sum() - r) / (len(r) - 1)


def grpo_population_std(rewards):
    """Divided by the population standard deviation (ddof = 0) instead of the sample one."""
    r = np.asarray(rewards, dtype=np.float64)
    return (r - r.mean()) / (r.std() + 1e-4)


def grpo_no_eps(rewards):
    """No epsilon in the denominator (0/0 = nan when every answer scores the same)."""
    r = np.asarray(rewards, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (r - r.mean()) / r.std(ddof=1)


def grpo_not_centred(rewards):
    """Divided by the standard deviation without subtracting the group mean."""
    r = np.asarray(rewards, dtype=np.float64)
    return r / (r.std(ddof=1) + 1e-4)


def grpo_centred_only(rewards):
    """The group mean subtracted but no division by the standard deviation (Dr. GRPO's advantage)."""
    r = np.asarray(rewards, dtype=np.float64)
    return r - r.mean()


# Grid steps.


def next_cell_wrapping(cell, action, width, height):
    """Moves that wrap around the border (a torus) instead of bumping."""
    dx, dy = ((1, 0), (0, 1), (-1, 0), (0, -1))[int(action)]
    return ((cell[0] + dx) % width, (cell[1] + dy) % height)


def next_cell_y_down(cell, action, width, height):
    """y growing downward (screen coordinates): up and down swapped."""
    swapped = {0: 0, 1: 3, 2: 2, 3: 1}[int(action)]
    return next_cell(cell, swapped, width, height)


def next_cell_swapped_axes(cell, action, width, height):
    """Left/right move y and up/down move x."""
    dx, dy = ((0, 1), (1, 0), (0, -1), (-1, 0))[int(action)]
    x, y = cell[0] + dx, cell[1] + dy
    return (x, y) if 0 <= x < width and 0 <= y < height else tuple(cell)


def next_cell_off_by_one_border(cell, action, width, height):
    """``x <= width`` instead of ``x < width``: one step past the right and top borders allowed."""
    dx, dy = ((1, 0), (0, 1), (-1, 0), (0, -1))[int(action)]
    x, y = cell[0] + dx, cell[1] + dy
    return (x, y) if 0 <= x <= width and 0 <= y <= height else tuple(cell)


def next_cell_no_bump(cell, action, width, height):
    """No border at all: the move always happens."""
    dx, dy = ((1, 0), (0, 1), (-1, 0), (0, -1))[int(action)]
    return (cell[0] + dx, cell[1] + dy)


# Exact objective by enumeration.


def exact_return_horizon_minus_one(mdp, policy, horizon):
    return expected_return(mdp, policy, max(horizon - 1, 0))


def exact_return_horizon_plus_one(mdp, policy, horizon):
    return expected_return(mdp, policy, horizon + 1)


def exact_return_undiscounted(mdp, policy, horizon):
    return expected_return(mdp.with_gamma(1.0), policy, horizon)


def exact_return_terminated_only(mdp, policy, horizon):
    """Only the trajectories that reach a terminal state are counted (the truncated ones dropped)."""
    from ..trajectories import enumerate_trajectories

    return math.fsum(p * t.total_return(mdp.gamma) for t, p in enumerate_trajectories(mdp, policy, horizon) if t.terminated)


def exact_return_most_likely(mdp, policy, horizon):
    """Enumeration that follows only the most likely next state (the slip branch missing)."""
    from ..mdp import TabularMDP

    most_likely = np.argmax(mdp.transitions, axis=2)
    transitions = np.zeros_like(mdp.transitions)
    s_idx, a_idx = np.indices(most_likely.shape)
    transitions[s_idx, a_idx, most_likely] = 1.0
    rewards = np.array(mdp.rewards)
    deterministic = TabularMDP(transitions, rewards, mdp.gamma, mdp.initial, mdp.terminal)
    return expected_return(deterministic, policy, horizon)
