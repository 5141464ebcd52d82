"""Tempo-based action retiming, Eq. (2) of the paper, and the streaming file writer.

The pure functions come first: given one episode's actions (T, A) and a per-step tempo
(T,), build the retimed action chunks (T, H, A). :func:`retime_file` applies them to a
whole HDF5 file, episode by episode. This is the one implementation of the retiming
formula in the project: training's nominal chunks (tempo 1) use it too.
"""

from __future__ import annotations

import csv
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from egospeedup.atomic import atomic_output, check_output_path, copy_file
from egospeedup.errors import UsageError
from egospeedup.phases import read_phase_table
from egospeedup.provenance import file_record, run_record, to_json
from egospeedup.tempo import ramped_step_tempo

DEFAULT_HORIZON = 16

# Index slack when deciding that a chunk index ran past the last action: interpolation
# indices such as t + (j+1)*1.1 - 1 carry rounding error of order 1e-15 * T.
_PAD_EPS = 1e-9


def _is_torch(x) -> bool:
    return type(x).__module__.startswith("torch")


def chunk_indices(start, tempo, horizon: int):
    """Eq. (2)'s fractional source indices for windows starting at ``start``:
    ``idx[n, j] = start[n] + (j+1) * v[n] - 1``, ``j = 0..H-1``.

    The one implementation of the index walk of Eq. (2): ``retime`` calls it on an
    episode's steps (:func:`retime_indices`), training (SpeedAug's draws,
    :func:`egospeedup.policy.dataset.speed_chunks`) on a batch of rows as torch tensors;
    the same float64 operations in the same order either way.

    Args:
        start: (N,) float64 window starts (a NumPy array or a torch tensor).
        tempo: (N,) float64 tempo of each window, ``v > 0`` (the same kind).
        horizon: H >= 1.

    Returns:
        (N, H) float64 indices (not yet clamped), of the inputs' kind.
    """
    if _is_torch(start):
        import torch

        j1 = torch.arange(1, horizon + 1, dtype=torch.float64, device=start.device)
    else:
        j1 = np.arange(1, horizon + 1, dtype=np.float64)
    return start[:, None] + j1[None, :] * tempo[:, None] - 1.0


def retime_indices(tempo: ArrayLike, horizon: int) -> NDArray[np.float64]:
    """Fractional source indices of Eq. (2): ``idx[t, j] = t + (j+1) * v[t] - 1``.

    Args:
        tempo: (T,) tempo factor of the window starting at each step, ``v >= 1``.
        horizon: H, the number of actions per chunk (>= 1).

    Returns:
        (T, H) float64 indices into the episode's actions (not yet clamped).
    """
    v = np.asarray(tempo, dtype=np.float64)
    return chunk_indices(np.arange(v.shape[0], dtype=np.float64), v, horizon)


WINDOWS: tuple[str, ...] = ("start", "integrated")
"""``retime --window``: ``start`` (Eq. 2 with Eq. 7, the paper's: the whole chunk at the
tempo of the step it starts at) or ``integrated`` (:func:`integrated_indices`)."""


def integrated_indices(tempo: ArrayLike, horizon: int) -> NDArray[np.float64]:
    """Chunk indices with each entry at the tempo of the step it falls in.

    Eq. (2) takes the whole window at the tempo of its start step ``t`` (Eq. 7), so a
    window that starts in a fast phase runs fast through the next one. Here the position
    is integrated entry by entry through the per-step tempo:

        tau_0 = t,   tau_{j+1} = tau_j + v[floor(tau_j)],   idx[t, j] = tau_{j+1} - 1

    (``v`` past the last step is the last step's), the path ``eval --replay`` follows one
    control step at a time. Within one phase (constant ``v``) it is Eq. (2) exactly:
    ``tau_{j+1} = t + (j+1) v``.

    Args:
        tempo: (T,) per-step tempo, ``v > 0``.
        horizon: H >= 1.

    Returns:
        (T, H) float64 indices into the episode's actions (not yet clamped).
    """
    v = np.asarray(tempo, dtype=np.float64)
    T = v.shape[0]
    tau = np.arange(T, dtype=np.float64)
    out = np.empty((T, horizon), dtype=np.float64)
    for j in range(horizon):
        k = np.minimum(np.floor(tau + 1e-9).astype(np.int64), T - 1)
        tau = tau + v[k]
        out[:, j] = tau - 1.0
    return out


