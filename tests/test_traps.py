"""Traps a new user hit: Ctrl-C says what happened; options that would be silently ignored
are refused with a line saying how to use them."""

from __future__ import annotations


def test_ctrl_c_prints_one_line_and_exits_130(robot_file, human_file, tmp_path, cli, monkeypatch):
    import egospeedup.cli.data as T  # where the tempo command finds it

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(T, "estimate_tempo", interrupted)
    rc, _, err = cli("tempo", robot_file, human_file, "-o", tmp_path / "t.csv")
    assert rc == 130
    assert err.strip() == "egospeedup tempo: error: interrupted; no output was written"
    assert not (tmp_path / "t.csv").exists()


def test_human_fps_without_seconds_is_refused(robot_file, human_file, tmp_path, cli):
    out = tmp_path / "t.csv"
    rc, _, err = cli("tempo", robot_file, human_file, "-o", out, "--human-fps", "30")
    assert rc == 2 and "--human-fps applies only with --time-base seconds" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()
    rc, _, err = cli(
        "tempo", robot_file, human_file, "-o", out, "--human-fps", "30", "--time-base", "seconds"
    )
    assert rc == 0, err
    rc, _, err = cli("tempo", robot_file, human_file, "-o", out, "--time-base", "steps", "--force")
    assert rc == 0, err  # no rate given: nothing to refuse


def _drop_fps(path):
    import h5py

    with h5py.File(path, "r+") as f:
        del f["data"].attrs["fps"]
    return path


def test_rates_are_never_guessed(robot_file, human_file, tmp_path, cli):
    """A rate --time-base seconds needs and no file gives is an error naming its option;
    what the files give is what the record says."""
    import json

    out = tmp_path / "t.csv"
    # the human rate: no segment-human sidecar, no --human-fps
    rc, _, err = cli("tempo", robot_file, human_file, "-o", out, "--time-base", "seconds")
    assert rc == 2 and "pass --human-fps" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
    # the robot rate: a file without /data fps is not taken as 10 Hz
    bare = _drop_fps(robot_file)
    args = ["tempo", bare, human_file, "-o", out, "--time-base", "seconds", "--human-fps", 30]
    rc, _, err = cli(*args)
    assert rc == 2 and "records no fps" in err and "--robot-fps" in err and not out.exists()
    rc, _, err = cli(*args, "--robot-fps", 15)
    assert rc == 0, err
    rec = json.loads(out.with_name(out.name + ".json").read_text())
    assert rec["config"]["robot_fps"] == 15 and rec["config"]["time_scale"] == 2.0
    # step mode: a file without a rate records none
    rc, _, err = cli("tempo", bare, human_file, "-o", tmp_path / "s.csv")
    assert rc == 0, err
    rec = json.loads((tmp_path / "s.csv.json").read_text())
    assert rec["config"]["robot_fps"] is None and "warning" not in err


def test_robot_fps_against_a_recorded_rate_is_refused(robot_file, human_file, tmp_path, cli):
    out = tmp_path / "t.csv"
    rc, _, err = cli(
        "tempo",
        robot_file,
        human_file,
        "-o",
        out,
        "--time-base",
        "seconds",
        "--human-fps",
        20,
        "--robot-fps",
        15,
    )
    assert rc == 2 and "records fps 10" in err and not out.exists()


def test_step_mode_over_rates_that_differ_names_seconds(robot_file, human_file, tmp_path, cli):
    """A 30 fps human (recorded by segment-human) against a 10 fps robot in step mode: a
    warning that names --time-base seconds; the table is still written."""
    import json

    side = human_file.with_name(human_file.name + ".json")
    side.write_text(json.dumps({"config": {"fps": 30}}))
    out = tmp_path / "t.csv"
    rc, _, err = cli("tempo", robot_file, human_file, "-o", out)
    assert rc == 0 and out.exists()
    assert "10 Hz" in err and "30 Hz" in err and "--time-base seconds" in err
    rc, _, err = cli(
        "tempo", robot_file, human_file, "-o", out, "--force", "--time-base", "seconds"
    )
    assert rc == 0 and "warning" not in err
    rec = json.loads(out.with_name(out.name + ".json").read_text())
    assert rec["config"]["human_fps"] == 30 and rec["config"]["time_scale"] == 3.0


