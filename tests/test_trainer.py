"""Tests of reinforce_edu.trainer: the batched REINFORCE trainer learns, is deterministic, and checks its input."""

import dataclasses

import numpy as np
import pytest
from helpers import documented_fields

from reinforce_edu import (
    expected_return,
    figure1_world,
    rollout_batch,
    slippery_world,
    uniform_policy,
)
from reinforce_edu.loss import EstimatorOptions
from reinforce_edu.policy_models import TabularSoftmaxPolicy
from reinforce_edu.records import TrainingResult
from reinforce_edu.reinforce import NotesLoopConfig
from reinforce_edu.sequence_training import SequenceTrainingConfig
from reinforce_edu.trainer import (
    RECOMMENDED,
    TrainerConfig,
    make_config,
    recommended_config,
    train,
)


def _is_shortest_path_to_plus_five(world, path):
    return len(path) == 5 and world.cell(path[-1]) == (3, 1)


@pytest.fixture(scope="module")
def figure1_result():
    return train("figure1", TrainerConfig(seed=0))


# ------------------------------------------------------------- it learns
def test_figure1_within_one_percent_of_the_optimum(figure1_result):
    """The defaults (the notes' algorithm, 32 episodes per update): 1% of J* = 2, and of J*_0.99 = 1.8814."""
    result = figure1_result
    world = figure1_world()
    assert result.optimal_return == pytest.approx(2.0)
    assert result.optimal_discounted_return == pytest.approx(5 * 0.99**3 - 1 - 0.99 - 0.99**2)
    assert result.final_return >= 0.99 * 2.0
    assert result.final_discounted_return >= 0.99 * result.optimal_discounted_return
    assert _is_shortest_path_to_plus_five(world, result.greedy_path())
    np.testing.assert_allclose(result.final_return, expected_return(world, result.policy), rtol=1e-12)
    # Reached early: within 1% after a few thousand episodes (measured: 2,080 for seed 0).
    assert result.episodes_to_within(0.01) <= 4000


def test_figure1_tabular_policy_also_learns():
    result = train("figure1", model="tabular", learning_rate=0.1, num_updates=600, seed=1)
    assert result.gap <= 0.01 and result.discounted_gap <= 0.01
    assert _is_shortest_path_to_plus_five(figure1_world(), result.greedy_path())


def test_slippery_within_two_percent_of_the_optimum():
    result = train(slippery_world(), recommended_config("figure1-slippery", seed=0))
    assert result.gap <= 0.02
    assert result.discounted_gap <= 0.02
    assert RECOMMENDED["figure1-slippery"] == {"baseline": "rloo"}


def test_same_seed_same_result_twice():
    config = TrainerConfig(num_updates=25, seed=7, baseline="learned")
    first, second = train("figure1", config), train("figure1", config)
    np.testing.assert_array_equal(first.policy, second.policy)
    for field in ("mean_return", "exact_return", "grad_norm", "entropy", "loss", "tables", "steps"):
        np.testing.assert_array_equal(getattr(first.history, field), getattr(second.history, field))
    other = train("figure1", dataclasses.replace(config, seed=8))
    assert not np.array_equal(first.policy, other.policy)


def test_history_records_every_update(figure1_result):
    history = figure1_result.history
    k = len(history)
    assert k == 300
    np.testing.assert_array_equal(history.update, np.arange(k))
    np.testing.assert_array_equal(history.episodes, 32 * np.arange(k))
    assert history.tables.shape == (k, 16, 4)
    assert np.isfinite(history.exact_return).all() and np.isfinite(history.exact_discounted_return).all()
    assert (np.diff(history.steps) > 0).all() and (np.diff(history.seconds) >= 0).all()
    assert history.entropy[0] > history.entropy[-1]  # the policy becomes decisive
    np.testing.assert_allclose(history.exact_return[0], expected_return(figure1_world(), history.tables[0]), rtol=1e-10)
    np.testing.assert_allclose(history.action_probabilities(0), history.tables[:, 0, :])
    assert "optimum J* = 2.0000" in figure1_result.summary()


def test_evaluate_every_and_stop_within():
    result = train("figure1", num_updates=300, evaluate_every=5, stop_within=0.05, record_tables=False)
    exact = result.history.exact_return
    assert np.isfinite(exact[::5]).all() and np.isnan(exact[1::5]).all()
    assert result.history.tables is None
    assert len(result.history) < 300 and len(result.history) % 5 == 0  # stopped at an evaluation
    assert result.gap <= 0.05
    assert result.first_within(0.05) == len(result.history)


# ----------------------------------------------------------- the options
@pytest.mark.parametrize("baseline", ["mean", "mean-overall", "learned", "rloo"])
@pytest.mark.parametrize("reward_to_go", [True, False])
def test_every_baseline_runs_and_improves(baseline, reward_to_go):
    result = train("figure1", num_updates=40, baseline=baseline, reward_to_go=reward_to_go, seed=2)
    assert result.final_return > result.history.exact_return[0] + 5  # from about -11 toward 2


