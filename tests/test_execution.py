"""egospeedup.execution: the library a control loop calls. Eq. 2 on a chunk by hand,
rotations on the group, 3- and 5-phase schemas tracked online against segment-style
events, the executor with a policy of one's own and its refusals, the tool's trials
through it (tracked trials, trial for trial), and one eval call with several tempi."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from egospeedup.errors import InputError, UsageError
from egospeedup.execution import (
    ExecTempo,
    Executor,
    GripperDecoder,
    PhaseSchema,
    PhaseTracker,
    RotationSlice,
    exec_chunk,
    parse_exec_tempo,
    slerp,
)
from egospeedup.execution.rotations import quat_to_rotvec, rotvec_to_quat

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "data" / "policies" / "paper" / "block" / "nominal"
TRACKED = ROOT / "runs" / "paper" / "block" / "eval"


def test_importing_the_library_loads_neither_torch_nor_mujoco():
    code = (
        "import sys, egospeedup.execution; "
        "print(sorted(m for m in ('torch', 'mujoco', 'h5py') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# ------------------------------------------------------------------------ Eq. 2, rotations
def test_eq2_on_a_chunk_by_hand():
    chunk = np.arange(16, dtype=np.float64)[:, None] * np.array([1.0, -2.0])
    # v = 1.5, 3 entries: indices (j+1) 1.5 - 1 = 0.5, 2.0, 3.5
    np.testing.assert_allclose(exec_chunk(chunk, 1.5, 3), [[0.5, -1.0], [2.0, -4.0], [3.5, -7.0]])


def _rz(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def test_slerp_by_hand():
    q = slerp(_rz(0.0), _rz(np.pi / 2), 0.5)
    np.testing.assert_allclose(q, _rz(np.pi / 4), atol=1e-12)
    # the shorter arc: -q1 is the same rotation
    np.testing.assert_allclose(slerp(_rz(0.0), -_rz(np.pi / 2), 0.5), _rz(np.pi / 4), atol=1e-12)
    r = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(quat_to_rotvec(rotvec_to_quat(r)), r, atol=1e-12)


def test_rotation_vectors_are_interpolated_on_the_group_not_linearly():
    # yaw 170 deg then -170 deg (= 190 deg): the midpoint is the half turn, 180 deg; a
    # linear blend of the rotation vectors gives ~0, the identity (lerobot #3691)
    a, b = np.deg2rad(170.0), np.deg2rad(-170.0)
    chunk = np.zeros((4, 4))
    chunk[:, 3] = 7.0  # a gripper component, interpolated linearly
    chunk[0, :3] = [0.0, 0.0, a]
    chunk[1:, :3] = [0.0, 0.0, b]
    lin = exec_chunk(chunk, 1.5, 2)  # indices 0.5 and 2.0
    assert abs(lin[0, 2]) < 1e-9  # the linear sweep through the identity
    rot = exec_chunk(chunk, 1.5, 2, [RotationSlice(0, "rotvec")])
    assert np.linalg.norm(rot[0, :3]) == pytest.approx(np.pi, abs=1e-9)
    np.testing.assert_allclose(rot[1, :3], chunk[2, :3])  # a whole index: the entry itself
    np.testing.assert_allclose(rot[:, 3], 7.0)


def test_quaternion_components_stay_unit():
    chunk = np.zeros((3, 5))
    chunk[0, :4] = [0.0, 0.0, 0.0, 1.0]  # xyzw: identity
    chunk[1:, :4] = [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)]  # yaw 90 deg
    out = exec_chunk(chunk, 1.5, 1, [RotationSlice(0, "quat_xyzw")])  # index 0.5
    np.testing.assert_allclose(
        out[0, :4], [0.0, 0.0, np.sin(np.pi / 8), np.cos(np.pi / 8)], atol=1e-12
    )
    with pytest.raises(UsageError, match="rotation kind"):
        RotationSlice(0, "euler")
    with pytest.raises(UsageError, match="does not fit"):
        exec_chunk(chunk, 1.5, 1, [RotationSlice(3, "quat_wxyz")])


# ------------------------------------------------------------------------ phase schemas
def _segment_style(grip, pts, starts, tols):
    """The phases of every step, offline, by the schema's rules (the reference)."""
    T, P = len(grip), len(starts)
    closed = grip > 0.5
    out = np.zeros(T, int)
    p, anchor, was_closed = 0, pts[0], False
    for t in range(T):
        nxt = starts[p + 1] if p + 1 < P else None
        if nxt == "motion" and np.linalg.norm(pts[t] - anchor, axis=-1).max() > tols[p + 1]:
            p, anchor = p + 1, pts[t]
        out[t] = p
        ev = (
            "close"
            if closed[t] and not was_closed
            else "open"
            if was_closed and not closed[t]
            else None
        )
        was_closed = closed[t]
        q = p + 1
        while ev and q < P:
            if starts[q] == ev:
                p, anchor = q, pts[t]
                break
            if starts[q] != "motion":
                break
            q += 1
        out[t] = p
    return out


