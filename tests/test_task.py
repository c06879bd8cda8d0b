import torch
from torch_geometric.data import Batch

from dpi.graph.data import NodeType, RelationType
from tasks.dynamics import add_input_noise
from tests.test_model import samples_for, tiny_model


def test_input_noise_moves_the_inputs_and_keeps_the_targets(imported_data):
    model = tiny_model("boxbath", imported_data)
    clean = Batch.from_data_list([samples_for(model, imported_data, "boxbath")[5]])
    torch.manual_seed(0)
    noisy = add_input_noise(clean.clone(), 0.0, 1 / 60, position_std=0.003)
    particles = clean.node_type == NodeType.PARTICLE
    jitter = noisy.pos[particles] - clean.pos[particles]
    assert 0.0027 < jitter.std().item() < 0.0033
    assert torch.equal(noisy.vel, clean.vel)                  # position noise only
    assert torch.equal(noisy.target_pos, clean.target_pos)    # the model must undo the jitter
    roots = clean.node_type == NodeType.ROOT
    assert roots.any()
    leaf, root = noisy.edge_index[:, noisy.relation_type == RelationType.LEAF_TO_ROOT]  # roots follow their particles
    for r in torch.nonzero(roots).flatten()[:5]:
        torch.testing.assert_close(noisy.pos[r], noisy.pos[leaf[root == r]].mean(0))
    walked = add_input_noise(clean.clone(), 0.05, 1 / 60)
    torch.testing.assert_close(walked.pos[particles] - clean.pos[particles],
                               (walked.vel[particles] - clean.vel[particles])[:, -1] / 60)
