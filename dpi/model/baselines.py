"""Baselines without learned propagation. (The learned baselines are DPINet configurations: conf/model/.)"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from dpi.graph.data import NodeType, ParticleGraph
from dpi.model.normalizer import Normalizer
from dpi.scene import Scene


class ConstantVelocity(nn.Module):
    """Every particle keeps its current velocity: the floor a learned model must beat.

    Shapes: forward(graph) -> (P, D) normalised velocities, as DPINet.
    """

    def __init__(self, scene: Scene, stats: dict, name: str = "constant_velocity", **unused: Any):
        super().__init__()
        self.scene = scene
        self.normalizer = Normalizer(stats)
        self.out_dim = 6 if self.scene.has_plastic else 3
        self.graph_settings = {"relations": "radius", "max_particles": None}

    def forward(self, graph: ParticleGraph) -> torch.Tensor:
        particles = graph.node_type == NodeType.PARTICLE
        actual = self.normalizer.normalize("velocity", graph.vel[particles, -1])
        if not self.scene.has_plastic:
            return actual
        return torch.cat([self.normalizer.normalize("rest_velocity", graph.rest_vel[particles, -1]), actual], 1)