def _track(schema, grip, pts):
    tr = PhaseTracker(schema, "thing_keypoints")
    out = []
    for t in range(len(grip)):
        tr.observe({"thing_keypoints": pts[t].reshape(-1)})
        out.append(tr.executed(grip[t]))
    return np.array(out)


def test_a_three_phase_schema_tracked_online():
    schema = PhaseSchema.parse("reach,move:close,release:open")
    assert schema.starts == ("start", "close", "open") and not schema.needs_objects
    grip = np.r_[np.zeros(10), np.ones(20), np.zeros(10)]
    tr = PhaseTracker(schema)
    got = [(tr.observe({}), tr.executed(g))[1] for g in grip]
    assert got == [0] * 10 + [1] * 20 + [2] * 10  # the phase after each step
    # the carry runs at the move tempo, not the release's
    et = ExecTempo((3.0, 2.0, 1.5), schema.names)
    assert et.tempo(1) == 2.0


def test_a_five_phase_schema_tracked_online_against_the_offline_rules():
    schema = PhaseSchema.parse("approach,grasp:close,lift:motion,carry:motion@0.05,release:open")
    rng = np.random.default_rng(3)
    for _ in range(10):
        T = 90
        close, lift, carry, open_ = sorted(rng.choice(np.arange(5, T - 5), 4, replace=False))
        grip = np.zeros(T)
        grip[close:open_] = 1.0
        pts = np.zeros((T, 2, 3)) + rng.normal(0, 1e-4, (T, 2, 3))
        pts[lift:, 0, 2] += 0.02  # lifted 2 cm
        pts[carry:, 0, 0] += 0.06 + 0.001 * np.arange(T - carry)  # carried
        got = _track(schema, grip, pts)
        want = _segment_style(grip, pts, schema.starts, schema.motion_tolerance)
        np.testing.assert_array_equal(got, want)
        assert got.max() == 4 and (np.diff(got) >= 0).all()


def test_schema_refusals():
    with pytest.raises(UsageError, match="expected one of close, motion, open, external"):
        PhaseSchema.parse("a,b:wiggle")
    with pytest.raises(UsageError, match="repeats"):
        PhaseSchema.parse("a,a:close")
    with pytest.raises(UsageError, match="'start'"):
        PhaseSchema(("a", "b"), ("close", "open"))
    schema = PhaseSchema.parse("a,b:close")
    with pytest.raises(UsageError, match=r"not in the schema; expected 0\.\.1 or one of a, b"):
        schema.index("c")
    with pytest.raises(UsageError, match="object_key"):
        PhaseTracker(PhaseSchema.parse("a,b:motion"))


# ------------------------------------------------------------------------ the executor
class Ramp:
    """A policy of one's own: the chunk continues the last observation's value."""

    def __init__(self, horizon=8):
        self.horizon, self.calls = horizon, 0

    def __call__(self, history):
        self.calls += 1
        x = history[-1, 0]
        steps = np.arange(1, self.horizon + 1, dtype=np.float64)
        return np.stack([x + steps, np.where(x + steps > 5, 1.0, 0.0)], axis=1)


def test_the_executor_runs_a_callable_at_a_tempo():
    pol = Ramp()
    ex = Executor(pol, horizon=8, obs_steps=2, plan_steps=4, tempo=2.0, history="interpolated")
    ex.reset()
    out = [ex.step(np.array([0.0])) for _ in range(2)]
    # plan at 0: chunk [1..8]; v = 2, 2 entries: indices 1, 3 -> 2, 4
    np.testing.assert_allclose([a[0] for a in out], [2.0, 4.0])
    assert pol.calls == 1 and ex.queued == 0 and ex.last_tempo == 2.0
    plain = Executor(Ramp(), horizon=8, obs_steps=2, plan_steps=4)
    np.testing.assert_allclose([plain.step(np.array([0.0]))[0] for _ in range(4)], [1, 2, 3, 4])


