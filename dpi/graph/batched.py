"""Graphs of one or many rollouts built as one batch, with a fixed number of tensor operations instead
of one builder call per rollout (training batches, control's 20 candidates, rollouts advanced
together). Node and relation order are those of `Batch.from_data_list` of the rollouts' graphs built
one by one, so a model computes the same numbers from either.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from dpi.graph.builder import (
    GraphBuilder,
    RolloutStructure,
    RootMeans,
    as_real,
    node_rows,
    outside_rigid,
    shape_rows,
)
from dpi.graph.data import ParticleGraph, RelationType
from dpi.graph.neighbors import grid_cells, grid_pairs, radius_pairs
from dpi.graph.shapes import quat_to_matrix, rotated_box_distance
from dpi.sim.kernels import TABLE_CELLS_MIN, TABLE_CELLS_PER_PARTICLE
from dpi.state import FrameState


def joined(parts: Sequence[torch.Tensor]) -> torch.Tensor:
    """The rollouts' rows one after another; a single rollout's as they are (no copy, so that gradients
    reach it as they would without the batch)."""
    return parts[0] if len(parts) == 1 else torch.cat(list(parts))


def _offsets(counts: torch.Tensor) -> torch.Tensor:
    """0, then the running sums of `counts`. Shapes: (K,) -> (K + 1,)."""
    return torch.cat([torch.zeros(1, dtype=torch.long), torch.cumsum(counts, 0)])


def _ranges(starts: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
    """starts[0] .. starts[0] + lengths[0] - 1, then the next range, ... Shapes: (K,), (K,) -> (sum,)."""
    first = torch.cumsum(lengths, 0) - lengths
    return torch.repeat_interleave(starts - first, lengths) + torch.arange(int(lengths.sum()))


@dataclass
class StructureBatch:
    """The structures of K rollouts whose graphs are built together, in the batch's numbering.

    Shapes: P particles and R roots of all rollouts, S shapes each, n nodes in all; node order per
    rollout [particles | shapes | roots], rollout after rollout.
    """

    structures: list[RolloutStructure]
    particle_graph: torch.Tensor  # (P,) the rollout of each particle
    particle_ptr: torch.Tensor  # (K + 1,) first particle of each rollout
    particle_node: torch.Tensor  # (P,) its node in the batch
    shape_node: torch.Tensor  # (K * S,)
    node_source: torch.Tensor  # (n,) the row of [particles | shapes | roots], rollout-major, of each node
    instance: torch.Tensor  # (P,) objects numbered over the batch
    rigid_object: torch.Tensor  # (K * objects,) bool
    root_means: RootMeans  # over the batch's particles and roots
    labels: dict[str, torch.Tensor]  # node_type, kind, material, object_index, batch: (n,) long
    ptr: torch.Tensor  # (K + 1,) first node of each graph
    num_objects: torch.Tensor  # (K,) objects and shapes of each graph (ParticleGraph.__inc__)
    root_index: torch.Tensor  # (2, E_root) in the batch's numbering
    root_type: torch.Tensor  # (E_root,) long
    root_counts: torch.Tensor  # (K,) root relations per rollout
    extents: torch.Tensor  # (K, S, 3) the shapes' half extents
    half_extents: torch.Tensor | None  # (n, 3), zero off shapes

    @classmethod
    def of(cls, structures: Sequence[RolloutStructure]) -> StructureBatch:
        structures = list(structures)
        k, s = len(structures), structures[0].num_shapes
        particles = torch.tensor([x.num_particles for x in structures])
        roots = torch.tensor([x.num_roots for x in structures])
        nodes = torch.tensor([x.num_nodes for x in structures])
        ptr, particle_ptr = _offsets(nodes), _offsets(particles)
        total = int(particle_ptr[-1])
        # each node's row in [all particles | all shapes | all roots]
        first_root = _offsets(roots)[:-1]
        starts = torch.stack([particle_ptr[:-1], total + s * torch.arange(k), total + k * s + first_root], 1).flatten()
        node_source = _ranges(starts, torch.stack([particles, torch.full((k,), s), roots], 1).flatten())
        node_of_row = torch.empty_like(node_source)
        node_of_row[node_source] = torch.arange(len(node_source))
        particle_graph = torch.repeat_interleave(torch.arange(k), particles)
        objects = len(structures[0].rigid_object)
        labels = {key: torch.cat([x.node_labels[key] for x in structures]) for key in structures[0].node_labels}
        object_counts = torch.full((k,), objects + s)
        labels["object_index"] += torch.repeat_interleave(_offsets(object_counts)[:-1], nodes)
        labels["batch"] = torch.repeat_interleave(torch.arange(k), nodes)
        root_of = torch.cat(
            [torch.where(x.root_of >= 0, x.root_of + first, x.root_of) for x, first in zip(structures, first_root)]
        )
        return cls(
            structures=structures,
            particle_graph=particle_graph,
            particle_ptr=particle_ptr,
            particle_node=node_of_row[:total],
            shape_node=node_of_row[total : total + k * s],
            node_source=node_source,
            instance=torch.cat([x.instance for x in structures]) + objects * particle_graph,
            rigid_object=torch.cat([x.rigid_object for x in structures]),
            root_means=RootMeans.of(root_of, int(roots.sum())),
            labels=labels,
            ptr=ptr,
            num_objects=object_counts,
            root_index=torch.cat([x.root_index + first for x, first in zip(structures, ptr[:-1])], 1),
            root_type=torch.cat([x.root_type for x in structures]),
            root_counts=torch.tensor([x.root_index.shape[1] for x in structures]),
            extents=torch.stack([x.half_extents for x in structures]),
            half_extents=torch.cat([shape_rows(x, x.half_extents) for x in structures]) if s else None,
        )

    @property
    def num_graphs(self) -> int:
        return len(self.structures)

    @property
    def num_shapes(self) -> int:
        return self.structures[0].num_shapes

    def at_shape_nodes(self, shape_values: torch.Tensor) -> torch.Tensor:
        """The shapes' rows (K * S, D) placed at their nodes, zero elsewhere. Shapes: -> (n, D)."""
        return shape_values.new_zeros(len(self.node_source), shape_values.shape[1]).index_copy(
            0, self.shape_node, shape_values
        )

    def nodes(self, particle_values: torch.Tensor, shape_values: torch.Tensor) -> torch.Tensor:
        """Per-node rows from the batch's particle rows (P, ...) and shape rows (K * S, ...), roots the
        mean of their particles: each rollout's `node_rows`, stacked."""
        rows = node_rows(self.root_means, particle_values, shape_values)
        return rows if self.num_graphs == 1 else rows.index_select(0, self.node_source)


