"""Every bad input of the file contract: one line on stderr naming the file and place,
a non-zero exit, no traceback, and no output file (an existing one stays as it was)."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from egospeedup.synthetic import make_human_table, make_robot_file
from tests.helpers import tiny_robot, write_csv

GOOD_HUMAN = "demo,phase,start,end\nh0,0,0,5\nh0,1,5,9\nh1,0,2,6\nh1,1,6,12"


def good_robot(tmp: Path) -> Path:
    eps = {
        "demo_0": {"actions": np.arange(20.0).reshape(10, 2), "phase_boundaries": [0, 4, 10]},
        "demo_1": {"actions": np.ones((8, 2)), "phase_boundaries": [0, 3, 8]},
    }
    return tiny_robot(
        tmp / "robot.h5", eps, phase_names=np.array(["reach", "move"], dtype=h5py.string_dtype())
    )


def _set_boundaries(b):
    def edit(tmp: Path) -> dict:
        r = good_robot(tmp)
        with h5py.File(r, "a") as f:
            f["data/demo_1"].attrs["phase_boundaries"] = np.asarray(b)
        return {"robot": r, "where": "demo_1"}

    return edit


def _robot_missing(tmp):
    return {"robot": tmp / "absent.h5", "where": "no such file"}


def _robot_not_hdf5(tmp):
    p = tmp / "robot.h5"
    p.write_text("not hdf5")
    return {"robot": p, "where": "not an HDF5"}


def _robot_no_data(tmp):
    p = tmp / "robot.h5"
    with h5py.File(p, "w") as f:
        f.create_group("stuff")
    return {"robot": p, "where": "/data"}


def _robot_no_actions(tmp):
    r = good_robot(tmp)
    with h5py.File(r, "a") as f:
        del f["data/demo_1/actions"]
    return {"robot": r, "where": "demo_1"}


def _human(text, where):
    def edit(tmp):
        return {"human": write_csv(tmp / "human.csv", text), "where": where}

    return edit


TEMPO_CASES = {
    "robot missing": _robot_missing,
    "robot not hdf5": _robot_not_hdf5,
    "robot without /data": _robot_no_data,
    "episode without actions": _robot_no_actions,
    "boundaries not increasing": _set_boundaries([0, 5, 5, 8]),
    "boundaries not from 0": _set_boundaries([1, 3, 8]),
    "boundaries not to T": _set_boundaries([0, 3, 7]),
    "csv missing column": _human("demo,phase,start\nh0,0,0", "line 1"),
    "csv non-integer frame": _human("demo,phase,start,end\nh0,0,0,4.5\nh0,1,4,8", "line 2"),
    "csv empty table": _human("demo,phase,start,end", "empty"),
    "csv zero-length phase": _human("demo,phase,start,end\nh0,0,0,0\nh0,1,0,8", "line 2"),
    "csv overlapping phase": _human("demo,phase,start,end\nh0,0,0,5\nh0,1,4,8", "line 3"),
    "csv phase count differs": _human(
        "demo,phase,start,end\nh0,0,0,5\nh0,1,5,8\nh0,2,8,9", "3 phases"
    ),
    "csv phase name differs": _human("demo,phase,start,end\nh0,reach,0,5\nh0,carry,5,8", "differ"),
    "csv missing file": lambda tmp: {"human": tmp / "nothere.csv", "where": "no such file"},
    "refs more than humans": lambda tmp: {"extra": ["--refs", "9"], "where": "--refs 9"},
    "human fps zero": lambda tmp: {"extra": ["--human-fps", "0"], "where": "human-fps"},
    "output equals input": lambda tmp: {"out": "robot", "where": "same file"},
}


def _run_and_check(cli, tmp_path, argv, out: Path, where: str, existing: bool, out_is_input=False):
    before = out.read_bytes() if out_is_input else None
    if existing:  # with --force: a command that fails still leaves the old output whole
        out.write_text("previous contents")
        argv = [*argv, "--force"]
    rc, _stdout, err = cli(*argv)
    lines = err.strip().splitlines()
    assert rc != 0
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert where in lines[0], lines[0]
    if existing:
        assert out.read_text() == "previous contents"
    elif out_is_input:
        assert out.read_bytes() == before
    else:
        assert not out.exists()
    assert not list(tmp_path.glob(".*.tmp"))


def _cases(table: dict) -> list[tuple[str, bool]]:
    """Every case without and with a pre-existing output (not where the output is an input)."""
    return [
        (c, e) for c in table for e in (False, True) if not (e and c.startswith("output equals"))
    ]


@pytest.mark.parametrize(("case", "existing"), _cases(TEMPO_CASES))
def test_tempo_bad_input(tmp_path, cli, case, existing):
    spec = {
        "robot": good_robot(tmp_path),
        "human": write_csv(tmp_path / "human.csv", GOOD_HUMAN),
        "extra": [],
    }
    spec.update(TEMPO_CASES[case](tmp_path))
    out = spec["robot"] if spec.get("out") == "robot" else tmp_path / "tempo.csv"
    argv = ["tempo", spec["robot"], spec["human"], "-o", out, *spec["extra"]]
    _run_and_check(cli, tmp_path, argv, out, spec["where"], existing, "out" in spec)
    if "file" in spec["where"] or spec["where"].startswith(("line", "demo", "/data")):
        src = spec["human"] if case.startswith("csv") else spec["robot"]
        assert str(src) in cli(*argv, "--force")[2]


def _tempo_table(text, where):
    def edit(tmp):
        return {"tempo": write_csv(tmp / "tempo.csv", text), "where": where}

    return edit


GOOD_TEMPO = "demo,phase,tempo\ndemo_0,0,2.0\ndemo_0,1,1.5\ndemo_1,0,1.0\ndemo_1,1,3.25"


def _nan_actions(value):
    def edit(tmp):
        r = good_robot(tmp)
        with h5py.File(r, "a") as f:
            a = f["data/demo_1/actions"][()]
            a[5, 1] = value
            f["data/demo_1/actions"][...] = a
        return {"robot": r, "where": "step 5"}

    return edit


RETIME_CASES = {
    "robot missing": _robot_missing,
    "robot not hdf5": _robot_not_hdf5,
    "episode without actions": _robot_no_actions,
    "boundaries not increasing": _set_boundaries([0, 5, 5, 8]),
    "nan actions": _nan_actions(np.nan),
    "inf actions": _nan_actions(np.inf),
    "tempo below 1": _tempo_table(GOOD_TEMPO.replace("3.25", "0.5"), "line 5"),
    "tempo not a number": _tempo_table(GOOD_TEMPO.replace("3.25", "fast"), "line 5"),
    "tempo nan": _tempo_table(GOOD_TEMPO.replace("3.25", "nan"), "line 5"),
    "tempo missing episode": _tempo_table("demo,phase,tempo\ndemo_0,0,2.0\ndemo_0,1,1.5", "demo_1"),
    "tempo missing phase": _tempo_table(GOOD_TEMPO.rsplit("\n", 1)[0], "phase(s) [1]"),
    "tempo missing column": _tempo_table("demo,phase\ndemo_0,0", "line 1"),
    "tempo unknown phase": _tempo_table(GOOD_TEMPO + "\ndemo_1,7,2.0", "out of range"),
    "tempo table missing": lambda tmp: {"tempo": tmp / "none.csv", "where": "no such file"},
    "horizon below 1": lambda tmp: {"extra": ["--horizon", "0"], "where": "--horizon"},
    "factor below 1": lambda tmp: {
        "extra": ["--factor", "0.5"],
        "tempo": None,
        "where": "--factor",
    },
    "tempo and factor": lambda tmp: {"extra": ["--factor", "2"], "where": "exactly one"},
    "output equals input": lambda tmp: {"out": "robot", "where": "same file"},
    "output equals tempo": lambda tmp: {"out": "tempo", "where": "same file"},
}


@pytest.mark.parametrize(("case", "existing"), _cases(RETIME_CASES))
def test_retime_bad_input(tmp_path, cli, case, existing):
    spec = {
        "robot": good_robot(tmp_path),
        "tempo": write_csv(tmp_path / "tempo.csv", GOOD_TEMPO),
        "extra": [],
    }
    spec.update(RETIME_CASES[case](tmp_path))
    out = {"robot": spec["robot"], "tempo": spec["tempo"]}.get(spec.get("out"), tmp_path / "out.h5")
    argv = ["retime", spec["robot"], "-o", out, *spec["extra"]]
    if spec["tempo"] is not None:
        argv += ["--tempo", spec["tempo"]]
    _run_and_check(cli, tmp_path, argv, out, spec["where"], existing, "out" in spec)


def test_inputs_never_modified_by_failures(tmp_path, cli):
    robot = make_robot_file(tmp_path / "r.h5", episodes=2, seed=0)
    human = make_human_table(tmp_path / "h.csv", demos=3)
    copy = tmp_path / "copy.h5"
    shutil.copy(robot, copy)
    with h5py.File(robot, "a") as f:
        f["data/demo_1/actions"][3, 0] = np.nan
    snapshot = robot.read_bytes(), human.read_bytes()
    assert cli("tempo", robot, human, "-o", tmp_path / "t.csv")[0] == 0  # tempo ignores actions
    rc, _, err = cli("retime", robot, "--tempo", tmp_path / "t.csv", "-o", tmp_path / "o.h5")
    assert rc == 1 and "demo_1" in err and "NaN" in err
    assert (robot.read_bytes(), human.read_bytes()) == snapshot
    assert not (tmp_path / "o.h5").exists()


def test_unwritable_output_folder(tmp_path, cli, robot_file):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc, _, err = cli("retime", robot_file, "--factor", 2, "-o", blocker / "sub" / "o.h5")
    assert rc == 1 and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_messages_name_what_is_wrong(tmp_path, cli, robot_file, human_file):
    """A folder as an input file, a file as a run folder, collect into a used folder."""
    rc, _, err = cli("tempo", tmp_path, human_file, "-o", tmp_path / "t.csv")
    assert rc == 1 and "is a folder; expected a robot HDF5 file" in err
    rc, _, err = cli("tempo", robot_file, tmp_path, "-o", tmp_path / "t.csv")
    assert rc == 1 and "is a folder; expected a CSV phase table" in err
    (tmp_path / "afile").write_text("x")
    rc, _, err = cli("train", robot_file, "-o", tmp_path / "afile" / "run", "--steps", 1)
    assert rc == 2 and "is a file; a run goes into a folder" in err
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "robot.h5").write_text("x")
    rc, _, err = cli("collect", "--task", "block", "-o", tmp_path / "used", "--robot-demos", 1)
    assert rc == 2 and "already holds robot.h5" in err and "--overwrite" in err
    assert (tmp_path / "used" / "robot.h5").read_text() == "x"


def test_option_errors_in_the_tools_words(tmp_path, cli, robot_file):
    rc, _, err = cli("train", robot_file, "-o", tmp_path / "r", "--backbone", "foo")
    assert rc == 2 and "'foo' is not one of 'dit', 'mlp'" in err and "Value error" not in err
    rc, _, err = cli("eval", tmp_path / "r", "--flow-steps", "0")
    # typer's own click words it "not in the range x>=1"; either way no pydantic wording
    assert (
        rc == 2 and ("expected a number >= 1" in err or "x>=1" in err) and "Input should" not in err
    )
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "r").exists()
    rc, _, err = cli("train", robot_file, "-o", tmp_path / "r", "--steps", "1.5")
    assert rc == 2 and "'--steps'" in err and "integer" in err and "Input should" not in err