def test_a_per_phase_tempo_from_the_caller_or_a_callable():
    et = ExecTempo((2.0, 4.0), ("free", "busy"))
    ex = Executor(Ramp(16), horizon=16, plan_steps=8, tempo=et)
    with pytest.raises(UsageError, match="needs the phase"):
        ex.step(np.array([0.0]))
    ex = Executor(Ramp(16), horizon=16, plan_steps=8, tempo=et)
    ex.step(np.array([0.0]), phase="busy")
    assert ex.last_tempo == 4.0 and ex.phase == 1
    with pytest.raises(UsageError, match="not in the schema"):
        Executor(Ramp(16), horizon=16, tempo=et).step(np.array([0.0]), phase="idle")
    seen = []

    def tempo(phase):
        seen.append(phase)
        return 1.0 + (phase or 0)

    schema = PhaseSchema.parse("reach,move:close")
    ex = Executor(Ramp(16), horizon=16, plan_steps=8, tempo=tempo, schema=schema)
    for _ in range(12):
        ex.step(np.array([0.0]))
    assert seen[0] == 0 and 1 in seen  # the ramp's gripper closes: the phase moves on


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: ExecTempo((0.5,)), "expected a finite number >= 1"),
        (lambda: Executor(Ramp(), horizon=8, tempo=0.9), "expected a finite number >= 1"),
        (lambda: Executor(Ramp(), horizon=8, plan_steps=9), "between 1 and the policy horizon 8"),
    ],
)
def test_the_executor_refuses_bad_settings(make, message):
    with pytest.raises(UsageError, match=message):
        make()


def test_the_executor_refuses_bad_chunks_and_observations():
    ex = Executor(lambda h: np.zeros((5, 2)), horizon=8, tempo=2.0)
    with pytest.raises(UsageError, match=r"shape \(5, 2\); expected \(8, 2\)"):
        ex.step(np.zeros(3))
    ex = Executor(lambda h: np.full((8, 2), np.nan), horizon=8)
    with pytest.raises(UsageError, match="NaN"):
        ex.step(np.zeros(3))
    ex = Executor(Ramp(), horizon=8, obs_keys=["joints"])
    with pytest.raises(UsageError, match="no joints"):
        ex.step({"camera": np.zeros(3)})
    et = ExecTempo((2.0, 2.0), ("a", "b"))
    ex = Executor(
        Ramp(), horizon=8, tempo=et, schema=PhaseSchema.parse("a,b:motion"), obs_keys=["q"]
    )
    with pytest.raises(UsageError, match="no object key"):
        ex.step({"q": np.zeros(2)})
    with pytest.raises(UsageError, match="not the schema's"):
        Executor(Ramp(), horizon=8, tempo=et, schema=PhaseSchema.parse("x,y:close"))
    with pytest.raises(UsageError, match="callable returned"):
        Executor(Ramp(), horizon=8, tempo=lambda p: 0.2).step(np.zeros(1))


def test_the_gripper_decoder_keeps_its_state():
    ex = Executor(
        lambda h: np.array([[0.0, g] for g in (0.7, 0.5, 0.3, 0.5)] * 2),
        horizon=8,
        gripper=GripperDecoder(index=1),
    )
    assert [ex.step(np.zeros(1))[1] for _ in range(4)] == [1.0, 1.0, 0.0, 0.0]


# ------------------------------------------------------------------------ tables and tasks
def test_a_table_made_for_another_task_is_refused(tmp_path):
    table = tmp_path / "tempo.csv"
    names = ("approach", "grasp", "place", "release")
    table.write_text(
        "demo,phase,tempo,phase_name\n" + "".join(f"d,{p},2.0,{n}\n" for p, n in enumerate(names))
    )
    (tmp_path / "tempo.csv.json").write_text(json.dumps({"config": {"task": "rope"}}))
    with pytest.raises(InputError, match=r"task 'rope'.*--force-table"):
        parse_exec_tempo(str(table), names, task="block")
    assert parse_exec_tempo(str(table), names, task="block", force_table=True).tempi == (2.0,) * 4
    assert parse_exec_tempo(str(table), names, task="rope").per_phase


# ------------------------------------------------------------------------ the tool through it
TRIAL_FIELDS = (
    "config", "seed", "member", "success", "time", "failure", "steps", "peak_joint_speed",
    "peak_tcp_speed", "limited_steps", "end_phase", "end_time", "phase_starts", "stop",
)  # fmt: skip


def _tracked(label: str, configs: set[int]) -> list[dict]:
    d = json.loads((TRACKED / label / "eval.json").read_text())
    return [{k: t[k] for k in TRIAL_FIELDS} for t in d["trials"] if t["config"] in configs]


