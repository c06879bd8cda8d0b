"""DPI-Net: propagation stages composed from the scene description, then motion heads per material."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from dpi.errors import ConfigError
from dpi.graph.data import NodeType, ParticleGraph, RelationType
from dpi.materials import Material
from dpi.model.features import Featurizer
from dpi.model.heads import Predictor, RigidHead
from dpi.model.propagation import PropagationStage, ReferencePropagationStage
from dpi.scene import Scene

HEADS = ("material", "unified")
TARGETS = ("velocity", "acceleration")
PRECISIONS = ("float32", "bf16")
STAGES = {"fast": PropagationStage, "reference": ReferencePropagationStage}


def set_precision(model: nn.Module, precision: str) -> None:
    """Switch a DPINet's stages to float32 or bf16 (the weights stay float32)."""
    if precision not in PRECISIONS:
        raise ConfigError(f"precision: expected one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision != "float32" and not isinstance(model, DPINet):
        raise ConfigError(f"precision={precision}: applies to DPI-Net models, not {type(model).__name__}")
    model.precision = precision


@dataclass(frozen=True)
class StageSpec:
    name: str
    relations: tuple[RelationType, ...]
    receivers: str  # "particles", "roots" or "hierarchical" (particles of objects with roots)
    steps: int


def rows_of(mask: torch.Tensor) -> torch.Tensor | None:
    """The indices where `mask` holds, or None where it holds everywhere (nothing to gather)."""
    return None if bool(mask.all()) else mask.nonzero().squeeze(1)


def pick(t: torch.Tensor, rows: torch.Tensor | None, dim: int = 0) -> torch.Tensor:
    """t's entries at `rows` along dim (index_select: a faster gather than a boolean mask); None: all."""
    return t if rows is None else t.index_select(dim, rows)


def _with_head(out: torch.Tensor, head: nn.Module, h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """out with its last columns, in the rows of `mask`, set to what `head` predicts from those rows of h.
    Shapes: out (P, D), h (P, effect), mask (P,) bool -> (P, D)."""
    rows = rows_of(mask)
    if rows is None and head.out_dim == out.shape[1]:  # the whole output: no gather, no scatter
        return head(h)
    out[mask, -head.out_dim :] = head(pick(h, rows))
    return out


def stage_specs(scene: Scene, propagation_steps: int) -> list[StageSpec]:
    """LeafToLeaf (with shape contacts), then for scenes with roots LeafToRoot, RootToRoot, RootToLeaf."""
    leaf = (RelationType.PARTICLE_PARTICLE,) + ((RelationType.SHAPE_PARTICLE,) if scene.num_shapes else ())
    specs = [StageSpec("leaf_to_leaf", leaf, "particles", propagation_steps)]
    if any(o.hierarchy for o in scene.objects):
        specs += [
            StageSpec("leaf_to_root", (RelationType.LEAF_TO_ROOT,), "roots", 1),
            StageSpec("root_to_root", (RelationType.ROOT_TO_ROOT,), "roots", propagation_steps),
            StageSpec("root_to_leaf", (RelationType.ROOT_TO_LEAF,), "hierarchical", 1),
        ]
    return specs


class DPINet(nn.Module):
    """Predicts each particle's normalised velocity at t+1 from a ParticleGraph.

    The baselines are settings of it: `relations="complete"`, one step and no hierarchy is an
    interaction network; `hierarchy_all`, `relations="static"` and `heads="unified"` is HRN-style.

    `target`: what the motion predictors output. `velocity`: the normalised velocity at t+1 (the
    paper). `acceleration`: the normalised change of velocity, added to the velocity at t (as GNS
    does), so the predictors resolve small changes finely; the rigid head's centre velocity likewise.
    Either way forward returns normalised velocities at t+1.

    `motion_scale`: how velocities and accelerations are normalised (dpi.model.normalizer).

    `impl`: `fast` (PropagationStage) or `reference` (ReferencePropagationStage: the direct computation,
    the same weights and outputs, the baseline for speed).

    `layer_norm`: LayerNorm in each stage's encoders and node updates (PropagationStage; not the paper's).

    `contain`: the learned simulator moves predicted particles back out of the container's walls and static
    faces (`LearnedSimulator.contained`; not the paper's).

    `face_range`: `relative` features also read the distance to each static face out to this many metres,
    beside the one clipped at the neighbour radius (not the paper's; None: only that one).

    `precision`: `bf16` runs the propagation stages under bfloat16 autocast (AMX units on recent CPUs,
    tensor cores on GPUs; docs/speed.md gives its speed and error), features and heads in float32.

    `scene` is the env with the model's roots (`Scene.for_model`); `relations` and `max_particles` are
    what the graph builder must build for it (`graph_settings`).

    Shapes: forward(graph) -> (P, D) over the graph's particle nodes in node order; D = 6 in plastic
    scenes ([rest, actual] velocities), else 3.
    """

    def __init__(
        self,
        scene: Scene,
        stats: dict,
        features: str = "relative",
        propagation_steps: int = 2,
        particle_hidden: int = 200,
        relation_hidden: int = 300,
        effect: int = 200,
        heads: str = "material",
        velocity_noise: float = 0.0,
        relations: str = "radius",
        max_particles: int | None = None,
        target: str = "velocity",
        motion_scale: str = "per_axis",
        velocity_clip: float | None = None,
        impl: str = "fast",
        precision: str = "float32",
        layer_norm: bool = False,
        contain: bool = False,
        face_range: float | None = None,
        name: str = "dpi",
    ):
        super().__init__()
        if heads not in HEADS:
            raise ConfigError(f"model.heads: expected one of {', '.join(HEADS)}, got {heads!r}")
        if impl not in STAGES:
            raise ConfigError(f"model.impl: expected one of {', '.join(STAGES)}, got {impl!r}")
        if target not in TARGETS:
            raise ConfigError(f"model.target: expected one of {', '.join(TARGETS)}, got {target!r}")
        self.target = target
        self.contain = contain  # the learned simulator keeps predictions inside the container
        set_precision(self, precision)
        self.scene = scene
        # what the graph builder must build for this model (the one route these settings take)
        self.graph_settings = {"relations": relations, "max_particles": max_particles}
        self.featurizer = Featurizer(
            self.scene, stats, features, velocity_noise, motion_scale, velocity_clip, face_range
        )
        self.effect = effect
        self.specs = stage_specs(self.scene, propagation_steps)
        f = self.featurizer
        self.stages = nn.ModuleDict(
            {
                spec.name: STAGES[impl](
                    f.node_dim, f.relation_dim, spec.steps, particle_hidden, relation_hidden, effect, layer_norm
                )
                for spec in self.specs
            }
        )
        self.out_dim = 6 if self.scene.has_plastic else 3
        self.heads = heads
        materials = self.scene.materials
        per_material = {m: heads == "material" and m in materials for m in Material}
        fuse = impl == "fast"  # the reference computes its predictors the plain way too
        self.fluid_head = Predictor(effect, 3, fuse=fuse) if per_material[Material.FLUID] else None
        self.plastic_head = Predictor(effect, 6, fuse=fuse) if per_material[Material.PLASTIC] else None
        self.rigid_head = RigidHead(effect) if per_material[Material.RIGID] else None
        self.unified_head = Predictor(effect, self.out_dim, fuse=fuse) if heads == "unified" else None

    @property
    def normalizer(self):
        return self.featurizer.normalizer

    def effects(self, graph: ParticleGraph) -> torch.Tensor:
        """Particle effects after all stages. Shapes: -> (n, effect)."""
        attr, state = self.featurizer.nodes(graph)
        x = torch.cat([attr, state], 1)
        h = x.new_zeros(graph.num_nodes, self.effect)
        for spec, edge_index, relation_type, receivers in self.stage_inputs(graph):
            relation_features = self.featurizer.relations(graph, attr, state, edge_index, relation_type)
            with torch.autocast(x.device.type, torch.bfloat16, enabled=self.precision == "bf16"):
                h = self.stages[spec.name](h, x, edge_index, relation_features, receivers)
        return h

    def stage_inputs(self, graph: ParticleGraph):
        """Per stage, in order: its spec, relations, their types and its receiver mask.

        Shapes: yields (StageSpec, (2, E_s), (E_s,), (n,) bool)."""
        for spec in self.specs:
            # a lookup by type: 1/29 of torch.isin's time on a CPU (92 thousand relations)
            wanted = torch.zeros(len(RelationType), dtype=torch.bool, device=graph.relation_type.device)
            wanted[[int(r) for r in spec.relations]] = True
            selected = rows_of(wanted.index_select(0, graph.relation_type))
            receivers = self._receivers(graph, spec.receivers)
            yield spec, pick(graph.edge_index, selected, dim=1), pick(graph.relation_type, selected), receivers

    def _receivers(self, graph: ParticleGraph, which: str) -> torch.Tensor:
        if which == "particles":
            return graph.node_type == NodeType.PARTICLE
        if which == "roots":
            return graph.node_type == NodeType.ROOT
        leaves = graph.edge_index[1, graph.relation_type == RelationType.ROOT_TO_LEAF]
        mask = torch.zeros(graph.num_nodes, dtype=torch.bool, device=graph.pos.device)
        mask[leaves] = True
        return mask

    def forward(self, graph: ParticleGraph) -> torch.Tensor:
        h = self.effects(graph)
        particles = graph.node_type == NodeType.PARTICLE
        rows = rows_of(particles)
        h, material = pick(h, rows), pick(graph.material, rows)
        if self.unified_head is not None:
            return self._as_velocity(graph, particles, self.unified_head(h))
        out = h.new_zeros(h.shape[0], self.out_dim)
        for head, kind in ((self.fluid_head, Material.FLUID), (self.plastic_head, Material.PLASTIC)):
            if head is not None:
                out = _with_head(out, head, h, material == kind)
        out = self._as_velocity(graph, particles, out)
        if self.rigid_head is not None:
            rigid = material == Material.RIGID
            velocity = graph.vel[particles][rigid, -1] if self.target == "acceleration" else None
            out[rigid, -3:] = self.rigid_head(
                h[rigid],
                graph.pos[particles][rigid],
                graph.object_index[particles][rigid],
                self.normalizer,
                self.scene.dt,
                velocity,
            )
        return out

    def _as_velocity(self, graph: ParticleGraph, particles: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
        """Predictor outputs -> normalised velocities at t+1. Shapes: out (P, D) -> (P, D)."""
        if self.target == "velocity":
            return out
        norm = self.normalizer
        parts = [norm.normalize("velocity", graph.vel[particles, -1] + norm.denormalize("acceleration", out[:, -3:]))]
        if self.out_dim == 6:
            rest = graph.rest_vel[particles, -1] + norm.denormalize("rest_acceleration", out[:, :3])
            parts.insert(0, norm.normalize("rest_velocity", rest))
        return torch.cat(parts, 1)
