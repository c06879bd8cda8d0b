# DPI-Net without the hierarchy: leaf relations only.
defaults:
  - dpi
  - _self_
name: dpi_nohier
hierarchy: false