def test_one_eval_call_gives_1x_and_the_human_tempo_trial_for_trial(tmp_path):
    """The shipped Nominal through the executor: at 1x the tracked Nominal trials, at the
    human's phase tempo with the rebuilt history the tracked exec_ego_interp trials, both
    rows of one call, paired."""
    from egospeedup.eval.runner import EvalConfig, evaluate_runs

    rec = json.loads((TRACKED / "exec_ego_interp" / "eval.json").read_text())
    ex = rec["provenance"]["config"]["execution"]
    table = tmp_path / "tempo.csv"
    table.write_text(
        "demo,phase,tempo,phase_name\n"
        + "".join(
            f"d,{p},{v!r},{n}\n" for p, (v, n) in enumerate(zip(ex["tempo"], ex["phase_names"]))
        )
    )
    r = evaluate_runs(
        [SHIPPED],
        EvalConfig("block", trials=1, exec_tempo=("1", str(table)), exec_history="interpolated"),
    )
    assert [x["label"] for x in r["runs"]] == ["nominal 1x", "nominal tempo.csv"]
    rows = {lab: [] for lab in ("nominal 1x", "nominal tempo.csv")}
    for t in r["trials"]:
        rows[t["run"]].append({k: t[k] for k in TRIAL_FIELDS})
    assert rows["nominal 1x"] == _tracked("nominal", {0})
    assert rows["nominal tempo.csv"] == _tracked("exec_ego_interp", {0})
    assert r["provenance"]["inputs"]["nominal tempo.csv"]["execution"]["tempo"] == ex["tempo"]


def test_the_own_loop_example_runs_and_the_docs_show_its_output():
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "own_loop.py")],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    ).stdout
    rows = {line.split()[0]: line.split() for line in out.splitlines()[1:]}
    assert rows["1x"][1] == "10/10" and rows["per"][2] == "10/10"
    assert float(rows["per"][3]) < float(rows["1x"][2])  # faster than 1x
    page = (ROOT / "docs" / "own-loop.md").read_text()
    assert out.strip() in page  # the page shows what the example prints


# ------------------------------------------------------------------------ the limit-aware tempo
def _limits():
    from egospeedup.execution import JointLimits

    return JointLimits((np.pi,) * 6, (40.0,) * 6, margin=0.9)


def _line(step: float, H: int = 16) -> np.ndarray:
    c = np.zeros((H, 7))
    c[:, 0] = step * np.arange(1, H + 1)
    return c


def test_a_chunk_the_limits_allow_at_3x_runs_in_a_third_of_its_time():
    from egospeedup.execution import limit_walk

    # 0.01 rad per entry: 3x is 0.3 rad/s, far below the limits -> Eq. 2 at v = 3
    s = limit_walk(_line(0.01), _limits(), 8, 0.1, 3.0, current=np.zeros(7), start_tempo=3.0)
    np.testing.assert_allclose(s, [2.0, 5.0, 8.0], atol=1e-9)  # (j+1) 3 - 1, round(8/3) = 3


def test_a_chunk_too_fast_for_the_speed_limit_is_stretched_to_it():
    from egospeedup.execution import limit_walk

    # 0.2 rad per entry: at most 0.9 pi / 0.2 = 14.1 entries/s, 1.41 per period
    s = limit_walk(_line(0.2), _limits(), 8, 0.1, 3.0, current=np.zeros(7), start_tempo=3.0)
    np.testing.assert_allclose(np.diff(s), 0.9 * np.pi * 0.1 / 0.2, rtol=1e-6)
    speed = np.abs(np.diff(np.r_[0.0, 0.2 * (s + 1)])) / 0.1
    assert speed.max() <= 0.9 * np.pi + 1e-9


def test_a_turn_that_would_break_the_acceleration_limit_is_slowed_at_the_turn():
    from egospeedup.execution import limit_walk

    c = np.zeros((16, 7))
    c[:8, 0] = 0.1 * np.arange(1, 9)
    c[8:, 0] = 0.8 - 0.1 * np.arange(1, 9)  # reverses at entry 7
    s = limit_walk(c, _limits(), 16, 0.1, 6.0, current=np.zeros(7), start_tempo=1.0)
    q = np.interp(s, np.arange(-1, 16), np.r_[0.0, c[:, 0]])
    acc = np.abs(np.diff(np.diff(np.r_[0.0, 0.0, q]))) / 0.1**2
    # the uniform 6x would reverse 0.6 rad per period: 120 rad/s^2 at the turn
    assert acc.max() <= 0.9 * 40.0 + 1e-6  # within the limit and its margin
    assert (np.diff(s) >= 1.0 - 1e-9).all()  # never below the policy's own pace


