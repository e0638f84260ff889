r"""Exercise 12, the REINFORCE loss of a batch: ``reinforce_loss(log_probs, rewards, mask, gamma, reward_to_go=True,
baseline=None)``; the reference is a plain double loop, tested equal to :func:`reinforce_edu.loss.reinforce_loss`."""

from __future__ import annotations

import numpy as np

from ..domains import DISCOUNTS, log_probs
from ..outputs import Number, Returns
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import LONG_REWARDS, NOTES_LOG_PROBS, PADDING, contract, return_mistakes, step_multipliers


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
    total, real = 0.0, 0
    for i in range(n):
        length = int(mask[i].sum()) if use_mask else horizon
        real += length > 0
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
    if batch_reduce != "sum":
        total /= n if batch_reduce == "mean" else max(real, 1)
    return -sign * total


def loss_variant(**switches):
    """A wrong REINFORCE loss: :func:`reinforce_loss` with ``switches`` (see ``_loss``)."""

    def variant(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None):
        with np.errstate(all="ignore"):  # padding as large as 1e300 overflows in the variants that use it
            return _loss(log_probs, rewards, mask, gamma, reward_to_go, baseline, **switches)

    return variant


_SHARED = return_mistakes(loss_variant)

REINFORCE_LOSS = FunctionSpec(
    "reinforce_loss", "reinforce_loss(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None)",
    (Param("log_probs", "array"), Param("rewards", "array"), Param("mask", "array", dtype="bool"), Param("gamma"),
     Param("reward_to_go", keyword=True), Param("baseline", "array", keyword=True)),
    reinforce_loss, Number(name="the loss L"), Returns("float"),
    mistakes=(
        Mistake("sign", "the sign of the loss is flipped: optimisers minimise, so the loss is L = -J = "
                "-sum_t G_t log pi(a_t|s_t); you returned +J", loss_variant(sign=-1.0)),
        *_SHARED[:3],
        Mistake("mean_over_time", "the terms were averaged over time steps: the loss sums over t within an episode "
                "(mean vs sum over time steps) and averages over the N episodes", loss_variant(time_reduce="mean")),
        Mistake("sum_over_episodes", "the episodes were summed: the loss averages over the N episodes of the batch",
                loss_variant(batch_reduce="sum")),
        Mistake("reward_to_go_swapped", "reward_to_go was read backwards: True weights step t by G_t, False by G_0 "
                "(the full return)",
                lambda log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None:
                _loss(log_probs, rewards, mask, gamma, not reward_to_go, baseline)),
        Mistake("ignores_mask", "the padded steps (mask false) were included: only steps with mask[i, t] true exist",
                loss_variant(use_mask=False)),
        Mistake("baseline_added", "the baseline was added: it is subtracted, Psi_t = G_t - b_t",
                loss_variant(baseline_mode="add")),
        Mistake("baseline_ignored", "the baseline was ignored: Psi_t = G_t - b_t",
                loss_variant(baseline_mode="ignore")),
        *_SHARED[3:],
        Mistake("empty_episodes_left_out", "the empty episodes (a mask row of False only) were left out of N: the "
                "loss averages over all N episodes of the batch, empty ones too", loss_variant(batch_reduce="real")),
    ),
)


def loss_case(d, *, episodes=(1, 1), padding=False, gammas=(1.0,), reward_to_go=(True,), baseline=False,
              empty=False, garbage=(0.0, 7.5, -2.0)):
    """A batch: N episodes padded to a common T (padded entries hold ``garbage``), a gamma, the two options."""
    n = d.integer(*episodes)
    horizon = d.integer(2 if padding else 1, 4)
    low = 0 if empty else 1
    lengths = [d.integer(low, horizon - 1) if padding and (i == 0 or d.boolean()) else horizon for i in range(n)]
    if empty and 0 not in lengths:
        lengths[d.integer(0, n - 1)] = 0

    def table(draw_row):
        return [row[:length] + [d.choice(garbage) for _ in range(horizon - length)]
                for row, length in ((draw_row(), length) for length in lengths)]

    case = {"log_probs": table(lambda: log_probs(d, horizon)),
            "rewards": table(lambda: [float(d.integer(-3, 5)) for _ in range(horizon)]),
            "mask": [[t < length for t in range(horizon)] for length in lengths],
            "gamma": d.choice(gammas), "reward_to_go": d.choice(reward_to_go), "baseline": None}
    if baseline:
        case["baseline"] = table(lambda: [float(d.integer(-2, 2)) for _ in range(horizon)])
    return case


