r"""Trainable policies :math:`\pi_\theta(a \mid s)` in PyTorch.

A policy model maps state indices to action *logits* :math:`z_\theta(s)`; the
policy is their softmax (the notes' "ends with a softmax"):

.. math:: \pi_\theta(a \mid s) = \frac{e^{z_\theta(s)_a}}{\sum_b e^{z_\theta(s)_b}}.

Two models, one interface:

:class:`TabularSoftmaxPolicy`
    :math:`\theta` *is* a logits table, one row per state:
    :math:`z_\theta(s) = \theta_s`, shape (S, A).  The simplest policy that can
    represent every stochastic policy (the softmax never reaches a hard 0 or 1,
    but comes as close as we like).
:class:`PolicyNetwork`
    The notes' ``PolicyNetwork``: a small multilayer perceptron from a state
    encoding to logits.  The encoding of a grid cell is its one-hot vector
    concatenated with its normalised coordinates
    :math:`(x / (W - 1),\, y / (H - 1))`; for an MDP that is not a grid,
    the one-hot vector alone.  The one-hot part lets the network represent any
    tabular policy; the coordinates let nearby cells share what they learn.

Both give ``logits(states)``, ``probs(states)``, ``log_prob(states, actions)``
and ``entropy(states)`` as differentiable tensors, and ``table()``, the plain
``(S, A)`` numpy array ``policy[s, a]`` that the exact solvers of the core
library take (:func:`~reinforce_edu.objective.expected_return`,
:func:`~reinforce_edu.values.policy_evaluation`, :func:`~reinforce_edu.envs.rollout_batch`),
so every trained policy can be scored exactly.

Precision.  The models compute in ``float64`` (``torch.float64``).  The exact
solvers and the probability checks of the core library are float64, the
gradients of the trainers are compared in tests with exact gradients from
:func:`~reinforce_edu.objective.expected_return_gradient` (float64) to many
digits, and a policy that has nearly converged has probabilities like
:math:`1 - 10^{-9}` that float32 would round to 1.  The cost is negligible: the
networks are tiny and Python overhead, not arithmetic, dominates their time.

Randomness.  Initial weights come from a ``torch.Generator`` seeded with the
``seed`` argument (or one passed in), never from torch's global generator; the
same seed gives the same network.
"""

from __future__ import annotations

from abc import ABCMeta, abstractmethod
from typing import Any, Sequence

import numpy as np

from .extras import require

try:
    import torch
    import torch.nn.functional as F
    from torch import nn
except ModuleNotFoundError:  # the torch extra
    require("torch", "torch")

from .mdp import as_mdp
from .validation import check_choice, check_positive_int

#: The dtype of every policy model (see the module docstring for why float64).
DTYPE = torch.float64

#: Activation functions a :class:`PolicyNetwork` may use between layers (as modules, and as functions).
ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}
ACTIVATION_FUNCTIONS = {"tanh": torch.tanh, "relu": torch.relu}


def make_generator(seed: int | torch.Generator | None) -> torch.Generator:
    """A ``torch.Generator`` from a seed (``None`` means seed 0, for reproducibility) or the generator itself."""
    if isinstance(seed, torch.Generator):
        return seed
    if seed is None:
        seed = 0
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an integer or a torch.Generator, got {seed!r}")
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    return torch.Generator().manual_seed(int(seed))


def state_features(world: Any, coordinates: Any = None) -> np.ndarray:
    r"""The notes' state encoding, one row per state: shape (S, S + 2) for a grid, (S, S) otherwise.

    Parameters
    ----------
    world : GridWorld or TabularMDP
        A :class:`~reinforce_edu.gridworld.GridWorld` contributes the cell
        coordinates of each state; a plain MDP has none.
    coordinates : array_like, shape (S, 2), optional
        Coordinates to use instead (for instance the cells of a Gymnasium grid);
        they are normalised to ``[0, 1]`` column by column.

    Returns
    -------
    features : ndarray, shape (S, D)
        ``features[s] = [onehot(s), x / (W - 1), y / (H - 1)]`` (the coordinates
        part is left out when there are none; a grid of width or height 1 has
        that coordinate 0).
    """
    mdp = as_mdp(world)
    onehot = np.eye(mdp.n_states)
    if coordinates is None:
        cells = getattr(world, "cells", None)
        if cells is None:
            return onehot
        coordinates = np.asarray(cells, dtype=np.float64)
    coordinates = np.asarray(coordinates, dtype=np.float64)
    if coordinates.shape != (mdp.n_states, 2):
        raise ValueError(f"coordinates must have shape (S, 2) = ({mdp.n_states}, 2), got {coordinates.shape}")
    if not np.isfinite(coordinates).all():
        raise ValueError("coordinates must be finite")
    low, high = coordinates.min(axis=0), coordinates.max(axis=0)
    span = np.where(high > low, high - low, 1.0)
    return np.concatenate([onehot, (coordinates - low) / span], axis=1)


