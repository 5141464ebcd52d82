"""Does speed straighten a rope? Replays of the Rope demonstrator by rope, reach and tempo.

For each rope variant (a drag reach: where the grasped end is dragged to, in rope lengths
from the far end's start, along the line from the far end through the grasp, the task's
own being 1.02; a bending length; a rope-on-table friction), the scripted teleoperator demonstrates ``--configs`` seeded configurations at its recorded
pace in the unchanged Rope physics. Each demonstration is then replayed open-loop at
every ``--tempo`` (Eq. 2 on the recorded actions, as ``eval --replay --factor``: the
demonstrator's own path, faster), with two ends of the drag:

- ``abrupt``: the tempo held to the end of the straighten phase, so a fast pull stops
  within one control step;
- ``decelerating``: the tempo falling linearly to 1 over the ``--ramp`` recorded steps
  before the drag ends (the last step of the straighten phase at which the TCP still
  moves horizontally at a fifth of its peak speed there) and held at 1 for the rest of
  the phase, so a fast pull slows to the operator's own stop.

The rope variants (``RopeTask``'s parameters; the defaults are the task's):

- ``--motion``: how the demonstrator straightens it, ``drag`` (the task's) or ``swing``
  (the end carried in an arc to the same goal, its top ``--swing-height`` m halfway);
- ``--reach``: the drag reach (rope lengths; a swing's goal);
- ``--mass``: the rope's mass per length (kg/m; ``task``: 0.27);
- ``--bend-length``: the rope's bending length c (cm; Peirce's cantilever measure of
  flexural rigidity, EI = w c^3 with w the weight per length, 2.6 N/m here), making the
  chain an elastic rod with a straight rest shape (0: the task's chain, no bending
  stiffness);
- ``--table-friction``: the sliding friction of rope on table (``task``: the task's 0.8).

Every variant demonstrates the same seeded configurations (paired across variants as
well as across tempos). Recorded per replay: success (the task's own check: end-to-end
distance at least 0.85 of the length, the gripper open and off the rope), the final
end-to-end distance over the length (straightness), the failure kind; per demonstration,
the configured curve's straightness and the rope's after the reset settles (a stiff rod
springs open on its own before it is touched). The servo, the time limit and the success
check never change. Writes ``trials.csv``, ``table.md`` (every cell, and each faster replay paired with
1x), ``summary.md`` (the table docs/simulation.md includes), ``straightness.png`` and
``study.json`` (the settings) to ``-o``.

    .venv/bin/python bench/rope_study.py -o runs/rope_study [--configs 20] [--workers 2]
    .venv/bin/python bench/rope_study.py -o runs/rope_study/models --reach 0.9 1.02 \
        --bend-length 0 2 4 8 --ends abrupt
    .venv/bin/python bench/rope_study.py -o runs/rope_study/swing_sweep --configs 20 \
        --combine runs/rope_study/swing runs/rope_study/swing_mass   # one table of several

A negative or zero mass, a negative friction, damping or bending length is refused in
one line before anything runs.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from egospeedup.sim.tasks import rope as R  # constants only: no MuJoCo

TASK_MASS = R.ROPE_SEG_MASS / R.ROPE_SEG_LEN
"""The task's rope mass per length (kg/m)."""

REACHES = (0.8, 0.9, 0.95, 1.02)
"""Below 1 the rope is never pulled taut along the drag: it can straighten only if its own
motion carries the far end away (success needs 0.85); 1.02 is the task's (just past taut)."""
TEMPOS = (1.0, 2.0, 4.0, 8.0)
ENDS = ("abrupt", "decelerating")
SEED_KEY = 4411
"""Root of the study's configurations and operator draws (apart from the bundled data's)."""

GRAVITY = 9.81
_ENVS: dict = {}


def bending_stiffness(bend_length_cm: float, mass_per_length: float | None = None) -> float:
    """Flexural rigidity EI (N m^2) of a rope with bending length c (cm), from Peirce's
    cantilever relation EI = w c^3, w the rope's weight per length (N/m): the task's
    (:data:`TASK_MASS`) unless ``mass_per_length`` (kg/m) is given."""
    m = TASK_MASS if mass_per_length is None else mass_per_length
    return m * GRAVITY * (bend_length_cm / 100.0) ** 3


