import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from torch_geometric.data import Batch

from datamodules.rollouts import RolloutSamples
from dpi.clustering import kmeans
from dpi.errors import ConfigError
from dpi.graph import NodeType, RelationType
from dpi.graph.batched import StructureBatch, build_batch
from dpi.graph.builder import GraphBuilder, RootMeans, node_rows, outside_rigid, shape_rows
from dpi.graph.neighbors import BACKENDS, radius_pairs
from dpi.graph.shapes import box_surface_distance, box_surface_offsets, contact_pairs, contained
from dpi.io.rollouts import RolloutFile, RolloutSet
from dpi.scene import Scene
from dpi.state import read_states
from tests.helpers import ENVS, compose_config, one_graph


def scene_of(env, *overrides):
    cfg = compose_config("train", [f"env={env}", *overrides])
    return Scene.from_config(cfg.env).with_hierarchy(int(cfg.model.roots), bool(cfg.model.hierarchy))


def edge_set(edge_index):
    return set(map(tuple, edge_index.T.tolist()))


def test_fluidfall_first_frame_matches_a_pairwise_count(imported_data):
    with RolloutFile(imported_data / "fluidfall" / "valid.h5") as f:
        points = f.rollout(0).positions[0].astype(np.float64)
    pairwise = sum(1 for i in range(len(points)) for j in range(len(points)) if math.dist(points[i], points[j]) < 0.08)
    assert 5000 < pairwise < 5400  # the original release's notes: about 5.2 thousand, self-loops included
    samples = RolloutSamples(
        RolloutSet([imported_data / "fluidfall" / "valid.h5"]), GraphBuilder(scene_of("fluidfall"))
    )
    graph = samples[0]
    assert graph.frame == 0
    assert int((graph.relation_type == RelationType.PARTICLE_PARTICLE).sum()) == pairwise
    for backend in BACKENDS:
        assert radius_pairs(points.astype(np.float32), 0.08, backend).shape[1] == pairwise


@pytest.mark.parametrize("env", ENVS)
def test_neighbor_backends_agree(env, simulated_data):
    with RolloutFile(simulated_data / env / "valid.h5") as f:
        for rollout in f:
            for t in (0, rollout.num_frames // 2, rollout.num_frames - 1):
                points = rollout.positions[t]
                brute_force = radius_pairs(points, 0.08, "brute_force")
                for backend in ("grid", "kdtree", "torch_cluster"):
                    assert torch.equal(radius_pairs(points, 0.08, backend), brute_force), backend


def test_grid_pairs_match_at_the_radius_and_far_apart():
    # Pairs at exactly the radius in float32 (a lattice of spacing r) are out, as in torch-cluster;
    # points 1e19 apart (a diverged rollout) overflow the grid's cell keys and take the KD-tree.
    r = 0.08
    lattice = torch.stack(torch.meshgrid(*[torch.arange(6.0) * r] * 3, indexing="ij"), -1).reshape(-1, 3)
    jittered = lattice + torch.rand(lattice.shape, generator=torch.Generator().manual_seed(0)) * 1e-7
    diverged = torch.cat([lattice, torch.full((2, 3), 1e19), torch.tensor([[1e19, 1e19, 1e19 + 1e12]])])
    for points in (lattice, jittered, diverged, lattice[:0]):
        assert torch.equal(radius_pairs(points, r, "grid"), radius_pairs(points, r, "brute_force"))


def test_dense_clusters_are_never_truncated():
    points = torch.rand(300, 3) * 0.01  # every point within the radius of every other
    assert radius_pairs(points, 0.08, "torch_cluster").shape[1] == 300 * 300


def test_box_surface_distance():
    points = torch.tensor([[0.0, 0, 0], [2, 0, 0], [2, 3, 0], [0.5, 0, 0]])
    quarter_turn_y = torch.tensor([[0.0, math.sin(math.pi / 4), 0, math.cos(math.pi / 4)]])
    d = box_surface_distance(points, torch.zeros(1, 3), torch.tensor([[0.0, 0, 0, 1]]), torch.tensor([[1.0, 2, 3]]))
    torch.testing.assert_close(d[:, 0], torch.tensor([-1.0, 1.0, math.sqrt(2), -0.5]))
    # rotated a quarter turn about y, the box's x extent lies along z
    d = box_surface_distance(
        torch.tensor([[0.0, 0, 2.5]]), torch.zeros(1, 3), quarter_turn_y, torch.tensor([[2.0, 1, 0.5]])
    )
    torch.testing.assert_close(d, torch.tensor([[0.5]]))


def test_box_surface_offsets_point_out_of_a_wall_from_inside():
    torch.manual_seed(0)
    points = torch.rand(200, 3) * 2 - 1
    quats = torch.nn.functional.normalize(torch.randn(200, 4), dim=1)
    centres, half = torch.randn(200, 3) * 0.1, torch.tensor([[0.5, 0.05, 0.3]]).repeat(200, 1)
    offsets, signed = box_surface_offsets(points, centres, quats, half)
    reference = torch.diagonal(box_surface_distance(points, centres, quats, half))
    assert torch.allclose(signed, reference, atol=1e-6)
    # the offset ends on the surface: distance zero there
    ends = torch.diagonal(box_surface_distance(points + offsets, centres, quats, half))
    assert ends.abs().max() < 1e-5
    # just inside the top face of an axis-aligned floor: the way out is up
    offset, depth = box_surface_offsets(
        torch.tensor([[0.2, 0.04, 0.0]]), torch.zeros(1, 3), torch.tensor([[0.0, 0.0, 0.0, 1.0]]), half[:1]
    )
    assert torch.allclose(offset, torch.tensor([[0.0, 0.01, 0.0]]), atol=1e-6) and depth.item() < 0


def test_points_past_a_containers_wall_go_back_onto_its_inner_face():
    # a floor and two side walls 2 m apart, the right one turned a quarter about y (its thin axis then z)
    centres = torch.tensor([[0.0, -0.05, 0.0], [-1.05, 0.5, 0.0], [1.05, 0.5, 0.0]])
    half = torch.tensor([[1.0, 0.05, 0.5], [0.05, 0.5, 0.5], [0.5, 0.5, 0.05]])
    quarter = [0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)]
    quats = torch.tensor([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0], quarter])
    points = torch.tensor([[0.2, 0.3, 0.1], [-1.3, 0.3, 0.0], [1.2, -0.4, 0.2], [0.0, 0.5, 0.0]], requires_grad=True)
    lower, upper = torch.tensor([-math.inf, -math.inf, -math.inf]), torch.tensor([math.inf, math.inf, 0.15])
    moved = contained(points, centres, quats, half, lower, upper)
    expected = torch.tensor([[0.2, 0.3, 0.1], [-1.0, 0.3, 0.0], [1.0, 0.0, 0.15], [0.0, 0.5, 0.0]])
    torch.testing.assert_close(moved, expected)  # inside unchanged; past a face onto it; the static face last
    moved.sum().backward()
    assert torch.equal(points.grad[0], torch.ones(3)) and abs(points.grad[2, 0]) < 1e-6  # moved: it follows the wall


