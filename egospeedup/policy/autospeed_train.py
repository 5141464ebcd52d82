"""The AutoSpeed training loop (one policy): candidates, selection, stages, ratio head.

The maths is in :mod:`egospeedup.policy.autospeed`; this is its use in training, with
the run directory, checkpoints, logs and resume of every other run
(:mod:`egospeedup.policy.train`). The checkpoint adds ``ratio_head`` and ``ratio_ema``.
"""

from __future__ import annotations

import copy
import json
import time

import numpy as np
import torch

from egospeedup.policy import autospeed as AS
from egospeedup.policy.checkpoint import RATIO_TEMPO, save_checkpoint


def _candidates(m, H: int, device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    v = AS.candidate_tempos(*m.cfg.autospeed)
    M = torch.from_numpy(AS.resample_matrices(v, H, m.window)).float().to(device)
    w = torch.from_numpy(AS.speed_weight(v)).float().to(device)
    return torch.from_numpy(v).float().to(device), M, w


def train_autospeed(m, model, ema, resume: bool, progress: bool, stop_after, n_params: int):
    """Train member ``m`` (a :class:`egospeedup.policy.train._Member` with its tensors)."""
    from egospeedup.display import progress_bar
    from egospeedup.errors import UsageError
    from egospeedup.policy.flow import sample_times
    from egospeedup.policy.runlog import TrainResult, learning_rate
    from egospeedup.policy.runlog import plot_loss as _plot_loss
    from egospeedup.policy.runlog import write_log as _write_log

    cfg, dev = m.cfg, m.device
    if cfg.backbone != "dit":
        raise UsageError(
            "--autospeed needs the dit backbone (its ratio head reads the observation feature)"
        )
    H, A = m.meta.horizon, m.meta.action_dim
    tempos, M, weight = _candidates(m, H, dev)
    V = len(tempos)
    head = AS.RatioHead(model.d, V).to(dev)
    head_ema = copy.deepcopy(head)
    params = [*model.parameters(), *head.parameters()]
    opt = torch.optim.AdamW(params, lr=cfg.lr, betas=cfg.betas, weight_decay=cfg.weight_decay)
    if resume:
        ck = torch.load(m.ckpt_path, map_location=dev, weights_only=True)
        head.load_state_dict(ck["ratio_head"])
        head_ema.load_state_dict(ck["ratio_ema"])
        opt.load_state_dict(ck["optimizer"])
    m.write_config([str(m.run_dir)], n_params)
    encoder = [*model.obs_in.parameters(), model.obs_pos]

    def targets(rows):  # (B, V, H, A) candidate chunks, normalised
        return torch.einsum("vhn,bna->bvha", M, m.tr.windows(rows))

    def all_candidates(x0, t, obs, cond, Y):
        """Noisy inputs (B*V, H, A) of every candidate with one noise and one flow time,
        and the network's velocity on them."""
        tt = t[:, None, None, None]
        xt = ((1 - tt) * x0[:, None] + tt * Y).flatten(0, 1)
        rep = lambda z: z.repeat_interleave(V, dim=0)
        return xt, rep(t), model(xt, rep(t), rep(obs), rep(cond))

    def save() -> None:
        save_checkpoint(
            m.ckpt_path,
            {
                "model": model.state_dict(),
                "ema": ema.state_dict(),
                "ratio_head": head.state_dict(),
                "ratio_ema": head_ema.state_dict(),
                "optimizer": opt.state_dict(),
                "generator": m.gen.get_state(),
                "torch_rng": m.torch_rng,
                "step": m.step,
                "obs_norm": m.obs_n.state(),
                "act_norm": m.act_n.state(),
                "config": json.dumps(cfg.to_dict()),
                "meta": json.dumps(m.meta.to_dict()),
            },
        )
        _write_log(m.run_dir / "train_log.csv", m.log_rows)

    step = m.step
    end = cfg.steps if stop_after is None else min(cfg.steps, stop_after)
    B = cfg.batch_size
    acc, n_acc, t_mark, samples, last, val = 0.0, 0, time.perf_counter(), 0, float("nan"), None
    sps = 0.0
    chosen = torch.zeros(V, dtype=torch.float64)
    interrupted = False
    try:
        with progress_bar(cfg.steps - step, "train autospeed", "step", progress) as bar:
            while step < end:
                stage, lam = AS.schedule(step, cfg.steps)
                for g in opt.param_groups:
                    g["lr"] = learning_rate(step, cfg)
                for p in encoder:
                    p.requires_grad_(stage != "s3")
                rows = torch.randint(len(m.tr), (B,), generator=m.gen, device=dev)
                x0 = torch.randn((B, H, A), generator=m.gen, device=dev)
                t = sample_times(B, m.gen, dev)
                obs = m.tr.obs[m.tr.hist[rows]]
                Y = targets(rows)
                tt = t[:, None, None]
                cond = model.encode(obs)
                feat = cond.mean(dim=1)
                if stage == "s1":  # the mean flow loss over every candidate
                    _, _, pred = all_candidates(x0, t, obs, cond, Y)
                    loss = ((pred - (Y - x0[:, None]).flatten(0, 1)) ** 2).mean()
                else:
                    with torch.no_grad():
                        v_hat = tempos[head(feat).argmax(1)]
                        if stage == "s2":  # select v* by the weighted prediction error
                            xt, t_rep, pred = all_candidates(x0, t, obs, cond, Y)
                            x1_hat = xt + (1 - t_rep)[:, None, None] * pred
                            err = ((x1_hat - Y.flatten(0, 1)) ** 2).mean((1, 2)).view(B, V)
                            idx = AS.select(err, weight, tempos, v_hat, lam)
                        else:  # S3: the candidate the ratio head predicts
                            idx = head(feat).argmax(1)
                    target = Y[torch.arange(B, device=dev), idx]
                    xt = (1 - tt) * x0 + tt * target
                    loss = ((model(xt, t, obs, cond) - (target - x0)) ** 2).mean()
                    if stage == "s2":
                        ce = torch.nn.functional.cross_entropy(head(feat), idx)
                        loss = loss + AS.CE_WEIGHT * ce
                    chosen += torch.bincount(idx.cpu(), minlength=V).double()
                opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, 1.0)
                opt.step()
                decay = min(cfg.ema_decay, (1 + step) / (10 + step))
                with torch.no_grad():
                    for dst, src in ((ema, model), (head_ema, head)):
                        for pe, p in zip(dst.parameters(), src.parameters()):
                            pe.lerp_(p, 1.0 - decay)
                step += 1
                m.step = step
                samples += B
                acc += float(loss.detach())
                n_acc += 1
                bar.update(1)
                if step % cfg.log_every == 0 or step == end:
                    now = time.perf_counter()
                    sps = samples / max(now - t_mark, 1e-9)
                    last = acc / n_acc
                    ckpt = step % cfg.checkpoint_every == 0 or step == end
                    val = _validate(ema, m, tempos, M) if ckpt else None
                    mean_v = (
                        float((chosen * tempos.cpu().double()).sum() / chosen.sum())
                        if chosen.sum() > 0
                        else float("nan")
                    )
                    m.log_rows.append(
                        [
                            step,
                            f"{last:.6f}",
                            "" if val is None else f"{val:.6f}",
                            f"{learning_rate(step - 1, cfg):.3e}",
                            f"{sps:.1f}",
                        ]
                    )
                    bar.set_postfix_str(f"{stage} loss={last:.4f} mean v*={mean_v:.2f}")
                    acc, n_acc, samples, t_mark = 0.0, 0, 0, now
                    chosen.zero_()
                if step % cfg.checkpoint_every == 0 or step == end:
                    save()
    except KeyboardInterrupt:
        interrupted = True
        save()
    if step == cfg.steps:
        _plot_loss(m.run_dir / "loss.png", m.log_rows)
        AS.write_ratio_tempo(
            m.run_dir / RATIO_TEMPO,
            m.spec.data_path,
            ema,
            head_ema,
            m.obs_n,
            m.meta.obs_keys,
            cfg.obs_steps,
            cfg.obs_clip,
            cfg.autospeed,
        )
    return TrainResult(m.run_dir, step, last, val, sps, n_params, interrupted)


@torch.no_grad()
def _validate(ema, m, tempos: torch.Tensor, M: torch.Tensor) -> float | None:
    """Flow loss of the EMA weights on the validation split's v = 1 (or nearest) candidate."""
    va = m.va
    if va is None:
        return None
    dev = va.hist.device
    g = torch.Generator(device=dev).manual_seed(m.cfg.seed + 1)
    n = min(len(va), 2048)
    rows = torch.arange(n, device=dev)
    k = int(np.argmin(np.abs(tempos.cpu().numpy() - 1.0)))
    x1 = torch.einsum("hn,bna->bha", M[k], va.windows(rows))
    obs = va.obs[va.hist[rows]]
    x0 = torch.randn(x1.shape, generator=g, device=dev)
    t = torch.rand(n, generator=g, device=dev)
    tt = t[:, None, None]
    return float(((ema((1 - tt) * x0 + tt * x1, t, obs) - (x1 - x0)) ** 2).mean())
