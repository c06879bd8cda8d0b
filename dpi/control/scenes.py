"""What is controlled in each scene, as a few numbers per step or grip, and how a plan runs in the
simulator.

A plan is a tensor of control numbers; `shape_path` maps plans differentiably to the shapes' poses over
the frames still to come (as the data generator moves the shapes: one definition, in dpi.sim.scenes),
`sample` draws plans from the generator's own sampler and `execute_steps` runs a plan's first steps in
the episode's simulator.

FluidShake: one x velocity of the box per step, clipped to the range the sampler gives.
RiceGrip: per grip (x, z, yaw, gap) (dpi.sim.scenes.ricegrip.GRIP_FIELDS), `env.frames` frames each;
the fingers jump to a new grip's start pose between grips, as in the generated rollouts.

`clip` maps a plan to the nearest one the sampler could have drawn: the model learned from those
only, and trajectory optimisation off them found plans the model misjudged (docs/control.md).
`step_scale` sets how far trajectory optimisation moves each field per step (RMSprop moves every
number by about its learning rate, whatever the gradient's size).
"""

from __future__ import annotations

import numpy as np
import torch
from omegaconf import DictConfig

from dpi.clustering import kmeans
from dpi.control.episode import Episode
from dpi.errors import ConfigError, UserError
from dpi.materials import Material
from dpi.sim.mesh import fill_mesh
from dpi.sim.scenes import fluidshake, ricegrip
from dpi.sim.scenes.common import solver_params