def test_rloo_group_size_and_other_options_run():
    result = train("figure1", num_updates=30, episodes_per_update=32, baseline="rloo", group_size=8,
                   gamma_t=True, normalize=True, max_grad_norm=1.0, seed=4)
    assert result.final_return > result.history.exact_return[0]
    assert result.config.group_size == 8


def test_entropy_bonus_keeps_the_policy_more_random():
    plain = train("figure1", num_updates=60, seed=5)
    bonus = train("figure1", num_updates=60, seed=5, entropy_coef=0.5)
    assert bonus.history.entropy[-1] > plain.history.entropy[-1]


def test_gradient_clipping_limits_the_first_step():
    """Adam's first step is about lr * sign(g); clipping g to a tiny norm brings it near eps and shrinks the step."""
    def first_step_size(**options):
        policy = TabularSoftmaxPolicy(figure1_world())
        train("figure1", num_updates=1, policy=policy, seed=0, **options)
        return float(policy.theta.detach().abs().max())

    assert first_step_size(max_grad_norm=1e-9) < 0.5 * first_step_size()


def test_custom_sampler_receives_the_policy_table():
    seen = []

    def sampler(table, n, rng):
        seen.append(table.copy())
        return rollout_batch(figure1_world(), table, n, seed=rng, horizon=50)

    result = train("figure1", num_updates=3, sampler=sampler, model="tabular")
    assert len(seen) == 3
    np.testing.assert_allclose(seen[0], 0.25)
    np.testing.assert_allclose(seen[1], result.history.tables[1])


# ------------------------------------------------------------- bad input
def test_diverging_policy_gives_a_clear_error():
    """A finite but absurd learning rate: the logits overflow, and the error names the update and what to try."""
    for model in ("tabular", "network"):
        with pytest.raises(ValueError, match=r"training diverged.* update \d+.*lower learning_rate \(now 1e\+308\)"):
            train("figure1", num_updates=50, learning_rate=1e308, model=model)


@pytest.mark.parametrize(
    "options, error, message",
    [
        (dict(episodes_per_update=0), ValueError, "episodes_per_update must be a positive integer, got 0"),
        (dict(num_updates=-3), ValueError, "num_updates must be a positive integer, got -3"),
        (dict(num_updates=2.5), TypeError, "num_updates must be a positive integer, got 2.5"),
        (dict(learning_rate=float("nan")), ValueError, "learning_rate must be finite, got nan"),
        (dict(learning_rate=float("inf")), ValueError, "learning_rate must be finite, got inf"),
        (dict(learning_rate=0.0), ValueError, "learning_rate must be positive, got 0.0"),
        (dict(learning_rate="fast"), TypeError, "learning_rate must be a number, got 'fast'"),
        (dict(gamma=1.5), ValueError, r"gamma must lie in \[0, 1\], got 1.5"),
        (dict(baseline="median"), ValueError, r"unknown baseline 'median'; valid baselines are \('none', 'mean'"),
        (dict(model="linear"), ValueError, r"unknown model 'linear'; valid models are \('network', 'tabular'\)"),
        (dict(baseline="rloo", episodes_per_update=30, group_size=8), ValueError,
         r"must be a multiple of group_size \(8\)"),
        (dict(baseline="rloo", episodes_per_update=1), ValueError, "groups of at least 2 episodes"),
        (dict(entropy_coef=-1.0), ValueError, "entropy_coef must be a finite non-negative number"),
        (dict(stop_within=2.0), ValueError, r"stop_within must lie in \[0, 1\)"),
        (dict(episodes=10), TypeError,
         r"unknown trainer option\(s\) \['episodes'\]; valid options are \['num_updates'"),
    ],
)
def test_bad_settings(options, error, message):
    with pytest.raises(error, match=message):
        train("figure1", **options)


def test_unknown_world_lists_the_known_ones():
    message = r"unknown world 'figure2'; valid worlds are \['figure1', 'figure1-slippery', 'maze', 'FrozenLake-v1'"
    with pytest.raises(ValueError, match=message):
        train("figure2")


def test_policy_of_the_wrong_size():
    with pytest.raises(ValueError, match=r"the policy has \(S, A\) = \(3, 4\) but the world has \(16, 4\)"):
        train("figure1", policy=TabularSoftmaxPolicy(3, 4))
    with pytest.raises(TypeError, match="policy must be a PolicyModel"):
        train("figure1", policy=uniform_policy(figure1_world()))


def test_make_config_and_result_types():
    config = make_config(num_updates=5)
    assert config.num_updates == 5 and config.episodes_per_update == 32
    assert isinstance(train("figure1", config), TrainingResult)
    assert recommended_config("maze").model == "tabular"
    assert recommended_config("unknown-world") == TrainerConfig()


@pytest.mark.parametrize("config_class", [TrainerConfig, NotesLoopConfig, SequenceTrainingConfig, EstimatorOptions],
                         ids=lambda c: c.__name__)
def test_every_config_field_has_a_docstring(config_class):
    """The trainers' configs (and the estimator's options) document every field where it is declared."""
    assert documented_fields(config_class) == {f.name for f in dataclasses.fields(config_class)}


