# RiceGrip: two box fingers grip an elasto-plastic cuboid and reopen; the dent persists.
name: ricegrip
dt: 0.016666666666666666
frames: 41                   # frames per grip (randomization.grips_per_object grips per rollout)
neighbor_radius: 0.08
history: 3                   # the original model sees 3 past velocities of rest and actual positions
roots: 30
objects:
  - {name: rice, material: plastic, hierarchy: true}
shapes: [finger_0, finger_1]
# A finger relates to particles closer than this to its surface; with 0.15 m half-width fingers it is
# the original rule (within 0.3 m of the finger's axis in the horizontal plane).
contact_radius: 0.15
# Sampled per rollout and fed to the model, scaled by their ranges: name -> [low, high]. The plastic
# threshold is not among them: every grip strains the clusters far past any threshold in FleX's range
# (1e-5 to 5e-4), so it moves a grip's end by under 1e-4 m (docs/simulator.md) and cannot be identified.
physical_params:
  cluster_stiffness: [0.3, 0.7]
  cluster_plastic_creep: [0.1, 0.3]
boundary: {lower: [null, 0.0, null], upper: [null, null, null]}
finger: {half_extents: [0.15, 0.8, 0.15], height: 0.6, rest_distance: 1.8}
randomization:
  dims: [8, 10]              # cuboid sides in particles (x, y, z each)
  spacing: 0.1
  jitter: 0.35               # lattice points moved by up to this fraction of the spacing per axis: FleX samples
                             # a mesh, its nearest neighbours 0.07-0.10 m apart (compare_flex: spacing, neighbours)
  cluster_stiffness: [0.3, 0.7]
  cluster_plastic_threshold: [2.55e-4, 2.55e-4]  # fixed at the middle of FleX's range (see physical_params)
  cluster_plastic_creep: [0.1, 0.3]
  grip_offset: [0.0, 0.5]    # metres from the origin in the horizontal plane, at a uniform angle
  grip_gap: [0.7, 1.0]       # finger distance at the closest point
  grip_rate: 5.0             # the fingers follow sin(grip_rate * t)
  grips_per_object: 1         # consecutive grips of one object per rollout (frames each; the release: 3)
simulator:
  spacing: 0.1               # cuboid particle spacing (sides of 8-10 particles, 0.1 m apart)
  iterations: 8              # stiff enough clusters that the cuboid does not sag (FleX comparison)
  viscosity: 0.0
  friction: 0.3
  damping: 20.0              # 1/s: FleX's cuboid stops once the fingers let go (centre-of-mass travel)
  collision_margin: 0.075     # FleX keeps the cuboid ~0.07 m off the fingers (compare_flex: finger contacts)
  warmup_frames: 0
  cluster_spacing: 2         # shape-matching clusters centred every 2 particles, overlapping
  cluster_radius: 2.5        # ... gathering particles within 2.5 spacings of their centre
original_layout:
  name: RiceGrip                # the original release's env name (data_RiceGrip)
  object_particles: [null]
  # the file stores the plastic threshold times 1000
  scene_params: [x, y, z, cluster_stiffness, cluster_plastic_threshold_x1000, cluster_plastic_creep]
