# Every particle keeps its velocity: the floor every learned model must beat. Nothing to train.
_target_: dpi.model.baselines.ConstantVelocity
_partial_: true
name: constant_velocity
hierarchy: false
roots: 0
hierarchy_all: false
relations: radius
max_particles: null
