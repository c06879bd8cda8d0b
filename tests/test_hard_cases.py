"""Hard cases for the learned model: degenerate states give finite outputs or one clear error, and
what every entry point writes stays valid JSON."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
import torch

from dpi.entry import json_safe
from dpi.errors import ConfigError
from dpi.graph.builder import GraphBuilder
from dpi.graph.data import NodeType
from dpi.graph.shapes import quat_to_matrix
from dpi.io.rollouts import RolloutFile
from dpi.simulator import LearnedSimulator
from dpi.state import FrameState
from tests.helpers import ENVS, one_graph, samples_for, tiny_model


def first_state(samples, frame: int = 10) -> FrameState:
    state, _ = samples.states(0, frame)
    return state


def moved(state: FrameState, positions=None, velocities=None) -> FrameState:
    return FrameState(
        positions=state.positions if positions is None else positions,
        velocities=state.velocities if velocities is None else velocities,
        shape_positions=state.shape_positions,
        shape_velocities=state.shape_velocities,
        shape_quats=state.shape_quats,
        rest_positions=state.rest_positions,
        rest_velocities=state.rest_velocities,
    )


def cases(state: FrameState) -> dict[str, FrameState]:
    p, v = state.positions, state.velocities
    coincident = p.clone()
    coincident[1] = coincident[0]
    isolated = p.clone()
    isolated[0] += torch.tensor([0.0, 5.0, 0.0])
    return {
        "coincident particles": moved(state, positions=coincident),
        "an isolated particle": moved(state, positions=isolated),
        "zero velocities": moved(state, velocities=torch.zeros_like(v)),
        "velocities of 100 m/s": moved(state, velocities=torch.full_like(v, 100.0)),
    }


@pytest.mark.parametrize("features", ["relative", "original"])
@pytest.mark.parametrize("env", ENVS)
def test_degenerate_states_give_finite_outputs(env, features, simulated_data):
    model = tiny_model(env, simulated_data, features=features).eval()
    samples = samples_for(model, simulated_data, env)
    structure, params = samples.static(0)
    for name, state in cases(first_state(samples)).items():
        with torch.no_grad():
            out = model(one_graph(samples.builder, structure, state, params))
        assert torch.isfinite(out).all(), name


@pytest.mark.parametrize("env", ENVS)
def test_a_scene_far_outside_the_training_box_is_finite_and_relative_features_do_not_see_it(env, simulated_data):
    model = tiny_model(env, simulated_data).eval()
    samples = samples_for(model, simulated_data, env)
    (structure, params), state = samples.static(0), first_state(samples)
    shift = torch.tensor([100.0, 0.0, -100.0])
    far = FrameState(
        positions=state.positions + shift,
        velocities=state.velocities,
        shape_positions=state.shape_positions + shift,
        shape_velocities=state.shape_velocities,
        shape_quats=state.shape_quats,
        rest_positions=None if state.rest_positions is None else state.rest_positions + shift,
        rest_velocities=state.rest_velocities,
    )
    with torch.no_grad():
        here, there = (model(one_graph(samples.builder, structure, s, params)) for s in (state, far))
    assert torch.isfinite(there).all()
    if env in ("fluidfall", "ricegrip"):  # no container faces: nothing in the scene is absolute
        torch.testing.assert_close(there, here, rtol=1e-3, atol=1e-3)


def test_an_object_whose_particles_all_coincide_still_gets_finite_roots(simulated_data):
    model = tiny_model("ricegrip", simulated_data).eval()
    samples = samples_for(model, simulated_data, "ricegrip")
    with RolloutFile(simulated_data / "ricegrip" / "valid.h5") as f:
        rollout = f.rollout(0)
    point = np.repeat(rollout.positions[0][:1], len(rollout.material), 0)
    structure = samples.builder.structure(
        point, rollout.material, rollout.instance, np.full(len(point), -1), rollout.shape_half_extents
    )
    state = first_state(samples)
    state = moved(state, positions=torch.from_numpy(point).to(state.positions.dtype))
    with torch.no_grad():
        assert torch.isfinite(model(one_graph(samples.builder, structure, state, samples.static(0)[1]))).all()


def test_an_object_with_fewer_particles_than_roots_is_one_clear_error(simulated_data):
    model = tiny_model("ricegrip", simulated_data)
    samples = samples_for(model, simulated_data, "ricegrip")
    with RolloutFile(simulated_data / "ricegrip" / "valid.h5") as f:
        rollout = f.rollout(0)
    few = slice(0, 12)  # 12 particles, 30 roots
    with pytest.raises(ConfigError, match=r"model.roots: 30 roots for object 'rice' of 12 particles"):
        samples.builder.structure(
            rollout.positions[0][few],
            rollout.material[few],
            rollout.instance[few],
            rollout.clusters[few],
            rollout.shape_half_extents,
        )


def test_a_zero_quaternion_from_the_rigid_head_is_the_identity_with_finite_gradients(simulated_data):
    model = tiny_model("boxbath", simulated_data)
    with torch.no_grad():  # the predictor's quaternion cancels the identity it is added to
        model.rigid_head.predictor.linear_2.weight.zero_()
        model.rigid_head.predictor.linear_2.bias.copy_(torch.tensor([0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0]))
    graph = samples_for(model, simulated_data, "boxbath")[70]
    out = model(graph)
    assert torch.isfinite(out).all()
    out.square().sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)
    rigid = (graph.node_type == NodeType.PARTICLE).nonzero()[:64, 0]
    assert torch.isfinite(out[rigid]).all()
    torch.testing.assert_close(quat_to_matrix(torch.zeros(1, 4)), torch.eye(3)[None])


def strict_loads(text: str):
    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def test_metrics_that_are_not_finite_are_written_as_json_null():
    result = {"rollout_mse": math.inf, "per_rollout": [1.0, math.nan, -math.inf], "nested": {"x": 2.5}, "n": 3}
    text = json.dumps(json_safe(result), allow_nan=False)
    assert strict_loads(text) == {"rollout_mse": None, "per_rollout": [1.0, None, None], "nested": {"x": 2.5}, "n": 3}


@pytest.mark.parametrize("speed", [0.0, 0.5])
def test_a_rigid_body_moved_1000_steps_in_float32_keeps_its_shape(speed, simulated_data):
    """A cube turned by about 0.3 rad per step, still or travelling at `speed` m/s, for 1000 steps: its
    pairwise distances stay within 1e-5 m, plus float32's resolution at the distance it travelled."""
    model = tiny_model("boxbath", simulated_data).eval()
    head, normalizer, dt = model.rigid_head, model.normalizer, model.scene.dt
    translation = (torch.tensor([speed, 0.0, 0.0]) - normalizer.velocity_mean) / normalizer.velocity_std
    with torch.no_grad():
        head.predictor.linear_2.weight.zero_()
        head.predictor.linear_2.bias.copy_(torch.cat([torch.tensor([0.1, 0.12, -0.05, 0.0]), translation]))
    with RolloutFile(simulated_data / "boxbath" / "valid.h5") as f:
        rollout = f.rollout(0)
    cube = torch.from_numpy(rollout.positions[0][rollout.instance == 0])  # (64, 3) float32
    effects, objects = torch.randn(len(cube), 16), torch.zeros(len(cube), dtype=torch.long)
    start = torch.cdist(cube.double(), cube.double())
    positions = cube
    with torch.no_grad():
        quat = head.predictor(effects.mean(0, keepdim=True))[:, :4] + head.identity
        rotation = quat_to_matrix(quat)[0]
        assert (rotation @ rotation.T - torch.eye(3)).abs().max() < 1e-6
        for _ in range(1000):
            velocity = normalizer.denormalize("velocity", head(effects, positions, objects, normalizer, dt))
            positions = positions + velocity * dt
    assert positions.dtype == torch.float32 and torch.isfinite(positions).all()
    travelled = (positions.mean(0) - cube.mean(0)).norm()
    torch.testing.assert_close(travelled, torch.tensor(speed * 1000 * dt), rtol=1e-3, atol=1e-4)
    drift = (torch.cdist(positions.double(), positions.double()) - start).abs().max()
    resolution = torch.finfo(torch.float32).eps * positions.abs().max()
    print(f"speed {speed}: travelled {travelled:.2f} m, drift {drift:.2e} m")
    assert drift < 1e-5 + 10 * resolution, f"pairwise distances drifted by {drift:.2e} m"


