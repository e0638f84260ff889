r"""Exercise 12 -- The REINFORCE loss of a batch of episodes.

Read: chapter 11, "The REINFORCE training loop"          book/_build/html/chapters/11_training_loop.html
      chapter 13, "Reward-to-go, baselines and variance" book/_build/html/chapters/13_variance.html
      (sources: book/chapters/11_training_loop.md, book/chapters/13_variance.md)

Task
----
Write ``reinforce_loss(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None)``:
the loss whose gradient is minus the policy-gradient estimate of a batch of
:math:`N` episodes padded to a common length :math:`T`,

.. math:: L(\theta) = -\frac{1}{N} \sum_{i=1}^{N} \sum_{t < T_i} \big(\Psi^{(i)}_t - b^{(i)}_t\big)\,
   \log \pi_\theta(a^{(i)}_t \mid s^{(i)}_t),

where :math:`T_i \ge 0` is the real length of episode :math:`i` (``mask[i, t]`` is
true for :math:`t < T_i` and false on the padding after it; an empty episode,
:math:`T_i = 0`, still counts in :math:`N`), and

* with ``reward_to_go=True``: :math:`\Psi_t = G_t = r_t + \gamma G_{t+1}`,
  the return from step t onward, computed backward over the episode's real steps
  (the notes' loop);
* with ``reward_to_go=False``: :math:`\Psi_t = G_0`, the episode's whole return, at every step;
* ``baseline`` is None (no baseline, :math:`b = 0`) or an array (N, T) of :math:`b^{(i)}_t`.

Sum over time steps, average over episodes, no :math:`\gamma^t` factor, and
the minus sign (optimisers minimise).  Padded entries of the arrays hold
arbitrary finite numbers (as large as 1e300): ignore them.  A real
log-probability can be exactly 0 (an action of probability 1).  Episodes can
be thousands of steps long: compute :math:`G_t` in a loop, and never divide
by :math:`\gamma^t`, which underflows to 0.

Parameters
----------
log_probs : numpy array of float (N, T), N >= 1
    ``log_probs[i, t]`` = :math:`\log \pi_\theta(a_t \mid s_t)` of episode i
rewards : numpy array of float (N, T); ``rewards[i, t]`` = :math:`r_t` of episode i
mask : numpy array of bool (N, T), true on a prefix of each row
gamma : float in [0, 1]
reward_to_go : bool
baseline : None or numpy array of float (N, T)

Returns
-------
float (none of the arrays is changed)

Example (the notes' trajectory as a batch of one)
-------
    -(2 log 0.4 + 3 log 0.3 + 4 log 0.5 + 5 log 0.7) = +10.0 (rounded)

Grade it
--------
    reinforce-edu grade exercises/ex12_reinforce_loss.py
or in a notebook::

    from reinforce_edu.grading import check
    check("reinforce_loss", reinforce_loss)
"""


def reinforce_loss(log_probs, rewards, mask, gamma, reward_to_go=True, baseline=None):
    raise NotImplementedError("write reinforce_loss: see the docstring of this file")
