"""Control: plans map to the generator's shape motion, model rollouts over plans are differentiable
(checked against finite differences), and `python -m dpi.control` runs episodes end to end."""

import json

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from scipy.spatial import cKDTree

from dpi import pretrained
from dpi.control.methods import Planner, PlanSettings
from dpi.control.plan_rollout import rollout_plans
from dpi.control.scenes import GripControl, ShakeControl
from dpi.errors import UserError
from dpi.io.rollouts import Rollout
from dpi.sim.mesh import fill_mesh
from dpi.sim.scenes import SCENES
from dpi.simulator import LearnedSimulator
from dpi.state import read_states
from tests.helpers import compose_config, env_of, tiny_model
from tests.test_experiments import TINY_SWEEP, cli


def env_config(env: str, **changes) -> OmegaConf:
    cfg = OmegaConf.create(env_of(env))
    for key, value in changes.items():
        OmegaConf.update(cfg, key, value)
    return cfg


def test_a_sampled_plan_executed_in_the_simulator_is_the_generators_rollout():
    env = env_config("ricegrip", frames=8, **{"randomization.grips_per_object": 2})
    control = GripControl(env, grips=2)
    rng = np.random.default_rng(5)
    episode = control.start(rng)
    control.execute_steps(episode, control.sample(episode, rng, 1)[0], control.steps_left(episode))
    rollout = SCENES["ricegrip"].simulate_rollout(env, np.random.default_rng(5), 1.0, "numba")
    assert episode.sim_steps == rollout.num_frames - 1 == control.total_frames
    np.testing.assert_array_equal(np.stack(episode.positions), rollout.positions)
    np.testing.assert_array_equal(np.stack(episode.rest), rollout.rest_positions)
    np.testing.assert_allclose(np.stack(episode.shape_positions), rollout.shape_positions, atol=1e-6)


def test_the_box_follows_its_velocity_plan_and_stays_in_the_samplers_range():
    env = env_config("fluidshake")
    control = ShakeControl(env, window=5, start_frame=3)
    episode = control.start(np.random.default_rng(0))
    x0 = control.box_x(episode)
    plan = torch.tensor([0.5, -0.5, 100.0, 0.0, 0.1])
    clipped = control.clip(plan)
    assert clipped[2] == control.speed and 0.5 < control.speed < 10
    control.execute_steps(episode, clipped, 5)
    moved = np.array([p[0, 0] for p in episode.shape_positions[-6:]]) - episode.setup.offsets[0, 0]
    np.testing.assert_allclose(np.diff(moved) / env.dt, clipped.numpy(), rtol=1e-3, atol=1e-3)
    assert moved[0] == pytest.approx(x0)


def test_clipped_grips_are_grips_the_sampler_draws():
    env = env_config("ricegrip")
    control = GripControl(env, grips=3)
    sampled = control.sample(control.start(np.random.default_rng(0)), np.random.default_rng(1), 50)
    torch.testing.assert_close(control.clip(sampled), sampled)  # the sampler's grips stay as they are
    moved = sampled + torch.tensor([0.3, -0.4, 0.5, 0.4])  # out of reach, the yaw off the line, the gap too wide
    clipped = control.clip(moved)
    x, z, yaw, gap = clipped.unbind(-1)
    assert torch.all(torch.sqrt(x * x + z * z) <= control.reach + 1e-6)
    torch.testing.assert_close(yaw, torch.atan2(x, z))
    assert torch.all(gap == control.gap[1])
    torch.testing.assert_close(control.clip(clipped), clipped)


# rollout-file fields and the Episode lists that record them
FIELDS = {
    "positions": "positions",
    "rest_positions": "rest",
    "shape_positions": "shape_positions",
    "shape_quats": "shape_quats",
}


def short_planner(model, env_name: str, settings: PlanSettings) -> Planner:
    """A planner over a few frames: FluidShake's window of 4, RiceGrip's one grip of 4 frames."""
    if env_name == "fluidshake":
        control = ShakeControl(env_config(env_name), window=4, start_frame=3)
    else:
        control = GripControl(env_config(env_name, frames=4), grips=1)
    return Planner(LearnedSimulator(model), control, settings)


def directional_check(loss_of, plan: torch.Tensor, eps: float) -> tuple[float, float]:
    """Autograd's and central differences' derivative of loss_of along a random direction."""
    direction = torch.randn(plan.shape, generator=torch.Generator().manual_seed(0), dtype=plan.dtype)
    variable = plan.clone().requires_grad_(True)
    loss_of(variable).backward()
    analytic = float((variable.grad * direction).sum())
    with torch.no_grad():
        numeric = float((loss_of(plan + eps * direction) - loss_of(plan - eps * direction)) / (2 * eps))
    return analytic, numeric


