"""Hard cases for the learned model: degenerate states give finite outputs or one clear error, and
what every entry point writes stays valid JSON."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from dpi.entry import json_safe
from dpi.errors import ConfigError
from dpi.graph.data import NodeType
from dpi.graph.shapes import quat_to_matrix
from dpi.io.rollouts import RolloutFile
from dpi.state import FrameState
from tests.helpers import ENVS, samples_for, tiny_model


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
            out = model(samples.builder.graph(structure, state, params=params))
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
        here, there = (model(samples.builder.graph(structure, s, params=params)) for s in (state, far))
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
        assert torch.isfinite(model(samples.builder.graph(structure, state, params=samples.static(0)[1]))).all()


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
