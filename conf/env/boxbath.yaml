# BoxBath: a block of fluid flushes a rigid cube placed at random inside a walled bath.
name: boxbath
dt: 0.016666666666666666
frames: 151
neighbor_radius: 0.08
history: 0
roots: 8                     # the original release clusters the cube into 8 roots
objects:
  - {name: cube, material: rigid, hierarchy: true}
  - {name: fluid, material: fluid, hierarchy: false}
shapes: []                   # the bath is static: it enters as the boundary below, not as shape nodes
contact_radius: 0.0
physical_params: {}
# The bath's faces, read off the reference FleX rollouts: its fluid stays within [-0.005, 1.2] in x,
# [-0.005, 0.39] in z and above 0.01 in y, i.e. these faces and a 1 cm collision margin.
boundary: {lower: [-0.015, 0.0, -0.015], upper: [1.21, null, 0.40]}
randomization:
  cube: {side: 4, spacing: 0.05, centre_x: [0.60, 1.05], centre_z: [0.08, 0.32]}
  fluid: {block: [8, 15, 8], spacing: 0.05}
simulator:
  spacing: 0.05
  fluid_spacing: 0.045       # the fluid's rest distance: it settles denser than it was emitted, as in FleX
  corr_k: 0.03               # a little artificial pressure (none: the fluid clumps, spacing_last 0.3x FleX's)
  collision_margin: 0.01     # FleX's fluid and cube rest 1 cm above the floor
  solid_mass: 0.15           # FleX's cube floats with a quarter of it submerged: light cube particles
  iterations: 4
  viscosity: 0.02           # the cube rides the wave as far as FleX's (compare_flex: travel)
  friction: 0.0              # the wave runs along the floor and up the far wall unhindered, as FleX's
  warmup_frames: 0
original_layout:
  name: BoxBath                # the original release's env name (data_BoxBath)
  object_particles: [64, 960]
  scene_params: []
