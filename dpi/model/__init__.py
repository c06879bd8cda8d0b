"""DPI-Net, its propagation stages, motion heads and baselines."""

from dpi.model.baselines import ConstantVelocity
from dpi.model.dpinet import DPINet
from dpi.model.propagation import PropagationStage

__all__ = ["ConstantVelocity", "DPINet", "PropagationStage"]
