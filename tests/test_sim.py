import numpy as np
import pytest
from scipy.spatial import ConvexHull, cKDTree

from dpi.errors import ConfigError
from dpi.io.flex import import_rollout, rollout_dirs
from dpi.scene import Scene
from dpi.sim import kernels, reference
from dpi.sim.replay import replay
from dpi.sim.scenes import SCENES, shape_extents_of
from dpi.sim.scenes.common import solver_params
from dpi.sim.solver import Boxes, ShapeGroups, Solver, SolverParams
from tests.helpers import compose_config, needs_reference, reference_dir


def mixed_scene(backend):
    """Fluid, a rigid cube, a soft body of two overlapping plastic clusters, a box sweeping in."""
    s = 0.05
    rng = np.random.default_rng(0)
    axis = np.arange(6) * s + s / 2
    fluid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3) + rng.normal(0, 0.003, (216, 3))
    cube = np.stack(np.meshgrid(*(np.arange(3) * s,) * 3, indexing="ij"), -1).reshape(-1, 3) + [0.3, 0.35, 0.1]
    soft = np.stack(np.meshgrid(*(np.arange(4) * s,) * 3, indexing="ij"), -1).reshape(-1, 3) + [0.1, 0.5, 0.1]
    x = np.concatenate([cube, fluid, soft])
    is_fluid = np.r_[np.zeros(27, bool), np.ones(216, bool), np.zeros(64, bool)]
    body = np.r_[np.zeros(27, int), np.ones(216, int), np.full(64, 2)]
    groups = ShapeGroups()
    groups.add(np.arange(27), x, 1.0, rigid=True)
    groups.add(np.arange(243, 275), x, 0.5, rigid=False, threshold=1e-4, creep=0.2)
    groups.add(np.arange(260, 307), x, 0.5, rigid=False, threshold=1e-4, creep=0.2)
    solver = Solver(
        SolverParams(spacing=s, cohesion=0.1, solid_mass=0.5),
        is_fluid,
        body,
        groups,
        lower=(0, 0, 0),
        upper=(0.6, np.nan, 0.4),
        backend=backend,
    )
    return solver, x


def test_cell_grid_pairs_equal_the_kdtree_pairs():
    rng = np.random.default_rng(3)
    clump = rng.normal(0.0, 0.05, (600, 3))
    far = rng.uniform(-40.0, 40.0, (20, 3))  # a few particles far away: a sparse grid
    for points in (clump, np.concatenate([clump, far]), clump[:1]):
        got = kernels.neighbors(points, 0.04)
        want = reference.neighbors(points, 0.04)
        np.testing.assert_array_equal(got[0], want[0])
        for i in range(len(points)):
            assert sorted(got[1][got[0][i] : got[0][i + 1]]) == list(want[1][want[0][i] : want[0][i + 1]])


def test_numba_and_numpy_steps_agree_over_ten_substeps():
    boxes = [
        Boxes(np.array([[0.45, 0.1, 0.2]]), np.array([[0, np.sin(a), 0, np.cos(a)]]), np.array([[0.05, 0.1, 0.1]]))
        for a in np.linspace(0.1, 0.2, 6)
    ]
    for b in boxes:
        b.centres = b.centres - [0.02 * len(boxes), 0, 0]
    out = {}
    for backend in ("numba", "numpy"):
        solver, x = mixed_scene(backend)
        v = np.zeros_like(x)
        for frame in range(5):  # 2 substeps each
            x, v = solver.step(x, v, boxes[frame], boxes[frame + 1])
        out[backend] = (x, v, solver.groups.rest.copy())
    for a, b in zip(out["numba"], out["numpy"]):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)
    assert np.abs(out["numba"][0] - mixed_scene("numba")[1]).max() > 0.01  # it did move


