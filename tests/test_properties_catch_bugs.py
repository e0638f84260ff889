"""The property tests can fail: the same properties, run against deliberately broken implementations.

Each case runs one ``check_*`` function of ``properties.py`` -- the function
``test_properties.py`` runs against the library -- with one implementation
swapped for a broken one from ``broken_implementations.py``, under
Hypothesis.  The test expects Hypothesis to falsify the property, checks that
the shrunk counterexample is reported (the exception's notes start with
"Falsifying example", or "Failing test case" in newer Hypothesis), prints it, and checks that the
counterexample shows the bug's trigger (a discount below one, a slip, a non-zero gradient, a random
return).

Smaller worlds and sample sizes than in ``test_properties.py`` keep the
shrinking quick; the bounds are the same functions of ``N`` and the exact
moments, so they are just as rigorous.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pytest
from broken_implementations import (
    enumerate_dropping_slip,
    estimate_reusing_one_sample,
    gradient_with_sign_flipped,
    returns_forgetting_gamma,
)
from hypothesis import Phase, given, settings
from hypothesis import strategies as st
from properties import (
    check_enumeration_matches_dp,
    check_gradient_unbiased,
    check_mc_error_rate,
    check_mc_estimate,
    check_probabilities_sum_to_one,
    estimator_with_returns,
    exact_distribution,
    return_statistic,
)

from reinforce_edu.objective import expected_return_gradient
from reinforce_edu.strategies import problems

#: Falsify-and-shrink settings: deterministic, no example database, no slow "explain" phase, one bug reported.
CATCH = settings(
    derandomize=True,
    database=None,
    max_examples=200,
    deadline=None,
    print_blob=True,
    report_multiple_bugs=False,
    phases=(Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink),
)

small = problems(max_trajectories=300, max_horizon=4)
seeds = st.integers(0, 2**32 - 1)


def _has_random_return(problem) -> bool:
    law = exact_distribution(problem.mdp, problem.policy, problem.horizon, return_statistic(problem.mdp))
    return float(law.variance) > 0


@dataclass(frozen=True)
class Case:
    name: str
    check: Callable  # (problem, seed) -> None, raising AssertionError when the property fails
    strategy: st.SearchStrategy
    trigger: Callable  # (shrunk problem) -> bool: the counterexample shows the bug
    trigger_text: str


CASES = [
    Case("returns that forget gamma, enumeration vs DP",
         lambda p, s: check_enumeration_matches_dp(p, returns=returns_forgetting_gamma), small,
         lambda p: p.gamma < 1 and p.horizon >= 2, "gamma < 1 and at least two steps"),
    Case("returns that forget gamma, Monte Carlo vs exact",
         lambda p, s: check_mc_estimate(p, s, estimator=estimator_with_returns(returns_forgetting_gamma), n=1000),
         small,
         lambda p: p.gamma < 1 and p.horizon >= 2, "gamma < 1 and at least two steps"),
    Case("enumerator that drops the slip branch, probabilities sum to one",
         lambda p, s: check_probabilities_sum_to_one(p, enumerator=enumerate_dropping_slip), small,
         lambda p: not p.mdp.is_deterministic, "stochastic dynamics"),
    Case("enumerator that drops the slip branch, enumeration vs DP",
         lambda p, s: check_enumeration_matches_dp(p, enumerator=enumerate_dropping_slip), small,
         lambda p: not p.mdp.is_deterministic, "stochastic dynamics"),
    Case("gradient with the sign flipped, unbiasedness",
         lambda p, s: check_gradient_unbiased(p, s, gradient_estimator=gradient_with_sign_flipped, n=1000), small,
         lambda p: float(np.abs(expected_return_gradient(p.mdp, p.logits, p.horizon).numpy()).max()) > 0,
         "a non-zero gradient"),
    Case("Monte Carlo estimator that reuses one sample, estimate vs exact",
         lambda p, s: check_mc_estimate(p, s, estimator=estimate_reusing_one_sample, n=1000), small,
         _has_random_return, "a random return"),
    Case("Monte Carlo estimator that reuses one sample, 1/sqrt(N) rate",
         lambda p, s: check_mc_error_rate(p, s, estimator=estimate_reusing_one_sample, seeds=100),
         problems(gamma=1.0, max_trajectories=300, max_horizon=4), _has_random_return, "a random return"),
]


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_property_is_falsified_by_a_broken_implementation(case, capsys):
    failing = []

    def prop(problem, seed):
        try:
            case.check(problem, seed)
        except AssertionError:
            failing.append(problem)
            raise

    test = CATCH(given(problem=case.strategy, seed=seeds)(prop))
    with pytest.raises(AssertionError) as caught:
        test()
    notes = "\n".join(getattr(caught.value, "__notes__", []))
    # Hypothesis says "Falsifying example: ..." (before 6.150 or so) or "Failing test case: ..." (newer releases).
    assert notes.startswith(("Falsifying example", "Failing test case")), (
        f"Hypothesis did not report a shrunk counterexample; notes: {notes!r}"
    )
    with capsys.disabled():
        print(f"\n[{case.name}] {str(caught.value).splitlines()[0][:160]}\n{notes.splitlines()[0]} {failing[-1]!r}")
    # The last failing call is the shrunk example Hypothesis reports; it must show what the bug needs.
    shrunk = failing[-1]
    assert repr(shrunk) in notes
    assert case.trigger(shrunk), f"the shrunk counterexample should have {case.trigger_text}: {shrunk!r}"
