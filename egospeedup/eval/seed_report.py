"""The report's seed-aware view: every method's success per training seed, with intervals
that account for the spread between training seeds.

Trials of one policy are not independent draws of a method: two policies of one method
trained with different seeds can differ by 20 successes in 50. The paired t-tests of the
tables treat every trial as independent; this table shows, per method and task, the
successes of each training seed, a two-level bootstrap interval of the success rate
(:func:`egospeedup.eval.stats.seed_bootstrap`), the same for the difference from Nominal
and from the entry the method changes (``base`` in the registry;
:func:`~egospeedup.eval.stats.paired_seed_bootstrap`), and whether that difference has
the same sign on every training seed, computed from the records.
"""

from __future__ import annotations

from collections.abc import Mapping

from egospeedup import methods as registry
from egospeedup.eval.results import Evaluation, by_task, in_order
from egospeedup.eval.stats import (
    every_seed,
    pair_key,
    paired_seed_bootstrap,
    per_seed_successes,
    seed_bootstrap,
)


def _diff_cell(a: list[dict], b: list[dict]) -> tuple[str, str]:
    ci = paired_seed_bootstrap(a, b)
    if ci is None:
        return "-", "-"
    ref = {pair_key(t): t for t in b}
    pairs = [(t, ref[pair_key(t)]) for t in a if pair_key(t) in ref]
    d = 100 * sum(bool(x["success"]) - bool(y["success"]) for x, y in pairs) / len(pairs)
    return f"{d:+.0f} [{100 * ci[0]:+.0f}, {100 * ci[1]:+.0f}]", every_seed(a, b)


def seed_table(evals: list[Evaluation], names: Mapping[str, str]) -> str:
    """Per task and method: successes per training seed, the success rate with its
    seed-aware 95 % interval, and the difference from Nominal and from its base (pp, 95 %
    interval; and its sign on every seed)."""
    from egospeedup.eval.markdown import render

    by = by_task(evals)
    ref = registry.REFERENCE
    rows = []
    for task, e in by.items():
        for m in in_order(e.labels, dict(names)):
            trials = e.of(m)
            seeds = per_seed_successes(trials)
            ci = seed_bootstrap(trials)
            n = sum(t for _, _, t in seeds)
            k = sum(s for _, s, _ in seeds)
            rate = f"{100 * k / n:.0f} % [{100 * ci[0]:.0f}, {100 * ci[1]:.0f}]" if ci else "-"
            vs_nom = _diff_cell(trials, e.of(ref)) if m != ref and ref in e.labels else ("", "")
            meth = registry.REGISTRY.get(m)
            base = meth.base if meth is not None else None
            vs_base = (
                _diff_cell(trials, e.of(base))
                if base and base != ref and base in e.labels
                else ("", "")
            )
            rows.append(
                [
                    task,
                    names.get(m, m),
                    " + ".join(f"{s}/{t}" for _, s, t in seeds),
                    rate,
                    vs_nom[0],
                    vs_nom[1],
                    names.get(base, base) if vs_base[0] else "",
                    vs_base[0],
                    vs_base[1],
                ]
            )
    return render(
        [
            "task",
            "method",
            "per training seed",
            "succ. [95 %]",
            "vs Nominal, pp [95 %]",
            "every seed",
            "base",
            "vs base, pp [95 %]",
            "every seed",
        ],
        rows,
        title="Success per training seed, with intervals that account for the seeds",
        notes=[
            "Intervals: two-level bootstrap (2 000 replicates, fixed seed): training seeds "
            "drawn with replacement, then the trials (differences: the paired trials) within "
            "each drawn seed. With two training seeds an interval is wide when the seeds "
            "disagree: that spread is what the trial-level p-values of the other tables leave "
            "out. 'every seed': the difference has that sign on each training seed.",
        ],
        markdown=True,
    )


def _seed_name(run_dir: str | None, k: int) -> str:
    from pathlib import PurePath

    return PurePath(run_dir).name if run_dir else f"run {k}"


def machines_table(evals: list[Evaluation], names: Mapping[str, str]) -> str:
    """Which CPU model trained each training seed of each method, and which ran its
    trials, from the records (``train``'s and ``eval``'s provenance; ``merge-evals``
    keeps each pooled file's). Records made before the CPU was kept say so."""
    from egospeedup.eval.markdown import render

    rows = []
    for task, e in by_task(evals).items():
        for m in in_order(e.labels, dict(names)):
            mach = e.machines.get(m, {})
            dirs = list(e.run_dirs.get(m, ()))
            trained = list(mach.get("trained", ()))
            groups: dict[str, list[str]] = {}
            for k, cpu in enumerate(trained):
                who = cpu or "not recorded"
                groups.setdefault(who, []).append(_seed_name(dirs[k] if k < len(dirs) else None, k))
            rows.append(
                [
                    task,
                    names.get(m, m),
                    "; ".join(f"{', '.join(v)}: {k}" for k, v in groups.items()) or "-",
                    ", ".join(c or "not recorded" for c in mach.get("evaluated", ())) or "-",
                ]
            )
    return render(
        ["task", "method", "trained on (per training seed)", "evaluated on"],
        rows,
        title="Which CPU model trained and evaluated each method",
        notes=[
            "From the records: the host CPU `train` wrote into each run's config.json and "
            "`eval` into its eval.json ('not recorded': the record predates it). Another "
            "CPU model rounds float32 kernels differently: a policy trained on it is another "
            "draw of the same training, and a trial evaluated on it can end a few control "
            "steps apart (`egospeedup compare` counts how many).",
        ],
        markdown=True,
    )
