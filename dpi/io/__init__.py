"""Rollout files (format version 1 of DESIGN.md) and import of the original DPI-Net layout."""
from dpi.io.rollouts import FORMAT_VERSION, Rollout, RolloutFile, RolloutSet, RolloutWriter, split_paths, write_rollouts

__all__ = ["FORMAT_VERSION", "Rollout", "RolloutFile", "RolloutSet", "RolloutWriter", "split_paths", "write_rollouts"]
