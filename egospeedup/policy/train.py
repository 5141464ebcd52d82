"""`egospeedup train`: fit the flow-matching chunk policy to a (retimed) robot file.

Run directory: ``config.json`` (resolved config, data hash, shapes), ``checkpoint.pt``
(weights, EMA, optimiser, step, RNG state, normaliser; written atomically every
``checkpoint_every`` steps and at the end; loadable with ``weights_only=True``),
``train_log.csv`` (step, loss, val_loss, lr, samples_per_s) and ``loss.png``.
``resume=True`` continues from the checkpoint and gives the same result as an
uninterrupted run; Ctrl-C saves a checkpoint and stops cleanly.
"""

from __future__ import annotations

import copy
import csv
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from egospeedup.atomic import atomic_output
from egospeedup.errors import InputError, UsageError
from egospeedup.policy.config import TrainConfig
from egospeedup.policy.dataset import ChunkData, load_chunk_data
from egospeedup.policy.flow import flow_loss, masked_mse, sample
from egospeedup.policy.network import ChunkDiT, count_parameters
from egospeedup.policy.normalizer import MinMax
from egospeedup.provenance import file_record, run_record, sha256_file, to_json

CHECKPOINT = "checkpoint.pt"
LOG_COLUMNS = ("step", "loss", "val_loss", "lr", "samples_per_s")


def learning_rate(step: int, cfg: TrainConfig) -> float:
    """Linear warm-up to ``lr``, then cosine decay to ``lr_final`` at ``steps``."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    span = max(cfg.steps - cfg.warmup_steps, 1)
    p = min((step - cfg.warmup_steps) / span, 1.0)
    return cfg.lr_final + 0.5 * (cfg.lr - cfg.lr_final) * (1 + math.cos(math.pi * p))


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise UsageError("--device cuda but no CUDA device is available; use --device cpu or auto")
    if name not in ("cpu", "cuda"):
        raise UsageError(f"unknown device {name!r}; expected auto, cpu or cuda")
    return torch.device(name)


@dataclass
class TrainResult:
    run_dir: Path
    step: int
    final_loss: float
    val_loss: float | None
    samples_per_s: float
    parameters: int
    interrupted: bool


def build_model(meta: dict, cfg: TrainConfig) -> ChunkDiT:
    return ChunkDiT(
        meta["action_dim"],
        meta["obs_dim"],
        meta["horizon"],
        cfg.obs_steps,
        cfg.d_model,
        cfg.n_layers,
        cfg.n_heads,
        cfg.dropout,
    )


def relative_frame(
    obs_keys: list[str], obs_dims: list[int], action_dim: int, key: str
) -> dict | None:
    """Where the current joint positions sit in the observation vector, if the run predicts
    joint targets relative to them (``TrainConfig.relative_to``)."""
    if not key or key not in obs_keys:
        return None
    i = obs_keys.index(key)
    if obs_dims[i] > action_dim:
        return None
    return {"key": key, "offset": int(sum(obs_dims[:i])), "dims": int(obs_dims[i])}


def chunk_base(obs: np.ndarray, rel: dict | None, action_dim: int) -> np.ndarray:
    """(N, A) offsets subtracted from each step's chunk before normalisation: the current
    joint positions in the first ``dims`` action dimensions, zeros elsewhere."""
    base = np.zeros((obs.shape[0], action_dim), dtype=np.float32)
    if rel is not None:
        base[:, : rel["dims"]] = obs[:, rel["offset"] : rel["offset"] + rel["dims"]]
    return base


class _Tensors:
    """The dataset on the device, normalised (targets relative to ``rel`` where given)."""

    def __init__(
        self,
        data: ChunkData,
        idx: np.ndarray,
        obs_n: MinMax,
        act_n: MinMax,
        device: torch.device,
        rel: dict | None,
    ) -> None:
        self.obs = obs_n.encode(torch.from_numpy(data.obs).to(device))
        self.rel, self.obs_scale, self.act_scale = rel, obs_n.scale, act_n.scale
        self.hist = torch.from_numpy(data.history[idx]).to(device)
        targets = data.chunks[idx] - chunk_base(data.obs[idx], rel, data.action_dim)[:, None, :]
        self.chunks = act_n.encode(torch.from_numpy(targets).to(device))
        self.valid = torch.from_numpy(data.valid[idx]).to(device)

    def __len__(self) -> int:
        return len(self.hist)

    def batch(
        self, rows: torch.Tensor, noise: float = 0.0, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(chunks, obs history, mask) of ``rows``; with ``noise`` > 0 the observed joint
        positions are perturbed by eps ~ N(0, noise^2) (the same at every history step) and
        the relative targets by -eps, i.e. the demonstrated absolute targets are kept."""
        x1, obs = self.chunks[rows], self.obs[self.hist[rows]]
        if noise > 0 and self.rel is not None:
            o, d = self.rel["offset"], self.rel["dims"]
            eps = noise * torch.randn((len(rows), d), generator=generator, device=x1.device)
            obs = obs.clone()
            obs[:, :, o : o + d] += (2.0 * eps / self.obs_scale[o : o + d])[:, None, :]
            x1 = x1.clone()
            x1[:, :, :d] -= (2.0 * eps / self.act_scale[:d])[:, None, :]
        return x1, obs, self.valid[rows]


