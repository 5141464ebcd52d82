"""Synthetic robot episodes and human phase tables that follow the file contract.

Used by the tests, the benchmarks and the small example in ``data/example``. The data
are *not* a simulation: actions are smooth random joint trajectories with a gripper
channel that closes at the grasp and opens at the release; phase lengths are drawn
around given means. They exercise the file formats and the equations only.

Run ``python -m egospeedup.synthetic DIR`` to write ``DIR/robot.h5`` and
``DIR/human.csv``.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path

import h5py
import numpy as np

from egospeedup.atomic import atomic_output
from egospeedup.phases import write_phase_table

PHASE_NAMES: tuple[str, ...] = ("approach", "grasp", "manipulate", "release")
#: Mean phase lengths in recorded steps (robot at 10 Hz, human at 20 Hz).
ROBOT_PHASE_MEANS: tuple[int, ...] = (42, 24, 48, 20)
HUMAN_PHASE_MEANS: tuple[int, ...] = (20, 20, 40, 17)


def draw_lengths(
    rng: np.random.Generator, means: Sequence[int], n: int, spread: float = 0.2
) -> np.ndarray:
    """(n, P) positive integer phase lengths, uniform within ±spread of each mean."""
    m = np.asarray(means, dtype=np.float64)
    x = rng.uniform(1 - spread, 1 + spread, size=(n, len(m))) * m
    return np.maximum(1, np.rint(x)).astype(np.int64)


def synthetic_actions(
    rng: np.random.Generator, boundaries: np.ndarray, action_dim: int = 7
) -> np.ndarray:
    """(T, A) float32 actions: smooth joint paths plus a gripper channel (last dim).

    The gripper command is 0 (open) in phase 0, 1 (closed) from the start of phase 1 to
    the start of the last phase, then 0 again.
    """
    T = int(boundaries[-1])
    t = np.linspace(0.0, 1.0, T)
    joints = np.zeros((T, action_dim - 1))
    for k in range(action_dim - 1):
        a, f, ph = rng.normal(0, 0.6), rng.uniform(0.3, 1.5), rng.uniform(0, 2 * np.pi)
        joints[:, k] = a * np.sin(2 * np.pi * f * t + ph) + rng.normal(0, 0.3)
    grip = np.zeros((T, 1))
    if len(boundaries) > 2:
        grip[boundaries[1] : boundaries[-2]] = 1.0
    return np.concatenate([joints, grip], axis=1).astype(np.float32)


def make_robot_file(
    path: str | Path,
    *,
    episodes: int = 8,
    action_dim: int = 7,
    seed: int = 0,
    phase_means: Sequence[int] = ROBOT_PHASE_MEANS,
    phase_names: Sequence[str] | None = PHASE_NAMES,
    fps: float = 10.0,
    image_shape: tuple[int, int, int] | None = None,
    compression: str | None = None,
    with_boundaries: bool = True,
    first: int = 0,
) -> Path:
    """Write a synthetic robot file in the robomimic layout (``env_args``, ``mask/``,
    ``obs/`` and ``next_obs/``).

    Args:
        path: output HDF5.
        episodes: number of episodes ``demo_<first>``, ``demo_<first+1>``, ...
        action_dim: A (last dimension is the gripper).
        seed: RNG seed (same seed, same file contents).
        phase_means: mean phase lengths in steps; their count is P.
        phase_names: stored as ``/data`` ``phase_names`` (None: not stored).
        fps: stored as ``/data`` ``fps``.
        image_shape: (H, W, 3) to add a uint8 ``obs/agentview_image`` (chunked one
            frame per chunk), e.g. for benchmarks.
        compression: HDF5 filter for the image dataset ("gzip", "lzf" or None).
        with_boundaries: store ``phase_boundaries`` on each episode.
        first: index of the first episode name.
    """
    rng = np.random.default_rng(seed)
    lengths = draw_lengths(rng, phase_means, episodes)
    path = Path(path)
    with atomic_output(path) as tmp, h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        data.attrs["fps"] = float(fps)
        if phase_names is not None:
            data.attrs["phase_names"] = np.array(list(phase_names), dtype=h5py.string_dtype())
        total = 0
        for e in range(episodes):
            b = np.concatenate([[0], np.cumsum(lengths[e])]).astype(np.int64)
            T = int(b[-1])
            total += T
            actions = synthetic_actions(rng, b, action_dim)
            g = data.create_group(f"demo_{first + e}")
            g.attrs["num_samples"] = T
            if with_boundaries:
                g.attrs["phase_boundaries"] = b
            g.create_dataset("actions", data=actions)
            obs = g.create_group("obs")
            lag = np.concatenate([actions[:1], actions[:-1]])
            obs.create_dataset("joint_pos", data=lag[:, :-1])
            obs.create_dataset("gripper", data=lag[:, -1:])
            if image_shape is not None:
                img = rng.integers(0, 256, size=(T, *image_shape), dtype=np.uint8)
                obs.create_dataset(
                    "agentview_image",
                    data=img,
                    chunks=(1, *image_shape),
                    compression=compression,
                )
            nxt = g.create_group("next_obs")  # robomimic: obs one step ahead
            for k, v in obs.items():
                arr = v[()]
                nxt.create_dataset(k, data=np.concatenate([arr[1:], arr[-1:]]), chunks=v.chunks)
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps(
            {"env_name": "synthetic", "type": 0, "env_kwargs": {"seed": seed}}
        )
        names = [f"demo_{first + e}".encode() for e in range(episodes)]
        n_val = max(1, episodes // 10) if episodes > 1 else 0
        f.create_dataset("mask/train", data=np.array(names[n_val:], dtype="S"))
        f.create_dataset("mask/valid", data=np.array(names[:n_val], dtype="S"))
    return path


def make_human_table(
    path: str | Path,
    *,
    demos: int = 10,
    seed: int = 1,
    phase_means: Sequence[int] = HUMAN_PHASE_MEANS,
    phase_names: Sequence[str] | None = PHASE_NAMES,
) -> Path:
    """Write a synthetic human phase table (each demo starts at a random frame > 0)."""
    rng = np.random.default_rng(seed)
    lengths = draw_lengths(rng, phase_means, demos)
    table = {}
    for m in range(demos):
        start = int(rng.integers(0, 15))
        table[f"human_{m}"] = np.concatenate([[start], start + np.cumsum(lengths[m])])
    return write_phase_table(path, table, phase_names)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1:
        print("usage: python -m egospeedup.synthetic DIR", file=sys.stderr)
        return 2
    out = Path(args[0])
    make_robot_file(out / "robot.h5", episodes=12, seed=0)
    make_human_table(out / "human.csv", demos=10, seed=1)
    print(f"wrote {out / 'robot.h5'} and {out / 'human.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
