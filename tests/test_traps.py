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
    rc, _, err = cli("tempo", robot_file, human_file, "-o", out, "--time-base", "steps")
    assert rc == 0, err  # the default rate, not given: nothing to refuse