def train(
    data_path: str | Path,
    run_dir: str | Path,
    cfg: TrainConfig,
    *,
    resume: bool = False,
    progress: bool = False,
    stop_after: int | None = None,
) -> TrainResult:
    """Train (or resume) a policy. ``stop_after`` ends this call early at that step (tests)."""
    from tqdm import tqdm

    data_path, run_dir = Path(data_path), Path(run_dir)
    if cfg.steps < 1 or cfg.batch_size < 1:
        raise UsageError("--steps and --batch-size must be >= 1")
    ckpt_path = run_dir / CHECKPOINT
    if resume and not ckpt_path.is_file():
        raise UsageError(f"--resume but {ckpt_path} does not exist")
    if not resume and ckpt_path.exists():
        raise UsageError(
            f"{run_dir} already holds a run; pass --resume to continue it or choose another folder"
        )
    if resume:
        saved = json.loads((run_dir / "config.json").read_text())
        cfg = TrainConfig.from_dict({**saved["train"], "steps": cfg.steps, "device": cfg.device})
    device = resolve_device(cfg.device)
    torch.set_num_threads(max(1, cfg.threads))

    data = load_chunk_data(data_path, cfg.obs_keys or None, cfg.obs_steps)
    data_hash = sha256_file(data_path)  # the file is read once for its hash
    data_record = file_record(data_path, sha256=data_hash)
    train_idx, val_idx = data.split(cfg.valid_fraction, cfg.seed)
    if len(train_idx) == 0:
        raise InputError(data_path, "", "no training samples after the validation split")
    meta = {
        "obs_keys": data.obs_keys,
        "obs_dims": data.obs_dims,
        "obs_dim": int(data.obs.shape[1]),
        "action_dim": data.action_dim,
        "horizon": data.horizon,
        "retimed": data.retimed,
        "episodes": len(data.episodes),
        "train_samples": len(train_idx),
        "valid_samples": len(val_idx),
        "relative": relative_frame(data.obs_keys, data.obs_dims, data.action_dim, cfg.relative_to),
    }
    if resume and saved["data"]["sha256"] != data_hash:
        raise UsageError(f"{data_path} is not the file this run was trained on (its hash differs)")

    # ---- seeding: one generator drives initialisation, batches and noise
    torch.manual_seed(cfg.seed)
    gen = torch.Generator(device=device).manual_seed(cfg.seed)
    train_steps_obs = torch.from_numpy(np.unique(data.history[train_idx]))
    obs_n = MinMax.fit(torch.from_numpy(data.obs)[train_steps_obs])
    rel = meta["relative"]
    targets = (
        data.chunks[train_idx] - chunk_base(data.obs[train_idx], rel, data.action_dim)[:, None, :]
    )
    act_n = MinMax.fit(torch.from_numpy(targets[data.valid[train_idx]]))
    model = build_model(meta, cfg).to(device)
    ema = copy.deepcopy(model).requires_grad_(False)
    opt = torch.optim.AdamW(
        model.parameters(), lr=cfg.lr, betas=cfg.betas, weight_decay=cfg.weight_decay
    )
    step, log_rows = 0, []
    if resume:
        ck = torch.load(ckpt_path, map_location=device, weights_only=True)
        model.load_state_dict(ck["model"])
        ema.load_state_dict(ck["ema"])
        opt.load_state_dict(ck["optimizer"])
        gen.set_state(
            ck["generator"].to(gen.get_state().device) if device.type == "cpu" else ck["generator"]
        )
        torch.set_rng_state(ck["torch_rng"])
        obs_n, act_n = MinMax.from_state(ck["obs_norm"]), MinMax.from_state(ck["act_norm"])
        step = int(ck["step"])
        log_rows = _read_log(run_dir / "train_log.csv", step)
    obs_n_d, act_n_d = obs_n.to(device), act_n.to(device)
    tr = _Tensors(data, train_idx, obs_n_d, act_n_d, device, meta["relative"])
    va = (
        _Tensors(data, val_idx, obs_n_d, act_n_d, device, meta["relative"])
        if len(val_idx)
        else None
    )

    config = {
        "train": cfg.to_dict(),
        "model": {**meta, "parameters": count_parameters(model), "device": str(device)},
        "data": data_record,
        "provenance": run_record("train", cfg.to_dict(), {"data": data_record}),
    }
    run_dir.mkdir(parents=True, exist_ok=True)
    with atomic_output(run_dir / "config.json") as tmp:
        tmp.write_text(to_json(config) + "\n")

    def save() -> None:
        state = {
            "model": model.state_dict(),
            "ema": ema.state_dict(),
            "optimizer": opt.state_dict(),
            "generator": gen.get_state(),
            "torch_rng": torch.get_rng_state(),
            "step": step,
            "obs_norm": obs_n.state(),
            "act_norm": act_n.state(),
            "config": json.dumps(cfg.to_dict()),
            "meta": json.dumps(meta),
        }
        with atomic_output(ckpt_path) as tmp:
            torch.save(state, tmp)
        _write_log(run_dir / "train_log.csv", log_rows)

    end = cfg.steps if stop_after is None else min(cfg.steps, stop_after)
    interrupted, loss_acc, n_acc, t_mark, samples = False, 0.0, 0, time.perf_counter(), 0
    sps, last_loss, val = 0.0, float("nan"), None
    bar = tqdm(
        total=cfg.steps,
        initial=step,
        desc="train",
        unit="step",
        disable=not progress,
        dynamic_ncols=True,
    )
    model.train()
    try:
        while step < end:
            lr = learning_rate(step, cfg)
            for g in opt.param_groups:
                g["lr"] = lr
            rows = torch.randint(len(tr), (cfg.batch_size,), generator=gen, device=device)
            x1, obs, mask = tr.batch(rows, cfg.joint_noise, gen)
            loss, _parts = flow_loss(
                model, ema, x1, obs, mask, gen, cfg.consistency_fraction, cfg.consistency_dt
            )
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            decay = min(cfg.ema_decay, (1 + step) / (10 + step))
            with torch.no_grad():
                for pe, pm in zip(ema.parameters(), model.parameters()):
                    pe.lerp_(pm, 1.0 - decay)
            step += 1
            samples += cfg.batch_size
            loss_acc += float(loss.detach())
            n_acc += 1
            bar.update(1)
            if step % cfg.log_every == 0 or step == end:
                now = time.perf_counter()
                sps = samples / max(now - t_mark, 1e-9)
                last_loss = loss_acc / n_acc
                val = (
                    _validate(ema, va, gen, cfg)
                    if (step % cfg.checkpoint_every == 0 or step == end)
                    else None
                )
                log_rows.append(
                    [
                        step,
                        f"{last_loss:.6f}",
                        "" if val is None else f"{val:.6f}",
                        f"{lr:.3e}",
                        f"{sps:.1f}",
                    ]
                )
                bar.set_postfix(loss=f"{last_loss:.4f}", sps=f"{sps:.0f}")
                loss_acc, n_acc, samples, t_mark = 0.0, 0, 0, now
            if step % cfg.checkpoint_every == 0 or step == end:
                save()
    except KeyboardInterrupt:
        interrupted = True
        save()
    finally:
        bar.close()
    if step == cfg.steps:
        _plot_loss(run_dir / "loss.png", log_rows)
    return TrainResult(run_dir, step, last_loss, val, sps, count_parameters(model), interrupted)


