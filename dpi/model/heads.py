"""Motion predictors per material, reading particle effects, predicting normalised velocities at t+1."""

from __future__ import annotations

import torch
from torch import nn
from torch_geometric.utils import scatter

from dpi.graph.shapes import quat_to_matrix
from dpi.model import fused
from dpi.model.normalizer import Normalizer


class Predictor(nn.Module):
    """Linear-ReLU-Linear-ReLU-Linear (bias and ReLU fused into each product where that applies).
    Shapes: (m, effect) -> (m, out)."""

    def __init__(self, effect: int, out: int, hidden: int = 200, fuse: bool = True):
        super().__init__()
        self.linear_0 = nn.Linear(effect, hidden)
        self.linear_1 = nn.Linear(hidden, hidden)
        self.linear_2 = nn.Linear(hidden, out)
        self.out_dim = out
        self.fuse = fuse

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        layers = [(layer.weight, layer.bias, relu) for layer, relu in zip(self.linears, (True, True, False))]
        return fused.linear_chain(h, layers, fused.way_for(h, self.fuse))

    @property
    def linears(self) -> tuple[nn.Linear, nn.Linear, nn.Linear]:
        return self.linear_0, self.linear_1, self.linear_2


class RigidHead(nn.Module):
    """One rigid motion per object from the mean effect of its particles.

    The predictor gives a quaternion (added to the identity, then normalised) and the centre of mass's
    normalised velocity (or, given the particles' `velocity` at t, the normalised change of the centre's
    velocity); every particle then moves by that one rotation and translation, so the object stays
    exactly rigid. Shapes: h (m, effect), pos (m, 3), objects (m,), velocity (m, 3) | None ->
    normalised velocity (m, 3).
    """

    def __init__(self, effect: int, hidden: int = 200):
        super().__init__()
        # plain: one row per object leaves nothing to fuse, and the rotation magnifies the fused rounding
        self.predictor = Predictor(effect, 7, hidden, fuse=False)
        self.register_buffer("identity", torch.tensor([0.0, 0.0, 0.0, 1.0]), persistent=False)

    def forward(
        self,
        h: torch.Tensor,
        pos: torch.Tensor,
        objects: torch.Tensor,
        normalizer: Normalizer,
        dt: float,
        velocity: torch.Tensor | None = None,
    ) -> torch.Tensor:
        objects = torch.unique(objects, return_inverse=True)[1]
        out = self.predictor(scatter(h, objects, 0, reduce="mean"))  # (objects, 7)
        quat = out[:, :4] + self.identity
        rotation = quat_to_matrix(quat)  # normalised there; a zero quaternion gives the identity
        if velocity is None:
            centre_velocity = normalizer.denormalize("velocity", out[:, 4:])
        else:
            centre_velocity = scatter(velocity, objects, 0, reduce="mean") + normalizer.denormalize(
                "acceleration", out[:, 4:]
            )
        centre = scatter(pos, objects, 0, reduce="mean")
        arm = pos - centre[objects]
        moved = centre[objects] + centre_velocity[objects] * dt + torch.einsum("mij,mj->mi", rotation[objects], arm)
        return normalizer.normalize("velocity", (moved - pos) / dt)
