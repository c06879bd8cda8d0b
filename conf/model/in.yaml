# Interaction network (Battaglia et al. 2016): the complete graph, one propagation step, no hierarchy.
defaults:
  - dpi
  - _self_
name: in
hierarchy: false
propagation_steps: 1
relations: complete
max_particles: 400           # N^2 relations: FluidFall (189 particles) fits, the other scenes do not