def test_fluidshake_walls_relate_as_in_the_original(simulated_data):
    """Before the first splash, contact_radius 0.0875 from the surface is the original rule:
    within 0.1 of each wall's centre plane, on the inner side."""
    samples = RolloutSamples(
        RolloutSet([simulated_data / "fluidshake" / "valid.h5"]), GraphBuilder(scene_of("fluidshake"))
    )
    for t in (0, 10, 25):
        graph = samples[t]
        n = int((graph.node_type == NodeType.PARTICLE).sum())
        p, walls = graph.pos[:n].double(), graph.pos[n : n + 5].double()
        gaps = [
            p[:, 1] - walls[0, 1],
            p[:, 0] - walls[1, 0],
            walls[2, 0] - p[:, 0],
            p[:, 2] - walls[3, 2],
            walls[4, 2] - p[:, 2],
        ]
        original = {(n + w, int(i)) for w, gap in enumerate(gaps) for i in torch.nonzero(gap < 0.1).flatten()}
        contact = graph.edge_index[:, graph.relation_type == RelationType.SHAPE_PARTICLE]
        assert edge_set(contact) == original


def test_rigid_cube_has_roots_from_the_file_and_no_internal_relations(simulated_data):
    samples = RolloutSamples(RolloutSet([simulated_data / "boxbath" / "valid.h5"]), GraphBuilder(scene_of("boxbath")))
    graph = samples[40]
    rollout = samples.rollouts.rollout(0)
    leaf = graph.edge_index[:, graph.relation_type == RelationType.PARTICLE_PARTICLE]
    assert not ((leaf[0] < 64) & (leaf[1] < 64)).any()
    assert ((leaf[0] < 64) & (leaf[1] >= 64)).any()  # the cube still relates to the fluid
    first_root = 1024
    to_root = graph.edge_index[:, graph.relation_type == RelationType.LEAF_TO_ROOT]
    assert torch.equal(to_root[0], torch.arange(64))
    assert torch.equal(to_root[1] - first_root, torch.as_tensor(rollout.clusters[:64]).long())
    from_root = graph.edge_index[:, graph.relation_type == RelationType.ROOT_TO_LEAF]
    assert edge_set(from_root) == edge_set(to_root.flip(0))
    root_root = graph.edge_index[:, graph.relation_type == RelationType.ROOT_TO_ROOT]
    assert root_root.shape[1] == 64 and edge_set(root_root) == {
        (a, b) for a in range(1024, 1032) for b in range(1024, 1032)
    }
    for root in range(8):
        members = rollout.clusters[:64] == root
        torch.testing.assert_close(
            graph.pos[first_root + root], torch.as_tensor(rollout.positions[40, :64][members].mean(0))
        )
    assert (graph.material[first_root:] == 1).all() and (graph.object_index[first_root:] == 0).all()