def test_no_command_replaces_an_output_without_force(tmp_path, cli, robot_file, human_file):
    """tempo, retime, segment, eval and report keep an existing output unless --force."""
    tempo = tmp_path / "tempo.csv"
    assert cli("tempo", robot_file, human_file, "-o", tempo)[0] == 0
    commands = {
        "tempo": (["tempo", robot_file, human_file, "-o", tempo], tempo),
        "retime": (
            ["retime", robot_file, "--factor", 2, "-o", tmp_path / "r.h5"],
            tmp_path / "r.h5",
        ),
        "segment": (["segment", robot_file, "-o", tmp_path / "p.csv"], tmp_path / "p.csv"),
    }
    for name, (args, out) in commands.items():
        if name != "tempo":
            out.write_text("keep me")
        before = out.read_bytes()
        rc, _, err = cli(*args)
        assert rc == 2 and f"{out} already exists; pass --force" in err, (name, err)
        assert out.read_bytes() == before and len(err.strip().splitlines()) == 1
    rc, _, err = cli("retime", robot_file, "--factor", 2, "-o", tmp_path / "r.h5", "--force")
    assert rc == 0, err
    # folders: eval's eval.json and report's table1.md
    (tmp_path / "ev").mkdir()
    (tmp_path / "ev" / "eval.json").write_text("{}")
    rc, _, err = cli(
        "eval", "--task", "block", "--replay", tmp_path / "r.h5", "-o", tmp_path / "ev"
    )
    assert rc == 2 and "eval.json already exists" in err
    (tmp_path / "rep").mkdir()
    (tmp_path / "rep" / "table1.md").write_text("keep")
    rc, _, err = cli("report", tmp_path / "ev", "-o", tmp_path / "rep")
    assert rc == 2 and "table1.md already exists" in err
    assert (tmp_path / "rep" / "table1.md").read_text() == "keep"


def test_every_help_example_runs(tmp_path):
    """The `Example:` line of each command's help, run as written in a folder that has the
    bundled data and tracked runs (the heavy ones, which need a trained proxy, a LeRobot
    dataset or minutes of simulation, are listed and left out)."""
    import os
    import re
    import subprocess
    import sys
    from pathlib import Path

    from egospeedup.cli import app

    root = Path(__file__).resolve().parents[1]
    (tmp_path / "data").symlink_to(root / "data")
    (tmp_path / "runs").symlink_to(root / "runs")
    examples = {}
    for c in app.registered_commands:
        m = re.search(r"Example: (egospeedup .+)", c.callback.__doc__ or "")
        if m:
            examples[c.name or c.callback.__name__] = m.group(1).strip()
    heavy = {"entropy", "collect", "train", "eval", "import-lerobot", "export-lerobot"}
    order = ["tempo", "retime", "segment", "segment-human", "methods", "report", "compare",
             "merge-evals"]  # fmt: skip
    assert set(examples) == heavy | set(order), sorted(examples)
    exe = str(Path(sys.executable).parent / "egospeedup")
    for name in order:
        cmd = examples[name].replace("egospeedup", exe, 1)
        res = subprocess.run(
            cmd, shell=True, cwd=tmp_path, capture_output=True, text=True, env=os.environ
        )
        assert res.returncode == 0, (name, cmd, res.stderr[-500:])


def test_an_episode_with_fewer_observations_than_actions_is_refused(tmp_path, cli, robot_file):
    """retime (and --resample) check lengths as segment and train do: one line, no output."""
    import shutil

    import h5py

    bad = tmp_path / "short_obs.h5"
    shutil.copy(robot_file, bad)
    with h5py.File(bad, "r+") as f:
        g = f["data"][sorted(f["data"])[0]]["obs"]
        key = sorted(g)[0]
        short = g[key][:-1]
        del g[key]
        g[key] = short
    for extra in ([], ["--resample"]):
        out = tmp_path / f"r{len(extra)}.h5"
        rc, _, err = cli("retime", bad, "--factor", 2, "-o", out, *extra)
        assert rc == 1 and f"obs/{key} has" in err and "steps but actions have" in err, err
        assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_a_phase_table_given_as_a_tempo_table_is_named(tmp_path, cli, robot_file, human_file):
    rc, _, err = cli("retime", robot_file, "--tempo", human_file, "-o", tmp_path / "r.h5")
    assert rc == 1 and "this is a phase table" in err and "egospeedup tempo" in err, err
    assert "is not an episode" not in err and not (tmp_path / "r.h5").exists()


def test_eval_help_states_the_replay_default():
    import os
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "egospeedup", "eval", "--help"],
        capture_output=True,
        text=True,
        env={**os.environ, "COLUMNS": "250"},
    ).stdout
    assert "[default: 8; with --replay: step by step]" in " ".join(out.replace("│", " ").split())
