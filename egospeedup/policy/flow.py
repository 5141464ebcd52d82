"""Flow matching on normalised action chunks, with ManiFlow's consistency objective.

Path: ``x_t = (1 - t) x_0 + t x_1`` from noise ``x_0 ~ N(0, I)`` (t = 0) to the data chunk
``x_1`` (t = 1); the network predicts the velocity ``v = x_1 - x_0``. Training times are
drawn toward the noisy end: ``t = 1 - u^(1/1.5)``, i.e. ``1 - t ~ Beta(1.5, 1)``.

Consistency (on ``consistency_fraction`` of each batch): with the EMA network as a
target, the data point predicted from ``(x_t, t)`` by the online network,
``x_t + (1 - t) v_theta(x_t, t)``, should equal the one the EMA network predicts one
step ``dt`` further along its own trajectory, ``x' + (1 - t - dt) v_ema(x', t + dt)`` with
``x' = x_t + dt v_ema(x_t, t)``. It makes the velocity field straight, so that 1-2 Euler
steps sample about as well as 10.

Simplified from ManiFlow: no step-size conditioning of the network, a fixed ``dt``, and
the plain Euler sampler.
"""

from __future__ import annotations

import torch


def sample_times(n: int, generator: torch.Generator, device: torch.device) -> torch.Tensor:
    """(n,) flow times in [0, 0.999], weighted toward the noisy end (t near 0)."""
    u = torch.rand(n, generator=generator, device=device)
    return (1.0 - u.pow(1.0 / 1.5)).clamp(0.0, 0.999)


def masked_mse(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error over the valid chunk entries; mask (B, H) bool."""
    w = mask.unsqueeze(-1).to(pred.dtype).expand_as(pred)
    return ((pred - target) ** 2 * w).sum() / w.sum().clamp_min(1.0)


def flow_loss(
    model: torch.nn.Module,
    ema: torch.nn.Module,
    x1: torch.Tensor,
    obs: torch.Tensor,
    mask: torch.Tensor,
    generator: torch.Generator,
    consistency_fraction: float = 0.25,
    dt: float = 0.1,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Flow-matching plus consistency loss of one batch.

    Args:
        x1: (B, H, A) normalised target chunks; obs: (B, S, D) normalised observations;
        mask: (B, H) valid entries.
    """
    B = x1.shape[0]
    dev = x1.device
    n_c = round(B * consistency_fraction) if B > 1 else 0
    x0 = torch.randn(x1.shape, generator=generator, device=dev)
    losses: dict[str, float] = {}
    total = x1.new_zeros(())
    nf = B - n_c
    if nf > 0:
        t = sample_times(nf, generator, dev)
        tt = t[:, None, None]
        xt = (1 - tt) * x0[:nf] + tt * x1[:nf]
        fm = masked_mse(model(xt, t, obs[:nf]), x1[:nf] - x0[:nf], mask[:nf])
        total = total + fm * nf / B
        losses["flow"] = float(fm.detach())
    if n_c > 0:
        t = torch.rand(n_c, generator=generator, device=dev) * (1.0 - dt)
        tt = t[:, None, None]
        a, b, o = x0[nf:], x1[nf:], obs[nf:]
        xt = (1 - tt) * a + tt * b
        with torch.no_grad():
            x_next = xt + dt * ema(xt, t, o)
            target = x_next + (1 - tt - dt) * ema(x_next, t + dt, o)
        pred = xt + (1 - tt) * model(xt, t, o)
        cons = masked_mse(pred, target, mask[nf:])
        total = total + cons * n_c / B
        losses["consistency"] = float(cons.detach())
    return total, losses


@torch.no_grad()
def sample(
    model: torch.nn.Module,
    obs: torch.Tensor,
    horizon: int,
    action_dim: int,
    steps: int,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Euler integration of the velocity field from noise: obs (B, S, D) -> (B, H, A) in [-1, 1]."""
    B = obs.shape[0]
    x = torch.randn((B, horizon, action_dim), generator=generator, device=obs.device)
    cond = model.encode(obs)
    for k in range(steps):
        t = torch.full((B,), k / steps, device=obs.device)
        x = x + model(x, t, obs, cond) / steps
    # min-max normalisation maps the training targets onto [-1, 1]: clip to that range so an
    # unfamiliar observation cannot send the arm outside what was demonstrated
    return x.clamp(-1.0, 1.0)
