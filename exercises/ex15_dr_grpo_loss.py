r"""Exercise 15 -- Dr. GRPO's loss of a group.

Read: chapter 15, "From grid worlds to language models"
      book/_build/html/chapters/15_language_models.html  (source: book/chapters/15_language_models.md)

Task
----
Write ``dr_grpo_loss(rewards, token_log_probs, mask, max_length)``: the loss whose
gradient is Dr. GRPO's update for one group of :math:`K` answers to the same
prompt (on-policy, no KL penalty).  With the group-centred advantage
:math:`A_i = r_i - \bar r` and the longest possible answer :math:`L`,

.. math:: \text{loss} = -\frac{1}{K L} \sum_{i=1}^{K} A_i \sum_t m_{i,t}
          \log \pi_\theta(o_{i,t} \mid o_{i,<t}),

where :math:`m_{i,t}` is 1 on the tokens of answer :math:`i` and 0 on the
padding after it.  Unlike GRPO, Dr. GRPO divides every answer by the same
constant :math:`L` (not by its own length) and does not divide the advantage
by the group's standard deviation.

Parameters
----------
rewards : 1-d numpy array of float (or a list of numbers), length K >= 2
    The verifier's rewards of the group's answers.
token_log_probs : 2-d numpy array of float (or list of lists), shape (K, T)
    ``token_log_probs[i, t]`` = log pi(o_{i,t} | o_{i,<t}) (<= 0, exactly 0 for a
    token of probability 1); entries after an answer's end are padding and hold
    arbitrary finite numbers (as large as 1e300): ignore them.
mask : 2-d numpy array of float 0/1, shape (K, T)
    1 where ``token_log_probs`` holds a real token.  An answer may be empty (a
    row of 0s): it still counts in K.
max_length : int
    L, the longest possible answer (it may exceed T).

Returns
-------
float (none of the arguments is changed)

Example
-------
rewards (1, 0), token_log_probs ((-0.5, -9.0), (-1.0, -0.5)), mask ((1, 0), (1, 1)),
max_length 2: advantages (1/2, -1/2), sums of log-probs (-0.5, -1.5), so the loss
is -(1/(2 * 2)) * (-0.25 + 0.75) = -0.125.

Grade it
--------
    reinforce-edu grade exercises/ex15_dr_grpo_loss.py
or in a notebook::

    from reinforce_edu.grading import check
    check("dr_grpo_loss", dr_grpo_loss)
"""


def dr_grpo_loss(rewards, token_log_probs, mask, max_length):
    raise NotImplementedError("write dr_grpo_loss: see the docstring of this file")
