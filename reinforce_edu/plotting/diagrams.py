r"""Diagrams: the agent-environment loop, the causal chain of a trajectory, the computation graph of the loss.

Like the rest of :mod:`reinforce_edu.plotting`, each function draws with
matplotlib on an ``ax`` you pass (or on a new figure), returns the Axes, and
never calls ``plt.show()``.  Nothing here depends on data: the pictures are the
definitions of chapters 1 and 8 drawn as boxes and arrows.

The causal chain is the heart of chapter 8.  One step of an episode is

.. math::

    \theta \to \pi_\theta(\cdot \mid s_t) \to a_t \to \text{environment} \to (r_t, s_{t+1}),

and the diagram separates the arrows by who decides them:

* **policy arrows** (what :math:`\theta` controls): from :math:`\theta` and the
  current state :math:`s_t` to the action :math:`a_t \sim \pi_\theta(\cdot \mid s_t)`;
* **world arrows** (what the environment decides): from :math:`(s_t, a_t)` to the
  next state :math:`s_{t+1} \sim P(\cdot \mid s_t, a_t)`, and from
  :math:`(s_t, a_t, s_{t+1})` to the reward :math:`r_t = R(s_t, a_t, s_{t+1})`;
  the start state :math:`s_0 \sim \rho_0` is the world's too.

Every artist that carries meaning has a ``gid`` (find them with
:func:`reinforce_edu.plotting.grid.artists_with_gid`):

=====================  ==========================================================
gid                    what it is
=====================  ==========================================================
``"agent"``            the agent's box (loop diagram)
``"environment"``      the environment's box (loop diagram)
``"loop-action"``      the arrow agent -> environment carrying :math:`a_t`
``"loop-feedback"``    the arrow environment -> agent carrying :math:`r_t, s_{t+1}`
``"node"``             one variable of the causal chain, or :math:`\rho_0` (a text box)
``"policy-arrow"``     an arrow the policy controls (one per action :math:`a_t`, two each)
``"world-arrow"``      an arrow the environment controls
=====================  ==========================================================
"""

from __future__ import annotations

from typing import Any

import matplotlib.pyplot as plt
from matplotlib.axes import Axes
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

from .description import describe, plain

__all__ = [
    "draw_agent_environment_loop", "draw_causal_chain", "draw_computation_graph", "BACKWARD_COLOR", "FORWARD_COLOR",
    "POLICY_COLOR", "WORLD_COLOR",
]

#: Colour of the arrows the policy controls (and of the agent's box).
POLICY_COLOR = "#1565c0"
#: Colour of the arrows the environment controls (and of the environment's box).
WORLD_COLOR = "#8d6e63"


def _new_ax(ax: Any, figsize: tuple[float, float]) -> Axes:
    if ax is None:
        _, ax = plt.subplots(figsize=figsize)
    elif not isinstance(ax, Axes):
        raise TypeError(f"ax must be a matplotlib Axes or None, got {type(ax).__name__}")
    return ax


def _arrow(ax: Axes, start, end, color: str, gid: str, rad: float = 0.0, style: str = "-") -> FancyArrowPatch:
    arrow = FancyArrowPatch(start, end, arrowstyle="-|>", mutation_scale=16, linewidth=1.8, color=color,
                            linestyle=style, connectionstyle=f"arc3,rad={rad}", shrinkA=14, shrinkB=14)
    arrow.set_gid(gid)
    ax.add_patch(arrow)
    return arrow


