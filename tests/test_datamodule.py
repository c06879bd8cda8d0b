import pickle

import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf
from torch_geometric.data import Batch, Data

from datamodules.packing import PackedBatch
from dpi.errors import RolloutFileError
from dpi.graph import NodeType
from dpi.io.rollouts import RolloutFile
from dpi.model.normalizer import Normalizer
from dpi.scene import Scene
from dpi.simulator import LearnedSimulator
from tests.helpers import compose_config


def datamodule(env, data, tmp_path, *overrides):
    cfg = compose_config("train", [f"env={env}", f"paths.data_dir={data}", *overrides], tmp_path)
    env, model = OmegaConf.to_container(cfg.env, resolve=True), OmegaConf.to_container(cfg.model, resolve=True)
    dm = instantiate(cfg.datamodule, _partial_=True)(scene=Scene.for_model(env, model))
    dm.setup("fit")
    return dm


def batches(loader, count):
    out = []
    for batch in loader:
        out.append(batch)
        if len(out) == count:
            return out
    return out


def test_zero_and_two_workers_give_the_same_batches(simulated_data, tmp_path):
    single = datamodule("boxbath", simulated_data, tmp_path, "datamodule.batch_size=3")
    multi = datamodule("boxbath", simulated_data, tmp_path, "datamodule.batch_size=3", "datamodule.num_workers=2")
    for loader in ("train_dataloader", "val_dataloader"):
        for a, b in zip(batches(getattr(single, loader)(), 3), batches(getattr(multi, loader)(), 3)):
            assert a.num_graphs == b.num_graphs == 3
            for key in ("edge_index", "pos", "vel", "target_pos", "frame", "rollout"):
                assert torch.equal(a[key], b[key])


def test_samples_hold_the_state_and_next_positions(simulated_data, tmp_path):
    dm = datamodule("ricegrip", simulated_data, tmp_path)
    dataset = dm.datasets["valid"]
    assert len(dataset) == len(dm.rollouts["valid"]) * (41 - 1 - 3)  # t = H .. T-2
    with RolloutFile(simulated_data / "ricegrip" / "valid.h5") as f:
        rollout = f.rollout(1)
    item = next(i for i, (r, t) in enumerate(dataset.index) if (r, t) == (1, 20))
    graph = dataset[item]
    n = rollout.num_particles
    particles = graph.node_type == NodeType.PARTICLE
    assert int(particles.sum()) == n
    np.testing.assert_array_equal(graph.pos[:n].numpy(), rollout.positions[20])
    np.testing.assert_array_equal(graph.target_pos[:n].numpy(), rollout.positions[21])
    np.testing.assert_array_equal(graph.target_rest_pos[:n].numpy(), rollout.rest_positions[21])
    np.testing.assert_array_equal(graph.pos[n : n + 2].numpy(), rollout.shape_positions[20])
    assert graph.vel.shape == (graph.num_nodes, 4, 3)
    dt = 1 / 60
    for k, frame in enumerate(range(17, 21)):
        expected = (rollout.positions[frame] - rollout.positions[frame - 1]) / dt
        np.testing.assert_allclose(graph.vel[:n, k].numpy(), expected, rtol=1e-5, atol=1e-5)
        expected_rest = (rollout.rest_positions[frame] - rollout.rest_positions[frame - 1]) / dt
        np.testing.assert_allclose(graph.rest_vel[:n, k].numpy(), expected_rest, rtol=1e-5, atol=1e-5)
        # the fingers' motion over each step, up to the one being predicted (their control input)
        expected_shapes = (rollout.shape_positions[frame + 1] - rollout.shape_positions[frame]) / dt
        np.testing.assert_allclose(graph.vel[n : n + 2, k].numpy(), expected_shapes, rtol=1e-5, atol=1e-5)
    assert set(dm.stats) >= {"position", "velocity", "rest_position", "rest_velocity"}


