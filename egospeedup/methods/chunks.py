"""The file's own chunks: the targets of every method that trains on a (retimed) file,
and the pieces the families that build chunks from the actions share.

Nominal, Global 2x/4x, EgoSpeedUp and its variants, and DemoSpeedup differ only in how
their training file is made (``egospeedup retime``: a factor, a tempo table, labels;
:class:`egospeedup.methods.Retime`); in training they share :class:`FileChunks`. The
targets are the file's ``action_chunks`` (Eq. 2 at the file's tempo) or, for a plain
robot file, the nominal chunks built on loading (:mod:`egospeedup.policy.dataset`), minus
the chunk base; the mask is ``~chunk_pad``. The tempo profile is the file's per-step
``tempo``.

A family that builds its chunks from the recorded actions (SpeedAug, AutoSpeed) fits
its normaliser on :func:`chunks_at` and keeps the actions on the device with
:class:`FromActions`; one whose targets are fixed returns :class:`FixedTargets`.
"""

from __future__ import annotations

import numpy as np
import torch

from egospeedup.policy.dataset import speed_chunks
from egospeedup.policy.targets import Targets


def chunks_at(data, idx: np.ndarray, tempo: float, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (2) at one ``tempo`` for the samples ``idx`` of ``data`` (a ChunkData), from its
    recorded actions: ``(chunks, pad)``, (N, horizon, A) and (N, horizon) bool (index past
    the episode end); :func:`egospeedup.policy.dataset.speed_chunks` on NumPy arrays."""
    c, pad = speed_chunks(
        torch.from_numpy(data.actions),
        torch.from_numpy(idx.astype(np.int64)),
        torch.from_numpy(data.episode_last[idx]),
        torch.full((len(idx),), float(tempo), dtype=torch.float64),
        horizon,
    )
    return c.numpy(), pad.numpy()


class FixedTargets:
    """The fixed targets of one split, normalised once (a :class:`TargetSource`)."""

    def __init__(self, chunks: torch.Tensor, valid: torch.Tensor) -> None:
        self.chunks, self.valid = chunks, valid

    def draw(self, rows, generator):
        return self.chunks[rows], self.valid[rows], None


class FromActions:
    """One split's recorded actions on the device, for chunks built per batch: the
    actions (N, A), each sample's step and episode end, its chunk base, the normaliser."""

    def __init__(self, data, idx: np.ndarray, base: np.ndarray, act_n, device) -> None:
        self.act_n = act_n
        self.actions = torch.from_numpy(data.actions).to(device)
        self.step = torch.from_numpy(idx.astype(np.int64)).to(device)
        self.last = torch.from_numpy(data.episode_last[idx]).to(device)
        self.base = torch.from_numpy(base).to(device)

    def chunks(self, rows: torch.Tensor, tempo: torch.Tensor, horizon: int):
        """``(chunks, pad)`` of ``rows`` at a tempo per row: Eq. (2), normalised, relative."""
        c, pad = speed_chunks(self.actions, self.step[rows], self.last[rows], tempo, horizon)
        return self.act_n.encode(c - self.base[rows]), pad


class FileChunks(Targets):
    """The training file's chunks (module docstring)."""

    name = "chunks"

    def fit_targets(self, data, idx, base):
        return data.chunks[idx] - base, data.valid[idx]

    def attach(self, data, idx, base, act_n, device):
        targets = data.chunks[idx] - base
        chunks = act_n.encode(torch.from_numpy(targets).to(device))
        return FixedTargets(chunks, torch.from_numpy(data.valid[idx]).to(device))

    def tempo_profile(self, data) -> dict | None:
        """The per-step ``tempo`` of a retimed file (None: a plain robot file, tempo 1)."""
        if not data.retimed:
            return None
        return {"demos": {n: data.tempo[data.episode_of == i] for i, n in enumerate(data.episodes)}}
