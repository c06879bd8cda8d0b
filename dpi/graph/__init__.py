"""Interaction graphs: radius relations, shape contacts, hierarchy of roots, batched as PyG data."""

from dpi.graph.builder import GraphBuilder, RolloutStructure
from dpi.graph.data import NodeType, ParticleGraph, RelationType

__all__ = ["GraphBuilder", "RolloutStructure", "NodeType", "ParticleGraph", "RelationType"]