def build_batch(
    builder: GraphBuilder,
    batch: StructureBatch,
    states: Sequence[FrameState],
    params: torch.Tensor,
    targets: Sequence[FrameState] | None = None,
    collated: bool = True,
    **graph_attrs,
) -> ParticleGraph:
    """The graphs of K states (state c of rollout c of `batch`) as one batch, with the states at t + 1
    as training targets where `targets` are given. Every graph of the project is built here.

    Equal in every tensor to `Batch.from_data_list` of the K graphs built one by one (each a batch of
    one with `collated=False`: no `batch` or `ptr`, as a dataset item). `graph_attrs` are per-graph
    values (e.g. `rollout`, `frame`: (K,) tensors, or ints for one graph).

    Shapes: params (K, P).
    """
    s = batch.num_shapes
    positions = joined([x.positions for x in states])
    shape_positions = joined([x.shape_positions for x in states])
    shape_velocities = joined([x.shape_velocities for x in states])
    pairs = _batch_pairs(builder, batch, positions)
    edge_index, relation_type = _batch_relations(builder, batch, pairs, positions, shape_positions, states)
    labels = batch.labels if collated else {k: v for k, v in batch.labels.items() if k != "batch"}
    graph = ParticleGraph(
        edge_index=edge_index,
        relation_type=relation_type,
        **labels,
        num_objects=batch.num_objects if collated else int(batch.num_objects[0]),
        num_nodes=len(batch.node_source),
        pos=batch.nodes(positions, shape_positions),
        vel=batch.nodes(joined([x.velocities for x in states]), shape_velocities),
        params=params,
        **graph_attrs,
    )
    if collated:
        graph.ptr = batch.ptr
    if states[0].rest_positions is not None:
        graph.rest_pos = batch.nodes(joined([x.rest_positions for x in states]), shape_positions)
        graph.rest_vel = batch.nodes(joined([x.rest_velocities for x in states]), shape_velocities)
    if s:
        graph.quat = batch.at_shape_nodes(joined([as_real(x.shape_quats) for x in states]))
        graph.half_extents = batch.half_extents
    if targets is not None:
        target_shapes = joined([x.shape_positions for x in targets])
        graph.target_pos = batch.nodes(joined([x.positions for x in targets]), target_shapes)
        if targets[0].rest_positions is not None:
            graph.target_rest_pos = batch.nodes(joined([x.rest_positions for x in targets]), target_shapes)
        if s:
            graph.target_quat = batch.at_shape_nodes(joined([as_real(x.shape_quats) for x in targets]))
    return graph


def _batch_pairs(builder: GraphBuilder, batch: StructureBatch, positions: torch.Tensor) -> torch.Tensor:
    """Particle pairs of every rollout (`GraphBuilder.particle_pairs`), in the batch's particle
    numbering, rollout after rollout. Radius pairs on the grid come from one search for all rollouts
    where that applies (`_shared_grid_pairs`), else from one search per rollout.

    Shapes: positions (P, 3) -> (2, E) sender, receiver.
    """
    if builder.relations_mode == "radius" and builder.neighbor_backend == "grid":
        pairs = _shared_grid_pairs(builder, batch, positions)
        if pairs is not None:
            return pairs
    ptr = batch.particle_ptr
    return torch.cat(
        [builder.particle_pairs(x, positions[ptr[c] : ptr[c + 1]]) + ptr[c] for c, x in enumerate(batch.structures)],
        1,
    )


