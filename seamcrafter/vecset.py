"""VecSet point-cloud encoder (3DShape2VecSet-style), one instance per SeamCrafter branch.

    points (B, N, 6) [xyz, normal]
      -> Fourier embedding of xyz, concatenated with the normal, linear to width d   (B, N, d)
      -> farthest-point sampling picks l anchors; their embeddings are the queries  (B, l, d)
      -> one cross-attention block: anchors attend to all N points                  (B, l, d)
      -> n_layers self-attention blocks over the l latents                           (B, l, d)
      -> LayerNorm                                                                   (B, l, d)

SeamCrafter runs two of these with identical architecture and separate weights: the geometry
branch on area-uniform surface samples and the topology branch on vertex/edge samples (paper
sec. 3.1.2). The paper's sizes (N = 30,720 points, l = 3,072 latents, d = 1,024) are those of the
Hunyuan3D-2 ShapeVAE encoder, which also uses 8 Fourier frequencies, normals as point features and
one cross-attention block followed by 8 self-attention layers; configs/paper.toml follows that.

Pure torch: farthest-point sampling is a batched loop over the anchors (no compiled extension),
scaled_dot_product_attention for attention, so the module runs unchanged on CUDA under bf16
autocast.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import torch
import torch.nn.functional as F
from torch import nn


@dataclass
class EncoderConfig:
    n_latents: int = 256  # l: tokens per branch (= FPS anchors)
    d_model: int = 256  # d: token width
    n_heads: int = 4
    n_layers: int = 2  # self-attention blocks after the cross-attention block
    n_freqs: int = 8  # Fourier frequencies per axis: 2^0 .. 2^(n_freqs-1), times pi
    in_features: int = 6  # xyz + normal; 3 = xyz only
    mlp_ratio: int = 4
    dropout: float = 0.0
    fps_random_start: bool = False  # False: FPS starts at point 0 (deterministic)

    @classmethod
    def from_dict(cls, d: dict) -> EncoderConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown [model.encoder] keys: {sorted(unknown)}")
        return cls(**d)

    def to_dict(self) -> dict:
        return asdict(self)


# ----------------------------------------------------------------------------------------------
# farthest-point sampling
# ----------------------------------------------------------------------------------------------


@torch.no_grad()
def farthest_point_sample(
    xyz: torch.Tensor, m: int, generator: torch.Generator | None = None, random_start: bool = False
) -> torch.Tensor:
    """Indices (B, m) of m farthest-point-sampled points of xyz (B, N, 3).

    Greedy: start at point 0 (or a random point when random_start, drawn from generator), then
    repeatedly take the point farthest from everything taken so far. Ties go to the lowest index
    (argmax), so the result is a deterministic function of the input and the start. O(m * N) work
    in m vectorised steps -- fine on a GPU for the paper's 3,072 of 30,720 points.
    """
    B, N, _ = xyz.shape
    if not 0 < m <= N:
        raise ValueError(f"cannot pick {m} anchors from {N} points")
    xyz = xyz.float()
    idx = torch.empty(B, m, dtype=torch.long, device=xyz.device)
    dist = torch.full((B, N), float("inf"), device=xyz.device)
    if random_start:
        far = torch.randint(0, N, (B,), generator=generator, device="cpu").to(xyz.device)
    else:
        far = torch.zeros(B, dtype=torch.long, device=xyz.device)
    batch = torch.arange(B, device=xyz.device)
    for i in range(m):
        idx[:, i] = far
        centre = xyz[batch, far]  # (B, 3)
        dist = torch.minimum(dist, ((xyz - centre[:, None]) ** 2).sum(-1))
        far = dist.argmax(-1)
    return idx


# ----------------------------------------------------------------------------------------------
# building blocks (shared with the decoder)
# ----------------------------------------------------------------------------------------------


class FourierEmbedding(nn.Module):
    """xyz (..., 3) -> (..., 3 + 6 * n_freqs): [xyz, sin(2^i pi xyz), cos(2^i pi xyz)].

    Coordinates live in [-1, 1] (curated meshes are normalised), so frequency 2^0 pi spans the
    whole box once and 2^(n_freqs-1) pi resolves ~1/2^n_freqs of it.
    """

    def __init__(self, n_freqs: int):
        super().__init__()
        self.register_buffer("freqs", math.pi * 2.0 ** torch.arange(n_freqs), persistent=False)
        self.out_dim = 3 * (1 + 2 * n_freqs)

    def forward(self, xyz: torch.Tensor) -> torch.Tensor:
        ang = (xyz[..., None] * self.freqs).flatten(-2)  # (..., 3 * n_freqs)
        return torch.cat([xyz, ang.sin(), ang.cos()], dim=-1)


class MLP(nn.Module):
    def __init__(self, d: int, ratio: int, dropout: float):
        super().__init__()
        self.fc = nn.Linear(d, ratio * d)
        self.proj = nn.Linear(ratio * d, d)
        self.proj.is_residual_proj = True
        self.drop = nn.Dropout(dropout)

    def forward(self, x):
        return self.drop(self.proj(F.gelu(self.fc(x))))


class Attention(nn.Module):
    """Multi-head attention; x (B, T, d) attends to ctx (B, S, d) (ctx=None: self-attention).

    Non-causal: used by the encoder (latents see everything). The decoder's causal, KV-cached
    variants live in hourglass.py.
    """

    def __init__(self, d: int, n_heads: int, dropout: float):
        super().__init__()
        assert d % n_heads == 0, "d_model must be a multiple of n_heads"
        self.h = n_heads
        self.q = nn.Linear(d, d)
        self.kv = nn.Linear(d, 2 * d)
        self.proj = nn.Linear(d, d)
        self.proj.is_residual_proj = True
        self.dropout = dropout

    def forward(self, x, ctx=None):
        ctx = x if ctx is None else ctx
        B, T, d = x.shape
        q = self.q(x).view(B, T, self.h, d // self.h).transpose(1, 2)
        k, v = self.kv(ctx).view(B, ctx.size(1), 2, self.h, d // self.h).permute(2, 0, 3, 1, 4)
        y = F.scaled_dot_product_attention(q, k, v, dropout_p=self.dropout if self.training else 0.0)
        return self.proj(y.transpose(1, 2).reshape(B, T, d))


class EncoderBlock(nn.Module):
    """Pre-LN transformer block; with cross=True the queries attend to a separate context."""

    def __init__(self, d: int, n_heads: int, mlp_ratio: int, dropout: float, cross: bool):
        super().__init__()
        self.cross = cross
        self.ln_q = nn.LayerNorm(d)
        self.ln_ctx = nn.LayerNorm(d) if cross else None
        self.attn = Attention(d, n_heads, dropout)
        self.ln_mlp = nn.LayerNorm(d)
        self.mlp = MLP(d, mlp_ratio, dropout)

    def forward(self, x, ctx=None):
        h = self.ln_q(x)
        x = x + self.attn(h, self.ln_ctx(ctx) if self.cross else None)
        return x + self.mlp(self.ln_mlp(x))


# ----------------------------------------------------------------------------------------------
# the encoder
# ----------------------------------------------------------------------------------------------


class VecSetEncoder(nn.Module):
    """points (B, N, in_features) -> latents (B, n_latents, d_model). See the module docstring."""

    def __init__(self, cfg: EncoderConfig):
        super().__init__()
        self.cfg = cfg
        if cfg.in_features not in (3, 6):
            raise ValueError("in_features must be 3 (xyz) or 6 (xyz + normal)")
        self.fourier = FourierEmbedding(cfg.n_freqs)
        self.point_in = nn.Linear(self.fourier.out_dim + cfg.in_features - 3, cfg.d_model)
        self.cross = EncoderBlock(cfg.d_model, cfg.n_heads, cfg.mlp_ratio, cfg.dropout, cross=True)
        self.layers = nn.ModuleList(
            EncoderBlock(cfg.d_model, cfg.n_heads, cfg.mlp_ratio, cfg.dropout, cross=False)
            for _ in range(cfg.n_layers)
        )
        self.ln_out = nn.LayerNorm(cfg.d_model)

    def embed_points(self, points: torch.Tensor) -> torch.Tensor:
        """(B, N, in_features) -> (B, N, d): Fourier(xyz) ++ normal, projected."""
        xyz = points[..., :3]
        feats = [self.fourier(xyz)]
        if self.cfg.in_features == 6:
            feats.append(points[..., 3:6])
        return self.point_in(torch.cat(feats, dim=-1))

    def forward(self, points: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        C = points.shape[-1]
        if C < self.cfg.in_features:
            raise ValueError(f"points have {C} features per point, encoder expects {self.cfg.in_features}")
        points = points[..., : self.cfg.in_features]
        idx = farthest_point_sample(
            points[..., :3], self.cfg.n_latents, generator=generator, random_start=self.cfg.fps_random_start
        )
        emb = self.embed_points(points)  # (B, N, d)
        # Queries are the anchors' own point embeddings (3DShape2VecSet "point queries").
        q = torch.gather(emb, 1, idx[..., None].expand(-1, -1, emb.size(-1)))  # (B, l, d)
        x = self.cross(q, emb)
        for block in self.layers:
            x = block(x)
        return self.ln_out(x)