class PolicyModel(nn.Module, metaclass=ABCMeta):
    r"""A softmax policy over ``n_actions`` actions for ``n_states`` indexed states.

    Equation ``eq-softmax``.

    Subclasses define :meth:`forward` (state indices to logits); everything else
    follows from it.  ``states`` may be a Python int, a numpy integer array or a
    ``torch.long`` tensor of any shape ``(...)``; results have shape ``(..., A)``
    (logits, probabilities) or ``(...)`` (log-probabilities, entropies).
    """

    def __init__(self, n_states: int, n_actions: int):
        super().__init__()
        check_positive_int(n_states, "n_states")
        check_positive_int(n_actions, "n_actions")
        self.n_states = int(n_states)
        self.n_actions = int(n_actions)

    def row_index(self, states: Any) -> int | torch.Tensor:
        """``states`` checked to lie in ``[0, S)``: a Python int stays an int, anything else becomes a long tensor.

        The notes' loop calls the policy on one integer observation at a time;
        indexing with the int itself is the cheap path.
        """
        if isinstance(states, (int, np.integer)) and not isinstance(states, bool):
            if not 0 <= int(states) < self.n_states:
                raise ValueError(f"state indices must lie in [0, {self.n_states}), got {int(states)}")
            return int(states)
        return self.state_tensor(states)

    def state_tensor(self, states: Any) -> torch.Tensor:
        """``states`` as a ``torch.long`` tensor, checked to lie in ``[0, S)``."""
        if isinstance(states, (int, np.integer)) and not isinstance(states, bool):
            return torch.tensor(self.row_index(states))
        if isinstance(states, torch.Tensor):
            if states.dtype.is_floating_point or states.dtype == torch.bool:
                raise TypeError(f"states must be integer state indices, got dtype {states.dtype}")
            array = states.detach().cpu().numpy()
        else:
            array = np.asarray(states)
            if not np.issubdtype(array.dtype, np.integer):
                raise TypeError(f"states must be integer state indices, got dtype {array.dtype}")
        if array.size and (array.min() < 0 or array.max() >= self.n_states):
            bad = int(array[(array < 0) | (array >= self.n_states)].flatten()[0])
            raise ValueError(f"state indices must lie in [0, {self.n_states}), got {bad}")
        return states.long() if isinstance(states, torch.Tensor) else torch.as_tensor(array, dtype=torch.long)

    @abstractmethod
    def forward(self, states: Any) -> torch.Tensor:
        r"""Action logits :math:`z_\theta(s)`, shape ``(..., A)``."""

    def logits(self, states: Any) -> torch.Tensor:
        r"""Action logits :math:`z_\theta(s)`, shape ``(..., A)`` (same as calling the model)."""
        return self(states)

    def probs(self, states: Any) -> torch.Tensor:
        r""":math:`\pi_\theta(\cdot \mid s) = \mathrm{softmax}(z_\theta(s))`, shape ``(..., A)``.

        Equation ``eq-softmax``.
        """
        return torch.softmax(self(states), dim=-1)

    def log_probs(self, states: Any) -> torch.Tensor:
        r""":math:`\log \pi_\theta(\cdot \mid s)` for every action, shape ``(..., A)`` (a stable log-softmax).

        Equation ``eq-softmax``.
        """
        return torch.log_softmax(self(states), dim=-1)

    def log_prob(self, states: Any, actions: Any) -> torch.Tensor:
        r""":math:`\log \pi_\theta(a \mid s)` of the given actions, shape ``(...)``.

        ``actions`` has the shape of ``states``.  This is the factor the
        REINFORCE loss multiplies by the return (``log_probs[t]`` in the book).
        """
        states = self.state_tensor(states)
        actions = torch.as_tensor(np.asarray(actions) if not isinstance(actions, torch.Tensor) else actions).long()
        if actions.shape != states.shape:
            raise ValueError(f"actions must have the shape of states {tuple(states.shape)}, got {tuple(actions.shape)}")
        if actions.numel() and (int(actions.min()) < 0 or int(actions.max()) >= self.n_actions):
            bad = int(actions[(actions < 0) | (actions >= self.n_actions)].flatten()[0])
            raise ValueError(f"actions must lie in [0, {self.n_actions}), got {bad}")
        return self.log_probs(states).gather(-1, actions.unsqueeze(-1)).squeeze(-1)

    def entropy(self, states: Any) -> torch.Tensor:
        r""":math:`H(\pi_\theta(\cdot \mid s)) = -\sum_a \pi_\theta(a|s) \log \pi_\theta(a|s)`, shape ``(...)``."""
        log_p = self.log_probs(states)
        return -(log_p.exp() * log_p).sum(dim=-1)

    def table(self) -> np.ndarray:
        r"""The policy as the numpy array ``policy[s, a]`` :math:`= \pi_\theta(a \mid s)`, shape (S, A), float64.

        Computed without tracking gradients: this is the array the exact solvers
        and the batched sampler take.
        """
        with torch.no_grad():
            return self.probs(torch.arange(self.n_states)).detach().cpu().numpy().astype(np.float64)