def densities(positions, simulator):
    """rho / rho0 of each particle, with the scene's rest density."""
    params = SolverParams(spacing=float(simulator.spacing), fluid_spacing=simulator.get("fluid_spacing"))
    solver = Solver(params, np.ones(len(positions), bool), np.zeros(len(positions)))
    h = solver.params.kernel_radius
    start, index = reference.neighbors(positions.astype(float), h)
    receiver = np.repeat(np.arange(len(positions)), np.diff(start))
    d2 = ((positions[receiver] - positions[index]) ** 2).sum(1)
    rho = reference.poly6(0.0, h) + np.bincount(receiver, reference.poly6(d2, h), minlength=len(positions))
    return rho / solver.rho0


@pytest.fixture(scope="module")
def rollouts():
    out = {}
    for env in ("fluidfall", "boxbath", "fluidshake", "ricegrip"):
        cfg = compose_config("train", [f"env={env}"])
        out[env] = (cfg.env, SCENES[env].simulate_rollout(cfg.env, np.random.default_rng(7), 1.0, "numba"))
    return out


def test_rigid_cube_stays_rigid_to_float_precision(rollouts):
    _, rollout = rollouts["boxbath"]
    cube = rollout.positions[:, :64].astype(np.float64)
    rest = cube[0] - cube[0].mean(0)
    for frame in cube:
        centred = frame - frame.mean(0)
        u, _, vt = np.linalg.svd(rest.T @ centred)
        rotation = (u @ vt).T
        residual = np.abs(rest @ rotation.T - centred).max()
        assert residual < 1e-5
    assert np.abs(cube[-1] - cube[0]).max() > 0.05  # the fluid did push it


@pytest.mark.parametrize("env", ["fluidfall", "boxbath", "ricegrip"])
def test_nothing_passes_through_the_floor_or_walls(env, rollouts):
    """Particles keep one collision distance (half the spacing) from the faces; none gets closer to a
    face than that by more than the collision distance, i.e. none crosses the face."""
    cfg, rollout = rollouts[env]
    for axis, (low, high) in enumerate(zip(cfg.boundary.lower, cfg.boundary.upper)):
        if low is not None:
            assert rollout.positions[..., axis].min() > low
        if high is not None:
            assert rollout.positions[..., axis].max() < high
    assert np.isfinite(rollout.positions).all()


def test_fluid_density_stays_bounded_after_settling(rollouts):
    cfg, rollout = rollouts["boxbath"]
    fluid = rollout.material == 0
    for frame in (100, 150):
        assert densities(rollout.positions[frame][fluid], cfg.simulator).max() < 1.1


@pytest.mark.parametrize("env", ["fluidfall", "boxbath", "fluidshake"])
def test_fluid_particles_do_not_clump(env, rollouts):
    """Where the fluid is under-dense (surfaces, corners) the density constraint does not push; the
    artificial pressure must keep particles from sliding onto each other (FluidShake's corners did)."""
    cfg, rollout = rollouts[env]
    fluid = rollout.positions[-1][rollout.material == 0]
    nearest = cKDTree(fluid).query(fluid, 2)[0][:, 1]
    rest = float(cfg.simulator.get("fluid_spacing") or cfg.simulator.spacing)
    assert (nearest < 0.1 * rest).mean() < 0.03


def test_energy_does_not_grow_without_input(rollouts):
    cfg, rollout = rollouts["fluidfall"]
    p = rollout.positions.astype(np.float64)
    v = np.gradient(p, float(cfg.dt), axis=0)
    energy = 0.5 * (v**2).sum((1, 2)) + 9.8 * p[..., 1].sum(1)
    # velocities here are finite differences of stored positions: allow their noise, 0.1% of the start
    assert (np.diff(energy) < 1e-3 * energy[0]).all()
    assert energy[-1] < 0.9 * energy[0]


