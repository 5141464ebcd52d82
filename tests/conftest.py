"""Shared fixtures: small synthetic robot files and phase tables in tmp_path."""

from __future__ import annotations

from pathlib import Path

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
