"""Training data: observation histories and action-chunk targets, held in memory.

From a retimed file the targets are its ``action_chunks`` and the loss mask its
``~chunk_pad``; from a plain robot file the nominal chunks (tempo 1) are built on the fly
with :func:`egospeedup.retime.retime_chunks`, so Nominal and EgoSpeedUp share one path.
Needs numpy and h5py only; :mod:`egospeedup.policy.train` turns the arrays into tensors.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from egospeedup.episodes import episode_names, open_robot_file, read_actions
from egospeedup.errors import InputError, UsageError
from egospeedup.policy.config import OBS_INTERPS, OBS_SPACINGS  # noqa: F401 (re-exported)
from egospeedup.retime import DEFAULT_HORIZON, retime_chunks


@dataclass
class ChunkData:
    """All steps of all episodes, concatenated.

    Attributes:
        obs: (N, D) float32 low-dimensional observation per step (keys concatenated).
        history: (N, S) int64 indices into ``obs`` of the S observation steps that
            condition step i (the first step of an episode repeated at its start).
        chunks: (N, H, A) float32 action-chunk targets.
        valid: (N, H) bool, false where the chunk index ran past the episode's end.
        episode_of: (N,) int64 episode index of each step.
        actions: (N, A) float32 recorded actions (SpeedAug builds chunks from them).
        episode_last: (N,) int64 index (into the N steps) of each step's episode end.
        episode_first: (N,) int64 index (into the N steps) of each step's episode start.
        tempo: (N,) float64 tempo of the window starting at each step (a retimed file's
            ``tempo``; 1 for a plain robot file).
        episodes: episode names, in natural order.
        obs_keys, obs_dims: the observation keys used and their sizes.
        retimed: whether the targets came from ``action_chunks``.
    """

    obs: np.ndarray
    history: np.ndarray
    chunks: np.ndarray
    valid: np.ndarray
    episode_of: np.ndarray
    actions: np.ndarray
    episode_last: np.ndarray
    episode_first: np.ndarray
    tempo: np.ndarray
    episodes: list[str]
    obs_keys: list[str]
    obs_dims: list[int]
    retimed: bool

    @property
    def horizon(self) -> int:
        return self.chunks.shape[1]

    @property
    def action_dim(self) -> int:
        return self.chunks.shape[2]

    def split(self, valid_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
        """Step indices of a seeded train/validation split by episode."""
        n = len(self.episodes)
        n_val = round(valid_fraction * n) if n > 1 else 0
        n_val = min(max(n_val, 1 if valid_fraction > 0 and n > 1 else 0), n - 1)
        rng = np.random.default_rng([seed, 11])
        val_eps = set(rng.permutation(n)[:n_val].tolist())
        is_val = np.isin(self.episode_of, list(val_eps))
        return np.nonzero(~is_val)[0], np.nonzero(is_val)[0]


def history_indices(length: int, obs_steps: int) -> np.ndarray:
    """(T, S) int indices of the S observation steps that the policy sees at each step t of
    a T-step episode: ``[t - S + 1, ..., t]``, the first step repeated before the start."""
    t = np.arange(length)
    return np.stack([np.maximum(t - (obs_steps - 1 - s), 0) for s in range(obs_steps)], axis=1)


def spaced_history(
    step: np.ndarray,
    first: np.ndarray,
    tempo: np.ndarray,
    obs_steps: int,
    interp: str = "round",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Observation history at the spacing a retimed policy sees at deployment.

    A policy trained on chunks at tempo ``v`` advances about ``v`` recorded steps per
    control step when it runs, so the S observations it conditions on at run time are
    ``v`` recorded steps apart. This history takes them so in training too: for a sample
    at (global) step ``t`` of an episode starting at ``first``, history entry ``s``
    (s = 0..S-1, oldest first, k = S-1-s steps back) sits at the recorded position

        p_s = max(t - k * v, first)

    With ``v = 1`` it is :func:`history_indices` exactly. The paper keeps observation
    sampling unchanged (Sec. IV-C); this is the ``--obs-spacing tempo`` variant.

    Args:
        step: (B,) int global step index of each sample.
        first: (B,) int global index of each sample's episode start.
        tempo: (B,) float tempo of each sample (v > 0).
        obs_steps: S >= 1.
        interp: ``round`` — the nearest step, ``floor(p + 1/2)`` (i1 = i0, w = 0); ``linear`` —
            ``i0 = floor(p)``, ``i1 = min(i0 + 1, t)``, ``w = p - i0``.

    Returns:
        ``(i0, i1, w)``: (B, S) int64, (B, S) int64 and (B, S) float64; the observation of
        entry s is ``(1 - w) o[i0] + w o[i1]``.
    """
    if interp not in OBS_INTERPS:
        raise UsageError(f"obs interpolation {interp!r}: expected one of {', '.join(OBS_INTERPS)}")
    t = np.asarray(step, dtype=np.int64)[:, None]
    f0 = np.asarray(first, dtype=np.int64)[:, None]
    v = np.asarray(tempo, dtype=np.float64)[:, None]
    back = np.arange(obs_steps - 1, -1, -1, dtype=np.float64)[None, :]
    p = np.maximum(t - back * v, f0)
    if interp == "round":
        i0 = np.minimum(np.floor(p + 0.5).astype(np.int64), t)
        return i0, i0.copy(), np.zeros(i0.shape)
    i0 = np.floor(p + 1e-9).astype(np.int64)
    i1 = np.minimum(i0 + 1, t)
    w = np.where(i1 > i0, p - i0, 0.0).clip(0.0, 1.0)
    return i0, i1, w