def test_plans_that_disagree_lower_the_tempo():
    from egospeedup.execution import plan_disagreement

    prev = _line(0.01)
    assert plan_disagreement(prev, 3.0, _line(0.01)[4:].repeat(1, 0), (0,)) == pytest.approx(0.0)
    off = _line(0.01)[4:] + np.r_[0.05, np.zeros(6)]
    assert plan_disagreement(prev, 3.0, off, (0,)) == pytest.approx(0.05)
    # in the executor: a policy whose plans jump gets a lower tempo than a steady one
    from egospeedup.execution import ExecTempo, Executor

    calls = []

    def jumpy(h):
        calls.append(1)
        c = np.zeros((16, 7))
        c[:, 0] = h[-1, 0] + 0.01 * np.arange(1, 17) + (0.2 if len(calls) % 2 else -0.2)
        return c

    et = ExecTempo((4.0,), limits=_limits(), unsure=0.05)
    ex = Executor(jumpy, horizon=16, tempo=et)
    for _ in range(12):
        ex.step(np.zeros(7))
    assert ex.last_disagreement > 0.3 and ex.last_tempo < 1.1


def test_limit_tempo_refusals():
    from egospeedup.execution import JointLimits, limit_walk

    names = ("a", "b")
    with pytest.raises(UsageError, match="joint limits"):
        parse_exec_tempo("limit", names)
    with pytest.raises(UsageError, match=r"\(0, 1\]"):
        JointLimits((1.0,), (1.0,), margin=1.5)
    with pytest.raises(UsageError, match="> 0"):
        JointLimits((1.0, -1.0), (1.0,))
    with pytest.raises(UsageError, match=">= 1"):
        parse_exec_tempo("limit@0.5", names, limits=_limits())
    with pytest.raises(UsageError, match="cap"):
        limit_walk(_line(0.01), _limits(), 8, 0.1, 0.5)
    with pytest.raises(UsageError, match="substep"):
        parse_exec_tempo("limit@3", names, "substep", limits=_limits())
    et = parse_exec_tempo("limit@3~0.02", names, limits=_limits())
    assert et.tempi == (3.0,) and et.unsure == 0.02 and et.limits is not None


class _ExecutorOfTheNetwork:
    """A policy of one's own for evaluate_policies: the shipped network's predict behind a
    plain Executor (not the tool's Policy)."""

    def __init__(self, run: Path) -> None:
        self.run = run

    def __call__(self, env):
        from egospeedup.policy.policy import Policy

        net = Policy(self.run)

        def reseed(seed):
            if seed is not None:
                net.generator.manual_seed(seed)

        return Executor(
            net.predict,
            horizon=net.horizon,
            obs_steps=net.obs_steps,
            plan_steps=8,
            gripper=GripperDecoder(index=6),
            flatten=net.flatten,
            ctrl_dt=env.ctrl_dt,
            on_reset=reseed,
        )


def test_any_policy_behind_an_executor_is_evaluated_on_the_same_trials():
    from egospeedup.eval.runner import EvalConfig, PolicyRow, evaluate_policies

    members = tuple(_ExecutorOfTheNetwork(SHIPPED / f"seed{s}") for s in (0, 1))
    r = evaluate_policies([PolicyRow("own", members, {})], EvalConfig("block", trials=1))
    got = [{k: t[k] for k in TRIAL_FIELDS} for t in r["trials"]]
    assert got == _tracked("nominal", {0})


def test_the_gripper_phases_take_the_human_cap(tmp_path):
    names = ("approach", "grasp", "place", "release")
    table = tmp_path / "tempo.csv"
    table.write_text(
        "demo,phase,tempo,phase_name\n"
        + "".join(f"d,{p},{1.5 + p},{n}\n" for p, n in enumerate(names))
    )
    starts = ("start", "close", "motion", "open")
    et = parse_exec_tempo(f"limit@{table}:gripper", names, limits=_limits(), phase_starts=starts)
    assert et.tempi == (6.0, 2.5, 6.0, 4.5) and et.phase_names == names
    assert parse_exec_tempo(f"limit@{table}", names, limits=_limits()).tempi == (1.5, 2.5, 3.5, 4.5)
    with pytest.raises(UsageError, match="start events"):
        parse_exec_tempo(f"limit@{table}:gripper", names, limits=_limits())
    with pytest.raises(UsageError, match="not the task's"):
        parse_exec_tempo(f"limit@{table}:grip", names, limits=_limits())
