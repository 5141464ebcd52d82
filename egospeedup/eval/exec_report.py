"""The report's execution-time tables and figure, and the executed speeds of every method.

- :func:`exec_table`: Nominal's policies executed faster (the ``exec`` methods of the
  registry) beside Nominal, in Table I's layout, the marks testing each against Nominal.
- :func:`twin_table`: each execution-time method against the method that *trained* on the
  same tempo (Global 2x / 4x, EgoSpeedUp), paired trial by trial.
- :func:`speed_table`: every method's executed peak joint and TCP speeds against the
  UR5e's rated joint speed (:data:`egospeedup.sim.servo.RATED_JOINT_SPEED`), flagging
  the methods whose trials exceeded it.
- :func:`plot_success_speed`: success against speed-up per task, Nominal executed at 1-6x
  (one curve per history) beside every trained method's point.

Reads trial records only (no simulation, torch or mujoco).
"""

from __future__ import annotations

import math
import statistics
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path

from egospeedup import methods as registry
from egospeedup.eval.results import Evaluation, by_task, in_order, success_stats
from egospeedup.eval.stats import paired_tests
from egospeedup.sim.constants import TYPICAL_TCP_SPEED
from egospeedup.sim.servo import RATED_JOINT_SPEED


def exec_labels(labels: Sequence[str]) -> list[str]:
    """The execution-time methods among ``labels``, in registry order."""
    return [m for m in registry.GROUPS["exec"] if m in labels]


def twin_of(label: str) -> str | None:
    """The Table I method trained on the tempo an execution-time method executes at:
    Global Nx for a global tempo N (``retime --factor N``), EgoSpeedUp for its tempo
    table; None if there is none."""
    m = registry.REGISTRY.get(label)
    if m is None or m.trains or m.exec_limit:
        return None
    for r in registry.in_table("I"):
        if m.exec_tempo is not None and r.make == registry.Retime(factor=m.exec_tempo):
            return r.label
        if m.exec_tempo is None and m.tempo_table and r.tempo_table == m.tempo_table:
            return r.label
    return None


def _fmt_p(test: dict) -> str:
    p = test.get("p")
    if p is None:
        return "-"
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.0e}"


def twin_table(evals: list[Evaluation], names: Mapping[str, str], alpha: float) -> str | None:
    """Each execution-time method against the trained method of the same tempo, per task:
    successes of both, the paired p of success, both mean successful times over the trials
    both succeeded and its paired p. None when no pair was evaluated."""
    from egospeedup.eval.markdown import render

    by = by_task(evals)
    rows = []
    for task, e in by.items():
        for m in exec_labels(e.labels):
            twin = twin_of(m)
            if twin is None or twin not in e.labels:
                continue
            a, b = e.of(m), e.of(twin)
            succ, time = paired_tests(a, b)
            sa, sb = success_stats(a), success_stats(b)
            ref = {(t["config"], t["member"], t["seed"]): t for t in b}
            both = [
                (t["time"], ref[k]["time"])
                for t in a
                if (k := (t["config"], t["member"], t["seed"])) in ref
                and t["success"]
                and ref[k]["success"]
            ]
            ta = statistics.fmean(x for x, _ in both) if both else None
            tb = statistics.fmean(y for _, y in both) if both else None
            rows.append(
                [
                    task,
                    names.get(m, m),
                    names.get(twin, twin),
                    f"{sa['successes']}/{sa['trials']}",
                    f"{sb['successes']}/{sb['trials']}",
                    _fmt_p(succ),
                    "-" if ta is None else f"{ta:.2f}",
                    "-" if tb is None else f"{tb:.2f}",
                    _fmt_p(time),
                    str(len(both)),
                ]
            )
    if not rows:
        return None
    return render(
        [
            "task",
            "executed faster (no training)",
            "trained on that tempo",
            "succ.",
            "trained succ.",
            "p succ.",
            "time (s)",
            "trained time (s)",
            "p time",
            "both won",
        ],
        rows,
        title="Executed faster or trained faster: the same tempo, paired trial by trial",
        notes=[
            "p: two-sided paired t-test (success over every pair; time over the trials both "
            f"succeeded, whose count is 'both won'); below {alpha} is significant. The "
            "executed methods run Nominal's policies; the trained ones their own.",
        ],
        markdown=True,
    )


def _speed_stats(trials: list[dict]) -> dict | None:
    rec = [t for t in trials if t.get("peak_joint_speed") is not None]
    if not rec:
        return None
    over = [
        t
        for t in rec
        if any(
            s > lim
            for s, lim in zip(
                t.get("peak_joint_speeds") or [t["peak_joint_speed"]] * 6, RATED_JOINT_SPEED
            )
        )
    ]
    joint = [t["peak_joint_speed"] for t in rec]
    tcp = [t["peak_tcp_speed"] for t in rec]
    steps = sum(t["steps"] for t in rec)
    limited = [t for t in rec if t.get("limited_steps") is not None]
    return {
        "earlier_arm": len(limited) < len(rec),
        "limited": sum(t["limited_steps"] for t in limited)
        / max(sum(t["steps"] for t in limited), 1),
        "protective_stop": sum(t["failure"] == "protective_stop" for t in trials),
        "sim_unstable": sum(t["failure"] == "sim_unstable" for t in trials),
        "recorded": len(rec),
        "trials": len(trials),
        "joint_median": statistics.median(joint),
        "joint_max": max(joint),
        "over": len(over),
        "tcp_median": statistics.median(tcp),
        "tcp_over": sum(x > TYPICAL_TCP_SPEED for x in tcp),
        "capped": sum(t.get("capped_steps") or 0 for t in rec) / max(steps, 1),
    }


