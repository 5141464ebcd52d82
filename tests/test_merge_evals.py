"""merge-evals: training seeds evaluated apart pool into the record one eval writes."""

from __future__ import annotations

import json

import pytest

from egospeedup.errors import UsageError
from egospeedup.eval.merge import merge_evaluations


def _record(members, *, trials=3, action_steps=8, labels=("nominal", "egospeedup")):
    """A closed-loop record of ``labels``, each with training seeds ``members`` (their
    seed numbers name the run folders and checkpoints); success is a fixed function of
    (label, training seed, configuration) so a pooled record can be checked by hand."""
    runs, inputs, out = [], {}, []
    for li, label in enumerate(labels):
        for c in range(trials):  # eval's order: configuration, training seed, sampling seed
            for j, s in enumerate(members):
                ok = (li + s + c) % 2 == 0
                out.append(
                    {
                        "run": label,
                        "config": c,
                        "seed": 0,
                        "member": j,
                        "success": ok,
                        "time": 10.0 - li - 0.5 * s if ok else None,
                        "failure": None if ok else "picking",
                        "steps": 100,
                        "inference_s": 0.1,
                        "physics_s": 0.1,
                        "video": None,
                        "timed_out": False,
                        "grasp": None,
                    }
                )
        dirs = [f"runs/{label}/seed{s}" for s in members]
        runs.append(
            {"label": label, "run_dirs": dirs, "failures": {"picking": 0, "unstable_placement": 0}}
        )
        inputs[label] = {
            "runs": [{"run_dir": d, "checkpoint_sha256": f"{label}-{d}"} for d in dirs]
        }
    config = {"task": "block", "trials": trials, "seeds": [0], "action_steps": action_steps}
    return {"provenance": {"config": config, "inputs": inputs}, "runs": runs, "trials": out}


def _write(path, rec):
    path.mkdir(parents=True)
    (path / "eval.json").write_text(json.dumps(rec))
    return path


def test_pooled_seeds_are_the_joint_record(tmp_path):
    joint = _record([0, 1, 2])
    a = _write(tmp_path / "a", _record([0, 1]))
    b = _write(tmp_path / "b", _record([2]))
    rec, aggs = merge_evaluations([a, b])
    assert rec["trials"] == joint["trials"]  # seed 2 is member 2, in eval's trial order
    assert [r["run_dirs"] for r in rec["runs"]] == [r["run_dirs"] for r in joint["runs"]]
    # by hand: nominal succeeds where (seed + config) is even: seeds 0, 2 at configs 0, 2;
    # seed 1 at config 1 -> 5 of 9; egospeedup the other 4
    assert [a["successes"] for a in aggs] == [5, 4]
    assert aggs[0]["trials"] == 9
    assert rec["provenance"]["command"] == "merge-evals"
    assert len(rec["provenance"]["config"]["merged_from"]) == 2
    assert [r["checkpoint_sha256"] for r in rec["provenance"]["inputs"]["nominal"]["runs"]] == [
        f"nominal-runs/nominal/seed{s}" for s in (0, 1, 2)
    ]


def test_refuses_the_same_policy_twice(tmp_path):
    a = _write(tmp_path / "a", _record([0, 1]))
    b = _write(tmp_path / "b", _record([1]))
    with pytest.raises(UsageError, match="same checkpoint"):
        merge_evaluations([a, b])


def test_refuses_different_settings_and_methods(tmp_path):
    a = _write(tmp_path / "a", _record([0]))
    b = _write(tmp_path / "b", _record([1], action_steps=4))
    with pytest.raises(UsageError, match="action_steps"):
        merge_evaluations([a, b])
    # the execution tempo read from another copy of the same table changes no trial
    ex = {"tempo": [2.0, 1.0], "history": "interpolated", "entries": None}
    e1, e2 = _record([0]), _record([1])
    e1["provenance"]["config"]["execution"] = {**ex, "source": "runs/a/tempo.csv"}
    e2["provenance"]["config"]["execution"] = {**ex, "source": "runs/b/tempo.csv"}
    merge_evaluations([_write(tmp_path / "e1", e1), _write(tmp_path / "e2", e2)])
    e2["provenance"]["config"]["execution"] = {**ex, "history": "recorded", "source": "x"}
    with pytest.raises(UsageError, match="execution"):
        merge_evaluations([_write(tmp_path / "e1b", e1), _write(tmp_path / "e3", e2)])
    c = _write(tmp_path / "c", _record([1], labels=("nominal",)))
    with pytest.raises(UsageError, match="same methods"):
        merge_evaluations([a, c])
    with pytest.raises(UsageError, match="at least two"):
        merge_evaluations([a])


def test_cli_writes_the_record_and_refuses_without_force(tmp_path):
    from typer.testing import CliRunner

    from egospeedup.cli import app

    a = _write(tmp_path / "a", _record([0, 1]))
    b = _write(tmp_path / "b", _record([2]))
    out = tmp_path / "pooled"
    res = CliRunner().invoke(app, ["merge-evals", str(a), str(b), "-o", str(out)])
    assert res.exit_code == 0, res.output
    rec = json.loads((out / "eval.json").read_text())
    assert rec["trials"] == _record([0, 1, 2])["trials"]
    assert (out / "table.md").is_file()
    res = CliRunner().invoke(app, ["merge-evals", str(a), str(b), "-o", str(out)])
    assert isinstance(res.exception, UsageError)  # the entry point prints it as one line
    assert "--force" in str(res.exception)