def _shared_grid_pairs(builder: GraphBuilder, batch: StructureBatch, positions: torch.Tensor) -> torch.Tensor | None:
    """Radius pairs of every rollout sorted by (receiver, sender), from one grid search for all (each
    rollout moved to its own stretch of x in float64, so no pair joins two); a rollout spread over too
    many cells for a dense grid (one that diverges) is searched alone, as it would make every lookup of
    the shared grid slow. None where the grid cannot take the points.

    Shapes: positions (P, 3) -> (2, E) sender, receiver.
    """
    radius = builder.scene.neighbor_radius
    points = positions.detach().float()
    graph_of, ptr = batch.particle_graph, batch.particle_ptr
    index = graph_of[:, None].expand(-1, 3)
    low = points.new_zeros(batch.num_graphs, 3).scatter_reduce_(0, index, points, "amin", include_self=False)
    high = points.new_zeros(batch.num_graphs, 3).scatter_reduce_(0, index, points, "amax", include_self=False)
    cells = grid_cells(low, high, radius).prod(1)
    shared = cells <= TABLE_CELLS_PER_PARTICLE * (ptr[1:] - ptr[:-1]) + TABLE_CELLS_MIN  # False where not finite
    width = torch.where(shared, (high - low)[:, 0].double() + 4 * radius, 0.0)
    apart = points.double() - low.double().index_select(0, graph_of)
    apart[:, 0] += (torch.cumsum(width, 0) - width).index_select(0, graph_of)
    if bool(shared.all()):
        return grid_pairs(points, apart, radius)
    rows = torch.nonzero(shared.index_select(0, graph_of)).flatten()
    found = grid_pairs(points[rows], apart[rows], radius)
    if found is None:
        return None
    alone = [radius_pairs(points[ptr[c] : ptr[c + 1]], radius) + ptr[c] for c in torch.nonzero(~shared).flatten()]
    pairs = torch.cat([rows[found], *alone], 1)
    return pairs[:, torch.argsort(graph_of.index_select(0, pairs[1]), stable=True)]


def _batch_relations(
    builder: GraphBuilder,
    batch: StructureBatch,
    pairs: torch.Tensor,
    positions: torch.Tensor,
    shape_positions: torch.Tensor,
    states: Sequence[FrameState],
) -> tuple[torch.Tensor, torch.Tensor]:
    """Every rollout's relations, in the batch's node numbering and in the order of their collated
    graphs: per rollout its particle, contact and root relations. Shapes: -> (2, E), (E,)."""
    k = batch.num_graphs
    pairs = outside_rigid(pairs, batch.instance, batch.rigid_object)
    leaf_counts = torch.bincount(batch.particle_graph.index_select(0, pairs[1]), minlength=k)
    leaf = batch.particle_node.index_select(0, pairs.flatten()).view(2, -1)
    contact, contact_counts = _batch_contacts(builder, batch, positions, shape_positions, states)
    types = [
        torch.full((leaf.shape[1],), RelationType.PARTICLE_PARTICLE, dtype=torch.long),
        torch.full((contact.shape[1],), RelationType.SHAPE_PARTICLE, dtype=torch.long),
        batch.root_type,
    ]
    counts = torch.stack([leaf_counts, contact_counts, batch.root_counts], 1)  # (K, 3): rollout-major
    part_start = torch.tensor([0, leaf.shape[1], leaf.shape[1] + contact.shape[1]])
    within_part = torch.cumsum(counts, 0) - counts  # where each rollout's block starts in its part
    order = _ranges((part_start + within_part).flatten(), counts.flatten())
    edge_index = torch.cat([leaf, contact, batch.root_index], 1).index_select(1, order)
    return edge_index, torch.cat(types).index_select(0, order)


def _batch_contacts(
    builder: GraphBuilder,
    batch: StructureBatch,
    positions: torch.Tensor,
    shape_positions: torch.Tensor,
    states: Sequence[FrameState],
) -> tuple[torch.Tensor, torch.Tensor]:
    """Shape-particle relations of every rollout (`contact_pairs`: within the contact radius of a box,
    every pair for `relations=complete`), per rollout by shape then particle, and how many each has.
    Shapes: -> (2, C) sender shape node, receiver particle node; (K,)."""
    k, s = batch.num_graphs, batch.num_shapes
    if not s:
        return torch.zeros(2, 0, dtype=torch.long), torch.zeros(k, dtype=torch.long)
    graph_of = batch.particle_graph
    rotation = quat_to_matrix(torch.stack([x.shape_quats.detach() for x in states]))  # (K, S, 3, 3)
    centres = shape_positions.detach().view(k, s, 3)
    near = rotated_box_distance(positions.detach(), centres[graph_of], rotation[graph_of], batch.extents[graph_of])
    radius = float("inf") if builder.relations_mode == "complete" else builder.scene.contact_radius
    shape, particle = torch.nonzero(near.T < radius, as_tuple=True)
    graph = graph_of.index_select(0, particle)
    order = torch.argsort(graph, stable=True)  # per rollout, by shape then particle
    shape, particle, graph = shape[order], particle[order], graph[order]
    contact = torch.stack(
        [batch.shape_node.index_select(0, graph * s + shape), batch.particle_node.index_select(0, particle)]
    )
    return contact, torch.bincount(graph, minlength=k)
