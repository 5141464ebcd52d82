"""AutoSpeed's objective in the one training loop: candidates, selection, stages, ratio head.

The maths is in :mod:`egospeedup.methods.autospeed.model`; this is its use in training. The
loop (:mod:`egospeedup.policy.loop`) gives it the schedule, optimiser, EMA, logs,
checkpoints, resume and interrupt handling of every other method.
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from egospeedup.methods.autospeed import model as AS
from egospeedup.policy.network import count_parameters
from egospeedup.policy.targets import TEMPO_PROFILE


def _candidates(m, H: int, device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    v = AS.candidate_tempos(*m.cfg.autospeed)
    M = torch.from_numpy(AS.resample_matrices(v, H, m.tr.src.window)).float().to(device)
    w = torch.from_numpy(AS.speed_weight(v)).float().to(device)
    return torch.from_numpy(v).float().to(device), M, w


class AutoSpeedObjective:
    """AutoSpeed's part of the one training loop (:mod:`egospeedup.policy.loop`) for one
    member ``m`` (a :class:`egospeedup.policy.train._Member` with its tensors).

    Each step draws a batch, builds every candidate tempo's chunk (Eq. AS-1, the
    resampling matrices of :func:`egospeedup.methods.autospeed.model.resample_matrices`) and,
    by the stage of :func:`egospeedup.methods.autospeed.model.schedule`: S1 the mean flow loss
    over all candidates; S2 the flow loss on the candidate selected by the weighted
    prediction error (:func:`egospeedup.methods.autospeed.model.select`) plus the ratio head's
    cross-entropy on it; S3 the flow loss on the ratio head's own choice, with the
    observation encoder frozen. The ratio head and its EMA are optimised and averaged
    with the network; its checkpoint adds ``ratio_head`` and ``ratio_ema``.
    """

    desc = "train autospeed"
    fused = False

    def __init__(self, m, model, ema, ck: dict | None) -> None:
        from egospeedup.errors import UsageError

        cfg, dev = m.cfg, m.device
        if cfg.backbone != "dit":
            raise UsageError(
                "--autospeed needs the dit backbone (its ratio head reads the observation feature)"
            )
        self.m, self.members, self.cfg, self.device = m, [m], cfg, dev
        self.model, self.ema = model, ema
        self.n_params = count_parameters(model)
        self.H, self.A = m.meta.horizon, m.meta.action_dim
        self.tempos, self.M, self.weight = _candidates(m, self.H, dev)
        self.V = len(self.tempos)
        self.head = AS.RatioHead(model.d, self.V).to(dev)
        self.head_ema = copy.deepcopy(self.head)
        if ck is not None:
            self.head.load_state_dict(ck["ratio_head"])
            self.head_ema.load_state_dict(ck["ratio_ema"])
        self.params = [*model.parameters(), *self.head.parameters()]
        self.ema_pairs = [
            (pe, p)
            for dst, src in ((ema, model), (self.head_ema, self.head))
            for pe, p in zip(dst.parameters(), src.parameters())
        ]
        self.encoder = [*model.obs_in.parameters(), model.obs_pos]
        self.chosen = torch.zeros(self.V, dtype=torch.float64)
        self.stage = "s1"

    def _all_candidates(self, x0, t, obs, cond, Y):
        """Noisy inputs (B*V, H, A) of every candidate with one noise and one flow time,
        and the network's velocity on them."""
        V = self.V
        tt = t[:, None, None, None]
        xt = ((1 - tt) * x0[:, None] + tt * Y).flatten(0, 1)
        rep = lambda z: z.repeat_interleave(V, dim=0)
        return xt, rep(t), self.model(xt, rep(t), rep(obs), rep(cond))

    def loss(self, step: int) -> torch.Tensor:
        from egospeedup.policy.flow import sample_times

        m, cfg, dev, model, head = self.m, self.cfg, self.device, self.model, self.head
        B, H, A, tempos = cfg.batch_size, self.H, self.A, self.tempos
        stage, lam = AS.schedule(step, cfg.steps)
        self.stage = stage
        for p in self.encoder:
            p.requires_grad_(stage != "s3")
        rows = torch.randint(len(m.tr), (B,), generator=m.gen, device=dev)
        x0 = torch.randn((B, H, A), generator=m.gen, device=dev)
        t = sample_times(B, m.gen, dev)
        obs = m.tr.obs[m.tr.hist[rows]]
        Y = torch.einsum("vhn,bna->bvha", self.M, m.tr.src.windows(rows))  # (B, V, H, A)
        tt = t[:, None, None]
        cond = model.encode(obs)
        feat = cond.mean(dim=1)
        if stage == "s1":  # the mean flow loss over every candidate
            _, _, pred = self._all_candidates(x0, t, obs, cond, Y)
            loss = ((pred - (Y - x0[:, None]).flatten(0, 1)) ** 2).mean()
        else:
            with torch.no_grad():
                v_hat = tempos[head(feat).argmax(1)]
                if stage == "s2":  # select v* by the weighted prediction error
                    xt, t_rep, pred = self._all_candidates(x0, t, obs, cond, Y)
                    x1_hat = xt + (1 - t_rep)[:, None, None] * pred
                    err = ((x1_hat - Y.flatten(0, 1)) ** 2).mean((1, 2)).view(B, self.V)
                    idx = AS.select(err, self.weight, tempos, v_hat, lam)
                else:  # S3: the candidate the ratio head predicts
                    idx = head(feat).argmax(1)
            target = Y[torch.arange(B, device=dev), idx]
            xt = (1 - tt) * x0 + tt * target
            loss = ((model(xt, t, obs, cond) - (target - x0)) ** 2).mean()
            if stage == "s2":
                ce = torch.nn.functional.cross_entropy(head(feat), idx)
                loss = loss + AS.CE_WEIGHT * ce
            self.chosen += torch.bincount(idx.cpu(), minlength=self.V).double()
        return loss.reshape(1)

    def clip(self) -> None:
        torch.nn.utils.clip_grad_norm_(self.params, 1.0)

    def checkpoint(self, k: int, opt_state: dict) -> dict:
        return {
            "model": self.model.state_dict(),
            "ema": self.ema.state_dict(),
            "ratio_head": self.head.state_dict(),
            "ratio_ema": self.head_ema.state_dict(),
            "optimizer": opt_state,
        }

    def validate(self, k: int) -> float | None:
        return _validate(self.ema, self.m, self.tempos, self.M)

    def postfix(self, last: list[float], sps: float) -> str:
        c = self.chosen
        mean_v = float((c * self.tempos.cpu().double()).sum() / c.sum()) if c.sum() > 0 else None
        c.zero_()
        shown = "-" if mean_v is None else f"{mean_v:.2f}"
        return f"{self.stage} loss={last[0]:.4f} mean v*={shown}"

    def finish(self) -> None:
        m, cfg = self.m, self.cfg
        AS.write_ratio_tempo(
            m.run_dir / TEMPO_PROFILE,
            m.spec.data_path,
            self.ema,
            self.head_ema,
            m.obs_n,
            m.meta.obs_keys,
            cfg.obs_steps,
            cfg.obs_clip,
            cfg.autospeed,
        )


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
    x1 = torch.einsum("hn,bna->bha", M[k], va.src.windows(rows))
    obs = va.obs[va.hist[rows]]
    x0 = torch.randn(x1.shape, generator=g, device=dev)
    t = torch.rand(n, generator=g, device=dev)
    tt = t[:, None, None]
    return float(((ema((1 - tt) * x0 + tt * x1, t, obs) - (x1 - x0)) ** 2).mean())
