"""Min-max normalisation to [-1, 1] per dimension; statistics fitted on the training split
and saved inside the checkpoint."""

from __future__ import annotations

import torch


class MinMax:
    """``y = 2 (x - lo) / (hi - lo) - 1``; dimensions with ``hi == lo`` map to 0."""

    def __init__(self, lo: torch.Tensor, hi: torch.Tensor) -> None:
        self.lo = lo.float()
        self.hi = hi.float()
        span = self.hi - self.lo
        self.scale = torch.where(span > 1e-8, span, torch.ones_like(span))

    @classmethod
    def fit(cls, x: torch.Tensor) -> MinMax:
        flat = x.reshape(-1, x.shape[-1])
        return cls(flat.min(dim=0).values, flat.max(dim=0).values)

    def to(self, device: torch.device) -> MinMax:
        return MinMax(self.lo.to(device), self.hi.to(device))

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        return 2.0 * (x - self.lo) / self.scale - 1.0

    def decode(self, y: torch.Tensor) -> torch.Tensor:
        return (y + 1.0) * 0.5 * self.scale + self.lo

    def state(self) -> dict[str, torch.Tensor]:
        return {"lo": self.lo.cpu(), "hi": self.hi.cpu()}

    @classmethod
    def from_state(cls, s: dict[str, torch.Tensor]) -> MinMax:
        return cls(s["lo"], s["hi"])
