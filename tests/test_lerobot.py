"""LeRobot import/export on fixtures with the published v3.0 and v2.1 layouts."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from egospeedup.lerobot import _encode_video
from egospeedup.resample import resample_instants

LENGTHS = (12, 9, 15)
FEATURES = {
    "observation.state": {
        "dtype": "float32",
        "shape": [4],
        "names": ["j0", "j1", "j2", "gripper.pos"],
    },
    "action": {"dtype": "float32", "shape": [4], "names": ["j0", "j1", "j2", "gripper.pos"]},
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
CAM = "observation.images.front"


def _frames(ep: int, T: int):
    state = np.stack([np.arange(T) + 100 * ep + d for d in range(4)], 1).astype(np.float32)
    action = state + 0.5
    return state, action


def _table(eps, offset=0):
    cols = {k: [] for k in ("observation.state", "action", *FEATURES)}
    idx = offset
    for ep, T in eps:
        s, a = _frames(ep, T)
        order = np.random.default_rng(ep).permutation(T)  # rows out of order on disk
        for t in order:
            cols["observation.state"].append(s[t].tolist())
            cols["action"].append(a[t].tolist())
            cols["timestamp"].append(t / 10)
            cols["frame_index"].append(int(t))
            cols["episode_index"].append(ep)
            cols["index"].append(idx + int(t))
            cols["task_index"].append(0)
        idx += T
    types = {
        "observation.state": pa.list_(pa.float32()),
        "action": pa.list_(pa.float32()),
        "timestamp": pa.float32(),
    }
    return pa.table({k: pa.array(v, type=types.get(k, pa.int64())) for k, v in cols.items()})


def make_v3(root, video=True):
    feats = dict(FEATURES)
    if video:
        feats[CAM] = {
            "dtype": "video",
            "shape": [16, 16, 3],
            "names": ["height", "width", "channels"],
        }
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    (root / "data" / "chunk-000").mkdir(parents=True)
    info = {
        "codebase_version": "v3.0",
        "robot_type": "so101",
        "fps": 10,
        "chunks_size": 1000,
        "total_episodes": len(LENGTHS),
        "total_frames": sum(LENGTHS),
        "total_tasks": 1,
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": feats,
        "splits": {"train": "0:3"},
    }
    (root / "meta" / "info.json").write_text(json.dumps(info))
    pq.write_table(_table(list(enumerate(LENGTHS))), root / "data/chunk-000/file-000.parquet")
    rows, start = [], 0
    for ep, T in enumerate(LENGTHS):
        r = {
            "episode_index": ep,
            "tasks": ["pick the cube"],
            "length": T,
            "dataset_from_index": start,
            "dataset_to_index": start + T,
            "data/chunk_index": 0,
            "data/file_index": 0,
        }
        if video:
            r |= {
                f"videos/{CAM}/chunk_index": 0,
                f"videos/{CAM}/file_index": 0,
                f"videos/{CAM}/from_timestamp": start / 10,
                f"videos/{CAM}/to_timestamp": (start + T) / 10,
            }
        rows.append(r)
        start += T
    pq.write_table(pa.Table.from_pylist(rows), root / "meta/episodes/chunk-000/file-000.parquet")
    pq.write_table(
        pa.table({"task_index": [0], "task": ["pick the cube"]}), root / "meta/tasks.parquet"
    )
    if video:  # frame k of the file is a flat grey of level 10 k
        n = sum(LENGTHS)
        frames = np.stack([np.full((16, 16, 3), 10 * k % 250, np.uint8) for k in range(n)])
        _encode_video(root / f"videos/{CAM}/chunk-000/file-000.mp4", frames, 10)
    return root


def make_v21(root):
    feats = dict(FEATURES)
    feats[CAM] = {"dtype": "video", "shape": [16, 16, 3], "names": ["height", "width", "channels"]}
    (root / "meta").mkdir(parents=True)
    (root / "data" / "chunk-000").mkdir(parents=True)
    info = {
        "codebase_version": "v2.1",
        "robot_type": "g1",
        "fps": 10,
        "chunks_size": 1000,
        "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
        "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4",
        "features": feats,
    }
    (root / "meta" / "info.json").write_text(json.dumps(info))
    lines, off = [], 0
    for ep, T in enumerate(LENGTHS):
        pq.write_table(_table([(ep, T)], off), root / f"data/chunk-000/episode_{ep:06d}.parquet")
        lines.append(json.dumps({"episode_index": ep, "tasks": ["walk"], "length": T}))
        off += T
    (root / "meta" / "episodes.jsonl").write_text("\n".join(lines) + "\n")
    (root / "meta" / "tasks.jsonl").write_text(json.dumps({"task_index": 0, "task": "walk"}) + "\n")
    return root  # its videos are missing


@pytest.mark.parametrize("make", [make_v3, make_v21])
def test_import_orders_frames_and_maps_names(tmp_path, cli, make):
    root = make(tmp_path / "ds")
    rc, _, err = cli("import-lerobot", root, "-o", tmp_path / "r.h5")
    assert rc == 0, err
    assert "skipped camera features observation.images.front" in err
    with h5py.File(tmp_path / "r.h5") as f:
        d = f["data"]
        assert sorted(d) == ["demo_0", "demo_1", "demo_2"] and d.attrs["fps"] == 10
        assert d.attrs["total"] == sum(LENGTHS)
        feats = json.loads(d.attrs["lerobot_features"])
        assert feats["map"]["observation.state"] == "obs/state"
        assert feats["features"]["action"]["names"][-1] == "gripper.pos"
        for ep, T in enumerate(LENGTHS):
            s, a = _frames(ep, T)
            g = d[f"demo_{ep}"]
            np.testing.assert_array_equal(g["obs/state"][()], s)  # sorted by frame_index
            np.testing.assert_array_equal(g["actions"][()], a)
            assert g.attrs["num_samples"] == T and "images.front" not in g["obs"]
        assert [x.decode() for x in f["mask/train"][()]] == ["demo_0", "demo_1", "demo_2"]


def test_images_decode_the_episode_segment_of_the_video(tmp_path, cli):
    root = make_v3(tmp_path / "ds")
    rc, _, err = cli("import-lerobot", root, "-o", tmp_path / "r.h5", "--images")
    assert rc == 0, err
    with h5py.File(tmp_path / "r.h5") as f:
        v = f["data/demo_1/obs/images.front"][()]
        assert v.shape == (LENGTHS[1], 16, 16, 3) and v.dtype == np.uint8
        want = 10 * (LENGTHS[0] + np.arange(LENGTHS[1]))  # episode 1 starts at frame 12
        np.testing.assert_allclose(v[:, 8, 8, 0], want, atol=6)


def test_missing_videos_and_bad_datasets(tmp_path, cli):
    root = make_v21(tmp_path / "ds")
    rc, _, err = cli("import-lerobot", root, "-o", tmp_path / "x.h5", "--images")
    assert rc == 1 and "episode_000000.mp4" in err and "missing" in err
    assert not (tmp_path / "x.h5").exists()
    rc, _, err = cli("import-lerobot", tmp_path, "-o", tmp_path / "x.h5")
    assert rc == 1 and "no meta/info.json" in err
    rc, _, err = cli("import-lerobot", tmp_path / "nope", "-o", tmp_path / "x.h5")
    assert rc == 1 and "no such folder" in err
    (tmp_path / "f.h5").write_text("x")
    rc, _, err = cli("import-lerobot", tmp_path / "f.h5", "-o", tmp_path / "x.h5")
    assert rc == 1 and "is a file; expected a LeRobot dataset folder" in err
    info = json.loads((root / "meta/info.json").read_text())
    (root / "meta/info.json").write_text(json.dumps({**info, "codebase_version": "v9"}))
    rc, _, err = cli("import-lerobot", root, "-o", tmp_path / "x.h5")
    assert rc == 1 and "'v9' is not supported" in err
    (root / "meta/info.json").write_text(json.dumps(info))
    (root / "data/chunk-000/episode_000002.parquet").unlink()  # listed but missing
    rc, _, err = cli("import-lerobot", root, "-o", tmp_path / "x.h5")
    assert rc == 1 and "episode_000002.parquet" in err and "missing" in err
    root3 = make_v3(tmp_path / "ds3", video=False)
    info = json.loads((root3 / "meta/info.json").read_text())
    info["features"]["observation.state"]["shape"] = [5]
    (root3 / "meta/info.json").write_text(json.dumps(info))
    rc, _, err = cli("import-lerobot", root3, "-o", tmp_path / "x.h5")
    assert rc == 1 and "shape [4]" in err and "says [5]" in err
    (tmp_path / "exists.h5").write_text("x")
    rc, _, err = cli(
        "import-lerobot", make_v3(tmp_path / "ds4", video=False), "-o", tmp_path / "exists.h5"
    )
    assert rc == 2 and "already exists" in err


USER_PHASES = ("reach", "move", "release")


def _user_file(path: Path, lengths=(10, 10, 10), fps: float | None = 15.0) -> Path:
    """A robot file of a user's own shape: 10-D actions, observation keys of its own
    (arm_q 7-D, hand 3-D, cube 7-D, a uint8 flag), its own episode names, three named
    phases, 15 fps."""
    rng = np.random.default_rng(7)
    with h5py.File(path, "w") as f:
        d = f.create_group("data")
        if fps is not None:
            d.attrs["fps"] = fps
        d.attrs["phase_names"] = np.array(USER_PHASES, dtype=h5py.string_dtype())
        for i, T in enumerate(lengths):
            g = d.create_group(f"take_{3 * i + 1:02d}")
            g.create_dataset("actions", data=rng.normal(size=(T, 10)).astype(np.float32))
            for key, dim in (("arm_q", 7), ("hand", 3), ("cube", 7)):
                g.create_dataset(f"obs/{key}", data=rng.normal(size=(T, dim)).astype(np.float32))
            g.create_dataset("obs/contact", data=(rng.random((T, 1)) > 0.5).astype(np.uint8))
            g.attrs["phase_boundaries"] = np.array([0, T // 3, (2 * T) // 3, T])
    return path


def test_export_and_resample_take_one_walk(tmp_path, cli):
    """export-lerobot and retime --resample sample an episode at the same instants (one
    end-of-episode rule: T - 1 kept), with the same actions and observations."""
    robot = _user_file(tmp_path / "r.h5")
    np.testing.assert_array_equal(resample_instants(np.full(10, 2.0)), [0, 2, 4, 6, 8, 9])
    assert cli("retime", robot, "--factor", 2, "-o", tmp_path / "g.h5", "-H", 4)[0] == 0
    assert cli("retime", robot, "--factor", 2, "--resample", "-o", tmp_path / "s.h5")[0] == 0
    assert cli("export-lerobot", tmp_path / "g.h5", "-o", tmp_path / "ds")[0] == 0
    assert cli("import-lerobot", tmp_path / "ds", "-o", tmp_path / "back.h5")[0] == 0
    with h5py.File(tmp_path / "s.h5") as a, h5py.File(tmp_path / "back.h5") as b:
        for name in a["data"]:
            ga, gb = a["data"][name], b["data"][name]
            np.testing.assert_array_equal(ga["source_step"][()], [0, 2, 4, 6, 8, 9])
            np.testing.assert_allclose(gb["actions"][()], ga["actions"][()], rtol=1e-6)
            for k in ga["obs"]:
                np.testing.assert_allclose(
                    np.asarray(gb["obs"][k][()], np.float64),
                    np.asarray(ga["obs"][k][()], np.float64),
                    rtol=1e-6,
                )
            np.testing.assert_array_equal(
                gb.attrs["phase_boundaries"], ga.attrs["phase_boundaries"]
            )


def test_round_trip_import_retime_export_import(tmp_path, cli):
    root = make_v3(tmp_path / "ds")
    assert cli("import-lerobot", root, "-o", tmp_path / "r.h5", "--images")[0] == 0
    rc, _, err = cli("retime", tmp_path / "r.h5", "--factor", 2, "-o", tmp_path / "g.h5", "-H", 4)
    assert rc == 0, err
    rc, out, err = cli("export-lerobot", tmp_path / "g.h5", "-o", tmp_path / "fast")
    assert rc == 0, err
    frames = sum(len(resample_instants(np.full(T, 2.0))) for T in LENGTHS)
    assert f"3 episodes, {frames} frames (from {sum(LENGTHS)})" in out
    info = json.loads((tmp_path / "fast/meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_episodes"] == 3
    assert info["features"]["action"]["names"][-1] == "gripper.pos"
    assert (tmp_path / "fast/meta/tasks.parquet").is_file() and (
        tmp_path / "fast/meta/stats.json"
    ).is_file()
    stats = json.loads((tmp_path / "fast/meta/stats.json").read_text())
    assert len(stats["observation.state"]["mean"]) == 4 and CAM in stats
    assert cli("import-lerobot", tmp_path / "fast", "-o", tmp_path / "back.h5", "--images")[0] == 0
    with h5py.File(tmp_path / "back.h5") as f:
        for ep, T in enumerate(LENGTHS):
            s, a = _frames(ep, T)
            g = f[f"data/demo_{ep}"]
            k = resample_instants(np.full(T, 2.0)).astype(int)  # 0, 2, 4, ... (T - 1 kept)
            np.testing.assert_allclose(g["obs/state"][()], s[k])
            np.testing.assert_allclose(
                g["actions"][()], a[np.minimum(k + 1, T - 1)]
            )  # a(s + v - 1)
            assert g["obs/images.front"].shape[0] == len(k)
    rc, _, err = cli("export-lerobot", tmp_path / "g.h5", "-o", tmp_path / "fast")
    assert rc == 2 and "already exists" in err
    rc, _, err = cli("export-lerobot", tmp_path / "r.h5", "-o", tmp_path / "y")
    assert rc == 1 and "needs a retimed file" in err and not (tmp_path / "y").exists()
    assert "--factor 1 keeps the recorded tempo" in err


def test_a_one_value_feature_is_a_scalar_column(tmp_path, cli):
    """LeRobot maps a feature of shape (1,) to a scalar `datasets.Value`: a list column
    there fails `LeRobotDataset` with "Couldn't cast array of type list<element: float> to
    float" (found by `make lerobot-check`). The export writes such a feature as a scalar
    column, wider ones as lists, and import reads both back."""
    import pyarrow.parquet as pq

    ex = Path(__file__).resolve().parents[1] / "data" / "example"
    rc, _, err = cli("retime", ex / "robot.h5", "--factor", 2, "-o", tmp_path / "g.h5")
    assert rc == 0, err
    assert cli("export-lerobot", tmp_path / "g.h5", "-o", tmp_path / "ds")[0] == 0
    info = json.loads((tmp_path / "ds/meta/info.json").read_text())
    assert info["features"]["observation.gripper"]["shape"] == [1]
    schema = pq.read_table(next((tmp_path / "ds/data").rglob("*.parquet"))).schema
    assert str(schema.field("observation.gripper").type) == "float"
    assert str(schema.field("observation.joint_pos").type).startswith("list")
    assert cli("import-lerobot", tmp_path / "ds", "-o", tmp_path / "back.h5")[0] == 0
    with h5py.File(tmp_path / "back.h5") as f:
        assert f["data/demo_0/obs/gripper"].shape[1:] == (1,)


def test_export_groups_observations_into_lerobots_standard_inputs(tmp_path, cli):
    """--state / --env-state concatenate observations, in the given order, into
    observation.state / observation.environment_state, the inputs a stock LeRobot policy
    reads; the other observations keep their own features; bad keys get one line."""
    import pyarrow.parquet as pq

    ex = Path(__file__).resolve().parents[1] / "data" / "example"
    rc, _, err = cli("retime", ex / "robot.h5", "--factor", 2, "-o", tmp_path / "g.h5")
    assert rc == 0, err
    rc, _, err = cli(
        "export-lerobot", tmp_path / "g.h5", "-o", tmp_path / "ds", "--state", "joint_pos,gripper"
    )
    assert rc == 0, err
    info = json.loads((tmp_path / "ds/meta/info.json").read_text())
    st = info["features"]["observation.state"]
    assert st["shape"] == [7] and st["names"][0] == "observation.joint_pos_0"
    assert st["names"][-1] == "observation.gripper_0"
    assert "observation.joint_pos" not in info["features"]
    table = pq.read_table(next((tmp_path / "ds/data").rglob("*.parquet")))
    first = np.asarray(table.column("observation.state").to_pylist()[0])
    with h5py.File(tmp_path / "g.h5") as f:
        g = f["data/demo_0/obs"]
        want = np.concatenate([g["joint_pos"][0], g["gripper"][0]])
    np.testing.assert_allclose(first, want, rtol=1e-6)
    for opts, msg in [
        (["--state", "joint_pos,claw"], "claw, not a numeric observation; expected some of"),
        (["--state", "joint_pos", "--env-state", "joint_pos"], "joint_pos more than once"),
    ]:
        out = tmp_path / "bad"
        rc, _, err = cli("export-lerobot", tmp_path / "g.h5", "-o", out, *opts)
        assert rc == 2 and msg in err and len(err.strip().splitlines()) == 1, err
        assert not out.exists()


def test_round_trip_keeps_a_users_file(tmp_path, cli):
    """retime --factor 1 -> export-lerobot -> import-lerobot gives the user's file back:
    episode names, phase boundaries and names, the --state/--env-state keys split back,
    actions and observations bit for bit, the rate and the robot type the user gave; and
    `tempo` runs on the imported file."""
    from egospeedup.synthetic import make_human_table

    robot = _user_file(tmp_path / "r.h5", lengths=(14, 11, 17))
    assert cli("retime", robot, "--factor", 1, "-o", tmp_path / "one.h5", "-H", 4)[0] == 0
    rc, _, err = cli(
        "export-lerobot",
        tmp_path / "one.h5",
        "-o",
        tmp_path / "ds",
        "--state",
        "arm_q,hand",
        "--env-state",
        "cube",
        "--robot-type",
        "franka_fr3",
    )
    assert rc == 0, err
    info = json.loads((tmp_path / "ds/meta/info.json").read_text())
    assert info["robot_type"] == "franka_fr3" and info["fps"] == 15
    assert info["features"]["observation.state"]["shape"] == [10]
    rc, _, err = cli("import-lerobot", tmp_path / "ds", "-o", tmp_path / "back.h5")
    assert rc == 0, err
    with h5py.File(robot) as a, h5py.File(tmp_path / "back.h5") as b:
        assert list(b["data"]) == list(a["data"])  # take_01, take_04, take_07
        assert (
            tuple(x.decode() if isinstance(x, bytes) else x for x in b["data"].attrs["phase_names"])
            == USER_PHASES
        )
        assert b["data"].attrs["fps"] == 15.0
        src = json.loads(b["data"].attrs["lerobot_source"])
        assert src["robot_type"] == "franka_fr3"
        for name in a["data"]:
            ga, gb = a["data"][name], b["data"][name]
            np.testing.assert_array_equal(gb["actions"][()], ga["actions"][()])
            for k in ("arm_q", "hand", "cube"):
                np.testing.assert_array_equal(gb["obs"][k][()], ga["obs"][k][()])
            np.testing.assert_array_equal(gb["obs"]["contact"][()], ga["obs"]["contact"][()])
            np.testing.assert_array_equal(
                gb.attrs["phase_boundaries"], ga.attrs["phase_boundaries"]
            )
    human = make_human_table(
        tmp_path / "h.csv", demos=3, seed=1, phase_means=(3, 3, 3), phase_names=USER_PHASES
    )
    rc, _, err = cli("tempo", tmp_path / "back.h5", human, "-o", tmp_path / "t.csv")
    assert rc == 0, err
    # exported again without --state: the split keys are features of their own, names kept
    rc, _, err = cli("retime", tmp_path / "back.h5", "--factor", 1, "-o", tmp_path / "b1.h5")
    assert rc == 0, err
    assert cli("export-lerobot", tmp_path / "b1.h5", "-o", tmp_path / "ds2")[0] == 0
    info2 = json.loads((tmp_path / "ds2/meta/info.json").read_text())
    assert (
        info2["features"]["observation.arm_q"]["names"]
        == (info["features"]["observation.state"]["names"][:7])
    )
    assert info2["robot_type"] == "franka_fr3"


def test_export_needs_a_rate_and_names_no_robot_it_is_not(tmp_path, cli):
    robot = _user_file(tmp_path / "r.h5", fps=None)
    assert cli("retime", robot, "--factor", 1, "-o", tmp_path / "one.h5", "-H", 4)[0] == 0
    rc, _, err = cli("export-lerobot", tmp_path / "one.h5", "-o", tmp_path / "ds")
    assert rc == 2 and "records no fps" in err and "--fps" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "ds").exists()
    rc, _, err = cli("export-lerobot", tmp_path / "one.h5", "-o", tmp_path / "ds", "--fps", 30)
    assert rc == 0, err
    info = json.loads((tmp_path / "ds/meta/info.json").read_text())
    assert info["fps"] == 30 and info["robot_type"] is None


def test_import_refuses_recorded_boundaries_that_do_not_fit(tmp_path, cli):
    robot = _user_file(tmp_path / "r.h5")
    assert cli("retime", robot, "--factor", 1, "-o", tmp_path / "one.h5", "-H", 4)[0] == 0
    assert cli("export-lerobot", tmp_path / "one.h5", "-o", tmp_path / "ds")[0] == 0
    path = next((tmp_path / "ds/meta/episodes").rglob("*.parquet"))
    rows = pq.read_table(path).to_pylist()
    rows[1]["egospeedup/phase_boundaries"] = [0, 5, 4, 10]
    pq.write_table(pa.Table.from_pylist(rows), path)
    rc, _, err = cli("import-lerobot", tmp_path / "ds", "-o", tmp_path / "back.h5")
    assert rc == 1 and "episode 1" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "back.h5").exists()