def test_other_root_counts_come_from_deterministic_kmeans(simulated_data):
    for roots in (4, 12):
        builder = GraphBuilder(scene_of("ricegrip", f"model.roots={roots}"))
        samples = RolloutSamples(RolloutSet([simulated_data / "ricegrip" / "valid.h5"]), builder)
        first = samples.structure(0).root_of
        again = RolloutSamples(RolloutSet([simulated_data / "ricegrip" / "valid.h5"]), builder).structure(0).root_of
        assert torch.equal(first, again)
        assert sorted(first.unique().tolist()) == list(range(roots))
        graph = samples[0]
        assert int((graph.node_type == NodeType.ROOT).sum()) == roots
        assert int((graph.relation_type == RelationType.ROOT_TO_ROOT).sum()) == roots * roots


def test_no_hierarchy_builds_no_root_relations(simulated_data):
    samples = RolloutSamples(
        RolloutSet([simulated_data / "ricegrip" / "valid.h5"]), GraphBuilder(scene_of("ricegrip", "model=dpi_nohier"))
    )
    graph = samples[5]
    assert set(graph.relation_type.unique().tolist()) == {RelationType.PARTICLE_PARTICLE, RelationType.SHAPE_PARTICLE}
    assert not (graph.node_type == NodeType.ROOT).any()


def test_more_roots_than_particles_is_a_config_error(simulated_data):
    samples = RolloutSamples(
        RolloutSet([simulated_data / "boxbath" / "valid.h5"]), GraphBuilder(scene_of("boxbath", "model.roots=65"))
    )
    with pytest.raises(ConfigError, match="model.roots: 65 roots for object 'cube' of 64 particles"):
        samples[0]


def test_kmeans_is_deterministic_and_separates_blobs():
    rng = np.random.default_rng(1)
    blobs = np.concatenate([rng.normal(c, 0.01, size=(30, 3)) for c in ([0, 0, 0], [1, 0, 0], [0, 1, 0])])
    labels = kmeans(blobs, 3)
    assert np.array_equal(labels, kmeans(blobs, 3))
    assert [len(set(labels[i * 30 : (i + 1) * 30])) for i in range(3)] == [1, 1, 1]
    assert len(set(labels)) == 3


def test_root_means():
    values = torch.tensor([[1.0, 0, 0], [3, 0, 0], [5, 5, 5], [0, 2, 0]])
    means = RootMeans.of(torch.tensor([0, 0, -1, 1]), 2)(values)
    torch.testing.assert_close(means, torch.tensor([[2.0, 0, 0], [0, 2, 0]]))


