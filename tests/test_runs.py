"""Tests of reinforce_edu.runs: the Run context every trainer shares."""

import numpy as np
import pytest
import torch

from reinforce_edu import figure1_world
from reinforce_edu.policy_models import TabularSoftmaxPolicy
from reinforce_edu.records import TrainingResult
from reinforce_edu.runs import Run
from reinforce_edu.trainer import make_config


def test_a_run_uses_one_torch_thread_and_puts_the_setting_back():
    world = figure1_world()
    before = torch.get_num_threads()
    with Run(world, world.to_mdp(), make_config(progress=False), "batched", total=3) as run:
        assert torch.get_num_threads() == 1
        assert run.seconds >= 0
    assert torch.get_num_threads() == before


def test_finish_scores_the_final_policy_exactly_and_records_the_rows():
    world = figure1_world()
    config = make_config(progress=False, stop_within=0.5)
    model = TabularSoftmaxPolicy(world)
    with Run(world, world.to_mdp(), config, "batched", total=2) as run:
        exact = run.score(model.table())
        assert not run.reached(exact[0])  # the uniform policy is far from J* = 2
        assert run.reached(2.0)
        run.recorder.add(model.table(), update=0, episodes=0, steps=0, seconds=0.0, mean_return=0.0,
                         exact_return=exact[0], exact_discounted_return=exact[1], grad_norm=0.0, entropy=0.0,
                         loss=0.0)
        result = run.finish(model)
    assert isinstance(result, TrainingResult) and result.model is model and result.trainer == "batched"
    np.testing.assert_array_equal(result.policy, model.table())
    assert result.final_return == pytest.approx(exact[0]) and result.optimal_return == pytest.approx(2.0)
    assert len(result.history) == 1


def test_a_diverged_policy_is_a_clear_error_naming_the_row():
    world = figure1_world()
    run = Run(world, world.to_mdp(), make_config(progress=False, learning_rate=0.5), "batched", total=1)
    table = np.full((16, 4), 0.25)
    table[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"training diverged at update 7 .*pi\(a=1 \| s=3\) = nan.*now 0.5"):
        run.check(table, 7)
