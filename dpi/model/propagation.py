"""One propagation stage of DPI-Net: encoders, then L steps of relation and particle propagation."""
from __future__ import annotations

import torch
from torch import nn
from torch_geometric.nn import MessagePassing


def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers, each followed by a ReLU."""
    layers: list[nn.Module] = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(fan_in, fan_out), nn.ReLU()]
    return nn.Sequential(*layers)


class PropagationStage(MessagePassing):
    """Multi-step propagation over one stage's relations (Li et al. 2019, Sec. 3).

    Per stage, encoders run once: c_i = f_P(x_i) for receivers and c_ij = f_R(r_ij) for relations.
    Each of `steps` steps then computes effects e_ij = relu(W_R [c_ij, h_i, h_j]), sums them per
    receiver and updates h_i = relu(W_P [c_i, sum_j e_ij] + h_i). Nodes outside `receivers` keep h.

    Shapes: h (n, effect), x (n, node_dim), edge_index (2, E) (row 0 sender j, row 1 receiver i),
    relation_features (E, relation_dim), receivers (n,) bool -> (n, effect).
    """

    def __init__(self, node_dim: int, relation_dim: int, steps: int, particle_hidden: int = 200,
                 relation_hidden: int = 300, effect: int = 200):
        super().__init__(aggr="add")
        self.steps = steps
        self.particle_encoder = mlp([node_dim, particle_hidden, particle_hidden])
        self.relation_encoder = mlp([relation_dim, relation_hidden, relation_hidden, relation_hidden])
        self.relation_propagator = nn.Linear(relation_hidden + 2 * effect, effect)
        self.particle_propagator = nn.Linear(particle_hidden + effect, effect)

    def forward(self, h: torch.Tensor, x: torch.Tensor, edge_index: torch.Tensor, relation_features: torch.Tensor,
                receivers: torch.Tensor) -> torch.Tensor:
        particle_code = self.particle_encoder(x[receivers])
        relation_code = self.relation_encoder(relation_features)
        for _ in range(self.steps):
            aggregated = self.propagate(edge_index, h=h, relation_code=relation_code)
            updated = torch.relu(self.particle_propagator(torch.cat([particle_code, aggregated[receivers]], 1))
                                 + h[receivers])
            h = h.index_put((receivers,), updated)
        return h

    def message(self, h_i: torch.Tensor, h_j: torch.Tensor, relation_code: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.relation_propagator(torch.cat([relation_code, h_i, h_j], 1)))
