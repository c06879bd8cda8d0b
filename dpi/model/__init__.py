"""DPI-Net (`dpinet`), its propagation stages, motion heads and baselines. Nothing is re-exported here,
so a module of the package that imports a sibling (`from dpi.model import fused`) runs no other."""