def speed_table(evals: list[Evaluation], names: Mapping[str, str]) -> str:
    """Every method's executed speeds per task: the median and largest per-trial peak
    joint speed (rad/s), the trials in which a joint exceeded the UR5e's rated speed, the
    median peak TCP speed and the trials above the typical TCP speed, and the share of
    control periods the servo's speed cap slowed, the share in which the acceleration
    limit bound, and the trials a protective stop or an instability ended; which arm
    measured them. Methods whose trials predate the speed record are listed as not
    recorded."""
    from egospeedup.eval.markdown import render

    by = by_task(evals)
    rows, flagged = [], []
    for task, e in by.items():
        for m in in_order(e.labels, dict(names)):
            s = _speed_stats(e.of(m))
            name = names.get(m, m)
            if s is None:
                rows.append([task, name, "-", f"0/{len(e.of(m))}", *["-"] * 7, "not recorded"])
                continue
            # on the limited arm a joint past the rated speed and its tolerance stopped the
            # trial (counted under stops); on the earlier arm nothing did
            flag = ""
            if s["over"] and s["earlier_arm"]:
                flag = f"over the rated joint speed in {s['over']} trial(s), not stopped"
                flagged.append(f"{name} ({task})")
            rows.append(
                [
                    task,
                    name,
                    "earlier" if s["earlier_arm"] else "limited",
                    f"{s['recorded']}/{s['trials']}",
                    f"{s['joint_median']:.2f} ({s['joint_max']:.2f})",
                    str(s["over"]),
                    f"{s['tcp_median']:.2f}",
                    str(s["tcp_over"]),
                    f"{100 * s['capped']:.1f}",
                    "-" if s["earlier_arm"] else f"{100 * s['limited']:.1f}",
                    f"{s['protective_stop']} / {s['sim_unstable']}",
                    flag,
                ]
            )
    rated = RATED_JOINT_SPEED[0]
    notes = [
        f"Rated joint speed: {rated:.3f} rad/s (180 deg/s) for every UR5e joint; typical TCP "
        f"speed {TYPICAL_TCP_SPEED:g} m/s (Universal Robots, UR5e technical specifications). "
        "Peaks are over every physics step (2 ms) of a trial; 'capped': the share of control "
        "periods whose commanded motion the servo's speed cap slowed (the method asked for "
        "more than the arm may do). Trials evaluated before the speed record was kept have none.",
        "arm: 'limited' where every trial ran on the arm with its rated limits enforced (the "
        "trajectory generator within the rated speed and the acceleration limit, the "
        "protective stop, the instability rule: docs/simulation.md); 'earlier' where some "
        "ran on the earlier arm (no acceleration limit, no stop; a blow-up could count). "
        "'accel-limited': the share of control periods in which the generator fell more "
        "than 1 mrad behind the policy's reference. 'stops': trials ended by a protective "
        "stop / by a simulation instability.",
        "Flagged: the rows measured on the earlier arm whose trials exceeded the rated joint "
        "speed without a stop: "
        + (", ".join(flagged) if flagged else "none")
        + ". On the limited arm a trial whose joint passes the rated speed by more than the "
        "tolerance ends there as a protective stop ('stops'), so '> rated' counts those and "
        "the trials that passed it within the tolerance.",
    ]
    return render(
        [
            "task",
            "method",
            "arm",
            "recorded",
            "peak joint, median (max) rad/s",
            f"> {rated:.2f} rad/s",
            "peak TCP, median m/s",
            f"> {TYPICAL_TCP_SPEED:g} m/s",
            "capped (%)",
            "accel-limited (%)",
            "stops",
            "flag",
        ],
        rows,
        title="Executed speeds against the UR5e's rated limits",
        notes=notes,
        markdown=True,
    )


def _point(e: Evaluation, nom: dict, label: str):
    """(speed-up, success rate, (lower, upper) error) of ``label`` in ``e``, or None."""
    s = success_stats(e.of(label))
    if not s["trials"] or not s["mean"] or not nom["mean"]:
        return None
    lo, hi = _wilson(s["successes"], s["trials"])
    rate = s["successes"] / s["trials"]
    return nom["mean"] / s["mean"], rate, (rate - lo, hi - rate)


