# DPI-Net with one motion predictor for all materials (no rigid head: rigid particles move freely).
defaults:
  - dpi
  - _self_
name: dpi_unified
heads: unified
