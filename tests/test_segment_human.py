"""`segment-human`: phase onsets from hand and object tracks (hand-made tracks with noise,
glitches and dropouts; the bundled simulated human demonstrations)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from egospeedup.errors import InputError, UsageError
from egospeedup.phases import read_phase_table
from egospeedup.segment_human import (
    HumanSegmentConfig,
    Tracks,
    knee,
    read_keypoints,
    running_median,
    segment_keypoints,
    segment_tracks,
    sustained,
    write_keypoints,
)

ROOT = Path(__file__).resolve().parents[1]


def hand_track(
    rng: np.random.Generator,
    grasp: int,
    onset: int,
    release: int,
    T: int,
    *,
    noise: float = 0.002,
    dropout: float = 0.05,
    glitches: int = 3,
    close_frames: int = 4,
    with_object: bool = True,
) -> Tracks:
    """A reach, pinch, carry and release, in metres at 20 Hz: the pinch open at 80 mm
    closes linearly over ``close_frames`` frames after frame ``grasp`` onto a 40 mm
    object, the object rests until ``onset`` and then moves with the hand (0.3 m/s), the
    pinch opens again after frame ``release``; Gaussian noise on every coordinate, a few
    single-frame glitches (a fingertip 5 cm off) and a share of lost frames."""
    t = np.arange(T, dtype=float)
    ap = np.full(T, 0.08)
    ramp = np.clip((t - grasp) / close_frames, 0, 1)
    ap = 0.08 - 0.04 * ramp
    reopen = np.clip((t - release) / close_frames, 0, 1)
    ap = ap + 0.04 * reopen
    obj0 = np.array([0.4, 0.1, 0.02])
    carry = np.clip(t - onset, 0, None)[:, None] * 0.015 * np.array([0.6, 0.8, 0.0])
    carry[release:] = carry[release]
    obj = obj0 + carry
    reach = np.clip((grasp - t) / grasp, 0, 1)[:, None] * np.array([-0.3, 0.0, 0.2])
    centre = obj + reach + np.array([0, 0, 0.03])
    centre[release + close_frames :] += (
        np.arange(T - release - close_frames)[:, None] * 0.01 * np.array([0, 0, 1.0])
    )
    half = np.array([1.0, 0, 0])[None] * ap[:, None] / 2
    thumb, index = centre + half, centre - half
    pts = {"thumb": thumb, "index": index}
    if with_object:
        pts["obj"] = obj
    for k in pts:
        pts[k] = pts[k] + rng.normal(0, noise, pts[k].shape)
    for f in rng.choice(np.arange(2, T - 2, 4), glitches, replace=False):  # single frames
        pts["thumb"][f + rng.integers(0, 2)] += 0.05
    lost = rng.random(T) < dropout
    lost[[0, T - 1]] = False
    for k in pts:
        pts[k][lost] = np.nan
    return Tracks(np.arange(T), pts)


def test_signal_helpers_by_hand():
    # a one-frame step down after frame 4: the knee is frame 4 (the last at the level)
    s = np.array([5, 5, 5, 5, 5, 1, 1, 1], float)
    assert knee(s, 0, 5) == 4
    # a linear closing from frame 3 to 7: the knee at 3
    s = np.array([8, 8, 8, 8, 7, 6, 5, 4, 4], float)
    assert knee(s, 0, 7) == 3
    # a running median of 5 removes a single-frame glitch and keeps an edge in place
    x = np.array([0, 0, 9, 0, 0, 0, 0, 1, 1, 1, 1], float)
    np.testing.assert_array_equal(running_median(x, 5), [0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1])
    # lost frames do not count: a glitch between two lost frames is still removed
    y = np.array([1, 1, np.nan, 9, np.nan, 1, 1], float)
    np.testing.assert_array_equal(running_median(y, 5), [1, 1, 1, 1, 1, 1, 1])
    m = np.array([0, 1, 0, 1, 1, 1, 0], bool)
    assert sustained(m, 0, 3) == 3 and sustained(m, 0, 1) == 1 and sustained(m, 4, 3) is None


@pytest.mark.parametrize("close_frames", [1, 4, 8])
def test_noisy_tracks_with_dropouts_within_two_frames(close_frames):
    rng = np.random.default_rng(close_frames)
    for _ in range(20):
        g = int(rng.integers(15, 30))
        o = g + int(rng.integers(8, 15))
        r = o + int(rng.integers(20, 50))
        T = r + int(rng.integers(15, 30))
        tr = hand_track(rng, g, o, r, T, close_frames=close_frames)
        b, source = segment_tracks(tr)
        assert source == "object"
        truth = np.array([0, g, o, r, T])
        # the object is 10 mm away one frame after the motion starts (15 mm per frame)
        truth[2] += 1
        assert np.abs(b - truth).max() <= 2, (b, truth)


def test_without_object_columns_the_hand_marks_manipulation():
    rng = np.random.default_rng(0)
    tr = hand_track(rng, 20, 30, 60, 80, with_object=False)
    b, source = segment_tracks(tr)
    assert source == "hand" and abs(b[1] - 20) <= 2 and abs(b[3] - 60) <= 2
    assert abs(b[2] - 31) <= 2  # the hand starts carrying with the object


def test_2d_pixel_tracks_normalised_by_hand_size():
    """A hand moving in depth in front of a camera: its image size grows 0.6 -> 1.4 times
    over the demo, so in pixels the open pinch is no fixed level; in hand sizes (wrist to
    middle-finger base, the same growth) it is."""
    rng = np.random.default_rng(3)
    tr = hand_track(rng, 25, 36, 70, 95, noise=0.0005)
    T = len(tr.frames)
    grow = np.linspace(0.6, 1.4, T)[:, None]
    px = 2000.0  # pixels per metre at the start depth
    centre = 0.5 * (tr.points["thumb"] + tr.points["index"])
    pts = {
        "thumb": (centre + (tr.points["thumb"] - centre) * grow)[:, :2] * px,
        "index": (centre + (tr.points["index"] - centre) * grow)[:, :2] * px,
        "obj": tr.points["obj"][:, :2] * px,
        "wrist": (centre + np.array([0.0, -0.05, 0.0]) * grow)[:, :2] * px,
        "mcp": (centre + np.array([0.0, 0.04, 0.0]) * grow)[:, :2] * px,
    }
    cfg = HumanSegmentConfig(tolerance=0.1, normalise="hand")
    b, _ = segment_tracks(Tracks(tr.frames, pts), cfg)
    assert abs(b[1] - 25) <= 2 and abs(b[3] - 70) <= 2 and abs(b[2] - 37) <= 2, b
    with pytest.raises(Exception, match="wrist"):
        segment_tracks(Tracks(tr.frames, {k: v for k, v in pts.items() if k != "mcp"}), cfg)


def _write(path: Path, rows: list[list], header: list[str]) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


def test_round_trip_and_cli(tmp_path, cli):
    rng = np.random.default_rng(1)
    tracks = {f"h{i}": hand_track(rng, 20 + i, 32 + i, 60 + i, 85) for i in range(3)}
    kp = write_keypoints(tmp_path / "kp.csv", tracks)
    back = read_keypoints(kp)
    assert list(back) == ["h0", "h1", "h2"]
    np.testing.assert_allclose(back["h1"].points["obj"], tracks["h1"].points["obj"], atol=1e-5)
    out = tmp_path / "human.csv"
    rc, so, err = cli("segment-human", kp, "-o", out, "--phase-names", "reach,pinch,carry,let-go")
    assert rc == 0, err
    assert "3 demos" in so and "reach" in so
    table = read_phase_table(out)
    assert table.phase_names == ("reach", "pinch", "carry", "let-go") or list(
        table.phase_names
    ) == ["reach", "pinch", "carry", "let-go"]
    side = json.loads((tmp_path / "human.csv.json").read_text())
    assert side["config"]["tolerance"] == 0.01 and side["inputs"]["keypoints"]["sha256"]
    # an existing output is kept without --force
    before = out.read_bytes()
    rc, _, err = cli("segment-human", kp, "-o", out)
    assert rc == 2 and "--force" in err and out.read_bytes() == before
    rc, _, err = cli("segment-human", kp, "-o", out, "--force")
    assert rc == 0, err


@pytest.mark.parametrize(
    "rows,header,expect",
    [
        ([["a", 0, 0, 0, 0, 0]], ["demo", "frame", "thumb_x", "thumb_y", "index_x", "idx_y"],
         "missing column(s) index_y"),
        ([["a", 0, 0, 0, 0, 0], ["a", 2, 0, 0, 0, 0]],
         ["demo", "frame", "thumb_x", "thumb_y", "index_x", "index_y"], "frame 2 after 0"),
        ([["a", 0, "nan", 0, 0, 0]], ["demo", "frame", "thumb_x", "thumb_y", "index_x", "index_y"],
         "leave the cell empty"),
        ([["a", "x", 0, 0, 0, 0]], ["demo", "frame", "thumb_x", "thumb_y", "index_x", "index_y"],
         "is not an integer"),
        ([["a", 0, 0, 0, 0, 0], ["a", 1, 0, 0, 0, 0]],
         ["demo", "frame", "thumb_x", "thumb_y", "index_x", "index_y"], "never closes"),
    ],
)  # fmt: skip
def test_bad_keypoint_files_get_one_line(tmp_path, cli, rows, header, expect):
    kp = _write(tmp_path / "kp.csv", rows, header)
    rc, _, err = cli("segment-human", kp, "-o", tmp_path / "h.csv")
    assert rc != 0 and expect in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and str(kp) in err
    assert not (tmp_path / "h.csv").exists() and not (tmp_path / "h.csv.json").exists()


def test_options_are_checked(tmp_path, cli):
    rng = np.random.default_rng(2)
    kp = write_keypoints(tmp_path / "kp.csv", {"h": hand_track(rng, 20, 30, 60, 80)})
    for args, expect in [
        (["--phase-names", "a,b,c"], "four distinct names"),
        (["--median", "4"], "odd"),
        (["--fps", "0"], "--fps"),
        (["--normalise", "pixels"], "'pixels' is not one of 'none', 'hand'"),
    ]:
        rc, _, err = cli("segment-human", kp, "-o", tmp_path / "h.csv", *args)
        assert rc == 2 and expect in err, (args, err)
    assert not (tmp_path / "h.csv").exists()
    with pytest.raises(UsageError):
        HumanSegmentConfig(tolerance=0).check()


def test_a_failed_demo_is_named_or_skipped(tmp_path, cli):
    rng = np.random.default_rng(4)
    good = hand_track(rng, 20, 30, 60, 80)
    flat = Tracks(np.arange(40), {"thumb": np.zeros((40, 3)), "index": np.ones((40, 3))})
    flat.points["obj"] = np.zeros((40, 3))
    kp = write_keypoints(tmp_path / "kp.csv", {"good": good, "flat": flat})
    with pytest.raises(InputError, match="demo 'flat'"):
        segment_keypoints(kp)
    rc, so, err = cli("segment-human", kp, "-o", tmp_path / "h.csv", "--skip-failed")
    assert rc == 0 and "warning: demo 'flat' left out" in err and "1 demos" in so


@pytest.mark.parametrize(
    "task,names",
    [("block", "approach,grasp,place,release"), ("rope", "approach,grasp,straighten,release")],
)
def test_the_bundled_human_tracks_give_the_bundled_phases(tmp_path, cli, task, names):
    """The simulated human demonstrator's tracks (collect's human_keypoints.csv) give its
    phase table within 2 frames on every boundary."""
    folder = ROOT / "data" / task
    want = read_phase_table(folder / "human.csv")
    rc, _, err = cli(
        "segment-human", folder / "human_keypoints.csv", "-o", tmp_path / "h.csv",
        "--phase-names", ",".join(want.phase_names),
    )  # fmt: skip
    assert rc == 0, err
    got = read_phase_table(tmp_path / "h.csv")
    assert list(got.boundaries) == list(want.boundaries)
    diff = np.stack([got.boundaries[k] - want.boundaries[k] for k in want.boundaries])
    assert np.abs(diff).max() <= 2, np.abs(diff).max(0)


def test_a_lost_fingertip_is_refused_not_segmented():
    """A tracker that lost the index tip and placed it 8 cm from the thumb: the aperture is
    noise around one level. It used to come out as a 2-frame grasp; now the demo is
    refused, naming the pinch, with or without object columns."""
    rng = np.random.default_rng(0)
    for with_object in (False, True):
        tr = hand_track(rng, 24, 60, 86, 110, with_object=with_object)
        thumb = tr.points["thumb"]
        tr.points["index"] = thumb + np.array([0.08, 0, 0]) + rng.normal(0, 0.002, thumb.shape)
        with pytest.raises(Exception, match=r"hardly opens and closes.*lost"):
            segment_tracks(tr)


def test_a_genuine_pinch_in_heavy_noise_still_segments():
    """5 mm of noise per coordinate on a 40 mm pinch is still a pinch (CONTRAST's margin)."""
    for seed in range(10):
        tr = hand_track(np.random.default_rng(seed), 20, 30, 60, 80, noise=0.005)
        b, _ = segment_tracks(tr)
        assert abs(b[1] - 20) <= 3 and abs(b[3] - 60) <= 3, b


def test_a_phase_of_two_frames_refuses_the_demo(tmp_path, cli):
    """A phase of two frames (here a recording that starts as the pinch closes) is not a
    tempo; the demo is refused (named), and --skip-failed leaves it out with the reason,
    instead of one bad demo entering every robot episode's mean ratio."""
    rng = np.random.default_rng(5)
    good = hand_track(rng, 20, 30, 60, 80)
    quick = hand_track(rng, 2, 12, 50, 70, close_frames=1, dropout=0.0, glitches=0)
    with pytest.raises(Exception, match=r"too short to carry a tempo: approach .* 2 frame"):
        segment_tracks(quick)
    kp = write_keypoints(tmp_path / "kp.csv", {"good": good, "quick": quick})
    rc, _, err = cli("segment-human", kp, "-o", tmp_path / "h.csv")
    assert rc != 0 and "demo 'quick'" in err and "too short" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "h.csv").exists()
    rc, so, err = cli("segment-human", kp, "-o", tmp_path / "h.csv", "--skip-failed")
    assert rc == 0 and "demo 'quick' left out" in err and "1 demos" in so


