"""`retime --resample`: a retimed dataset for one-step trainers, resampled in time.

``retime`` adds the retimed targets as ``action_chunks`` beside the nominal ``actions``,
which only a chunk policy reads. A stock one-step trainer (robomimic's BC, any loader of
the robomimic layout) reads ``actions`` and ``obs`` step by step, so it would learn the
nominal tempo. ``--resample`` writes an ordinary robomimic-layout file at the new tempo
instead: each episode is sampled at the instants

    s_0 = 0,   s_{k+1} = s_k + v(s_k),   v(s) = v[floor(s)]   (K instants, s_K-1 <= T - 1)

where v is the per-step tempo (Eq. 7's phase tempo, or a global factor), and at each
instant it holds

* ``obs/<key>[k] = o(s_k)``: linear interpolation between recorded steps for floating
  observations (quaternions included: between steps 1-6 apart the chord is within a
  small fraction of a degree of the arc), the recorded step ``floor(s_k)`` for integer
  ones (images, flags);
* ``actions[k] = a(s_k + v(s_k) - 1)``: Eq. (2) at j = 0, the first entry of the retimed
  chunk, so executing ``actions`` one per control step replays the demonstration at
  tempo v (clamped to the last action);
* ``next_obs[k] = obs[k + 1]`` (the last repeated), ``dones`` and ``rewards`` 0 but 1 at
  the last step (the demonstrations succeed), ``states[k]`` the recorded state at
  ``floor(s_k)`` (a physical state to reset a simulation to), ``source_step[k] = s_k``;
* ``phase_boundaries`` mapped to the first instant at or past each boundary.

``/data`` keeps ``fps``, ``env_args``, ``phase_names`` and ``/mask`` of the source and
records the resampling (``resample_*`` attributes and the provenance).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import h5py
import numpy as np
from numpy.typing import ArrayLike, NDArray

from egospeedup.atomic import atomic_output, check_output_path
from egospeedup.episodes import open_robot_file, read_actions, read_robot_index
from egospeedup.errors import InputError, UsageError
from egospeedup.phases import read_phase_table
from egospeedup.provenance import file_record, run_record, to_json
from egospeedup.retime import _phases_from_tempo_table, interpolate_actions
from egospeedup.tempo import ramped_step_tempo


def resample_instants(tempo: ArrayLike) -> NDArray[np.float64]:
    """(K,) the instants ``s_0 = 0, s_{k+1} = s_k + v[floor(s_k)]`` within ``[0, T - 1]``
    of an episode with per-step tempo ``tempo`` (T,), every v >= 1 (a tempo below 1
    would repeat recorded steps; it is refused by the callers).

    The end-of-episode rule (one, for ``retime --resample`` and ``export-lerobot``): the
    last instant is the last ``s_k <= T - 1``; T - 1 itself is appended when the walk
    stops short of it by more than half a step, so each episode ends where its recording
    ends (at T = 10, v = 2: 0, 2, 4, 6, 8, 9).
    """
    v = np.asarray(tempo, dtype=np.float64)
    T = len(v)
    out = [0.0]
    s = 0.0
    while True:
        s = s + v[min(math.floor(s), T - 1)]
        if s > T - 1 + 1e-9:
            break
        out.append(s)
    if T - 1 - out[-1] > 0.5:
        out.append(float(T - 1))
    return np.asarray(out, dtype=np.float64)


def resampled_actions(actions: ArrayLike, tempo: ArrayLike, s: ArrayLike) -> NDArray:
    """The action at each instant: ``a(s_k + v(s_k) - 1)`` (Eq. 2 at j = 0, the first
    entry of the retimed chunk at ``s_k``), linear between recorded steps, clamped to the
    last action.

    Args:
        actions: (T, A) the episode's actions.
        tempo: (T,) its per-step tempo v.
        s: (K,) instants from :func:`resample_instants`.

    Returns:
        (K, A) actions, the dtype of ``actions``.
    """
    a = np.asarray(actions)
    v = np.asarray(tempo, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    nxt = s + v[np.minimum(np.floor(s).astype(np.int64), len(v) - 1)] - 1.0
    out, _ = interpolate_actions(a, nxt[:, None])
    return out[:, 0]


def resample_episode(
    where: str, tempo: ArrayLike, boundaries: ArrayLike | None
) -> tuple[NDArray[np.float64], NDArray[np.int64] | None]:
    """One episode's instants (:func:`resample_instants`) and its phase boundaries at
    them (:func:`resample_boundaries`; None without boundaries): the walk that
    ``retime --resample`` and ``export-lerobot`` share.

    Raises:
        UsageError: a phase that would have no instant (``where`` names the episode).
    """
    s = resample_instants(tempo)
    if boundaries is None:
        return s, None
    b = resample_boundaries(boundaries, s)
    if np.any(np.diff(b) < 1):
        raise UsageError(
            f"{where}: resampled at its tempo a phase would have no step (boundaries "
            f"{list(map(int, np.asarray(boundaries)))} -> {list(map(int, b))}); lower the "
            "tempo or do not resample"
        )
    return s, b


def resample_rows(x: ArrayLike, s: ArrayLike) -> NDArray:
    """``x`` (T, ...) at the instants ``s`` (K,): linear between rows for floating
    arrays, the row ``floor(s)`` otherwise."""
    a = np.asarray(x)
    s = np.asarray(s, dtype=np.float64)
    last = a.shape[0] - 1
    i0 = np.clip(np.floor(s).astype(np.int64), 0, last)
    if not np.issubdtype(a.dtype, np.floating):
        return a[i0]
    i1 = np.minimum(i0 + 1, last)
    f = (s - i0).astype(a.dtype).reshape(-1, *([1] * (a.ndim - 1)))
    return a[i0] * (1 - f) + a[i1] * f


def resample_boundaries(boundaries: ArrayLike, s: ArrayLike) -> NDArray[np.int64]:
    """Phase boundaries (P+1,) in recorded steps -> in instants: 0, then for each inner
    boundary the first k with ``s_k >= b``, then K."""
    b = np.asarray(boundaries, dtype=np.int64)
    s = np.asarray(s, dtype=np.float64)
    inner = np.searchsorted(s, b[1:-1].astype(np.float64) - 1e-9, side="left")
    return np.concatenate([[0], inner, [len(s)]]).astype(np.int64)


def resample_file(
    robot_path: str | Path,
    out_path: str | Path,
    *,
    tempo_path: str | Path | None = None,
    factor: float | None = None,
    robot_phases_path: str | Path | None = None,
    ramp: float = 0.0,
    progress: bool = False,
) -> dict:
    """Write ``out_path``: every episode of ``robot_path`` resampled at its tempo (module
    docstring). Exactly one of ``tempo_path`` (a tempo table) or ``factor`` (>= 1).

    Returns:
        a summary: episodes, recorded steps in, instants out, mean step.

    Raises:
        UsageError: bad options, output = an input, a phase that would vanish.
        InputError: an invalid robot file or tempo table.
    """
    from egospeedup.display import progress_bar
    from egospeedup.tempotable import read_tempo_table

    if (tempo_path is None) == (factor is None):
        raise UsageError("--resample needs exactly one of --tempo TEMPO.csv or --factor F")
    if factor is not None and not (math.isfinite(factor) and factor >= 1.0):
        raise UsageError(f"--factor must be a finite number >= 1, got {factor}")
    if not (math.isfinite(ramp) and ramp >= 0):
        raise UsageError(f"--ramp must be a finite number of steps >= 0, got {ramp}")
    robot_path, out_path = Path(robot_path), Path(out_path)
    check_output_path(out_path, [robot_path, tempo_path, robot_phases_path])
    if tempo_path is not None and robot_phases_path is None:
        robot_phases_path = _phases_from_tempo_table(tempo_path)
    robot_phases = read_phase_table(robot_phases_path) if robot_phases_path else None
    index = read_robot_index(robot_path, robot_phases, require_boundaries=tempo_path is not None)
    phase_tempo = read_tempo_table(tempo_path, index) if tempo_path is not None else None

    digest = hashlib.sha256()
    plan = {}
    with open_robot_file(robot_path) as fin:
        for ep in index.episodes:
            a = read_actions(fin, robot_path, ep.name)
            digest.update(ep.name.encode() + a.tobytes())
            if phase_tempo is not None:
                v = ramped_step_tempo(ep.boundaries, phase_tempo[ep.name], ramp)
            else:
                v = np.full(ep.length, float(factor))
            s, b = resample_episode(f"{robot_path}: episode {ep.name!r}", v, ep.boundaries)
            plan[ep.name] = (v, s, b)
    config = {
        "method": "resample",
        "factor": factor,
        "tempo_table": str(tempo_path) if tempo_path else None,
        "robot_phases": str(robot_phases_path) if robot_phases_path else None,
        "ramp": ramp,
    }
    inputs = {"robot": file_record(robot_path, digest.hexdigest(), "episode names, actions")}
    if tempo_path is not None:
        inputs["tempo_table"] = file_record(tempo_path)
    provenance = run_record("retime --resample", config, inputs)

    steps_in = instants = 0
    with (
        open_robot_file(robot_path) as fin,
        atomic_output(out_path) as tmp,
        h5py.File(tmp, "w") as fout,
        progress_bar(len(index.names), "resample", "ep", progress) as bar,
    ):
        din, dout = fin["data"], fout.create_group("data")
        for k, val in din.attrs.items():
            dout.attrs[k] = val
        if "mask" in fin:
            fin.copy(fin["mask"], fout, "mask")
        for name in index.names:
            v, s, b = plan[name]
            gin, g = din[name], dout.create_group(name)
            for k, val in gin.attrs.items():
                g.attrs[k] = val
            actions = read_actions(fin, robot_path, name)
            T = len(actions)
            g.create_dataset("actions", data=resampled_actions(actions, v, s))
            K = len(s)
            obs = g.create_group("obs")
            nobs = g.create_group("next_obs")
            if "obs" not in gin:
                raise InputError(robot_path, f"episode {name!r}", "has no obs group")
            for key, ds in gin["obs"].items():
                x = resample_rows(ds[()], s)
                obs.create_dataset(key, data=x)
                nobs.create_dataset(key, data=np.concatenate([x[1:], x[-1:]]))
            if "states" in gin:
                g.create_dataset("states", data=resample_rows(gin["states"][()], np.floor(s)))
            last = np.zeros(K, dtype=np.int64)
            last[-1] = 1
            g.create_dataset("dones", data=last)
            g.create_dataset("rewards", data=last.astype(np.float64))
            g.create_dataset("source_step", data=s)
            g.attrs["num_samples"] = K
            if b is not None:
                g.attrs["phase_boundaries"] = b
            steps_in += T
            instants += K
            bar.update(1)
        dout.attrs["total"] = instants
        dout.attrs["resample_source"] = str(robot_path)
        dout.attrs["resample_tempo_table"] = str(tempo_path) if tempo_path else ""
        dout.attrs["resample_factor"] = float(factor) if factor is not None else float("nan")
        dout.attrs["resample_ramp"] = float(ramp)
        dout.attrs["resample_provenance"] = to_json(provenance)
        for key in [k for k in dout.attrs if k.startswith("retime_")]:
            del dout.attrs[key]
    return {
        "path": out_path,
        "episodes": len(index.names),
        "steps_in": steps_in,
        "instants": instants,
        "mean_step": steps_in / max(instants, 1),
    }
