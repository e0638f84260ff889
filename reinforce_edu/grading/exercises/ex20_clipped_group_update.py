r"""Exercise 20, the exact expected clipped update of one group: ``expected_clipped_update(logits, old_logits,
rewards, group_size, clip_epsilon)`` for a tabular softmax over two-token answers; the reference is
:func:`reinforce_edu.ppo_clip.exact_clipped_update` (RLOO, per-token ratio) on
:func:`reinforce_edu.sequences.reward_table_task`; the mistakes are the clip regardless of the advantage's sign,
no ratio weight, the sequence ratio, no clip, the batch-mean baseline, the score at the old policy, no 1/K and
the sign."""

from __future__ import annotations

import itertools

import numpy as np

from ...ppo_clip import exact_clipped_update
from ...sequences import reward_table_task
from ...softmax import softmax_policy
from ..outputs import Matrix, Returns
from ..spec import CHAPTERS as CH
from ..spec import Check, Exercise, FunctionSpec, Mistake, Param
from ._common import contract


def _with_end(logits):
    """The (V + 1, V) table with the task's END row (never visited: its logits do not matter) appended."""
    logits = np.asarray(logits, dtype=np.float64)
    return np.vstack([logits, np.zeros((1, logits.shape[1]))])


def expected_clipped_update(logits, old_logits, rewards, group_size, clip_epsilon, *, ratio="token",
                            clip=True):
    r""":math:`\mathbb{E}_{\text{groups} \sim \pi_{\text{old}}}[\nabla_\theta L^{\text{clip}}]` with RLOO's
    advantage, shape (V + 1, V): :func:`reinforce_edu.ppo_clip.exact_clipped_update` on the two-token task of
    ``rewards``."""
    task = reward_table_task(rewards)
    update = exact_clipped_update(task, _with_end(logits), _with_end(old_logits), "rloo", int(group_size),
                                  clip_epsilon if clip else None, ratio)
    return update.expected_update.reshape(task.n_states, task.n_actions)[:-1]


def _scaled(factor, **options):
    """The reference times ``factor`` (the batch mean is (K - 1) / K times RLOO; no 1/K is K times; the sign -1)."""
    def variant(logits, old_logits, rewards, group_size, clip_epsilon):
        scale = factor(int(group_size)) if callable(factor) else factor
        return scale * expected_clipped_update(logits, old_logits, rewards, group_size, clip_epsilon, **options)
    return variant


def _by_enumeration(logits, old_logits, rewards, group_size, clip_epsilon, *, clip="sign", weight=True,
                    scores_at="new"):
    """The expected update with one slip in the per-term gradient, by enumerating every ordered group.

    By symmetry the group mean of the K terms has the expectation of answer 1's term: sum over answer o_1 and the
    others of P_old(group) * [A_1 rho keep] * score of o_1's tokens.  ``clip``: ``"sign"`` (right), ``"any"`` (zero
    whenever rho leaves [1 - eps, 1 + eps]); ``weight``: rho in the gradient or not; ``scores_at``: the score at
    theta (right) or at theta_old.
    """
    z, z_old = np.asarray(logits, dtype=np.float64), np.asarray(old_logits, dtype=np.float64)
    table = np.asarray(rewards, dtype=np.float64)
    v, k = table.shape[0], int(group_size)
    policy, old = softmax_policy(z), softmax_policy(z_old)
    answers = [(a, b) for a in range(v) for b in range(v)]
    p_old = np.array([old[0, a] * old[1 + a, b] for a, b in answers])
    r = np.array([table[a, b] for a, b in answers])
    positive, negative = np.zeros(len(answers)), np.zeros(len(answers))
    for group in itertools.product(range(len(answers)), repeat=k):
        first, others = group[0], group[1:]
        advantage = r[first] - r[list(others)].mean()  # RLOO
        weight_of_group = float(np.prod(p_old[list(group)]))
        positive[first] += weight_of_group * max(advantage, 0.0)
        negative[first] += weight_of_group * min(advantage, 0.0)
    score_policy = policy if scores_at == "new" else old
    eps = np.inf if clip_epsilon is None else float(clip_epsilon)
    update = np.zeros_like(z)
    for o, (a, b) in enumerate(answers):
        for state, token in ((0, a), (1 + a, b)):
            rho = policy[state, token] / old[state, token]
            inside = 1.0 - eps <= rho <= 1.0 + eps
            keep_positive = inside if clip == "any" else rho <= 1.0 + eps
            keep_negative = inside if clip == "any" else rho >= 1.0 - eps
            coefficient = (positive[o] * keep_positive + negative[o] * keep_negative) * (rho if weight else 1.0)
            update[state] += coefficient * (np.eye(v)[token] - score_policy[state])
    return update