def demospeedup_indices(
    precise: ArrayLike, horizon: int, precise_step: int = 2, casual_step: int = 4
) -> NDArray[np.float64]:
    """Integer source indices of DemoSpeedup's target walk (Guo et al. 2025, ALOHA code).

    For the window starting at step t, with labels read at ``t + i`` (precise past the
    episode end): start at ``i = -1``, where the original reads a padded, precise label;
    then, until H indices are taken: if ``label(t+i)`` is precise, ``i += precise_step``;
    else if ``label(t+i) .. label(t+i+casual_step-1)`` are all casual, ``i += casual_step``;
    else ``i`` jumps to the next precise step after ``t+i``; append ``t+i``. With every
    label precise this is Eq. (2) at v = precise_step; fully casual windows take offsets
    1, 5, 9, 13 (casual_step 4).

    Args:
        precise: (T,) bool, True where the step is labelled precise.
        horizon: H >= 1.
        precise_step, casual_step: the walk's steps (the original's 2 and 4), >= 1.

    Returns:
        (T, H) float64 indices (integers, not yet clamped; past ``T - 1`` means padding).
    """
    lab = np.asarray(precise, dtype=bool)
    T = lab.shape[0]
    # next_precise[k]: the first precise step >= k (T and beyond count as precise);
    # casual_run[k]: how many casual steps start at k
    next_precise = np.full(T + 1, T, dtype=np.int64)
    casual_run = np.zeros(T + 1, dtype=np.int64)
    for k in range(T - 1, -1, -1):
        next_precise[k] = k if lab[k] else next_precise[k + 1]
        casual_run[k] = 0 if lab[k] else casual_run[k + 1] + 1
    out = np.empty((T, horizon), dtype=np.float64)
    for t in range(T):
        p, first = t - 1, True  # p = t + i
        for j in range(horizon):
            if first or p >= T or lab[p]:
                p += precise_step
            elif casual_run[p] >= casual_step:
                p += casual_step
            else:
                p = int(next_precise[p + 1])
            first = False
            out[t, j] = p
    return out


def interpolate_actions(
    actions: ArrayLike, indices: ArrayLike
) -> tuple[NDArray[np.floating], NDArray[np.bool_]]:
    """Actions at fractional indices by linear interpolation, clamped at the episode end.

    ``a(s) = (1 - f) a[floor(s)] + f a[floor(s) + 1]`` with ``f = s - floor(s)``; indices
    past ``T - 1`` take the last action and are flagged in the pad mask.

    Args:
        actions: (T, A) actions of one episode.
        indices: (...,) fractional indices, >= 0.

    Returns:
        ``(values, pad)``: values (..., A) in the actions' floating dtype (float64 for
        integer actions), and pad (...,) bool, true where the index ran past ``T - 1``.
    """
    a = np.asarray(actions)
    if not np.issubdtype(a.dtype, np.floating):
        a = a.astype(np.float64)
    last = a.shape[0] - 1
    return interpolate_at(a, np.asarray(indices, dtype=np.float64), last)


def interpolate_at(actions, s, last):
    """``a(s)`` of Eq. (2) by linear interpolation with each index clamped to ``last``:
    ``(1 - f) a[floor(s)] + f a[floor(s) + 1]``, ``f = s - floor(s)``, and the pad mask
    ``s > last``. The one interpolation of Eq. (2), for NumPy arrays and torch tensors
    alike (:func:`interpolate_actions` for one episode; training's SpeedAug draws over
    concatenated episodes, ``last`` then per row).

    Args:
        actions: (N, A) floating actions.
        s: (...,) float64 indices >= 0, of the same kind.
        last: the last valid index: an int, or an integer array broadcastable to ``s``.

    Returns:
        ``(values, pad)``: (..., A) in the actions' dtype, and (...,) bool.
    """
    if _is_torch(s):
        import torch

        lastf = last.double() if torch.is_tensor(last) else float(last)
        pad = s > lastf + _PAD_EPS
        s = torch.clamp(torch.minimum(s, torch.as_tensor(lastf, dtype=s.dtype)), min=0.0)
        i0 = s.floor().long()
        i1 = torch.minimum(i0 + 1, torch.as_tensor(last, device=i0.device))
        frac = (s - i0).to(actions.dtype)[..., None]
    else:
        pad = s > last + _PAD_EPS
        s = np.clip(s, 0.0, np.asarray(last, dtype=np.float64))
        i0 = np.floor(s).astype(np.int64)
        frac = (s - i0).astype(actions.dtype)[..., None]
        i1 = np.minimum(i0 + 1, last)
    return actions[i0] * (1 - frac) + actions[i1] * frac, pad