def draw_agent_environment_loop(ax: Axes | None = None, title: str | None = None) -> Axes:
    r"""The agent-environment loop of chapter 1 (definition ``def-rl-setting``).

    The agent observes the state :math:`s_t` and draws an action
    :math:`a_t \sim \pi_\theta(\cdot \mid s_t)`; the environment answers with the
    reward :math:`r_t` and the next state :math:`s_{t+1}`, which the agent sees at
    the next time step.  Nothing else crosses between the two boxes: in
    particular the reward table :math:`R` and the dynamics :math:`P` stay inside
    the environment.

    Parameters
    ----------
    ax : matplotlib Axes, optional
        Where to draw; a new 7 x 3.2 inch figure when omitted.
    title : str, optional
        Axes title.

    Returns
    -------
    Axes
        The Axes drawn on (see the module docstring for the ``gid`` of each artist).
    """
    ax = _new_ax(ax, (7.0, 3.2))
    boxes = {
        "agent": ((0.6, 1.0), "agent\n" + r"policy $\pi_\theta(a \mid s)$", POLICY_COLOR),
        "environment": ((5.4, 1.0), "environment\n" + r"$P(s' \mid s, a)$, $R(s, a, s')$", WORLD_COLOR),
    }
    for gid, ((x, y), label, color) in boxes.items():
        box = FancyBboxPatch((x - 1.5, y - 0.55), 3.0, 1.1, boxstyle="round,pad=0.08", facecolor="white",
                             edgecolor=color, linewidth=2.0)
        box.set_gid(gid)
        ax.add_patch(box)
        ax.text(x, y, label, ha="center", va="center", fontsize=10.5, color="black")
    # The action goes out on top, the world's answer comes back underneath.
    _arrow(ax, (1.8, 1.6), (4.2, 1.6), POLICY_COLOR, "loop-action", rad=-0.35)
    ax.text(3.0, 2.35, r"action $a_t$", ha="center", va="bottom", fontsize=10.5, color=POLICY_COLOR)
    _arrow(ax, (4.2, 0.4), (1.8, 0.4), WORLD_COLOR, "loop-feedback", rad=-0.35)
    ax.text(3.0, -0.35, r"reward $r_t$, next state $s_{t+1}$" + "\n" + r"($t \leftarrow t + 1$)",
            ha="center", va="top", fontsize=10.5, color=WORLD_COLOR)
    ax.set_xlim(-1.2, 7.2)
    ax.set_ylim(-1.3, 2.9)
    ax.set_aspect("equal")
    ax.axis("off")
    if title:
        ax.set_title(title)
    describe(ax, "Diagram of two boxes joined by two arrows: the agent, holding the policy π_θ(a | s), and the "
                 "environment, holding the transitions P(s' | s, a) and the rewards R(s, a, s'). The top arrow "
                 "carries the action a_t from the agent to the environment; the bottom arrow brings back the reward "
                 "r_t and the next state s_(t+1), and time moves on to t + 1.")
    return ax


def draw_causal_chain(steps: int = 2, ax: Axes | None = None, title: str | None = None) -> Axes:
    r"""The causal chain of a trajectory (chapter 8, equation ``eq-causal-chain``), for ``steps`` steps.

    Nodes are the random variables :math:`s_0, a_0, r_0, s_1, \dots, s_T` with
    :math:`T` = ``steps``, plus the parameters :math:`\theta`.  An arrow
    :math:`X \to Y` means "the distribution of :math:`Y` is chosen given
    :math:`X`".  Policy arrows (solid, :data:`POLICY_COLOR`) are the only ones
    that :math:`\theta` can change: :math:`\theta \to a_t` and :math:`s_t \to a_t`,
    together :math:`a_t \sim \pi_\theta(\cdot \mid s_t)`.  World arrows (dashed,
    :data:`WORLD_COLOR`) are fixed by the environment:
    :math:`s_t, a_t \to s_{t+1}` through :math:`P` and
    :math:`s_t, a_t, s_{t+1} \to r_t` through :math:`R`.

    Parameters
    ----------
    steps : int
        Number of time steps :math:`T` drawn, at least 1 (the default 2 fits a page).
    ax : matplotlib Axes, optional
        Where to draw; a new figure, wider for more steps, when omitted.
    title : str, optional
        Axes title.

    Returns
    -------
    Axes
        The Axes drawn on: ``2 * steps`` artists with gid ``"policy-arrow"`` and
        ``5 * steps + 1`` with gid ``"world-arrow"`` (:math:`\rho_0 \to s_0`, and per
        step :math:`s_t \to s_{t+1}`, :math:`a_t \to s_{t+1}` and three into :math:`r_t`).
    """
    if isinstance(steps, bool) or not isinstance(steps, int):
        raise TypeError(f"steps must be an int, got {type(steps).__name__}")
    if steps < 1:
        raise ValueError(f"steps must be at least 1, got {steps}")
    ax = _new_ax(ax, (4.6 + 3.2 * steps, 4.2))
    gap = 3.2  # horizontal distance between s_t and s_{t+1}
    y_state, y_action, y_reward, y_theta = 0.0, 1.4, -1.5, 3.0

    def node(x, y, label, color="black"):
        text = ax.text(x, y, label, ha="center", va="center", fontsize=13, color=color,
                       bbox=dict(boxstyle="round,pad=0.35", facecolor="white", edgecolor=color, linewidth=1.2))
        text.set_gid("node")
        return (x, y)

    theta = node(gap * steps / 2, y_theta, r"$\theta$", POLICY_COLOR)
    start = node(-1.7, y_state, r"$\rho_0$", WORLD_COLOR)
    state = node(0.0, y_state, r"$s_0$")
    _arrow(ax, start, state, WORLD_COLOR, "world-arrow", style="--")  # s_0 ~ rho_0
    for t in range(steps):
        x = gap * t
        action = node(x + gap / 2, y_action, f"$a_{t}$", POLICY_COLOR)
        following = node(x + gap, y_state, f"$s_{t + 1}$")
        reward = node(x + gap / 2, y_reward, f"$r_{t}$", WORLD_COLOR)
        # The policy: a_t ~ pi_theta(. | s_t).
        _arrow(ax, theta, action, POLICY_COLOR, "policy-arrow")
        _arrow(ax, state, action, POLICY_COLOR, "policy-arrow")
        # The world: s_{t+1} ~ P(. | s_t, a_t), then r_t = R(s_t, a_t, s_{t+1}).
        _arrow(ax, state, following, WORLD_COLOR, "world-arrow", style="--")
        _arrow(ax, action, following, WORLD_COLOR, "world-arrow", style="--")
        for source in (state, action, following):
            rad = 0.25 if source is action else 0.0
            _arrow(ax, source, reward, WORLD_COLOR, "world-arrow", rad=rad, style="--")
        state = following
    ax.plot([], [], color=POLICY_COLOR, linewidth=1.8, label=r"policy: $a_t \sim \pi_\theta(\cdot \mid s_t)$")
    ax.plot([], [], color=WORLD_COLOR, linewidth=1.8, linestyle="--",
            label=r"world: $s_0 \sim \rho_0$, $s_{t+1} \sim P(\cdot \mid s_t, a_t)$, $r_t = R(s_t, a_t, s_{t+1})$")
    ax.legend(loc="upper left", fontsize=9.5, frameon=False, bbox_to_anchor=(0.0, 1.02))
    ax.set_xlim(-2.4, gap * steps + 0.8)
    ax.set_ylim(y_reward - 0.8, y_theta + 1.3)
    ax.axis("off")
    if title:
        ax.set_title(title)
    last = steps - 1
    describe(ax, f"Diagram of the first {steps} steps of a trajectory, s_0 to s_{steps}, as variables joined by "
                 f"arrows. Solid policy arrows run from θ and from each state s_t to the action a_t, for t = 0 to "
                 f"{last}; dashed world arrows run from ρ_0 to s_0, from (s_t, a_t) to the next state s_(t+1), and "
                 f"from s_t, a_t and s_(t+1) to the reward r_t. θ reaches the rewards only through the actions.")
    return ax


