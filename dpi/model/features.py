"""Node and relation features: what the learned core reads, computed from a ParticleGraph.

Two modes:
- `original`: absolute normalised positions and velocities on nodes and on both ends of each
  relation, as in the paper and its released checkpoints.
- `relative`: translation invariant. Nodes carry normalised velocities, distances to the container's
  faces (clipped at the neighbour radius; with `face_range` also to that range, so that a particle far
  from the floor knows its height) and, for plastic particles, the offset to their rest
  position; relations carry the sender's offset from the receiver (for a box: from its nearest
  surface point), its length and the relation type.
"""

from __future__ import annotations

import torch
from torch import nn
from torch_geometric.utils import scatter

from dpi.errors import ConfigError
from dpi.graph.data import FIRST_SHAPE_KIND, ROOT_KIND, NodeType, ParticleGraph, RelationType
from dpi.graph.shapes import box_surface_offsets
from dpi.materials import Material
from dpi.model.normalizer import Normalizer
from dpi.scene import Scene

MODES = ("original", "relative")
OFFSET_DIM = 6  # rigid particles: position and velocity relative to their object's centre of mass


def node_batch(graph: ParticleGraph) -> torch.Tensor:
    batch = getattr(graph, "batch", None)
    return batch if batch is not None else torch.zeros(graph.num_nodes, dtype=torch.long, device=graph.pos.device)