def _enumerated(**slips):
    return lambda *args: _by_enumeration(*args, **slips)


CLIPPED_UPDATE = FunctionSpec(
    "expected_clipped_update", "expected_clipped_update(logits, old_logits, rewards, group_size, clip_epsilon)",
    (Param("logits", "array"), Param("old_logits", "array"), Param("rewards", "array"), Param("group_size"),
     Param("clip_epsilon")),
    expected_clipped_update, Matrix(name="the expected update", element="update[{}, {}]"), Returns("array"),
    mistakes=(
        Mistake("clip_regardless_of_sign", "the term was clipped whenever rho left [1 - eps, 1 + eps]: the min "
                "removes the gradient only where it would push further, A > 0 with rho > 1 + eps or A < 0 with "
                "rho < 1 - eps", _enumerated(clip="any")),
        Mistake("no_clip", "the clip was ignored: where A > 0 and rho > 1 + eps (or A < 0 and rho < 1 - eps) the "
                "min(rho A, clip(rho) A) is the constant clip(rho) A, whose gradient is 0",
                lambda *args: expected_clipped_update(*args, clip=False)),
        Mistake("no_ratio_weight", "the gradient of rho A is A rho grad log pi: the ratio weight rho is missing "
                "(A grad log pi is the gradient at theta = theta_old only)", _enumerated(weight=False)),
        Mistake("sequence_ratio", "one ratio per answer, pi(o)/pi_old(o), was used for every token: PPO's and "
                "GRPO's ratio is per token, rho_t = pi(o_t | o_<t) / pi_old(o_t | o_<t)",
                _scaled(1.0, ratio="sequence")),
        Mistake("score_at_old_policy", "the score grad log pi was taken at theta_old: the update is the gradient "
                "at theta (logits), onehot(o_t) - softmax(logits[state])", _enumerated(scores_at="old")),
        Mistake("batch_mean_baseline", "the advantage used the group mean, r_i - mean(r), which is (K - 1)/K "
                "times RLOO's: A_i = r_i - (1/(K-1)) sum_{j != i} r_j", _scaled(lambda k: (k - 1) / k)),
        Mistake("sum_over_the_group", "the K terms of a group were summed, not averaged: the surrogate is (1/K) "
                "sum_i sum_t min(...)", _scaled(lambda k: k)),
        Mistake("sign", "the sign is flipped: this is the gradient of the loss -L; the update is the gradient of "
                "the surrogate L itself (ascent)", _scaled(-1.0)),
    ),
)

#: Clip ranges of the checks (None: no clip).
CLIPS = (0.2, 0.1, 0.3, 0.5)
#: (V, K) pairs: at most 4^4 = 256 ordered groups, so a brute-force sum stays fast.
SHAPES = ((2, 2), (2, 3), (3, 2))


def _on_the_edge(case):
    """The first (state, token) whose ratio lies within 1e-9 of 1 - eps or 1 + eps (where the min's derivative is
    not defined), or None."""
    if case["clip_epsilon"] is None:
        return None
    rho = softmax_policy(np.array(case["logits"])) / softmax_policy(np.array(case["old_logits"]))
    edge = np.minimum(np.abs(rho - (1 + case["clip_epsilon"])), np.abs(rho - (1 - case["clip_epsilon"]))) < 1e-9
    return tuple(int(k) for k in np.argwhere(edge)[0]) if edge.any() else None


def group_case(d, *, on_policy=False, spread=4, clips=CLIPS, shapes=SHAPES, equal=False):
    """Logits and old logits (quarters; the old ones ``spread`` quarters away at most), a reward table (ints or
    quarters, not all equal unless ``equal``), K and the clip range."""
    v, k = d.choice(shapes)
    logits = [[d.integer(-8, 8) / 4 for _ in range(v)] for _ in range(v + 1)]
    old = [list(row) for row in logits] if on_policy else \
        [[z + d.integer(-spread, spread) / 4 for z in row] for row in logits]
    scale = d.choice((1, 0.25))
    rewards = [[d.integer(-2, 3) * scale for _ in range(v)] for _ in range(v)]
    if equal:
        rewards = [[rewards[0][0]] * v for _ in range(v)]
    elif len({r for row in rewards for r in row}) == 1:
        rewards[-1][-1] += 1
    if scale == 1 and d.boolean():
        rewards = [[int(r) for r in row] for row in rewards]
    case = {"logits": logits, "old_logits": old, "rewards": rewards, "group_size": k,
            "clip_epsilon": d.choice(clips)}
    edge = _on_the_edge(case)
    while edge is not None:  # move that old logit by 1/8 until no ratio sits on the clip's edge
        case["old_logits"][edge[0]][edge[1]] += 0.125
        edge = _on_the_edge(case)
    return case


