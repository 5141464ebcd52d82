"""Segmentation of recorded episodes into the 4-phase schema (pure numpy)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from egospeedup.phases import read_phase_table
from egospeedup.segment import SegmentationError, object_points, segment_events, segment_file


def signals(T=20, close=5, lift=9, open_=15):
    grip = np.zeros(T)
    grip[close:open_] = 1.0
    pts = np.zeros((T, 2, 3))
    pts[lift:open_, 0, 2] = np.linspace(0.02, 0.1, open_ - lift)
    pts[open_:, 0, 2] = 0.1
    return grip, pts


def test_hand_computed_boundaries():
    grip, pts = signals()
    np.testing.assert_array_equal(segment_events(grip, pts), [0, 5, 9, 15, 20])


def test_small_motion_below_tolerance_is_not_onset():
    grip, pts = signals()
    pts[6, 1, 0] = 0.005  # a 5 mm nudge while closing
    np.testing.assert_array_equal(segment_events(grip, pts, tolerance=0.01), [0, 5, 9, 15, 20])


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda g, p: g.__setitem__(slice(None), 0.0), "never closes"),
        (lambda g, p: g.__setitem__(slice(0, 15), 1.0), "closed from the first step"),
        (lambda g, p: g.__setitem__(slice(5, None), 1.0), "never opens"),
        (lambda g, p: p.__setitem__(slice(None), 0.0), "no object point moves"),
    ],
)
def test_missing_events(edit, match):
    grip, pts = signals()
    edit(grip, pts)
    with pytest.raises(SegmentationError, match=match):
        segment_events(grip, pts)


def test_object_points_layouts():
    poses = np.arange(2 * 14, dtype=float).reshape(2, 14)  # 2 objects: pos + quat each
    np.testing.assert_array_equal(object_points("block_poses", poses)[0], [[0, 1, 2], [7, 8, 9]])
    assert object_points("rope_keypoints", np.zeros((3, 9))).shape == (3, 3, 3)
    with pytest.raises(SegmentationError):
        object_points("block_poses", np.zeros((2, 8)))


def test_segment_file_and_cli(tmp_path, cli):
    grip, pts = signals()
    path = tmp_path / "r.h5"
    with h5py.File(path, "w") as f:
        for name in ("demo_0", "demo_1"):
            g = f.create_group(f"data/{name}")
            g.create_dataset(
                "actions", data=np.concatenate([np.zeros((20, 6)), grip[:, None]], axis=1)
            )
            g.create_dataset(
                "obs/block_poses",
                data=np.concatenate([pts.reshape(20, 2, 3), np.zeros((20, 2, 4))], axis=2).reshape(
                    20, 14
                ),
            )
    assert segment_file(path)[0]["demo_1"].tolist() == [0, 5, 9, 15, 20]
    rc, _out, err = cli("segment", path, "-o", tmp_path / "p.csv")
    assert rc == 0, err
    t = read_phase_table(tmp_path / "p.csv")
    assert t.phase_names == ("approach", "grasp", "manipulate", "release")
    assert t.boundaries["demo_0"].tolist() == [0, 5, 9, 15, 20]
    # an episode that cannot be segmented is named
    with h5py.File(path, "a") as f:
        f["data/demo_1/actions"][:, 6] = 0.0
    rc, _, err = cli("segment", path, "-o", tmp_path / "q.csv")
    assert (
        rc == 1 and "demo_1" in err and "never closes" in err and not (tmp_path / "q.csv").exists()
    )


def test_signal_onset_by_hand():
    from egospeedup.segment import signal_onset

    # arm state: still until step 6, then moving; close at 3, open at 12
    arm = np.zeros((15, 2))
    arm[6:, 0] = np.arange(1, 10)
    assert signal_onset(arm, 3, 12, "motion") == 6
    # gripper state: closes over steps 3..6, stops on the object from 7
    g = np.array([0, 0, 0, 0, 0.3, 0.6, 0.8, 0.8, 0.8, 0.8, 0.8, 0.5, 0, 0, 0])
    assert signal_onset(g, 3, 11, "gripper") == 7


def test_segment_imported_data_without_object_observations(tmp_path, cli):
    """Gripper by feature name; onset from the gripper state, else from arm motion."""
    import json

    T = 20
    act = np.zeros((T, 3), np.float32)
    act[5:15, 1] = 1.0  # the gripper is channel 1, named gripper.pos
    state = np.zeros((T, 3), np.float32)
    state[5:9, 1] = [0.2, 0.5, 0.7, 0.7]
    state[9:15, 1] = 0.7
    state[11:, 0] = np.arange(T - 11)  # the arm carries from step 11
    path = tmp_path / "imp.h5"
    names = ["j0", "gripper.pos", "j2"]
    with h5py.File(path, "w") as f:
        for e in range(2):
            g = f.create_group(f"data/demo_{e}")
            g["actions"], g["obs/state"] = act, state
        f["data"].attrs["lerobot_features"] = json.dumps(
            {
                "map": {"observation.state": "obs/state", "action": "actions"},
                "features": {"observation.state": {"names": names}, "action": {"names": names}},
            }
        )
    rc, out, err = cli("segment", path, "-o", tmp_path / "p.csv", "--gripper", "gripper.pos")
    assert rc == 0, err
    assert "gripper state settling (obs/state[1])" in out
    assert "demo_0,grasp,5,8" in (tmp_path / "p.csv").read_text()
    rc, out, err = cli(
        "segment", path, "-o", tmp_path / "m.csv", "--gripper", 1, "--onset", "motion"
    )
    assert rc == 0, err
    assert (
        "arm state moving (obs/state)" in out
        and "demo_1,grasp,5,12" in (tmp_path / "m.csv").read_text()
    )
    rc, _, err = cli("segment", path, "-o", tmp_path / "x.csv", "--gripper", "claw")
    assert rc == 2 and "names: j0, gripper.pos, j2" in err
    rc, _, err = cli("segment", path, "-o", tmp_path / "x.csv", "--onset", "object")
    assert rc == 1 and "no object-state observation" in err


def test_segment_warns_about_a_degenerate_phase():
    import numpy as np

    from egospeedup.segment import degenerate_phases

    b = {f"d{i}": np.array([0, 10, 12 if i < 2 else 20, 30, 40]) for i in range(4)}
    assert degenerate_phases(b, ["a", "g", "m", "r"]) == [
        "phase 'g' has <= 2 steps in 2 of 4 episodes (d0, d1; median 6); check --onset, "
        "--threshold and --tolerance"
    ]
    for k in ("d1", "d2", "d3"):
        b[k] = np.array([0, 10, 20, 30, 40])
    # one episode in four is still named: its ratio for that phase is extreme
    assert degenerate_phases(b, ["a", "g", "m", "r"]) == [
        "phase 'g' has <= 2 steps in 1 of 4 episodes (d0; median 10); check --onset, "
        "--threshold and --tolerance"
    ]
    b["d0"] = np.array([0, 10, 20, 30, 40])
    assert degenerate_phases(b, ["a", "g", "m", "r"]) == []


def test_segment_cli_prints_the_warning_on_stderr(cli, tmp_path):
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "data" / "example" / "robot.h5"
    rc, _, err = cli("segment", example, "--onset", "motion", "-o", tmp_path / "p.csv")
    assert rc == 0 and "warning: phase 'grasp' has <= 2 steps" in err
    assert (tmp_path / "p.csv").is_file()


def _unnamed_robot(path):
    """Two episodes without /data phase_names, segmentable from block_poses."""
    grip, pts = signals()
    with h5py.File(path, "w") as f:
        for name in ("demo_0", "demo_1"):
            g = f.create_group(f"data/{name}")
            g.create_dataset(
                "actions", data=np.concatenate([np.zeros((20, 6)), grip[:, None]], axis=1)
            )
            poses = np.concatenate([pts.reshape(20, 2, 3), np.zeros((20, 2, 4))], axis=2)
            g.create_dataset("obs/block_poses", data=poses.reshape(20, 14))
    return path


def test_readme_steps_with_own_phase_names(tmp_path, cli):
    """README steps 1-3 on a robot file without phase_names: segment --phase-names gives
    the robot table the human table's names, and tempo runs; without it, the mismatch
    error blames the table that named the robot schema, not the robot file."""
    robot = _unnamed_robot(tmp_path / "robot.h5")
    human = tmp_path / "human.csv"
    rows = ["demo,phase,start,end"]
    for d in ("h0", "h1"):
        for p, (a, b) in zip(
            ("approach", "grasp", "place", "release"), ((0, 3), (3, 5), (5, 9), (9, 12))
        ):
            rows.append(f"{d},{p},{a},{b}")
    human.write_text("\n".join(rows) + "\n")
    rc, _, err = cli(
        "segment", robot, "-o", tmp_path / "rp.csv", "--phase-names", "approach,grasp,place,release"
    )
    assert rc == 0, err
    assert read_phase_table(tmp_path / "rp.csv").phase_names == (
        "approach",
        "grasp",
        "place",
        "release",
    )
    rc, _, err = cli(
        "tempo", robot, human, "--robot-phases", tmp_path / "rp.csv", "-o", tmp_path / "t.csv"
    )
    assert rc == 0, err
    rc, _, err = cli("segment", robot, "-o", tmp_path / "generic.csv")  # the generic names
    assert rc == 0, err
    rc, _, err = cli(
        "tempo", robot, human, "--robot-phases", tmp_path / "generic.csv", "-o", tmp_path / "u.csv"
    )
    assert rc != 0 and len(err.strip().splitlines()) == 1
    assert "named by" in err and "generic.csv" in err and "has no phase_names" in err
    rc, _, err = cli("segment", robot, "-o", tmp_path / "x.csv", "--phase-names", "a,b,c")
    assert rc == 2 and "four distinct names" in err and "--schema" in err


def test_segment_takes_a_declared_schema(tmp_path, cli):
    """--schema: any number of phases, each started by its event, through the execution
    library's tracker; under the paper's four-phase schema it gives segment's own
    boundaries; a schema it cannot see (external), one against the file's names, or a
    phase that never starts get one line."""
    robot = _unnamed_robot(tmp_path / "robot.h5")
    rc, out, err = cli(
        "segment", robot, "-o", tmp_path / "p3.csv", "--schema", "reach,hold:close,let_go:open"
    )
    assert rc == 0, err
    t = read_phase_table(tmp_path / "p3.csv")
    assert t.phase_names == ("reach", "hold", "let_go")
    np.testing.assert_array_equal(t.boundaries["demo_0"], [0, 5, 15, 20])  # hand-computed
    four = "approach,grasp:close,manipulate:motion,release:open"
    assert cli("segment", robot, "-o", tmp_path / "p4.csv", "--schema", four)[0] == 0
    assert cli("segment", robot, "-o", tmp_path / "d.csv")[0] == 0
    a, b = read_phase_table(tmp_path / "p4.csv"), read_phase_table(tmp_path / "d.csv")
    for demo in ("demo_0", "demo_1"):
        np.testing.assert_array_equal(a.boundaries[demo], b.boundaries[demo])
    np.testing.assert_array_equal(a.boundaries["demo_0"], [0, 5, 9, 15, 20])
    for schema, opts, msg in [
        ("a,b:external", [], "external event"),
        ("a,b:close,c:open", ["--phase-names", "x,y,z"], "does not apply with --schema"),
        ("a,b:close,c:open,d:close", [], "phase 'd' (close) never starts"),
        ("a,b:wave", [], "expected one of close, motion, open, external"),
    ]:
        out = tmp_path / "bad.csv"
        rc, _, err = cli("segment", robot, "-o", out, "--schema", schema, *opts)
        assert rc != 0 and msg in err and len(err.strip().splitlines()) == 1, err
        assert not out.exists()
    with h5py.File(robot, "a") as f:
        f["data"].attrs["phase_names"] = ["reach", "hold", "let_go"]
    rc, _, err = cli("segment", robot, "-o", tmp_path / "x.csv", "--schema", "a,b:close,c:open")
    assert rc == 2 and "names its phases reach,hold,let_go" in err


def test_phase_names_other_than_the_files_own_are_refused(tmp_path, cli):
    robot = _unnamed_robot(tmp_path / "robot.h5")
    with h5py.File(robot, "a") as f:
        f["data"].attrs["phase_names"] = ["approach", "grasp", "place", "release"]
    rc, _, err = cli("segment", robot, "-o", tmp_path / "p.csv", "--phase-names", "a,b,c,d")
    assert rc == 2 and "names its phases approach,grasp,place,release" in err
    assert not (tmp_path / "p.csv").exists()


def test_auto_onset_finds_object_pos_and_robomimic_object(tmp_path):
    """--onset auto reads an object's *_pos (not the robot's own tcp/eef positions) and
    robomimic's obs/object (its first 3 values per 10- or 14-value object block)."""
    from egospeedup.segment import object_keys

    keys = ["robot0_eef_pos", "tcp_pos", "object_pos", "joint_pos"]
    assert object_keys(keys) == ["object_pos"]
    assert object_keys(["object", "cube_pos", "block_poses"]) == [
        "block_poses",
        "object",
        "cube_pos",
    ]
    grip, pts = signals()
    obj = pts[:, 0]  # (T, 3): lifted from step 9
    for key, values in (
        ("object_pos", obj),
        ("object", np.concatenate([obj, np.zeros((20, 4)), -obj], axis=1)),  # Lift: 10
        ("object", np.concatenate([obj, np.zeros((20, 11))], axis=1)),  # Can: 14
    ):
        path = tmp_path / f"{key}_{values.shape[1]}.h5"
        with h5py.File(path, "w") as f:
            g = f.create_group("data/demo_0")
            g.create_dataset(
                "actions", data=np.concatenate([np.zeros((20, 6)), grip[:, None]], axis=1)
            )
            g.create_dataset(f"obs/{key}", data=values)
            g.create_dataset("obs/robot0_eef_pos", data=np.zeros((20, 3)))
        b, desc = segment_file(path)
        assert b["demo_0"].tolist() == [0, 5, 9, 15, 20], key
        assert f"obs/{key}" in desc
    with pytest.raises(SegmentationError, match="10 or 14 per object"):
        object_points("object", np.zeros((3, 9)))


def test_one_gripper_closed_rule_everywhere():
    """A command at the threshold is open for segment, the online tracker and the grasp
    timing alike (one rule: egospeedup.events.is_closed; the grasp timing and the
    demonstrators call it too)."""
    from egospeedup.events import GRIP_THRESHOLD, gripper_events, is_closed
    from egospeedup.execution import PhaseSchema, PhaseTracker
    from egospeedup.sim import constants as C

    assert C.GRIPPER_CLOSED_THRESHOLD == GRIP_THRESHOLD
    assert not is_closed(GRIP_THRESHOLD) and is_closed(np.nextafter(GRIP_THRESHOLD, 1))
    grip = np.array([0.0, GRIP_THRESHOLD, 1.0, 1.0, GRIP_THRESHOLD, 0.0])
    assert gripper_events(grip) == (2, 4)
    tr = PhaseTracker(PhaseSchema.parse("a,b:close,c:open"))
    assert [tr.executed(g) for g in grip] == [0, 0, 1, 1, 2, 2]
