import torch
from torch_geometric.data import Batch

from dpi.graph.data import NodeType, RelationType
from tasks.dynamics import add_input_noise
from tests.test_model import samples_for, tiny_model


def test_input_noise_moves_the_inputs_and_keeps_the_targets(imported_data):
    model = tiny_model("boxbath", imported_data)
    clean = Batch.from_data_list([samples_for(model, imported_data, "boxbath")[5]])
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
