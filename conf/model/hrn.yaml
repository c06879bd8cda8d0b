# HRN-style (Mrowca et al. 2018): a hierarchy for every object, a static within-object graph from the
# first frame, dynamic relations between objects, one motion predictor for all materials.
defaults:
  - dpi
  - _self_
name: hrn
hierarchy_all: true
relations: static
heads: unified
