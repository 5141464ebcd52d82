"""`egospeedup segment-human`: human phase boundaries from hand (and object) tracks.

The paper segments its human videos from tracked hand keypoints and the tracked object
(Sec. V, "Task-Specific Phase Segmentation"): grasp onset where the pinch closes on the
object, manipulation onset where the object starts moving with the hand, release where
the hand opens. The trackers (WiLoR, HaMeR, MediaPipe Hands, SAM 2, a glove) run
elsewhere; this module is the step after them, from tracks to the phase table that
``tempo`` reads. Input: one row per frame,

    demo, frame, thumb_x, thumb_y[, thumb_z], index_x, index_y[, index_z]
    [, obj_x, obj_y[, obj_z]] [, wrist_x, wrist_y[, wrist_z], mcp_x, mcp_y[, mcp_z]]

consecutive integer frames per demo, empty cells where the tracker lost the hand (or
the object). Every position in one unit (metres for 3-D tracks; any unit, e.g. pixels,
with ``normalise="hand"``).

Signals, per demo (T frames):

* pinch aperture ``a[t] = |thumb[t] - index[t]|`` (T,), divided by the hand size
  ``|wrist[t] - mcp[t]|`` with ``normalise="hand"`` (wrist to the middle finger's base:
  a scale that does not change as the hand closes, so 2-D tracks of a hand moving in
  depth keep one open level);
* a running median over the tracked frames of ``median`` frames (odd; 5 by default)
  against single-frame glitches, then dropouts filled by linear interpolation between
  the nearest tracked frames. A median keeps an edge where it is, so the onsets are not
  delayed.

Events (frames counted from 0 at the demo's first row):

* **grasp** = the frame the pinch starts closing: the first *sustained* crossing of the
  aperture (also averaged over ``median`` frames for this) below 30 % of the way from its
  closed to its open level (``debounce`` frames below in a row), moved back to the knee of
  the closing edge (:func:`knee` on the median-filtered aperture: the last frame at the
  open level);
* **release** = the frame the pinch starts opening: the first sustained crossing back
  above 70 % after the grasp, moved back to the knee of the opening edge;
* **manipulation** = the frame the object starts moving with the hand: the first frame
  after the pinch has closed at which the object is more than ``tolerance`` from where
  it was when the pinch closed, for ``debounce`` frames in a row (the rule ``segment``
  applies to robot files). Without object columns, the same rule on the hand's centre
  (the mean of the two fingertips): the hand starts carrying.

The open and closed levels are the 90th and 10th percentiles of the aperture over the
demo (a hand is open for more than a tenth of a demonstration, and closed for more); the knee is the least-squares fit of "level, then a
straight line" to the edge, so tracker noise of a few millimetres moves it by a frame at
most (tested with noise, glitches and 5 % dropouts).
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from egospeedup.errors import InputError, UsageError
from egospeedup.options import option
from egospeedup.segment import SegmentationError

POINTS = ("thumb", "index", "obj", "wrist", "mcp")
"""The tracked points of a keypoint file: the two fingertips (required), the object's
centre, and the wrist and middle-finger base (for ``normalise="hand"``)."""
REQUIRED = ("thumb", "index")
NORMALISE = ("none", "hand")
DEFAULT_NAMES = ("approach", "grasp", "manipulate", "release")


@dataclass(frozen=True)
class HumanSegmentConfig:
    """Thresholds of :func:`segment_tracks` (every one an option of ``segment-human``)."""

    tolerance: float = option(
        0.01,
        help="Displacement of the object (or, without obj_*, the hand) after the grasp that "
        "marks manipulation: metres, or hand sizes with --normalise hand (try 0.1).",
        panel="Segmentation",
    )
    """Object (or hand) displacement that marks the onset of manipulation: metres for
    3-D tracks, hand sizes with ``normalise="hand"`` (then 0.1 is a good start)."""
    median: int = option(
        5, help="Frames of the running median against glitches (odd).", panel="Segmentation"
    )
    """Frames of the running median against glitches (odd, >= 1; 1: off)."""
    debounce: int = option(
        3,
        help="Frames in a row a pinch or motion change must hold.",
        panel="Segmentation",
        min=1,
    )
    """Frames in a row a crossing must hold to count (a glitch does not close the hand)."""
    knee_window: int = option(
        20,
        help="Frames before a crossing searched for the edge's onset.",
        panel="Segmentation",
        min=2,
    )
    """Frames before a crossing searched for the knee of its edge."""
    normalise: str = option(
        "none",
        help="none: the pinch in the tracks' unit; hand: in hand sizes (wrist to "
        "middle-finger base; needs wrist_* and mcp_*), for 2-D tracks in pixels.",
        panel="Segmentation",
        choices=NORMALISE,
    )
    """``none``: the aperture in the tracks' unit; ``hand``: in hand sizes
    (needs the wrist and mcp columns)."""
    max_missing: float = 0.5
    """Largest share of untracked frames a demo may have."""

    def check(self) -> None:
        if not (np.isfinite(self.tolerance) and self.tolerance > 0):
            raise UsageError(f"--tolerance {self.tolerance}: expected a number > 0")
        if self.median < 1 or self.median % 2 == 0:
            raise UsageError(f"--median {self.median}: expected an odd number of frames >= 1")
        if self.debounce < 1:
            raise UsageError(f"--debounce {self.debounce}: expected >= 1 frame")
        if self.knee_window < 2:
            raise UsageError(f"--knee-window {self.knee_window}: expected >= 2 frames")
        if self.normalise not in NORMALISE:
            raise UsageError(f"--normalise {self.normalise!r}: expected none or hand")


@dataclass
class Tracks:
    """One demo's tracks: ``points[name]`` (T, D) with NaN where untracked, D = 2 or 3."""

    frames: NDArray[np.int64]
    points: dict[str, NDArray[np.float64]] = field(default_factory=dict)


