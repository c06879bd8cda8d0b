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
# The bath's faces, read off the reference FleX rollouts (particles stay within 5 mm of them).
physical_params: {}
boundary: {lower: [0.0, 0.0, 0.0], upper: [1.25, null, 0.39]}
randomization:
  cube: {side: 4, spacing: 0.05, centre_x: [0.60, 1.05], centre_z: [0.08, 0.32]}
  fluid: {block: [8, 15, 8], spacing: 0.05}
simulator:
  spacing: 0.05
  fluid_spacing: 0.04        # the fluid's rest distance: it settles denser than it was emitted, as in FleX
  iterations: 4
  viscosity: 0.01
  friction: 0.1
  warmup_frames: 0
original_layout:
  name: BoxBath                # the original release's env name (data_BoxBath)
  object_particles: [64, 960]
  scene_params: []
