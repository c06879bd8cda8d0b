# FluidFall: two viscous drops fall, collide and merge (paper Sec. 5, appendix "Data Generation").
name: fluidfall
dt: 0.016666666666666666     # seconds per frame (1/60)
frames: 121                  # frames per rollout
neighbor_radius: 0.08        # metres; leaf relations within this distance
history: 0                   # past velocities on top of the current one
roots: 0                     # roots per hierarchical object (none here)
objects:
  - {name: small_drop, material: fluid, hierarchy: false}
  - {name: large_drop, material: fluid, hierarchy: false}
shapes: []                   # no kinematic boxes
contact_radius: 0.0          # shape-particle relations within this distance of a box surface
# Static container faces (metres): the floor at y = 0; null means open.
physical_params: {}             # sampled per rollout and fed to the model: name -> [low, high]
boundary: {lower: [null, 0.0, null], upper: [null, null, null]}
# Sampling ranges. The release gives none for the drops; these are the paper's particle counts and the
# ranges read off the reference FleX rollouts' first frames.
randomization:
  small_drop: {cube: 4, centre_low: [0.20, 0.0, 0.10], centre_high: [0.30, 0.0, 0.25]}
  large_drop: {cube: 5, centre_low: [0.28, 0.0, 0.15], centre_high: [0.33, 0.0, 0.25]}
  # Centre heights: in every FleX rollout one drop starts low and the other high (either one), so
  # the second lands on the first's puddle (compare_flex: the puddle's height and spread).
  heights: {low: [0.17, 0.22], high: [0.60, 0.70]}
  spacing: 0.03              # metres between particles of a drop when emitted (FleX's frame 0: 0.0303)
# Simulator settings (dpi.generate): FleX-like position-based fluids. FleX's drops fall at a nearly
# constant 0.45-0.6 m/s (read off the reference rollouts), so its scene damps velocities: damping 20/s
# gives a terminal speed of 0.45 m/s (g / 20 less the substeps' discretisation). With these settings
# every FluidFall figure of benchmarks/compare_flex.py (replay) is within 25% of FleX.
simulator:
  spacing: 0.0275            # contact distance between particles
  iterations: 8              # the second drop stays a layer on the first (compare_flex: spread_y)
  fluid_spacing: 0.031       # the fluid's rest distance (density): FleX's neighbour counts and spacing
  viscosity: 0.2             # XSPH: the paper's drops are viscous
  cohesion: 0.0
  damping: 20.0              # 1/s
  friction: 1.0              # the drops stick where they land (FleX's centre-of-mass travel)
  collision_margin: 0.01     # FleX's lowest particles sit on the floor
  warmup_frames: 2           # simulated before frame 0, so frame 0 already moves; more expand the drops
# How the original per-frame layout stores this scene (for dpi.io.import_dpinet).
original_layout:
  name: FluidFall                # the original release's env name (data_FluidFall)
  object_particles: [64, 125]  # per object, in order; null = the remaining particles
  scene_params: []
