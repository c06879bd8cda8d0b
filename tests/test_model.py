import numpy as np
import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode
from torch_geometric.data import Batch

from dpi.bench.physical import check_rollout
from dpi.errors import ConfigError
from dpi.graph.builder import GraphBuilder
from dpi.graph.data import NodeType
from dpi.io.rollouts import RolloutFile, RolloutSet
from dpi.io.stats import load_or_compute_stats
from dpi.materials import Material
from dpi.metrics import rollout_metrics
from dpi.model import fused
from dpi.model.dpinet import set_precision
from dpi.model.flops import step_products
from dpi.model.normalizer import Normalizer
from dpi.model.original import load_original_checkpoint, read_original_stats
from dpi.model.propagation import StageRelations
from dpi.simulator import LearnedSimulator, StepTimer
from dpi.state import FrameState
from tests.helpers import ENVS, Diverging, env_of, needs_reference, one_graph, reference_dir, samples_for, tiny_model

CHECKPOINT = "checkpoints/FluidFall_net_epoch_12_iter_180000.pth"


def reference_forward(sd, pos, vel, stats):
    """The original FluidFall model, written out from the original release's description of its wiring."""
    norm = lambda x, s: (x - torch.tensor(s["mean"], dtype=torch.float32)) / torch.tensor(s["std"], dtype=torch.float32)
    state = torch.cat([norm(pos, stats["position"]), norm(vel, stats["velocity"])], 1)
    n = len(pos)
    attr = torch.cat([torch.ones(n, 1), torch.zeros(n, 6)], 1)
    gaps = pos[:, None] - pos[None]
    receiver, sender = torch.nonzero((gaps * gaps).sum(-1) < 0.08**2, as_tuple=True)
    lin = lambda x, name: x @ sd[name + ".weight"].T + sd[name + ".bias"]
    code = torch.cat([attr, state], 1)
    for layer in (0, 2):
        code = torch.relu(lin(code, f"particle_encoder_list.0.model.{layer}"))
    rel = torch.cat([attr[receiver], attr[sender], state[receiver], state[sender], torch.zeros(len(receiver), 1)], 1)
    for layer in (0, 2, 4):
        rel = torch.relu(lin(rel, f"relation_encoder_list.0.model.{layer}"))
    h = torch.zeros(n, 200)
    for _ in range(2):
        effect = torch.relu(lin(torch.cat([rel, h[receiver], h[sender]], 1), "relation_propagator_list.0.linear"))
        total = torch.zeros(n, 200).index_add_(0, receiver, effect)
        h = torch.relu(lin(torch.cat([code, total], 1), "particle_propagator_list.0.linear") + h)
    out = torch.relu(lin(h, "fluid_particle_predictor.linear_0"))
    out = torch.relu(lin(out, "fluid_particle_predictor.linear_1"))
    return lin(out, "fluid_particle_predictor.linear_2")


def original_model():
    stats = read_original_stats(reference_dir() / "data_FluidFall" / "stat.h5")
    model = load_original_checkpoint(reference_dir() / CHECKPOINT, env_of("fluidfall"), stats, roots=0)
    return model, stats


@needs_reference
def test_reference_checkpoint_one_step_matches_an_independent_forward_pass(imported_data):
    model, stats = original_model()
    state_dict = torch.load(reference_dir() / CHECKPOINT, map_location="cpu", weights_only=True)
    samples = samples_for(model, imported_data, "fluidfall")
    for item in (0, 50, 119):
        graph = samples[item]
        with torch.no_grad():
            ours = model(graph)
            theirs = reference_forward(state_dict, graph.pos, graph.vel[:, -1], stats)
        torch.testing.assert_close(ours, theirs, rtol=1e-4, atol=1e-4)
        assert ours.abs().max() > 0.1