@torch.no_grad()
def _validate(
    ema: ChunkDiT, va: _Tensors | None, gen: torch.Generator, cfg: TrainConfig
) -> float | None:
    """Flow-matching loss of the EMA model on the validation split (fixed noise seed)."""
    if va is None:
        return None
    ema.eval()
    g = torch.Generator(device=va.chunks.device).manual_seed(cfg.seed + 1)
    n = min(len(va), 2048)
    rows = torch.arange(n, device=va.chunks.device)
    x1, obs, mask = va.batch(rows)
    x0 = torch.randn(x1.shape, generator=g, device=x1.device)
    t = torch.rand(n, generator=g, device=x1.device)
    tt = t[:, None, None]
    v = ema((1 - tt) * x0 + tt * x1, t, obs)
    return float(masked_mse(v, x1 - x0, mask))


def _write_log(path: Path, rows: list[list]) -> None:
    with atomic_output(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(LOG_COLUMNS)
        w.writerows(rows)


def _read_log(path: Path, upto: int) -> list[list]:
    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        return [r for r in list(csv.reader(fh))[1:] if r and int(r[0]) <= upto]


def _plot_loss(path: Path, rows: list[list]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [int(r[0]) for r in rows]
    loss = [float(r[1]) for r in rows]
    vsteps = [int(r[0]) for r in rows if r[2]]
    vloss = [float(r[2]) for r in rows if r[2]]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(steps, loss, label="train (batch mean)")
    if vloss:
        ax.plot(vsteps, vloss, "o-", label="validation (EMA, flow loss)")
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    ax.set_yscale("log")
    ax.legend()
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


__all__ = ["TrainResult", "learning_rate", "sample", "train"]