PARAMS = ("motion", "reach", "bend_length", "table_friction", "damping", "mass", "height")
"""A rope variant's parameters (``motion``: drag or swing; ``damping``: the joints'
viscous damping, None the task's; ``mass``: kg/m, None the task's 0.27; ``height``: the
top of a swing's arc, m, None the task's ``SWING_HEIGHT``)."""


def variant_key(v: dict) -> tuple:
    return tuple(v.get(k, "drag" if k == "motion" else None) for k in PARAMS)


def variant_label(v: dict, varying: set[str]) -> str:
    """The parts of a variant that differ across the study, for table rows."""
    parts = [v.get("motion") or "drag"] if "motion" in varying else []
    if "reach" in varying or not varying:
        parts.append(f"{v['reach']:g} L")
    if "bend_length" in varying:
        parts.append("chain" if not v["bend_length"] else f"c = {v['bend_length']:g} cm")
    if "table_friction" in varying:
        mu = v["table_friction"]
        parts.append(f"mu = {'0.8 (task)' if mu is None else f'{mu:g}'}")
    if "damping" in varying:
        d = v.get("damping")
        parts.append(f"damping {f'{R.ROPE_JOINT_DAMPING:g} (task)' if d is None else f'{d:g}'}")
    if "mass" in varying:
        m = v.get("mass")
        parts.append(f"{f'{TASK_MASS:.2f} (task)' if m is None else f'{m:g}'} kg/m")
    if "height" in varying:
        h = v.get("height")
        parts.append(f"arc {f'{R.SWING_HEIGHT:g} (task)' if h is None else f'{h:g}'} m")
    return ", ".join(parts)


def changed_label(v: dict) -> str:
    """A variant by what differs from the task's rope (``task`` if nothing but the
    motion and reach): the row label of a combined sweep (``--combine``)."""
    task = {"bend_length": 0.0, "table_friction": None, "damping": None, "mass": None,
            "height": None}  # fmt: skip
    changed = {k for k, d in task.items() if v.get(k) != d}
    rest = variant_label(v, changed) if changed else ""
    return f"{v.get('motion') or 'drag'}, {v['reach']:g} L" + (f", {rest}" if rest else ", task")


def combine(dirs: list[Path], configs: int) -> list[dict]:
    """The trial rows of several study outputs (their ``trials.csv``) on their first
    ``configs`` configurations, each variant once (the same seeded configurations, so a
    variant found twice is the same trials)."""
    rows, seen = [], set()
    for d in dirs:
        mine = [r for r in read_trials(d / "trials.csv") if r["config"] < configs]
        new = {variant_key(r) for r in mine} - seen
        rows += [r for r in mine if variant_key(r) in new]
        seen |= new
    return rows


def _env(variant: dict):
    from egospeedup.sim.env import UR5eEnv

    key = variant_key(variant)
    if key not in _ENVS:
        task = R.RopeTask(
            drag_reach=variant["reach"],
            bending_stiffness=bending_stiffness(variant["bend_length"], variant.get("mass")),
            table_friction=variant["table_friction"],
            **({} if variant.get("damping") is None else {"joint_damping": variant["damping"]}),
            mass_per_length=variant.get("mass"),
            motion=variant.get("motion") or "drag",
            **({} if variant.get("height") is None else {"swing_height": variant["height"]}),
        )
        _ENVS[key] = UR5eEnv(task)
    return _ENVS[key]


def drag_end(tcp: np.ndarray, straighten: tuple[int, int]) -> int:
    """The step after the last one of the straighten phase ``[start, stop)`` at which the
    TCP (T, 3) moves horizontally at least a fifth of its peak speed in the phase."""
    start, stop = straighten
    speed = np.linalg.norm(np.diff(tcp[start:stop, :2], axis=0), axis=1)
    moving = np.flatnonzero(speed >= 0.2 * speed.max())
    return start + int(moving[-1]) + 1


def tempo_profile(T: int, v: float, straighten: tuple[int, int], end: str, ramp: int,
                  stop: int) -> np.ndarray:  # fmt: skip
    """(T,) per-step tempo: ``v`` everywhere; with ``decelerating``, falling linearly from
    ``v`` to 1 over the ``ramp`` steps before ``stop`` (the drag's end) and 1 from there
    to the end of the straighten phase."""
    tempo = np.full(T, float(v))
    if end == "decelerating" and v > 1:
        k = min(ramp, stop - straighten[0])
        tempo[stop - k : stop] = np.linspace(v, 1.0, k)
        tempo[stop : straighten[1]] = 1.0
    return tempo


