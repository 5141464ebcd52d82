"""Closed-loop evaluation of trained policies: reports, determinism, paired tests, bad input."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from egospeedup.errors import UsageError
from egospeedup.eval.runner import EvalConfig, evaluate_runs
from egospeedup.eval.stats import ClosedLoopTrial, aggregate, paired_t_test
from egospeedup.policy.train import train
from egospeedup.sim.tasks.base import ARM_FAILURES


def test_paired_t_test_hand_computed():
    # d = [1, 2, 3, 3]: mean 2.25, sd 0.957427, t = 2.25 / (0.957427 / 2) = 4.70008, df 3
    r = paired_t_test([1, 2, 3, 4], [0, 0, 0, 1])
    assert r["n"] == 4 and r["mean_diff"] == pytest.approx(2.25)
    assert r["t"] == pytest.approx(4.70008, abs=1e-4)
    assert r["p"] == pytest.approx(0.01823, abs=2e-4)  # t-table, df = 3
    assert paired_t_test([1, 1], [1, 1])["p"] == 1.0
    assert paired_t_test([1], [0])["p"] is None


def test_aggregate_speedup_and_pairs():
    T = lambda run, c, ok, t: ClosedLoopTrial(
        run, c, 0, ok, t, None if ok else "picking", 10, 0.1, 0.9
    )
    trials = [
        T(0, 0, True, 10.0),
        T(0, 1, True, 12.0),
        T(0, 2, False, None),
        T(1, 0, True, 5.0),
        T(1, 1, True, 6.0),
        T(1, 2, True, 7.0),
    ]
    a = aggregate(trials, 2, ("picking", "unstable_placement"))
    assert a[0]["mean_time"] == pytest.approx(11.0) and a[1]["mean_time"] == pytest.approx(6.0)
    assert a[1]["speedup"] == pytest.approx(11.0 / 6.0)
    assert a[0]["failures"] == {"picking": 1, "unstable_placement": 0}
    assert a[1]["t_test_time"]["n"] == 2  # only pairs where both succeeded
    assert a[1]["t_test_success"]["n"] == 3
    assert a[0]["inference_fraction"] == pytest.approx(0.1)


def test_eval_report_fields_and_reproducibility(tiny_run, cli):
    out = tiny_run / "rep"
    rc, stdout, err = cli(
        "eval",
        tiny_run / "run",
        tiny_run / "run",
        "--task",
        "block",
        "--trials",
        1,
        "--seeds",
        0,
        "--seeds",
        1,
        "-o",
        out,
    )
    assert rc == 0, err
    assert "closed-loop" in stdout
    rep = json.loads((out / "eval.json").read_text())
    assert len(rep["trials"]) == 2 * 2 and len(rep["runs"]) == 2
    t = rep["trials"][0]
    assert {"run", "seed", "config", "success", "time", "failure"} <= set(t)
    assert t["failure"] in (None, "picking", "unstable_placement", "timeout", *ARM_FAILURES)
    assert {"end_phase", "end_time", "stop", "limited_steps", "peak_lag"} <= set(t)
    assert rep["provenance"]["config"]["arm"]["accel"] == [40.0] * 6
    assert rep["provenance"]["inputs"]
    for method in rep["provenance"]["inputs"].values():
        for r in method["runs"]:
            assert len(r["checkpoint_sha256"]) == 64 and len(r["data_sha256"]) == 64
            assert r["trained_steps"] == r["steps"] == 20
    assert {"label", "trials", "successes", "success_rate", "mean_time", "speedup"} <= set(
        rep["runs"][0]
    )
    assert rep["runs"][0]["trials"] == 2 and "timed_out" in t
    for f in ("success_time.png", "failures.png"):
        assert (out / f).stat().st_size > 0
    md = (out / "table.md").read_text().splitlines()
    row = next(r for r in md if r.startswith("| ") and not r.startswith(("| run ", "| ---")))
    a = rep["runs"][0]
    assert row.split(" | ")[1].startswith(f"{a['successes']}/{a['trials']} (")  # the same numbers
    assert md[2].startswith("| run | succ. | mean (s) | med. (s) | speedup |")
    again = evaluate_runs([tiny_run / "run"], EvalConfig("block", trials=1, seeds=(0, 1)))
    strip = lambda ts: [
        {k: v for k, v in x.items() if not k.endswith("_s") and k != "run"} for x in ts
    ]
    assert strip(again["trials"]) == strip(rep["trials"][:2])


def test_workers_do_not_change_results(tiny_run):
    one = evaluate_runs([tiny_run / "run"], EvalConfig("block", trials=2, workers=1))
    two = evaluate_runs([tiny_run / "run"], EvalConfig("block", trials=2, workers=2))
    key = lambda r: [
        (t["config"], t["seed"], t["success"], t["time"], t["failure"], t["steps"])
        for t in r["trials"]
    ]
    assert key(one) == key(two)


@pytest.mark.parametrize(
    "case", ["no checkpoint", "other task", "action size", "zero trials", "unknown task"]
)
def test_bad_input(tiny_run, tmp_path, cli, case):
    run = tiny_run / "run"
    args = {
        "no checkpoint": ["eval", tmp_path, "--task", "block"],
        "other task": ["eval", run, "--task", "rope"],
        "action size": ["eval", "{toy}", "--task", "block"],
        "zero trials": ["eval", run, "--task", "block", "--trials", 0],
        "unknown task": ["eval", run, "--task", "cube"],
    }[case]
    if case == "action size":
        from tests.test_policy import small_cfg, toy_file

        train(
            toy_file(tmp_path / "toy.h5"), tmp_path / "toy", small_cfg(steps=2, checkpoint_every=2)
        )
        args[1] = tmp_path / "toy"
    rc, _, err = cli(*args, "-o", tmp_path / "rep")
    assert rc != 0 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "rep").exists()
    expect = {
        "no checkpoint": "not a run folder",
        "other task": "another task",
        "action size": "the UR5e takes 7",
        "zero trials": "--trials",
        "unknown task": "'cube'",
    }[case]
    assert expect in err, err


def test_a_folder_of_seed_runs_is_one_pooled_method(tiny_run, tmp_path):
    """RUN/seed0, RUN/seed1 pool into one method; trials pair by (config, seed index, seed)."""
    import shutil

    pooled = tmp_path / "method"
    for k in (0, 1):
        shutil.copytree(tiny_run / "run", pooled / f"seed{k}")
    rep = evaluate_runs([tiny_run / "run", pooled], EvalConfig("block", trials=2, seeds=(0,)))
    assert [r["label"] for r in rep["runs"]] == ["run", "method"]
    assert rep["runs"][1]["trials"] == 4 and rep["runs"][0]["trials"] == 2
    members = sorted((t["config"], t["member"]) for t in rep["trials"] if t["run"] == "method")
    assert members == [(0, 0), (0, 1), (1, 0), (1, 1)]
    # member 0 of the pooled method is the same run: its trials equal the single run's
    single = {t["config"]: t["success"] for t in rep["trials"] if t["run"] == "run"}
    first = {
        t["config"]: t["success"]
        for t in rep["trials"]
        if t["run"] == "method" and t["member"] == 0
    }
    assert single == first
    assert rep["runs"][1]["t_test_success"]["n"] == 2  # only the pairs both methods have


def test_incomplete_run_is_refused_unless_allowed(tiny_run, tmp_path, cli):
    import shutil

    import torch

    run = tmp_path / "half"
    shutil.copytree(tiny_run / "run", run)
    ck = torch.load(run / "checkpoint.pt", weights_only=True)
    ck["step"] = 5
    torch.save(ck, run / "checkpoint.pt")
    rc, _, err = cli("eval", run, "--task", "block", "--trials", 1, "-o", tmp_path / "rep")
    assert rc == 1 and "stopped at step 5 of 20" in err and "--allow-incomplete" in err
    rc, _, err = cli(
        "eval", run, "--task", "block", "--trials", 1, "--allow-incomplete", "-o", tmp_path / "r2"
    )
    assert rc == 0 and "warning" in err
    rep = json.loads((tmp_path / "r2" / "eval.json").read_text())
    assert rep["provenance"]["inputs"]["half"]["runs"][0]["trained_steps"] == 5


def test_eval_config_validated_once():
    from egospeedup.errors import UsageError

    c = EvalConfig("rope", trials=3, seeds=[2, 0])
    assert c.seeds == (2, 0) and c.record(40.0)["seeds"] == [2, 0]
    assert c.record(40.0)["time_limit_s"] == 40.0 and "confirm_s" in c.record(40.0)
    assert EvalConfig("block", seeds=()).seeds == (0,)
    for kw, needle in [
        ({"trials": 0}, "--trials"),
        ({"workers": 0}, "--workers"),
        ({"action_steps": 0}, "--action-steps"),
        ({"video": -1}, "--video"),
        ({"flow_steps": 0}, "--flow-steps"),
        ({"seeds": (1, 1)}, "repeats"),
        ({"seeds": (-1,)}, "--seeds"),
    ]:
        with pytest.raises(UsageError, match=needle):
            EvalConfig("block", **kw)
    with pytest.raises(UsageError, match="block"):  # lists the valid tasks
        EvalConfig("cube")


def test_trial_plan_pairs_methods():

    from egospeedup.eval.runner import PolicyRow, plan_trials

    rows = [PolicyRow("a", (None,), {}), PolicyRow("b", (None, None), {})]
    specs = plan_trials(rows, EvalConfig("block", trials=2, seeds=(0, 3)), None)
    a = [(s.config, s.member, s.seed) for s in specs if s.run == 0]
    b = [(s.config, s.member, s.seed) for s in specs if s.run == 1]
    assert a == [(0, 0, 0), (0, 0, 3), (1, 0, 0), (1, 0, 3)]
    assert len(b) == 8 and set(a) <= set(b)  # member 0 of b pairs with a's trials
    same = {(s.config, s.seed): s.sampling_seed for s in specs}
    assert all(s.sampling_seed == same[(s.config, s.seed)] for s in specs)  # same noise
    assert all(s.video_path is None for s in specs)


def test_rollout_observer_sees_every_step_and_changes_nothing(tiny_run):
    from egospeedup.eval.rollout import TrialSpec, rollout
    from egospeedup.eval.runner import ToolPolicy, _Worker
    from egospeedup.sim.tasks import eval_configs

    cfg = EvalConfig("block", trials=1)
    worker = _Worker("block", [(ToolPolicy(str(tiny_run / "run"), cfg),)], cfg)
    spec = TrialSpec(0, 0, 0, eval_configs("block", 1)[0], 0)
    seen = []
    traced = rollout(
        worker.policies[0][0], worker.env, spec, observer=lambda a, o: seen.append((a, o))
    )
    plain = rollout(worker.policies[0][0], worker.env, spec)
    assert len(seen) == traced.steps and traced.steps > 0
    assert (traced.success, traced.time, traced.failure, traced.steps) == (
        plain.success,
        plain.time,
        plain.failure,
        plain.steps,
    )
    assert {"gripper", "tcp_pos", "block_rel"} <= set(seen[0][1]) and len(seen[0][0]) == 7
    # the grasp timing of every record is read-only too: the same with an observer or not
    from egospeedup.eval.grasp import FIELDS

    assert traced.grasp == plain.grasp
    assert set(plain.grasp) == {"closed", "reopen", *FIELDS}


def _grasp_trace():
    bench = Path(__file__).resolve().parents[1] / "bench" / "grasp_trace.py"
    spec = importlib.util.spec_from_file_location("grasp_trace", bench)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_grasp_trace_target_gaps_hand_computed(tmp_path):
    # one episode, close at step 10, lift (place) at 20; tempo 2 in approach, 1 after, H = 16.
    # Window t = 9: sources 9 + 2(j+1) - 1 = 10 + 2j: close at j = 0, lift at j = 5 -> 5;
    # every approach window likewise 5 (the two are 10 recorded steps apart); the window
    # at the close (t = 10, v = 1): sources 10 + j, lift at j = 10 -> 10.
    import h5py
    import numpy as np

    T = 40
    actions = np.zeros((T, 7))
    actions[10:30, 6] = 1.0
    path = tmp_path / "r.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("data")
        g.attrs["phase_names"] = ["approach", "grasp", "place", "release"]
        d = g.create_group("demo_0")
        d.attrs["phase_boundaries"] = [0, 10, 20, 30, 40]
        d["actions"] = actions
        d["tempo"] = np.where(np.arange(T) < 10, 2.0, 1.0)
        d["action_chunks"] = np.zeros((T, 16, 7))
    gaps = _grasp_trace().target_gaps(path)
    assert gaps["approach"].tolist() == [5] * 10
    assert gaps["grasp"].tolist() == [10]


@pytest.mark.parametrize(
    "option, value, says",
    [
        ("--accel-limit", "0", "--accel-limit must be a finite number > 0"),
        ("--accel-limit", "-5", "--accel-limit must be a finite number > 0"),
        ("--jerk-limit", "0", "--jerk-limit must be a finite number > 0"),
        ("--speed-tolerance", "-0.1", "--speed-tolerance must be >= 0"),
        ("--tcp-stop", "0", "--tcp-stop must be a finite speed > 0"),
    ],
)
def test_eval_bad_arm_limit_is_one_line_and_runs_nothing(tiny_run, cli, option, value, says):
    out = tiny_run / f"bad{option}{value}"
    rc, _, err = cli(
        "eval", tiny_run / "run", "--task", "block", "--trials", 1, option, value, "-o", out
    )
    assert rc != 0 and says in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_first_config_plans_another_range_of_the_same_configurations():
    from egospeedup.eval.runner import PolicyRow, plan_trials
    from egospeedup.sim.tasks import eval_configs

    rows = [PolicyRow("a", (None,), {})]
    specs = plan_trials(rows, EvalConfig("block", trials=3, first_config=50), None)
    assert [s.config for s in specs] == [50, 51, 52]
    assert specs[1].config_dict == eval_configs("block", 52)[51]  # the same configuration
    assert "first_config" not in EvalConfig("block").record(40.0)
    assert EvalConfig("block", first_config=50).record(40.0)["first_config"] == 50
    with pytest.raises(UsageError, match="first-config"):
        EvalConfig("block", first_config=-1)