def _anything(d):
    return group_case(d, on_policy=d.integer(0, 4) == 0, spread=d.choice((4, 24)), clips=CLIPS + (None, 0.01, 0.9),
                      equal=d.integer(0, 5) == 0)


_UPDATE = ("E over ordered groups o_1..o_K drawn i.i.d. from pi_old of the gradient at theta = logits of (1/K) sum_i "
           "sum_t min(rho_{i,t} A_i, clip(rho_{i,t}, 1 - eps, 1 + eps) A_i), with A_i = r_i - mean of the other "
           "rewards (RLOO) and rho_{i,t} = pi(o_{i,t} | o_{i,<t}) / pi_old(o_{i,t} | o_{i,<t}): each term "
           "contributes A_i rho_{i,t} (onehot(o_{i,t}) - pi(.|state)) to its state's row, or 0 where the clip is "
           "active (A_i > 0 and rho > 1 + eps, or A_i < 0 and rho < 1 - eps).")
_WORKED = {"logits": [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]], "old_logits": [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
           "rewards": [[1.0, 0.0], [0.0, 0.0]], "group_size": 2, "clip_epsilon": 0.2}
_WORKED_OFF = {"logits": [[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]], "old_logits": [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
               "rewards": [[1.0, 0.0], [0.0, 0.0]], "group_size": 2, "clip_epsilon": 0.2}

EX20 = Exercise(
    20, "clipped_group_update", "clipped_group_update", "The exact expected clipped update of one group", (CH[16],),
    (CLIPPED_UPDATE,),
    (
        Check("worked_example", "two tokens, uniform policy, only the answer (a, a) pays 1, K = 2; then theta moved",
              2, CLIPPED_UPDATE, "At theta = theta_old every ratio is 1 and the update is the on-policy RLOO update: "
              "E[A_1 | o_1 = (a, a)] = 1 - 1/4 and P_old(a, a) = 1/4; with theta's first row (1, 0) the first token's "
              "ratio for a is 2 e / (e + 1) = 1.46 > 1.2, so the positive advantages of answers starting with a are "
              "clipped there.", CH[16], examples=(_WORKED, _WORKED_OFF)),
        Check("on_policy", "theta = theta_old: every ratio is 1 (the first step after a generation)", 2,
              CLIPPED_UPDATE, _UPDATE + " At theta = theta_old nothing is clipped.", CH[16],
              generator=lambda d: group_case(d, on_policy=True)),
        Check("clipped", "theta != theta_old: ratios on both sides of the clip range", 4, CLIPPED_UPDATE, _UPDATE,
              CH[16], generator=group_case),
        Check("no_clip", "clip_epsilon = None: the importance-weighted update, nothing clipped", 1, CLIPPED_UPDATE,
              _UPDATE + " With clip_epsilon None nothing is clipped.", CH[16],
              generator=lambda d: group_case(d, clips=(None,))),
        Check("all_equal", "every answer has the same reward (every advantage is 0)", 1, CLIPPED_UPDATE, _UPDATE,
              CH[16], generator=lambda d: group_case(d, equal=True)),
        Check("far_ratios", "old logits far from the new ones (ratios up to e^12)", 2, CLIPPED_UPDATE, _UPDATE, CH[16],
              generator=lambda d: group_case(d, spread=24), hidden=True),
        Check("domain", "the whole domain: K = 2 to 4, two and three tokens, clip ranges 0.01 to 0.9 and None, "
              "negative and equal rewards, ratios far from 1", 2, CLIPPED_UPDATE, _UPDATE, CH[16],
              examples=(
                  {"logits": [[0.5, -0.5], [1.0, 0.0], [0.0, 2.0]], "old_logits": [[0.0, 0.0], [0.0, 1.0], [0.5, 0.5]],
                   "rewards": [[2, -1], [0, 1]], "group_size": 4, "clip_epsilon": 0.1},
                  {"logits": [[3.0, -3.0], [0.0, 0.0], [-2.0, 2.0]], "old_logits": [[-3.0, 3.0], [0.0, 0.0],
                                                                                    [2.0, -2.0]],
                   "rewards": [[1.0, -1.0], [-1.0, 1.0]], "group_size": 3, "clip_epsilon": 0.9},
                  {"logits": [[0.25, 0.0, -0.25], [0.0, 0.5, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]],
                   "old_logits": [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
                   "rewards": [[0, 1, 0], [1, 0, 0.5], [0, 0, 2]], "group_size": 2, "clip_epsilon": None}),
              generator=_anything, count=30),
        contract(CLIPPED_UPDATE, CH[16], generator=group_case),
    ),
)