def retime_chunks(
    actions: ArrayLike, tempo: ArrayLike, horizon: int
) -> tuple[NDArray[np.floating], NDArray[np.bool_]]:
    """Retimed action chunks of one episode, Eq. (2) with Eq. (7)'s per-window tempo.

    ``chunks[t, j] = a(t + (j+1) v[t] - 1)`` for ``j = 0..H-1``, linearly interpolated,
    clamped to the last action. With ``v = 1`` this is the original chunk of Eq. (1),
    ``[a_t, ..., a_{t+H-1}]``.

    Args:
        actions: (T, A) actions of one episode.
        tempo: (T,) tempo of the window starting at each step (or a scalar for all).
        horizon: H >= 1.

    Returns:
        ``(chunks, pad)``: chunks (T, H, A) and pad (T, H) bool.
    """
    a = np.asarray(actions)
    v = np.broadcast_to(np.asarray(tempo, dtype=np.float64), (a.shape[0],))
    return interpolate_actions(a, retime_indices(v, horizon))


def padded_entries(length: int, tempo: ArrayLike, horizon: int) -> int:
    """How many of an episode's T x H chunk entries of Eq. (2) run past its last action.

    Entry (t, j) is valid iff ``t + (j+1) v[t] - 1 <= T - 1``, i.e. ``j + 1 <= (T - t) / v``,
    so window t keeps ``min(H, floor((T - t) / v[t]))`` entries; computed in O(T), without
    building the chunks (so an absurd horizon can be refused before any work).

    Args:
        length: T, the episode's steps.
        tempo: (T,) tempo per window (or a scalar).
        horizon: H.
    """
    v = np.broadcast_to(np.asarray(tempo, dtype=np.float64), (length,))
    room = (length - np.arange(length)) / v
    kept = np.minimum(horizon, np.floor(room + _PAD_EPS))
    return int(length * horizon - kept.sum())


MAX_PADDED = 0.9
"""retime refuses a horizon/tempo for which more than this share of all chunk entries
would be padding (the chunks would teach little but 'stay at the last action')."""
WARN_PADDED = 0.5
"""... and warns above this share."""


# --------------------------------------------------------------------------------------
# The streaming file writer
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RetimeSummary:
    """What :func:`retime_file` wrote."""

    path: Path
    method: str
    horizon: int
    episodes: int
    steps: int
    mean_tempo: float
    """Mean per-step tempo over all steps."""
    padded_fraction: float
    """Fraction of chunk entries whose index ran past the episode's last action."""
    padded_episodes: tuple[tuple[str, int, float], ...] = ()
    """(name, steps, padded share) of every episode more than :data:`WARN_PADDED` of whose
    chunk entries are padding (an episode too short for the horizon at its tempo)."""

    @property
    def warnings(self) -> list[str]:
        """Lines for stderr: more than :data:`WARN_PADDED` of all entries, or of some
        episode's, are padding."""
        out = []
        if self.padded_fraction > WARN_PADDED:
            out.append(
                f"warning: {100 * self.padded_fraction:.0f}% of the chunk entries of "
                f"{self.path} are padding (H={self.horizon}, mean tempo "
                f"{self.mean_tempo:.2f}); a smaller --horizon or tempo keeps more of the "
                "demonstrations"
            )
        if self.padded_episodes:
            few = ", ".join(
                f"{n} ({t} steps, {100 * f:.0f}%)" for n, t, f in self.padded_episodes[:5]
            )
            more = len(self.padded_episodes) - 5
            out.append(
                f"warning: {len(self.padded_episodes)} episode(s) of {self.path} are mostly "
                f"padding at H={self.horizon}: {few}{f' and {more} more' if more > 0 else ''}; "
                "their chunks repeat the last action"
            )
        return out

    @property
    def warning(self) -> str | None:
        """The warnings as one text (None without any)."""
        return "\n".join(self.warnings) or None