def submerged_cube_height(solid_mass: float, frames: int = 90) -> tuple[float, float]:
    """A 3 x 3 x 3 rigid cube let go in the middle of a pool: its start and final mean height."""
    s = 0.05
    axis = np.arange(8) * s + 0.01
    fluid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    cube = np.stack(np.meshgrid(*(np.arange(3) * s,) * 3, indexing="ij"), -1).reshape(-1, 3) + [0.135, 0.11, 0.135]
    fluid = fluid[np.abs(fluid[:, None] - cube[None]).max(2).min(1) > 0.03]  # the cube's place
    x = np.concatenate([cube, fluid])
    is_fluid = np.r_[np.zeros(len(cube), bool), np.ones(len(fluid), bool)]
    groups = ShapeGroups()
    groups.add(np.arange(len(cube)), x, 1.0, rigid=True)
    params = SolverParams(
        spacing=s, fluid_spacing=0.045, corr_k=0.03, collision_margin=0.01, friction=0.0, solid_mass=solid_mass
    )
    solver = Solver(params, is_fluid, is_fluid.astype(int), groups, lower=(0, 0, 0), upper=(0.4, np.nan, 0.4))
    start, v = x[: len(cube), 1].mean(), np.zeros_like(x)
    for _ in range(frames):
        x, v = solver.step(x, v, Boxes.none(), Boxes.none())
    return float(start), float(x[: len(cube), 1].mean())


def test_the_fluid_floats_a_light_body_and_a_heavy_one_sinks():
    """Solids take the reaction of the fluid's density corrections, by their inverse mass: buoyancy."""
    start, light = submerged_cube_height(0.15)
    _, heavy = submerged_cube_height(3.0)
    assert light > start + 0.05  # rose to the surface
    assert heavy < start - 0.05  # sank towards the floor


def test_damping_gives_a_terminal_speed():
    params = SolverParams(damping=20.0)
    solver = Solver(params, np.ones(1, bool), np.zeros(1, np.int64), backend="numpy")
    x, v = np.array([[0.0, 100.0, 0.0]]), np.zeros((1, 3))
    for _ in range(120):  # 2 s, ten time constants
        x, v = solver.step(x, v, Boxes.none(), Boxes.none())
    dt = params.dt / params.substeps
    decay = np.exp(-params.damping * dt)
    terminal = params.gravity * dt * decay / (1 - decay)  # the fixed point of v = (v + g dt) decay
    np.testing.assert_allclose(v[0], [0.0, terminal, 0.0], rtol=1e-6, atol=1e-12)
    assert 0.9 < terminal / (params.gravity / params.damping) < 1.0  # g / damping as dt -> 0


def test_the_grip_leaves_a_dent(rollouts):
    cfg, rollout = rollouts["ricegrip"]
    angle, offset = rollout.attrs["grip_angle"], rollout.attrs["grip_offset"]
    across = np.array([np.sin(angle), 0.0, -np.cos(angle)])  # the fingers close along this direction
    along = np.array([np.cos(angle), 0.0, np.sin(angle)])  # ... through the grip point offset * along

    def width(frame):
        """The object's extent between the fingers, within a finger's half width of their line."""
        p = rollout.positions[frame]
        return np.ptp(p[np.abs((p - offset * along) @ along) < 0.15] @ across)

    fingers = rollout.shape_positions
    gap = np.linalg.norm(fingers[:, 0] - fingers[:, 1], axis=1)
    closest, last = int(gap.argmin()), rollout.num_frames - 1
    assert gap[last] > gap[closest] + 0.3  # the fingers reopened
    assert width(last) < width(0) - 0.1
    assert np.abs(rollout.rest_positions[last] - rollout.rest_positions[0]).max() > 0.02


def test_a_squeezed_plastic_body_keeps_its_volume(rollouts):
    """Plastic creep keeps each cluster's volume: the gripped cuboid bulges instead of shrinking (with
    creep towards the squeezed shape alone, its hull lost 13% by the end of this grip)."""
    _, rollout = rollouts["ricegrip"]
    volumes = np.array([ConvexHull(frame).volume for frame in rollout.positions])
    assert volumes.min() > 0.95 * volumes[0]


