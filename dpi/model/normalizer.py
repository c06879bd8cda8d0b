"""Per-dimension normalisation of what the model reads and predicts, from the train statistics.

`acceleration` is the change of velocity over one frame (m/s), as `dpi/io/stats.py` computes it.

Motion (velocities and accelerations) is scaled `per_axis` (each axis by its own std, as the paper) or
`isotropic` (all axes by the root mean square of the three): per axis, a scene whose motion is small
along one axis (FluidShake's thin z) weighs that axis's errors, in metres, many times over the others.
"""

from __future__ import annotations

import torch
from torch import nn

from dpi.errors import ConfigError

QUANTITIES = ("position", "velocity", "acceleration", "rest_position", "rest_velocity", "rest_acceleration")
MOTION_SCALES = ("per_axis", "isotropic")


class Normalizer(nn.Module):
    """Buffers `<quantity>_mean` and `<quantity>_std` (3,), saved with the model."""

    def __init__(self, stats: dict[str, dict], velocity_noise: float = 0.0, motion_scale: str = "per_axis"):
        super().__init__()
        if motion_scale not in MOTION_SCALES:
            raise ConfigError(f"model.motion_scale: expected one of {', '.join(MOTION_SCALES)}, got {motion_scale!r}")
        self.names = [q for q in QUANTITIES if q in stats]
        for name in self.names:
            std = torch.tensor(stats[name]["std"], dtype=torch.float32)
            motion = name.endswith(("velocity", "acceleration"))
            if motion and velocity_noise > 0:
                # Targets of noisy inputs spread wider: fold the noise into their scale (as GNS does).
                # A velocity change from a noisy v_t to the true v_t+1 carries it twice (v_t and p_t).
                spread = velocity_noise * (2.0 if name.endswith("acceleration") else 1.0)
                std = torch.sqrt(std**2 + spread**2)
            if motion and motion_scale == "isotropic":
                std = std.square().mean().sqrt().expand(3).clone()
            self.register_buffer(f"{name}_mean", torch.tensor(stats[name]["mean"], dtype=torch.float32))
            self.register_buffer(f"{name}_std", std)

    def normalize(self, name: str, values: torch.Tensor) -> torch.Tensor:
        return (values - getattr(self, f"{name}_mean")) / getattr(self, f"{name}_std")

    def denormalize(self, name: str, values: torch.Tensor) -> torch.Tensor:
        return values * getattr(self, f"{name}_std") + getattr(self, f"{name}_mean")

    def scale(self, name: str, values: torch.Tensor) -> torch.Tensor:
        """Divide by the std only (for differences, which have no mean)."""
        return values / getattr(self, f"{name}_std")