def retime_file(
    robot_path: str | Path,
    out_path: str | Path,
    *,
    tempo_path: str | Path | None = None,
    factor: float | None = None,
    labels_path: str | Path | None = None,
    horizon: int = DEFAULT_HORIZON,
    robot_phases_path: str | Path | None = None,
    precise_factor: int = 2,
    casual_factor: int = 4,
    link: bool = False,
    window: str = "start",
    ramp: float = 0.0,
    progress: bool = False,
) -> RetimeSummary:
    """Retime every episode of a robot file and write the result to ``out_path``.

    The output holds the input exactly (a byte copy: datasets keep their chunking and
    compression; attributes, including ``phase_boundaries``, are kept) plus, per episode, ``action_chunks`` (T, H, A),
    ``tempo`` (T,) and ``chunk_pad`` (T, H) bool. ``/data`` records the method, horizon,
    source and tempo table. Episodes are processed one at a time, so memory does not grow
    with the dataset. Retiming an already retimed file replaces its chunks (the space of
    the old ones is not reclaimed; ``h5repack`` does that). Exactly one of ``tempo_path``
    (EgoSpeedUp, per phase), ``factor`` (Global F x) or ``labels_path`` (DemoSpeedup's
    precise/casual labels, :func:`demospeedup_indices` with ``precise_factor`` and
    ``casual_factor``) is given. With a tempo table made from ``--robot-phases``, the
    table's own start/end columns give the boundaries. ``link=True`` writes a small file
    instead of the copy: everything but the episodes' ``obs/`` and ``next_obs/``
    datasets is copied, those are HDF5 external links to the source (by its absolute
    path; h5py and robomimic follow them), so retiming a large image dataset costs what a
    small one does. The source must then stay where it is.

    With a phase tempo (``tempo_path``) two options change how it becomes chunks, both
    beside the paper's default: ``window="integrated"`` places each chunk entry at the
    tempo of the step it falls in (:func:`integrated_indices`) instead of the window
    start's (Eq. 2 with Eq. 7), and ``ramp=W > 0`` replaces Eq. (7)'s jump at each phase
    boundary by a linear ramp over W steps (:func:`egospeedup.tempo.ramped_step_tempo`);
    the ``tempo`` dataset then holds the ramped per-step tempo. Both are recorded in
    ``/data`` (``retime_window``, ``retime_ramp``) and in the provenance.

    Raises:
        UsageError: bad option combination, horizon < 1, factor < 1, output = an input,
            chunks that would be almost all padding (:data:`MAX_PADDED`).
        InputError: an invalid robot file, tempo table or labels file.
    """
    from egospeedup.tempotable import load_sidecar, read_tempo_table

    if sum(x is not None for x in (tempo_path, factor, labels_path)) != 1:
        raise UsageError("give exactly one of --tempo TEMPO.csv, --factor F or --labels LABELS.csv")
    if horizon < 1:
        raise UsageError(f"--horizon must be >= 1, got {horizon}")
    if factor is not None and not (math.isfinite(factor) and factor >= 1.0):
        raise UsageError(f"--factor must be a finite number >= 1, got {factor}")
    if window not in WINDOWS:
        raise UsageError(f"--window {window!r}: expected one of {', '.join(WINDOWS)}")
    if not (math.isfinite(ramp) and ramp >= 0):
        raise UsageError(f"--ramp must be a finite number of steps >= 0, got {ramp}")
    if tempo_path is None and (window != "start" or ramp > 0):
        raise UsageError(
            "--window integrated and --ramp shape a phase tempo; give --tempo TEMPO.csv "
            "(with --factor or --labels they do not apply)"
        )
    if labels_path is not None and not (precise_factor >= 1 and casual_factor >= 1):
        raise UsageError("--precise-factor and --casual-factor must be integers >= 1")
    import h5py

    from egospeedup.episodes import RETIME_KEYS, open_robot_file, read_actions, read_robot_index

    robot_path, out_path = Path(robot_path), Path(out_path)
    check_output_path(out_path, [robot_path, tempo_path, robot_phases_path, labels_path])

    if tempo_path is not None and robot_phases_path is None:
        robot_phases_path = _phases_from_tempo_table(tempo_path)
    robot_phases = read_phase_table(robot_phases_path) if robot_phases_path else None
    index = read_robot_index(robot_path, robot_phases, require_boundaries=tempo_path is not None)
    phase_tempo = read_tempo_table(tempo_path, index) if tempo_path is not None else None
    labels = None
    if labels_path is not None:
        from egospeedup.labels import read_labels

        labels = read_labels(labels_path, {e.name: e.length for e in index.episodes})

    def episode_indices(ep) -> tuple[NDArray, NDArray]:
        """(T, H) source indices of the episode's chunks and (T,) tempo per window."""
        if labels is not None:
            idx = demospeedup_indices(labels[ep.name], horizon, precise_factor, casual_factor)
            # the walk's mean step per window: its tempo (2 or 4 where the labels agree)
            v = (idx[:, -1] - np.arange(ep.length) + 1.0) / horizon
            return idx, v
        if phase_tempo is not None:
            v = ramped_step_tempo(ep.boundaries, phase_tempo[ep.name], ramp)
        else:
            v = np.full(ep.length, float(factor), dtype=np.float64)
        if window == "integrated":
            return integrated_indices(v, horizon), v
        return retime_indices(v, horizon), v

    # refuse an absurd horizon/tempo before building anything (O(T) per episode)
    low = float(min(precise_factor, casual_factor)) if labels is not None else None
    total = sum(e.length for e in index.episodes) * horizon
    pad_lower = 0
    for ep in index.episodes:
        if labels is not None:
            v = low
        elif phase_tempo is not None:
            v = ramped_step_tempo(ep.boundaries, phase_tempo[ep.name], ramp)
        else:
            v = float(factor)
        pad_lower += padded_entries(ep.length, v, horizon)
    if total and pad_lower / total > MAX_PADDED:
        lengths = sorted(e.length for e in index.episodes)
        raise UsageError(
            f"H={horizon} would make {100 * pad_lower / total:.0f}% of the chunk entries padding "
            f"(more than {100 * MAX_PADDED:.0f}%): the episodes have {lengths[0]}-{lengths[-1]} "
            f"steps (median {lengths[len(lengths) // 2]}), so H x tempo should stay well below "
            "that; lower --horizon or the tempo"
        )

    # Validation pass over the (small) action arrays: fail before any copying, and
    # fingerprint exactly the data that determines the chunks.
    digest = hashlib.sha256()
    with open_robot_file(robot_path) as fin:
        for ep in index.episodes:
            a = read_actions(fin, robot_path, ep.name)
            digest.update(ep.name.encode() + a.tobytes())
            if ep.boundaries is not None:
                digest.update(ep.boundaries.tobytes())
            _check_finite_observations(fin, robot_path, ep.name)

    method = "egospeedup" if phase_tempo is not None else "demospeedup" if labels else "global"
    config = {
        "method": method,
        "horizon": horizon,
        "factor": factor,
        "tempo_table": str(tempo_path) if tempo_path else None,
        "robot_phases": str(robot_phases_path) if robot_phases_path else None,
        "labels": str(labels_path) if labels_path else None,
        "link": link,
        "window": window,
        "ramp": ramp,
        "precise_factor": precise_factor if labels else None,
        "casual_factor": casual_factor if labels else None,
    }
    inputs = {
        "robot": {
            **file_record(robot_path, digest.hexdigest(), "episode names, actions, boundaries"),
        }
    }
    if tempo_path is not None:
        inputs["tempo_table"] = file_record(tempo_path)
        side = load_sidecar(tempo_path)
        if side is not None:
            inputs["tempo_table"]["made_by"] = {
                "config": side.get("config"),
                "inputs": side.get("inputs"),
            }
    if robot_phases is not None:
        inputs["robot_phases"] = file_record(robot_phases.path)
    if labels_path is not None:
        inputs["labels"] = file_record(labels_path)
    provenance = run_record("retime", config, inputs)

    from egospeedup.display import progress_bar

    total_steps, tempo_sum, pad_sum = 0, 0.0, 0
    padded_episodes: list[tuple[str, int, float]] = []
    episodes = {e.name: e for e in index.episodes}
    with atomic_output(out_path) as tmp:
        # A byte copy keeps every object exactly (datasets with their chunking and
        # compression, attributes, robomimic's mask and env_args) at the cost of `cp`;
        # the retimed datasets are then added episode by episode.
        if link:
            _linked_copy(robot_path, tmp)
        else:
            copy_file(robot_path, tmp)
        with (
            h5py.File(tmp, "r+") as fout,
            progress_bar(len(index.names), "retime", "ep", progress) as bar,
        ):
            dout = fout["data"]
            for name in index.names:
                ep, gout = episodes[name], dout[name]
                for key in RETIME_KEYS:  # re-retiming a retimed file replaces its chunks
                    if key in gout:
                        del gout[key]
                actions = read_actions(fout, robot_path, name)
                idx, v = episode_indices(ep)
                chunks, pad = interpolate_actions(actions, idx)
                gout.create_dataset("action_chunks", data=chunks)
                gout.create_dataset("tempo", data=v)
                gout.create_dataset("chunk_pad", data=pad)
                if ep.boundaries is not None and ep.boundaries_from != "file":
                    gout.attrs["phase_boundaries"] = ep.boundaries
                total_steps += ep.length
                tempo_sum += float(v.sum())
                pad_sum += int(pad.sum())
                share = float(pad.mean()) if pad.size else 0.0
                if share > WARN_PADDED:
                    padded_episodes.append((name, int(pad.shape[0]), share))
                bar.update(1)
            dout.attrs["retime_method"] = method
            dout.attrs["retime_horizon"] = horizon
            dout.attrs["retime_factor"] = float(factor) if factor is not None else float("nan")
            dout.attrs["retime_source"] = str(robot_path)
            dout.attrs["retime_tempo_table"] = str(tempo_path) if tempo_path else ""
            dout.attrs["retime_labels"] = str(labels_path) if labels_path else ""
            dout.attrs["retime_window"] = window
            dout.attrs["retime_ramp"] = float(ramp)
            dout.attrs["retime_linked_source"] = str(robot_path.resolve()) if link else ""
            dout.attrs["retime_provenance"] = to_json(provenance)
    return RetimeSummary(
        path=out_path,
        method=method,
        horizon=horizon,
        episodes=len(index.episodes),
        steps=total_steps,
        mean_tempo=tempo_sum / max(total_steps, 1),
        padded_fraction=pad_sum / max(total_steps * horizon, 1),
        padded_episodes=tuple(padded_episodes),
    )


