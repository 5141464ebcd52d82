"""SpeedAug-prior: every sample's chunk at a tempo drawn from U[lo, hi], no speed input.

Each batch draws ``v ~ U[lo, hi]`` per sample (from the run's generator) and builds its
chunk by Eq. (2) at that tempo from the recorded actions
(:func:`egospeedup.policy.dataset.speed_chunks`, linear interpolation), held within the
chunk; the policy is not told ``v``. The action normaliser is fitted over the chunks at
both ends of the range. With ``--obs-spacing tempo`` the history is spaced by the draw.
"""

from __future__ import annotations

import numpy as np
import torch

from egospeedup.errors import UsageError
from egospeedup.methods.chunks import FromActions, chunks_at
from egospeedup.policy.targets import Targets


class _Drawn(FromActions):
    """Chunks built per batch at a drawn tempo."""

    def __init__(self, data, idx, base, act_n, device, tempo_range) -> None:
        super().__init__(data, idx, base, act_n, device)
        self.horizon, self.range = data.horizon, tempo_range

    def draw(self, rows, generator):
        lo, hi = self.range
        u = torch.rand(len(rows), generator=generator, device=rows.device, dtype=torch.float64)
        v = lo + (hi - lo) * u
        chunks, pad = self.chunks(rows, v, self.horizon)
        return chunks, ~pad, v


class SpeedAug(Targets):
    """SpeedAug-prior's drawn tempo (module docstring); ``cfg.speed_aug`` is the range."""

    name = "speedaug"
    draws_tempo = True
    selected_by = "--speed-aug"

    @property
    def range(self) -> tuple[float, float]:
        lo, hi = self.cfg.speed_aug
        return float(lo), float(hi)

    def check_data(self, data, path) -> None:
        if data.retimed:
            raise UsageError(
                f"--speed-aug builds its own chunks from the actions; give the plain robot "
                f"file, not the retimed {path}"
            )

    def fit_targets(self, data, idx, base):
        parts = [chunks_at(data, idx, v, data.horizon) for v in self.cfg.speed_aug]
        return np.concatenate([c - base for c, _ in parts]), np.concatenate([~p for _, p in parts])

    def attach(self, data, idx, base, act_n, device):
        return _Drawn(data, idx, base, act_n, device, tuple(self.cfg.speed_aug))

    def tempo_profile(self, data) -> dict:
        return {"range": self.range}
