"""Execution-time speed-ups: the equations by hand, the tempo table, the online phase
against `segment`, the Policy's resampled chunk, the substep observation, the executed
speeds, tempo 1 against today's trials, and the CLI's refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from egospeedup.errors import InputError, UsageError
from egospeedup.execution import (
    ExecTempo,
    PhaseSchema,
    PhaseTracker,
    entries_per_plan,
    exec_chunk,
    exec_indices,
    interpolated_history,
    parse_exec_tempo,
)
from egospeedup.segment import object_points, segment_events
from egospeedup.sim.tasks import phase_names
from egospeedup.tempo import phase_of_step

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "data" / "policies" / "block" / "nominal"
BLOCK = phase_names("block")


# ------------------------------------------------------------------------ the maths
@pytest.mark.parametrize(
    ("v", "expected"),
    [(1.0, 8), (2.0, 4), (3.0, 3), (2.16, 4), (4.0, 2), (5.0, 2), (6.0, 1), (16.0, 1)],
)
def test_entries_per_plan_keep_the_replan_interval(v, expected):
    # n = floor(8 / v + 1/2), at most floor(16 / v), at least 1
    assert entries_per_plan(v, 8, 16) == expected


def test_entries_per_plan_never_index_past_the_chunk():
    # K = 16 at v = 1.5: 16 / 1.5 = 10.7 -> 11, but (11) * 1.5 - 1 = 15.5 > 15: 10 kept
    assert entries_per_plan(1.5, 16, 16) == 10
    with pytest.raises(UsageError, match=">= 1"):
        entries_per_plan(0.5, 8, 16)


def test_exec_indices_are_eq2_for_one_window():
    np.testing.assert_allclose(exec_indices(2.0, 4), [1, 3, 5, 7])
    np.testing.assert_allclose(exec_indices(2.5, 3), [1.5, 4.0, 6.5])
    np.testing.assert_array_equal(exec_indices(1.0, 8), np.arange(8))


def test_exec_chunk_interpolates_the_predicted_chunk_by_hand():
    chunk = np.arange(16, dtype=np.float32)[:, None] * np.array([1.0, 10.0], np.float32)
    out = exec_chunk(chunk, 2.5, 3)
    np.testing.assert_allclose(out, [[1.5, 15.0], [4.0, 40.0], [6.5, 65.0]])
    assert out.dtype == np.float32
    np.testing.assert_array_equal(exec_chunk(chunk, 1.0, 8), chunk[:8])  # v = 1: the prefix
    np.testing.assert_allclose(exec_chunk(chunk, 20.0, 1), [[15.0, 150.0]])  # clamped


def test_interpolated_history_by_hand():
    h = np.array([[0.0], [10.0]])
    np.testing.assert_allclose(interpolated_history(h, 2.0, 2), [[5.0], [10.0]])
    np.testing.assert_array_equal(interpolated_history(h, 1.0, 2), h)
    h3 = np.array([[0.0], [10.0], [20.0]])
    np.testing.assert_allclose(interpolated_history(h3, 2.0, 3), [[10.0], [15.0], [20.0]])
    np.testing.assert_allclose(interpolated_history(h3, 4.0, 3), [[15.0], [17.5], [20.0]])
    # o(t) + (o(t-1) - o(t)) / v, the formula for two observations
    np.testing.assert_allclose(interpolated_history(h, 3.0, 2)[0], 10.0 + (0.0 - 10.0) / 3)


# ------------------------------------------------------------------------ the tempo
def _tempo_table(path: Path, rows: list[tuple]) -> Path:
    lines = ["demo,phase,tempo,phase_name"] + [",".join(map(str, r)) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_tempo_table_gives_each_phase_its_mean(tmp_path):
    rows = [(f"demo_{e}", p, 1.0 + p + e, BLOCK[p]) for e in range(2) for p in range(4)]
    et = parse_exec_tempo(str(_tempo_table(tmp_path / "t.csv", rows)), BLOCK, "interpolated")
    assert et.tempi == (1.5, 2.5, 3.5, 4.5) and et.per_phase
    assert et.tempo(0) == 1.5 and et.tempo(3) == 4.5
    assert et.observe_back(0.1) == ()
    sub = parse_exec_tempo(str(tmp_path / "t.csv"), BLOCK, "substep")
    assert sub.observe_back(0.1) == pytest.approx((0.1 / 1.5, 0.1 / 2.5, 0.1 / 3.5, 0.1 / 4.5))


def test_the_bundled_tempo_table_reads(tmp_path):
    from egospeedup.tempotable import TempoConfig, estimate_tempo, write_tempo_table

    path = write_tempo_table(
        tmp_path / "tempo.csv",
        estimate_tempo(
            ROOT / "data" / "block" / "robot.h5",
            ROOT / "data" / "block" / "human.csv",
            TempoConfig(),
        ),
    )
    et = parse_exec_tempo(str(path), BLOCK)
    assert len(et.tempi) == 4 and et.tempi[0] > 2.0 and all(v >= 1 for v in et.tempi)


@pytest.mark.parametrize("bad", ["0.5", "nan", "inf", "-2", "no_such_file.csv"])
def test_bad_numbers_are_refused(bad):
    with pytest.raises(UsageError, match="exec-tempo"):
        parse_exec_tempo(bad, BLOCK)


def test_bad_tables_are_refused(tmp_path):
    phases = tmp_path / "human.csv"
    phases.write_text("demo,phase,start,end\nh0,approach,0,10\n")
    with pytest.raises(InputError, match="phase table"):
        parse_exec_tempo(str(phases), BLOCK)
    short = _tempo_table(tmp_path / "s.csv", [("d", p, 2.0, BLOCK[p]) for p in range(3)])
    with pytest.raises(InputError, match="no tempo for phase"):
        parse_exec_tempo(str(short), BLOCK)
    named = _tempo_table(tmp_path / "n.csv", [("d", p, 2.0, "x") for p in range(4)])
    with pytest.raises(InputError, match="named 'x'"):
        parse_exec_tempo(str(named), BLOCK)
    low = _tempo_table(tmp_path / "l.csv", [("d", p, 0.5, BLOCK[p]) for p in range(4)])
    with pytest.raises(InputError, match="line 2"):
        parse_exec_tempo(str(low), BLOCK)
    with pytest.raises(UsageError, match="exec-history"):
        ExecTempo((2.0,), history="sideways")


# ------------------------------------------------------------------------ the phase
def _tracked_phases(grip: np.ndarray, obs: np.ndarray, key: str) -> np.ndarray:
    tr = PhaseTracker(PhaseSchema.four_phase(BLOCK), key)
    out = []
    for t in range(len(grip)):
        tr.observe({key: obs[t]})
        out.append(tr.executed(grip[t]))
    return np.array(out)


def test_the_online_phase_is_segments_phase_on_recorded_episodes():
    import h5py

    with h5py.File(ROOT / "data" / "block" / "robot.h5", "r") as f:
        for name in list(f["data"])[:8]:
            g = f["data"][name]
            grip = g["actions"][:, -1]
            obs = g["obs"]["block_poses"][()]
            b = segment_events(grip, object_points("block_poses", obs))
            np.testing.assert_array_equal(
                _tracked_phases(grip, obs, "block_poses"), phase_of_step(b), err_msg=name
            )


def test_the_online_phase_on_synthetic_events():
    rng = np.random.default_rng(0)
    for _ in range(20):
        T = 80
        close, onset, open_ = sorted(rng.choice(np.arange(3, T - 2), 3, replace=False))
        grip = np.zeros(T)
        grip[close:open_] = 1.0
        pts = np.zeros((T, 2, 3)) + rng.normal(0, 1e-4, (T, 2, 3))
        pts[onset:, 1, 0] += 0.02 + 0.001 * np.arange(T - onset)
        obs = pts.reshape(T, 6)
        b = segment_events(grip, object_points("rope_keypoints", obs))
        got = _tracked_phases(grip, obs, "rope_keypoints")
        np.testing.assert_array_equal(got, phase_of_step(b))


# ------------------------------------------------------------------------ the policy
def _obs_of_demo(policy, step: int = 10):
    import h5py

    with h5py.File(ROOT / "data" / "block" / "robot.h5", "r") as f:
        g = f["data"]["demo_0"]["obs"]
        return {k: g[k][step] for k in g}


def test_the_policy_executes_the_resampled_chunk():
    from egospeedup.policy.policy import Policy

    fast = Policy(NOMINAL, seed=5, exec_tempo=ExecTempo((2.5,)))
    ref = Policy(NOMINAL, seed=5)
    obs = _obs_of_demo(ref)
    first = fast.act(obs)
    chunk = ref.predict(np.stack([ref.flatten(obs)] * ref.obs_steps))
    expected = exec_chunk(chunk, 2.5, entries_per_plan(2.5, 8, 16))  # 3 entries
    np.testing.assert_allclose(first, expected[0], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(fast.act(obs), expected[1], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(fast.act(obs), expected[2], rtol=1e-6, atol=1e-6)
    assert not fast.executor.queued and fast.observe_back() == ()  # the next act re-plans


def test_tempo_one_is_todays_policy():
    from egospeedup.policy.policy import Policy

    p = Policy(NOMINAL, exec_tempo=ExecTempo((1.0,), history="interpolated"))
    assert p.exec_tempo is None  # the plain path, bit for bit


def test_the_substep_history_asks_for_the_state_and_uses_it():
    from egospeedup.policy.policy import Policy

    p = Policy(NOMINAL, seed=0, exec_tempo=ExecTempo((2.0,), history="substep"), ctrl_dt=0.1)
    obs = _obs_of_demo(p)
    for _ in range(4):  # one plan of 4 entries
        p.act(obs)
    assert p.observe_back() == (0.05,)
    with pytest.raises(UsageError, match="substep"):
        p.act(obs)  # a re-plan without the observation it asked for


@pytest.fixture(scope="module")
def block_env():
    from egospeedup.sim.env import UR5eEnv
    from egospeedup.sim.tasks import eval_configs

    env = UR5eEnv("block")
    return env, eval_configs("block", 2)


def test_the_environment_observes_within_the_period(block_env):
    import mujoco

    env, configs = block_env
    obs0 = env.reset_to(configs[0])
    action = np.r_[obs0["joint_pos"] + 0.05, 0.0]
    state = env.get_state()
    obs1 = env.step(action, observe_back=(0.1, 0.05, 0.0))
    past = env.past_observations
    np.testing.assert_array_equal(past[0.1]["joint_pos"], obs0["joint_pos"])
    np.testing.assert_array_equal(past[0.0]["joint_pos"], obs1["joint_pos"])
    # 0.05 s back: after 25 of the 50 physics steps, as stepping by hand gives (the
    # trajectory generator between the period's ramp and the servo, as the env runs it)
    from egospeedup.sim.servo import TrajectoryGenerator

    env.set_state(state)
    m, data = env.model, env.data
    q0 = data.ctrl[0:6].copy()
    delta = action[:6] - q0
    gen = TrajectoryGenerator(env.limits, env.sim_dt)
    gen.reset(q0, data.ctrl[6:12])
    for k in range(25):
        ref = q0 + (k + 1) / env.n_substeps * delta
        data.ctrl[0:6] = gen.step(
            ref.tolist(), (delta / env.ctrl_dt).tolist(), (q0 + delta).tolist()
        )
        data.ctrl[6:12] = gen.velocity
        mujoco.mj_step(m, data)
    np.testing.assert_allclose(past[0.05]["joint_pos"], env.observe()["joint_pos"], atol=1e-9)


def test_executed_speeds_are_recorded_and_the_cap_counted(block_env):
    env, configs = block_env
    obs = env.reset_to(configs[0])
    q = obs["joint_pos"].copy()
    for k in range(10):  # base joint at 1 rad/s: 0.1 rad per 0.1 s period
        env.step(np.r_[q + np.array([0.1 * (k + 1), 0, 0, 0, 0, 0]), 0.0])
    rec = env.speeds.record()
    # from rest the acceleration limit makes the arm lag the 1 rad/s reference at first;
    # it catches up a little faster, within the rated speed
    assert 0.9 < rec["peak_joint_speeds"][0] < 2.0 and rec["capped_steps"] == 0
    assert rec["limited_steps"] >= 1 and env.stop is None
    assert rec["peak_tcp_speed"] > 0.1 and rec["peak_joint_speed"] == max(rec["peak_joint_speeds"])
    env.step(np.r_[q + np.array([2.0, 0, 0, 0, 0, 0]), 0.0])  # 2 rad in 0.1 s: capped at pi rad/s
    assert env.speeds.capped_steps == 1
    env.reset_to(configs[0])
    assert env.speeds.record()["peak_joint_speed"] == 0.0


def _trials(report: dict) -> list[dict]:
    keep = ("config", "seed", "member", "success", "time", "failure", "steps", "peak_joint_speed")
    return [{k: t[k] for k in keep} for t in report["trials"]]


def test_exec_tempo_one_equals_todays_trials():
    from egospeedup.eval.runner import EvalConfig, evaluate_runs

    plain = evaluate_runs([NOMINAL], EvalConfig("block", trials=2))
    one = evaluate_runs([NOMINAL], EvalConfig("block", trials=2, exec_tempo="1"))
    assert _trials(plain) == _trials(one)
    assert one["provenance"]["config"]["execution"]["tempo"] == [1.0]
    assert "execution" not in plain["provenance"]["config"]
    assert all(t["peak_joint_speed"] > 0 for t in plain["trials"])


def test_a_faster_execution_finishes_sooner():
    from egospeedup.eval.runner import EvalConfig, evaluate_runs

    r = evaluate_runs(
        [NOMINAL],
        EvalConfig(
            "block", trials=2, exec_tempo="2", exec_history="interpolated", labels=("fast",)
        ),
    )
    assert r["runs"][0]["label"] == "fast"
    ok = [t for t in r["trials"] if t["success"]]
    assert ok and all(t["time"] < 10.0 for t in ok)  # Nominal takes ~12-13 s here


# ------------------------------------------------------------------------ the CLI
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--exec-tempo", "0.5"], "expected a finite number >= 1"),
        (["--exec-tempo", "fast"], "neither a number"),
        (["--exec-history", "substep"], "apply with --exec-tempo"),
        (["--exec-tempo", "2", "--label", "a", "--label", "b"], "--label given 2"),
        (["--exec-tempo", "2", "--exec-tempo", "2"], "repeats a tempo"),
        (["--exec-tempo", "1", "--exec-tempo", "0"], "expected a finite number >= 1"),
    ],
)
def test_the_cli_refuses_bad_execution_options(cli, tmp_path, args, message):
    rc, _, err = cli(
        "eval", NOMINAL, "--task", "block", "--trials", "1", "-o", tmp_path / "o", *args
    )
    assert rc != 0 and message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_the_cli_names_a_phase_table_given_as_a_tempo(cli, tmp_path):
    rc, _, err = cli(
        "eval", NOMINAL, "--task", "block", "--exec-tempo", ROOT / "data" / "block" / "human.csv"
    )
    assert rc == 1 and "human.csv" in err and "phase table" in err


# ------------------------------------------------------------------------ shipped policies
SHIPPED = sorted(
    (p.parent.name, p.name)
    for p in (ROOT / "data" / "policies" / "paper").glob("*/*")
    if p.is_dir()
)


@pytest.mark.parametrize("task, method", SHIPPED)
def test_shipped_policies_are_the_ones_the_tracked_rows_ran(task, method):
    """data/policies/paper/<task>/<method> holds the method's two policies (inference
    only, its task's budget), and every tracked evaluation on the limited arm
    (runs/paper/<task>/eval) that ran that folder ran exactly those files; Nominal's are
    the ones every exec_* row ran."""
    import json

    import torch
    import yaml

    from egospeedup.policy.checkpoint import INFERENCE_KEYS
    from egospeedup.provenance import sha256_file

    steps = yaml.safe_load((ROOT / "experiments" / "paper" / "config.yaml").read_text())["steps"]
    root = ROOT / "data" / "policies" / "paper" / task / method
    shas = {}
    for s in (0, 1):
        ck = torch.load(root / f"seed{s}" / "checkpoint.pt", weights_only=True)
        assert set(ck) == {*INFERENCE_KEYS, "exported_from"}
        cfg = json.loads((root / f"seed{s}" / "config.json").read_text())
        assert cfg["train"]["seed"] == s and cfg["train"]["steps"] == steps[task]
        shas[f"seed{s}"] = sha256_file(root / f"seed{s}" / "checkpoint.pt")
    ran = []
    for path in sorted((ROOT / "runs" / "paper" / task / "eval").glob("*/eval.json")):
        d = json.loads(path.read_text())
        (runs,) = [v["runs"] for v in d["provenance"]["inputs"].values()]
        if all(
            Path(r["run_dir"]).parent.as_posix().endswith(f"policies/paper/{task}/{method}")
            for r in runs
        ):
            got = {Path(r["run_dir"]).name: r["checkpoint_sha256"] for r in runs}
            assert got == shas, path
            ran.append(path.parent.name)
    if method == "nominal" and ran:
        assert {
            p.parent.name
            for p in (ROOT / "runs" / "paper" / task / "eval").glob("exec_*/eval.json")
        } <= set(ran)
