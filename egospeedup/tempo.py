"""The paper's tempo equations (Sec. IV-A to IV-C) as pure NumPy functions.

Notation follows the paper: robot episode ``e`` (E of them), human reference ``m``
(M of them), phase ``p`` (P of them). Phase boundaries are frame indices, lengths are
counted in recorded steps. No function here does I/O or validates user files; the
callers (:mod:`egospeedup.tempotable`) do that and raise project errors.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

Aggregate = Literal["mean", "median"]
AGGREGATES: tuple[str, ...] = ("mean", "median")


def phase_lengths(boundaries: ArrayLike) -> NDArray[np.int64]:
    """Phase lengths in steps, Eq. (4): ``l[..., p] = b[..., p+1] - b[..., p]``.

    Args:
        boundaries: (..., P+1) integer frame indices, strictly increasing along the last axis.

    Returns:
        (..., P) int64 lengths in recorded steps.
    """
    b = np.asarray(boundaries, dtype=np.int64)
    return np.diff(b, axis=-1)


def pairwise_ratios(
    robot_lengths: ArrayLike, human_lengths: ArrayLike, time_scale: float = 1.0
) -> NDArray[np.float64]:
    """Pairwise tempo ratios, Eq. (5): ``r[e, m, p] = l_R[e, p] / l_H[m, p]``.

    Args:
        robot_lengths: (E, P) robot phase lengths in robot steps.
        human_lengths: (M, P) human phase lengths in human steps, all positive.
        time_scale: constant factor applied to every ratio. 1 compares recorded steps, as
            the paper does; ``fps_H / fps_R`` compares wall-clock seconds, since
            ``(l_R / fps_R) / (l_H / fps_H) = (l_R / l_H) * fps_H / fps_R``.

    Returns:
        (E, M, P) float64 ratios; > 1 means the human phase is shorter.
    """
    lr = np.asarray(robot_lengths, dtype=np.float64)
    lh = np.asarray(human_lengths, dtype=np.float64)
    return time_scale * lr[:, None, :] / lh[None, :, :]


def aggregate_ratios(ratios: ArrayLike, agg: Aggregate = "mean") -> NDArray[np.float64]:
    """Aggregate pairwise ratios over the human references, Eq. (6) left: ``r̄[e, p]``.

    The paper's default is the mean over ``m``; ``"median"`` is its ablation. Note that
    the *ratios* are aggregated, never the lengths: ``mean_m(l_R / l_H)`` differs in
    general from ``l_R / mean_m(l_H)``.

    Args:
        ratios: (E, M, P) pairwise ratios from :func:`pairwise_ratios`.
        agg: ``"mean"`` or ``"median"``.

    Returns:
        (E, P) float64 aggregated ratios, before the clamp.
    """
    r = np.asarray(ratios, dtype=np.float64)
    if agg == "mean":
        return r.mean(axis=1)
    if agg == "median":
        return np.median(r, axis=1)
    raise ValueError(f"unknown aggregate {agg!r}; expected one of {AGGREGATES}")


def clamp_tempo(aggregated: ArrayLike) -> NDArray[np.float64]:
    """Target tempo factor, Eq. (6) right: ``v̂ = max(1, r̄)`` (never slow the robot down)."""
    return np.maximum(1.0, np.asarray(aggregated, dtype=np.float64))


def target_tempo(
    robot_lengths: ArrayLike,
    human_lengths: ArrayLike,
    agg: Aggregate = "mean",
    time_scale: float = 1.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Phase-wise target tempo, Eqs. (5)-(6) together.

    Args:
        robot_lengths: (E, P) robot phase lengths in steps.
        human_lengths: (M, P) human phase lengths in steps.
        agg: aggregate over references, ``"mean"`` (paper) or ``"median"``.
        time_scale: see :func:`pairwise_ratios`.

    Returns:
        ``(v_hat, r_bar)``, both (E, P): the clamped tempo and the aggregated ratio.
    """
    r_bar = aggregate_ratios(pairwise_ratios(robot_lengths, human_lengths, time_scale), agg)
    return clamp_tempo(r_bar), r_bar