class RecordingModel(torch.nn.Module):
    """Stands in for a model in a rollout: predicts the true motion (so the rollout stays on the
    ground truth) and keeps the graph of every step."""

    def __init__(self, dataset, normalizer, dt):
        super().__init__()
        self.dataset, self.normalizer, self.dt, self.graphs = dataset, normalizer, dt, []
        self.scene = dataset.builder.scene

    def forward(self, graph):
        t = len(self.graphs) + self.dataset.history
        self.graphs.append(graph)
        sample = self.dataset[self.dataset.index.index((0, t))]
        graph.target_pos, graph.target_rest_pos = sample.target_pos, sample.target_rest_pos
        return LearnedSimulator(self).training_targets(graph)


def test_a_rollout_reads_the_graphs_training_reads(simulated_data, tmp_path):
    dm = datamodule("ricegrip", simulated_data, tmp_path)
    dataset = dm.datasets["valid"]
    with RolloutFile(simulated_data / "ricegrip" / "valid.h5") as f:
        rollout = f.rollout(0)
    model = RecordingModel(dataset, Normalizer(dm.stats), 1 / 60)
    LearnedSimulator(model, dm.builder).rollout([rollout])
    h = dm.scene.history
    assert len(model.graphs) == rollout.num_frames - 1 - h
    for t in (h, 20, rollout.num_frames - 2):
        sample = dataset[dataset.index.index((0, t))]
        for key in ("edge_index", "relation_type", "pos", "vel", "rest_pos", "rest_vel", "quat"):
            torch.testing.assert_close(model.graphs[t - h][key], sample[key], rtol=1e-4, atol=1e-4)


def test_recorded_velocities_are_used_where_the_file_has_them(simulated_data, tmp_path):
    dm = datamodule("fluidfall", simulated_data, tmp_path)
    graph = dm.datasets["valid"][0]
    with RolloutFile(simulated_data / "fluidfall" / "valid.h5") as f:
        rollout = f.rollout(0)
    np.testing.assert_array_equal(graph.vel[:, 0].numpy(), rollout.velocities[0])
    assert np.abs(rollout.velocities[0]).max() > 0.1


def test_data_of_another_env_is_refused(simulated_data, tmp_path):
    (tmp_path / "data" / "boxbath").mkdir(parents=True)
    for split in ("train", "valid"):
        (tmp_path / "data" / "boxbath" / f"{split}.h5").symlink_to(simulated_data / "fluidfall" / f"{split}.h5")
    with pytest.raises(RolloutFileError, match="attribute env: expected 'boxbath', got 'fluidfall'"):
        datamodule("boxbath", tmp_path / "data", tmp_path)


def test_missing_split_names_the_file(tmp_path):
    with pytest.raises(RolloutFileError, match="fluidshake/train.h5: no such rollout file"):
        datamodule("fluidshake", tmp_path / "nothing", tmp_path)


def test_a_packed_batch_travels_as_one_buffer_and_unpacks_to_the_same_tensors():
    graphs = [
        Data(
            pos=torch.randn(n, 3),
            edge_index=torch.randint(0, n, (2, 2 * n)),
            fluid=torch.rand(n) > 0.5,
            empty=torch.zeros(0, 3),
            scale=torch.tensor(float(n)),
            name=f"g{n}",
        )
        for n in (3, 5)
    ]
    batch = Batch.from_data_list(graphs)
    packed = PackedBatch(batch)
    arrived = pickle.loads(pickle.dumps(packed))
    assert [type(v) for v in vars(arrived).values()].count(torch.Tensor) == 1  # the buffer, nothing else
    unpacked = arrived.unpack()
    assert isinstance(unpacked, Batch) and unpacked.num_graphs == 2 and unpacked.name == ["g3", "g5"]
    for key in ("pos", "edge_index", "fluid", "empty", "scale", "batch", "ptr"):
        assert unpacked[key].dtype == batch[key].dtype and torch.equal(unpacked[key], batch[key])
    assert torch.equal(unpacked.get_example(1).edge_index, graphs[1].edge_index)  # slice tables came too
    with pytest.raises(ValueError, match="requires grad"):
        PackedBatch(Data(x=torch.ones(2, requires_grad=True)))
