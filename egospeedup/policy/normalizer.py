"""Min-max normalisation to [-1, 1] per dimension; statistics fitted on the training split
and saved inside the checkpoint."""

from __future__ import annotations

import torch

MIN_SPAN = 0.05
"""Smallest range a dimension is scaled by (in its own units: m, rad, ...). A dimension
that barely varies in the demonstrations (a wrist joint held at -pi/2, a quaternion
component of a resting block) would otherwise have its millimetre noise blown up to the
whole [-1, 1] range, and any larger deviation in closed loop far outside it."""
OBS_CLIP = 1.5
"""Normalised observations are clipped to [-OBS_CLIP, OBS_CLIP], in training and at
inference: a closed-loop state outside the demonstrations (a block tilted 15 degrees by a
finger, whose quaternion x was ~0 in every demonstration) then reads as "beyond the
demonstrated range" instead of a value 50x outside it that the network extrapolates
wildly (measured: the arm flailed at every grasp before this clip)."""


class MinMax:
    """``y = 2 (x - c) / s`` with centre ``c = (lo + hi) / 2`` and scale
    ``s = max(hi - lo, MIN_SPAN)``: the training range maps onto [-1, 1]."""

    def __init__(self, lo: torch.Tensor, hi: torch.Tensor) -> None:
        self.lo = lo.float()
        self.hi = hi.float()
        self.scale = torch.clamp(self.hi - self.lo, min=MIN_SPAN)
        self.center = 0.5 * (self.lo + self.hi)

    @classmethod
    def fit(cls, x: torch.Tensor) -> MinMax:
        flat = x.reshape(-1, x.shape[-1])
        return cls(flat.min(dim=0).values, flat.max(dim=0).values)

    def to(self, device: torch.device) -> MinMax:
        return MinMax(self.lo.to(device), self.hi.to(device))

    def encode(self, x: torch.Tensor, clip: float | None = None) -> torch.Tensor:
        """``2 (x - c) / s``, clipped to [-clip, clip] when ``clip`` is given."""
        y = 2.0 * (x - self.center) / self.scale
        return y if not clip else y.clamp(-clip, clip)

    def decode(self, y: torch.Tensor) -> torch.Tensor:
        return 0.5 * y * self.scale + self.center

    def state(self) -> dict[str, torch.Tensor]:
        return {"lo": self.lo.cpu(), "hi": self.hi.cpu()}

    @classmethod
    def from_state(cls, s: dict[str, torch.Tensor]) -> MinMax:
        return cls(s["lo"], s["hi"])
