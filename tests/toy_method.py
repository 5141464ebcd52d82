"""A toy method with targets of its own, written as a family module of
``egospeedup/methods/`` would be: every chunk at one tempo ``TEMPO``, built in training
from the recorded actions (Global 1.5x without a retimed file). docs/layout.md ("Adding a
method") walks through it; ``test_toy_method.py`` registers it, trains it a few steps
and evaluates it."""

from __future__ import annotations

import numpy as np
import torch

from egospeedup.errors import UsageError
from egospeedup.methods import Method, Train
from egospeedup.methods.chunks import FixedTargets, chunks_at
from egospeedup.policy.targets import Targets

TEMPO = 1.5


class OneTempo(Targets):
    """Eq. (2) at ``TEMPO`` on the plain robot file's actions."""

    name = "one_tempo"

    def check_data(self, data, path) -> None:
        if data.retimed:
            raise UsageError(
                f"--targets one_tempo builds its chunks; give the plain file, not {path}"
            )

    def fit_targets(self, data, idx, base):
        chunks, pad = chunks_at(data, idx, TEMPO, data.horizon)
        return chunks - base, ~pad

    def attach(self, data, idx, base, act_n, device):
        targets, valid = self.fit_targets(data, idx, base)
        encoded = act_n.encode(torch.from_numpy(targets).to(device))
        return FixedTargets(encoded, torch.from_numpy(valid).to(device))

    def tempo_profile(self, data):
        return {"demos": {n: np.full(np.sum(data.episode_of == i), TEMPO)
                          for i, n in enumerate(data.episodes)}}  # fmt: skip


METHOD = Method(
    "one_tempo",
    "One tempo 1.5x",
    "beyond",
    "every chunk at 1.5x, built in training (a toy method)",
    data="robot",
    fit=Train(targets="one_tempo"),
)