def test_the_same_seed_gives_the_same_rollout():
    cfg = compose_config("train", ["env=fluidshake"])
    a = SCENES["fluidshake"].simulate_rollout(cfg.env, np.random.default_rng(3), 1.0, "numba")
    b = SCENES["fluidshake"].simulate_rollout(cfg.env, np.random.default_rng(3), 1.0, "numba")
    for name, value in a.arrays().items():
        np.testing.assert_array_equal(value, getattr(b, name))


@needs_reference
@pytest.mark.parametrize("env", ["ricegrip", "boxbath"])
def test_a_replay_runs_the_recorded_scenario(env):
    cfg = compose_config("train", [f"env={env}"])
    scene = Scene.from_config(cfg.env)
    source = reference_dir() / f"data_{cfg.env.original_layout.name}" / "valid"
    recorded = import_rollout(cfg.env, scene, rollout_dirs(source)[0], shape_extents_of(env))
    ours = replay(cfg.env, recorded)
    assert ours.positions.shape == recorded.positions.shape
    np.testing.assert_allclose(ours.positions[0], recorded.positions[0], atol=1e-6)
    assert np.isfinite(ours.positions).all() and ours.positions[-1, :, 1].min() > 0.0  # above the floor
    moved = np.abs(ours.positions[-1] - ours.positions[0]).max()
    assert moved > 0.01  # the recorded fingers or the fluid's fall moved it
    if env == "ricegrip":  # the fingers left a dent in the plastic body: its rest shape changed
        assert np.abs(ours.rest_positions[-1] - ours.rest_positions[0]).max() > 0.01


def test_a_massless_solid_is_refused_naming_its_key():
    cfg = compose_config("train", ["env=boxbath", "env.simulator.solid_mass=0"])
    with pytest.raises(ConfigError, match=r"^env\.simulator\.solid_mass: expected a positive mass"):
        solver_params(cfg.env, 1.0)


# Settings at and past their configured ranges; each scene runs 30 frames and must stay finite and
# inside the container's floor.
EXTREMES = [
    ("ricegrip", ["env.randomization.cluster_stiffness=[0.0,0.0]"]),
    ("ricegrip", ["env.randomization.cluster_stiffness=[1.0,1.0]"]),
    ("ricegrip", ["env.randomization.cluster_plastic_threshold=[0.0,0.0]"]),
    ("ricegrip", ["env.randomization.cluster_plastic_creep=[1.0,1.0]"]),
    ("fluidfall", ["env.simulator.viscosity=0.0"]),
    ("fluidfall", ["env.simulator.viscosity=2.0"]),  # 10x
    ("boxbath", ["env.dt=0.008333333333333333"]),  # dt halved
    ("boxbath", ["env.dt=0.03333333333333333"]),  # dt doubled
    ("boxbath", ["env.randomization.fluid.spacing=0.025"]),  # fluid started at half its spacing: overlapping
    ("fluidshake", ["env.randomization.shake_noise=[-3.0,3.0]"]),  # the box outruns a spacing per substep
]


@pytest.mark.parametrize("env, overrides", EXTREMES, ids=[" ".join(o) for _, o in EXTREMES])
def test_settings_at_and_past_their_ranges_give_finite_states(env, overrides):
    cfg = compose_config("train", [f"env={env}", "env.frames=30", *overrides])
    rollout = SCENES[env].simulate_rollout(cfg.env, np.random.default_rng(3), 1.0, "numba")
    assert np.isfinite(rollout.positions).all()
    assert rollout.positions[..., 1].min() > -0.05  # nothing fell through the floor
    if env == "fluidshake":
        speed = np.abs(np.diff(rollout.shape_positions[:, 0, 0])) / cfg.env.dt
        assert speed.max() > 0.05 / (cfg.env.dt / 2)  # faster than one spacing per substep