@pytest.mark.parametrize("env_name", ["fluidshake", "ricegrip"])
def test_model_rollouts_over_plans_have_the_gradients_of_finite_differences(simulated_data, env_name):
    model = tiny_model(env_name, simulated_data).double()
    planner = short_planner(model, env_name, PlanSettings())
    simulator, control = planner.simulator, planner.control
    episode = control.start(np.random.default_rng(1))
    structure = planner.structure(episode)
    plan = control.sample(episode, np.random.default_rng(2), 1)[0].double()
    params = planner.true_params(episode).double()
    weights = torch.randn(len(episode.x), 3, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    window, rest_window = (w.double() if w is not None else None for w in episode.window(model.scene.history))

    def end(plan: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
        shapes, quats = control.shape_path(episode, plan[None], model.scene.history)
        final = rollout_plans(simulator, structure, window, rest_window, shapes, quats, params)
        return (final[0] * weights).sum()

    analytic, numeric = directional_check(lambda p: end(p, params), plan, eps=1e-4)
    assert analytic != 0 and analytic == pytest.approx(numeric, rel=2e-2)
    if env_name == "ricegrip":  # the physical parameters too (system identification differentiates them)
        analytic, numeric = directional_check(lambda q: end(plan, q), params, eps=1e-4)
        assert analytic != 0 and analytic == pytest.approx(numeric, rel=2e-2)


def test_identification_reads_the_simulated_steps_as_training_reads_a_rollout(simulated_data):
    model = tiny_model("ricegrip", simulated_data).eval()
    planner = short_planner(model, "ricegrip", PlanSettings(id_iterations=3, id_lr=0.2))
    planner.control = control = GripControl(env_config("ricegrip", frames=8), grips=1)
    episode = control.start(np.random.default_rng(1))
    control.execute_steps(episode, control.sample(episode, np.random.default_rng(2), 1)[0], control.steps_left(episode))
    stacked = {name: np.stack(getattr(episode, field)) for name, field in FIELDS.items()}
    rollout = Rollout(
        material=episode.material, instance=np.zeros(len(episode.x), np.int64), clusters=episode.clusters, **stacked
    )
    h, dt = model.scene.history, model.scene.dt
    steps = range(h, len(episode.positions) - 1)  # training's states: from frame H
    assert len(steps) == 4
    for t in steps:
        for mine, theirs in zip(read_states(episode, t, h, dt, True), read_states(rollout, t, h, dt, True)):
            for name in ("positions", "velocities", "rest_positions", "rest_velocities", "shape_velocities"):
                torch.testing.assert_close(getattr(mine, name), getattr(theirs, name), rtol=0, atol=0)
    planner.model_steps = 0
    estimate = planner.estimate(episode, planner.structure(episode), torch.full((1, 2), 0.5), since=0)
    assert estimate.shape == (1, 2) and bool(((estimate >= 0) & (estimate <= 1)).all())
    assert planner.model_steps == 3 * len(steps)  # one batch of the executed steps per Adam step


@pytest.mark.parametrize("env_name", ["fluidshake", "ricegrip"])
def test_candidates_in_one_batch_end_where_they_end_one_by_one(simulated_data, env_name):
    model = tiny_model(env_name, simulated_data).eval()
    planner = short_planner(model, env_name, PlanSettings(batch=5))
    control = planner.control
    episode = control.start(np.random.default_rng(1))
    structure = planner.structure(episode)
    plans = control.sample(episode, np.random.default_rng(2), 5)
    params = planner.true_params(episode)
    with torch.no_grad():
        batched = planner.final_positions(episode, structure, plans, params)
        planner.settings.batch = 1
        alone = planner.final_positions(episode, structure, plans, params)
    assert not torch.equal(batched[0], batched[1])  # the plans differ, and so do their ends
    torch.testing.assert_close(batched, alone, rtol=0, atol=1e-5)


def test_a_control_run_plans_every_method_on_a_tiny_model(simulated_data, tmp_path):
    cli(
        "dpi.train",
        "env=ricegrip",
        f"paths.root_dir={tmp_path}",
        f"paths.data_dir={simulated_data}",
        f"hydra.run.dir={tmp_path / 'run'}",
        *TINY_SWEEP,
    )
    ckpt = tmp_path / "run" / "checkpoints" / "best.ckpt"
    run = tmp_path / "control"
    printed = cli(
        "dpi.control",
        "env=ricegrip",
        f"ckpt={ckpt}",
        "control.episodes=1",
        "control.grips=2",
        "control.samples=3",
        "control.iterations=1",
        "control.id_iterations=2",
        f"hydra.run.dir={run}",
    )
    result = json.loads(printed.stdout.strip().splitlines()[-1])
    methods = result["methods"]
    assert result["episodes"] == 1
    assert set(methods) == {"random", "rs", "rs_to", "rs_to_mpc", "rs_to_mpc_guess", "rs_to_id"}
    for method, entry in methods.items():
        assert entry["chamfer"] > 0 and entry["sim_steps"] == 2 * 41 - 1
        assert (entry["model_steps"] > 0) == (method != "random")
    # the closed loop re-plans after the first grip: more model steps than planning once
    assert methods["rs_to_mpc"]["model_steps"] > methods["rs_to"]["model_steps"]
    # the guess's closed loop plans exactly as rs_to_mpc does, without estimating
    assert methods["rs_to_mpc_guess"]["model_steps"] == methods["rs_to_mpc"]["model_steps"]
    estimate = methods["rs_to_id"]["params"][0]
    # the plastic threshold is fixed (no grip is below it): neither randomised nor identified
    assert set(estimate["estimate"]) == set(estimate["truth"]) == {"cluster_stiffness", "cluster_plastic_creep"}
    record = json.loads((run / "episodes.jsonl").read_text())
    # an estimate after each of the two grips; the guess's error is the middle's distance to the truth
    for name, (low, high) in env_of("ricegrip")["physical_params"].items():
        errors = record["methods"]["rs_to_id"]["identification"][name]
        assert len(errors["estimate_error"]) == 2 and all(0 <= e <= 1 for e in errors["estimate_error"])
        assert errors["guess_error"] == pytest.approx(abs((low + high) / 2 - record["truth"][name]) / (high - low))
        assert methods["rs_to_id"]["identification"][name] == errors  # one episode: its mean is itself
    assert (run / "episode_0.png").is_file()
    assert record["methods"]["rs"]["chamfer"] == methods["rs"]["chamfer"]
    wrong = cli("dpi.control", "env=fluidshake", f"ckpt={ckpt}", f"hydra.run.dir={run}", check=False)
    assert wrong.returncode == 2 and "is a ricegrip checkpoint" in wrong.stderr
    nothing = cli("dpi.control", "env=fluidfall", f"ckpt={ckpt}", f"hydra.run.dir={run}", check=False)
    assert nothing.returncode == 2 and "env=fluidfall" in nothing.stderr
    for env in ("fluidshake", "ricegrip"):  # without ckpt= the env's shipped checkpoint
        default = compose_config("control", [f"env={env}"], tmp_path).ckpt
        assert default == f"pretrained:{env}" and pretrained.resolve(default).is_file()


def test_a_mesh_fills_with_the_asked_particles_inside_it_and_starts_a_grip_episode(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    sphere = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=2, radius=3.0).export(sphere)  # any units: it is scaled
    points = fill_mesh(sphere, 300, size=0.8, floor=0.05)
    assert points.shape == (300, 3)
    centre = np.array([0.0, 0.05 + 0.4, 0.0])
    assert np.linalg.norm(points - centre, axis=1).max() < 0.4 and points[:, 1].min() > 0.05
    gaps = cKDTree(points).query(points, 2)[0][:, 1]
    assert gaps.min() > 0.5 * gaps.mean()  # evenly spread, no clumps
    control = GripControl(env_config("ricegrip", frames=4), grips=1, initial=str(sphere), fill=300, initial_size=0.8)
    episode = control.start(np.random.default_rng(0))
    np.testing.assert_allclose(episode.x - episode.x.min(0), points - points.min(0), atol=1e-12)  # the floor differs
    control.execute_steps(episode, control.sample(episode, np.random.default_rng(1), 1)[0], control.steps_left(episode))
    assert np.isfinite(episode.x).all() and len(episode.rest) == 4


def test_a_mesh_without_an_inside_is_refused_naming_the_file(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    sheet = tmp_path / "sheet.obj"
    trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]).export(sheet)
    with pytest.raises(UserError, match="sheet.obj: the mesh is not closed"):
        fill_mesh(sheet, 10, 1.0, 0.0)
    with pytest.raises(UserError, match="expected a mesh file"):
        fill_mesh(tmp_path / "ball.step", 10, 1.0, 0.0)