def _check_finite_observations(f, path: Path, episode: str) -> None:
    """Refuse an episode whose floating observations hold NaN or infinity (a policy
    trained on them learns nothing; ``train`` would refuse them later).

    Raises:
        InputError: naming the episode, the observation and the first step.
    """
    import h5py

    from egospeedup.errors import InputError

    obs = f["data"][episode].get("obs")
    if not isinstance(obs, h5py.Group):
        return
    for key, ds in obs.items():
        if not isinstance(ds, h5py.Dataset) or not np.issubdtype(ds.dtype, np.floating):
            continue
        bad = ~np.isfinite(ds[()].reshape(ds.shape[0], -1)).all(axis=1)
        if bad.any():
            raise InputError(
                path,
                f"episode {episode!r}",
                f"obs/{key} is not finite at step {int(np.argmax(bad))} "
                f"({int(bad.sum())} step(s)); expected finite observations",
            )


def _phases_from_tempo_table(tempo_path: str | Path) -> Path | None:
    """The tempo table itself when it carries ``start``/``end`` columns (as every table
    from ``egospeedup tempo`` does): its boundaries are the ones its tempos were computed
    from, so ``retime --tempo`` after ``tempo --robot-phases`` needs no second
    ``--robot-phases``. None for a hand-written table without them."""
    try:
        with open(tempo_path, newline="", encoding="utf-8-sig") as fh:
            header = [h.strip() for h in next(csv.reader(fh), [])]
    except (OSError, UnicodeDecodeError, csv.Error):
        return None  # read_tempo_table reports the problem
    return Path(tempo_path) if {"tempo", "start", "end"} <= set(header) else None