def _anything(d, garbage=(0.0, 7.5, -2.0)):
    return loss_case(d, episodes=(1, 4), padding=d.boolean(), gammas=(1.0, 0.9), reward_to_go=(True, False),
                     baseline=d.boolean(), empty=d.integer(0, 3) == 0, garbage=garbage)


_LOSS = ("L = -(1/N) sum_i sum_{t: mask[i,t]} (Psi_t - b_t) log pi(a_t|s_t), with Psi_t = G_t (reward_to_go) or G_0, "
         "G_t = r_t + gamma G_{t+1} computed backward over each episode's real steps; every one of the N episodes "
         "counts, an empty one (no real step) too.")
_NOTES = {"log_probs": [NOTES_LOG_PROBS], "rewards": [[-1.0, -1.0, -1.0, 5.0]], "mask": [[True] * 4], "gamma": 1.0,
          "reward_to_go": True, "baseline": None}
_LONG = {"log_probs": [[-0.5] * 1500], "rewards": [LONG_REWARDS], "mask": [[True] * 1500], "gamma": 0.5,
         "reward_to_go": True, "baseline": None}
_EMPTY = {"log_probs": [[-0.5, 1e300], [0.0, -1.0]], "rewards": [[-1e300, 2.0], [1.0, 3.0]],
          "mask": [[False, False], [True, True]], "gamma": 0.9, "reward_to_go": False, "baseline": None}

EX12 = Exercise(
    12, "reinforce_loss", "reinforce_loss", "The REINFORCE loss of a batch", (CH[11], CH[13]), (REINFORCE_LOSS,),
    (
        Check("notes_example", "the notes' trajectory as a batch of one: the loss is +10.0 (rounded)", 2,
              REINFORCE_LOSS,
              "The loss is minus the objective: L = -(2 log 0.4 + 3 log 0.3 + 4 log 0.5 + 5 log 0.7) = +10.0.", CH[11],
              examples=(_NOTES,)),
        Check("reward_to_go", "one episode, gamma = 1, reward-to-go", 3, REINFORCE_LOSS, _LOSS, CH[11],
              generator=loss_case),
        Check("discounted", "one episode, gamma < 1", 2, REINFORCE_LOSS, _LOSS, CH[11],
              generator=lambda d: loss_case(d, gammas=DISCOUNTS)),
        Check("full_return", "one episode, reward_to_go=False (every step weighted by G_0)", 2, REINFORCE_LOSS, _LOSS,
              CH[13], generator=lambda d: loss_case(d, reward_to_go=(False,))),
        Check("padding", "one episode padded to a longer array (mask)", 2, REINFORCE_LOSS,
              _LOSS + " Padded entries hold arbitrary numbers; ignore them.", CH[11],
              generator=lambda d: loss_case(d, padding=True)),
        Check("baseline", "one episode with a baseline b[i, t]", 2, REINFORCE_LOSS, _LOSS, CH[13],
              generator=lambda d: loss_case(d, baseline=True)),
        Check("batch_average", "batches of 2 to 4 episodes", 2, REINFORCE_LOSS, _LOSS, CH[11],
              generator=lambda d: loss_case(d, episodes=(2, 4))),
        Check("everything", "batches with padding, discounting, both reward_to_go settings and baselines", 2,
              REINFORCE_LOSS, _LOSS, CH[13], hidden=True, generator=_anything, count=30),
        Check("domain", "the whole domain: one episode of one step, empty episodes, episodes of thousands of steps, "
              "log-probabilities of 0, padding holding any finite number (1e300 too), gamma = 0 and 1", 2,
              REINFORCE_LOSS, _LOSS + " Padded entries hold arbitrary numbers; ignore them.", CH[11],
              examples=(_LONG, {**_LONG, "gamma": 1, "reward_to_go": False}, _EMPTY, {**_NOTES, "gamma": 0.0}),
              generator=lambda d: {**_anything(d, garbage=PADDING), "gamma": d.choice((1.0, 0.0, 0.5, 1, 1e-5))},
              count=30),
        contract(REINFORCE_LOSS, CH[11],
                 generator=lambda d: loss_case(d, episodes=(1, 3), padding=True, baseline=True)),
    ),
)
