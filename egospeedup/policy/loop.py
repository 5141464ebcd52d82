"""The one training loop: every method's policy is fitted here.

What differs between methods is the *objective* plugged into the loop: what it optimises
(its parameters and their EMA copies), its per-step loss (one value per member of the
ensemble: the flow-matching loss on a method's stored or drawn targets, or AutoSpeed's
staged selection among candidate tempos), what its checkpoint adds, and its validation.
The loop owns everything else, once: the learning-rate schedule
(:func:`egospeedup.policy.runlog.learning_rate`), AdamW, gradient clipping by the
objective, the EMA update ``ema <- ema + (1 - d) (p - ema)`` with
``d = min(ema_decay, (1 + step) / (10 + step))``, the step count, ``train_log.csv``,
checkpoints every ``checkpoint_every`` steps and at the end, the progress bar, Ctrl-C /
SIGTERM (save every member, stop cleanly), ``loss.png`` once the last step is done.
"""

from __future__ import annotations

import time
from typing import Protocol

import torch

from egospeedup.policy.checkpoint import save_checkpoint
from egospeedup.policy.config import TrainConfig
from egospeedup.policy.runlog import TrainResult, learning_rate, plot_loss, write_log


class Objective(Protocol):
    """A method's part of training (see the module docstring).

    ``members`` are the runs it trains (each with ``run_dir``, ``ckpt_path``, ``step``,
    ``log_rows`` and :meth:`state`); ``params`` the tensors AdamW updates and
    ``ema_pairs`` the (EMA copy, parameter) pairs the loop averages after each step.
    """

    desc: str
    members: list
    params: list[torch.Tensor]
    ema_pairs: list[tuple[torch.Tensor, torch.Tensor]]
    fused: bool
    n_params: int

    def loss(self, step: int) -> torch.Tensor:
        """The loss of this step, shape (K,), one value per member (float32)."""

    def clip(self) -> None:
        """Clip the gradients (each member on its own)."""

    def checkpoint(self, k: int, opt_state: dict) -> dict:
        """Member k's weights and optimiser state (and anything the method adds)."""

    def validate(self, k: int) -> float | None:
        """Member k's validation loss, or None without a validation split."""

    def postfix(self, last: list[float], sps: float) -> str:
        """The progress bar's text after a log step."""

    def finish(self) -> None:
        """After the last step of the schedule: the method's extra outputs."""


def run_loop(
    obj: Objective,
    cfg: TrainConfig,
    opt_state: dict | None,
    *,
    progress: bool,
    stop_after: int | None,
) -> list[TrainResult]:
    """Run ``obj`` from its members' step to ``cfg.steps`` (or ``stop_after``)."""
    from egospeedup.display import progress_bar

    members = obj.members
    opt = torch.optim.AdamW(
        obj.params, lr=cfg.lr, betas=cfg.betas, weight_decay=cfg.weight_decay, fused=obj.fused
    )
    if opt_state is not None:
        opt.load_state_dict(opt_state)
    labels = [str(m.run_dir) for m in members]
    for m in members:
        m.write_config(labels, obj.n_params)

    def save() -> None:
        state = opt.state_dict()
        for k, m in enumerate(members):
            save_checkpoint(m.ckpt_path, {**obj.checkpoint(k, state), **m.state()})
            write_log(m.run_dir / "train_log.csv", m.log_rows)

    K = len(members)
    step = members[0].step
    end = cfg.steps if stop_after is None else min(cfg.steps, stop_after)
    interrupted, n_acc, t_mark, samples = False, 0, time.perf_counter(), 0
    loss_acc = torch.zeros(K, dtype=torch.float64)
    sps, last = 0.0, [float("nan")] * K
    vals: list[float | None] = [None] * K
    try:
        with progress_bar(cfg.steps - step, obj.desc, "step", progress) as bar:
            while step < end:
                lr = learning_rate(step, cfg)
                for g in opt.param_groups:
                    g["lr"] = lr
                loss = obj.loss(step)
                opt.zero_grad(set_to_none=True)
                loss.sum().backward()
                obj.clip()
                opt.step()
                decay = min(cfg.ema_decay, (1 + step) / (10 + step))
                with torch.no_grad():
                    for ema, p in obj.ema_pairs:
                        ema.lerp_(p, 1.0 - decay)
                step += 1
                for m in members:
                    m.step = step
                samples += cfg.batch_size
                loss_acc += loss.detach().double().cpu()
                n_acc += 1
                bar.update(1)
                checkpoint_now = step % cfg.checkpoint_every == 0 or step == end
                if step % cfg.log_every == 0 or step == end:
                    now = time.perf_counter()
                    sps = samples / max(now - t_mark, 1e-9)
                    last = (loss_acc / n_acc).tolist()
                    for k, m in enumerate(members):
                        vals[k] = obj.validate(k) if checkpoint_now else None
                        m.log_rows.append(
                            [
                                step,
                                f"{last[k]:.6f}",
                                "" if vals[k] is None else f"{vals[k]:.6f}",
                                f"{lr:.3e}",
                                f"{sps:.1f}",
                            ]
                        )
                    bar.set_postfix_str(obj.postfix(last, sps))
                    loss_acc.zero_()
                    n_acc, samples, t_mark = 0, 0, now
                if checkpoint_now:
                    save()
    except KeyboardInterrupt:
        interrupted = True
        save()
    if step == cfg.steps:
        for m in members:
            plot_loss(m.run_dir / "loss.png", m.log_rows)
        obj.finish()
    return [
        TrainResult(m.run_dir, step, last[k], vals[k], sps, obj.n_params, interrupted)
        for k, m in enumerate(members)
    ]