def _ablations() -> list[tuple[str, str]]:
    return [(m.label, m.name) for m in registry.in_table("II")]


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a success rate k/n (95 % at z = 1.96)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def plot_success_speed(
    path: str | Path, evals: list[Evaluation], names: Mapping[str, str]
) -> Path | None:
    """Success rate (95 % Wilson interval) against speed-up (Nominal's mean successful
    time over the method's), one panel per task: Nominal executed at 1-6x as one curve
    per history (1x is Nominal itself), the phase-tempo executions as stars, Table I's
    trained methods and their tempo-spaced variants as labelled points. None when no execution-time method was evaluated."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from egospeedup.plots import save_figure

    by = by_task(evals)
    ref = registry.REFERENCE
    tasks = [k for k, e in by.items() if exec_labels(e.labels) and ref in e.labels]
    if not tasks:
        return None
    fig, axes = plt.subplots(1, len(tasks), figsize=(6.4 * len(tasks), 4.8), squeeze=False)
    colours = {"recorded": "tab:red", "interpolated": "tab:blue", "substep": "tab:green"}
    for ax, task in zip(axes[0], tasks):
        e = by[task]
        nom = success_stats(e.of(ref))

        def point(label: str, e=e, nom=nom):
            return _point(e, nom, label)

        base = point(ref)
        for history, colour in colours.items():
            pts = [(1.0, base)] if base else []
            for m in exec_labels(e.labels):
                meth = registry.REGISTRY[m]
                if meth.exec_history == history and meth.exec_tempo not in (None, 1.0):
                    p = point(m)
                    if p:
                        pts.append((meth.exec_tempo, p))
            pts = [p for _, p in sorted(pts, key=lambda x: x[0])]  # in the order of the tempo
            if len(pts) > 1:
                ax.errorbar(
                    [p[0] for p in pts],
                    [p[1] for p in pts],
                    yerr=[[p[2][0] for p in pts], [p[2][1] for p in pts]],
                    marker="o",
                    color=colour,
                    capsize=2,
                    label=f"Nominal executed faster, {history} history",
                )
        for m in exec_labels(e.labels):
            meth = registry.REGISTRY[m]
            if meth.exec_tempo is None and (p := point(m)):
                ax.errorbar(
                    [p[0]], [p[1]], yerr=[[p[2][0]], [p[2][1]]], marker="*", markersize=13,
                    color=colours.get(meth.exec_history, "k"), capsize=2, linestyle="none",
                    label=names.get(m, m),
                )  # fmt: skip
        shown = set(registry.GROUPS["paper"]) - {m for m, _ in _ablations()} | set(
            registry.GROUPS["obs"]
        )
        trained = [m for m in in_order(e.labels, dict(names)) if m in shown]
        for m in trained:
            if m == ref or (p := point(m)) is None:
                continue
            ax.plot([p[0]], [p[1]], "s", color="0.35", markersize=5)
            ax.annotate(names.get(m, m), (p[0], p[1]), fontsize=6.5, xytext=(3, 3),
                        textcoords="offset points", color="0.25")  # fmt: skip
        if base:
            ax.plot([base[0]], [base[1]], "kD", markersize=7, label=names.get(ref, ref))
        ax.set_xlabel("speed-up (Nominal's mean successful time / the method's)")
        ax.set_ylabel("success rate")
        ax.set_ylim(0, 1.05)
        ax.set_title(f"{task}: success against speed-up (squares: trained methods)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def failure_phase_table(evals: list[Evaluation], names: Mapping[str, str]) -> str:
    """Where each method's trials failed: per task and method, the failed trials by the
    phase they ended in (the online phase tracker's ``end_phase``), each cell the count
    and its failure kinds, and the median time (s) the failures ended. Trials recorded
    before the phase was kept fall under 'not recorded'."""
    from egospeedup.eval.markdown import render
    from egospeedup.sim import tasks

    by = by_task(evals)
    parts = []
    for task, e in by.items():
        phases = list(tasks.phase_names(task)) if task in tasks.names() else []
        seen = {t.get("end_phase") for t in e.trials if not t["success"]} - {None}
        phases += sorted(seen - set(phases))
        header = ["method", "failed", *phases, "not recorded", "median end (s)"]
        rows = []
        for m in in_order(e.labels, dict(names)):
            failed = [t for t in e.of(m) if not t["success"]]
            cells = []
            for ph in [*phases, None]:
                here = [t for t in failed if t.get("end_phase") == ph]
                kinds = Counter(t["failure"] for t in here)
                detail = ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in kinds.most_common())
                cells.append(f"{len(here)} ({detail})" if here else "0")
            ends = [t["end_time"] for t in failed if t.get("end_time") is not None]
            rows.append(
                [
                    names.get(m, m),
                    f"{len(failed)}/{len(e.of(m))}",
                    *cells,
                    f"{statistics.median(ends):.1f}" if ends else "-",
                ]
            )
        parts.append(
            render(
                header,
                rows,
                title=f"{task}: failures by the phase they ended in",
                notes=[
                    "A failure's phase is the one the online phase tracker (the rules of "
                    "`segment`) was in when the trial ended: at a protective stop or an "
                    "instability, at the failure the task's monitor saw, or at the time "
                    "limit. The tracker's release begins when the gripper opens after a "
                    "close, so a missed grasp that the policy opens to retry ends there. "
                    "'not recorded': trials evaluated before the phase was kept."
                ],
                markdown=True,
            )
        )
    return "\n".join(parts)
