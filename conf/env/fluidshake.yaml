# FluidShake: a block of fluid in a 5-wall box that moves along x.
name: fluidshake
dt: 0.016666666666666666
frames: 301
neighbor_radius: 0.08
history: 0
roots: 0
objects:
  - {name: fluid, material: fluid, hierarchy: false}
shapes: [floor, left, right, back, front]
# A wall relates to particles closer than this to its surface; with the 0.025 m walls it equals the
# original rule (within 0.1 m of the wall's centre plane).
contact_radius: 0.0875
physical_params: {}
# The floor's top face is also a static plane (the box moves along x only): particles read their
# distance to it directly, which keeps learned rollouts out of the floor.
boundary: {lower: [null, 0.025, null], upper: [null, null, null]}
box: {height: 1.0, border: 0.025, depth: 0.2}   # metres; the box's x width is sampled per rollout
container: true              # the shapes hold the particles: a long rollout stays in their box (dpi/bench/physical.py)
randomization:
  dim_x: [10, 11]            # particles, inclusive
  dim_y: [15, 19]
  dim_z: 3
  spacing: 0.05             # FleX emits the block at its rest spacing (compare_flex: spacing_first)
  centre_x: [-0.2, 0.2]
  extra_width: [0.0, 0.3]    # box width = dim_x * spacing + U(extra_width)
  # Box velocity per frame: v += U(shake_noise) - shake_spring * x.
  shake_noise: [-0.15, 0.15]
  shake_spring: 0.1
simulator:
  spacing: 0.05              # particles keep half this from the walls
  fluid_spacing: 0.046       # FleX's spacing and neighbour counts (compare_flex)
  corr_k: 0.05               # a little artificial pressure: without it particles clump in the corners (pairs at 0 m)
  iterations: 4
  viscosity: 0.01
  friction: 0.05
  warmup_frames: 0
original_layout:
  name: FluidShake                # the original release's env name (data_FluidShake)
  object_particles: [null]
  scene_params: [x, y, z, dim_x, dim_y, dim_z, box_width, box_depth]
