"""Adding a method with its own targets is one module plus one registry entry: a toy
method (``toy_method.py``) registered, trained a few steps through the one training loop,
its tempo profile read by ``report``, and evaluated in closed loop (docs/layout.md,
"Adding a method")."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from egospeedup import methods as M

ROBOT = "data/block/robot.h5"


@pytest.fixture
def one_tempo():
    from tests.toy_method import METHOD, OneTempo

    M.register_targets("one_tempo", OneTempo)
    M.register(METHOD)
    yield METHOD
    M.unregister(METHOD.label)
    M.unregister_targets("one_tempo")


def test_the_registry_refuses_clashes_and_unknown_families(one_tempo):
    with pytest.raises(ValueError, match="registered already"):
        M.register(one_tempo)
    with pytest.raises(ValueError, match="registered already"):
        M.register_targets("one_tempo", "somewhere:Else")
    from egospeedup.errors import UsageError
    from egospeedup.policy.config import TrainConfig

    with pytest.raises(UsageError, match="expected one of") as exc:
        M.targets_for(TrainConfig(targets="nope"))
    for family in ("chunks", "speedaug", "autospeed", "one_tempo"):
        assert family in str(exc.value)
    assert one_tempo.family == "one_tempo" and one_tempo.train == ("--targets", "one_tempo")
    assert one_tempo.tempo_source == "run"


def test_a_toy_method_trains_writes_its_tempo_and_evaluates(one_tempo, tmp_path, cli):
    from egospeedup.eval.figures import tempo_sources
    from egospeedup.eval.results import load_evaluation

    run = tmp_path / "one_tempo"
    code, _, err = cli(
        "train", ROBOT, "-o", run, *one_tempo.train, "--steps", "20", "--batch-size", "32",
        "--threads", "1",
    )  # fmt: skip
    assert code == 0, err
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["train"]["targets"] == "one_tempo"
    with h5py.File(run / "tempo_profile.h5") as f:
        tempos = np.concatenate([g["tempo"][()] for g in f["data"].values()])
    assert len(tempos) > 1000 and (tempos == 1.5).all()
    # the refusal of a retimed file comes from the family's own check
    code, _, err = cli("retime", ROBOT, "--factor", "2", "-o", tmp_path / "g2.h5")
    assert code == 0, err
    code, _, err = cli("train", tmp_path / "g2.h5", "-o", tmp_path / "bad", "--targets",
                       "one_tempo", "--steps", "2")  # fmt: skip
    assert code != 0 and "builds its chunks" in err

    code, _, err = cli(
        "eval", run, "--task", "block", "--trials", "2", "--workers", "1", "-o", tmp_path / "ev",
        "--label", "one_tempo",
    )  # fmt: skip
    assert code == 0, err
    d = json.loads((tmp_path / "ev" / "eval.json").read_text())
    assert len(d["trials"]) == 2 and {t["run"] for t in d["trials"]} == {"one_tempo"}
    e = load_evaluation(tmp_path / "ev")
    assert tempo_sources(e) == {"one_tempo": run / "tempo_profile.h5"}


def test_a_ranged_family_named_without_its_range_is_refused(cli, tmp_path):
    code, _, err = cli(
        "train", ROBOT, "-o", tmp_path / "r", "--targets", "speedaug", "--steps", "2"
    )
    assert code == 2 and "give --speed-aug LO:HI instead" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


def test_a_method_registered_at_run_time_reaches_its_group_and_table(one_tempo, tmp_path):
    """The registry's views (the workflow's groups, the report's tables) are computed
    from the registry, so a method registered after import is routed to its table."""
    from egospeedup.eval.report import table_names, write_report
    from tests.test_report import _eval

    assert one_tempo.label in M.GROUPS["beyond"] and one_tempo.label in M.select(["beyond"])
    assert one_tempo.label not in M.GROUPS["paper"]
    assert table_names("beyond")[one_tempo.label] == "One tempo 1.5x"
    ev = _eval(
        tmp_path / "b",
        "block",
        {
            "nominal": [(True, 10.0)] * 8,
            "egospeedup_obs": [(True, 7.0)] * 8,
            one_tempo.label: [(True, 6.0)] * 6 + [(False, None)] * 2,
        },
    )
    write_report([ev / "eval.json"], tmp_path / "report")
    beyond = (tmp_path / "report" / "table1_beyond.md").read_text()
    assert "One tempo 1.5x" in beyond
    assert "One tempo 1.5x" not in (tmp_path / "report" / "table1.md").read_text()
    M.unregister(one_tempo.label)
    assert one_tempo.label not in M.GROUPS["beyond"]
    M.register(one_tempo)  # the fixture unregisters it again
