"""`collect`, then `tempo`/`retime`, then `eval --replay`: the file contract end to end."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from egospeedup.episodes import read_robot_index
from egospeedup.phases import read_phase_table


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    from egospeedup.cli import main

    out = tmp_path_factory.mktemp("rope")
    assert (
        main(
            [
                "collect",
                "--task",
                "rope",
                "--robot-demos",
                "3",
                "--human-demos",
                "3",
                "--seed",
                "5",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    return out


def test_collect_writes_the_contract(collected):
    idx = read_robot_index(collected / "robot.h5")
    assert idx.names == ["demo_0", "demo_1", "demo_2"] and idx.fps == 10.0
    assert idx.phase_names == ("approach", "grasp", "straighten", "release")
    with h5py.File(collected / "robot.h5") as f:
        d = f["data"]
        env_args = json.loads(d.attrs["env_args"])
        assert env_args["env_name"] == "rope" and env_args["env_kwargs"]["seed"] == 5
        assert d.attrs["total"] == sum(d[n].attrs["num_samples"] for n in idx.names)
        train = [x.decode() for x in f["mask/train"][()]]
        valid = [x.decode() for x in f["mask/valid"][()]]
        assert sorted(train + valid) == idx.names and not set(train) & set(valid)
        g = d["demo_0"]
        T = g.attrs["num_samples"]
        assert g["actions"].shape == (T, 7) and g["states"].shape[0] == T
        assert set(g["obs"]) == {
            "joint_pos",
            "gripper",
            "tcp_pos",
            "rope_keypoints",
            "grasp_rel",
            "far_rel",
            "grasp_yaw",
        }
        # robomimic's next_obs: obs shifted by one step
        for k in g["obs"]:
            np.testing.assert_array_equal(g["next_obs"][k][:-1], g["obs"][k][1:])
        np.testing.assert_allclose(
            g["obs/grasp_rel"][0] + g["obs/tcp_pos"][0],
            g["obs/rope_keypoints"][0][0:3],  # the rope's end, 1.5 cm from the grasp point
            atol=0.02,
        )
        np.testing.assert_allclose(  # the far end is the last of the keypoints
            g["obs/far_rel"][()] + g["obs/tcp_pos"][()], g["obs/rope_keypoints"][:, -3:], atol=1e-6
        )
        # the demonstrator turns the wrist by grasp_yaw on the way down: ~0 once it grips
        yaw = g["obs/grasp_yaw"][:, 0]
        close = int(np.argmax(g["actions"][:, -1] > 0.5))
        assert np.all(np.abs(yaw) <= np.pi / 2) and abs(yaw[close]) < np.radians(2)
        assert json.loads(g.attrs["config"])["turns"]
    human = read_phase_table(collected / "human.csv")
    assert len(human.demos) == 3 and human.phase_names == idx.phase_names
    # the hand tracker's view of the same demonstrations: segment-human finds the phases
    from egospeedup.segment_human import segment_keypoints

    seg = segment_keypoints(collected / "human_keypoints.csv")
    assert list(seg.boundaries) == list(human.boundaries)
    for demo, b in human.boundaries.items():
        assert np.abs(seg.boundaries[demo] - b).max() <= 2, demo


def test_collect_is_reproducible(collected, tmp_path, cli):
    assert (
        cli(
            "collect",
            "--task",
            "rope",
            "--robot-demos",
            "1",
            "--human-demos",
            "1",
            "--seed",
            "5",
            "-o",
            tmp_path,
        )[0]
        == 0
    )
    with h5py.File(collected / "robot.h5") as a, h5py.File(tmp_path / "robot.h5") as b:
        np.testing.assert_array_equal(a["data/demo_0/actions"][()], b["data/demo_0/actions"][()])
    assert (tmp_path / "human.csv").read_text().splitlines()[1:5] == (
        collected / "human.csv"
    ).read_text().splitlines()[1:5]


def test_replay_at_tempo_one_reproduces_the_demos(collected, tmp_path, cli):
    assert (
        cli("retime", collected / "robot.h5", "--factor", 1, "-o", tmp_path / "nominal.h5")[0] == 0
    )
    rc, out, err = cli(
        "eval", "--task", "rope", "--replay", tmp_path / "nominal.h5", "-o", tmp_path / "rep"
    )
    assert rc == 0, err
    report = json.loads((tmp_path / "rep" / "eval.json").read_text())
    assert report["summary"]["successes"] == 3  # the demos succeeded, so must their replay
    for t in report["trials"]:
        assert t["success"] is True and t["failure"] is None and t["time"] > 0
    assert "3/3" in out


def test_replay_without_output_writes_the_default_report(collected, tmp_path, cli, monkeypatch):
    """`eval --help` promises out/eval/<task>-<date>-<time>/ without -o, for --replay too."""
    cli("retime", collected / "robot.h5", "--factor", 1, "-o", tmp_path / "nominal.h5")
    monkeypatch.chdir(tmp_path)
    rc, out, err = cli(
        "eval", "--task", "rope", "--replay", tmp_path / "nominal.h5", "--episodes", 1
    )
    assert rc == 0, err
    (report,) = (tmp_path / "out" / "eval").glob("rope-*/eval.json")
    assert f"wrote {report.parent.relative_to(tmp_path)}/" in out


def test_egospeedup_tempo_replays_faster(collected, tmp_path, cli):
    cli("tempo", collected / "robot.h5", collected / "human.csv", "-o", tmp_path / "t.csv")
    cli("retime", collected / "robot.h5", "--tempo", tmp_path / "t.csv", "-o", tmp_path / "ego.h5")
    cli("retime", collected / "robot.h5", "--factor", 1, "-o", tmp_path / "nom.h5")
    from egospeedup.eval.replay import replay_file

    ego = replay_file(tmp_path / "ego.h5", "rope")["summary"]
    nom = replay_file(tmp_path / "nom.h5", "rope")["summary"]
    assert ego["mean_time"] is not None and nom["mean_time"] is not None
    assert ego["mean_time"] < nom["mean_time"]


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["collect", "--task", "cube", "-o", "{tmp}/x"], "'cube' is not one of"),
        (["collect", "--task", "block", "--robot-demos", "0", "-o", "{tmp}/x"], "--robot-demos"),
        (["collect", "--task", "block", "--seed", "-1", "-o", "{tmp}/x"], "--seed"),
        (["eval", "--task", "rope", "--replay", "{raw}", "-o", "{tmp}/x"], "no 'action_chunks'"),
        (["eval", "--task", "rope", "--replay", "{bad_dim}", "-o", "{tmp}/x"], "the UR5e takes 7"),
        (["eval", "--task", "block", "--replay", "{nominal}", "-o", "{tmp}/x"], "another task"),
        (["eval", "--task", "rope", "-o", "{tmp}/x"], "--replay"),
        (
            ["eval", "--task", "rope", "--replay", "{tmp}/missing.h5", "-o", "{tmp}/x"],
            "no such file",
        ),
    ],
)
def test_bad_input(collected, tmp_path, cli, args, match):
    nominal = tmp_path / "nominal.h5"
    cli("retime", collected / "robot.h5", "--factor", 1, "-o", nominal)
    bad_dim = tmp_path / "bad.h5"
    with h5py.File(bad_dim, "w") as f:
        g = f.create_group("data/demo_0")
        g.create_dataset("actions", data=np.zeros((5, 3)))
        g.create_dataset("action_chunks", data=np.zeros((5, 2, 3)))
    sub = {
        "{tmp}": str(tmp_path),
        "{raw}": str(collected / "robot.h5"),
        "{bad_dim}": str(bad_dim),
        "{nominal}": str(nominal),
    }
    argv = []
    for a in args:
        for k, v in sub.items():
            a = a.replace(k, v)
        argv.append(a)
    rc, _, err = cli(*argv)
    assert rc != 0 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert match in err, err
    assert not (tmp_path / "x").exists()  # every case names -o {tmp}/x: nothing written


def test_collect_gives_the_same_files_for_any_number_of_workers(tmp_path):
    from egospeedup.sim.collect import collect

    one = collect("block", 3, 2, 11, tmp_path / "one", workers=1)
    two = collect("block", 3, 2, 11, tmp_path / "two", workers=2)
    assert (one.robot_attempts, one.human_attempts) == (two.robot_attempts, two.human_attempts)
    assert (tmp_path / "one/human.csv").read_bytes() == (tmp_path / "two/human.csv").read_bytes()
    with h5py.File(one.robot_path) as a, h5py.File(two.robot_path) as b:
        names = []
        a.visit(names.append)
        assert names
        for n in names:
            if isinstance(a[n], h5py.Dataset):
                np.testing.assert_array_equal(a[n][()], b[n][()], err_msg=n)


def test_collect_reports_a_demonstrator_that_keeps_failing(tmp_path, cli, monkeypatch):
    from egospeedup.sim import collect as collect_mod

    monkeypatch.setattr(collect_mod, "_human_attempt", lambda hand, ss: ("human_failed", None))
    out = tmp_path / "never"
    rc, _, err = cli(
        "collect", "--task", "block", "--robot-demos", 1, "--human-demos", 2, "-o", out
    )
    errors = [line for line in err.splitlines() if "error" in line]
    assert rc == 1 and "Traceback" not in err and len(errors) == 1, err
    assert "only 0 of 2 human demonstrations succeeded in 18 attempts" in errors[0], err
    assert not out.exists() or not any(out.iterdir())  # nothing written
