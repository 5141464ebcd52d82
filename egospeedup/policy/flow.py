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
    """Mean squared error over the valid chunk entries.

    pred, target: (..., B, H, A); mask: (..., B, H) bool. Returns one value per leading
    index (a scalar for (B, H, A) inputs, (K,) for an ensemble's (K, B, H, A)).
    """
    w = mask.unsqueeze(-1).to(pred.dtype).expand_as(pred)
    num = ((pred - target) ** 2 * w).flatten(-3).sum(-1)
    return num / w.flatten(-3).sum(-1).clamp_min(1.0)


def consistency_count(batch: int, fraction: float) -> int:
    """How many of a batch's samples train the consistency objective."""
    return round(batch * fraction) if batch > 1 else 0


def draw_noise(
    shape: tuple[int, int, int],
    n_consistency: int,
    dt: float,
    generator: torch.Generator,
    device: torch.device,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The random draws of one batch, in a fixed order: noise ``x0`` (B, H, A), flow times
    ``t`` (B - n_c,) of the flow-matching part, times ``tc`` (n_c,) in [0, 1 - dt) of the
    consistency part. One member of an ensemble draws exactly what a lone run draws."""
    B = shape[0]
    x0 = torch.randn(shape, generator=generator, device=device)
    t = sample_times(B - n_consistency, generator, device)
    tc = torch.rand(n_consistency, generator=generator, device=device) * (1.0 - dt)
    return x0, t, tc


def flow_loss(
    model,
    ema,
    x1: torch.Tensor,
    obs: torch.Tensor,
    mask: torch.Tensor,
    x0: torch.Tensor,
    t: torch.Tensor,
    tc: torch.Tensor,
    dt: float = 0.1,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Flow-matching plus consistency loss, per member of an ensemble.

    Args:
        model, ema: callables ``(x, t, obs) -> velocity`` on (K, b, ...) inputs (the
            online and EMA networks of K members).
        x1: (K, B, H, A) normalised target chunks; obs: (K, B, S, D) normalised
            observations; mask: (K, B, H) valid entries.
        x0, t, tc: (K, B, H, A), (K, B - n_c), (K, n_c) from :func:`draw_noise`; the
            first B - n_c samples train flow matching, the last n_c consistency.

    Returns:
        (K,) loss of each member (its batch mean), and the parts (``flow``,
        ``consistency``) as (K,) tensors.
    """
    B = x1.shape[1]
    n_c = tc.shape[1]
    nf = B - n_c
    parts: dict[str, torch.Tensor] = {}
    total = x1.new_zeros(x1.shape[0])
    if nf > 0:
        tt = t[:, :, None, None]
        xt = (1 - tt) * x0[:, :nf] + tt * x1[:, :nf]
        fm = masked_mse(model(xt, t, obs[:, :nf]), x1[:, :nf] - x0[:, :nf], mask[:, :nf])
        total = total + fm * nf / B
        parts["flow"] = fm.detach()
    if n_c > 0:
        tt = tc[:, :, None, None]
        a, b, o = x0[:, nf:], x1[:, nf:], obs[:, nf:]
        xt = (1 - tt) * a + tt * b
        with torch.no_grad():
            x_next = xt + dt * ema(xt, tc, o)
            target = x_next + (1 - tt - dt) * ema(x_next, tc + dt, o)
        pred = xt + (1 - tt) * model(xt, tc, o)
        cons = masked_mse(pred, target, mask[:, nf:])
        total = total + cons * n_c / B
        parts["consistency"] = cons.detach()
    return total, parts


@torch.no_grad()
def sample(
    model: torch.nn.Module,
    obs: torch.Tensor,
    horizon: int,
    action_dim: int,
    steps: int,
    generator: torch.Generator | None = None,
    noise: torch.Tensor | None = None,
) -> torch.Tensor:
    """Euler integration of the velocity field from noise: obs (B, S, D) -> (B, H, A) in [-1, 1].

    ``model``: the velocity network, or anything with its ``encode(obs)`` and
    ``(x, t, obs, cond)`` call (:class:`egospeedup.policy.network.TracedVelocity`).

    ``noise``: the (B, H, A) starting noise, where the caller drew it (each row from its
    own trial's generator, :class:`egospeedup.eval.lockstep.BatchSampler`); else drawn
    here from ``generator``."""
    B = obs.shape[0]
    if noise is None:
        x = torch.randn((B, horizon, action_dim), generator=generator, device=obs.device)
    else:
        x = noise.to(obs.device)
    cond = model.encode(obs)
    for k in range(steps):
        t = torch.full((B,), k / steps, device=obs.device)
        x = x + model(x, t, obs, cond) / steps
    # min-max normalisation maps the training targets onto [-1, 1]: clip to that range so an
    # unfamiliar observation cannot send the arm outside what was demonstrated
    return x.clamp(-1.0, 1.0)