def one_config(variant: dict, i: int, tempos, ends, ramp: int) -> list[dict]:
    """Demonstrate configuration ``i`` on ``variant`` and replay it at every tempo and end."""
    from egospeedup.eval.replay import replay_episode
    from egospeedup.segment import SegmentationError, object_points, segment_events
    from egospeedup.sim import constants as C
    from egospeedup.sim.demos import run_robot_demo

    env = _env(variant)
    rng = np.random.default_rng(np.random.SeedSequence([SEED_KEY, i]))
    cfg = env.task.sample_config(rng)
    curve = env.task.curve_points(cfg)
    ep = run_robot_demo(env, cfg, rng)
    key = env.task.motion_key()
    if len(ep.obs.get(key, ())) == 0:  # the demonstration ended before its first step
        return [{**variant, "bending_stiffness": env.task.bending_stiffness, "config": i,
                 "demo_success": False, "tempo": None, "end": None, "success": None}]  # fmt: skip
    kp0 = ep.obs[key][0].reshape(-1, 3)
    base = {**variant, "bending_stiffness": env.task.bending_stiffness, "config": i,
            "configured_straightness": float(np.linalg.norm(curve[-1] - curve[0])) / R.ROPE_LENGTH,
            "start_straightness": float(np.linalg.norm(kp0[-1, :2] - kp0[0, :2])) / R.ROPE_LENGTH,
            "demo_success": bool(ep.success),
            "demo_straightness": env.task.end_to_end(env.data) / R.ROPE_LENGTH}  # fmt: skip
    try:
        b = segment_events(ep.actions[:, -1], object_points(key, ep.obs[key]),
                           C.GRIPPER_CLOSED_THRESHOLD)  # fmt: skip
    except SegmentationError:
        return [{**base, "tempo": None, "end": None, "success": None}]
    rows = []
    phase = (int(b[2]), int(b[3]))
    stop = drag_end(ep.obs["tcp_pos"], phase)
    for v in tempos:
        for end in ends if v > 1 else ends[:1]:
            tempo = tempo_profile(len(ep.actions), v, phase, end, ramp, stop)
            r = replay_episode(env, ep.actions, tempo, ep.states[0], f"demo_{i}")
            rows.append({**base, "tempo": v, "end": end, "success": bool(r.success),
                         "failure": r.failure,
                         "straightness": env.task.end_to_end(env.data) / R.ROPE_LENGTH,
                         "peak_tcp_speed": r.peak_tcp_speed})  # fmt: skip
    return rows


def _variants(rows: list[dict]) -> tuple[list[dict], set[str]]:
    """The study's variants in order, and which of their parameters vary."""
    seen: dict = {}
    for r in rows:
        seen.setdefault(variant_key(r), dict(zip(PARAMS, variant_key(r))))
    keys = sorted(seen, key=lambda k: tuple(
        (0, -1.0) if x is None else (1, x) if isinstance(x, str) else (0, x) for x in k))  # fmt: skip
    vs = [seen[k] for k in keys]
    varying = {n for n in PARAMS if len({v[n] for v in vs}) > 1}
    return vs, varying


def _of(rows: list[dict], v: dict) -> list[dict]:
    return [r for r in rows if variant_key(r) == variant_key(v)]


