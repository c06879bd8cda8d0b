"""Per-dimension normalisation of what the model reads and predicts, from the train statistics.

`acceleration` is the change of velocity over one frame (m/s), as `dpi/io/stats.py` computes it.
"""
from __future__ import annotations

import torch
from torch import nn

QUANTITIES = ("position", "velocity", "acceleration", "rest_position", "rest_velocity", "rest_acceleration")


class Normalizer(nn.Module):
    """Buffers `<quantity>_mean` and `<quantity>_std` (3,), saved with the model."""

    def __init__(self, stats: dict[str, dict], velocity_noise: float = 0.0):
        super().__init__()
        self.names = [q for q in QUANTITIES if q in stats]
        for name in self.names:
            std = torch.tensor(stats[name]["std"], dtype=torch.float32)
            if name.endswith(("velocity", "acceleration")) and velocity_noise > 0:
                # Targets of noisy inputs spread wider: fold the noise into their scale (as GNS does).
                # A velocity change from a noisy v_t to the true v_t+1 carries it twice (v_t and p_t).
                spread = velocity_noise * (2.0 if name.endswith("acceleration") else 1.0)
                std = torch.sqrt(std**2 + spread**2)
            self.register_buffer(f"{name}_mean", torch.tensor(stats[name]["mean"], dtype=torch.float32))
            self.register_buffer(f"{name}_std", std)

    def normalize(self, name: str, values: torch.Tensor) -> torch.Tensor:
        return (values - getattr(self, f"{name}_mean")) / getattr(self, f"{name}_std")

    def denormalize(self, name: str, values: torch.Tensor) -> torch.Tensor:
        return values * getattr(self, f"{name}_std") + getattr(self, f"{name}_mean")

    def scale(self, name: str, values: torch.Tensor) -> torch.Tensor:
        """Divide by the std only (for differences, which have no mean)."""
        return values / getattr(self, f"{name}_std")
