"""The policies `make demo` ships are the tracked ones: the same checkpoints (by hash) and
the same trials as runs/diag/block/eval records."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
POLICIES = ROOT / "data" / "policies" / "block"
TRACKED = ROOT / "runs" / "diag" / "block" / "eval"
SHIPPED = ("nominal", "egospeedup", "egospeedup_obs")


def _tracked(label: str) -> dict:
    return json.loads((TRACKED / label / "eval.json").read_text())


@pytest.mark.parametrize("label", SHIPPED)
def test_a_shipped_policy_is_the_tracked_seed0_checkpoint(label):
    import torch

    from egospeedup.policy.checkpoint import INFERENCE_KEYS

    ck = torch.load(POLICIES / label / "checkpoint.pt", weights_only=True)
    assert set(ck) == {*INFERENCE_KEYS, "exported_from"}
    runs = _tracked(label)["provenance"]["inputs"][label]["runs"]
    seed0 = [r for r in runs if r["run_dir"].endswith("seed0")]
    assert len(seed0) == 1 and ck["exported_from"] == seed0[0]["checkpoint_sha256"]


def test_the_shipped_policies_give_the_tracked_trials(tmp_path, cli):
    """Trial for trial on the CPU model that recorded them. On another CPU model torch's
    float32 kernels round differently (other vector units), and a closed loop carries a
    last-bit difference into a slightly different trajectory: there the outcomes must
    agree and the times stay within a second."""
    from egospeedup.provenance import cpu_model

    rc, _, err = cli(
        "eval", *(POLICIES / m for m in SHIPPED), "--task", "block", "--trials", 2,
        "-o", tmp_path / "ev",
    )  # fmt: skip
    assert rc == 0, err
    got = json.loads((tmp_path / "ev" / "eval.json").read_text())["trials"]
    for label in SHIPPED:
        tracked = _tracked(label)
        same_cpu = tracked["provenance"].get("host_cpu") == cpu_model()
        want = {
            (t["config"], t["seed"]): t
            for t in tracked["trials"]
            if t["member"] == 0  # the seed-0 run
        }
        for t in (t for t in got if t["run"] == label):
            w = want[(t["config"], t["seed"])]
            assert (t["success"], t["failure"]) == (w["success"], w["failure"]), (label, t)
            if same_cpu:
                assert (t["time"], t["steps"]) == (w["time"], w["steps"]), (label, t["config"])
            elif t["success"]:
                assert abs(t["time"] - w["time"]) <= 1.0, (label, t["config"])


def test_an_exported_policy_cannot_be_resumed(tmp_path, cli):
    import shutil

    shutil.copytree(POLICIES / "egospeedup", tmp_path / "run")
    data = ROOT / "data" / "example" / "robot.h5"
    rc, _, err = cli("train", data, "-o", tmp_path / "run", "--resume", "--steps", 7000)
    assert rc == 2 and "exported for inference only" in err and "Traceback" not in err
