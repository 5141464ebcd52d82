"""AutoSpeed (Hu, Qiu, Zhao et al., ECCV 2026): a per-sample tempo selected in training by
the flow error, with a ratio head that learns it.

The family's code: :mod:`.model` (the maths: candidates, DCT resampling, selection,
schedule, ratio head), :mod:`.objective` (its training objective in the one training
loop), and here its hooks (:class:`AutoSpeed`): the targets are windows of
``ceil(H * v_max)`` future actions from each step (the last repeated past the episode
end), which the objective resamples to every candidate tempo; the tempo profile is the
ratio head's tempo at every recorded step, written when training ends.
"""

from __future__ import annotations

import numpy as np
import torch

from egospeedup.errors import UsageError
from egospeedup.methods.chunks import FromActions, chunks_at
from egospeedup.policy.targets import Targets


class _Windows(FromActions):
    """The windows of future actions of one split (normalised per batch)."""

    def __init__(self, data, idx, base, act_n, device, window: int) -> None:
        super().__init__(data, idx, base, act_n, device)
        self.window = window

    def windows(self, rows: torch.Tensor) -> torch.Tensor:
        """(B, N, A) normalised windows of future actions from each row's step."""
        ones = torch.ones(len(rows), dtype=torch.float64, device=rows.device)
        return self.chunks(rows, ones, self.window)[0]

    def draw(self, rows, generator):
        raise NotImplementedError("AutoSpeed's objective resamples windows (windows())")


class AutoSpeed(Targets):
    """AutoSpeed's windows and objective (module docstring); ``cfg.autospeed`` is the
    candidate range."""

    name = "autospeed"
    selected_by = "--autospeed"

    def _window(self, data) -> int:
        from egospeedup.methods.autospeed.model import window_length

        return window_length(data.horizon, max(self.cfg.autospeed))

    def check_data(self, data, path) -> None:
        if data.retimed:
            raise UsageError(
                f"--autospeed builds its own targets from the actions; give the plain robot "
                f"file, not the retimed {path}"
            )

    def fit_targets(self, data, idx, base):
        w, _ = chunks_at(data, idx, 1.0, self._window(data))
        targets = w - base
        return targets, np.ones(targets.shape[:2], dtype=bool)

    def attach(self, data, idx, base, act_n, device):
        return _Windows(data, idx, base, act_n, device, self._window(data))

    def objective(self):
        from egospeedup.methods.autospeed.objective import AutoSpeedObjective

        return AutoSpeedObjective