def test_glitch_rejection_keeps_edges_and_drops_spikes():
    from egospeedup.segment_human import reject_glitches

    rng = np.random.default_rng(1)
    x = np.r_[np.full(20, 80.0), np.full(20, 40.0)] + rng.normal(0, 1.0, 40)
    x[10] += 60  # a glitch
    y = reject_glitches(x, 5)
    assert np.isnan(y[10]) and np.isfinite(np.delete(y, 10)).all()  # the step stays


def test_pixel_tracks_with_a_metre_tolerance_are_warned(tmp_path, cli):
    rng = np.random.default_rng(3)
    tracks = {}
    for i in range(2):
        tr = hand_track(rng, 20, 30, 60, 80, noise=0.0005)
        tracks[f"h{i}"] = Tracks(tr.frames, {k: v[:, :2] * 2000.0 for k, v in tr.points.items()})
    kp = write_keypoints(tmp_path / "px.csv", tracks)
    rc, _, err = cli("segment-human", kp, "-o", tmp_path / "h.csv", "--tolerance", "20")
    assert rc == 0, err
    assert "pixels, not metres" in err and "--normalise hand" in err


def test_the_rate_segment_human_records_reaches_tempo(tmp_path, cli):
    """segment-human --fps 30 writes the rate into human.csv.json; tempo --time-base
    seconds reads it there (and says so) instead of assuming 20 Hz."""
    from tests.helpers import tiny_robot

    rng = np.random.default_rng(2)
    tracks = {f"h{i}": hand_track(rng, 20, 32, 60, 85) for i in range(2)}
    kp = write_keypoints(tmp_path / "kp.csv", tracks)
    human = tmp_path / "human.csv"
    rc, _, err = cli("segment-human", kp, "-o", human, "--fps", "30")
    assert rc == 0, err
    T = 40
    act = np.zeros((T, 7))
    robot = tiny_robot(
        tmp_path / "robot.h5",
        {"demo_0": {"actions": act, "phase_boundaries": [0, 10, 20, 30, T]}},
        phase_names=["approach", "grasp", "manipulate", "release"],
        fps=10,
    )
    rc, out, err = cli("tempo", robot, human, "--time-base", "seconds", "-o", tmp_path / "t.csv")
    assert rc == 0, err
    assert "human rate 30 Hz" in out and "human.csv.json" in out
    side = json.loads((tmp_path / "t.csv.json").read_text())
    assert side["config"]["human_fps"] == 30.0
    rc, _, err = cli(
        "tempo", robot, human, "--time-base", "seconds", "--human-fps", "25",
        "-o", tmp_path / "u.csv",
    )  # fmt: skip
    assert rc == 0 and "overrides the 30 Hz" in err