def summarise(rows: list[dict], tempos, ends) -> str:
    vs, varying = _variants(rows)
    lines = [
        "| rope | demos succeeding at 1x | tempo | end | success | straightness p10 / p50 |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for var in vs:
        mine = [r for r in _of(rows, var) if r["tempo"] is not None]
        n_demo = len({r["config"] for r in mine})
        ok_demo = len({r["config"] for r in mine if r["demo_success"]})
        for v in tempos:
            for end in ends if v > 1 else ends[:1]:
                sel = [r for r in mine if r["tempo"] == v and r["end"] == end]
                if not sel:
                    continue
                s = np.array([r["straightness"] for r in sel])
                p10, p50 = np.percentile(s, [10, 50])
                lines.append(
                    f"| {variant_label(var, varying)} | {ok_demo}/{n_demo} | {v:g}x | "
                    f"{end if v > 1 else '-'} | {sum(r['success'] for r in sel)}/{len(sel)} | "
                    f"{p10:.2f} / {p50:.2f} |"
                )
    return "\n".join(lines) + "\n"


def _changes(mine: list[dict], v: float, end: str) -> tuple[int, int, int, int]:
    """Replays at ``v`` x with ``end`` against the same demonstrations at 1x: (rescued,
    failures at 1x, lost, successes at 1x)."""
    one = {r["config"]: r["success"] for r in mine if r["tempo"] == 1}
    sel = [r for r in mine if r["tempo"] == v and r["end"] == end]
    n_fail = sum(not ok for ok in one.values())
    up = sum(r["success"] and not one[r["config"]] for r in sel)
    down = sum(one[r["config"]] and not r["success"] for r in sel)
    return up, n_fail, down, len(one) - n_fail


def paired(rows: list[dict], tempos, ends) -> str:
    """Each faster replay against the same demonstration at 1x: how many it turns from
    failure into success (rescued) and from success into failure (lost)."""
    vs, varying = _variants(rows)
    lines = [
        "| rope | tempo | end | rescued (failed at 1x) | lost (succeeded at 1x) | net |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for var in vs:
        mine = _of(rows, var)
        for v in tempos:
            if v == 1:
                continue
            for end in ends:
                if not any(r["tempo"] == v and r["end"] == end for r in mine):
                    continue
                up, n_fail, down, n_ok = _changes(mine, v, end)
                lines.append(
                    f"| {variant_label(var, varying)} | {v:g}x | {end} | {up}/{n_fail} | "
                    f"{down}/{n_ok} | {up - down:+d} |"
                )
    return "\n".join(lines) + "\n"


def compact(rows: list[dict], tempos, against: float = 4.0, label=None) -> str:
    """One row per variant: success at every tempo (abrupt end), and the replays at
    ``against`` x paired with 1x on the same demonstrations (docs/simulation.md); with a
    stiff rope, also how straight the rope lay before it was touched. With ``label`` (a
    function of the variant: a combined sweep), rows are named by it and a last column
    gives the median final straightness at 1x and at the fastest tempo."""
    vs, varying = _variants(rows)
    fast = [v for v in tempos if v > 1]
    settle = "bend_length" in varying and label is None
    head = ["rope", "success at 1x", *(f"{v:g}x" for v in fast),
            f"at {against:g}x vs 1x, same demos: rescued / lost"]  # fmt: skip
    if settle:
        head.append("straightness laid / before the grasp (median)")
    if label is not None:
        head.append(f"final straightness 1x / {max(tempos):g}x (median)")
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for var in vs:
        mine = _of(rows, var)
        cells = []
        for v in (1.0, *fast):
            sel = [r for r in mine if r["tempo"] == v and r["end"] == "abrupt"]
            cells.append(f"{sum(r['success'] for r in sel)}/{len(sel)}")
        up, n_fail, down, n_ok = _changes(mine, against, "abrupt")
        cells.append(f"{up} of {n_fail} / {down} of {n_ok}")
        if settle:
            demos = {r["config"]: r for r in mine}.values()
            laid = np.median([r["configured_straightness"] for r in demos])
            start = np.median([r["start_straightness"] for r in demos])
            cells.append(f"{laid:.2f} / {start:.2f}")
        if label is not None:
            med = [np.median([r["straightness"] for r in mine if r["tempo"] == v and r["end"] ==
                              "abrupt"]) for v in (1.0, max(tempos))]  # fmt: skip
            cells.append(f"{med[0]:.2f} / {med[1]:.2f}")
        name = label(var) if label else variant_label(var, varying)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _opt_float(x: str) -> float | None:
    return None if x in ("", "None") else float(x)


def read_trials(path: Path) -> list[dict]:
    """The rows of a ``trials.csv`` written by this script, typed again (files from
    before the rope variants read as the task's rope)."""
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            if not r["tempo"]:
                continue
            row = {**r, "reach": float(r["reach"]), "config": int(r["config"]),
                   "tempo": float(r["tempo"]), "success": r["success"] == "True",
                   "demo_success": r["demo_success"] == "True",
                   "straightness": float(r["straightness"]),
                   "bend_length": float(r.get("bend_length") or 0.0),
                   "table_friction": _opt_float(r.get("table_friction") or ""),
                   "damping": _opt_float(r.get("damping") or ""),
                   "mass": _opt_float(r.get("mass") or ""),
                   "height": _opt_float(r.get("height") or ""),
                   "motion": r.get("motion") or "drag"}  # fmt: skip
            for k in ("configured_straightness", "start_straightness"):
                if r.get(k):
                    row[k] = float(r[k])
            out.append(row)
    return out


def plot(path: Path, rows: list[dict], tempos, ends) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vs, varying = _variants(rows)
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8))
    for c, var in enumerate(vs):
        mine = _of(rows, var)
        for end, ls in (("abrupt", "-"), ("decelerating", "--")):
            if end not in ends:
                continue
            xs, med, succ = [], [], []
            for v in tempos:
                e = "abrupt" if v == 1 else end
                sel = [r for r in mine if r["tempo"] == v and r["end"] == e]
                if sel:
                    xs.append(v)
                    med.append(np.median([r["straightness"] for r in sel]))
                    succ.append(np.mean([r["success"] for r in sel]))
            label = variant_label(var, varying) + (f", {end}" if len(ends) > 1 else "")
            axes[0].plot(xs, med, ls, color=f"C{c}", marker="o", label=label)
            axes[1].plot(xs, succ, ls, color=f"C{c}", marker="o", label=label)
    axes[0].axhline(0.85, color="black", lw=0.7, ls=":")
    axes[0].set_ylabel("final end-to-end / length (median)")
    axes[1].set_ylabel("success rate")
    for ax in axes:
        ax.set_xscale("log", base=2)
        ax.set_xticks(list(tempos), [f"{v:g}x" for v in tempos])
        ax.set_xlabel("replay tempo")
    axes[1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    what = {"motion": "motion", "reach": "drag reach", "bend_length": "bending length",
            "table_friction": "friction", "damping": "joint damping", "mass": "mass per length",
            "height": "swing height"}  # fmt: skip
    motions = sorted({v.get("motion") or "drag" for v in vs})
    if motions == ["swing"]:
        what["reach"] = "goal"
    by = [what[k] for k in PARAMS if k in varying]
    fig.suptitle(f"Rope: demonstrator {' and '.join(motions)} replays by "
                 f"{', '.join(by or [what['reach']])} and tempo")  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _task_or(strict: bool):
    """An argparse type: ``task`` (None: the task's value) or a finite number >= 0 (> 0
    where ``strict``), refused in one line naming what was expected."""
    want = "a number > 0" if strict else "a number >= 0"

    def parse(x: str) -> float | None:
        if x == "task":
            return None
        try:
            v = float(x)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected 'task' or {want}, got {x!r}") from None
        if not (np.isfinite(v) and (v > 0 if strict else v >= 0)):
            raise argparse.ArgumentTypeError(f"expected 'task' or {want}, got {x!r}")
        return v

    return parse


_friction, _positive = _task_or(strict=False), _task_or(strict=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, required=True)
    ap.add_argument("--configs", type=int, default=20)
    ap.add_argument("--reach", type=float, nargs="+", default=list(REACHES))
    ap.add_argument("--bend-length", type=float, nargs="+", default=[0.0],
                    help="bending lengths c in cm (0: the task's chain)")  # fmt: skip
    ap.add_argument("--table-friction", type=_friction, nargs="+", default=[None],
                    help="rope-on-table sliding friction ('task': the task's 0.8)")  # fmt: skip
    ap.add_argument("--damping", type=_friction, nargs="+", default=[None],
                    help=f"the rope joints' viscous damping, N m s/rad ('task': {R.ROPE_JOINT_DAMPING:g})")  # fmt: skip
    ap.add_argument("--mass", type=_positive, nargs="+", default=[None],
                    help=f"the rope's mass per length, kg/m ('task': {TASK_MASS:.2f})")  # fmt: skip
    ap.add_argument("--swing-height", type=_positive, nargs="+", default=[None],
                    help=f"top of the swing's arc, m ('task': {R.SWING_HEIGHT:g})")  # fmt: skip
    ap.add_argument("--motion", nargs="+", choices=R.MOTIONS, default=["drag"],
                    help="how the demonstrator straightens it: drag (the task's) or swing")  # fmt: skip
    ap.add_argument("--tempo", type=float, nargs="+", default=list(TEMPOS))
    ap.add_argument("--ends", nargs="+", choices=ENDS, default=list(ENDS))
    ap.add_argument("--ramp", type=int, default=5, help="recorded steps of the decelerating end")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--combine", type=Path, nargs="+", default=None, metavar="DIR",
                    help="write OUTPUT/summary.md for the trials of these study outputs on "
                    "their first --configs configurations, one row per variant")  # fmt: skip
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite the tables and the figure from OUTPUT/trials.csv")  # fmt: skip
    args = ap.parse_args()
    ends = tuple(e for e in ENDS if e in args.ends)
    if args.combine:
        missing = [str(d) for d in args.combine if not (d / "trials.csv").is_file()]
        if missing:
            ap.error(f"--combine: expected study outputs holding trials.csv, not {missing}")
        rows = combine(args.combine, args.configs)
        args.output.mkdir(parents=True, exist_ok=True)
        text = compact(rows, args.tempo, label=changed_label)
        (args.output / "summary.md").write_text(text, encoding="utf-8")
        sources = {"combined": [str(d) for d in args.combine], "configs": args.configs,
                   "tempo": args.tempo}  # fmt: skip
        (args.output / "study.json").write_text(json.dumps(sources, indent=1) + "\n", "utf-8")
        print(text)
        return
    if args.report_only:
        rows = read_trials(args.output / "trials.csv")
        report(
            args.output,
            rows,
            args.tempo,
            tuple(e for e in ENDS if any(r["end"] == e for r in rows)),
        )
        return
    if any(c < 0 or not np.isfinite(c) for c in args.bend_length):
        ap.error(f"--bend-length: expected lengths >= 0 cm, got {args.bend_length}")
    variants = [{"motion": mo, "reach": r, "bend_length": c, "table_friction": mu, "damping": d,
                 "mass": m, "height": h}
                for mo in args.motion for r in args.reach for c in args.bend_length
                for mu in args.table_friction for d in args.damping for m in args.mass
                for h in args.swing_height]  # fmt: skip
    t0 = time.perf_counter()
    jobs = [(v, i) for v in variants for i in range(args.configs)]
    with ProcessPoolExecutor(args.workers) as pool:
        futures = [pool.submit(one_config, v, i, args.tempo, ends, args.ramp) for v, i in jobs]
        for done, _ in enumerate(as_completed(futures), start=1):
            if done % max(1, len(jobs) // 20) == 0 or done == len(jobs):
                print(f"  {done}/{len(jobs)} demonstrations ({time.perf_counter() - t0:.0f} s)",
                      flush=True)  # fmt: skip
        rows = [row for f in futures for row in f.result()]
    args.output.mkdir(parents=True, exist_ok=True)
    fields = ["motion", "reach", "bend_length", "bending_stiffness", "table_friction", "damping",
              "mass", "height", "config",
              "configured_straightness", "start_straightness", "demo_success",
              "demo_straightness", "tempo", "end", "success", "failure", "straightness",
              "peak_tcp_speed"]  # fmt: skip
    with open(args.output / "trials.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fields, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    report(args.output, [r for r in rows if r["tempo"] is not None], args.tempo, ends)
    settings = {**{k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
                "seed_key": SEED_KEY, "weight_per_length_N_per_m": bending_stiffness(100.0),
                "seconds": round(time.perf_counter() - t0)}  # fmt: skip
    (args.output / "study.json").write_text(json.dumps(settings, indent=1) + "\n", encoding="utf-8")
    print(f"({settings['seconds']} s) -> {args.output}")


def report(out: Path, rows: list[dict], tempos, ends) -> None:
    """``table.md`` (success and straightness per cell, then the paired changes against
    1x), ``summary.md`` and ``straightness.png`` from the trial rows."""
    text = summarise(rows, tempos, ends) + "\n" + paired(rows, tempos, ends)
    (out / "table.md").write_text(text, encoding="utf-8")
    (out / "summary.md").write_text(compact(rows, tempos), encoding="utf-8")
    plot(out / "straightness.png", rows, tempos, ends)
    print(text)


if __name__ == "__main__":
    main()
