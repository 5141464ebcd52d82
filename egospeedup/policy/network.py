"""The velocity networks of the flow policy: v(x_t, t | obs) over normalised action chunks.

Shapes, for both: x (B, H, A) noisy chunk, t (B,) flow time in [0, 1], obs (B, S, D)
observation history -> velocity (B, H, A). ``encode(obs)`` is the part that depends on the
observations only, computed once per chunk at inference and passed back as ``cond``.

``ChunkMLP`` (the default, ``backbone = "mlp"``): the chunk and the observation history
flattened into one vector, residual MLP blocks modulated (FiLM) by the flow time. About
10x the training samples/s of the transformer on a CPU (``bench/bench_train.py``), which
is what makes reliable policies affordable on a laptop.

``ChunkDiT`` (``backbone = "dit"``): a compact DiT-style transformer over the H action
tokens (after ManiFlow's DiTX).

Tokens: each of the H actions of a (noisy) chunk is a token. Each block: adaLN-Zero
self-attention over the action tokens (shift, scale and gate from the flow time), cross-
attention from the action tokens to the observation tokens (one per history step), and
an adaLN-Zero MLP. Shapes: x (B, H, A), t (B,), obs (B, S, D) -> velocity (B, H, A).
"""

from __future__ import annotations

import math
import warnings

import torch
import torch.nn.functional as F
from torch import nn


def time_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """(...,) flow times in [0, 1] -> (..., dim) sinusoidal features."""
    half = dim // 2
    freqs = torch.exp(
        -math.log(10_000.0) * torch.arange(half, device=t.device, dtype=torch.float32) / half
    )
    args = 1000.0 * t.float()[..., None] * freqs
    return torch.cat([torch.sin(args), torch.cos(args)], dim=-1)


