import pytest
import torch
from torch_geometric.data import Batch

from datamodules.pushforward import pushed_forward
from dpi.errors import ConfigError
from dpi.graph.data import NodeType, RelationType
from dpi.simulator import LearnedSimulator
from tasks.dynamics import DynamicsTask, add_input_noise, add_position_noise, warmup_scale
from tests.helpers import graph_part, samples_for, tiny_model


def test_input_noise_moves_the_inputs_and_keeps_the_targets(simulated_data):
    model = tiny_model("boxbath", simulated_data)
    clean = Batch.from_data_list([samples_for(model, simulated_data, "boxbath")[5]])
    torch.manual_seed(0)
    noisy = add_input_noise(clean.clone(), 0.05, 1 / 60)
    particles = clean.node_type == NodeType.PARTICLE
    walk = noisy.vel[particles, -1] - clean.vel[particles, -1]
    assert 0.045 < walk.std().item() < 0.055
    # the position at t carries the noise of the last velocity; the targets stay the truth
    torch.testing.assert_close(noisy.pos[particles] - clean.pos[particles], walk / 60)
    assert torch.equal(noisy.target_pos, clean.target_pos)
    leaf, root = noisy.edge_index[:, noisy.relation_type == RelationType.LEAF_TO_ROOT]
    roots = torch.nonzero(noisy.node_type == NodeType.ROOT).flatten()
    assert len(roots)
    for r in roots[:5]:  # roots stay at the mean of their (now noisy) particles
        torch.testing.assert_close(noisy.pos[r], noisy.pos[leaf[root == r]].mean(0))


class StandStill(torch.nn.Module):
    """Predicts that every particle stays where it is (rest positions too)."""

    def __init__(self, model):
        super().__init__()
        self.scene, self.normalizer = model.scene, model.normalizer

    def forward(self, graph):
        particles = int((graph.node_type == NodeType.PARTICLE).sum())
        still = self.normalizer.normalize("velocity", torch.zeros(particles, 3))
        if not self.scene.has_plastic:
            return still
        return torch.cat([self.normalizer.normalize("rest_velocity", torch.zeros(particles, 3)), still], 1)


def test_pushforward_trains_on_the_models_own_prediction(simulated_data):
    model = tiny_model("ricegrip", simulated_data)
    dataset = samples_for(model, simulated_data, "ricegrip")
    h = dataset.history
    frames = [h + 10, h + 1, h + 2, h + 10]  # the second can take one step of its own, the others two
    batch = Batch.from_data_list([dataset[dataset.index.index((0, t))] for t in frames])
    simulator = LearnedSimulator(StandStill(model), dataset.builder)
    pushed = pushed_forward(simulator, dataset, [(0, t) for t in frames], steps=[0, 2, 2, 2])
    assert torch.equal(pushed.frame, batch.frame) and torch.equal(pushed.target_pos, batch.target_pos)
    particles = pushed.node_type == NodeType.PARTICLE
    graphs = [graph_part(pushed, k) for k in range(len(frames))]
    for key in ("edge_index", "pos", "vel", "target_pos"):  # no steps: the sample as it was
        assert torch.equal(graphs[0][key], graph_part(batch, 0)[key])
    for graph, t in zip(graphs[1:], frames[1:]):
        start = dataset[dataset.index.index((0, max(t - 2, h)))]
        p = graph["node_type"] == NodeType.PARTICLE
        # standing still: particles (and rest positions) are where they were at the start, not moving
        torch.testing.assert_close(graph["pos"][p], start.pos[p])
        torch.testing.assert_close(graph["rest_pos"][p], start.rest_pos[p])
        assert graph.vel[p, -1].abs().max() == 0
        # the fingers follow the truth; roots stay at their particles' mean
        truth = dataset[dataset.index.index((0, t))]
        shapes, roots = graph.node_type == NodeType.SHAPE, graph.node_type == NodeType.ROOT
        torch.testing.assert_close(graph.pos[shapes], truth.pos[shapes])
        torch.testing.assert_close(graph.pos[roots], start.pos[roots])
    assert particles.sum() == batch.node_type.eq(NodeType.PARTICLE).sum()


def test_pushforward_targets_take_the_truths_step_and_the_pulled_part_of_the_drift(simulated_data):
    model = tiny_model("ricegrip", simulated_data)
    dataset = samples_for(model, simulated_data, "ricegrip")
    t = dataset.history + 10
    simulator = LearnedSimulator(StandStill(model), dataset.builder)
    start, now = dataset.states(0, t - 2)[0], dataset.states(0, t)
    step, rest_step = now[1].positions - now[0].positions, now[1].rest_positions - now[0].rest_positions
    for pull in (0.0, 0.25):
        pushed = pushed_forward(simulator, dataset, [(0, t)], steps=[2], pull=pull)
        p = pushed.node_type == NodeType.PARTICLE
        # standing still for two steps: the pushed frame is the start; the target is the truth's step
        # from it, and the pulled part of the way back to the truth
        drift, rest_drift = now[0].positions - start.positions, now[0].rest_positions - start.rest_positions
        assert drift.abs().max() > 1e-4  # the particles moved over those two steps: the pull shows
        torch.testing.assert_close(pushed.target_pos[p], start.positions + step + pull * drift)
        torch.testing.assert_close(pushed.target_rest_pos[p], start.rest_positions + rest_step + pull * rest_drift)
    whole = pushed_forward(simulator, dataset, [(0, t)], steps=[2], pull=1.0)
    assert torch.equal(whole.target_pos[p], now[1].positions)  # all the way: the true next frame, as read
    unpushed = pushed_forward(simulator, dataset, [(0, t)], steps=[0], pull=0.0)
    torch.testing.assert_close(unpushed.target_pos[p], now[1].positions)  # no steps: the true next frame
    with pytest.raises(ConfigError, match="task.pushforward_pull"):
        DynamicsTask(env={}, model={}, stats={}, pushforward_pull=1.5)  # checked before anything is built
    with pytest.raises(ConfigError, match="task.pushforward_pull"):
        DynamicsTask(env={}, model={}, stats={}, pushforward_pull="step")


def test_position_noise_moves_positions_alone_and_roots_follow(simulated_data):
    model = tiny_model("boxbath", simulated_data)
    clean = Batch.from_data_list([samples_for(model, simulated_data, "boxbath")[5]])
    torch.manual_seed(0)
    noisy = add_position_noise(clean.clone(), 0.01)
    particles = clean.node_type == NodeType.PARTICLE
    moved = noisy.pos[particles] - clean.pos[particles]
    assert 0.009 < moved.std().item() < 0.011
    assert torch.equal(noisy.vel, clean.vel) and torch.equal(noisy.target_pos, clean.target_pos)
    leaf, root = noisy.edge_index[:, noisy.relation_type == RelationType.LEAF_TO_ROOT]
    r = torch.nonzero(noisy.node_type == NodeType.ROOT).flatten()[0]
    torch.testing.assert_close(noisy.pos[r], noisy.pos[leaf[root == r]].mean(0))


def test_the_rate_warms_up_linearly_over_the_first_steps():
    assert [warmup_scale(step, 4) for step in range(6)] == [0.25, 0.5, 0.75, 1.0, 1.0, 1.0]
    assert warmup_scale(0, 0) == 1.0  # no warm-up
