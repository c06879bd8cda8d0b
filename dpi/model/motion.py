"""From graphs to velocity targets and from predicted velocities back to positions (post-processing)."""

from __future__ import annotations

import torch

from dpi.graph.data import NodeType, ParticleGraph
from dpi.model.normalizer import Normalizer


def velocity_targets(graph: ParticleGraph, normalizer: Normalizer, dt: float, plastic: bool) -> torch.Tensor:
    """Normalised velocities from t to t+1 of the particle nodes. Shapes: -> (P, 6 if plastic else 3)."""
    particles = graph.node_type == NodeType.PARTICLE
    actual = normalizer.normalize("velocity", (graph.target_pos[particles] - graph.pos[particles]) / dt)
    if not plastic:
        return actual
    rest = (graph.target_rest_pos[particles] - graph.rest_pos[particles]) / dt
    return torch.cat([normalizer.normalize("rest_velocity", rest), actual], 1)


def next_positions(
    graph: ParticleGraph, prediction: torch.Tensor, normalizer: Normalizer, dt: float, plastic: bool
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Positions at t+1 of the particle nodes: p + v dt. Shapes: prediction (P, D) -> (P, 3), (P, 3) | None."""
    particles = graph.node_type == NodeType.PARTICLE
    actual = graph.pos[particles] + normalizer.denormalize("velocity", prediction[:, -3:]) * dt
    if not plastic:
        return actual, None
    rest = graph.rest_pos[particles] + normalizer.denormalize("rest_velocity", prediction[:, :3]) * dt
    return actual, rest
