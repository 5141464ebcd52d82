"""The limit-aware tempo: each predicted chunk executed as fast as the arm's limits allow.

A chunk of joint targets is a path ``q(s)`` through its entries (``s`` in the policy's
own steps, linear between entries; ``s = -1`` is the target sent last, where the arm
is). Executing it at a tempo means choosing where along the path each control period's
target lies: Eq. (2) walks it at a constant ``v`` entries per period; the limit-aware
walk chooses, per period, the largest advance the arm can follow, by the classic
time-optimal parametrization of a piecewise-linear path (a forward and a backward pass
over the path speed ``w`` in entries per second):

- on segment ``i`` (entry ``i`` to ``i+1``, slope ``m_i = q[i+1] - q[i]`` per entry) the
  joint speed is ``|m_i| w``: ``w <= margin * vmax / |m_i|`` (per joint, the smallest);
- along it the joint acceleration is ``|m_i| dw/dt``: ``|dw/dt| <= a / |m_i|``;
- at entry ``i`` the direction changes within one control period ``dt``: the velocity
  jumps by ``|m_i - m_{i-1}| w``, so ``w <= a * dt / |m_i - m_{i-1}|``;

  with ``a = margin * amax / 2`` in both (a period may brake into a turn and turn: the
  two share the acceleration budget);
- ``w`` lies between ``1/dt`` (tempo 1: the pace the policy was trained at, which the
  demonstrations kept) and ``cap/dt``.

The walk starts at the path speed the arm has (the previous plan's last advance) and
ends at the largest speed the path allows there (the next plan continues). The periods'
targets are ``s_k = s(t_k)``, ``t_k = (k+1) dt``; a plan executes them while
``s_k <= K - 1 + (s_k - s_{k-1}) / 2`` (``K`` the policy's steps per plan), which at a
constant tempo is Eq. (2)'s ``round(K / v)`` entries. On a straight, slow chunk the walk
is Eq. (2) at ``v = cap``; where the path turns or the arm would need more than its
limits, it is slower there and only there. The arm's own trajectory generator still
enforces the limits on whatever is sent; the walk plans within them so the arm does not
lag its targets (which clipping alone causes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from egospeedup.errors import UsageError

PLAN_GRID = 8
"""Path samples per chunk entry for the two passes (the speed profile's resolution)."""


@dataclass(frozen=True)
class JointLimits:
    """The limits a limit-aware tempo plans within.

    Attributes:
        speed: (J,) rated joint speeds (rad/s, or the action's units per second).
        accel: (J,) joint acceleration limits (units/s²).
        margin: the share of each limit the plan may use, in (0, 1].
        joints: the action components that are these joints (default: the first J).
    """

    speed: tuple[float, ...]
    accel: tuple[float, ...]
    margin: float = 0.9
    joints: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        speed = tuple(float(x) for x in np.atleast_1d(self.speed))
        accel = tuple(float(x) for x in np.atleast_1d(self.accel))
        if len(accel) == 1 and len(speed) > 1:
            accel = accel * len(speed)
        if len(speed) == 1 and len(accel) > 1:
            speed = speed * len(accel)
        if len(speed) != len(accel):
            raise UsageError(f"{len(speed)} joint speeds for {len(accel)} acceleration limits")
        for name, vals in (("speed", speed), ("acceleration", accel)):
            if not all(math.isfinite(x) and x > 0 for x in vals):
                raise UsageError(f"every joint {name} limit must be > 0, got {list(vals)}")
        if not (math.isfinite(self.margin) and 0 < self.margin <= 1):
            raise UsageError(f"the plan margin must be in (0, 1], got {self.margin}")
        joints = tuple(range(len(speed))) if self.joints is None else tuple(self.joints)
        if len(joints) != len(speed) or any(j < 0 for j in joints):
            raise UsageError(
                f"{len(joints)} joint components for {len(speed)} limits: name one action "
                "component >= 0 per limit"
            )
        object.__setattr__(self, "speed", speed)
        object.__setattr__(self, "accel", accel)
        object.__setattr__(self, "joints", joints)

    def record(self) -> dict:
        return {
            "speed": list(self.speed),
            "accel": list(self.accel),
            "margin": self.margin,
            "joints": list(self.joints),
        }


def _grid_caps(m, last_step, dt, vlim, alim, floor, cap):
    """Per grid point the speed cap (entries/s), and per grid interval the path
    acceleration limit (entries/s²), for the slopes ``m`` (H, J) of the segments from
    entry -1 (module docstring)."""
    H = m.shape[0]
    absm = np.abs(m)
    with np.errstate(divide="ignore", invalid="ignore"):
        seg_cap = np.min(np.where(absm > 0, vlim / absm, np.inf), axis=1)  # (H,)
        # half the acceleration budget along a segment, half for a turn: a period that
        # brakes into a turn and turns stays within the whole
        seg_acc = np.min(np.where(absm > 0, 0.5 * alim / absm, np.inf), axis=1)
        turn = np.abs(np.diff(m, axis=0))  # (H-1,) at entries 0..H-2
        vert_cap = np.min(np.where(turn > 0, 0.5 * alim * dt / turn, np.inf), axis=1)
    G = PLAN_GRID
    n = H * G + 1  # s from -1 to H-1
    seg = np.minimum(np.arange(n) // G, H - 1)
    w = np.minimum(seg_cap[seg], cap)
    at = np.arange(1, H) * G  # the grid points at entries 0..H-2
    w[at] = np.minimum.reduce([w[at], seg_cap[:-1], vert_cap])
    if last_step is not None:  # into the first segment from the arm's current motion:
        # |m0_j w dt - d_j| <= alim_j dt^2  ->  w <= (sign(m0_j) d_j + alim_j dt^2) / (|m0_j| dt)
        with np.errstate(divide="ignore", invalid="ignore"):
            num = np.sign(m[0]) * last_step + alim * dt * dt
            lim = np.where(absm[0] > 0, num / (absm[0] * dt), np.inf)
        w[0] = min(w[0], float(np.min(lim)))
    return np.maximum(w, floor), seg_acc[seg[:-1]]


def limit_walk(
    chunk: ArrayLike,
    limits: JointLimits,
    plan_steps: int,
    dt: float,
    cap: float,
    current: ArrayLike | None = None,
    last_step: ArrayLike | None = None,
    start_tempo: float = 1.0,
) -> NDArray[np.float64]:
    """The fractional chunk indices a plan executes, as fast as the limits allow.

    Args:
        chunk: (H, A) predicted chunk (its joint components at ``limits.joints``).
        limits: the joint limits and the plan's margin.
        plan_steps: K, the policy's own steps per plan.
        dt: the control period (s).
        cap: the largest tempo (entries per period), >= 1.
        current: (A,) the target sent last (where the path starts, s = -1; default:
            the chunk's first entry, i.e. no motion to it).
        last_step: (A,) the last period's target displacement (the arm's motion), for
            the acceleration into the chunk; None: at rest.
        start_tempo: the path speed the arm has, in entries per period.

    Returns:
        (n,) float64 indices in [0, H-1], increasing, n >= 1; at a constant tempo ``v``
        (a straight chunk below the limits) ``(j+1) v - 1`` for ``j < round(K / v)``.
    """
    if not (math.isfinite(cap) and cap >= 1.0):
        raise UsageError(f"the tempo cap {cap!r} is invalid; expected a finite number >= 1")
    c = np.asarray(chunk, dtype=np.float64)
    J = list(limits.joints)
    if max(J) >= c.shape[-1]:
        raise UsageError(
            f"the joint limits name action component {max(J)}; the chunk has {c.shape[-1]}"
        )
    q = c[:, J]
    q0 = q[0] if current is None else np.asarray(current, dtype=np.float64)[J]
    path = np.vstack([q0[None], q])  # entries -1..H-1
    m = np.diff(path, axis=0)  # (H, J) slopes per entry
    vlim = limits.margin * np.asarray(limits.speed)
    alim = limits.margin * np.asarray(limits.accel)
    floor, top = 1.0 / dt, cap / dt
    prev = None if last_step is None else np.asarray(last_step, dtype=np.float64)[J]
    w, acc = _grid_caps(m, prev, dt, vlim, alim, floor, top)
    ds = 1.0 / PLAN_GRID
    # forward (accelerate from the arm's speed), then backward (brake before each cap)
    w = w.copy()
    w[0] = min(w[0], max(float(start_tempo), 1.0) / dt)
    for g in range(len(w) - 1):
        w[g + 1] = min(w[g + 1], math.sqrt(w[g] ** 2 + 2 * acc[g] * ds))
    for g in range(len(w) - 2, -1, -1):
        w[g] = min(w[g], math.sqrt(w[g + 1] ** 2 + 2 * acc[g] * ds))
    w = np.maximum(w, floor)
    # time along the path (trapezoid on 1/w), then the control periods' positions
    t = np.concatenate([[0.0], np.cumsum(ds * 0.5 * (1.0 / w[:-1] + 1.0 / w[1:]))])
    s_grid = -1.0 + ds * np.arange(len(w))
    H = c.shape[0]
    out, prev_s, k = [], -1.0, 0
    while True:
        tk = (k + 1) * dt
        s = float(H - 1) if tk > t[-1] + 1e-12 else float(np.interp(tk, t, s_grid))
        if out and s > plan_steps - 1 + (s - prev_s) / 2 + 1e-9:
            break
        out.append(min(s, H - 1.0))
        if s >= H - 1 - 1e-12:
            break
        prev_s, k = s, k + 1
    return np.asarray(out, dtype=np.float64)


def plan_disagreement(
    previous: ArrayLike, executed_to: float, chunk: ArrayLike, joints: tuple[int, ...]
) -> float:
    """How much a new plan disagrees with the last about the steps both predict.

    The previous chunk was executed up to its index ``executed_to`` (the target sent
    last); the new chunk's entry ``j`` is the step after that plus ``j``, which the
    previous chunk predicted at ``executed_to + 1 + j`` (linear between its entries) as
    long as that lies inside it. Returns the largest joint difference over those steps
    (rad), 0 where they share none.
    """
    prev = np.asarray(previous, dtype=np.float64)[:, list(joints)]
    new = np.asarray(chunk, dtype=np.float64)[:, list(joints)]
    H = prev.shape[0]
    s = float(executed_to) + 1.0 + np.arange(new.shape[0])
    keep = s <= H - 1 + 1e-9
    if not keep.any():
        return 0.0
    s = s[keep]
    i0 = np.floor(s).astype(np.int64)
    i1 = np.minimum(i0 + 1, H - 1)
    f = (s - i0)[:, None]
    then = prev[i0] * (1 - f) + prev[i1] * f
    return float(np.abs(new[: len(s)] - then).max())