def as_float64(rollout):
    for name in ("positions", "rest_positions", "shape_positions", "shape_quats", "velocities"):
        if getattr(rollout, name, None) is not None:
            setattr(rollout, name, getattr(rollout, name).astype(np.float64))
    return rollout


@pytest.mark.parametrize("env", ENVS)
def test_float32_and_float64_rollouts_agree_over_50_steps(env, simulated_data):
    """The same weights rolled out in float32 and in float64 (states too) for up to 50 steps: within
    1e-6 m while both build the same relations; a pair at the radius's edge can be a relation in one
    precision only, which moved BoxBath's fluid by 1.2e-4 m at once, so the bound is 1 mm."""
    model = tiny_model(env, simulated_data)
    builder = GraphBuilder(model.scene, **model.graph_settings)
    with RolloutFile(simulated_data / env / "valid.h5") as f:
        single, double = f.rollout(0), as_float64(f.rollout(0))
    frames = min(single.num_frames, 51 + model.scene.history)
    for rollout in (single, double):
        rollout.positions = rollout.positions[:frames]
        if rollout.rest_positions is not None:
            rollout.rest_positions = rollout.rest_positions[:frames]
        if rollout.shape_positions is not None:
            rollout.shape_positions, rollout.shape_quats = (
                rollout.shape_positions[:frames],
                rollout.shape_quats[:frames],
            )
    ours = LearnedSimulator(model, builder).rollout([single])[0].positions
    exact = LearnedSimulator(copy.deepcopy(model).double(), builder).rollout([double])[0].positions
    assert ours.dtype == np.float32 and exact.dtype == np.float64
    gap = np.abs(ours - exact).max()
    print(f"{env}: {frames - 1 - model.scene.history} steps, largest position gap {gap:.1e} m")
    assert gap < 1e-3


def test_velocity_clip_bounds_what_the_model_sees_of_runaway_velocities(simulated_data):
    model = tiny_model("fluidshake", simulated_data, velocity_clip=3.0).eval()
    samples = samples_for(model, simulated_data, "fluidshake")
    (structure, params), state = samples.static(0), first_state(samples)
    fast, faster = (moved(state, velocities=torch.full_like(state.velocities, v)) for v in (50.0, 5000.0))
    with torch.no_grad():
        a, b = (model(one_graph(samples.builder, structure, s, params)) for s in (fast, faster))
    torch.testing.assert_close(a, b)  # both beyond 3 standard deviations: the same inputs
    with pytest.raises(ConfigError, match="model.velocity_clip: expected > 0"):
        tiny_model("fluidshake", simulated_data, velocity_clip=0.0)