# ----------------------------------------------------------------------------- reading


def read_keypoints(path: str | Path) -> dict[str, Tracks]:
    """Read a keypoint CSV (module docstring) into demo -> :class:`Tracks`, demos in
    file order.

    Raises:
        InputError: a missing file or column, a non-numeric cell, frames that are not
            consecutive integers within a demo, a demo split over the file.
    """
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            lines = list(csv.reader(fh))
    except OSError as exc:
        raise InputError(path, "", f"cannot read it ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InputError(path, "", f"is not a UTF-8 CSV file ({exc})") from None
    reader = iter(lines)
    header = next(reader, None)
    if header is None:
        raise InputError(path, "", "is empty; expected a header demo,frame,thumb_x,...")
    header = [h.strip() for h in header]
    cols = {h: i for i, h in enumerate(header)}
    missing = [c for c in ("demo", "frame") if c not in cols]
    for p in REQUIRED:
        missing += [f"{p}_{a}" for a in "xy" if f"{p}_{a}" not in cols]
    if missing:
        raise InputError(
            path,
            "line 1",
            f"missing column(s) {', '.join(missing)}; expected demo, frame, thumb_x, "
            "thumb_y[, thumb_z], index_x, index_y[, index_z] and optionally obj_*, "
            "wrist_*, mcp_*",
        )
    dims = 3 if "thumb_z" in cols and "index_z" in cols else 2
    axes = "xyz"[:dims]
    present = [p for p in POINTS if all(f"{p}_{a}" in cols for a in axes)]
    idx = {p: [cols[f"{p}_{a}"] for a in axes] for p in present}
    rows: dict[str, tuple[list[int], list[list[float]]]] = {}
    last = None
    for line, row in enumerate(reader, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) < len(header):
            raise InputError(path, f"line {line}", f"has {len(row)} cells; expected {len(header)}")
        demo = row[cols["demo"]].strip()
        if not demo:
            raise InputError(path, f"line {line}", "empty demo name")
        if demo != last and demo in rows:
            raise InputError(
                path, f"line {line}", f"demo {demo!r} continues after other demos' rows"
            )
        last = demo
        try:
            frame = int(row[cols["frame"]])
        except ValueError:
            raise InputError(
                path, f"line {line}", f"frame {row[cols['frame']]!r} is not an integer"
            ) from None
        values = []
        for p in present:
            for c in idx[p]:
                text = row[c].strip()
                if not text:
                    values.append(np.nan)
                    continue
                try:
                    v = float(text)
                except ValueError:
                    raise InputError(
                        path, f"line {line}", f"{header[c]} {text!r} is not a number"
                    ) from None
                if not np.isfinite(v):
                    raise InputError(
                        path,
                        f"line {line}",
                        f"{header[c]} is {text}; leave the cell empty where a track is lost",
                    )
                values.append(v)
        frames, vals = rows.setdefault(demo, ([], []))
        if frames and frame != frames[-1] + 1:
            raise InputError(
                path,
                f"line {line}",
                f"demo {demo!r}: frame {frame} after {frames[-1]}; expected consecutive "
                "integer frames",
            )
        frames.append(frame)
        vals.append(values)
    if not rows:
        raise InputError(path, "", "has a header but no rows")
    out = {}
    for demo, (frames, vals) in rows.items():
        a = np.asarray(vals, dtype=np.float64).reshape(len(frames), len(present), dims)
        out[demo] = Tracks(
            np.asarray(frames, dtype=np.int64), {p: a[:, k] for k, p in enumerate(present)}
        )
    return out


def write_keypoints(path: str | Path, tracks: Mapping[str, Tracks], decimals: int = 5) -> Path:
    """Write ``tracks`` as a keypoint CSV (atomically); NaN as an empty cell."""
    from egospeedup.atomic import atomic_output

    path = Path(path)
    first = next(iter(tracks.values()))
    present = [p for p in POINTS if p in first.points]
    dims = first.points["thumb"].shape[1]
    header = ["demo", "frame"] + [f"{p}_{a}" for p in present for a in "xyz"[:dims]]
    with atomic_output(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        for demo, tr in tracks.items():
            table = np.concatenate([tr.points[p] for p in present], axis=1)
            for f, row in zip(tr.frames, table):
                w.writerow(
                    [demo, int(f)] + ["" if np.isnan(v) else f"{v:.{decimals}f}" for v in row]
                )
    return path


# ----------------------------------------------------------------------------- signals


def fill_gaps(x: NDArray[np.floating]) -> NDArray[np.float64]:
    """(T, D) with NaN rows -> the same with each gap filled linearly between the nearest
    tracked frames (held constant before the first and after the last).

    Raises:
        SegmentationError: no tracked frame at all.
    """
    x = np.asarray(x, dtype=np.float64)
    ok = ~np.isnan(x).any(axis=-1) if x.ndim > 1 else ~np.isnan(x)
    if not ok.any():
        raise SegmentationError("no tracked frame")
    t = np.arange(len(x))
    if x.ndim == 1:
        return np.interp(t, t[ok], x[ok])
    return np.stack([np.interp(t, t[ok], x[ok, d]) for d in range(x.shape[1])], axis=1)


def running_median(x: NDArray[np.floating], width: int) -> NDArray[np.float64]:
    """Centred running median over ``width`` (odd) frames along axis 0 of the *tracked*
    frames in each window (NaN rows ignored, and past the ends; NaN where a window has
    none). It removes a glitch of up to ``width // 2`` frames and keeps an edge in
    place; run it before :func:`fill_gaps`, so a lost frame beside a glitch does not
    widen the glitch. Vectorised: each window sorted once (NaN sorts last), the median
    the middle of its tracked values."""
    x = np.asarray(x, dtype=np.float64)
    if width <= 1:
        return x.copy()
    h = width // 2
    pad = np.full((h, *x.shape[1:]), np.nan)
    win = np.lib.stride_tricks.sliding_window_view(np.concatenate([pad, x, pad]), width, axis=0)
    srt = np.sort(win, axis=-1)  # (T, ..., width), NaN last
    n = (~np.isnan(win)).sum(axis=-1)
    lo = np.take_along_axis(srt, np.maximum((n - 1) // 2, 0)[..., None], axis=-1)[..., 0]
    hi = np.take_along_axis(srt, np.maximum(n // 2, 0)[..., None], axis=-1)[..., 0]
    return np.where(n > 0, 0.5 * (lo + hi), np.nan)


CONTRAST = 4.0
"""The pinch's open and closed levels (90th and 10th percentiles of the smoothed aperture)
must differ by at least this many times the tracks' noise (:func:`track_noise`): a pinch
that only noise opens and closes, e.g. a fingertip the tracker lost and placed at a fixed
offset, is refused instead of segmented. A 40 mm pinch stays above it up to 5 mm of noise
per coordinate (tested)."""

MIN_PHASE_FRAMES = 3
"""A human phase shorter than this many frames is a misfired event, not a tempo: the demo
is refused (``--skip-failed`` leaves it out) rather than let into every robot episode's
mean ratio."""

PHASE_SPANS = ("approach (start to grasp)", "grasp (grasp to manipulation onset)",
               "manipulation (onset to release)", "release (release to end)")  # fmt: skip


def track_noise(raw: NDArray[np.floating], width: int) -> float:
    """A robust noise level of a tracked signal (T,) (NaN where lost): 1.4826 x the median
    absolute deviation of its residual from its running median over ``width`` frames (the
    standard deviation for Gaussian noise, untouched by a few glitches)."""
    res = np.asarray(raw, dtype=np.float64) - running_median(raw, max(width, 3) | 1)
    res = res[np.isfinite(res)]
    if res.size == 0:
        return 0.0
    return float(1.4826 * np.median(np.abs(res - np.median(res))))


GLITCH = 5.0
"""A tracked frame further than this many noise levels from its running median is a
glitch (:func:`reject_glitches`)."""


def reject_glitches(
    raw: NDArray[np.floating], width: int, noise: float | None = None
) -> NDArray[np.float64]:
    """``raw`` (T,) with its glitches marked lost (NaN): the frames further than
    :data:`GLITCH` x ``noise`` (default :func:`track_noise`) from the running median over
    ``width`` frames.

    The running median alone removes a single-frame glitch, but beside a lost frame its
    window holds an even number of values, whose mean drags an edge a frame or two early;
    a glitch taken out first leaves the median with the true values around the edge. A
    step or a ramp lies on its own running median and is never taken out."""
    x = np.asarray(raw, dtype=np.float64)
    if width <= 1:
        return x.copy()
    sigma = track_noise(x, width) if noise is None else noise
    if sigma <= 0:
        return x.copy()
    return np.where(np.abs(x - running_median(x, width)) > GLITCH * sigma, np.nan, x)


HYSTERESIS = 0.3
"""The pinch counts as closed below ``closed + 0.3 (open - closed)`` and as open again
above ``open - 0.3 (open - closed)``: two thresholds, so noise around one level cannot
toggle it."""


def _moving_average(x: NDArray[np.float64], width: int) -> NDArray[np.float64]:
    """Centred running mean over ``width`` (odd) frames, shortened at the ends."""
    if width <= 1:
        return x.copy()
    h = width // 2
    c = np.concatenate([[0.0], np.cumsum(x)])
    i = np.arange(len(x))
    lo, hi = np.maximum(i - h, 0), np.minimum(i + h + 1, len(x))
    return (c[hi] - c[lo]) / (hi - lo)


def knee(signal: NDArray[np.floating], lo: int, hi: int) -> int:
    """The onset of the one edge in ``signal[lo:hi + 1]``: the frame k of the least-squares
    fit "level A up to frame k, a straight ramp from A at k to B at j, level B from j on"
    (lo <= k < j <= hi), i.e. the last frame before the signal leaves its first level.

    A one-frame step from k to k + 1 is fitted exactly (j = k + 1); a gradual closing by
    its start, not its middle; noise averages out over the two levels.
    """
    s = np.asarray(signal, dtype=np.float64)[lo : hi + 1]
    n = len(s)
    if n < 2:
        return lo
    c1, c2 = np.concatenate([[0.0], np.cumsum(s)]), np.concatenate([[0.0], np.cumsum(s * s)])

    def level_sse(a: int, b: int) -> tuple[float, float]:  # mean and SSE of s[a:b]
        m = (c1[b] - c1[a]) / (b - a)
        return m, (c2[b] - c2[a]) - (b - a) * m * m

    best, best_k = np.inf, lo
    for k in range(n - 1):
        A, sa = level_sse(0, k + 1)
        for j in range(k + 1, n):
            B, sb = level_sse(j, n)
            t = np.arange(k + 1, j)
            ramp = A + (B - A) * (t - k) / (j - k)
            sse = sa + sb + ((s[k + 1 : j] - ramp) ** 2).sum()
            if sse < best - 1e-15:
                best, best_k = sse, lo + k
    return best_k


def sustained(mask: NDArray[np.bool_], start: int, frames: int) -> int | None:
    """The first t >= start with ``mask[t : t + frames]`` all true (fewer at the end of
    the signal do not count), or None."""
    m = np.asarray(mask, dtype=bool)
    if frames <= 1:
        hits = np.nonzero(m[start:])[0]
        return start + int(hits[0]) if hits.size else None
    run = np.convolve(m.astype(np.int64), np.ones(frames, dtype=np.int64), "valid")
    hits = np.nonzero(run[start:] == frames)[0]
    return start + int(hits[0]) if hits.size else None


def aperture(tracks: Tracks, normalise: str = "none") -> NDArray[np.float64]:
    """(T,) pinch aperture |thumb - index| (NaN where either is lost), in hand sizes with
    ``normalise="hand"`` (wrist to middle-finger base, its median over the demo where a
    frame lacks it).

    Raises:
        SegmentationError: ``normalise="hand"`` without the wrist and mcp tracks.
    """
    a = np.linalg.norm(tracks.points["thumb"] - tracks.points["index"], axis=1)
    if normalise == "hand":
        if "wrist" not in tracks.points or "mcp" not in tracks.points:
            raise SegmentationError(
                "--normalise hand needs wrist_* and mcp_* columns (wrist and middle-finger base)"
            )
        size = np.linalg.norm(tracks.points["wrist"] - tracks.points["mcp"], axis=1)
        good = np.isfinite(size) & (size > 0)
        if not good.any():
            raise SegmentationError("no frame with a tracked hand size (wrist to mcp)")
        size = np.where(good, size, np.median(size[good]))
        a = a / size
    return a


def segment_tracks(
    tracks: Tracks, cfg: HumanSegmentConfig = HumanSegmentConfig()
) -> tuple[NDArray[np.int64], str]:
    """Phase boundaries ``[0, grasp, manipulation, release, T]`` (5,) of one demo, and
    what the manipulation onset was taken from (``"object"`` or ``"hand"``).

    Raises:
        SegmentationError: too many untracked frames, no closing or no opening found, no
            motion after the grasp, or events out of order.
    """
    T = len(tracks.frames)
    raw = aperture(tracks, cfg.normalise)
    lost = ~np.isfinite(raw)
    if lost.mean() > cfg.max_missing:
        raise SegmentationError(
            f"the pinch is untracked in {lost.mean():.0%} of its {T} frames "
            f"(at most {cfg.max_missing:.0%})"
        )
    noise = track_noise(raw, cfg.median)
    a = fill_gaps(running_median(reject_glitches(raw, cfg.median, noise), cfg.median))
    smooth = _moving_average(a, cfg.median)  # for the crossings only; the knee reads ``a``
    lo_level, hi_level = np.percentile(smooth, [10, 90])
    if not hi_level > lo_level:
        raise SegmentationError("the pinch never closes (its aperture does not change)")
    span = hi_level - lo_level
    if span < CONTRAST * noise:
        raise SegmentationError(
            f"the pinch hardly opens and closes: its open and closed levels differ by "
            f"{span:.3g}, {span / noise:.1f} times the tracks' noise ({noise:.2g}; at least "
            f"{CONTRAST:g} expected); a fingertip the tracker lost?"
        )
    c = sustained(smooth < lo_level + HYSTERESIS * span, 1, cfg.debounce)
    if c is None:
        raise SegmentationError("no closing of the pinch found")
    r = sustained(smooth > hi_level - HYSTERESIS * span, c, cfg.debounce)
    if r is None:
        raise SegmentationError("the pinch never opens again after the grasp (no release)")
    half = cfg.knee_window // 2
    grasp = knee(a, max(0, c - cfg.knee_window), min(c + half, r - 1))
    closed = c  # the pinch is closed from here on
    release = knee(a, max(closed, r - cfg.knee_window), min(r + half, T - 1))
    source = "object" if "obj" in tracks.points else "hand"
    if source == "object":
        point = tracks.points["obj"]
        if np.isnan(point).any(axis=1).mean() > cfg.max_missing:
            raise SegmentationError("the object is untracked in most frames")
    else:
        point = 0.5 * (tracks.points["thumb"] + tracks.points["index"])
    p = fill_gaps(running_median(point, cfg.median))
    disp = np.linalg.norm(p - p[closed], axis=1)
    if cfg.normalise == "hand":
        size = np.linalg.norm(tracks.points["wrist"] - tracks.points["mcp"], axis=1)
        disp = disp / np.nanmedian(size)
    moved = disp > cfg.tolerance
    moved[release:] = False
    onset = sustained(moved, closed + 1, cfg.debounce)
    if onset is None:
        raise SegmentationError(
            f"the {'object' if source == 'object' else 'hand'} does not move more than "
            f"{cfg.tolerance:g} between the grasp and the release"
        )
    if not 0 < grasp < onset < release < T:
        raise SegmentationError(
            f"events out of order: grasp {grasp}, manipulation {onset}, release {release}, "
            f"{T} frames"
        )
    b = np.array([0, grasp, onset, release, T], dtype=np.int64)
    short = [(span, int(n)) for span, n in zip(PHASE_SPANS, np.diff(b)) if n < MIN_PHASE_FRAMES]
    if short:
        raise SegmentationError(
            "phase(s) too short to carry a tempo: "
            + ", ".join(f"{span} {n} frame(s)" for span, n in short)
            + f" (at least {MIN_PHASE_FRAMES} expected; boundaries {b.tolist()}); check "
            "--tolerance, --median and the tracks"
        )
    return b, source


@dataclass
class HumanSegmentation:
    """What :func:`segment_keypoints` found: boundaries per demo (file order), the
    manipulation source of each, and the demos that could not be segmented."""

    boundaries: dict[str, NDArray[np.int64]]
    sources: dict[str, str]
    failed: dict[str, str]
    config: HumanSegmentConfig
    warnings: list[str] = field(default_factory=list)
    """What looks wrong about the input though it segmented (:func:`unit_warnings`)."""

    def to_dict(self) -> dict:
        return {
            "config": asdict(self.config),
            "sources": self.sources,
            "failed": self.failed,
            "warnings": self.warnings,
        }


PIXEL_SCALE = 10.0
"""Coordinates beyond this magnitude are not metres from a camera or a world origin."""


def unit_warnings(tracks: Mapping[str, Tracks], cfg: HumanSegmentConfig) -> list[str]:
    """Warnings about the tracks' unit for ``--normalise none``, whose ``--tolerance`` is
    in the tracks' unit (metres by default): 2-D tracks (image coordinates) and
    coordinates beyond :data:`PIXEL_SCALE` (pixels)."""
    if cfg.normalise != "none":
        return []
    first = next(iter(tracks.values()))
    dims = first.points["thumb"].shape[1]
    scale = float(np.nanmedian([np.nanmax(np.abs(t.points["thumb"])) for t in tracks.values()]))
    out = []
    if scale > PIXEL_SCALE:
        out.append(
            f"the tracks' coordinates reach {scale:.0f} (median over demos): pixels, not "
            f"metres, yet --tolerance {cfg.tolerance:g} is in their unit; use --normalise "
            "hand --tolerance 0.1 (needs wrist_* and mcp_*) or a tolerance in pixels"
        )
    elif dims == 2:
        out.append(
            f"2-D tracks with --normalise none: --tolerance {cfg.tolerance:g} is in image "
            "units, and a hand moving in depth changes its pinch in the image; "
            "--normalise hand --tolerance 0.1 is made for 2-D tracks"
        )
    return out


def segment_keypoints(
    path: str | Path, cfg: HumanSegmentConfig = HumanSegmentConfig(), *, skip_failed: bool = False
) -> HumanSegmentation:
    """Segment every demo of a keypoint CSV.

    Raises:
        InputError: the file (see :func:`read_keypoints`), or a demo that cannot be
            segmented (naming it and why) unless ``skip_failed``, and then when none can.
    """
    cfg.check()
    tracks = read_keypoints(path)
    out, sources, failed = {}, {}, {}
    for demo, tr in tracks.items():
        try:
            out[demo], sources[demo] = segment_tracks(tr, cfg)
        except SegmentationError as exc:
            if not skip_failed:
                raise InputError(
                    path, f"demo {demo!r}", f"{exc} (--skip-failed leaves such demos out)"
                ) from None
            failed[demo] = str(exc)
    if not out:
        raise InputError(path, "", "no demo could be segmented: " + "; ".join(failed.values()))
    return HumanSegmentation(out, sources, failed, cfg, unit_warnings(tracks, cfg))


def phase_summary(
    boundaries: Mapping[str, NDArray[np.int64]], fps: float
) -> list[tuple[float, float]]:
    """(mean, sd) of each phase's length in seconds over the demos, at ``fps`` frames/s."""
    lengths = np.stack([np.diff(np.asarray(b)) for b in boundaries.values()]) / fps  # (E, P)
    return [(float(m), float(s)) for m, s in zip(lengths.mean(0), lengths.std(0))]


def segment_human_to_csv(
    keypoints: str | Path,
    out: str | Path,
    cfg: HumanSegmentConfig = HumanSegmentConfig(),
    *,
    names: tuple[str, ...] = DEFAULT_NAMES,
    fps: float = 20.0,
    skip_failed: bool = False,
    force: bool = False,
) -> HumanSegmentation:
    """Segment ``keypoints`` and write the phase table ``out`` (and ``out.json``: the
    config, the rate, what each demo's manipulation onset came from, the demos left out,
    and the input's fingerprint), both atomically; nothing is written on an error.

    Raises:
        UsageError: ``names`` not four phase names, ``fps`` not > 0, an existing output
            without ``force``, or ``out`` being the input.
        InputError: see :func:`segment_keypoints`.
    """
    from egospeedup.atomic import atomic_output, check_output_path
    from egospeedup.phases import write_phase_table
    from egospeedup.provenance import file_record, run_record, to_json

    if len(names) != 4 or len(set(names)) != 4 or not all(n.strip() for n in names):
        raise UsageError(
            f"--phase-names {','.join(names)!r}: expected four distinct names "
            "(approach, grasp, manipulation and release phases)"
        )
    if not (np.isfinite(fps) and fps > 0):
        raise UsageError(f"--fps {fps}: expected a frame rate > 0")
    out = Path(out)
    sidecar = out.with_name(out.name + ".json")
    for o in (out, sidecar):
        check_output_path(o, [keypoints], force=force)
    seg = segment_keypoints(keypoints, cfg, skip_failed=skip_failed)
    record = run_record(
        "segment-human",
        {**asdict(cfg), "fps": fps, "phase_names": list(names), "skip_failed": skip_failed},
        {"keypoints": file_record(keypoints)},
    )
    record["segmentation"] = seg.to_dict()
    write_phase_table(out, seg.boundaries, names)
    with atomic_output(sidecar) as tmp:
        tmp.write_text(to_json(record) + "\n")
    return seg


__all__ = [
    "DEFAULT_NAMES",
    "HumanSegmentConfig",
    "HumanSegmentation",
    "Tracks",
    "aperture",
    "fill_gaps",
    "knee",
    "phase_summary",
    "read_keypoints",
    "running_median",
    "segment_human_to_csv",
    "segment_keypoints",
    "segment_tracks",
    "sustained",
    "write_keypoints",
]