#: Colour of the forward pass and of the backward pass of :func:`draw_computation_graph`.
FORWARD_COLOR = "#424242"
BACKWARD_COLOR = "#c62828"


def draw_computation_graph(ax: Axes | None = None, title: str | None = None, network: bool = True) -> Axes:
    r"""The computation graph of one step's REINFORCE loss (chapter 12), forward on top, backward underneath.

    Forward (left to right, gid ``"forward-arrow"``): the parameters produce the logits
    :math:`z` (through the network :math:`\phi(s) \to h \to z` when ``network`` is true, directly,
    :math:`z = \theta_s`, for the tabular policy), the softmax gives :math:`\pi`, the log picks
    :math:`\log \pi(a \mid s)` of the action taken, and the loss is :math:`\ell = -\Psi \log \pi(a \mid s)`.
    The weight :math:`\Psi` (a return, minus a baseline) enters the loss as a number: its node has gid
    ``"constant"`` and no backward arrow leaves the loss toward it.

    Backward (right to left, gid ``"backward-arrow"``, labelled with the local derivative): one arrow per
    forward arrow, from :math:`\partial \ell / \partial \log \pi = -\Psi`, through the log
    (:math:`\mathrm{onehot}(a) / \pi_a`) and the softmax (its Jacobian), together
    :math:`\partial \log \pi_a / \partial z = \mathrm{onehot}(a) - \pi` (equation ``eq-softmax-gradient``), so
    :math:`\delta = \partial \ell / \partial z = \Psi(\pi - \mathrm{onehot}(a))`, then into the layers.

    Parameters
    ----------
    ax : matplotlib Axes, optional
        Where to draw; a new figure when omitted.
    title : str, optional
        Axes title.
    network : bool
        Draw the notes' one-hidden-layer network (:math:`\phi(s)`, :math:`h`, with the weights
        :math:`W_1, \nu_1, W_2, \nu_2`) in front of the logits, or the tabular policy (:math:`\theta_s`).

    Returns
    -------
    Axes
        The Axes drawn on.  Nodes (gid ``"graph-node"``) in forward order; ``len(nodes) - 1`` forward and as
        many backward arrows; one ``"constant"`` node and one ``"constant-arrow"`` into the loss.
    """
    if not isinstance(network, bool):
        raise TypeError(f"network must be a bool, got {type(network).__name__}")
    ax = _new_ax(ax, (12.0, 4.4) if network else (9.5, 4.4))
    if network:
        labels = [r"$\phi(s)$", r"$h = \tanh(W_1 \phi(s) + \nu_1)$", r"$z = W_2 h + \nu_2$"]
        backward = [r"$\partial \ell / \partial W_1,\ \partial \ell / \partial \nu_1$" + "\n" + r"via $\tanh'$",
                    r"$\partial \ell / \partial h = W_2^\top \delta$" + "\n"
                    + r"$\partial \ell / \partial W_2 = \delta h^\top$"]
    else:
        labels = [r"$\theta_s$", r"logits $z = \theta_s$"]
        backward = [r"$\partial \ell / \partial \theta_s = \delta$"]
    labels += [r"$\pi = \mathrm{softmax}(z)$", r"$\log \pi(a \mid s)$", r"loss $\ell = -\Psi \log \pi(a \mid s)$"]
    # Through the softmax the Jacobian diag(pi) - pi pi^T times onehot(a) / pi_a gives onehot(a) - pi.
    backward += [r"$\partial \log \pi_a / \partial z = \mathrm{onehot}(a) - \pi$" + "\n"
                 + r"$\delta = \partial \ell / \partial z = \Psi\,(\pi - \mathrm{onehot}(a))$",
                 r"$\partial \log \pi_a / \partial \pi = \mathrm{onehot}(a) / \pi_a$",
                 r"$\partial \ell / \partial \log \pi = -\Psi$"]
    gap, y = 2.6, 0.0
    positions = [(gap * i, y) for i in range(len(labels))]
    for (x, yy), label in zip(positions, labels):
        text = ax.text(x, yy, label, ha="center", va="center", fontsize=10.5, color=FORWARD_COLOR,
                       bbox=dict(boxstyle="round,pad=0.4", facecolor="white", edgecolor=FORWARD_COLOR, linewidth=1.2))
        text.set_gid("graph-node")
    for start, end in zip(positions[:-1], positions[1:]):
        _arrow(ax, (start[0] + 0.35, y + 0.32), (end[0] - 0.35, y + 0.32), FORWARD_COLOR, "forward-arrow", rad=-0.3)
    for i, ((start, end), label) in enumerate(zip(zip(positions[:-1], positions[1:]), backward)):
        _arrow(ax, (end[0] - 0.35, y - 0.32), (start[0] + 0.35, y - 0.32), BACKWARD_COLOR, "backward-arrow",
               rad=-0.3)
        drop = 0.95 if (len(backward) - i) % 2 else 1.75  # alternate heights, so that long labels do not collide
        ax.text((start[0] + end[0]) / 2, y - drop, label, ha="center", va="top", fontsize=9, color=BACKWARD_COLOR)
    loss_x = positions[-1][0]
    constant = ax.text(loss_x, y + 1.9, r"$\Psi$ (return $-$ baseline): a number, no gradient", ha="center",
                       va="center", fontsize=9.5, color=WORLD_COLOR,
                       bbox=dict(boxstyle="round,pad=0.35", facecolor="white", edgecolor=WORLD_COLOR, linestyle="--"))
    constant.set_gid("constant")
    _arrow(ax, (loss_x, y + 1.6), (loss_x, y + 0.35), WORLD_COLOR, "constant-arrow", style="--")
    ax.plot([], [], color=FORWARD_COLOR, linewidth=1.8, label="forward: compute the loss")
    ax.plot([], [], color=BACKWARD_COLOR, linewidth=1.8, label="backward: the chain rule, local derivatives")
    ax.legend(loc="upper left", fontsize=9.5, frameon=False)
    ax.set_xlim(-1.4, loss_x + 1.6)
    ax.set_ylim(y - 2.7, y + 2.6)
    ax.axis("off")
    if title:
        ax.set_title(title)
    chain = ", then ".join(plain(label) for label in labels)
    describe(ax, f"Computation graph of one step's loss, left to right: {chain}. Forward arrows compute the loss; "
                 f"backward arrows carry the chain rule's local derivatives back, through "
                 f"δ = ∂ℓ/∂z = Ψ (π − onehot(a)), to the {'weights' if network else 'logits θ_s'}. Ψ, the return "
                 f"minus a baseline, enters the loss as a number with no gradient.")
    return ax
