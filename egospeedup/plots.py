"""Figures (matplotlib, imported lazily, Agg backend, written atomically)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egospeedup.atomic import atomic_output
from egospeedup.errors import UsageError
from egospeedup.tempo import step_tempo

FORMATS = ("png", "svg", "pdf")
"""Figure formats, chosen by the output's extension."""


def figure_format(path: str | Path) -> str:
    """The format of a figure path from its extension; raises UsageError for others."""
    ext = Path(path).suffix.lower().lstrip(".")
    if ext not in FORMATS:
        raise UsageError(
            f"{path}: a figure must end in {', '.join('.' + f for f in FORMATS)}, "
            f"not {Path(path).suffix or '(no extension)'}"
        )
    return ext


def save_figure(fig, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` atomically in the format of ``path``'s extension, and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    fmt = figure_format(path)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_tempo_profile(path: str | Path, result, episodes: int = 4) -> Path:
    """Target tempo over the original demonstration steps, like the paper's Fig. 3.

    One panel per episode (the first ``episodes`` in natural order): the piecewise-
    constant tempo of the training window starting at each step, with the phase
    boundaries marked. ``result`` is a :class:`egospeedup.tempotable.TempoResult`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = min(episodes, len(result.episodes))
    fig, axes = plt.subplots(n, 1, figsize=(7.5, 1.6 + 1.5 * n), sharey=True, squeeze=False)
    ymax = float(result.tempo[:n].max()) * 1.15 + 0.1
    colors = plt.get_cmap("tab10").colors
    for i, ax in enumerate(axes[:, 0]):
        b = result.boundaries[i]
        v = step_tempo(b, result.tempo[i])
        t = np.arange(len(v))
        for p in range(result.num_phases):
            ax.axvspan(b[p], b[p + 1], color=colors[p % 10], alpha=0.12, lw=0)
            ax.text(
                (b[p] + b[p + 1]) / 2,
                ymax * 0.93,
                result.phase_label(p),
                ha="center",
                va="top",
                fontsize=8,
            )
        ax.step(t, v, where="post", color="black", lw=1.6, label="EgoSpeedUp tempo")
        ax.axhline(1.0, color="grey", lw=0.8, ls="--")
        ax.set_ylim(0, ymax)
        ax.set_xlim(0, len(v))
        ax.set_ylabel("tempo v")
        ax.set_title(result.episodes[i], fontsize=9, loc="left")
    axes[-1, 0].set_xlabel("original demonstration step")
    cfg = result.config
    fig.suptitle(
        f"Target tempo ({cfg.scope}, {cfg.agg} of {len(result.refs)} human refs, {cfg.time_base})",
        fontsize=10,
    )
    fig.tight_layout()
    return save_figure(fig, path)


def plot_eval(out_dir: Path, labels: list[str], aggs: list[dict], task: str) -> None:
    """Success against mean successful time per run, and failure counts as stacked bars
    (like the paper's Fig. 4); written to ``out_dir/success_time.png`` and ``failures.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for name, a in zip(labels, aggs):
        if a["mean_time"] is not None:
            ax.scatter(a["mean_time"], 100 * a["success_rate"], s=60)
            ax.annotate(
                name,
                (a["mean_time"], 100 * a["success_rate"]),
                textcoords="offset points",
                xytext=(5, 5),
            )
    if all(a["mean_time"] is None for a in aggs):
        ax.text(
            0.5,
            0.5,
            "no trial succeeded:\nno execution time to show",
            ha="center",
            va="center",
            transform=ax.transAxes,
            fontsize=11,
            color="grey",
        )
        ax.set_xticks([])
    ax.set_xlabel("mean successful execution time (s)")
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(-5, 105)
    ax.set_title(f"{task}: success vs time")
    fig.tight_layout()
    save_figure(fig, out_dir / "success_time.png", dpi=110)

    kinds = list(aggs[0]["failures"])
    # horizontal bars: each method's name on its own line, however long the names are
    fig, ax = plt.subplots(figsize=(6.4, 1.4 + 0.4 * len(labels)))
    y = np.arange(len(labels))
    left = np.zeros(len(labels))
    for k in kinds:
        vals = np.array([a["failures"].get(k, 0) for a in aggs], dtype=float)
        ax.barh(y, vals, left=left, label=k.replace("_", " "))
        left += vals
    n = max(aggs[0]["trials"], 1)
    for i, tot in enumerate(left):
        ax.text(tot + 0.01 * n, i, f"{int(tot)}", ha="left", va="center", fontsize=8)
    ax.set_xlabel(f"failed trials (of {aggs[0]['trials']})")
    ax.set_xlim(0, n * 1.08)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # trials are whole: no 0.25 ticks
    ax.set_yticks(y, labels, fontsize=8)
    ax.invert_yaxis()  # the table's order, top to bottom
    ax.set_title(f"{task}: failures by phase")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)  # never over the bars
    fig.tight_layout()
    save_figure(fig, out_dir / "failures.png", dpi=110)


def plot_entropy_labels(path: str | Path, labels: dict, episodes: int = 4) -> Path:
    """DemoSpeedup's per-step entropy of the first ``episodes`` episodes, with the steps
    labelled precise shaded (as the original's entropy figures)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(labels)[:episodes]
    fig, axes = plt.subplots(len(names), 1, figsize=(7.5, 1.4 + 1.5 * len(names)), squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        lab = labels[name]
        t = np.arange(len(lab.entropy))
        ax.fill_between(
            t,
            0,
            1,
            where=lab.precise,
            transform=ax.get_xaxis_transform(),
            color="tab:red",
            alpha=0.15,
            lw=0,
            step="mid",
            label="precise",
        )
        ax.plot(t, lab.entropy, color="black", lw=1.2, label="entropy")
        ax.set_xlim(0, max(len(t) - 1, 1))
        ax.set_ylabel("entropy")
        ax.set_title(name, fontsize=9, loc="left")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("demonstration step")
    fig.suptitle("DemoSpeedup labels (shaded: precise, 2x; else casual, 4x)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
