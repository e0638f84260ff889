"""reinforce-edu: REINFORCE from the ground up.

The package mirrors the book: each module is one idea of the notes.

=====================  ==========================================================
module                 idea
=====================  ==========================================================
``mdp``                the finite MDP as arrays (:class:`TabularMDP`)
``gridworld``          grid worlds as data; the notes' Figure 1 world
``envs``               Gymnasium-style and batched environments over an MDP
``returns``            discounted returns :math:`G_t`, computed backward
``trajectories``       :math:`\\tau`: sampling, probability, enumeration
``values``             :math:`V`, :math:`Q`, Bellman backups, value iteration
``objective``          :math:`J = E[G_0]` and the notes' surrogate, exact and Monte Carlo
``policies``           tabular policies as arrays
=====================  ==========================================================
"""

from .envs import BatchedTabularEnv, TabularEnv, TrajectoryBatch, check_env_against_table, rollout_batch
from .gridworld import (
    ACTION_ARROWS,
    DOWN,
    LEFT,
    RIGHT,
    UP,
    GridWorld,
    corridor_world,
    figure1_world,
    make_world,
    maze_world,
    slippery_world,
)
from .mdp import TabularMDP
from .objective import (
    Estimate,
    Moments,
    estimate_expected_return,
    estimate_surrogate_objective,
    expected_return,
    expected_return_by_enumeration,
    expected_return_gradient,
    return_moments,
    surrogate_gradient_fixed_sampling,
    surrogate_moments,
    surrogate_objective,
    surrogate_objective_by_enumeration,
    trajectory_moments,
    trajectory_surrogate,
)
from .policies import deterministic_policy, policy_entropy, softmax, softmax_policy, uniform_policy
from .returns import discount_powers, discounted_returns, discounted_returns_batch, net_return
from .trajectories import (
    Trajectory,
    count_trajectories,
    enumerate_trajectories,
    sample_trajectories,
    sample_trajectory,
    trajectory_log_probability,
    trajectory_probability,
)
from .values import (
    action_values,
    bellman_backup,
    greedy_policy,
    iterative_policy_evaluation,
    optimal_return,
    policy_evaluation,
    q_from_v,
    v_from_q,
    value_iteration,
)

seed_world = figure1_world  # the name the issue tracker uses for the notes' world

__version__ = "0.1.0"

# ---------------------------------------------------------------- trainable policies and training
from .baselines import BASELINES, StateValueBaseline, rloo_advantages
from .envs import TABULAR_ENV_ID
from .gym_training import gymnasium_world, train_gymnasium
from .policy_models import PolicyModel, PolicyNetwork, TabularSoftmaxPolicy, greedy_path, state_features
from .reinforce import train_notes_loop
from .trainer import TrainerConfig, TrainingHistory, TrainingResult, recommended_config, reinforce_loss, step_weights, train

# ---------------------------------------------------------------- language models (chapter 15)
from .group_estimators import ESTIMATORS, GroupEstimator, exact_group_analysis, group_advantages, grpo_advantages
from .sequence_training import SequenceTrainingConfig, TinyLanguageModel, train_on_task
from .sequences import Prompt, SequenceTask, arithmetic_task, two_prompt_task