class Attention(nn.Module):
    """Multi-head attention (fused q/k/v projections)."""

    def __init__(self, d: int, heads: int, dropout: float, cross: bool) -> None:
        super().__init__()
        self.h, self.dropout, self.cross = heads, dropout, cross
        self.q = nn.Linear(d, d) if cross else None
        self.kv = nn.Linear(d, 2 * d) if cross else nn.Linear(d, 3 * d)
        self.o = nn.Linear(d, d)

    def forward(self, x: torch.Tensor, ctx: torch.Tensor | None = None) -> torch.Tensor:
        B, N, D = x.shape
        if self.cross:
            q = self.q(x)
            k, v = self.kv(ctx).chunk(2, dim=-1)
        else:
            q, k, v = self.kv(x).chunk(3, dim=-1)

        def heads(z: torch.Tensor) -> torch.Tensor:
            return z.reshape(B, -1, self.h, D // self.h).transpose(1, 2)

        # softmax(q k^T / sqrt(d)) v written out: the sequences are short (H and S
        # tokens), and unlike the fused kernel it batches under torch.func.vmap (ensembles)
        qh, kh, vh = heads(q), heads(k), heads(v)
        w = torch.softmax(qh @ kh.transpose(-1, -2) * (qh.shape[-1] ** -0.5), dim=-1)
        if self.training and self.dropout > 0:
            w = F.dropout(w, self.dropout)
        y = w @ vh
        return self.o(y.transpose(1, 2).reshape(B, N, D))


class Block(nn.Module):
    def __init__(self, d: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.attn = Attention(d, heads, dropout, cross=False)
        self.norm2 = nn.LayerNorm(d, eps=1e-6)
        self.cross = Attention(d, heads, dropout, cross=True)
        self.norm3 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.mlp = nn.Sequential(
            nn.Linear(d, 4 * d),
            nn.GELU(approximate="tanh"),
            nn.Dropout(dropout),
            nn.Linear(4 * d, d),
        )
        self.ada = nn.Linear(d, 6 * d)
        nn.init.zeros_(self.ada.weight)
        nn.init.zeros_(self.ada.bias)

    def forward(self, x: torch.Tensor, c: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        s1, g1, b1, s2, g2, b2 = self.ada(c).unsqueeze(1).chunk(6, dim=-1)
        h = self.norm1(x) * (1 + s1) + b1
        x = x + g1 * self.attn(h)
        x = x + self.cross(self.norm2(x), cond)
        h = self.norm3(x) * (1 + s2) + b2
        return x + g2 * self.mlp(h)


def ensemble_linear(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``F.linear`` for K stacked models: x (K, ..., in), w (K, out, in), b (K, out)."""
    K = x.shape[0]
    flat = x.reshape(K, -1, x.shape[-1])
    y = torch.baddbmm(b.unsqueeze(1), flat, w.transpose(1, 2))
    return y.reshape(*x.shape[:-1], w.shape[1])


def mlp_forward(
    p: dict[str, torch.Tensor],
    x: torch.Tensor,
    t: torch.Tensor,
    obs: torch.Tensor,
    n_layers: int,
    t_dim: int,
    linear=F.linear,
    cond: torch.Tensor | None = None,
) -> torch.Tensor:
    """The :class:`ChunkMLP` velocity as a pure function of its parameters ``p``.

    With ``linear = F.linear`` this is one network on x (B, H, A), t (B,), obs (B, S, D);
    with :func:`ensemble_linear` and every parameter stacked along a leading K it is K
    networks at once on (K, B, ...) inputs, one batched matmul per layer.
    """
    if cond is None:
        cond = mlp_encode(p, obs, linear)
    c = F.silu(linear(time_embedding(t, t_dim), p["t_mlp.0.weight"], p["t_mlp.0.bias"]) + cond)
    h = linear(x.flatten(-2), p["x_in.weight"], p["x_in.bias"]) + cond
    for i in range(n_layers):
        s, b = linear(c, p[f"film.{i}.weight"], p[f"film.{i}.bias"]).chunk(2, dim=-1)
        z = linear(F.layer_norm(h, h.shape[-1:]), p[f"fc1.{i}.weight"], p[f"fc1.{i}.bias"])
        z = F.gelu(z * (1 + s) + b, approximate="tanh")
        h = h + linear(z, p[f"fc2.{i}.weight"], p[f"fc2.{i}.bias"])
    out = linear(h, p["out.weight"], p["out.bias"])
    return out.unflatten(-1, x.shape[-2:])


def mlp_encode(p: dict[str, torch.Tensor], obs: torch.Tensor, linear=F.linear) -> torch.Tensor:
    """Observation features of :class:`ChunkMLP`: obs (..., S, D) -> (..., width)."""
    return F.gelu(
        linear(obs.flatten(-2), p["obs_in.0.weight"], p["obs_in.0.bias"]), approximate="tanh"
    )


class ChunkMLP(nn.Module):
    """Residual MLP velocity field over the flattened chunk (see the module docstring).

    ``e = gelu(W_o obs.flatten())``, ``h = W_x x.flatten() + e``, ``c = silu(W_t phi(t) + e)``;
    ``n_layers`` blocks ``h += W2 gelu(W1 LN(h) * (1 + s(c)) + b(c))`` with (s, b) a linear
    function of c (zero-initialised, as adaLN-Zero), so the observations and the flow
    time modulate every block; the output layer is zero-initialised. The maths is :func:`mlp_forward`, shared with the ensemble trainer.
    """

    def __init__(
        self,
        action_dim: int,
        obs_dim: int,
        horizon: int,
        obs_steps: int,
        width: int = 512,
        n_layers: int = 3,
        dropout: float = 0.0,
        t_dim: int = 64,
    ) -> None:
        super().__init__()
        if dropout:
            raise ValueError("the MLP backbone has no dropout; use dropout 0")
        self.horizon, self.action_dim, self.t_dim, self.n_layers = (
            horizon,
            action_dim,
            t_dim,
            n_layers,
        )
        self.obs_in = nn.Sequential(nn.Linear(obs_steps * obs_dim, width))
        self.x_in = nn.Linear(horizon * action_dim, width)
        self.t_mlp = nn.Sequential(nn.Linear(t_dim, width))
        self.film = nn.ModuleList(nn.Linear(width, 2 * width) for _ in range(n_layers))
        self.fc1 = nn.ModuleList(nn.Linear(width, width) for _ in range(n_layers))
        self.fc2 = nn.ModuleList(nn.Linear(width, width) for _ in range(n_layers))
        self.out = nn.Linear(width, horizon * action_dim)
        for m in (*self.film, self.out):
            nn.init.zeros_(m.weight)
            nn.init.zeros_(m.bias)

    def _params(self) -> dict[str, torch.Tensor]:
        return dict(self.named_parameters())

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """obs (B, S, D) -> (B, width) observation features."""
        return mlp_encode(self._params(), obs)

    def forward(
        self, x: torch.Tensor, t: torch.Tensor, obs: torch.Tensor, cond: torch.Tensor | None = None
    ) -> torch.Tensor:
        """x (B, H, A), t (B,), obs (B, S, D) -> (B, H, A); ``cond`` = :meth:`encode` (obs) if given."""
        return mlp_forward(self._params(), x, t, obs, self.n_layers, self.t_dim, cond=cond)


class ChunkDiT(nn.Module):
    """Velocity field v(x_t, t | obs) over normalised action chunks."""

    def __init__(
        self,
        action_dim: int,
        obs_dim: int,
        horizon: int,
        obs_steps: int,
        d_model: int = 128,
        n_layers: int = 4,
        n_heads: int = 4,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        d = d_model
        self.d = d
        self.act_in = nn.Linear(action_dim, d)
        self.act_pos = nn.Parameter(torch.zeros(1, horizon, d))
        self.obs_in = nn.Sequential(
            nn.Linear(obs_dim, d), nn.GELU(approximate="tanh"), nn.Linear(d, d)
        )
        self.obs_pos = nn.Parameter(torch.zeros(1, obs_steps, d))
        self.t_mlp = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))
        self.blocks = nn.ModuleList(Block(d, n_heads, dropout) for _ in range(n_layers))
        self.norm_out = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.ada_out = nn.Linear(d, 2 * d)
        self.out = nn.Linear(d, action_dim)
        nn.init.normal_(self.act_pos, std=0.02)
        nn.init.normal_(self.obs_pos, std=0.02)
        for m in (self.ada_out, self.out):
            nn.init.zeros_(m.weight)
            nn.init.zeros_(m.bias)

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """obs (B, S, D) -> observation tokens (B, S, d); computed once per chunk at inference."""
        return self.obs_in(obs) + self.obs_pos

    def forward(
        self, x: torch.Tensor, t: torch.Tensor, obs: torch.Tensor, cond: torch.Tensor | None = None
    ) -> torch.Tensor:
        """x (B, H, A), t (B,), obs (B, S, D) -> (B, H, A); ``cond`` = :meth:`encode` (obs) if given."""
        if cond is None:
            cond = self.encode(obs)
        c = self.t_mlp(time_embedding(t, self.d)) + cond.mean(dim=1)
        h = self.act_in(x) + self.act_pos
        for blk in self.blocks:
            h = blk(h, c, cond)
        s, b = self.ada_out(c).unsqueeze(1).chunk(2, dim=-1)
        return self.out(self.norm_out(h) * (1 + s) + b)


class TracedVelocity:
    """A velocity network's forward replayed from a TorchScript trace, for inference.

    ``torch.jit.trace`` records the aten operations of one eager forward ``v(x, t, obs,
    cond)`` and replays them without Python's cost per operation: the same kernels in the
    same order, so the velocity equals the eager one bit for bit at every batch size
    (``tests/test_policy.py``), in about half the time of the eager forward at batch 1
    and 0.65-0.75x at 8-16 on a CPU core, where a forward of the compact networks is
    mostly Python's dispatch, and 0.9x at 50-100 (``bench/bench_policy.py``). The
    observation features (:meth:`encode`, once per chunk) stay eager.
    :func:`egospeedup.policy.flow.sample` takes it in place of the network.

    Args:
        model: a :class:`ChunkDiT` or :class:`ChunkMLP` in eval mode (the trace records
            one path: no dropout, ``cond`` always given).
        horizon, action_dim, obs_steps, obs_dim: the shapes of its inputs, for the
            one-row example the trace records (any batch size runs afterwards).
    """

    def __init__(
        self, model: nn.Module, horizon: int, action_dim: int, obs_steps: int, obs_dim: int
    ) -> None:
        if model.training:
            raise ValueError("trace a network in eval mode (model.eval()): training drops out")
        self.model = model
        p = next(model.parameters())
        x = torch.zeros((1, horizon, action_dim), dtype=p.dtype, device=p.device)
        obs = torch.zeros((1, obs_steps, obs_dim), dtype=p.dtype, device=p.device)
        t = torch.zeros(1, dtype=p.dtype, device=p.device)
        with torch.inference_mode(), warnings.catch_warnings():
            # torch 2.13 marks TorchScript deprecated in favour of torch.compile, whose
            # kernels round differently (docs/evaluation.md); the pinned torch has it
            warnings.simplefilter("ignore", DeprecationWarning)
            self._forward = torch.jit.trace(
                model, (x, t, obs, model.encode(obs)), check_trace=False
            )

    def encode(self, obs: torch.Tensor) -> torch.Tensor:
        """The network's :meth:`encode` (eager)."""
        return self.model.encode(obs)

    def __call__(
        self, x: torch.Tensor, t: torch.Tensor, obs: torch.Tensor, cond: torch.Tensor
    ) -> torch.Tensor:
        """x (B, H, A), t (B,), obs (B, S, D), cond = :meth:`encode` (obs) -> (B, H, A)."""
        return self._forward(x, t, obs, cond)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
