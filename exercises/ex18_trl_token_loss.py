r"""Exercise 18 -- TRL's normalisation of the token losses.

Read: chapter 16, "The same algorithm in TRL"
      book/_build/html/chapters/16_trl.html  (source: book/chapters/16_trl.md)

Task
----
Write ``trl_token_loss(per_token_loss, mask, loss_type, max_completion_length,
generation_tokens=None, steps_per_generation=1)``: the loss that TRL's
``GRPOTrainer`` makes of one micro-batch's token losses, on one process and
without gradient accumulation.  A micro-batch holds :math:`B` answers, padded
to a width :math:`T`; answer :math:`i` has
:math:`\lvert o_i\rvert = \sum_t m_{i,t}` tokens (possibly none).  Each
``loss_type`` sums :math:`m_{i,t}\,\ell_{i,t}` and divides differently:

* ``"grpo"``: :math:`\frac{1}{B}\sum_i \frac{1}{\max(\lvert o_i\rvert, 1)} \sum_t m_{i,t}\ell_{i,t}`
  (each answer's mean over its own tokens, then the mean over the answers);
* ``"bnpo"``: :math:`\sum_{i,t} m_{i,t}\ell_{i,t} \,/\, \max(\sum_i \lvert o_i\rvert, 1)`
  (the mean over the micro-batch's tokens);
* ``"dr_grpo"``: :math:`\sum_{i,t} m_{i,t}\ell_{i,t} \,/\, (B H)` with :math:`H` =
  ``max_completion_length``;
* ``"dapo"``: :math:`\sum_{i,t} m_{i,t}\ell_{i,t} \,/\, \big(\max(n, 1) / S\big)`,
  with :math:`n` = ``generation_tokens`` the completion tokens of the
  whole generation batch and :math:`S` = ``steps_per_generation`` the
  micro-batches it is cut into (TRL clamps :math:`n` at 1 first,
  then divides by :math:`S`).

An empty answer adds nothing to the sum and still counts in :math:`B`; a
micro-batch without any token has loss 0.

Parameters
----------
per_token_loss : 2-d numpy array of float64, shape (B, T), B >= 1, T >= 1
    ``per_token_loss[i, t]`` = :math:`\ell_{i,t}`, the loss of token t of answer i
    (any sign).  Entries where ``mask`` is 0 are padding and hold arbitrary
    finite numbers (as large as 1e300): ignore them.
mask : 2-d numpy array of float64, shape (B, T)
    1.0 on an answer's tokens, then 0.0 on the padding after its end.  A row may
    be all 0 (an empty answer), and every answer may be shorter than T.
loss_type : str
    One of ``"grpo"``, ``"bnpo"``, ``"dr_grpo"``, ``"dapo"``.
max_completion_length : int
    :math:`H`, the longest answer the sampler may write; H >= T (it may exceed T).
generation_tokens : int >= 0, or None
    :math:`n`, at least this micro-batch's own tokens.  ``None``:
    the micro-batch is the whole generation batch (then ``steps_per_generation``
    is 1), so :math:`n` is its own number of tokens.
steps_per_generation : int, 1 to 4
    :math:`S`.  ``generation_tokens`` and ``steps_per_generation`` change
    ``"dapo"`` only.

Returns
-------
float (none of the arguments is changed)

Example
-------
Two answers of one and three tokens, mask ((1, 0, 0), (1, 1, 1)), H = 3, every
token loss 1: grpo, bnpo and dapo give 1 and dr_grpo 4/6.  With the one-token
answer's loss 2: grpo (2 + 1) / 2 = 1.5, bnpo and dapo (2 + 3) / 4 = 1.25,
dr_grpo 5/6.

Grade it
--------
    reinforce-edu grade exercises/ex18_trl_token_loss.py
or in a notebook::

    from reinforce_edu.grading import check
    check("trl_token_loss", trl_token_loss)
"""


def trl_token_loss(per_token_loss, mask, loss_type, max_completion_length, generation_tokens=None,
                   steps_per_generation=1):
    raise NotImplementedError("write trl_token_loss: see the docstring of this file")
