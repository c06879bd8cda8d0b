"""The interaction graph of one sample, as torch_geometric data that batches correctly."""

from __future__ import annotations

from enum import IntEnum
from typing import Any

from torch_geometric.data import Data


class NodeType(IntEnum):
    PARTICLE = 0
    SHAPE = 1
    ROOT = 2


# Node kinds (`kind`): a particle's material code, a root, or shape number s as FIRST_SHAPE_KIND + s.
ROOT_KIND = 3
FIRST_SHAPE_KIND = 4


class RelationType(IntEnum):
    """Relation types, in the order stages use them (edges are sorted by type)."""

    PARTICLE_PARTICLE = 0
    SHAPE_PARTICLE = 1
    LEAF_TO_ROOT = 2
    ROOT_TO_ROOT = 3
    ROOT_TO_LEAF = 4


class ParticleGraph(Data):
    """Nodes are [particles | shapes | roots]; relations point from sender to receiver.

    Shapes (n nodes, E relations, H history):
        edge_index (2, E) long, row 0 sender j, row 1 receiver i; relation_type (E,) long
        node_type (n,) long; kind (n,) long (material code, ROOT_KIND, FIRST_SHAPE_KIND + s);
        material (n,) long (-1 for shapes); object_index (n,) long, unique per
        object within a graph and offset by `num_objects` when batched
        pos (n, 3), vel (n, H + 1, 3): positions at t and velocities at t-H..t (roots: member means)
        target_pos (n, 3): positions at t + 1; params (K, P): each graph's physical parameters scaled
        to [0, 1] (K graphs in a batch, 1 alone); a batch also holds batch (n,) and ptr (K + 1,)
        plastic scenes: rest_pos (n, 3), rest_vel (n, H + 1, 3), target_rest_pos (n, 3)
        scenes with shapes: quat (n, 4), target_quat (n, 4), half_extents (n, 3) (zero off shapes)
    """

    @property
    def num_graphs(self) -> int:
        """Graphs in a batch built together (`ptr` marks where each starts); one without `ptr`."""
        ptr = self.get("ptr")
        return 1 if ptr is None else len(ptr) - 1

    def __inc__(self, key: str, value: Any, *args, **kwargs) -> Any:
        if key == "object_index":
            return self.num_objects
        return super().__inc__(key, value, *args, **kwargs)
