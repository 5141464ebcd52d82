"""Small file builders shared by the test modules (hand-made robot files, CSVs)."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np


def write_csv(path: Path, text: str) -> Path:
    path.write_text(text.strip() + "\n", encoding="utf-8")
    return path


def tiny_robot(path: Path, episodes: dict[str, dict], **data_attrs) -> Path:
    """Write a hand-made robot file: name -> {"actions": ..., "phase_boundaries": ...}."""
    with h5py.File(path, "w") as f:
        d = f.create_group("data")
        for k, v in data_attrs.items():
            d.attrs[k] = v
        for name, ep in episodes.items():
            g = d.create_group(name)
            if "actions" in ep:
                g.create_dataset("actions", data=np.asarray(ep["actions"]))
            if "phase_boundaries" in ep:
                g.attrs["phase_boundaries"] = np.asarray(ep["phase_boundaries"])
            g.create_group("obs").create_dataset(
                "x", data=np.zeros((len(ep.get("actions", [0])), 2))
            )
    return path