@pytest.mark.parametrize("env", ENVS)
def test_a_batch_of_three_equals_the_three_graphs(env, simulated_data):
    samples = RolloutSamples(RolloutSet([simulated_data / env / "valid.h5"]), GraphBuilder(scene_of(env)))
    graphs = [samples[i] for i in (3, len(samples) // 2, len(samples) - 1)]
    batch = Batch.from_data_list(graphs)
    offset = objects = 0
    for k, graph in enumerate(graphs):
        nodes = batch.batch == k
        edges = batch.batch[batch.edge_index[1]] == k
        assert torch.equal(batch.edge_index[:, edges] - offset, graph.edge_index)
        assert torch.equal(batch.relation_type[edges], graph.relation_type)
        assert torch.equal(batch.object_index[nodes] - objects, graph.object_index)
        for key in ("pos", "vel", "target_pos", "node_type", "material"):
            assert torch.equal(batch[key][nodes], graph[key])
        assert (batch.batch[batch.edge_index[0]][edges] == k).all()  # no relation crosses graphs
        offset += graph.num_nodes
        objects += graph.num_objects
    assert batch.num_nodes == offset


@pytest.mark.parametrize("env", ENVS)
@pytest.mark.parametrize("backend", ["grid", "kdtree"])  # kdtree: one search per rollout
def test_graphs_built_together_equal_the_collated_graphs(env, backend, simulated_data):
    scene = scene_of(env)
    builder = GraphBuilder(scene, backend)
    with RolloutFile(simulated_data / env / "valid.h5") as f:
        rollouts = [f.rollout(i) for i in range(len(f))]
    rollouts = [*rollouts, rollouts[0]]  # one twice: same structure, another state
    structures = [
        builder.structure(r.positions[0], r.material, r.instance, r.clusters, r.shape_half_extents) for r in rollouts
    ]
    params = torch.cat([builder.physical_params(r.attrs) for r in rollouts])
    together = StructureBatch.of(structures)
    for offset, spread in ((0, 1.0), (5, 1.0), (5, 1e4), (5, 1e19)):
        frames = [min(scene.history + offset + 2 * i, r.num_frames - 2) for i, r in enumerate(rollouts)]
        states = [read_states(r, t, scene.history, scene.dt, scene.has_plastic)[0] for r, t in zip(rollouts, frames)]
        # a diverging rollout: over too many cells to share the grid (1e4), or for any grid (1e19)
        states[1] = replace(states[1], positions=states[1].positions * spread)
        graphs = [one_graph(builder, x, s, params[c : c + 1]) for c, (x, s) in enumerate(zip(structures, states))]
        want = Batch.from_data_list(graphs)
        got = build_batch(builder, together, states, params)
        for key in want.keys():
            if torch.is_tensor(want[key]):
                assert torch.equal(getattr(got, key), want[key]), key


def graph_one_by_one(builder, structure, state, target, params) -> dict[str, torch.Tensor]:
    """A sample's graph written out directly from the builder's parts, independently of
    dpi.graph.batched: particle pairs (the rigid filter applied), box contacts (every pair for
    `relations=complete`), the root relations; node rows [particles | shapes | roots]."""
    n = structure.num_particles
    leaf = outside_rigid(builder.particle_pairs(structure, state.positions), structure.instance, structure.rigid_object)
    radius = float("inf") if builder.relations_mode == "complete" else builder.scene.contact_radius
    particle, shape = contact_pairs(
        state.positions, state.shape_positions, state.shape_quats, structure.half_extents, radius
    )
    types = [RelationType.PARTICLE_PARTICLE] * leaf.shape[1] + [RelationType.SHAPE_PARTICLE] * len(particle)
    graph = {
        "edge_index": torch.cat([leaf, torch.stack([shape + n, particle]), structure.root_index], 1),
        "relation_type": torch.cat([torch.tensor(types, dtype=torch.long), structure.root_type]),
        "pos": node_rows(structure.root_means, state.positions, state.shape_positions),
        "vel": node_rows(structure.root_means, state.velocities, state.shape_velocities),
        "target_pos": node_rows(structure.root_means, target.positions, target.shape_positions),
        "params": params,
        **structure.node_labels,
    }
    if state.rest_positions is not None:
        graph["rest_pos"] = node_rows(structure.root_means, state.rest_positions, state.shape_positions)
        graph["target_rest_pos"] = node_rows(structure.root_means, target.rest_positions, target.shape_positions)
    if structure.num_shapes:
        graph["quat"] = shape_rows(structure, state.shape_quats)
        graph["half_extents"] = shape_rows(structure, structure.half_extents)
    return graph


@pytest.mark.parametrize("relations", ["radius", "complete", "static"])
@pytest.mark.parametrize("env", ["boxbath", "fluidshake", "ricegrip"])  # a rigid body, boxes
def test_a_graph_is_what_its_parts_make(env, relations, simulated_data):
    builder = GraphBuilder(scene_of(env), relations=relations)
    with RolloutFile(simulated_data / env / "valid.h5") as f:
        rollout = f.rollout(0)
    structure = builder.structure(
        rollout.positions[0], rollout.material, rollout.instance, rollout.clusters, rollout.shape_half_extents
    )
    params = builder.physical_params(rollout.attrs)
    scene = builder.scene
    state, target = read_states(rollout, scene.history + 4, scene.history, scene.dt, scene.has_plastic)
    got = build_batch(builder, StructureBatch.of([structure]), [state], params, [target], collated=False)
    want = graph_one_by_one(builder, structure, state, target, params)
    assert set(want) <= set(got.keys())
    for key, value in want.items():
        assert torch.equal(got[key], value), key
    if structure.num_shapes:  # every pair, or the particles near a box only
        contacts = int((got.relation_type == RelationType.SHAPE_PARTICLE).sum())
        assert (contacts == structure.num_particles * structure.num_shapes) == (relations == "complete")
