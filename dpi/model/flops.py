"""The matrix products of one DPI-Net step (fast path), counted from its graph: the work that bounds
its time from below (benchmarks/step_speed.py times each at its shape for the floor)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from dpi.graph.data import NodeType, ParticleGraph
from dpi.materials import Material
from dpi.model.dpinet import DPINet
from dpi.model.propagation import StageRelations


@dataclass(frozen=True)
class MatrixProduct:
    """`count` products of a (rows, fan_in) by a (fan_in, fan_out) matrix."""

    rows: int
    fan_in: int
    fan_out: int
    count: int = 1

    @property
    def flops(self) -> int:
        return 2 * self.rows * self.fan_in * self.fan_out * self.count


def _layers(module: nn.Module, rows: int) -> list[MatrixProduct]:
    return [MatrixProduct(rows, m.in_features, m.out_features) for m in module.modules() if isinstance(m, nn.Linear)]


def step_products(model: DPINet, graph: ParticleGraph) -> list[MatrixProduct]:
    """Every matrix product of `model(graph)` on the fast path, stage by stage, then the heads (not the
    features: in `relative` mode their few 3x3 rotations per shape relation are left out)."""
    products = []
    for spec, edge_index, _, receivers in model.stage_inputs(graph):
        stage, relations = model.stages[spec.name], StageRelations.of(edge_index, receivers)
        r, s, e = len(relations.receivers), len(relations.senders), len(relations.order)
        effect = model.effect
        relation_code = stage.relation_propagator.in_features - 2 * effect
        particle_code = stage.particle_propagator.in_features - effect
        products += _layers(stage.particle_encoder, r) + _layers(stage.relation_encoder, e)
        products += [MatrixProduct(e, relation_code, effect), MatrixProduct(r, particle_code, effect)]
        # per step: receiver and sender shares of the relation propagator, the effect share of the update
        products += [MatrixProduct(n, effect, effect, spec.steps) for n in (r, s, r)]
    particles = graph.node_type == NodeType.PARTICLE
    material = graph.material[particles]
    heads = [(model.unified_head, int(particles.sum()))] if model.unified_head is not None else []
    for head, kind in ((model.fluid_head, Material.FLUID), (model.plastic_head, Material.PLASTIC)):
        heads.append((head, int((material == kind).sum())))
    if model.rigid_head is not None:
        rigid = material == Material.RIGID
        objects = len(torch.unique(graph.object_index[particles][rigid]))
        heads.append((model.rigid_head, objects))
        products.append(MatrixProduct(int(rigid.sum()), 3, 3))  # each particle's rotation
    return products + [p for head, rows in heads if head is not None and rows for p in _layers(head, rows)]