class TabularSoftmaxPolicy(PolicyModel):
    r"""A logits table :math:`\theta` of shape (S, A): :math:`\pi_\theta(a \mid s) = \mathrm{softmax}(\theta_s)_a`.

    Equation ``eq-softmax``.

    Parameters
    ----------
    world : GridWorld, TabularMDP or int
        Where the policy acts (its numbers of states and actions), or the
        number of states ``S`` (then give ``n_actions``).
    n_actions : int, optional
        Number of actions ``A`` when ``world`` is an int.
    init_std : float
        Standard deviation of the Gaussian initial logits; the default 0 starts
        from the uniform policy.
    seed : int or torch.Generator, optional
        Randomness of the initial logits (only used when ``init_std > 0``).

    Attributes
    ----------
    theta : torch.nn.Parameter, shape (S, A)
        ``theta[s, a]`` is the logit of action ``a`` in state ``s``.
    """

    def __init__(
        self, world: Any, n_actions: int | None = None, init_std: float = 0.0,
        seed: int | torch.Generator | None = None,
    ):
        if isinstance(world, (int, np.integer)) and not isinstance(world, bool):
            if n_actions is None:
                raise TypeError(
                    "TabularSoftmaxPolicy(n_states, n_actions): give n_actions when the first argument is a number"
                )
            n_states = int(world)
        else:
            mdp = as_mdp(world)
            n_states, n_actions = mdp.n_states, mdp.n_actions if n_actions is None else n_actions
        super().__init__(n_states, n_actions)
        init_std = float(init_std)
        if not np.isfinite(init_std) or init_std < 0:
            raise ValueError(f"init_std must be a finite non-negative number, got {init_std}")
        theta = torch.zeros(self.n_states, self.n_actions, dtype=DTYPE)
        if init_std > 0:
            theta.normal_(0.0, init_std, generator=make_generator(seed))
        self.theta = nn.Parameter(theta)

    def forward(self, states: Any) -> torch.Tensor:
        return self.theta[self.row_index(states)]  # z_theta(s) = theta_s

    def __repr__(self) -> str:
        return f"TabularSoftmaxPolicy(n_states={self.n_states}, n_actions={self.n_actions})"


def _initialised_linear(n_in: int, n_out: int, generator: torch.Generator, scale: float = 1.0) -> nn.Linear:
    """A linear layer with PyTorch's default initialisation, drawn from ``generator``.

    PyTorch's default for ``nn.Linear`` draws weights and biases uniformly from
    :math:`\\pm 1/\\sqrt{n_{in}}`; we draw the same distribution, but from our
    own generator (``skip_init`` keeps torch's global generator untouched).
    """
    layer = torch.nn.utils.skip_init(nn.Linear, n_in, n_out, dtype=DTYPE)
    bound = 1.0 / np.sqrt(n_in)
    with torch.no_grad():
        layer.weight.uniform_(-bound, bound, generator=generator).mul_(scale)
        layer.bias.uniform_(-bound, bound, generator=generator).mul_(scale)
    return layer


