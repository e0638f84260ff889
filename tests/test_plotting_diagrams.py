"""Tests of reinforce_edu.plotting.diagrams: the two diagrams draw who decides what, and bad input is refused."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from reinforce_edu.plotting import artists_with_gid  # noqa: E402
from reinforce_edu.plotting.diagrams import (  # noqa: E402
    BACKWARD_COLOR,
    FORWARD_COLOR,
    POLICY_COLOR,
    WORLD_COLOR,
    draw_agent_environment_loop,
    draw_causal_chain,
    draw_computation_graph,
)


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


def texts(ax):
    return [t.get_text() for t in ax.texts]


def test_loop_has_two_boxes_and_one_arrow_each_way():
    ax = draw_agent_environment_loop(title="loop")
    for gid in ("agent", "environment", "loop-action", "loop-feedback"):
        assert len(artists_with_gid(ax, gid)) == 1, gid
    labels = " ".join(texts(ax))
    # what crosses between the boxes: the action one way, reward and next state the other
    assert "a_t" in labels and "r_t" in labels and "s_{t+1}" in labels
    assert ax.get_title() == "loop"


@pytest.mark.parametrize("steps", [1, 2, 3])
def test_causal_chain_counts_policy_and_world_arrows(steps):
    ax = draw_causal_chain(steps=steps)
    policy_arrows = artists_with_gid(ax, "policy-arrow")
    world_arrows = artists_with_gid(ax, "world-arrow")
    # per step: theta -> a_t and s_t -> a_t for the policy; s_t, a_t -> s_{t+1} and three arrows into r_t for the world
    assert len(policy_arrows) == 2 * steps
    assert len(world_arrows) == 5 * steps + 1  # plus rho_0 -> s_0
    assert {matplotlib.colors.to_hex(a.get_edgecolor()) for a in policy_arrows} == {POLICY_COLOR}
    assert {matplotlib.colors.to_hex(a.get_edgecolor()) for a in world_arrows} == {WORLD_COLOR}
    nodes = [t.get_text() for t in artists_with_gid(ax, "node")]
    expected = {r"$\theta$", r"$\rho_0$"} | {f"$s_{t}$" for t in range(steps + 1)}
    expected |= {f"$a_{t}$" for t in range(steps)} | {f"$r_{t}$" for t in range(steps)}
    assert set(nodes) == expected and len(nodes) == len(expected)


def test_causal_chain_policy_arrows_end_at_actions_only():
    ax = draw_causal_chain(steps=2)
    action_positions = {t.get_position() for t in artists_with_gid(ax, "node") if t.get_text().startswith("$a_")}
    for arrow in artists_with_gid(ax, "policy-arrow"):
        assert tuple(arrow._posA_posB[1]) in action_positions


def test_causal_chain_refuses_bad_steps():
    with pytest.raises(ValueError, match="steps must be at least 1, got 0"):
        draw_causal_chain(steps=0)
    with pytest.raises(TypeError, match="steps must be an int, got float"):
        draw_causal_chain(steps=2.0)
    with pytest.raises(TypeError, match="ax must be a matplotlib Axes or None, got str"):
        draw_agent_environment_loop(ax="left")


def test_draws_on_a_given_axes():
    fig, (left, right) = plt.subplots(1, 2)
    assert draw_agent_environment_loop(ax=left) is left
    assert draw_causal_chain(ax=right) is right


@pytest.mark.parametrize("network, n_nodes", [(True, 6), (False, 5)])
def test_computation_graph_has_one_backward_arrow_per_forward_arrow_and_none_to_the_weight(network, n_nodes):
    ax = draw_computation_graph(network=network, title="graph")
    nodes = [t.get_text() for t in artists_with_gid(ax, "graph-node")]
    assert len(nodes) == n_nodes
    assert "softmax" in nodes[-3] and nodes[-2].startswith(r"$\log \pi") and nodes[-1].startswith("loss")
    assert ("W_1" in " ".join(nodes)) is network and ("theta_s" in nodes[0]) is not network
    forward, backward = artists_with_gid(ax, "forward-arrow"), artists_with_gid(ax, "backward-arrow")
    assert len(forward) == len(backward) == n_nodes - 1
    assert {matplotlib.colors.to_hex(a.get_edgecolor()) for a in forward} == {FORWARD_COLOR}
    assert {matplotlib.colors.to_hex(a.get_edgecolor()) for a in backward} == {BACKWARD_COLOR}
    # forward arrows point right, backward arrows point left
    assert all(a._posA_posB[1][0] > a._posA_posB[0][0] for a in forward)
    assert all(a._posA_posB[1][0] < a._posA_posB[0][0] for a in backward)
    # the weight Psi enters the loss as a number: one arrow into the loss, no backward arrow reaches it
    (constant,) = artists_with_gid(ax, "constant")
    assert "no gradient" in constant.get_text()
    assert len(artists_with_gid(ax, "constant-arrow")) == 1
    labels = " ".join(texts(ax))
    assert r"\mathrm{onehot}(a) - \pi" in labels and r"\Psi\,(\pi - \mathrm{onehot}(a))" in labels
    assert ax.get_title() == "graph"


def test_computation_graph_refuses_a_non_bool_and_draws_on_a_given_axes():
    with pytest.raises(TypeError, match="network must be a bool, got int"):
        draw_computation_graph(network=1)
    fig, ax = plt.subplots()
    assert draw_computation_graph(ax=ax) is ax
