"""Training seeds evaluated apart, pooled into one evaluation.

A trial depends only on the policy, the held-out configuration and the sampling seed
(:func:`egospeedup.eval.runner.plan_trials`), never on which other policies were evaluated
beside it. So a method's third training seed, trained and evaluated later, pools with the
record of its first two into exactly the record one ``eval`` of all three would have
written (up to provenance): the later file's training-seed indices (``member``) follow
the earlier file's, the trials are put in ``eval``'s order, and the summaries and paired
tests are computed again over the pooled trials.

Pure Python over the records (no simulation, no torch).
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

from egospeedup.errors import InputError, UsageError
from egospeedup.eval.report import eval_table, write_eval_files
from egospeedup.eval.results import read_eval_record
from egospeedup.eval.stats import ClosedLoopTrial, aggregate
from egospeedup.provenance import file_record, run_record

SAME_CONFIG = (
    "task",
    "trials",
    "seeds",
    "action_steps",
    "flow_steps",
    "gripper_hysteresis",
    "confirm_s",
    "time_limit_s",
    "execution",
)
"""``eval`` settings that change a trial; pooled files must agree on each (``workers`` and
``video`` do not change one)."""

_TRIAL_FIELDS = {f.name for f in fields(ClosedLoopTrial)}


def _setting(config: dict, key: str):
    """A setting as it changes a trial: the execution tempo's values, history and entries,
    not the path of the table they were read from."""
    v = config.get(key)
    if key == "execution" and isinstance(v, dict):
        return {k: x for k, x in v.items() if k != "source"}
    if key == "execution" and isinstance(v, list):
        return [{k: x for k, x in e.items() if k != "source"} for e in v]
    return v


def merge_evaluations(paths: list[Path]) -> tuple[dict, list[dict]]:
    """The ``eval.json`` record, and the per-method summaries, of the evaluations at
    ``paths`` pooled over training seeds.

    Every file must evaluate the same labels, in the same order, with the same settings
    (:data:`SAME_CONFIG`) and different policies (checkpoint hashes); a label's training
    seeds come in the order of the files. The record has ``eval``'s layout: provenance
    (command ``merge-evals``, the shared configuration, every label's runs in pooled order,
    and ``merged_from``: a fingerprint of each file), ``runs``, ``trials`` and ``table``.

    Raises:
        UsageError: fewer than two files, or files that disagree on a setting or labels,
            or that evaluate one policy twice.
        InputError: a file that is not a closed-loop ``eval.json``.
    """
    if len(paths) < 2:
        raise UsageError("give at least two eval.json files to pool")
    records = [read_eval_record(p) for p in paths]
    first_path, first = records[0]
    labels = [r["label"] for r in first["runs"]]
    conf = first["provenance"]["config"]
    for path, rec in records[1:]:
        other = [r["label"] for r in rec["runs"]]
        if other != labels:
            raise UsageError(
                f"{path} evaluates {', '.join(other)} and {first_path} {', '.join(labels)}; "
                "pooled files must evaluate the same methods in the same order"
            )
        c = rec["provenance"]["config"]
        for key in SAME_CONFIG:
            if _setting(c, key) != _setting(conf, key):
                raise UsageError(
                    f"{path} was evaluated with {key} = {c.get(key)!r} and {first_path} with "
                    f"{conf.get(key)!r}; pooled files must share every setting that changes "
                    f"a trial ({', '.join(SAME_CONFIG)})"
                )
    runs: dict[str, list[dict]] = {m: [] for m in labels}
    offset = {m: 0 for m in labels}
    trials: list[tuple[int, dict]] = []  # (method index, the trial as recorded)
    for path, rec in records:
        inputs = rec["provenance"].get("inputs") or {}
        for i, m in enumerate(labels):
            these = list((inputs.get(m) or {}).get("runs") or [])
            dirs = rec["runs"][i].get("run_dirs") or []
            if not these:
                these = [{"run_dir": d} for d in dirs]
            seen = {r.get("checkpoint_sha256") for r in runs[m]} - {None}
            for r in these:
                if r.get("checkpoint_sha256") in seen:
                    raise UsageError(
                        f"{path} evaluates the policy {r.get('run_dir')} of {m!r} that an "
                        "earlier file already holds (same checkpoint); pool different "
                        "training seeds"
                    )
            n_members = len(these)
            for t in rec["trials"]:
                if t["run"] != m:
                    continue
                if not 0 <= t["member"] < n_members:
                    raise InputError(
                        path, f"method {m!r}", f"a trial of training seed {t['member']}, "
                        f"but the record lists {n_members} run(s)"
                    )  # fmt: skip
                trials.append((i, {**t, "member": t["member"] + offset[m]}))
            host = rec["provenance"].get("host_cpu")
            runs[m] += [{**r, "evaluated_on": r.get("evaluated_on", host)} for r in these]
            offset[m] += n_members
    trials.sort(key=lambda x: (x[0], x[1]["config"], x[1]["member"], x[1]["seed"]))
    kinds = tuple(first["runs"][0]["failures"])
    aggs = aggregate(
        [
            ClosedLoopTrial(**{**{k: v for k, v in t.items() if k in _TRIAL_FIELDS}, "run": i})
            for i, t in trials
        ],
        len(labels),
        kinds,
    )
    config = {**conf, "merged_from": [file_record(p) for p, _ in records]}
    record = {
        "provenance": run_record("merge-evals", config, {m: {"runs": runs[m]} for m in labels}),
        "runs": [
            {"label": m, "run_dirs": [r.get("run_dir") for r in runs[m]], **agg}
            for m, agg in zip(labels, aggs)
        ],
        "trials": [t for _, t in trials],
        "table": eval_table(labels, aggs, conf["task"]),
    }
    return record, aggs


def write_merged(record: dict, aggs: list[dict], out: Path) -> None:
    """Write a pooled record as ``eval`` writes its own
    (:func:`egospeedup.eval.report.write_eval_files`)."""
    write_eval_files(out, record, aggs)
