"""What a rollout's graphs are made of, from the scene description: its fixed structure (objects,
roots, their relations) and a state's particle pairs (dpi.graph.batched assembles the graphs)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import torch

from dpi.errors import ConfigError, NotApplicable, UserError
from dpi.graph.data import FIRST_SHAPE_KIND, ROOT_KIND, NodeType, RelationType
from dpi.graph.hierarchy import object_roots
from dpi.graph.neighbors import DEFAULT_BACKEND, radius_pairs
from dpi.materials import Material
from dpi.scene import Scene


@dataclass
class RolloutStructure:
    """What stays fixed over a rollout. Shapes: N particles, S shapes, R roots."""

    material: torch.Tensor  # (N,) long
    instance: torch.Tensor  # (N,) long, object of each particle
    root_of: torch.Tensor  # (N,) long, global root id or -1
    root_object: torch.Tensor  # (R,) long
    half_extents: torch.Tensor  # (S, 3)
    root_index: torch.Tensor  # (2, E_root) relations among leaves and roots, node numbering
    root_type: torch.Tensor  # (E_root,) long
    rigid_object: torch.Tensor  # (objects,) bool
    root_material: torch.Tensor  # (R,) long, the material of each root's object
    within_object: torch.Tensor | None = None  # (2, E_static): fixed within-object pairs (relations="static")

    @property
    def num_particles(self) -> int:
        return self.material.shape[0]

    @property
    def num_shapes(self) -> int:
        return self.half_extents.shape[0]

    @property
    def num_roots(self) -> int:
        return self.root_object.shape[0]

    @property
    def num_nodes(self) -> int:
        return self.num_particles + self.num_shapes + self.num_roots

    @cached_property
    def root_means(self) -> RootMeans:
        return RootMeans.of(self.root_of, self.num_roots)

    @cached_property
    def node_labels(self) -> dict[str, torch.Tensor]:
        """What a graph says of its nodes that does not change over the rollout (ParticleGraph's keys),
        made once: every step's graph shares these tensors. Shapes: each (num_nodes,) long."""
        n, s, r = self.num_particles, self.num_shapes, self.num_roots
        shapes = torch.arange(s)
        return {
            "node_type": torch.cat(
                [torch.full((n,), NodeType.PARTICLE), torch.full((s,), NodeType.SHAPE), torch.full((r,), NodeType.ROOT)]
            ).long(),
            "kind": torch.cat([self.material, FIRST_SHAPE_KIND + shapes, torch.full((r,), ROOT_KIND)]).long(),
            "material": torch.cat([self.material, torch.full((s,), -1), self.root_material]).long(),
            "object_index": torch.cat([self.instance, len(self.rigid_object) + shapes, self.root_object]).long(),
        }


RELATIONS = ("radius", "complete", "static")


class GraphBuilder:
    """What the graphs of one scene are made of: `structure()` fixes a rollout's objects and roots (from
    its first frame); `particle_pairs()` finds a state's particle relations. `dpi.graph.batched`
    assembles the graphs (of one rollout or many) from these.

    `relations` picks the particle-particle relations: `radius` (DPI-Net: pairs within the neighbour
    radius, every step), `complete` (interaction networks: all pairs; scenes up to `max_particles`),
    `static` (HRN-style: pairs within an object fixed from the first frame, radius pairs between objects).
    """

    def __init__(
        self,
        scene: Scene,
        neighbor_backend: str = DEFAULT_BACKEND,
        seed: int = 0,
        relations: str = "radius",
        max_particles: int | None = None,
    ):
        if relations not in RELATIONS:
            raise ConfigError(f"model.relations: expected one of {', '.join(RELATIONS)}, got {relations!r}")
        self.scene = scene
        self.neighbor_backend = neighbor_backend
        self.seed = seed
        self.relations_mode = relations
        self.max_particles = max_particles

    def structure(
        self,
        positions0: np.ndarray,
        material: np.ndarray,
        instance: np.ndarray,
        clusters: np.ndarray,
        half_extents: np.ndarray | None,
        where: str = "rollout",
    ) -> RolloutStructure:
        """Shapes: positions0 (N, 3), material/instance/clusters (N,), half_extents (S, 3) or None."""
        objects = self.scene.objects
        self._check_objects(material, instance, half_extents, where)
        root_of = np.full(len(material), -1, dtype=np.int64)
        root_object: list[int] = []
        for index, obj in enumerate(objects):
            if not obj.hierarchy:
                continue
            members = np.nonzero(instance == index)[0]
            labels = object_roots(positions0[members], clusters[members], self.scene.roots, obj.name, self.seed)
            root_of[members] = labels + len(root_object)
            root_object.extend([index] * self.scene.roots)
        num_shapes = 0 if half_extents is None else len(half_extents)
        structure = RolloutStructure(
            material=torch.as_tensor(material, dtype=torch.long),
            instance=torch.as_tensor(instance, dtype=torch.long),
            root_of=torch.from_numpy(root_of),
            root_object=torch.tensor(root_object, dtype=torch.long),
            half_extents=torch.zeros(0, 3) if half_extents is None else torch.as_tensor(half_extents).float(),
            root_index=torch.zeros(2, 0, dtype=torch.long),
            root_type=torch.zeros(0, dtype=torch.long),
            rigid_object=torch.tensor([o.material == Material.RIGID for o in objects]),
            root_material=torch.tensor([int(objects[o].material) for o in root_object], dtype=torch.long),
        )
        structure.root_index, structure.root_type = _root_relations(
            structure.root_of, structure.root_object, len(material) + num_shapes
        )
        if self.relations_mode == "static":
            pairs = radius_pairs(positions0, self.scene.neighbor_radius, self.neighbor_backend)
            structure.within_object = pairs[:, structure.instance[pairs[0]] == structure.instance[pairs[1]]]
        return structure

    def _check_objects(self, material, instance, half_extents, where: str) -> None:
        objects = self.scene.objects
        if self.max_particles is not None and len(material) > self.max_particles:
            raise NotApplicable(
                f"model.max_particles: {where} has {len(material)} particles; the complete graph "
                f"({len(material)}^2 relations) is limited to {self.max_particles}"
            )
        if instance.size and instance.max() >= len(objects):
            raise UserError(f"{where}: instance: object id {instance.max()} but env.objects lists {len(objects)}")
        for index, obj in enumerate(objects):
            codes = np.unique(material[instance == index])
            if codes.size and (codes.size > 1 or codes[0] != obj.material):
                raise UserError(
                    f"{where}: material: object {index} ({obj.name}) has codes {codes.tolist()}, "
                    f"env.objects says {obj.material.name.lower()} ({int(obj.material)})"
                )
        num_shapes = 0 if half_extents is None else len(half_extents)
        if num_shapes != self.scene.num_shapes:
            raise UserError(
                f"{where}: shape_half_extents: {num_shapes} shapes, env.shapes lists {self.scene.num_shapes}"
            )

    def particle_pairs(self, structure: RolloutStructure, positions: torch.Tensor) -> torch.Tensor:
        """One rollout's particle-particle pairs at these positions, before the rigid filter
        (`outside_rigid`). Which relations exist is not differentiated (control differentiates through
        the features only). Shapes: positions (N, 3) -> (2, E) sender, receiver."""
        if self.relations_mode == "complete":
            n = structure.num_particles
            return torch.stack(torch.meshgrid(torch.arange(n), torch.arange(n), indexing="xy")).reshape(2, -1)
        pairs = radius_pairs(positions.detach(), self.scene.neighbor_radius, self.neighbor_backend)
        if self.relations_mode == "static":
            between = structure.instance[pairs[0]] != structure.instance[pairs[1]]
            pairs = torch.cat([structure.within_object, pairs[:, between]], dim=1)
        return pairs

    def physical_params(self, attrs: dict, where: str = "rollout") -> torch.Tensor:
        """The scene's per-rollout physical parameters scaled to [0, 1] by their ranges. Shapes: (1, P)."""
        values = []
        for name, low, high in self.scene.physical_params:
            if name not in attrs:
                raise UserError(f"{where}: attribute {name}: missing (env.physical_params lists it)")
            values.append((float(attrs[name]) - low) / (high - low))
        return torch.tensor([values], dtype=torch.float32).reshape(1, len(values))


def outside_rigid(pairs: torch.Tensor, instance: torch.Tensor, rigid_object: torch.Tensor) -> torch.Tensor:
    """The pairs that do not join two particles of one rigid object: a rigid object moves as one, so
    relations inside it carry nothing (the hierarchy gathers it).

    Shapes: pairs (2, E) particles; instance (N,) their objects; rigid_object (objects,) -> (2, E')."""
    if not bool(rigid_object.any()):
        return pairs
    sender_obj, receiver_obj = instance.index_select(0, pairs[0]), instance.index_select(0, pairs[1])
    return pairs[:, ~((sender_obj == receiver_obj) & rigid_object.index_select(0, receiver_obj))]


def node_rows(root_means: RootMeans, particle_values: torch.Tensor, shape_values: torch.Tensor) -> torch.Tensor:
    """Particle, shape and root rows stacked, the roots the mean of their particles.
    Shapes: (P, ...), (S, ...) -> (P + S + R, ...)."""
    roots = root_means(particle_values)
    return torch.cat([as_real(particle_values), shape_values.to(roots.dtype), roots])


def shape_rows(structure: RolloutStructure, shape_values: torch.Tensor) -> torch.Tensor:
    """Shape rows (S, D) placed at the shapes' nodes, zero elsewhere. Shapes: -> (num_nodes, D)."""
    rows = torch.zeros(structure.num_nodes, shape_values.shape[-1], dtype=as_real(shape_values).dtype)
    rows[structure.num_particles : structure.num_particles + structure.num_shapes] = shape_values
    return rows


def as_real(values: torch.Tensor) -> torch.Tensor:
    """Float32, or float64 where given (gradient checks run in float64)."""
    return values if values.dtype == torch.float64 else values.float()


@dataclass
class RootMeans:
    """The mean of each root's particles, its indices found once per rollout (four calls per graph).

    Shapes: members (M,) particles that have a root, root (M,) theirs, counts (R,) particles per root;
    values (N, ...) -> (R, ...).
    """

    members: torch.Tensor
    root: torch.Tensor
    counts: torch.Tensor

    @classmethod
    def of(cls, root_of: torch.Tensor, num_roots: int) -> RootMeans:
        """From each particle's root id (-1: none). Shapes: root_of (N,)."""
        members = torch.nonzero(root_of >= 0).flatten()
        root = root_of[members]
        return cls(members, root, torch.bincount(root, minlength=num_roots).clamp_min(1))

    def __call__(self, values: torch.Tensor) -> torch.Tensor:
        values = as_real(values)
        out = values.new_zeros((len(self.counts), *values.shape[1:]))
        out.index_add_(0, self.root, values.index_select(0, self.members))
        return out / self.counts.view(-1, *([1] * (values.dim() - 1)))


def _root_relations(
    root_of: torch.Tensor, root_object: torch.Tensor, first_root: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """LeafToRoot, RootToRoot (all pairs of one object's roots, self included) and RootToLeaf.

    Shapes: -> (2, E) in node numbering (roots start at `first_root`), (E,) relation types.
    """
    leaves = torch.nonzero(root_of >= 0).flatten()
    roots = root_of[leaves] + first_root
    same_object = root_object[:, None] == root_object[None, :]
    root_receiver, root_sender = torch.nonzero(same_object, as_tuple=True)
    parts = [
        (torch.stack([leaves, roots]), RelationType.LEAF_TO_ROOT),
        (torch.stack([root_sender + first_root, root_receiver + first_root]), RelationType.ROOT_TO_ROOT),
        (torch.stack([roots, leaves]), RelationType.ROOT_TO_LEAF),
    ]
    index = torch.cat([p for p, _ in parts], dim=1)
    types = torch.cat([torch.full((p.shape[1],), t, dtype=torch.long) for p, t in parts])
    return index, types