class ShakeControl:
    """FluidShake: move the box along x for `window` frames, from frame `start_frame` of a simulated
    rollout. A plan: (T,) velocities, T = the frames left."""

    name = "fluidshake"
    physical_params: tuple[str, ...] = ()
    step_scale = 1.0  # one field: the learning rate is in m/s

    def __init__(self, env: DictConfig, window: int, start_frame: int, backend: str = "numba"):
        if window < 1 or start_frame < 1:
            raise ConfigError(f"control.window, control.start_frame: expected >= 1, got {window}, {start_frame}")
        self.env, self.window, self.start_frame, self.backend = env, int(window), int(start_frame), backend
        self.dt = float(env.dt)
        self.speed = self._sampler_speed()

    def _sampler_speed(self, draws: int = 64) -> float:
        """The largest box speed over many of the generator's random walks: the data's range."""
        rng = np.random.default_rng(12345)
        r = self.env.randomization
        speeds = [
            np.abs(fluidshake.box_velocities(self.env, rng, rng.uniform(*r.centre_x), int(self.env.frames))).max()
            for _ in range(draws)
        ]
        return float(max(speeds))

    def start(self, rng: np.random.Generator) -> Episode:
        """A fresh fluid block, simulated under a random walk of the box up to `start_frame`."""
        setup = fluidshake.set_up(self.env, rng, 1.0)
        episode = Episode(
            fluidshake.solver(self.env, setup, 1.0, self.backend),
            setup.x,
            np.zeros_like(setup.x),
            setup.half_extents,
            np.full(len(setup.x), Material.FLUID, np.int8),
            np.full(len(setup.x), -1, np.int32),
            setup.attrs,
            plastic=False,
            setup=setup,
        )
        episode.record_shapes(setup.walls(setup.centre_x))
        velocities = fluidshake.box_velocities(self.env, rng, setup.centre_x, self.start_frame)
        self._run(episode, torch.from_numpy(velocities))
        episode.start_frame = self.start_frame
        return episode

    def box_x(self, episode: Episode) -> float:
        return float(episode.shape_positions[-1][0, 0] - episode.setup.offsets[0, 0])

    def box_velocity(self, episode: Episode) -> float:
        if len(episode.shape_positions) < 2:
            return 0.0
        return float(episode.shape_positions[-1][0, 0] - episode.shape_positions[-2][0, 0]) / self.dt

    def steps_left(self, episode: Episode) -> int:
        return self.window - episode.frame

    def sample(self, episode: Episode, rng: np.random.Generator, count: int) -> torch.Tensor:
        """Random walks of the box from where it is and how it moves. Shapes: -> (count, T)."""
        x0, v0, steps = self.box_x(episode), self.box_velocity(episode), self.steps_left(episode)
        plans = [fluidshake.box_velocities(self.env, rng, x0, steps, v0) for _ in range(count)]
        return self.clip(torch.from_numpy(np.stack(plans)))

    def clip(self, plans: torch.Tensor) -> torch.Tensor:
        return plans.clamp(-self.speed, self.speed)

    def shape_path(self, episode: Episode, plans: torch.Tensor, history: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The walls' poses at frames t-H .. t + T under each plan; differentiable in the plans.

        Shapes: plans (K, T) -> positions (K, H + 1 + T, 5, 3), quats (K, H + 1 + T, 5, 4)."""
        past_positions, past_quats = episode.shape_window(history)
        x0 = torch.tensor(self.box_x(episode), dtype=plans.dtype)
        future = episode.setup.wall_positions(fluidshake.box_path(x0.expand(len(plans)), plans, self.dt)[:, 1:])
        positions = torch.cat([past_positions.to(plans.dtype).expand(len(plans), -1, -1, -1), future], 1)
        quats = torch.from_numpy(fluidshake.WALL_QUATS).to(plans.dtype).expand(*positions.shape[:3], 4)
        return positions, quats

    def execute_steps(self, episode: Episode, plan: torch.Tensor, steps: int) -> torch.Tensor:
        """Run the first `steps` steps of a plan (T,) in the simulator; -> the rest of the plan."""
        self._run(episode, plan.detach()[:steps].double())
        return plan.detach()[steps:]

    def _run(self, episode: Episode, velocities: torch.Tensor) -> None:
        x0 = torch.tensor(self.box_x(episode), dtype=torch.float64)
        path = fluidshake.box_path(x0, velocities.double(), self.dt).numpy()
        for k in range(len(velocities)):
            episode.step(episode.setup.walls(path[k]), episode.setup.walls(path[k + 1]))

    def replan_points(self, every: int) -> list[int]:
        """Episode frames after which MPC re-plans."""
        return list(range(every, self.window, every))


class GripControl:
    """RiceGrip: `grips` consecutive grips of a fresh cuboid. A plan: (G, 4) grips, G = the grips left."""

    name = "ricegrip"

    def __init__(
        self,
        env: DictConfig,
        grips: int,
        initial: str | None = None,
        fill: int = 768,
        initial_size: float = 0.9,
        backend: str = "numba",
    ):
        if grips < 1:
            raise ConfigError(f"control.grips: expected >= 1, got {grips}")
        self.env, self.grips, self.backend = env, int(grips), backend
        self.object = None  # the particles of control.initial's mesh, the same for every episode
        if initial is not None:
            self.object = fill_mesh(initial, int(fill), float(initial_size), solver_params(env, 1.0).margin)
        self.dt = float(env.dt)
        self.frames = int(env.frames)  # per grip
        self.physical_params = tuple(env.physical_params)  # those the model reads (the threshold is fixed)
        r = env.randomization
        self.reach = float(r.grip_offset[1])
        self.gap = (float(r.grip_gap[0]), float(r.grip_gap[1]))
        # x, z: the learning rate is in metres over the grip disk's diameter; the gap's step is the
        # same share of its own range (a third as wide: the fingers touch or miss within it); the yaw
        # follows x, z (clip)
        self.step_scale = torch.tensor([1.0, 1.0, 1.0, (self.gap[1] - self.gap[0]) / (2 * self.reach)])

    def start(self, rng: np.random.Generator) -> Episode:
        """A fresh cuboid (or the mesh's object) with random physical parameters, at rest."""
        if self.object is None:
            setup = ricegrip.set_up(self.env, rng, 1.0)
        else:
            setup = ricegrip.set_up_object(self.env, rng, self.object)
        return Episode(
            ricegrip.solver(self.env, setup, 1.0, self.backend),
            setup.x,
            np.zeros_like(setup.x),
            ricegrip.shape_half_extents(self.env, {}, 2),
            np.full(len(setup.x), Material.PLASTIC, np.int8),
            kmeans(setup.x.astype(np.float32), int(self.env.roots)).astype(np.int32),  # as the generator
            dict(setup.params),
            plastic=True,
            setup=setup,
        )

    @property
    def total_frames(self) -> int:
        """Steps of the whole episode: the first grip starts at the current frame, later ones jump in."""
        return self.grips * self.frames - 1

    def grips_done(self, episode: Episode) -> int:
        return (episode.frame + 1) // self.frames

    def steps_left(self, episode: Episode) -> int:
        return self.total_frames - episode.frame

    def sample(self, episode: Episode, rng: np.random.Generator, count: int) -> torch.Tensor:
        """Shapes: -> (count, G, 4) grips from the generator's sampler."""
        left = self.grips - self.grips_done(episode)
        plans = [[ricegrip.sample_grip(self.env, rng) for _ in range(left)] for _ in range(count)]
        return torch.from_numpy(np.asarray(plans))

    def clip(self, plans: torch.Tensor) -> torch.Tensor:
        """The sampler's grips: the point within reach, the gap in range, the fingers closing across
        the line from the origin to the point (yaw = atan2(x, z), as ricegrip.sample_grip)."""
        x, z, _, gap = plans.unbind(-1)
        norm = torch.sqrt(x * x + z * z).clamp(min=1e-9)
        shrink = (self.reach / norm).clamp(max=1.0)
        x, z = x * shrink, z * shrink
        return torch.stack([x, z, torch.atan2(x, z), gap.clamp(*self.gap)], -1)

    def shape_path(self, episode: Episode, plans: torch.Tensor, history: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The fingers' poses at frames t-H .. t + T under each plan; differentiable in the plans.

        Shapes: plans (K, G, 4) -> positions (K, H + 1 + T, 2, 3), quats (K, H + 1 + T, 2, 4)."""
        positions, quats = ricegrip.finger_path(self.env, plans, self.frames)
        k = len(plans)
        if not episode.shape_positions:  # the first grip starts now: no past poses
            return (
                torch.cat([positions[:, :1].expand(-1, history, -1, -1), positions], 1),
                torch.cat([quats[:, :1].expand(-1, history, -1, -1), quats], 1),
            )
        past_positions, past_quats = episode.shape_window(history)
        return (
            torch.cat([past_positions.to(plans.dtype).expand(k, -1, -1, -1), positions], 1),
            torch.cat([past_quats.to(plans.dtype).expand(k, -1, -1, -1), quats], 1),
        )

    def execute_steps(self, episode: Episode, plan: torch.Tensor, steps: int) -> torch.Tensor:
        """Run the grips of a plan (G, 4) that the next `steps` steps hold; -> the grips left."""
        done = self.grips_done(episode)
        grips = (episode.frame + steps + 1) // self.frames - done
        self._run(episode, plan, grips)
        return plan.detach()[grips:]

    def _run(self, episode: Episode, plan: torch.Tensor, grips: int) -> None:
        centres, quats = (
            a.numpy() for a in ricegrip.finger_path(self.env, plan.detach()[:grips].double(), self.frames)
        )
        boxes = [ricegrip.finger_boxes(self.env, c, q) for c, q in zip(centres, quats)]
        for g in range(grips):
            grip = boxes[g * self.frames : (g + 1) * self.frames]
            if not episode.shape_positions:
                episode.record_shapes(grip[0])  # the first grip starts from the current frame
            else:
                episode.step(grip[0], grip[0])  # the fingers jump to the grip's start (as the generator)
            for a, b in zip(grip[:-1], grip[1:]):
                episode.step(a, b)

    def replan_points(self, every: int) -> list[int]:
        """Episode frames after which MPC re-plans: after every `every` grips."""
        return [g * self.frames - 1 for g in range(every, self.grips, every)]


def control_for(env: DictConfig, cfg: DictConfig):
    """The control of the env's scene, from the `control` config block (conf/control_env/<env>.yaml)."""
    if env.name == "fluidshake":
        return ShakeControl(env, int(cfg.window), int(cfg.start_frame))
    if env.name == "ricegrip":
        return GripControl(
            env, int(cfg.grips), cfg.get("initial"), int(cfg.get("fill", 768)), float(cfg.get("initial_size", 0.9))
        )
    raise UserError(f"env={env.name}: nothing to control (no kinematic shape); control runs fluidshake or ricegrip")