class PolicyNetwork(PolicyModel):
    r"""The notes' ``PolicyNetwork``: state encoding :math:`\to` MLP :math:`\to` action logits.

    .. math:: z_\theta(s) = W_L\, \sigma(\cdots \sigma(W_1 \phi(s) + b_1) \cdots) + b_L,

    with :math:`\phi(s)` from :func:`state_features` (one-hot and normalised
    coordinates) and :math:`\sigma` the activation.

    Parameters
    ----------
    world : GridWorld or TabularMDP
        Where the policy acts; a grid world also gives the coordinates.
    hidden_sizes : sequence of int
        Widths of the hidden layers (default one layer of 32 units).
    activation : {"tanh", "relu"}
        The nonlinearity :math:`\sigma`.
    seed : int or torch.Generator, optional
        Randomness of the initial weights (default seed 0).
    coordinates : array_like, shape (S, 2), optional
        Cell coordinates for an MDP that is not a :class:`GridWorld`.

    Notes
    -----
    Calling the network on a state index looks its encoding up in a fixed
    table (a buffer ``features`` of shape (S, D)), so ``policy(state)`` works on
    the integer observation a Gymnasium environment returns, as in the notes'
    loop.  The layers live in ``network`` (an ``nn.Sequential``: print it to
    see them); :meth:`forward` applies them one by one with
    ``torch.nn.functional.linear``, which computes the same thing with less
    per-call overhead (the notes' loop calls the network twice per step).
    """

    def __init__(
        self,
        world: Any,
        hidden_sizes: Sequence[int] = (32,),
        activation: str = "tanh",
        seed: int | torch.Generator | None = 0,
        coordinates: Any = None,
    ):
        mdp = as_mdp(world)
        super().__init__(mdp.n_states, mdp.n_actions)
        check_choice(activation, "activation", sorted(ACTIVATIONS))
        hidden_sizes = tuple(hidden_sizes)
        for i, width in enumerate(hidden_sizes):
            check_positive_int(width, f"hidden_sizes[{i}]")
        generator = make_generator(seed)
        features = torch.as_tensor(state_features(world, coordinates), dtype=DTYPE)
        self.register_buffer("features", features)
        self.hidden_sizes = hidden_sizes
        self.activation = activation
        layers: list[nn.Module] = []
        width_in = features.shape[1]
        for width in hidden_sizes:
            layers += [_initialised_linear(width_in, int(width), generator), ACTIVATIONS[activation]()]
            width_in = int(width)
        layers.append(_initialised_linear(width_in, self.n_actions, generator))
        self.network = nn.Sequential(*layers)
        self._activation = ACTIVATION_FUNCTIONS[activation]

    def forward(self, states: Any) -> torch.Tensor:
        hidden = self.features[self.row_index(states)]  # phi(s)
        *layers, last = self.network
        for layer in layers[::2]:  # z = W_L sigma(... sigma(W_1 phi + b_1) ...) + b_L
            hidden = self._activation(F.linear(hidden, layer.weight, layer.bias))
        return F.linear(hidden, last.weight, last.bias)

    def __repr__(self) -> str:
        return (
            f"PolicyNetwork(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"features={self.features.shape[1]}, hidden_sizes={self.hidden_sizes}, activation={self.activation!r})"
        )


#: Names accepted where a policy model is chosen by name (the trainer's config, the command line).
POLICY_KINDS = ("network", "tabular")


def make_policy(world: Any, kind: str = "network", seed: int | torch.Generator | None = 0, **kwargs) -> PolicyModel:
    """A fresh policy model of the named ``kind`` (``"network"`` or ``"tabular"``) for ``world``."""
    check_choice(kind, "policy kind", POLICY_KINDS)
    if kind == "network":
        return PolicyNetwork(world, seed=seed, **kwargs)
    return TabularSoftmaxPolicy(world, seed=seed, **kwargs)


def greedy_path(world: Any, policy: Any, max_steps: int = 100) -> list[int]:
    """The states visited by always taking the most probable action and the most likely next state.

    Starts in the most likely start state and stops at a terminal, at the first
    revisited state (a greedy loop), or after ``max_steps`` moves.  On a
    deterministic world this is the path the trained policy takes "when it is
    sure"; the Figure 1 tests check that it is a shortest path to +5.

    Parameters
    ----------
    world : GridWorld or TabularMDP
    policy : array_like, shape (S, A), or PolicyModel
    """
    mdp = as_mdp(world)
    table = policy.table() if isinstance(policy, PolicyModel) else mdp.check_policy(policy)
    state = int(np.argmax(mdp.initial))
    path = [state]
    for _ in range(int(max_steps)):
        if mdp.terminal[state]:
            break
        action = int(np.argmax(table[state]))
        next_states, probabilities, _ = mdp.outcomes(state, action)  # the support of P(.|s, a), in state order
        state = int(next_states[np.argmax(probabilities)])  # the most likely next state (the first of a tie)
        if state in path:
            path.append(state)
            break
        path.append(state)
    return path