class Featurizer(nn.Module):
    """Shapes: nodes(graph) -> attr (n, attr_dim), state (n, state_dim);
    relations(...) -> (E, relation_dim)."""

    def __init__(
        self,
        scene: Scene,
        stats: dict,
        mode: str = "relative",
        velocity_noise: float = 0.0,
        motion_scale: str = "per_axis",
        velocity_clip: float | None = None,
        face_range: float | None = None,
    ):
        super().__init__()
        if mode not in MODES:
            raise ConfigError(f"model.features: expected one of {', '.join(MODES)}, got {mode!r}")
        if velocity_clip is not None and not velocity_clip > 0:
            raise ConfigError(f"model.velocity_clip: expected > 0 (standard deviations) or null, got {velocity_clip}")
        if face_range is not None and not face_range > 0:
            raise ConfigError(f"model.face_range: expected > 0 (metres) or null, got {face_range}")
        if face_range is not None and mode != "relative":
            raise ConfigError(f"model.face_range: only relative features read the faces, got features={mode}")
        self.scene, self.mode, self.velocity_clip = scene, mode, velocity_clip
        # the distances at which a face's feature saturates: the neighbour radius, and face_range where set
        self.face_reaches = [scene.neighbor_radius] + ([face_range] if face_range is not None else [])
        self.normalizer = Normalizer(stats, velocity_noise, motion_scale)
        materials = sorted(scene.materials)
        kinds = [int(m) for m in materials] + ([ROOT_KIND] if any(o.hierarchy for o in scene.objects) else [])
        kinds += [FIRST_SHAPE_KIND + s for s in range(scene.num_shapes)]
        table = torch.full((FIRST_SHAPE_KIND + scene.num_shapes,), -1, dtype=torch.long)
        table[torch.tensor(kinds)] = torch.arange(len(kinds))
        self.register_buffer("kind_column", table, persistent=False)
        self.num_kinds = len(kinds)
        self.faces = [
            (axis, face, sign)
            for side, faces, sign in (("lower", scene.boundary_lower, 1.0), ("upper", scene.boundary_upper, -1.0))
            for axis, face in enumerate(faces)
            if face is not None
        ]
        self.attr_dim = self.num_kinds + len(scene.physical_params) + OFFSET_DIM
        history = scene.history + 1
        series = 2 if scene.has_plastic else 1
        shape_dim = 4 if scene.num_shapes else 0
        if mode == "original":
            self.state_dim = series * 3 + series * 3 * history + shape_dim
            self.relation_dim = 2 * (self.attr_dim + self.state_dim) + 1
        else:
            face_dim = len(self.faces) * len(self.face_reaches)
            self.state_dim = series * 3 * history + (3 if scene.has_plastic else 0) + face_dim + shape_dim
            self.relation_dim = 2 * (self.attr_dim + self.state_dim) + 4 + len(RelationType)
        self.node_dim = self.attr_dim + self.state_dim

    def nodes(self, graph: ParticleGraph) -> tuple[torch.Tensor, torch.Tensor]:
        attr = torch.cat([self._kinds(graph), self._params(graph), self._rigid_offsets(graph)], 1)
        state = self._original_state(graph) if self.mode == "original" else self._relative_state(graph)
        return attr, state

    def _kinds(self, graph: ParticleGraph) -> torch.Tensor:
        onehot = torch.zeros(graph.num_nodes, self.num_kinds, device=graph.pos.device)
        onehot[torch.arange(graph.num_nodes), self.kind_column[graph.kind]] = 1.0
        roots = graph.node_type == NodeType.ROOT
        if roots.any():  # a root is also of its object's material
            onehot[roots, self.kind_column[graph.material[roots]]] = 1.0
        return onehot

    def _params(self, graph: ParticleGraph) -> torch.Tensor:
        if not self.scene.physical_params:
            return graph.pos.new_zeros(graph.num_nodes, 0)
        return graph.params[node_batch(graph)]

    def _rigid_offsets(self, graph: ParticleGraph) -> torch.Tensor:
        offsets = graph.pos.new_zeros(graph.num_nodes, OFFSET_DIM)
        rigid = (graph.node_type == NodeType.PARTICLE) & (graph.material == Material.RIGID)
        if not rigid.any():
            return offsets
        objects = graph.object_index[rigid]
        velocity = graph.vel[rigid, -1]
        centre = scatter(graph.pos[rigid], objects, 0, reduce="mean")[objects]
        centre_velocity = scatter(velocity, objects, 0, reduce="mean")[objects]
        norm = self.normalizer
        offsets[rigid] = torch.cat(
            [norm.scale("position", graph.pos[rigid] - centre), norm.scale("velocity", velocity - centre_velocity)], 1
        )
        return offsets

    def _velocities(self, graph: ParticleGraph) -> list[torch.Tensor]:
        norm = self.normalizer
        parts = []
        if self.scene.has_plastic:
            parts.append(norm.normalize("rest_velocity", graph.rest_vel).flatten(1))
        parts.append(norm.normalize("velocity", graph.vel).flatten(1))
        if self.velocity_clip is not None:  # inputs past what training showed: no runaway feedback
            parts = [p.clamp(-self.velocity_clip, self.velocity_clip) for p in parts]
        return parts

    def _shape_pose(self, graph: ParticleGraph) -> list[torch.Tensor]:
        return [graph.quat] if self.scene.num_shapes else []

    def _original_state(self, graph: ParticleGraph) -> torch.Tensor:
        norm = self.normalizer
        positions = [norm.normalize("position", graph.pos)]
        if self.scene.has_plastic:
            positions.insert(0, norm.normalize("rest_position", graph.rest_pos))
        return torch.cat(positions + self._velocities(graph) + self._shape_pose(graph), 1)

    def _relative_state(self, graph: ParticleGraph) -> torch.Tensor:
        radius = self.scene.neighbor_radius
        parts = self._velocities(graph)
        if self.scene.has_plastic:
            parts.append((graph.rest_pos - graph.pos) / radius)
        for reach in self.face_reaches:
            for axis, face, sign in self.faces:
                parts.append(((graph.pos[:, axis : axis + 1] - face) * sign / reach).clamp(0.0, 1.0))
        return torch.cat(parts + self._shape_pose(graph), 1)

    def relations(
        self,
        graph: ParticleGraph,
        attr: torch.Tensor,
        state: torch.Tensor,
        edge_index: torch.Tensor,
        relation_type: torch.Tensor,
    ) -> torch.Tensor:
        sender, receiver = edge_index
        # index_select, not x[index]: 2.4-5.7x faster row gathers on a CPU at this model's sizes (torch 2.13)
        ends = [t.index_select(0, i) for t in (attr, state) for i in (receiver, sender)]
        if self.mode == "original":
            hierarchical = (relation_type >= RelationType.LEAF_TO_ROOT).float()[:, None]
            return torch.cat(ends + [hierarchical], 1)
        offset, length = self._sender_offsets(graph, sender, receiver, relation_type)
        onehot = nn.functional.one_hot(relation_type, len(RelationType)).float()
        radius = self.scene.neighbor_radius
        return torch.cat(ends + [offset / radius, length[:, None] / radius, onehot], 1)

    @staticmethod
    def _sender_offsets(
        graph: ParticleGraph, sender: torch.Tensor, receiver: torch.Tensor, relation_type: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Offset from the receiver to the sender, and its length. For a box the sender is the point of
        its surface nearest the receiver and the length is signed (negative inside), so a particle that
        has entered a wall still sees which way is out.

        Shapes: -> offset (E, 3), length (E,).
        """
        offset = graph.pos.index_select(0, sender) - graph.pos.index_select(0, receiver)
        length = offset.norm(dim=1)
        boxes = relation_type == RelationType.SHAPE_PARTICLE
        if boxes.any():
            box, particle = sender[boxes], receiver[boxes]
            box_offset, box_length = box_surface_offsets(
                graph.pos[particle], graph.pos[box], graph.quat[box], graph.half_extents[box]
            )
            # Out of place: control differentiates through these features.
            offset, length = offset.index_put((boxes,), box_offset), length.index_put((boxes,), box_length)
        return offset, length
