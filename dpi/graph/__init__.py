"""Interaction graphs: radius relations, shape contacts, hierarchy of roots, batched as PyG data. The
builders (`builder`, `batched`) are for the learned simulator and the datamodule; the rest of the
project reads graphs through these types."""

from dpi.graph.data import NodeType, ParticleGraph, RelationType

__all__ = ["NodeType", "ParticleGraph", "RelationType"]