def default_obs_keys(obs: h5py.Group) -> list[str]:
    """Every observation with one vector per step (datasets of shape (T, D) or (T,))."""
    return sorted(k for k, v in obs.items() if isinstance(v, h5py.Dataset) and v.ndim in (1, 2))


def load_chunk_data(
    path: str | Path,
    obs_keys: list[str] | None = None,
    obs_steps: int = 2,
    horizon: int | None = None,
) -> ChunkData:
    """Read a retimed or plain robot file into a :class:`ChunkData`.

    Raises:
        InputError: no episodes, a missing observation key (listing the valid ones), a
            shape that does not match the actions, NaN or infinite values.
        UsageError: obs_steps < 1 or horizon < 1.
    """
    path = Path(path)
    if obs_steps < 1:
        raise UsageError(f"obs_steps must be >= 1, got {obs_steps}")
    with open_robot_file(path) as f:
        data = f["data"]
        names = episode_names(data)
        if not names:
            raise InputError(path, "/data", "holds no episodes; nothing to train on")
        first = data[names[0]]
        retimed = "action_chunks" in first
        if retimed:
            file_h = int(first["action_chunks"].shape[1])
            if horizon is not None and horizon != file_h:
                raise UsageError(f"the file's chunks have H = {file_h}, not {horizon}")
            horizon = file_h
        horizon = horizon or DEFAULT_HORIZON
        if horizon < 1:
            raise UsageError(f"horizon must be >= 1, got {horizon}")
        if "obs" not in first:
            raise InputError(
                path, f"episode {names[0]!r}", "has no obs group; expected obs/<key> datasets"
            )
        keys = list(obs_keys) if obs_keys else default_obs_keys(first["obs"])
        if not keys:
            raise InputError(
                path, f"episode {names[0]!r}", "has no low-dimensional observations (T, D)"
            )
        obs_parts, chunk_parts, valid_parts, hist_parts, ep_parts = [], [], [], [], []
        act_parts, last_parts, first_parts, tempo_parts = [], [], [], []
        dims: list[int] | None = None
        offset = 0
        for e, name in enumerate(names):
            g = data[name]
            where = f"episode {name!r}"
            if "actions" not in g:
                raise InputError(path, where, "has no 'actions' dataset")
            actions = read_actions(f, path, name)
            T = len(actions)
            obs_g = g.get("obs")
            vecs = []
            for k in keys:
                if obs_g is None or k not in obs_g:
                    have = ", ".join(default_obs_keys(obs_g)) if obs_g is not None else "none"
                    raise InputError(
                        path, where, f"has no obs/{k}; low-dimensional keys available: {have}"
                    )
                v = np.asarray(obs_g[k][()], dtype=np.float32)
                v = v.reshape(v.shape[0], -1)
                if v.shape[0] != T:
                    raise InputError(
                        path, where, f"obs/{k} has {v.shape[0]} steps but actions have {T}"
                    )
                vecs.append(v)
            cur = [v.shape[1] for v in vecs]
            if dims is None:
                dims = cur
            elif cur != dims:
                raise InputError(
                    path,
                    where,
                    f"observation sizes {dict(zip(keys, cur))} differ from the first episode's {dict(zip(keys, dims))}",
                )
            o = np.concatenate(vecs, axis=1)
            if retimed:
                if "action_chunks" not in g:
                    raise InputError(
                        path, where, "has no 'action_chunks' although other episodes do"
                    )
                c = np.asarray(g["action_chunks"][()], dtype=np.float32)
                pad = (
                    np.asarray(g["chunk_pad"][()], dtype=bool)
                    if "chunk_pad" in g
                    else np.zeros(c.shape[:2], bool)
                )
                v = np.asarray(g["tempo"][()], dtype=np.float64) if "tempo" in g else np.ones(T)
                if v.shape != (T,):
                    raise InputError(
                        path, where, f"tempo has shape {v.shape}; expected ({T},), one per step"
                    )
                if c.shape != (T, horizon, actions.shape[1]) or pad.shape != (T, horizon):
                    raise InputError(
                        path,
                        where,
                        f"action_chunks {c.shape} / chunk_pad {pad.shape} do not match actions {actions.shape} "
                        f"and H = {horizon}; expected ({T}, {horizon}, {actions.shape[1]})",
                    )
            else:
                c, pad = retime_chunks(actions, 1.0, horizon)
                c = c.astype(np.float32)
                v = np.ones(T)
            for arr, label in ((o, "observations"), (c, "action_chunks"), (v, "tempo")):
                if not np.isfinite(arr).all():
                    t = int(np.argwhere(~np.isfinite(arr))[0][0])
                    raise InputError(
                        path, where, f"{label} contain NaN or infinite values (first at step {t})"
                    )
            hist = history_indices(T, obs_steps) + offset
            obs_parts.append(o)
            chunk_parts.append(c)
            valid_parts.append(~pad)
            hist_parts.append(hist)
            ep_parts.append(np.full(T, e, dtype=np.int64))
            act_parts.append(actions.astype(np.float32))
            last_parts.append(np.full(T, offset + T - 1, dtype=np.int64))
            first_parts.append(np.full(T, offset, dtype=np.int64))
            tempo_parts.append(v)
            offset += T
    if offset == 0:
        raise InputError(path, "", "the episodes hold no steps; nothing to train on")
    return ChunkData(
        obs=np.concatenate(obs_parts),
        history=np.concatenate(hist_parts).astype(np.int64),
        chunks=np.concatenate(chunk_parts),
        valid=np.concatenate(valid_parts),
        episode_of=np.concatenate(ep_parts),
        actions=np.concatenate(act_parts),
        episode_last=np.concatenate(last_parts),
        episode_first=np.concatenate(first_parts),
        tempo=np.concatenate(tempo_parts),
        episodes=names,
        obs_keys=keys,
        obs_dims=dims or [],
        retimed=retimed,
    )


def speed_chunks(actions, step, last, tempo, horizon: int):
    """Eq. (2) on concatenated episodes, in torch: the chunk targets of SpeedAug's draws.

    ``chunk[n, j] = a(step[n] + (j+1) v[n] - 1)``, linearly interpolated and clamped to
    ``last[n]``, the last step of row n's episode: the index walk and interpolation of
    ``retime`` (:func:`egospeedup.retime.chunk_indices`,
    :func:`egospeedup.retime.interpolate_at`) on torch tensors, so per episode exactly
    :func:`egospeedup.retime.retime_chunks` (tested).

    Args:
        actions: (N, A) float tensor, all episodes' actions concatenated.
        step, last: (B,) int64 tensors: each row's step and its episode's last step.
        tempo: (B,) float tensor, v >= 1 (or any v > 0).
        horizon: H.

    Returns:
        ``(chunks, pad)``: (B, H, A) and (B, H) bool (index past the episode end).
    """
    from egospeedup.retime import chunk_indices, interpolate_at

    s = chunk_indices(step.double(), tempo.double(), horizon)
    return interpolate_at(actions, s, last[:, None])