def _linked_copy(src: Path, dst: Path) -> None:
    """The structure of ``src`` in ``dst``, with the episodes' observation datasets as
    external links to ``src`` and everything else (actions, states, attributes, masks)
    copied."""
    import h5py

    from egospeedup.episodes import LINKED_GROUPS

    target = str(Path(src).resolve())
    with h5py.File(src, "r") as fi, h5py.File(dst, "w") as fo:
        for k, v in fi.attrs.items():
            fo.attrs[k] = v
        for name, obj in fi.items():
            if name != "data":
                fi.copy(obj, fo, name=name)
        din, dout = fi["data"], fo.create_group("data")
        for k, v in din.attrs.items():
            dout.attrs[k] = v
        for ep, g in din.items():
            if not isinstance(g, h5py.Group):
                din.copy(g, dout, name=ep)
                continue
            gout = dout.create_group(ep)
            for k, v in g.attrs.items():
                gout.attrs[k] = v
            for name, obj in g.items():
                if name in LINKED_GROUPS and isinstance(obj, h5py.Group):
                    sub = gout.create_group(name)
                    for k, v in obj.attrs.items():
                        sub.attrs[k] = v
                    for key in obj:
                        sub[key] = h5py.ExternalLink(target, f"/data/{ep}/{name}/{key}")
                else:
                    g.copy(obj, gout, name=name)
