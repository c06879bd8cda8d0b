"""The paper's four scenes: sampling and scripted kinematic shapes.

Each module's `simulate_rollout(env, rng, scale, backend)` returns one Rollout; `scale` multiplies the
particles per side. A scene with kinematic shapes also has `shape_half_extents(env, params, num_shapes)`:
its shapes' sizes, which FleX's files do not store."""

from dpi.sim.scenes import boxbath, fluidfall, fluidshake, ricegrip

SCENES = {"fluidfall": fluidfall, "boxbath": boxbath, "fluidshake": fluidshake, "ricegrip": ricegrip}


def shape_extents_of(env_name: str):
    """The scene's rule for its shapes' sizes (dpi.io.flex.ShapeExtents), or None for a scene without shapes."""
    return getattr(SCENES[env_name], "shape_half_extents", None) if env_name in SCENES else None
