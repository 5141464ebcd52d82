"""Report rendering: one table renderer (text and markdown), the evaluation table, and
the paper's Table I (methods x tasks) and Table II (design ablations) from eval.json files.

Everything here reads finished evaluations (``eval.json``) and recomputes from the trial
records; nothing re-runs a trial, so ``egospeedup report`` rebuilds the tables at no cost.
Significance marks: two-sided paired t-tests (:func:`egospeedup.eval.stats.paired_t_test`)
over trials paired by (configuration, training-seed index, sampling seed).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from pathlib import Path

from egospeedup import methods as registry
from egospeedup.errors import UsageError
from egospeedup.eval.exec_report import (
    failure_phase_table,
    plot_success_speed,
    speed_table,
    twin_table,
)
from egospeedup.eval.figures import (
    parse_tempo_data,
    plot_failures_by_method,
    plot_tempo_progress,
    same_tempo_as_base,
    tempo_sources,
)
from egospeedup.eval.markdown import render
from egospeedup.eval.results import (
    Evaluation,
    by_task,
    earlier_arm,
    in_order,
    load_evaluation,
    method_labels,
    provenance_problems,
    success_stats,
)
from egospeedup.eval.seed_report import machines_table, seed_table
from egospeedup.eval.stats import every_seed, paired_seed_bootstrap, paired_tests

ALPHA = 0.05
"""Significance level of the marks in every table."""


# ----------------------------------------------------------------------------- rendering
def _f(x: float | None, spec: str = ".2f") -> str:
    return "-" if x is None else format(x, spec)


def _p(test: dict | None) -> float | None:
    return (test or {}).get("p")


def _mark(test: dict | None, alpha: float, md: bool) -> str:
    p = _p(test)
    return ("\\*" if md else "*") if p is not None and p < alpha else ""


def eval_table(
    labels: list[str], aggs: list[dict], task: str, *, alpha: float = ALPHA, markdown: bool = False
) -> str:
    """The evaluation table of ``egospeedup eval``: success, mean/median successful time,
    speedup and failures by phase per method; * marks p < alpha against the first."""
    kinds = list(aggs[0]["failures"])
    rows = []
    for name, a in zip(labels, aggs):
        rows.append(
            [
                name,
                f"{a['successes']}/{a['trials']} ({100 * a['success_rate']:.0f}%)"
                + _mark(a.get("t_test_success"), alpha, markdown),
                _f(a["mean_time"]) + _mark(a.get("t_test_time"), alpha, markdown),
                _f(a["median_time"]),
                "-" if a["speedup"] is None else f"{a['speedup']:.2f}x",
                *[str(a["failures"].get(k, 0)) for k in kinds],
            ]
        )
    note = f"* p < {alpha} against {labels[0]} (two-sided paired t-test over paired trials)."
    return render(
        ["run", "succ.", "mean (s)", "med. (s)", "speedup", *kinds],
        rows,
        title=f"{task}: closed-loop evaluation",
        notes=[note.replace("*", "\\*", 1) if markdown else note],
        markdown=markdown,
    )


# ----------------------------------------------------------------------------- eval.json
# ----------------------------------------------------------------------------- Table I
def table1(
    evals: list[Evaluation],
    *,
    nominal: str = registry.REFERENCE,
    ours: str = registry.OURS,
    alpha: float = ALPHA,
    markdown: bool = True,
    names: Mapping[str, str] | None = None,
    exclude: Collection[str] = (),
    title: str = "Table I: main results",
) -> str:
    """The paper's Table I: per task Succ. (k/n, %), Mean and Med. successful time (s),
    Speedup against Nominal; Total: success pooled over the tasks and Speedup =
    (mean over tasks of Nominal's mean successful time) / (mean over tasks of the method's).
    The Total covers the tasks every row is evaluated on, so that its rows compare: a
    task some method lacks is left out of it (the header names the tasks it covers).

    **Bold**: the best success per task and in total. ``*``: ``ours`` is significantly
    better than that method (two-sided paired t-test, p < alpha): on success (Succ.
    cells) or on time over the trials both succeeded (Speedup cells). ``names``: the
    row name of a label (e.g. :data:`METHOD_NAMES`; rows then follow its order, other
    labels after); labels in ``exclude`` (Table II's ablations) get no row.
    """
    by = by_task(evals)
    tasks = list(by)
    methods = [m for m in method_labels(by) if m not in exclude or m in (nominal, ours)]
    if names:
        order = list(names)
        methods.sort(key=lambda m: order.index(m) if m in order else len(order))
    name = (lambda m: names.get(m, m)) if names else (lambda m: m)
    stats = {(m, k): success_stats(by[k].of(m)) for m in methods for k in tasks}
    star = "\\*" if markdown else "*"

    def rate(s: dict) -> float:
        return s["successes"] / s["trials"] if s["trials"] else -1.0

    best = {k: max(rate(stats[m, k]) for m in methods) for k in tasks}
    # the Total pools the tasks every row has: a row's Total never covers more tasks
    # than another's, nor bolds a sum over a task the others lack
    shared = [k for k in tasks if all(stats[m, k]["trials"] for m in methods)]
    pooled = {
        m: (
            sum(stats[m, k]["successes"] for k in shared),
            sum(stats[m, k]["trials"] for k in shared),
        )
        for m in methods
    }
    best_total = max((s / n if n else -1.0) for s, n in pooled.values())

    def better(m: str, ts: list[str]) -> tuple[bool, bool]:
        if m == ours:
            return False, False
        a = [t for k in ts for t in _task_tag(by[k].of(ours), k)]
        b = [t for k in ts for t in _task_tag(by[k].of(m), k)]
        if not a or not b:
            return False, False
        succ, time = paired_tests(a, b)
        s_ok = _p(succ) is not None and _p(succ) < alpha and succ["mean_diff"] > 0
        t_ok = _p(time) is not None and _p(time) < alpha and time["mean_diff"] < 0
        return s_ok, t_ok

    nom_means = [stats[nominal, k]["mean"] for k in shared] if nominal in methods else []
    rows = []
    for m in methods:
        row = [f"**{name(m)}**" if m == ours and markdown else name(m)]
        for k in tasks:
            s = stats[m, k]
            if not s["trials"]:
                row += ["-"] * 4
                continue
            succ = f"{s['successes']}/{s['trials']} ({100 * rate(s):.0f}%)"
            if markdown and rate(s) == best[k]:
                succ = f"**{succ}**"
            s_ok, t_ok = better(m, [k])
            nm = stats[nominal, k]["mean"] if nominal in methods else None
            sp = f"{nm / s['mean']:.2f}x" if nm and s["mean"] else "-"
            row += [
                succ + (star if s_ok else ""),
                _f(s["mean"]),
                _f(s["median"]),
                sp + (star if t_ok else ""),
            ]
        k_s, k_n = pooled[m]
        tot = f"{k_s}/{k_n} ({100 * k_s / k_n:.1f}%)" if k_n else "-"
        if markdown and k_n and k_s / k_n == best_total:
            tot = f"**{tot}**"
        means = [stats[m, k]["mean"] for k in shared]
        if nom_means and None not in nom_means and None not in means:
            sp = f"{(sum(nom_means) / len(shared)) / (sum(means) / len(shared)):.2f}x"
        else:
            sp = "-"
        s_ok, t_ok = better(m, shared) if shared else (False, False)
        row += [tot + (star if s_ok else ""), sp + (star if t_ok else "")]
        rows.append(row)
    header = ["Method"]
    for k in tasks:
        header += [f"{k} Succ.", f"{k} Mean (s)", f"{k} Med. (s)", f"{k} Speedup"]
    over = "" if shared == tasks else f" ({', '.join(shared) or 'no task every row has'})"
    header += [f"Total{over} Succ.", f"Total{over} Speedup"]
    notes = [
        f"Bold: the highest success per task and overall. {star}: {name(ours)} significantly "
        f"better than that method (two-sided paired t-test, p < {alpha}; Succ. on success, "
        "Speedup on the time of the trials both succeeded). Total Speedup = a ratio of means: "
        f"{name(nominal)}'s mean successful time averaged over the tasks, over the method's "
        "averaged likewise (not the mean of the per-task speedups).",
        _sources_note(by, evals, methods),
    ]
    return render(header, rows, title=title, notes=notes, markdown=markdown)


def _sources_note(by: dict[str, Evaluation], evals: Sequence[Evaluation] = (), shown=None) -> str:
    """ "From <task>: <files>": the eval.json files a table read; with the unmerged
    ``evals`` and the ``shown`` labels, only the files that hold a shown method."""
    files: dict[str, list[str]] = {}
    for k, e in by.items():
        if evals and shown is not None:
            keep = [x for x in evals if x.task == k and set(x.labels) & set(shown)]
            paths = [p for x in keep for p in (x.sources or (x.path,))]
        else:
            paths = list(e.sources or (e.path,))
        files[k] = [str(p) for p in paths]
    return "From " + "; ".join(f"{k}: {', '.join(v)}" for k, v in files.items()) + "."


def _task_tag(trials: list[dict], task: str) -> list[dict]:
    """Trials with the task in their pairing key (pooled tests pair within a task)."""
    return [{**t, "config": (task, t["config"])} for t in trials]


# ----------------------------------------------------------------------------- Table II
def table2(
    evals: list[Evaluation],
    ablations: Sequence[tuple[str, str]],
    *,
    ours: str = registry.OURS,
    alpha: float = ALPHA,
    markdown: bool = True,
    name: str | None = None,
) -> str:
    """The paper's Table II: ``ours``' pooled success and time (mean over tasks of its mean
    successful time) in the first row (named ``name``, default the label), then each
    ablation ``(label, description)`` as the difference from it (pp, seconds). ``*``: the
    ablation differs significantly from ``ours`` (two-sided paired t-test over the trials
    of every task, p < alpha): on success (Succ.) or on the time of the trials both
    succeeded (Time). Pooled over the tasks that ``ours`` and every ablation evaluated
    somewhere share (the note names them), so that the rows compare."""
    by = by_task(evals)
    present = [ours] + [a for a, _ in ablations if any(by[k].of(a) for k in by)]
    tasks = [k for k in by if all(by[k].of(m) for m in present)]
    tasks = tasks or [k for k in by if by[k].of(ours)]  # none shared: ours' tasks alone
    star = "\\*" if markdown else "*"

    def tagged(m: str) -> list[dict]:
        return [t for k in tasks for t in _task_tag(by[k].of(m), k)]

    def pooled(m: str) -> tuple[float | None, float | None]:
        ss = [success_stats(by[k].of(m)) for k in tasks]
        n = sum(s["trials"] for s in ss)
        if not tasks or not all(s["trials"] for s in ss):  # pooled over every task shown
            return None, None
        means = [s["mean"] for s in ss]
        time = sum(means) / len(means) if None not in means else None
        return 100 * sum(s["successes"] for s in ss) / n, time

    s0, t0 = pooled(ours)
    if s0 is None:
        raise UsageError(f"no trials of {ours!r} in the evaluations; Table II needs it")
    first = name or ours
    rows = [[f"**{first}**" if markdown else first, f"{s0:.1f}%", _f(t0)]]
    for label, desc in ablations:
        s, t = pooled(label)
        if s is None:
            rows.append([desc, "not evaluated", "-"])
            continue
        succ, time = paired_tests(tagged(label), tagged(ours))
        s_mark = star if _p(succ) is not None and _p(succ) < alpha else ""
        t_mark = star if _p(time) is not None and _p(time) < alpha else ""
        dt = f"{t - t0:+.2f}{t_mark}" if t is not None and t0 is not None else "-"
        rows.append([desc, f"{s - s0:+.1f} pp{s_mark}", dt])
    return render(
        ["Method", "Succ.", "Time (s)"],
        rows,
        title="Table II: design analysis",
        notes=[
            f"First row absolute (success pooled over {', '.join(tasks)}; time = mean over "
            f"tasks of the mean successful time); other rows: change from it. {star}: the "
            f"change is significant (two-sided paired t-test against {first}, p < {alpha}; "
            "Time over the trials both succeeded).",
            _sources_note(by, evals, [ours, *(label for label, _ in ablations)]),
        ],
        markdown=markdown,
    )


# ----------------------------------------------------------------------------- figures


# ----------------------------------------------------------------------------- the report
def table_names(table: str) -> dict[str, str]:
    """label -> row name of the methods of a table (``I``, ``II``, ``beyond``, ``exec``)
    in registry order, read from the registry when called (a method registered later is
    routed to its table)."""
    return {m.label: m.name for m in registry.in_table(table)}


def __getattr__(name: str):
    """``METHOD_NAMES`` (Table I), ``ABLATIONS`` (Table II, as (label, name) pairs),
    ``BEYOND`` (the variants beyond the paper) and ``EXEC`` (the execution-time
    speed-ups): :func:`table_names`, computed on each access."""
    tables = {"METHOD_NAMES": "I", "ABLATIONS": "II", "BEYOND": "beyond", "EXEC": "exec"}
    if name not in tables:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    names = table_names(tables[name])
    return tuple(names.items()) if name == "ABLATIONS" else names


GRASP_HEADER = (
    "method",
    "trials",
    "closed",
    "succ.",
    "close h (mm)",
    "close xy (mm)",
    "speed (mm/s)",
    "track (mrad)",
    "close→lift (steps)",
    "opening@lift (mm)",
)


def grasp_rows(labels: Sequence[str], trials: Sequence[dict], names: Mapping[str, str]) -> list:
    """One row per label: medians of the grasp timing over its trials that closed (and
    over those of them that failed at the grasp, as a second row ``  failed at grasp``)."""
    from egospeedup.eval.grasp import FIELDS, grasp_summary
    from egospeedup.sim import tasks

    grasp_failures = {tasks.task_class(n).grasp_failure for n in tasks.names()}

    rows = []
    specs = (".1f", ".1f", ".0f", ".1f", ".1f", ".1f")
    for label in labels:
        mine = [t for t in trials if t["run"] == label and t.get("grasp")]
        if not mine:
            continue
        grasp_fail = [t for t in mine if t["failure"] in grasp_failures]
        for name, sel in ((names.get(label, label), mine), ("  failed at grasp", grasp_fail)):
            if not sel:
                continue
            g = grasp_summary(sel)
            rows.append(
                [
                    name,
                    g["trials"],
                    g["closed"],
                    sum(t["success"] for t in sel),
                    *(_f(g[f], sp) for f, sp in zip(FIELDS, specs)),
                ]
            )
    return rows


GRASP_NOTE = (
    "Medians over the trials that closed (`egospeedup.eval.grasp`): TCP height above and "
    "horizontal distance to the grasp target at the first close command, TCP speed and the "
    "servo's largest joint tracking error over that control step, control steps from the "
    "close until the TCP rose 10 mm, finger opening then."
)


def grasp_markdown(
    task: str, labels: Sequence[str], trials: Sequence[dict], names: Mapping[str, str]
) -> str | None:
    """One task's grasp timing table (markdown), or None when no trial carries it."""
    rows = grasp_rows(labels, trials, names)
    if not rows:
        return None
    title = f"{task}: grasp timing"
    return render(GRASP_HEADER, rows, title=title, notes=[GRASP_NOTE], markdown=True)


def grasp_table(evals: Sequence[Evaluation], names: Mapping[str, str] | None = None) -> str | None:
    """The grasp timing per task and method (markdown), or None when no trial has it."""
    names = names or {}
    parts = [
        grasp_markdown(task, in_order(e.labels, names), e.trials, names)
        for task, e in by_task(list(evals)).items()
    ]
    parts = [p for p in parts if p]
    return "\n".join(parts) if parts else None


def write_eval_files(out: Path, record: dict, aggs: list[dict]) -> None:
    """The files of one evaluation record, each written atomically: ``eval.json``,
    ``table.md``, ``grasp.md`` (tasks with a grasp) and the two figures; what ``eval``
    writes (it adds the videos) and what ``merge-evals`` writes for a pooled record."""
    from egospeedup.atomic import atomic_output
    from egospeedup.plots import plot_eval
    from egospeedup.provenance import to_json

    labels = [r["label"] for r in record["runs"]]
    task = record["provenance"]["config"]["task"]
    out.mkdir(parents=True, exist_ok=True)
    with atomic_output(out / "eval.json") as tmp:
        tmp.write_text(to_json(record) + "\n", encoding="utf-8")
    with atomic_output(out / "table.md") as tmp:
        tmp.write_text(eval_table(labels, aggs, task, markdown=True), encoding="utf-8")
    grasp = grasp_markdown(task, labels, record["trials"], {})
    if grasp is not None:
        with atomic_output(out / "grasp.md") as tmp:
            tmp.write_text(grasp, encoding="utf-8")
    plot_eval(out, labels, aggs, task)


def against_table(
    evals: Sequence[Evaluation],
    reference: str,
    names: Mapping[str, str] | None = None,
    *,
    alpha: float = ALPHA,
) -> str:
    """Each method against ``reference`` over their paired trials, per task (markdown).

    Per method: success (and per training seed), the difference in success from the
    reference in percentage points with the paired t-test's p, the mean successful time
    with the p of the time difference over the trials both succeeded, the failures by
    phase, and the grasp timing medians (close height, close-to-lift steps) where the
    trials carry it. Rows follow ``names``' order (others after).

    Raises:
        UsageError: ``reference`` is not evaluated on a task.
    """
    from egospeedup.eval.grasp import grasp_summary

    names = names or {}
    parts = []
    for task, e in by_task(list(evals)).items():
        if reference not in e.labels:
            raise UsageError(
                f"--against {reference}: {task} has no such method; expected one of "
                f"{', '.join(e.labels)}"
            )
        ref = e.of(reference)
        members = sorted({t["member"] for t in e.trials})
        rows = []
        for m in in_order(e.labels, names):
            mine = e.of(m)
            st = success_stats(mine)
            seeds = "+".join(
                str(sum(t["success"] for t in mine if t["member"] == k)) for k in members
            )
            if m == reference:
                d_succ, d_time, d_ci, d_every = "-", "-", "-", "-"
            else:
                succ, time = paired_tests(mine, ref)
                d = succ.get("mean_diff")
                d_succ = "-" if d is None else f"{100 * d:+.0f} pp (p {_f(_p(succ), '.2g')})"
                d_time = _f(_p(time), ".2g")
                ci = paired_seed_bootstrap(mine, ref)
                d_ci = "-" if ci is None else f"[{100 * ci[0]:+.0f}, {100 * ci[1]:+.0f}]"
                d_every = every_seed(mine, ref)
            fails = {k: sum(t["failure"] == k for t in mine) for k in e.failure_kinds}
            g = grasp_summary(mine)
            rows.append(
                [
                    names.get(m, m),
                    f"{st['successes']}/{st['trials']} ({seeds})",
                    d_succ,
                    d_ci,
                    d_every,
                    _f(st["mean"]),
                    d_time,
                    *[str(v) for v in fails.values()],
                    _f(g["close_h_mm"], ".1f"),
                    _f(g["lift_steps"], ".1f"),
                ]
            )
        header = [
            "method",
            "succ. (per seed)",
            f"vs {names.get(reference, reference)}",
            "95 % over seeds",
            "every seed",
            "mean (s)",
            "p time",
            *e.failure_kinds,
            "close h (mm)",
            "close→lift",
        ]
        note = (
            f"Paired over (configuration, training seed, sampling seed) with "
            f"{names.get(reference, reference)}: success difference in percentage points and "
            f"the two-sided paired t-test's p (p < {alpha} significant); p time over the "
            "trials both succeeded. 95 % over seeds: the difference's two-level bootstrap "
            "interval (training seeds drawn with replacement, then the paired trials within "
            "each; 2 000 replicates), which the trial-level p leaves out; every seed: higher "
            "/ lower when the difference has that sign on each training seed, else mixed. "
            "Grasp timing: medians over the trials that closed."
        )
        parts.append(
            render(header, rows, title=f"{task}: against {names.get(reference, reference)}",
                   notes=[note, _sources_note({task: e})], markdown=True)
        )  # fmt: skip
    return "\n".join(parts)


def earlier_arm_note(by: Mapping[str, Evaluation], names: Mapping[str, str]) -> str:
    """A note naming, per task, the methods measured (wholly or in part) on the earlier arm
    (no acceleration limit, no protective stop, no instability rule), or "" when none
    was: their rows are not comparable with the others'."""
    lines = []
    for task, e in by.items():
        old = [names.get(m, m) for m in e.labels if earlier_arm(e, m)]
        if old and len(old) < len(e.labels):
            lines.append(f"{task}: {', '.join(old)}")
        elif old:
            lines.append(f"{task}: every method")
    if not lines:
        return ""
    return (
        "\nMeasured on the earlier arm (no acceleration limit, no protective stop; a blow-up "
        "could count as a success), not comparable with the rows measured on the limited "
        "arm: " + "; ".join(lines) + ".\n"
    )


def _write_exec(
    evals: list[Evaluation],
    out: Path,
    labels: set[str],
    nominal: str,
    alpha: float,
    arm_note: str = "",
) -> list[Path]:
    """table1_exec.md (Nominal executed faster, and against training on the same tempo)
    and success_speed.png, when an execution-time method was evaluated."""
    from egospeedup.atomic import atomic_output

    execs = [m for m in table_names("exec") if m in labels]
    if not execs or nominal not in labels:
        return []
    names = registry.names()
    keep = {nominal, *execs}
    te = table1(
        evals,
        nominal=nominal,
        ours=nominal,
        alpha=alpha,
        names={k: v for k, v in names.items() if k in keep},
        exclude=labels - keep,
        title="Beside Table I: Nominal's policies executed faster, no training",
    )
    twins = twin_table(evals, names, alpha)
    with atomic_output(out / "table1_exec.md") as tmp:
        tmp.write_text(te + ("\n" + twins if twins else "") + arm_note, encoding="utf-8")
    written = [out / "table1_exec.md"]
    fig = plot_success_speed(out / "success_speed.png", evals, names)
    if fig is not None:
        written.append(fig)
    return written


def write_report(
    eval_paths: Sequence[str | Path],
    out_dir: str | Path,
    *,
    nominal: str = registry.REFERENCE,
    ours: str = registry.OURS,
    alpha: float = ALPHA,
    tempo_data: Sequence[str] = (),
    against: str | None = None,
    warn=None,
) -> list[Path]:
    """table1.md, table2.md, table1_beyond.md, table1_exec.md, grasp.md (where trials
    carry grasp timing), speeds.md, seeds.md, machines.md, tempo.png, success_speed.png and
    failures.png in ``out_dir`` (and against_<LABEL>.md with ``against``,
    :func:`against_table`) from eval.json files
    (one per task). ``tempo_data``: :func:`parse_tempo_data` entries for the tempo figure,
    checked before anything is written. An existing tempo.png is kept when some method's
    tempo data is not at hand (a fresh clone holds the evaluations, not the training
    files): the report never replaces the figure with one that lacks curves. ``warn``, when given, is called with one line for
    each figure or curve left out and why. Returns the paths written."""
    method_names, ablations = table_names("I"), tuple(table_names("II").items())
    beyond_names, exec_names = table_names("beyond"), table_names("exec")
    from egospeedup.atomic import atomic_output

    evals = [load_evaluation(p) for p in eval_paths]
    by = by_task(evals)
    given = parse_tempo_data(tempo_data, evals)
    if warn is not None:
        for line in provenance_problems(eval_paths):
            warn(line)
    against_text = (  # checked before anything is written
        None if against is None else against_table(evals, against, registry.names(), alpha=alpha)
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    t1 = table1(
        evals,
        nominal=nominal,
        ours=ours,
        alpha=alpha,
        names=method_names,
        exclude=[label for label, _ in ablations] + list(beyond_names) + list(exec_names),
    )
    arm_note = earlier_arm_note(by, registry.names())
    t1 += arm_note
    with atomic_output(out / "table1.md") as tmp:
        tmp.write_text(t1, encoding="utf-8")
    written.append(out / "table1.md")
    labels = {m for e in by.values() for m in e.labels}
    beyond = [m for m in beyond_names if m in labels]
    if beyond and nominal in labels:  # the variants beside the paper's protocol
        bases = [registry.REGISTRY[m].base for m in beyond]
        keep = {nominal, *beyond, *(b for b in bases if b in labels)}
        shown_b = {k: v for k, v in {**method_names, **beyond_names}.items() if k in keep}
        ref = registry.OURS_BEYOND if registry.OURS_BEYOND in labels else ours
        tb = table1(
            evals,
            nominal=nominal,
            ours=ref,
            alpha=alpha,
            names=shown_b,
            exclude=labels - keep,
            title="Table I beside the paper: the variants beyond it, with the methods they change",
        )
        with atomic_output(out / "table1_beyond.md") as tmp:
            tmp.write_text(tb + arm_note, encoding="utf-8")
        written.append(out / "table1_beyond.md")
    written += _write_exec(evals, out, labels, nominal, alpha, arm_note)
    if any(ours in e.labels for e in by.values()):  # Table II: over the tasks it shares
        t2 = table2(evals, ablations, ours=ours, alpha=alpha, name=method_names.get(ours, ours))
        with atomic_output(out / "table2.md") as tmp:
            tmp.write_text(t2 + arm_note, encoding="utf-8")
        written.append(out / "table2.md")
    shown = registry.names()  # figures in the tables' names and order
    if against_text is not None:
        path = out / f"against_{against}.md"
        with atomic_output(path) as tmp:
            tmp.write_text(against_text, encoding="utf-8")
        written.append(path)
    grasp = grasp_table(evals, shown)
    if grasp is not None:
        with atomic_output(out / "grasp.md") as tmp:
            tmp.write_text(grasp, encoding="utf-8")
        written.append(out / "grasp.md")
    written.append(
        plot_failures_by_method(
            out / "failures.png", evals, {k: v for k, v in shown.items() if k not in exec_names},
            exclude=exec_names,
        )
    )  # fmt: skip
    speeds = speed_table(evals, shown)
    with atomic_output(out / "speeds.md") as tmp:
        tmp.write_text(speeds, encoding="utf-8")
    written.append(out / "speeds.md")
    with atomic_output(out / "seeds.md") as tmp:
        tmp.write_text(seed_table(evals, shown), encoding="utf-8")
    written.append(out / "seeds.md")
    with atomic_output(out / "machines.md") as tmp:
        tmp.write_text(machines_table(evals, shown), encoding="utf-8")
    written.append(out / "machines.md")
    with atomic_output(out / "failures.md") as tmp:
        tmp.write_text(failure_phase_table(evals, shown), encoding="utf-8")
    written.append(out / "failures.md")
    found: dict[str, dict] = {k: {} for k in by}
    for e in evals:
        found[e.task].update(tempo_sources(e))
    sources = {}
    for task, srcs in found.items():
        srcs.update(given.get(task, {}))  # named on the command line: they take precedence
        srcs = same_tempo_as_base(srcs)
        sources[task] = {shown.get(m, m): srcs[m] for m in in_order(list(srcs), shown)}
    missing = {
        task: [
            m
            for m in e.labels
            if m not in found[task]
            and m not in given.get(task, {})
            and registry.REGISTRY.get(m) is not None
            and registry.REGISTRY[m].tempo_source != "none"
        ]
        for task, e in by.items()
    }
    kept = (out / "tempo.png").is_file() and any(missing.values())
    if any(sources.values()) and not kept:
        thin = [name for _, name in ablations]
        written.append(plot_tempo_progress(out / "tempo.png", sources, thin=thin))
    if warn is not None:  # say which methods the tempo figure leaves out, and why
        for task, left in missing.items():
            if left:
                warn(
                    (
                        "tempo.png kept as it is: a new one would lack "
                        if kept
                        else "tempo.png leaves out "
                    )
                    + f"{task}'s {', '.join(left)}: their training data is not at hand (a retimed "
                    "method's: `egospeedup retime`, which `make paper` runs; a run's tempo_profile.h5: its training); name each with "
                    "--tempo-data TASK:LABEL=FILE"
                )
        if not any(sources.values()) and not kept:
            warn("no tempo.png: no evaluated method's training data is at hand")
    return written
