r"""Exact scores of the policies a trainer produces: :class:`Scorer` and :func:`relative_gap`.

Every policy a trainer produces is a table ``policy[s, a]``, so the :class:`Scorer` scores it exactly with
:func:`~reinforce_edu.values.policy_evaluation` (:math:`J = \rho_0^\top V^\pi`, equation
``eq-expected-return``): no sampling noise in "how good is it".  Two numbers are kept: :math:`J` with the
world's own discount (``gamma = 1`` for the notes' world, where the optimum is :math:`J^* = 2`) and
:math:`J_\gamma` with the training discount.
"""

from __future__ import annotations

import numpy as np

from .mdp import TabularMDP
from .solvers import optimal_return
from .values import check_terminates, policy_evaluation


class Scorer:
    r"""Exact scores of tabular policies on one MDP, with the world's and the training discount.

    ``optimal_return`` and ``optimal_discounted_return`` come from value
    iteration (:func:`~reinforce_edu.solvers.optimal_return`); the score of a
    policy is :math:`J = \rho_0^\top V^\pi` (equation ``eq-expected-return``) with
    :math:`V^\pi` from :func:`~reinforce_edu.values.policy_evaluation` on the live states (the trainers
    score every update, so there is no reachability pass).  Everything runs on the sparse transition
    matrix, so a world too big for dense ``(S, A, S)`` arrays is scored too.

    With ``gamma = 1`` the score is NaN, not a number, when it cannot be trusted: when from some live state
    the policy can loop forever (the value is undefined), and, on a world of at most :attr:`CONDITION_LIMIT`
    states, when it almost never finishes, so that :math:`(I - P_\pi) V = r_\pi` is nearly singular
    (condition number above :attr:`MAX_CONDITION`).  On a bigger world the condition number is not
    computed (exactly it needs a dense SVD); only the first rule applies there.
    """

    #: Above this condition number of :math:`I - P_\pi` (``gamma = 1``) the solve is not trusted and J is NaN.
    MAX_CONDITION = 1e10
    #: The condition number is computed (exactly, from a dense SVD) on worlds of at most this many states.
    CONDITION_LIMIT = 500

    def __init__(self, mdp: TabularMDP, gamma: float):
        self.mdp = mdp
        self.gamma = float(gamma)
        self.discounted_mdp = mdp.with_gamma(gamma)
        self.optimal_return = optimal_return(mdp)
        self.optimal_discounted_return = optimal_return(self.discounted_mdp)
        self._live = np.flatnonzero(~mdp.terminal)

    def condition(self, policy: np.ndarray) -> float:
        r"""The condition number (2-norm) of :math:`I - P_\pi` between the live states.

        From :meth:`~reinforce_edu.mdp.TabularMDP.policy_matrix`, made dense: only for worlds of at most
        :attr:`CONDITION_LIMIT` states.
        """
        if self.mdp.n_states > self.CONDITION_LIMIT:
            raise ValueError(f"the condition number needs a dense SVD: at most {self.CONDITION_LIMIT} states, "
                             f"got {self.mdp.n_states}")
        transition_pi = self.mdp.policy_matrix(policy).toarray()[np.ix_(self._live, self._live)]  # P_pi, (L, L)
        return float(np.linalg.cond(np.eye(len(self._live)) - transition_pi))

    def _exact(self, policy: np.ndarray, mdp: TabularMDP) -> float:
        r"""Exact :math:`J = \rho_0^\top V^\pi` on the live states, or NaN when it is not trustworthy (see
        :class:`Scorer`)."""
        try:
            if mdp.gamma == 1.0 and mdp.n_states <= self.CONDITION_LIMIT:
                if self.condition(policy) > self.MAX_CONDITION:  # almost never ends (or never: infinite)
                    return float("nan")
            elif mdp.gamma == 1.0:  # a big world: only a policy that can loop forever is caught
                check_terminates(mdp, policy, "scoring with gamma = 1", self._live)
            values = policy_evaluation(mdp, policy, states=self._live)  # checked above: no reachability pass
        except (ValueError, RuntimeError, np.linalg.LinAlgError):  # a policy that loops forever; a singular system
            return float("nan")
        return float(mdp.initial @ values)

    def score(self, policy: np.ndarray) -> tuple[float, float]:
        """``(J, J_gamma)`` of a policy table: the exact expected return with each discount.

        Equations ``eq-expected-return`` and ``eq-v-def``.
        """
        return self._exact(policy, self.mdp), self._exact(policy, self.discounted_mdp)


def relative_gap(value: float, optimum: float) -> float:
    """:math:`(J^* - J) / |J^*|`: 0 at the optimum, 0.01 when 1% short (the absolute gap when :math:`J^* = 0`)."""
    scale = abs(optimum) if optimum != 0 else 1.0
    return (optimum - value) / scale
