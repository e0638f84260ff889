r"""Exercise 20 -- the exact expected clipped update of one group.

Read: chapter 16, "The same algorithm in TRL" (the ratio and the clip: chapter 15,
      "From grid worlds to language models")
      book/_build/html/chapters/16_trl.html  (source: book/chapters/16_trl.md)

Task
----
A tiny token task: every answer is two tokens :math:`o = (o_1, o_2)`, each one of
:math:`V` tokens :math:`0, \dots, V-1`, and the verifier pays
:math:`R(o)` = ``rewards[o_1, o_2]``.  The policy is a tabular softmax over the
prefixes: row 0 of ``logits`` gives the first token,
:math:`\pi_\theta(o_1) = \mathrm{softmax}(\text{logits}[0])[o_1]`, and row
:math:`1 + o_1` the second, :math:`\pi_\theta(o_2 \mid o_1) =
\mathrm{softmax}(\text{logits}[1 + o_1])[o_2]`.

GRPO-style training draws a group of :math:`K` answers independently from
:math:`\pi_{\text{old}}` (``old_logits``) and, at a later step at
:math:`\theta` (``logits``), ascends the clipped surrogate

.. math:: L(\theta) = \frac{1}{K}\sum_{i=1}^{K}\sum_{t=1}^{2}
          \min\big(\rho_{i,t} A_i,\ \mathrm{clip}(\rho_{i,t}, 1-\epsilon, 1+\epsilon) A_i\big),
          \qquad \rho_{i,t} = \frac{\pi_\theta(o_{i,t} \mid o_{i,<t})}{\pi_{\text{old}}(o_{i,t} \mid o_{i,<t})},

with RLOO's advantage :math:`A_i = r_i - \frac{1}{K-1}\sum_{j \ne i} r_j`.
Write ``expected_clipped_update(logits, old_logits, rewards, group_size,
clip_epsilon)``: the exact expectation, over every ordered group drawn from
:math:`\pi_{\text{old}}`, of the gradient :math:`\nabla_\theta L(\theta)` with
the group held fixed, as a table of the shape of ``logits``.  Enumerate the
groups (at most 256 here); the gradient of one term is yours to derive (where is
it 0?).

Parameters
----------
logits : 2-d numpy array of float64, shape (V + 1, V), V = 2 or 3
    :math:`\theta`: row 0 for the first token, row 1 + a for the second token
    after a first token a.
old_logits : 2-d numpy array of float64, shape (V + 1, V)
    :math:`\theta_{\text{old}}`, the policy that drew the group (ratios may be far
    from 1: up to about :math:`e^{12}`).
rewards : 2-d numpy array of float64, shape (V, V)
    ``rewards[a, b]`` = R((a, b)); any sign, possibly all equal.
group_size : int, 2 to 4
    K.
clip_epsilon : float in (0, 1), or None
    :math:`\epsilon`; ``None``: no clip (the plain importance-weighted
    surrogate :math:`\frac1K\sum_i\sum_t \rho_{i,t} A_i`).  No ratio of the
    checks lies within 1e-9 of :math:`1 \pm \epsilon`.

Returns
-------
numpy array of float64, shape (V + 1, V): the expected update, the gradient with
respect to each entry of ``logits`` (the arguments are left unchanged)

Example
-------
V = 2, every logit 0 (uniform), only the answer (0, 0) pays 1, K = 2,
clip_epsilon 0.2, logits = old_logits: every ratio is 1, so this is the
on-policy RLOO update.  P_old((0, 0)) = 1/4 and E[A_1 | o_1 = (0, 0)] = 1 - 1/4, so
the answer (0, 0) adds 3/16 * (onehot(0) - (1/2, 1/2)) to rows 0 and 1, and the
other answers' negative advantages add the rest.

Grade it
--------
    reinforce-edu grade exercises/ex20_clipped_group_update.py
or in a notebook::

    from reinforce_edu.grading import check
    check("clipped_group_update", expected_clipped_update)
"""


def expected_clipped_update(logits, old_logits, rewards, group_size, clip_epsilon):
    raise NotImplementedError("write expected_clipped_update: see the docstring of this file")
