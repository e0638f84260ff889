r"""reinforce-edu: REINFORCE from the ground up.

The top level is the exact core of the book, in the book's order: the MDP, the grid worlds, returns,
trajectories and sampling, policies, values, the objective and its Monte Carlo estimates.
It needs numpy and scipy only: ``import reinforce_edu`` loads neither torch nor matplotlib (nor sympy,
hypothesis or gymnasium), and each name below is imported from its module when it is first used.

Everything else is imported from its module, as the book does:

=====================================  ======================================================================
module                                 idea
=====================================  ======================================================================
``reinforce_edu.validation``           one rule, one message: the checks every public function uses
``reinforce_edu.arrays``               numpy or torch: the array plumbing the exact dynamic programmes share
``reinforce_edu.mdp``                  the finite MDP as arrays (:class:`TabularMDP`), held sparse
``reinforce_edu.mdp_rules``            the rules an MDP must obey, checked once on its sparse form
``reinforce_edu.reachability``         where a policy can go: reachable states, loops, proper policies
``reinforce_edu.operators``            :math:`P` and :math:`P_\pi` as numpy or torch operators
``reinforce_edu.gridworld``            grid worlds as data; the notes' Figure 1 world and the book's other grids
``reinforce_edu.returns``              discounted returns :math:`G_t`, computed backward
``reinforce_edu.softmax``              the softmax policy and its score, which need no world
``reinforce_edu.trajectories``         :math:`\tau`: its probability, counting, enumeration, padded batches
``reinforce_edu.sampling``             the one inverse-CDF draw, the reference loop and the batched rollout
``reinforce_edu.policies``             tabular policies :math:`\pi(a \mid s)` as arrays
``reinforce_edu.values``               :math:`V^\pi`, :math:`Q^\pi`, the Bellman operators, the one linear solve
``reinforce_edu.solvers``              :math:`V^*`: policy, modified policy and value iteration
``reinforce_edu.solver_kernel``        the live-state form of an MDP the solvers iterate on
``reinforce_edu.objective``            :math:`J`, the notes' surrogate :math:`\tilde J` and their gradients, exactly
``reinforce_edu.monte_carlo``          Monte Carlo estimates of :math:`J` and :math:`\tilde J` with standard errors
``reinforce_edu.occupancy``            where a policy's episodes go: visits, final states, the variance of :math:`G_0`
``reinforce_edu.sequences``            token sequences as an MDP of prefixes (Part III)
``reinforce_edu.equation_index``       the book's equations and the functions whose docstrings cite them
``reinforce_edu.envs``                 a Gymnasium environment over a :class:`TabularMDP`
``reinforce_edu.gymnasium_grid``       Gymnasium's toy-text grids read into a :class:`TabularMDP`
``reinforce_edu.worlds``               a world by name (grid worlds and Gymnasium's toy-text worlds)
``reinforce_edu.policy_models``        trainable policies :math:`\pi_\theta` in torch
``reinforce_edu.loss``                 the REINFORCE loss, whose gradient is the policy-gradient estimate
``reinforce_edu.baselines``            baselines :math:`b`: batch mean, leave-one-out, a learned :math:`V`
``reinforce_edu.runs``                 run records and exact scoring, shared by every trainer
``reinforce_edu.reinforce``            the notes' training loop, one trajectory per update
``reinforce_edu.trainer``              the batched trainer
``reinforce_edu.gradient_variance``    exact mean and variance of gradient estimators
``reinforce_edu.group_estimators``     REINFORCE, RLOO and GRPO on groups of answers
``reinforce_edu.symbolic``             SymPy: symbolic worlds, exact rational solvers and the book's derivations
``reinforce_edu.plotting``             the book's figures
``reinforce_edu.grading``              the exercises' grader
=====================================  ======================================================================

Examples
--------
The notes' walk on their Figure 1 world, its returns, and the optimum:

>>> import reinforce_edu as rl
>>> world = rl.figure1_world()
>>> rl.discounted_returns(world.walk("→↑→→").rewards), rl.optimal_return(world)
([2.0, 3.0, 4.0, 5.0], 2.0)
"""

import importlib as _importlib

#: The module of each public name.  ``import reinforce_edu`` imports none of them: a name is imported when it is
#: first used (PEP 562), so that ``import reinforce_edu.grading``, which every ``reinforce-edu grade`` starts with,
#: pays only for the parts of the library the exercise being graded uses.
_MODULES = {
    "gridworld": (
        "ACTION_ARROWS", "DOWN", "LEFT", "RIGHT", "UP", "GridWorld", "corridor_world", "figure1_world",
        "make_world", "maze_world", "slippery_world",
    ),
    "mdp": ("TabularMDP",),
    "monte_carlo": ("Estimate", "estimate_expected_return", "estimate_surrogate_objective"),
    "objective": (
        "expected_return", "expected_return_by_enumeration", "expected_return_gradient",
        "surrogate_gradient_fixed_sampling", "surrogate_objective", "surrogate_objective_by_enumeration",
        "trajectory_surrogate",
    ),
    "policies": ("deterministic_policy", "softmax_policy", "uniform_policy"),
    "returns": ("discount_powers", "discounted_returns", "discounted_returns_batch", "net_return"),
    "sampling": ("rollout_batch", "sample_trajectories", "sample_trajectory"),
    "solvers": ("optimal_return", "value_iteration"),
    "trajectories": (
        "Trajectory", "TrajectoryBatch", "count_trajectories", "enumerate_trajectories",
        "trajectory_log_probability", "trajectory_probability",
    ),
    "values": (
        "action_values", "bellman_backup", "greedy_policy", "iterative_policy_evaluation", "policy_evaluation",
        "q_from_v", "v_from_q",
    ),
}
_HOMES = {name: module for module, names in _MODULES.items() for name in names}


def __getattr__(name: str):
    """A public name (imported from its module on first use), a submodule (``rl.values``), or ``__version__``."""
    if name in _HOMES:
        value = getattr(_importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
    elif name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("reinforce-edu")
        except PackageNotFoundError:  # running from a source tree that was never installed
            value = "0+unknown"
    elif not name.startswith("_"):
        try:
            return _importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as error:
            if error.name != f"{__name__}.{name}":
                raise
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__all__ = [
    # the model
    "TabularMDP",
    # worlds
    "GridWorld",
    "figure1_world",
    "slippery_world",
    "maze_world",
    "corridor_world",
    "make_world",
    "RIGHT",
    "UP",
    "LEFT",
    "DOWN",
    "ACTION_ARROWS",
    # returns
    "discounted_returns",
    "discounted_returns_batch",
    "discount_powers",
    "net_return",
    # trajectories and sampling
    "Trajectory",
    "TrajectoryBatch",
    "trajectory_probability",
    "trajectory_log_probability",
    "count_trajectories",
    "enumerate_trajectories",
    "sample_trajectory",
    "sample_trajectories",
    "rollout_batch",
    # policies
    "uniform_policy",
    "softmax_policy",
    "deterministic_policy",
    "greedy_policy",
    # values
    "policy_evaluation",
    "iterative_policy_evaluation",
    "action_values",
    "q_from_v",
    "v_from_q",
    "bellman_backup",
    "value_iteration",
    "optimal_return",
    # the objective
    "expected_return",
    "surrogate_objective",
    "expected_return_by_enumeration",
    "surrogate_objective_by_enumeration",
    "trajectory_surrogate",
    "expected_return_gradient",
    "surrogate_gradient_fixed_sampling",
    # Monte Carlo
    "Estimate",
    "estimate_expected_return",
    "estimate_surrogate_objective",
]