@needs_reference
def test_reference_checkpoint_reproduces_the_original_rollout(imported_data):
    model, _ = original_model()
    with RolloutFile(imported_data / "fluidfall" / "valid.h5") as f:
        rollout = f.rollout(0)
    predicted = LearnedSimulator(model, GraphBuilder(model.scene)).rollout([rollout])[0]
    metrics = rollout_metrics(predicted.positions, rollout.positions, rollout.material)
    # the original implementation on this rollout (the original release's notes)
    assert metrics["mse_step_1"] == pytest.approx(4.222e-08, rel=0.01)
    assert metrics["mse_step_10"] == pytest.approx(1.050e-05, rel=0.02)
    assert metrics["mse_step_120"] == pytest.approx(1.197e-03, rel=0.05)
    assert metrics["rollout_mse"] == pytest.approx(4.8269e-04, rel=0.05)


def state_of(graph, n, s):
    return FrameState(
        positions=graph.pos[:n],
        velocities=graph.vel[:n],
        shape_positions=graph.pos[n : n + s],
        shape_velocities=graph.vel[n : n + s],
        shape_quats=graph.quat[n : n + s] if s else torch.zeros(0, 4),
    )


@pytest.mark.parametrize("features", ["relative", "original"])
def test_particle_outputs_are_permutation_equivariant(features, simulated_data):
    model = tiny_model("fluidshake", simulated_data, features=features).eval()
    samples = samples_for(model, simulated_data, "fluidshake")
    graph = samples[60]
    n = int((graph.node_type == NodeType.PARTICLE).sum())
    structure = samples.structure(0)
    permutation = torch.randperm(n, generator=torch.Generator().manual_seed(3))
    state = state_of(graph, n, 5)
    permuted = FrameState(
        positions=state.positions[permutation],
        velocities=state.velocities[permutation],
        shape_positions=state.shape_positions,
        shape_velocities=state.shape_velocities,
        shape_quats=state.shape_quats,
    )
    builder = samples.builder
    permuted_structure = builder.structure(
        graph.pos[:n][permutation].numpy(),
        structure.material[permutation].numpy(),
        structure.instance[permutation].numpy(),
        structure.root_of[permutation].numpy(),
        structure.half_extents.numpy(),
    )
    with torch.no_grad():
        out = model(one_graph(builder, structure, state))
        out_permuted = model(one_graph(builder, permuted_structure, permuted))
    torch.testing.assert_close(out_permuted, out[permutation], rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("target", ["velocity", "acceleration"])
def test_rigid_outputs_are_exact_rigid_motions(target, simulated_data):
    model = tiny_model("boxbath", simulated_data, target=target).eval()
    with torch.no_grad():  # make the predicted rotation large
        model.rigid_head.predictor.linear_2.bias.copy_(torch.tensor([0.3, -0.2, 0.5, 0.0, 1.0, 2.0, -1.0]))
    graph = samples_for(model, simulated_data, "boxbath")[70]
    with torch.no_grad():
        moved, _ = LearnedSimulator(model).predict(graph, like=graph.pos)
    before, after = graph.pos[:64].double(), moved[:64].double()
    distances = lambda p: torch.cdist(p, p, compute_mode="donot_use_mm_for_euclid_dist")
    torch.testing.assert_close(distances(after), distances(before), atol=2e-6, rtol=0)
    a, b = before - before.mean(0), after - after.mean(0)
    u, _, vt = torch.linalg.svd(a.T @ b)
    rotation = (u @ vt).T
    torch.testing.assert_close(rotation @ rotation.T, torch.eye(3, dtype=torch.float64), atol=1e-9, rtol=0)
    torch.testing.assert_close(a @ rotation.T, b, atol=2e-6, rtol=0)
    assert torch.linalg.det(rotation) > 0 and (rotation - torch.eye(3, dtype=torch.float64)).abs().max() > 0.05


@pytest.mark.parametrize("env", ["boxbath", "ricegrip"])
def test_acceleration_targets_add_the_predicted_change_to_the_velocity(env, simulated_data):
    model = tiny_model(env, simulated_data, target="acceleration").eval()
    graph = samples_for(model, simulated_data, env)[20]
    norm = model.normalizer
    with torch.no_grad():  # predictors that output 0: every particle's velocity changes by the mean change
        for head in (model.fluid_head, model.plastic_head, model.rigid_head and model.rigid_head.predictor):
            if head is not None:
                head.linear_2.weight.zero_()
                head.linear_2.bias.zero_()
        if model.rigid_head is not None:
            model.rigid_head.predictor.linear_2.bias[3] = 1e-3  # keep the quaternion off zero
        out = model(graph)
    particles = graph.node_type == NodeType.PARTICLE
    velocity = graph.vel[particles, -1]
    rigid = graph.material[particles] == Material.RIGID
    velocity[rigid] = velocity[rigid].mean(0)  # one cube, and its rotation is the identity here
    expected = norm.normalize("velocity", velocity + norm.acceleration_mean)
    torch.testing.assert_close(out[:, -3:], expected, rtol=1e-4, atol=1e-4)
    if model.scene.has_plastic:
        rest = norm.normalize("rest_velocity", graph.rest_vel[particles, -1] + norm.rest_acceleration_mean)
        torch.testing.assert_close(out[:, :3], rest, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("env", ENVS)
def test_a_batch_of_three_gives_the_three_outputs(env, simulated_data):
    model = tiny_model(env, simulated_data).eval()
    samples = samples_for(model, simulated_data, env)
    graphs = [samples[i] for i in (2, len(samples) // 2, len(samples) - 3)]
    with torch.no_grad():
        alone = torch.cat([model(g) for g in graphs])
        together = model(Batch.from_data_list(graphs))
    torch.testing.assert_close(together, alone, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("env", ["boxbath", "ricegrip", "fluidshake"])
@pytest.mark.parametrize("features", ["relative", "original"])
def test_every_parameter_gets_a_gradient(env, features, simulated_data):
    model = tiny_model(env, simulated_data, features=features)
    samples = samples_for(model, simulated_data, env)
    batch = Batch.from_data_list([samples[5], samples[len(samples) // 2]])
    target = LearnedSimulator(model).training_targets(batch)
    torch.nn.functional.mse_loss(model(batch), target).backward()
    for name, parameter in model.named_parameters():
        assert parameter.grad is not None and parameter.grad.abs().sum() > 0, name


def test_overfitting_one_frame_of_a_rollout_lowers_the_loss_100_fold(simulated_data):
    model = tiny_model("fluidfall", simulated_data, effect=64, particle_hidden=64, relation_hidden=64)
    samples = samples_for(model, simulated_data, "fluidfall")
    batch = Batch.from_data_list([samples[40]])
    target = LearnedSimulator(model).training_targets(batch)
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(400):
        optimizer.zero_grad()
        loss = torch.nn.functional.mse_loss(model(batch), target)
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert min(losses[-10:]) < losses[0] / 100, (losses[0], losses[-1])


def test_a_diverging_rollout_ends_with_infinite_errors(simulated_data):
    model = tiny_model("fluidfall", simulated_data)
    with RolloutFile(simulated_data / "fluidfall" / "valid.h5") as f:
        rollout = f.rollout(0)
    diverging = Diverging(model)
    predicted = LearnedSimulator(diverging, GraphBuilder(model.scene)).rollout([rollout])[0].positions
    last_finite = np.isfinite(predicted).all(axis=(1, 2)).nonzero()[0].max()
    assert 1 <= last_finite < 10 and diverging.calls == last_finite + 1
    assert np.isinf(predicted[last_finite + 1 :]).all()
    assert rollout_metrics(predicted, rollout.positions, rollout.material)["rollout_mse"] == float("inf")


class Sweep(torch.nn.Module):
    """Predicts that every particle moves at 3 m/s to -x and down: out of any box within a few steps."""

    def __init__(self, model, contain: bool):
        super().__init__()
        self.scene, self.normalizer, self.contain = model.scene, model.normalizer, contain

    def forward(self, graph):
        particles = int((graph.node_type == NodeType.PARTICLE).sum())
        return self.normalizer.normalize("velocity", torch.tensor([-3.0, -3.0, 0.0]).expand(particles, 3))


def test_a_model_that_asks_for_it_keeps_its_particles_inside_the_moving_box(simulated_data):
    model = tiny_model("fluidshake", simulated_data)
    with RolloutFile(simulated_data / "fluidshake" / "valid.h5") as f:
        rollout = f.rollout(0)
    boundary = env_of("fluidshake")["boundary"]
    outside = {}
    for contain in (False, True):
        predicted = LearnedSimulator(Sweep(model, contain), GraphBuilder(model.scene)).rollout([rollout])[0]
        outside[contain] = check_rollout(predicted.positions, rollout, boundary, container=True)["outside_m"]
    assert outside[False] > 1.0 and outside[True] == 0.0
    # every particle ends on the floor's top (the static face) and against the box's left wall
    floor, left = env_of("fluidshake")["boundary"]["lower"][1], rollout.shape_positions[-1, 1, 0]
    assert np.allclose(predicted.positions[-1, :, 1], floor, atol=1e-5)
    assert np.allclose(predicted.positions[-1, :, 0], left + rollout.shape_half_extents[1, 0], atol=1e-5)


def test_face_range_adds_each_static_face_s_distance_out_to_that_range(simulated_data):
    plain, far = tiny_model("boxbath", simulated_data), tiny_model("boxbath", simulated_data, face_range=0.5)
    graph = samples_for(plain, simulated_data, "boxbath")[0]
    near_state, far_state = plain.featurizer.nodes(graph)[1], far.featurizer.nodes(graph)[1]
    faces = plain.featurizer.faces
    assert far_state.shape[1] == far.featurizer.state_dim == near_state.shape[1] + len(faces)
    torch.testing.assert_close(far_state[:, : near_state.shape[1]], near_state)
    for k, (axis, face, sign) in enumerate(faces):  # inward distance to each face, in half metres, clipped at 1
        inward = (graph.pos[:, axis] - face) * sign
        torch.testing.assert_close(far_state[:, near_state.shape[1] + k], (inward / 0.5).clamp(0.0, 1.0))
    floor = next(k for k, (axis, face, sign) in enumerate(faces) if axis == 1 and sign > 0)
    assert (graph.pos[:, 1] - faces[floor][1]).max() > 2 * plain.scene.neighbor_radius  # the near one saturates there
    with pytest.raises(ConfigError, match="model.face_range: expected > 0"):
        tiny_model("boxbath", simulated_data, face_range=0.0)
    with pytest.raises(ConfigError, match="model.face_range: only relative features"):
        tiny_model("boxbath", simulated_data, face_range=1.0, features="original")


def test_isotropic_motion_scale_is_one_scale_for_all_axes(simulated_data):
    stats = load_or_compute_stats(RolloutSet([simulated_data / "fluidshake" / "train.h5"]))
    per_axis, isotropic = Normalizer(stats, 0.03), Normalizer(stats, 0.03, "isotropic")
    for name in ("velocity", "acceleration"):
        std, iso = getattr(per_axis, f"{name}_std"), getattr(isotropic, f"{name}_std")
        torch.testing.assert_close(iso, std.square().mean().sqrt().expand(3))
    assert per_axis.velocity_std.max() > 2 * per_axis.velocity_std.min()  # FluidShake barely moves along z
    torch.testing.assert_close(isotropic.position_std, per_axis.position_std)  # positions keep theirs
    with pytest.raises(ConfigError, match="model.motion_scale: expected one of per_axis, isotropic, got 'xyz'"):
        Normalizer(stats, 0.0, "xyz")


@pytest.mark.parametrize("env", ENVS)
def test_rollouts_advanced_together_predict_what_each_does_alone(env, simulated_data):
    model = tiny_model(env, simulated_data).eval()
    builder = GraphBuilder(model.scene)
    with (
        RolloutFile(simulated_data / env / "train.h5") as train,
        RolloutFile(simulated_data / env / "valid.h5") as valid,
    ):
        rollouts = [train.rollout(0), valid.rollout(0), valid.rollout(1).first_frames(valid.rollout(1).num_frames // 2)]
    alone = [LearnedSimulator(model, builder).rollout([r])[0] for r in rollouts]
    timer = StepTimer()
    together = LearnedSimulator(model, builder).rollout(rollouts, timer=timer)
    for one, batched in zip(alone, together):
        np.testing.assert_allclose(batched.positions, one.positions, rtol=0, atol=1e-5)
        if one.rest_positions is not None:
            np.testing.assert_allclose(batched.rest_positions, one.rest_positions, rtol=0, atol=1e-5)
    assert timer.steps == sum(r.num_frames - 1 - model.scene.history for r in rollouts)


class FirstOfBatchDiverges(torch.nn.Module):
    """The wrapped model, except that at the first step the batch's first graph gets infinite velocities."""

    def __init__(self, model):
        super().__init__()
        self.model, self.scene, self.normalizer, self.calls = model, model.scene, model.normalizer, 0

    def forward(self, graph):
        out = self.model(graph)
        self.calls += 1
        if self.calls > 1:
            return out
        first = graph.batch[graph.node_type == NodeType.PARTICLE] == 0
        return out.masked_fill(first[:, None], float("inf"))


def test_a_diverging_rollout_stops_alone_in_a_batch(simulated_data):
    model = tiny_model("fluidfall", simulated_data).eval()
    builder = GraphBuilder(model.scene)
    with RolloutFile(simulated_data / "fluidfall" / "valid.h5") as f:
        rollouts = [f.rollout(0), f.rollout(1)]
    diverged, kept = LearnedSimulator(FirstOfBatchDiverges(model), builder).rollout(rollouts)
    assert np.isinf(diverged.positions[model.scene.history + 1 :]).all()
    alone = LearnedSimulator(model, builder).rollout([rollouts[1]])[0]
    np.testing.assert_allclose(kept.positions, alone.positions, rtol=0, atol=1e-5)


@pytest.mark.parametrize("grad", [False, True], ids=["fused kernels", "autograd path"])
@pytest.mark.parametrize("env", ENVS)
def test_the_reference_stage_computes_what_the_fast_stage_does(env, grad, simulated_data):
    fast = tiny_model(env, simulated_data).eval()
    reference = tiny_model(env, simulated_data, impl="reference").eval()
    reference.load_state_dict(fast.state_dict())
    samples = samples_for(fast, simulated_data, env)
    batch = Batch.from_data_list([samples[3], samples[len(samples) // 2]])
    with torch.set_grad_enabled(grad):
        torch.testing.assert_close(reference(batch), fast(batch), rtol=0, atol=1e-5)


@pytest.mark.parametrize("grad", [False, True], ids=["fused kernels", "autograd path"])
@pytest.mark.parametrize("env", ["boxbath", "ricegrip"])
def test_layer_norm_is_computed_alike_on_every_path_and_only_where_asked(env, grad, simulated_data):
    assert not any("_norm." in key for key in tiny_model(env, simulated_data).state_dict())
    fast = tiny_model(env, simulated_data, layer_norm=True).eval()
    assert sum("_norm." in key for key in fast.state_dict()) == 6 * len(fast.stages)
    with torch.no_grad():  # away from LayerNorm's initial identity, so the test sees its weights
        for name, parameter in fast.named_parameters():
            if "_norm." in name:
                parameter.uniform_(0.5, 1.5) if name.endswith("weight") else parameter.uniform_(-0.1, 0.1)
    reference = tiny_model(env, simulated_data, impl="reference", layer_norm=True).eval()
    reference.load_state_dict(fast.state_dict())
    plain = tiny_model(env, simulated_data).eval()
    samples = samples_for(fast, simulated_data, env)
    batch = Batch.from_data_list([samples[3], samples[len(samples) // 2]])
    with torch.set_grad_enabled(grad):
        normed = fast(batch)
        torch.testing.assert_close(reference(batch), normed, rtol=1e-4, atol=1e-4)  # LayerNorm magnifies rounding
        assert (normed - plain(batch)).abs().max() > 1e-3  # the same weights otherwise: the norms act


def assert_fast_computes_the_reference(env: str, simulated_data) -> None:
    """A tiny model's fast path against the reference with the same weights, no gradient, two samples."""
    fast = tiny_model(env, simulated_data).eval()
    reference = tiny_model(env, simulated_data, impl="reference").eval()
    reference.load_state_dict(fast.state_dict())
    batch = Batch.from_data_list([samples_for(fast, simulated_data, env)[i] for i in (2, 5)])
    with torch.no_grad():
        torch.testing.assert_close(reference(batch), fast(batch), rtol=0, atol=1e-5)


@pytest.mark.parametrize("env", ["fluidfall", "ricegrip"])
def test_the_fast_stage_with_onednn_for_every_product_computes_what_the_reference_does(
    env, simulated_data, monkeypatch
):
    # test graphs are small, so their products otherwise take torch's own below fused.TORCH_ROWS
    monkeypatch.setattr(fused, "TORCH_ROWS", 0)
    assert_fast_computes_the_reference(env, simulated_data)


@pytest.mark.skipif(fused.MKLDNN_LINEAR is None, reason="this torch has no oneDNN")
@pytest.mark.parametrize("rows", [fused.TORCH_ROWS, fused.TORCH_ROWS + 1], ids=["torch's product", "oneDNN"])
@pytest.mark.parametrize("relu", [True, False])
@pytest.mark.parametrize("bias", [True, False])
def test_the_fused_linear_computes_the_plain_linear(rows, relu, bias):
    generator = torch.Generator().manual_seed(0)
    x, weight = torch.randn(rows, 24, generator=generator), torch.randn(16, 24, generator=generator)
    b = torch.randn(16, generator=generator) if bias else None
    plain = torch.nn.functional.linear(x, weight, b)
    out = torch.full((rows + 3, 16), float("nan"))
    with torch.no_grad():
        got = fused.linear(x, weight, b, relu)
        into = fused.linear(x, weight, b, relu, out=out[1:-2])  # rows of a larger result, as the stage writes
    for result in (got, into):
        torch.testing.assert_close(result, torch.relu(plain) if relu else plain, rtol=0, atol=1e-5)
    assert into.data_ptr() == out[1].data_ptr() and out[0].isnan().all() and out[-2:].isnan().all()


@pytest.mark.parametrize("env", ["fluidfall", "ricegrip"])
def test_the_trainable_fused_path_gives_the_plain_gradients(env, simulated_data, monkeypatch):
    model = tiny_model(env, simulated_data)
    batch = Batch.from_data_list([samples_for(model, simulated_data, env)[i] for i in (2, 5)])
    batch.pos.requires_grad_(True)  # as control differentiates through positions

    def gradients() -> list[torch.Tensor]:
        model.zero_grad()
        batch.pos.grad = None
        (model(batch) ** 2).mean().backward()
        return [p.grad.clone() for p in model.parameters()] + [batch.pos.grad.clone()]

    assert fused.trainable_usable(batch.pos) and fused.effect_sums_usable(batch.pos)
    trainable = gradients()  # fused.TrainableLinear and EffectSums.backward
    # against torch's own autograd: plain products, and the stage's message, aggregate and update
    monkeypatch.setattr(fused, "trainable_usable", lambda x: False)
    monkeypatch.setattr(fused, "effect_sums_usable", lambda x: False)
    for got, plain in zip(trainable, gradients(), strict=True):
        torch.testing.assert_close(got, plain, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("env", ["boxbath", "ricegrip"])
def test_the_plain_message_passing_path_computes_what_the_reference_does(env, simulated_data, monkeypatch):
    # the path other devices take (CUDA): torch-geometric's propagate over the stage's compact numbering
    monkeypatch.setattr(fused, "usable", lambda x: False)
    monkeypatch.setattr(fused, "effect_sums_usable", lambda x: False)
    assert_fast_computes_the_reference(env, simulated_data)


def test_stage_relations_know_when_they_keep_every_relation_in_order():
    sender = torch.tensor([3, 0, 2, 1, 0])
    sorted_receivers = torch.tensor([0, 0, 1, 2, 2])
    particles = torch.tensor([True, True, True, False])
    every = StageRelations.of(torch.stack([sender, sorted_receivers]), particles)
    assert every.in_order and torch.equal(every.order, torch.arange(5))
    features = torch.arange(10.0).reshape(5, 2)
    assert every.ordered(features) is features  # no gather
    some = StageRelations.of(torch.stack([sender, torch.tensor([0, 3, 1, 2, 2])]), particles)  # one to node 3
    assert not some.in_order and torch.equal(some.order, torch.tensor([0, 2, 3, 4]))
    unsorted = StageRelations.of(torch.stack([sender, torch.tensor([2, 0, 1, 0, 2])]), particles)
    assert not unsorted.in_order and torch.equal(unsorted.order, torch.tensor([1, 3, 2, 0, 4]))
    torch.testing.assert_close(unsorted.ordered(features), features[[1, 3, 2, 0, 4]], rtol=0, atol=0)


def test_fused_effect_sums_match_the_plain_gather_and_scatter():
    generator = torch.Generator().manual_seed(0)
    receivers, senders, relations, width = 7, 5, 40, 16
    receiver = torch.sort(torch.randint(0, receivers - 1, (relations,), generator=generator))[0]  # the last gets none
    sender = torch.randint(0, senders, (relations,), generator=generator)
    terms = [torch.randn(n, width, generator=generator) for n in (relations, receivers, senders)]
    start = torch.cat([torch.zeros(1, dtype=torch.long), torch.bincount(receiver, minlength=receivers).cumsum(0)])
    plain = torch.zeros(receivers, width).index_add_(
        0, receiver, torch.relu(terms[0] + terms[1][receiver] + terms[2][sender])
    )
    torch.testing.assert_close(fused.effect_sums(*terms, start, sender), plain, rtol=0, atol=1e-5)
    assert not fused.effect_sums(*terms, start, sender)[-1].any()


@pytest.mark.parametrize("env", ENVS)
def test_counted_matrix_products_are_the_flops_torch_counts(env, simulated_data, monkeypatch):
    model = tiny_model(env, simulated_data, features="original")  # relative ones add a few 3x3 rotations
    graph = samples_for(model, simulated_data, env)[3]
    monkeypatch.setattr(fused, "trainable_usable", lambda x: False)
    with FlopCounterMode(display=False) as counter:
        model(graph)  # with gradients: the plain torch operations, which the counter sees
    assert sum(p.flops for p in step_products(model, graph)) == counter.get_total_flops()


@pytest.mark.parametrize("env", ["fluidfall", "ricegrip"])
def test_bf16_stages_stay_close_to_float32(env, simulated_data):
    model = tiny_model(env, simulated_data).eval()
    low = tiny_model(env, simulated_data, precision="bf16").eval()
    low.load_state_dict(model.state_dict())
    graph = samples_for(model, simulated_data, env)[3]
    with torch.no_grad():
        full, half = model(graph), low(graph)
    assert half.dtype == torch.float32
    assert 0 < (half - full).abs().max() < 0.05 * full.abs().max()


def test_an_unknown_precision_is_refused_by_name(simulated_data):
    model = tiny_model("fluidfall", simulated_data)
    with pytest.raises(ConfigError, match="precision: expected one of float32, bf16, got 'fp8'"):
        set_precision(model, "fp8")
