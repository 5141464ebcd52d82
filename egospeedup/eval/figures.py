"""Figures of ``egospeedup report``: failures by phase per method, and each method's tempo
over normalised demonstration progress (with where each method's tempo comes from)."""

from __future__ import annotations

import json
from collections.abc import Collection, Sequence
from pathlib import Path

from egospeedup import methods as registry
from egospeedup.errors import InputError, UsageError
from egospeedup.eval.results import Evaluation, by_task, in_order


def plot_failures_by_method(
    path: str | Path,
    evals: list[Evaluation],
    names: dict[str, str] | None = None,
    exclude: Collection[str] = (),
) -> Path:
    """Failures by phase per method, one panel per task (the paper's Fig. 4). ``names``:
    label -> the name on the axis; the bars follow its order, other labels after them;
    labels in ``exclude`` get no bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from egospeedup.plots import save_figure

    by = by_task(evals)
    rows = max(len([m for m in e.labels if m not in exclude]) for e in by.values())
    fig, axes = plt.subplots(  # horizontal bars: a method's name on one readable line
        1, len(by), figsize=(6.0 * len(by), 1.2 + 0.32 * rows), squeeze=False
    )
    for ax, (task, e) in zip(axes[0], by.items()):
        names = names or {}
        methods = in_order([m for m in e.labels if m not in exclude], names)
        left = np.zeros(len(methods))
        n = max(len(e.of(m)) for m in methods)
        y = np.arange(len(methods))
        for kind in e.failure_kinds:
            vals = np.array([sum(t["failure"] == kind for t in e.of(m)) for m in methods], float)
            ax.barh(y, vals, left=left, label=kind.replace("_", " "))
            left += vals
        for i, tot in enumerate(left):
            ax.text(tot + 0.01 * n, i, f"{int(tot)}", ha="left", va="center", fontsize=8)
        ax.set_xlim(0, n * 1.08)
        ax.set_xlabel(f"failed trials (of {n})")
        ax.set_title(f"{task}: failures by phase")
        ax.set_yticks(y, [names.get(m, m) for m in methods], fontsize=8)
        ax.invert_yaxis()  # the tables' order, top to bottom
        ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_tempo_progress(
    path: str | Path,
    files: dict[str, dict[str, Path]],
    bins: int = 50,
    thin: Collection[str] = (),
) -> Path:
    """Each method's tempo over normalised demonstration progress, one panel per task (the
    paper's tempo comparison): the per-step ``tempo`` of its retimed file, averaged over
    episodes on ``bins`` progress bins. ``files``: task -> {method: retimed file}; a method
    whose entry is a ``(lo, hi)`` tuple (SpeedAug's per-sample draw) is drawn as a band.
    A method has one colour in every panel; those in ``thin`` (the ablations) are drawn
    dashed and thinner."""
    import h5py
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from egospeedup.plots import save_figure

    fig, axes = plt.subplots(1, len(files), figsize=(7.0 * len(files), 3.8), squeeze=False)
    centers = (np.arange(bins) + 0.5) / bins
    every = list(dict.fromkeys(m for methods in files.values() for m in methods))
    cmap = plt.get_cmap("tab10" if len(every) <= 10 else "tab20")
    colour = {m: cmap(i % cmap.N) for i, m in enumerate(every)}
    for ax, (task, methods) in zip(axes[0], files.items()):
        for m, src in methods.items():
            if isinstance(src, tuple):
                ax.axhspan(
                    src[0], src[1], alpha=0.12, color="grey", label=f"{m} (U[{src[0]}, {src[1]}])"
                )
                continue
            acc, cnt = np.zeros(bins), np.zeros(bins)
            with h5py.File(src, "r") as f:
                for g in f["data"].values():
                    if "tempo" not in g:
                        continue
                    v = g["tempo"][()]
                    b = np.minimum(
                        (np.arange(len(v)) / max(len(v), 1) * bins).astype(int), bins - 1
                    )
                    np.add.at(acc, b, v)
                    np.add.at(cnt, b, 1)
            if cnt.any():
                style = dict(lw=1.1, ls="--") if m in thin else dict(lw=1.8)
                ax.plot(centers, acc / np.maximum(cnt, 1), color=colour[m], label=m, **style)
        ax.axhline(1.0, color="black", lw=0.7, ls="--")
        ax.set_xlabel("normalised demonstration progress")
        ax.set_ylabel("tempo v (mean over episodes)")
        ax.set_title(f"{task}: tempo per method")
        if ax.get_legend_handles_labels()[0]:  # beside the axes: no curve hidden under it
            ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def tempo_sources(e: Evaluation) -> dict[str, Path | tuple[float, float]]:
    """Each method's tempo, from its first run folder: the tempo profile the run wrote
    (:data:`egospeedup.policy.targets.TEMPO_PROFILE`: a retimed file's per-step tempo,
    SpeedAug's range, AutoSpeed's ratio-head tempo). Runs that predate the profile are read
    through their config.json: SpeedAug's range, AutoSpeed's ``ratio_tempo.h5``, or the
    training file when it is a retimed one. Methods trained on a plain file are left out
    (tempo 1, the dashed line)."""
    import h5py

    from egospeedup.policy.targets import TEMPO_PROFILE, read_tempo_profile

    d = json.loads(e.path.read_text(encoding="utf-8"))
    out: dict[str, Path | tuple[float, float]] = {}
    for label in e.labels:  # a registered method's drawn range needs no run at hand
        m = registry.REGISTRY.get(label)
        if m is not None and m.speed_aug is not None:
            out[label] = m.speed_aug
    for label, rec in d["provenance"].get("inputs", {}).items():
        runs = rec.get("runs") or []
        if not runs:
            continue
        run_dir = Path(runs[0]["run_dir"])
        if (run_dir / TEMPO_PROFILE).is_file():
            src = read_tempo_profile(run_dir / TEMPO_PROFILE)
            if src is not None:
                out[label] = src
            continue
        try:  # a run from before the profile
            cfg = json.loads((run_dir / "config.json").read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            continue
        aug = cfg.get("train", {}).get("speed_aug")
        if aug:
            out[label] = (float(aug[0]), float(aug[1]))
            continue
        if cfg.get("train", {}).get("autospeed"):
            if (run_dir / LEGACY_RATIO_TEMPO).is_file():
                out[label] = run_dir / LEGACY_RATIO_TEMPO
            continue
        data = Path(cfg.get("data", {}).get("path", ""))
        try:
            with h5py.File(data, "r") as f:
                if "retime_method" in f["data"].attrs:
                    out[label] = data
        except (OSError, KeyError):
            continue
    return out


LEGACY_RATIO_TEMPO = "ratio_tempo.h5"
"""Where AutoSpeed runs wrote their ratio-head tempo before every run wrote its profile."""


def same_tempo_as_base(
    sources: dict[str, Path | tuple[float, float]],
) -> dict[str, Path | tuple[float, float]]:
    """``sources`` (label -> tempo source) without the variants whose tempo is their
    base's: a registered variant (``Method.base``, e.g. ``global2x_obs`` of ``global2x``)
    trained on the same retimed file or the same SpeedAug range draws the base's curve
    again, so the tempo figure shows it once, as the base. A variant whose base is not
    there, or whose tempo differs (``ego_ramp``), keeps its own curve. Order is kept."""
    out = {}
    for label, src in sources.items():
        m = registry.REGISTRY.get(label)
        base = None if m is None else m.base
        if base is not None and base in sources and sources[base] == src:
            continue
        out[label] = src
    return out


def parse_tempo_data(
    specs: Sequence[str], evals: Sequence[Evaluation]
) -> dict[str, dict[str, Path | tuple[float, float]]]:
    """``report --tempo-data`` entries, ``[TASK:]LABEL=SOURCE``, checked against the
    evaluations: task -> {label: source}. SOURCE is a file with ``/data/<demo>/tempo``
    (a retimed file, or a run's ``tempo_profile.h5``) or a SpeedAug range
    ``LO:HI``. They name the tempo of methods whose runs' config.json is not at hand (runs
    trained on another machine) and take precedence over :func:`tempo_sources`; TASK may
    be left out when the evaluations cover one task.

    Raises:
        UsageError: a malformed entry, an unknown task or label (naming the valid ones).
        InputError: a file that is missing or holds no per-step tempo.
    """
    import re

    import h5py

    by = by_task(list(evals))
    out: dict[str, dict[str, Path | tuple[float, float]]] = {}
    for spec in specs:
        key, sep, value = spec.partition("=")
        task, _, label = key.rpartition(":")
        if not sep or not label or not value:
            raise UsageError(
                f"--tempo-data {spec!r}: expected [TASK:]LABEL=FILE.h5 or [TASK:]LABEL=LO:HI, "
                "e.g. rope:egospeedup=runs/paper/rope/egospeedup.h5"
            )
        if not task:
            if len(by) != 1:
                raise UsageError(
                    f"--tempo-data {spec!r}: the evaluations cover {len(by)} tasks "
                    f"({', '.join(by)}); name one as TASK:{label}=..."
                )
            task = next(iter(by))
        if task not in by:
            raise UsageError(
                f"--tempo-data {spec!r}: no evaluation of task {task!r}; "
                f"expected one of {', '.join(by)}"
            )
        if label not in by[task].labels:
            raise UsageError(
                f"--tempo-data {spec!r}: {task} has no method {label!r}; "
                f"expected one of {', '.join(by[task].labels)}"
            )
        if re.fullmatch(r"[0-9.]+:[0-9.]+", value):
            from egospeedup.policy.config import parse_tempo_range

            lo, hi = parse_tempo_range(value, "--tempo-data")
            out.setdefault(task, {})[label] = (lo, hi)
            continue
        path = Path(value)
        try:
            with h5py.File(path, "r") as f:
                data = f.get("data")
                ok = isinstance(data, h5py.Group) and any(
                    isinstance(g, h5py.Group) and "tempo" in g for g in data.values()
                )
        except OSError as exc:
            reason = "no such file" if not path.exists() else f"not an HDF5 file ({exc})"
            raise InputError(path, "", f"{reason}; expected a retimed file for {spec!r}") from None
        if not ok:
            raise InputError(
                path,
                "",
                f"no /data/<demo>/tempo (given as {task}:{label}); expected a retimed file "
                "or a run's tempo_profile.h5",
            )
        out.setdefault(task, {})[label] = path
    return out
