# DPI-Net (Li et al. 2019): the paper's sizes.
_target_: dpi.model.dpinet.DPINet
_partial_: true              # the task adds env and statistics
name: dpi
hierarchy: true              # roots for the objects the env marks as hierarchical
roots: ${env.roots}          # roots per hierarchical object (the paper's ablation varies it)
features: relative           # relative (translation invariant) or original (absolute, as the paper)
propagation_steps: 2         # L of the LeafToLeaf and RootToRoot stages
particle_hidden: 200
relation_hidden: 300
effect: 200
heads: material              # material: a motion predictor per material; unified: one for all
motion_scale: per_axis       # velocities scaled per axis (the paper) or isotropic (one scale for all axes)
target: velocity             # what the predictors output: velocity (the paper) or acceleration (added to v_t)
velocity_clip: null          # clamp normalised input velocities to +- this many standard deviations
impl: fast                   # fast, or reference: the direct per-relation computation (same outputs, the speed baseline)
precision: float32           # float32, or bf16: the propagation stages under bfloat16 autocast (faster on AMX CPUs and GPUs)
layer_norm: false            # LayerNorm in the encoders and node updates (GNS-style; not the paper)
contain: false               # predicted particles moved back out of the container's walls and static faces (not the paper)
face_range: null             # metres: distances to the static faces also read out to this range (null: the neighbour radius only)
relations: radius            # particle relations: radius (rebuilt each step), complete, static (HRN)
hierarchy_all: false         # roots for every object, not only those the env marks
max_particles: null          # refuse larger scenes (for the complete graph)
