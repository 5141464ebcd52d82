"""A run directory on disk: its checkpoint and its typed metadata, in one place.

A run directory (from ``egospeedup train``) holds ``config.json`` (the resolved
:class:`TrainConfig`, the :class:`RunMeta`, the data file's fingerprint, provenance),
``checkpoint.pt`` (weights, EMA weights, optimiser, step, RNG states, normalisers; the
config and meta again as JSON strings, so the checkpoint alone is enough to run the
policy; loadable with ``weights_only=True``), ``train_log.csv`` and ``loss.png``.

Training (:mod:`egospeedup.policy.train`) writes it, inference
(:mod:`egospeedup.policy.policy`) and evaluation read it through :func:`load_checkpoint`
and :func:`read_run_config`; neither imports the other.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from egospeedup.errors import InputError

CHECKPOINT = "checkpoint.pt"
CONFIG = "config.json"


@dataclass(frozen=True)
class RunMeta:
    """What a run learned from its data: shapes, keys and the relative frame.

    Attributes:
        obs_keys, obs_dims: the observation keys, concatenated in this order, and sizes.
        obs_dim: their total size D.
        action_dim: A; horizon: H (chunk length).
        retimed: whether the targets came from a retimed file's ``action_chunks``.
        episodes, train_samples, valid_samples: sizes of the data and the split.
        relative: where the current joint positions sit in the observation vector when
            joint targets are predicted relative to them (``{"key", "offset", "dims"}``),
            else None (absolute targets).
    """

    obs_keys: tuple[str, ...]
    obs_dims: tuple[int, ...]
    obs_dim: int
    action_dim: int
    horizon: int
    retimed: bool
    episodes: int
    train_samples: int
    valid_samples: int
    relative: dict | None

    def to_dict(self) -> dict:
        d = asdict(self)
        d["obs_keys"], d["obs_dims"] = list(self.obs_keys), list(self.obs_dims)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> RunMeta:
        known = {f.name for f in fields(cls)}
        kw = {k: v for k, v in d.items() if k in known}
        kw["obs_keys"] = tuple(kw["obs_keys"])
        kw["obs_dims"] = tuple(int(x) for x in kw["obs_dims"])
        return cls(**kw)


def relative_frame(
    obs_keys: list[str], obs_dims: list[int], action_dim: int, key: str, required: bool = False
) -> dict | None:
    """Where the observation ``key`` (the current joint positions) sits in the observation
    vector, if the run predicts joint targets relative to it; None: absolute targets
    (``key`` empty or ``none``, or, unless ``required``, absent or wider than the actions).

    Raises:
        UsageError: ``required`` and ``key`` is not an observation of the run, or wider
            than the actions (its values offset the first action dimensions).
    """
    from egospeedup.errors import UsageError

    if not key or key.lower() == "none":
        return None
    if key not in obs_keys:
        if required:
            raise UsageError(
                f"--relative-key {key!r} is not an observation of the run; expected one of "
                f"{', '.join(obs_keys)}, or none for absolute targets"
            )
        return None
    i = obs_keys.index(key)
    if obs_dims[i] > action_dim:
        if required:
            raise UsageError(
                f"--relative-key {key!r} has {obs_dims[i]} values, more than the "
                f"{action_dim} action dimensions it would offset; expected a key at most as "
                "wide as the actions, or none"
            )
        return None
    return {"key": key, "offset": int(sum(obs_dims[:i])), "dims": int(obs_dims[i])}


def chunk_base(obs: np.ndarray, rel: dict | None, action_dim: int) -> np.ndarray:
    """(N, A) offsets of the relative frame: targets are ``chunk - base`` in training and
    ``prediction + base`` at inference. The current joint positions sit in the first
    ``rel["dims"]`` action dimensions, zeros elsewhere (all zeros when ``rel`` is None).

    Args:
        obs: (N, D) observation vectors (the latest step of each sample's history).
    """
    base = np.zeros((obs.shape[0], action_dim), dtype=np.float32)
    if rel is not None:
        base[:, : rel["dims"]] = obs[:, rel["offset"] : rel["offset"] + rel["dims"]]
    return base


def build_model(meta: RunMeta, cfg):
    """The network of a run (``cfg``: its :class:`TrainConfig`)."""
    from egospeedup.policy.network import ChunkDiT, ChunkMLP

    if cfg.backbone == "mlp":
        return ChunkMLP(
            meta.action_dim,
            meta.obs_dim,
            meta.horizon,
            cfg.obs_steps,
            cfg.mlp_width,
            cfg.mlp_layers,
            cfg.dropout,
        )
    return ChunkDiT(
        meta.action_dim,
        meta.obs_dim,
        meta.horizon,
        cfg.obs_steps,
        cfg.d_model,
        cfg.n_layers,
        cfg.n_heads,
        cfg.dropout,
    )


def read_run_config(run_dir: str | Path) -> dict:
    """``config.json`` of a run directory, with a clear error when it is not one.

    Raises:
        InputError: the folder does not exist, is not a folder, or holds no run.
    """
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise InputError(run_dir, "", "no such run folder")
    if not run_dir.is_dir():
        raise InputError(run_dir, "", "is a file; expected a run folder from `egospeedup train`")
    missing = [n for n in (CHECKPOINT, CONFIG) if not (run_dir / n).is_file()]
    if missing:
        raise InputError(
            run_dir,
            "",
            f"is not a run folder (no {' or '.join(missing)}); expected the output folder of "
            "`egospeedup train`",
        )
    try:
        return json.loads((run_dir / CONFIG).read_text())
    except (OSError, ValueError) as exc:
        raise InputError(run_dir / CONFIG, "", f"cannot be read as JSON ({exc})") from None


def save_checkpoint(path: Path, state: dict) -> None:
    """Write a checkpoint atomically (temporary file, then rename). Saved through a file
    object, so that the archive's inner folder is torch's fixed name rather than the
    temporary file's: the same state gives the same bytes (and the same SHA-256)."""
    import torch

    from egospeedup.atomic import atomic_output

    with atomic_output(path) as tmp, open(tmp, "wb") as fh:
        torch.save(state, fh)


def checkpoint_step(path: str | Path) -> int:
    """The optimiser steps a checkpoint file has trained (its ``step``)."""
    import torch

    return int(torch.load(path, map_location="cpu", weights_only=True)["step"])


def load_checkpoint(run_dir: str | Path, device: str = "cpu") -> dict:
    """The checkpoint of a run directory, with ``config`` and ``meta`` decoded.

    Returns the stored dict with ``config`` a :class:`TrainConfig` and ``meta`` a
    :class:`RunMeta`.

    Raises:
        InputError: no run there, or a file that is not an egospeedup checkpoint.
    """
    import torch

    from egospeedup.policy.config import TrainConfig

    run_dir = Path(run_dir)
    read_run_config(run_dir)
    path = run_dir / CHECKPOINT
    try:
        ck = torch.load(path, map_location=device, weights_only=True)
        ck["config"] = TrainConfig.from_dict(json.loads(ck["config"]))
        ck["meta"] = RunMeta.from_dict(json.loads(ck["meta"]))
    except Exception as exc:  # a corrupt or foreign file
        raise InputError(
            path, "", f"cannot be loaded as an egospeedup checkpoint ({type(exc).__name__})"
        ) from None
    return ck


INFERENCE_KEYS = ("ema", "obs_norm", "act_norm", "step", "config", "meta")
"""What a policy needs to act (:class:`egospeedup.policy.policy.Policy`): the EMA weights,
the normalisers, the step trained, the config and meta."""


def project_relative(value, root: Path | None = None):
    """``value`` (JSON: dicts, lists, strings) with every absolute path under ``root``
    (default: the working directory, the project) made relative to it, inside strings
    too (an argv, a path): a shipped copy names no machine's folders."""
    root_s = str((root or Path.cwd()).resolve()) + "/"
    if isinstance(value, dict):
        return {k: project_relative(v, root) for k, v in value.items()}
    if isinstance(value, list):
        return [project_relative(v, root) for v in value]
    if isinstance(value, str):
        return value.replace(root_s, "")
    return value


def export_policy(run_dir: str | Path, out_dir: str | Path) -> Path:
    """Write an inference-only copy of a run: ``config.json`` as it is, and a
    ``checkpoint.pt`` with :data:`INFERENCE_KEYS` only (about a third of the full one; no
    optimiser, training weights or RNG states), plus ``exported_from``: the SHA-256 of the
    full checkpoint it came from, the one an evaluation's provenance names. ``eval`` runs
    it exactly as the full run (the same EMA weights); ``train --resume`` refuses it.

    Raises:
        InputError: ``run_dir`` is not a run (see :func:`read_run_config`).
    """
    import torch

    from egospeedup.atomic import atomic_output
    from egospeedup.provenance import sha256_file

    run_dir, out_dir = Path(run_dir), Path(out_dir)
    read_run_config(run_dir)
    src = run_dir / CHECKPOINT
    ck = torch.load(src, map_location="cpu", weights_only=True)
    slim = {k: ck[k] for k in INFERENCE_KEYS}
    slim["exported_from"] = sha256_file(src)
    out_dir.mkdir(parents=True, exist_ok=True)
    config = project_relative(json.loads((run_dir / CONFIG).read_text(encoding="utf-8")))
    with atomic_output(out_dir / CONFIG) as tmp:
        tmp.write_text(json.dumps(config, indent=2) + "\n", encoding="utf-8")
    save_checkpoint(out_dir / CHECKPOINT, slim)
    return out_dir