def global_tempo(
    robot_totals: ArrayLike, human_totals: ArrayLike, time_scale: float = 1.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The paper's global-tempo ablation (Sec. V-C, "Phase-Wise vs. Global Tempo").

    One factor per robot episode: its total length divided by the *mean* total length of
    the human demonstrations, clamped below at 1, then applied to every phase:
    ``v_e = max(1, time_scale * T_e / mean_m(T_m^H))``.

    Args:
        robot_totals: (E,) robot episode lengths in steps.
        human_totals: (M,) human demonstration lengths in steps.
        time_scale: see :func:`pairwise_ratios`.

    Returns:
        ``(v, ratio)``, both (E,): the clamped factor and the ratio before the clamp.
    """
    tr = np.asarray(robot_totals, dtype=np.float64)
    th = np.asarray(human_totals, dtype=np.float64)
    ratio = time_scale * tr / th.mean()
    return clamp_tempo(ratio), ratio


def phase_of_step(boundaries: ArrayLike) -> NDArray[np.int64]:
    """``p_e(t)`` of Eq. (7): the phase containing each step ``t`` of one episode.

    Args:
        boundaries: (P+1,) with ``0 = b_0 < ... < b_P = T``.

    Returns:
        (T,) int64 phase index of each step; step ``t`` lies in ``[b_p, b_{p+1})``.
    """
    b = np.asarray(boundaries, dtype=np.int64)
    t = np.arange(b[0], b[-1])
    return np.searchsorted(b, t, side="right") - 1


def step_tempo(boundaries: ArrayLike, phase_tempo: ArrayLike) -> NDArray[np.float64]:
    """Per-window tempo, Eq. (7): ``v[e, t] = v̂[e, p_e(t)]``.

    Args:
        boundaries: (P+1,) phase boundaries of one episode, ``b_0 = 0``, ``b_P = T``.
        phase_tempo: (P,) target tempo of each phase.

    Returns:
        (T,) float64 tempo of the training window starting at each step.
    """
    return np.asarray(phase_tempo, dtype=np.float64)[phase_of_step(boundaries)]


SHARES: tuple[str, ...] = ("episode", "phase")
"""``tempo --share``: ``episode`` (the paper's, Eq. 6 per episode) or ``phase``."""


def shared_tempo(v_hat: ArrayLike) -> NDArray[np.float64]:
    """One tempo per phase for every episode: the mean over episodes of Eq. (6)'s ``v̂``.

    ``v_shared[e, p] = (1/E) * sum_e' v̂[e', p]`` (every row the same), so that a state's
    target speed no longer depends on how slow that one demonstration happened to be
    (``tempo --share phase``, beside the paper's per-episode tempo). Each ``v̂ >= 1``, so
    the mean is too.

    Args:
        v_hat: (E, P) clamped target tempo from :func:`target_tempo`.

    Returns:
        (E, P) float64, each row equal to the column means.
    """
    v = np.asarray(v_hat, dtype=np.float64)
    return np.broadcast_to(v.mean(axis=0, keepdims=True), v.shape).copy()


def ramped_step_tempo(
    boundaries: ArrayLike, phase_tempo: ArrayLike, width: float
) -> NDArray[np.float64]:
    """Eq. (7) with a linear ramp of ``width`` steps around each inner phase boundary.

    Eq. (7) jumps from ``v̂[p-1]`` to ``v̂[p]`` at boundary ``b_p``. Here the tempo is
    piecewise linear instead: it holds ``v̂[p-1]`` until ``lo = b_p - width/2`` and
    reaches ``v̂[p]`` at ``hi = b_p + width/2``: ``v(t) = v̂[p-1] + (v̂[p] - v̂[p-1]) * s``
    for ``lo <= t < hi`` with ``s = (t - lo) / (hi - lo)``. A ramp never reaches past the
    middle of either neighbouring phase (``lo`` and ``hi`` are clamped there), so ramps do
    not overlap. Example: boundaries (0, 10, 20), tempo (3, 1), width 4: steps 8..12 take
    3, 2.5, 2, 1.5, 1.
    ``width = 0`` is Eq. (7) exactly (:func:`step_tempo`).

    Args:
        boundaries: (P+1,) boundaries of one episode, ``b_0 = 0``, ``b_P = T``.
        phase_tempo: (P,) tempo of each phase.
        width: ramp length in recorded steps, >= 0.

    Returns:
        (T,) float64 per-step tempo.
    """
    v = step_tempo(boundaries, phase_tempo)
    if width <= 0:
        return v
    b = np.asarray(boundaries, dtype=np.float64)
    vt = np.asarray(phase_tempo, dtype=np.float64)
    t = np.arange(int(b[0]), int(b[-1]), dtype=np.float64)
    for p in range(1, len(vt)):
        lo = max(b[p] - width / 2, (b[p - 1] + b[p]) / 2)
        hi = min(b[p] + width / 2, (b[p] + b[p + 1]) / 2)
        inside = (t >= lo) & (t < hi)
        if hi > lo:
            s = (t[inside] - lo) / (hi - lo)
            v[inside] = vt[p - 1] + (vt[p] - vt[p - 1]) * s
    return v
