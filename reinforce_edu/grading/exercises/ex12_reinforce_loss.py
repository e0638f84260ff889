r"""Exercise 12, the REINFORCE loss of a batch.

``reinforce_loss(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None)``.

The reference is a plain double loop (tested equal to :func:`reinforce_edu.loss.reinforce_loss`); the known
mistakes are the sign, r_t for G_t, forward returns, gamma^t, means instead of sums, the mask or the baseline
misused.  Then the checks, each worth points.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from ...returns import discounted_returns
from ...strategies import DISCOUNTS, Arg, draw_container, draw_scalar, log_probabilities, small_ints
from ..cases import lit
from ..outputs import Number
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake
from ._common import NOTES_LOG_PROBS, normalised, shifted_power_returns, step_multipliers


def reinforce_loss(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None):
    r"""The batch REINFORCE loss.

    .. math:: L = -\frac1N \sum_i \sum_{t < T_i} (\Psi^{(i)}_t - b^{(i)}_t) \log \pi(a^{(i)}_t|s^{(i)}_t)

    :math:`\Psi_t = G_t` with reward-to-go, :math:`G_0` without; padded steps
    (``mask`` false) are ignored.  A plain double loop: the same number as
    :func:`reinforce_edu.loss.reinforce_loss` (the tests check it).
    """
    return _loss(log_probs, rewards, mask, gamma, reward_to_go, baseline)


def _loss(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None, *, sign=1.0, weights=None,
          time_reduce="sum", batch_reduce="mean", gamma_t=False, use_mask=True, baseline_mode="subtract",
          discount=True, returns_of=None):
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
        psi = step_multipliers(rewards[i, :length], g, kind) if returns_of is None else \
            returns_of(list(rewards[i, :length]), g)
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


@st.composite
def loss_cases(draw, episodes=(1, 1), padding=False, gammas=(1.0,), reward_to_go=(True,), baseline=False):
    n = draw(st.integers(*episodes))
    horizon = draw(st.integers(2 if padding else 1, 4))
    lengths = [draw(st.integers(1, horizon - 1)) if padding and (i == 0 or draw(st.booleans())) else horizon
               for i in range(n)]
    rewards = [[draw(small_ints()) for _ in range(horizon)] for _ in range(n)]
    log_probs = [[draw(log_probabilities()) for _ in range(horizon)] for _ in range(n)]
    case = {"log_probs": log_probs, "rewards": rewards, "lengths": lengths,
            "gamma": draw(st.sampled_from(gammas)), "reward_to_go": draw(st.sampled_from(reward_to_go)),
            "baseline": None}
    if baseline:
        case["baseline"] = [[draw(small_ints(min_value=-2, max_value=2)) for _ in range(horizon)] for _ in range(n)]
    return case


@st.composite
def _any_loss_cases(draw):
    return draw(loss_cases(episodes=(1, 4), padding=draw(st.booleans()), gammas=(1.0, 0.9),
                            reward_to_go=(True, False), baseline=draw(st.booleans())))


def _mask(case):
    horizon = len(case["rewards"][0])
    return np.array([[t < length for t in range(horizon)] for length in case["lengths"]])


#: The domain of each argument, declared once: every check draws from it (``_domain_cases`` from all of it).
DOMAIN = (
    Arg("log_probs", types=("ndarray", "list"), elements=("float",), lengths=(1, 4), values=(-3.0, 0.0)),
    Arg("rewards", types=("ndarray", "list"), elements=("int", "float"), lengths=(1, 4), values=(-3, 5)),
    Arg("gamma", types=("float", "int"), values=(0.0, 1.0), boundaries=(0.0, 1.0)),
)


@st.composite
def _domain_cases(draw):
    case = draw(loss_cases(episodes=(1, 4), padding=draw(st.booleans()), gammas=(0.9,),
                           reward_to_go=(True, False), baseline=draw(st.booleans())))
    case["gamma"] = draw_scalar(draw, DOMAIN[2], choices=DISCOUNTS)
    if draw(st.booleans()):
        case["rewards"] = [[int(r) for r in row] for row in case["rewards"]]
    case["types"] = {"log_probs": draw_container(draw, DOMAIN[0]), "rewards": draw_container(draw, DOMAIN[1])}
    return case


def _array(case, name):
    kind = case.get("types", {}).get(name, "ndarray")
    return np.array(case[name]) if kind == "ndarray" else [list(row) for row in case[name]]


def loss_build(case):
    baseline = None if case["baseline"] is None else np.array(case["baseline"], dtype=float)
    log_probs, rewards = _array(case, "log_probs"), _array(case, "rewards")
    args = (log_probs, rewards, _mask(case), case["gamma"])
    return args, {"reward_to_go": case["reward_to_go"], "baseline": baseline}


def _loss_code(case):
    baseline = "None" if case["baseline"] is None else "baseline"
    types = case.get("types", {})
    lines = ["import numpy as np"] + [
        f"{name} = {lit(case[name])}" if types.get(name, "ndarray") == "list"
        else f"{name} = np.array({lit(case[name])})" for name in ("log_probs", "rewards")]
    lines.append(f"mask = np.array({lit(_mask(case).tolist())})")
    if case["baseline"] is not None:
        lines.append(f"baseline = np.array({lit(case['baseline'])})")
    lines.append(f"reinforce_loss(log_probs, rewards, mask, gamma={lit(case['gamma'])}, "
                 f"reward_to_go={case['reward_to_go']}, baseline={baseline})")
    return lines


REINFORCE_LOSS = FunctionSpec(
    name="reinforce_loss",
    signature="reinforce_loss(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None)",
    build=loss_build,
    code=_loss_code,
    reference=reinforce_loss,
    output=Number(name="the loss L"),
    mistakes=(
        Mistake("sign", "the sign of the loss is flipped: optimisers minimise, so the loss is L = -J = "
                "-sum_t G_t log pi(a_t|s_t); you returned +J", loss_variant(sign=-1.0)),
        Mistake("r_t_instead_of_G_t", "r_t was used instead of G_t: each log pi(a_t|s_t) is weighted by the return "
                "from t onward, not by the single reward r_t", loss_variant(weights="r")),
        Mistake("forward_returns", "the returns were accumulated forward (G = r + gamma G from t = 0 upward); "
                "G_t must be computed backward from the end of each episode", loss_variant(weights="forward")),
        Mistake("gamma_t", "each step was multiplied by gamma^t: the notes' loss (and this exercise) has no gamma^t "
                "factor (chapter 14 discusses it)", loss_variant(gamma_t=True)),
        Mistake("mean_over_time", "the terms were averaged over time steps: the loss sums over t within an episode "
                "(mean vs sum over time steps) and averages over the N episodes", loss_variant(time_reduce="mean")),
        Mistake("sum_over_episodes", "the episodes were summed: the loss averages over the N episodes of the batch",
                loss_variant(batch_reduce="sum")),
        Mistake("reward_to_go_swapped", "reward_to_go was read backwards: True weights step t by G_t, False by G_0 "
                "(the full return)", loss_other_return),
        Mistake("ignores_mask", "the padded steps (mask false) were included: only steps with mask[i, t] true exist",
                loss_variant(use_mask=False)),
        Mistake("baseline_added", "the baseline was added: it is subtracted, Psi_t = G_t - b_t",
                loss_variant(baseline_mode="add")),
        Mistake("baseline_ignored", "the baseline was ignored: Psi_t = G_t - b_t",
                loss_variant(baseline_mode="ignore")),
        Mistake("forgotten_gamma", "gamma was forgotten in G_t", loss_variant(discount=False)),
        Mistake("gamma_power_plus_one", "gamma^(t+1) was used where gamma^t is meant inside G_t: every reward is "
                "discounted once too often; G_t = r_t + gamma r_{t+1} + ...",
                loss_variant(returns_of=shifted_power_returns)),
        Mistake("normalised_returns", "the returns G_t were normalised (mean 0, standard deviation 1); the task "
                "asks for the raw returns", loss_variant(returns_of=lambda r, g: normalised(discounted_returns(r, g)))),
    ),
)

_LOSS = ("L = -(1/N) sum_i sum_{t: mask[i,t]} (Psi_t - b_t) log pi(a_t|s_t), with Psi_t = G_t (reward_to_go) or G_0, "
         "G_t = r_t + gamma G_{t+1} computed backward over each episode's real steps.")

EX12 = Exercise(
    12, "reinforce_loss", "reinforce_loss", "The REINFORCE loss of a batch", (CH[11], CH[13]), (REINFORCE_LOSS,),
    (
        Check("notes_example", "the notes' trajectory as a batch of one: the loss is +10.0 (rounded)", 2,
              REINFORCE_LOSS,
              "The loss is minus the objective: L = -(2 log 0.4 + 3 log 0.3 + 4 log 0.5 + 5 log 0.7) = +10.0.", CH[11],
              examples=({"log_probs": [NOTES_LOG_PROBS], "rewards": [[-1.0, -1.0, -1.0, 5.0]], "lengths": [4],
                         "gamma": 1.0, "reward_to_go": True, "baseline": None},)),
        Check("reward_to_go", "one episode, gamma = 1, reward-to-go", 3, REINFORCE_LOSS, _LOSS, CH[11],
              strategy=loss_cases()),
        Check("discounted", "one episode, gamma < 1", 2, REINFORCE_LOSS, _LOSS, CH[11],
              strategy=loss_cases(gammas=DISCOUNTS)),
        Check("full_return", "one episode, reward_to_go=False (every step weighted by G_0)", 2, REINFORCE_LOSS, _LOSS,
              CH[13], strategy=loss_cases(reward_to_go=(False,))),
        Check("padding", "one episode padded to a longer array (mask)", 2, REINFORCE_LOSS,
              _LOSS + " Padded entries hold garbage; ignore them.", CH[11], strategy=loss_cases(padding=True)),
        Check("baseline", "one episode with a baseline b[i, t]", 2, REINFORCE_LOSS, _LOSS, CH[13],
              strategy=loss_cases(baseline=True)),
        Check("batch_average", "batches of 2 to 4 episodes", 2, REINFORCE_LOSS, _LOSS, CH[11],
              strategy=loss_cases(episodes=(2, 4))),
        Check("everything", "batches with padding, discounting, both reward_to_go settings and baselines", 2,
              REINFORCE_LOSS, _LOSS, CH[13], hidden=True, strategy=_any_loss_cases(), max_examples=60),
        Check("domain", "the whole declared domain: arrays and lists, int rewards, gamma = 0 and 1, one episode of "
              "one step", 2, REINFORCE_LOSS, _LOSS, CH[11], strategy=_domain_cases(), max_examples=60),
    ),
)
