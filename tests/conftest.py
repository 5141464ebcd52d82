"""Shared fixtures: small synthetic robot files and phase tables in tmp_path."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from egospeedup.cli import main
from egospeedup.synthetic import make_human_table, make_robot_file


@pytest.fixture
def robot_file(tmp_path: Path) -> Path:
    return make_robot_file(tmp_path / "robot.h5", episodes=5, seed=3)


@pytest.fixture
def human_file(tmp_path: Path) -> Path:
    return make_human_table(tmp_path / "human.csv", demos=6, seed=4)


@pytest.fixture
def cli(capsys):
    """Run the CLI in-process: returns (exit code, stdout, stderr)."""

    def run(*args: object) -> tuple[int, str, str]:
        rc = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return rc, out, err

    return run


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


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A tiny policy trained 20 steps on 2 simulated Block demonstrations (shared)."""
    from egospeedup.policy.config import TrainConfig
    from egospeedup.policy.train import train
    from egospeedup.sim.collect import collect

    tmp = tmp_path_factory.mktemp("ev")
    collect("block", 2, 1, 3, tmp / "data")
    cfg = TrainConfig(
        steps=20,
        d_model=16,
        n_layers=1,
        n_heads=2,
        checkpoint_every=20,
        log_every=10,
        warmup_steps=5,
        device="cpu",
    )
    train(tmp / "data" / "robot.h5", tmp / "run", cfg)
    return tmp
