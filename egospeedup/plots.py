"""Figures (matplotlib, imported lazily, Agg backend, written atomically)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egospeedup.atomic import atomic_output
from egospeedup.tempo import step_tempo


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
    path = Path(path)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)
    return path
