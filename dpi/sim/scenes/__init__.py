"""The paper's four scenes: sampling and scripted kinematic shapes. Each module's `simulate_rollout(env,
rng, scale, backend)` returns one Rollout; `scale` multiplies the particles per side."""
from dpi.sim.scenes import boxbath, fluidfall, fluidshake, ricegrip

SCENES = {"fluidfall": fluidfall, "boxbath": boxbath, "fluidshake": fluidshake, "ricegrip": ricegrip}
