"""Rollout files (format version 1, docs/format.md), statistics, and the original DPI-Net (FleX) layout."""

from dpi.io.rollouts import FORMAT_VERSION, Rollout, RolloutFile, RolloutSet, RolloutWriter, split_paths, write_rollouts

__all__ = ["FORMAT_VERSION", "Rollout", "RolloutFile", "RolloutSet", "RolloutWriter", "split_paths", "write_rollouts"]
