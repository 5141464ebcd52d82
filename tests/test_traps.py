"""Traps a new user hit: Ctrl-C says what happened; options that would be silently ignored
are refused with a line saying how to use them."""

from __future__ import annotations


def test_ctrl_c_prints_one_line_and_exits_130(robot_file, human_file, tmp_path, cli, monkeypatch):
    import egospeedup.tempotable as T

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
    assert rc == 0, err  # the default rate, not given: nothing to refuse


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
    order = ["tempo", "retime", "segment", "segment-human", "methods", "report"]
    assert set(examples) == heavy | set(order), sorted(examples)
    exe = str(Path(sys.executable).parent / "egospeedup")
    for name in order:
        cmd = examples[name].replace("egospeedup", exe, 1)
        res = subprocess.run(
            cmd, shell=True, cwd=tmp_path, capture_output=True, text=True, env=os.environ
        )
        assert res.returncode == 0, (name, cmd, res.stderr[-500:])
