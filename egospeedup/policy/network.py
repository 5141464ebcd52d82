"""A compact DiT-style transformer over the H action tokens (after ManiFlow's DiTX).

Tokens: each of the H actions of a (noisy) chunk is a token. Each block: adaLN-Zero
self-attention over the action tokens (shift, scale and gate from the flow time), cross-
attention from the action tokens to the observation tokens (one per history step), and
an adaLN-Zero MLP. Shapes: x (B, H, A), t (B,), obs (B, S, D) -> velocity (B, H, A).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


def time_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """(B,) flow times in [0, 1] -> (B, dim) sinusoidal features."""
    half = dim // 2
    freqs = torch.exp(
        -math.log(10_000.0) * torch.arange(half, device=t.device, dtype=torch.float32) / half
    )
    args = 1000.0 * t.float()[:, None] * freqs[None]
    return torch.cat([torch.sin(args), torch.cos(args)], dim=-1)


class Attention(nn.Module):
    """Multi-head attention (fused q/k/v projections, scaled_dot_product_attention)."""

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

        y = F.scaled_dot_product_attention(
            heads(q), heads(k), heads(v), dropout_p=self.dropout if self.training else 0.0
        )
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


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
