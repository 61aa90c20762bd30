"""Hourglass transformer decoder over seam tokens (paper sec. 3.1.3), with a KV cache.

Sequence layout (seamcrafter.tokenizer): position 0 is BOS, then 6 coordinate tokens per segment
(a_y a_z a_x b_y b_z b_x), then EOS, then PAD. logits[:, t] predicts the token at t + 1.

Levels (shortening factors (3, 2), as in the paper):

    level 0  coordinates   T tokens       pre0 --shorten x3--+                  +--up x3 (+res)-- post0
    level 1  vertices      ceil(T/3)          pre1 --shorten x2--+        +--up x2 (+res)-- post1
    level 2  segments      ceil(T/6)                           mid

Causality-preserving shortening (Nawrot et al. 2021; lucidrains/hourglass-transformer): shift
the stream right by k - 1 (zeros in front), then pool each group of k (linear on the concatenated
group). Group j of a level therefore holds positions j*k - k + 1 .. j*k, and after upsampling
(each shortened token repeated k times, or a per-slot linear map) it feeds positions
j*k .. j*k + k - 1, each of which already has every input of the group. Nothing from position
> t reaches logits[:, t].

Group alignment: BOS is the token *preceding* group 0's real content. With the shift, level-1
group 0 = (0, 0, BOS) and level-1 group j >= 1 = positions 3j-2, 3j-1, 3j = the y, z, x of
vertex j-1 -- so every level-1 token is exactly one endpoint (or BOS). Likewise level-2 group
0 = (0, BOS-group) and group i >= 1 = level-1 tokens 2i-1, 2i = the two endpoints of segment
i-1. Each group becomes computable the moment its last token arrives (t = 3j, or level-1 index
2i), which is exactly what the KV-cached step() exploits: it runs level 1 only when t % 3 == 0,
level 2 only when additionally (t // 3) % 2 == 0, and otherwise reuses the cached upsampled
output of the group.

Cross-attention to the condition tokens sits in the first block of every stack and then every
cross_every-th block (the paper: 24 layers, "3 self-attention + 1 cross-attention" repeating,
condition injected at the first layer of each level).

Beyond the paper, each off by default (configs/tiny.toml and small.toml turn them on; measured
one at a time in docs/training.md): ``rope`` (rotary positions in every self-attention, each
level counting its own), ``coord_freqs`` (a coordinate token also embedded by its value's
Fourier features), ``tie_head`` (the head reads that embedding table), and ``lookup``
(:class:`VertexLookup`: at the coordinate level, the position that predicts an endpoint's z or
x reads the topology points whose y, or y and z, match the endpoint's coordinates so far, and
the logits lean on where those points' z or x lie -- the mesh's own vertices, which the
compressed condition can't place to a bin).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

import torch
import torch.nn.functional as F
from torch import nn

from seamcrafter.vecset import MLP

SEGMENT = 6  # tokens per segment (2 endpoints x yzx)
N_SLOTS = SEGMENT + 3  # position-in-segment slots 0..5, then BOS, EOS, PAD


@dataclass
class DecoderConfig:
    d_model: int = 256
    n_heads: int = 4
    # Blocks per stack: [pre level 0, pre level 1, ..., middle, ..., post level 1, post level 0].
    depths: list[int] = field(default_factory=lambda: [1, 1, 2, 1, 1])
    shorten: list[int] = field(default_factory=lambda: [3, 2])  # factor per level boundary
    cross_every: int = 4  # cross-attention in blocks 0, cross_every, 2*cross_every ... of a stack
    mlp_ratio: int = 4
    max_len: int = 2048  # longest token sequence (learned absolute positions)
    dropout: float = 0.0
    upsample: str = "repeat"  # "repeat" (each shortened token k times) or "linear" (per slot)
    # beyond the paper (docs/training.md, "why it did not learn"): each is off by default, so a
    # checkpoint or config without them builds the model it was trained as
    # rotary position embedding in every self-attention, each level counting its own positions:
    # "the same coordinate of the previous segment" is then one fixed offset at every position,
    # which learned absolute positions have to learn again for each
    rope: bool = False
    # coordinate tokens also embedded by their value: sin/cos of 2^i pi v (v in [-1, 1] the bin
    # centre, i < coord_freqs) mapped to d_model, so neighbouring bins start out alike; 0: off
    coord_freqs: int = 0
    # the output head reads the (value-aware) token embedding table (GPT-2's weight tying): a
    # coordinate copied from the context by attention is already its own logit
    tie_head: bool = False
    # vertex lookup at the coordinate level: the position that predicts an endpoint's z (x)
    # attends to the topology points whose y (y and z) match the endpoint's coordinates emitted
    # so far, within lookup_bins bins (a fixed Gaussian kernel, no learned query), reads their
    # features and leans its logits (a learned gain per coordinate) on where their z (x) lie:
    # where a mesh has a vertex at (y, z), its x is what comes next
    lookup: bool = False
    lookup_bins: float = 1.0
    lookup_gain_init: float = 0.0  # the density's weight in the logits at the start (learned)

    def __post_init__(self):
        self.depths = list(self.depths)
        self.shorten = list(self.shorten)
        if len(self.depths) != 2 * len(self.shorten) + 1:
            raise ValueError("depths needs 2 * len(shorten) + 1 entries (pre stacks, middle, post stacks)")
        if self.upsample not in ("repeat", "linear"):
            raise ValueError("upsample must be 'repeat' or 'linear'")
        if self.d_model % self.n_heads:
            raise ValueError("d_model must be a multiple of n_heads")
        if self.cross_every < 1:
            raise ValueError("cross_every must be >= 1")
        if self.rope and (self.d_model // self.n_heads) % 2:
            raise ValueError("rope needs an even head width (d_model / n_heads)")
        if self.coord_freqs < 0:
            raise ValueError("coord_freqs must be >= 0")

    @property
    def n_layers(self) -> int:
        return sum(self.depths)

    @classmethod
    def from_dict(cls, d: dict) -> DecoderConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown [model.decoder] keys: {sorted(unknown)}")
        return cls(**d)

    def to_dict(self) -> dict:
        return asdict(self)


# ----------------------------------------------------------------------------------------------
# attention with a KV cache
# ----------------------------------------------------------------------------------------------


class LayerCache:
    """Per-block generation cache: self-attention K/V (B, H, capacity, hd) filled up to n, plus
    the cross-attention K/V of the condition tokens, computed once."""

    def __init__(self, capacity: int):
        self.capacity = capacity
        self.k = self.v = None
        self.n = 0
        self.cross = None


def rotary(x: torch.Tensor, pos: torch.Tensor, base: float = 10000.0) -> torch.Tensor:
    """x (B, H, T, hd) rotated by positions pos (T,) (RoFormer): the two halves of each head are
    the real and imaginary parts of hd/2 complex numbers, turned by pos * base^(-2i/hd), so a
    query-key product depends on the positions only through their difference."""
    half = x.size(-1) // 2
    inv = base ** (-torch.arange(half, device=x.device, dtype=torch.float32) / half)
    ang = pos.to(torch.float32)[:, None] * inv[None]  # (T, half)
    cos, sin = ang.cos().to(x.dtype), ang.sin().to(x.dtype)
    x1, x2 = x[..., :half], x[..., half:]
    return torch.cat([x1 * cos - x2 * sin, x1 * sin + x2 * cos], dim=-1)


class CausalSelfAttention(nn.Module):
    def __init__(self, d: int, n_heads: int, dropout: float, rope: bool = False):
        super().__init__()
        self.h = n_heads
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)
        self.proj.is_residual_proj = True
        self.dropout = dropout
        self.rope = rope

    def forward(self, x: torch.Tensor, cache: LayerCache | None = None) -> torch.Tensor:
        B, T, d = x.shape
        q, k, v = self.qkv(x).view(B, T, 3, self.h, d // self.h).permute(2, 0, 3, 1, 4)
        if self.rope:  # this level's positions: 0..T-1, or the cache's next slot
            pos = torch.arange(T, device=x.device) + (0 if cache is None else cache.n)
            q, k = rotary(q, pos), rotary(k, pos)
        if cache is None:
            p = self.dropout if self.training else 0.0
            y = F.scaled_dot_product_attention(q, k, v, is_causal=True, dropout_p=p)
        else:
            # One new token per call (generation): it may see every cached position, no mask.
            assert T == 1, "cached attention takes one token at a time"
            if cache.k is None:
                shape = (B, self.h, cache.capacity, d // self.h)
                cache.k = k.new_empty(shape)
                cache.v = v.new_empty(shape)
            if cache.n >= cache.capacity:
                raise RuntimeError("KV cache full: sequence longer than the cache was sized for")
            cache.k[:, :, cache.n] = k[:, :, 0]
            cache.v[:, :, cache.n] = v[:, :, 0]
            cache.n += 1
            y = F.scaled_dot_product_attention(q, cache.k[:, :, : cache.n], cache.v[:, :, : cache.n])
        return self.proj(y.transpose(1, 2).reshape(B, T, d))


class CrossAttention(nn.Module):
    """Decoder stream (B, T, d) attends to the condition tokens (B, S, d) -- no mask needed."""

    def __init__(self, d: int, n_heads: int, dropout: float):
        super().__init__()
        self.h = n_heads
        self.ln_cond = nn.LayerNorm(d)
        self.q = nn.Linear(d, d)
        self.kv = nn.Linear(d, 2 * d)
        self.proj = nn.Linear(d, d)
        self.proj.is_residual_proj = True
        self.dropout = dropout

    def cond_kv(self, cond: torch.Tensor):
        B, S, d = cond.shape
        return self.kv(self.ln_cond(cond)).view(B, S, 2, self.h, d // self.h).permute(2, 0, 3, 1, 4)

    def forward(self, x, cond, cache: LayerCache | None = None):
        B, T, d = x.shape
        if cache is None:
            k, v = self.cond_kv(cond)
        else:
            if cache.cross is None:
                cache.cross = self.cond_kv(cond)
            k, v = cache.cross
        q = self.q(x).view(B, T, self.h, d // self.h).transpose(1, 2)
        p = self.dropout if (self.training and cache is None) else 0.0
        y = F.scaled_dot_product_attention(q, k, v, dropout_p=p)
        return self.proj(y.transpose(1, 2).reshape(B, T, d))


class VertexLookup(nn.Module):
    """The coordinate-level tokens (B, T) + the topology points (B, N, d) embedded and their xyz
    (B, N, 3) -> ((B, T, d) to add to the stream, (B, T, bins) log density for the logits): at a
    position whose next token is coordinate i >= 1 of an endpoint (z or x; the y's of the same
    endpoint, and for x the z, are the last tokens), the mean of the points' values (a linear map
    per i) weighted by exp(-d^2 / 2 sigma^2), d the distance in the prefix's coordinates, beside
    a null point at 3 sigma (so no match reads nothing); zero at the other positions. Causal: it
    reads only tokens up to its own position."""

    def __init__(self, d: int, bins: int, sigma_bins: float):
        super().__init__()
        self.bins = bins
        self.sigma = sigma_bins * 2.0 / bins  # coordinates span [-1, 1]
        self.ln = nn.LayerNorm(d)
        self.value = nn.ModuleList(nn.Linear(d, d, bias=False) for _ in range(2))  # for z, for x
        self.proj = nn.Linear(d, d)
        self.proj.is_residual_proj = True

    def forward(self, tokens, prev, points, xyz, pos0: int = 0):
        """tokens (B, T) the inputs at positions pos0.., prev (B, 2) the two inputs before pos0
        (anything where pos0 < 2); returns ((B, T, d) to add to the stream, the density (B, T,
        bins): where the next coordinate lies among the matched points -- each point's weight put
        on the bin of its z (x), smoothed over the neighbouring bins (the kernel's 1 - 0.61 - 1
        shape), normalised to 1; for a y, the histogram of every point's y)."""
        B, T = tokens.shape
        N = xyz.size(1)
        pos = torch.arange(pos0, pos0 + T, device=tokens.device)
        i = (pos % SEGMENT) % 3  # the coordinate the next token is, within its endpoint (pos+1's slot)
        full = torch.cat([prev, tokens], dim=1)  # (B, T + 2)
        val = lambda k: (full[:, 2 - k: 2 - k + T].clamp(0, self.bins - 1).float() + 0.5) / self.bins * 2 - 1
        yzx = xyz[..., [1, 2, 0]].float()  # (B, N, 3)
        binned = ((yzx + 1) * 0.5 * self.bins).floor().clamp(0, self.bins - 1).long()  # (B, N, 3)
        h = self.ln(points)
        read = points.new_zeros(B, T, points.size(-1))
        density = yzx.new_zeros(B, T, self.bins)
        # a y: every point's y alike
        rows = torch.nonzero(i == 0).flatten()
        if len(rows):
            hist = yzx.new_zeros(B, self.bins).scatter_add_(1, binned[..., 0], yzx.new_full((B, N), 1.0 / N))
            density[:, rows] = hist[:, None]
        for c in (1, 2):  # z given the endpoint's y; x given its y and z
            rows = torch.nonzero(i == c).flatten()
            if not len(rows):
                continue
            with torch.no_grad():  # the weights read the data alone: nothing to learn, no graph to keep
                y = val(c - 1)[:, rows]  # the endpoint's y: the last input (z) or the one before (x)
                d2 = (y[:, :, None] - yzx[:, None, :, 0]) ** 2  # (B, R, N)
                if c == 2:
                    d2 += (val(0)[:, rows][:, :, None] - yzx[:, None, :, 1]) ** 2  # and its z, the last
                logit = torch.cat([d2.mul_(-0.5 / self.sigma**2), d2.new_full((B, len(rows), 1), -4.5)], dim=-1)
                w = torch.softmax(logit, dim=-1)[..., :-1]  # (B, R, N); the null point at 3 sigma reads nothing
                density[:, rows] = w.new_zeros(B, len(rows), self.bins).scatter_add_(
                    2, binned[:, None, :, c].expand(B, len(rows), N), w)
            read[:, rows] = self.value[c - 1](w.to(h.dtype) @ h)
        with torch.no_grad():
            density = density + 0.6065 * (F.pad(density, (1, 0))[..., :-1] + F.pad(density, (0, 1))[..., 1:])
            density = density / density.sum(-1, keepdim=True).clamp_min(1e-12)
            density = density.add_(1e-6).log_()  # the log density is what the logits lean on
        return self.proj(read), density


class Block(nn.Module):
    """Pre-LN block: causal self-attention, optional cross-attention to the condition, MLP."""

    def __init__(self, cfg: DecoderConfig, cross: bool):
        super().__init__()
        d = cfg.d_model
        self.ln_attn = nn.LayerNorm(d)
        self.attn = CausalSelfAttention(d, cfg.n_heads, cfg.dropout, rope=cfg.rope)
        self.ln_cross = nn.LayerNorm(d) if cross else None
        self.cross = CrossAttention(d, cfg.n_heads, cfg.dropout) if cross else None
        self.ln_mlp = nn.LayerNorm(d)
        self.mlp = MLP(d, cfg.mlp_ratio, cfg.dropout)

    def forward(self, x, cond, cache: LayerCache | None = None):
        x = x + self.attn(self.ln_attn(x), cache)
        if self.cross is not None:
            x = x + self.cross(self.ln_cross(x), cond, cache)
        return x + self.mlp(self.ln_mlp(x))


class Stack(nn.Module):
    """depth blocks at one hourglass level; cross-attention in blocks 0, e, 2e, ..."""

    def __init__(self, cfg: DecoderConfig, depth: int):
        super().__init__()
        self.blocks = nn.ModuleList(Block(cfg, cross=(i % cfg.cross_every == 0)) for i in range(depth))

    def forward(self, x, cond, caches: list[LayerCache] | None = None):
        for i, block in enumerate(self.blocks):
            x = block(x, cond, None if caches is None else caches[i])
        return x


# ----------------------------------------------------------------------------------------------
# shortening and upsampling
# ----------------------------------------------------------------------------------------------


class Shorten(nn.Module):
    """(B, T, d) -> (B, ceil(T/k), d): shift right by k-1, then a linear map of each group of k.

    Group j = positions j*k-k+1 .. j*k (zeros before position 0)."""

    def __init__(self, d: int, k: int):
        super().__init__()
        self.k = k
        self.proj = nn.Linear(k * d, d)

    def forward(self, x):
        B, T, d = x.shape
        n = -(-T // self.k)
        x = F.pad(x, (0, 0, self.k - 1, 0))[:, : n * self.k]
        return self.pool(x.reshape(B, n, self.k, d))

    def pool(self, groups):
        """groups (B, n, k, d) -> (B, n, d)."""
        return self.proj(groups.flatten(-2))


class Upsample(nn.Module):
    """(B, n, d) -> (B, n*k, d): group j feeds positions j*k .. j*k+k-1."""

    def __init__(self, d: int, k: int, mode: str):
        super().__init__()
        self.k = k
        self.proj = nn.Linear(d, k * d) if mode == "linear" else None

    def forward(self, x):
        B, n, d = x.shape
        if self.proj is None:
            return x.repeat_interleave(self.k, dim=1)
        return self.proj(x).view(B, n * self.k, d)


# ----------------------------------------------------------------------------------------------
# the decoder
# ----------------------------------------------------------------------------------------------


class DecodeState:
    """Everything step() carries between tokens: KV caches per block and level, the last k
    pre-shortening outputs of each level (the group being filled) and each level's cached
    upsampled inner output (the group's k slots)."""

    def __init__(self, decoder: HourglassDecoder, cond: torch.Tensor, max_tokens: int):
        self.cond = cond
        self.t = 0
        caps = [max_tokens]
        for k in decoder.cfg.shorten:
            caps.append(-(-caps[-1] // k))
        self.pre = [[LayerCache(caps[i]) for _ in s.blocks] for i, s in enumerate(decoder.pre)]
        self.mid = [LayerCache(caps[-1]) for _ in decoder.mid.blocks]
        self.post = [[LayerCache(caps[i]) for _ in s.blocks] for i, s in enumerate(decoder.post)]
        B, d = cond.size(0), decoder.cfg.d_model
        self.group = [cond.new_zeros(B, k, d) for k in decoder.cfg.shorten]
        self.up = [None for _ in decoder.cfg.shorten]


class HourglassDecoder(nn.Module):
    """tokens (B, T) + condition (B, S, d) -> logits (B, T, vocab_size)."""

    def __init__(self, cfg: DecoderConfig, vocab_size: int, bos: int, eos: int, pad: int):
        super().__init__()
        self.cfg = cfg
        self.bos, self.eos, self.pad = bos, eos, pad
        d, L = cfg.d_model, len(cfg.shorten)
        self.tok_emb = nn.Embedding(vocab_size, d)
        self.slot_emb = nn.Embedding(N_SLOTS, d)
        self.pos_emb = nn.Embedding(cfg.max_len, d)
        self.drop = nn.Dropout(cfg.dropout)
        self.pre = nn.ModuleList(Stack(cfg, cfg.depths[i]) for i in range(L))
        self.mid = Stack(cfg, cfg.depths[L])
        self.post = nn.ModuleList(Stack(cfg, cfg.depths[2 * L - i]) for i in range(L))  # post[i]: level i
        self.down = nn.ModuleList(Shorten(d, k) for k in cfg.shorten)
        self.up = nn.ModuleList(Upsample(d, k, cfg.upsample) for k in cfg.shorten)
        self.lookup = VertexLookup(d, bos, cfg.lookup_bins) if cfg.lookup else None
        if cfg.lookup:
            # how much each coordinate's (y, z, x) logits lean on the matched points' density
            self.lookup_gain = nn.Parameter(torch.full((3,), float(cfg.lookup_gain_init)))
        self.ln_f = nn.LayerNorm(d)
        self.head = None if cfg.tie_head else nn.Linear(d, vocab_size, bias=False)
        self.n_coords = bos  # coordinate tokens are 0 .. bins-1, and BOS == bins
        self.coord_proj = None
        if cfg.coord_freqs:
            self.register_buffer("coord_freqs", math.pi * 2.0 ** torch.arange(cfg.coord_freqs), persistent=False)
            self.coord_proj = nn.Linear(2 * cfg.coord_freqs, d, bias=False)

    def token_table(self) -> torch.Tensor:
        """(vocab, d): each token's embedding -- the learned row, plus for a coordinate its
        value's Fourier features mapped to d (coord_freqs), zeros added for BOS/EOS/PAD."""
        table = self.tok_emb.weight
        if self.coord_proj is None:
            return table
        v = (torch.arange(self.n_coords, device=table.device, dtype=torch.float32) + 0.5) / self.n_coords * 2 - 1
        ang = v[:, None] * self.coord_freqs[None]
        value = self.coord_proj(torch.cat([ang.sin(), ang.cos()], dim=-1).to(table.dtype))
        return table + F.pad(value, (0, 0, 0, table.size(0) - self.n_coords))

    def logits(self, x: torch.Tensor, density=None, pos0: int = 0) -> torch.Tensor:
        """Final norm and head: (B, T, d) -> (B, T, vocab); with the lookup's ``density`` (B, T,
        bins, already log(density + 1e-6)), each coordinate's logits plus gain_i * it."""
        x = self.ln_f(x)
        out = x @ self.token_table().t() if self.head is None else self.head(x)
        if density is not None:
            T = x.size(1)
            i = (torch.arange(pos0, pos0 + T, device=x.device) % SEGMENT) % 3
            out[..., : self.n_coords] += self.lookup_gain[i][None, :, None] * density
        return out

    def slots(self, tokens: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        """Position-in-segment slot: (t-1) % 6 for coordinates, 6/7/8 for BOS/EOS/PAD."""
        s = (pos - 1) % SEGMENT
        s = torch.where(tokens == self.bos, SEGMENT, s)
        s = torch.where(tokens == self.eos, SEGMENT + 1, s)
        return torch.where(tokens == self.pad, SEGMENT + 2, s)

    def embed(self, tokens: torch.Tensor, start: int = 0) -> torch.Tensor:
        T = tokens.size(1)
        if start + T > self.cfg.max_len:
            raise ValueError(f"sequence of {start + T} tokens exceeds max_len {self.cfg.max_len}")
        pos = torch.arange(start, start + T, device=tokens.device)
        tok = self.tok_emb(tokens) if self.coord_proj is None else F.embedding(tokens, self.token_table())
        x = tok + self.slot_emb(self.slots(tokens, pos)) + self.pos_emb(pos)
        return self.drop(x)

    def forward(self, tokens: torch.Tensor, cond: torch.Tensor, points=None) -> torch.Tensor:
        """points: (embedded (B, N, d), xyz (B, N, 3)) of the topology samples, for ``lookup``."""
        if self.lookup is not None and points is None:
            raise ValueError("a decoder with lookup needs the topology points (SeamCrafter.lookup_points)")
        x = self.embed(tokens)
        residuals = []
        for lvl in range(len(self.cfg.shorten)):  # down the hourglass
            x = self.pre[lvl](x, cond)
            residuals.append(x)
            x = self.down[lvl](x)
        x = self.mid(x, cond)
        for lvl in reversed(range(len(self.cfg.shorten))):  # and back up
            res = residuals[lvl]
            x = self.up[lvl](x)[:, : res.size(1)] + res
            if lvl == 0 and self.lookup is not None:
                read, density = self.lookup(tokens, tokens.new_zeros(tokens.size(0), 2), *points)
                x = x + read
            x = self.post[lvl](x, cond)
        return self.logits(x, density if self.lookup is not None else None)

    # ------------------------------------------------------------------------------------------
    # incremental decoding
    # ------------------------------------------------------------------------------------------

    def init_state(self, cond: torch.Tensor, max_tokens: int, points=None) -> DecodeState:
        if max_tokens > self.cfg.max_len:
            raise ValueError(f"max_tokens {max_tokens} exceeds max_len {self.cfg.max_len}")
        if self.lookup is not None and points is None:
            raise ValueError("a decoder with lookup needs the topology points (SeamCrafter.lookup_points)")
        state = DecodeState(self, cond, max_tokens)
        state.points = points
        state.recent = torch.zeros(cond.size(0), 2, dtype=torch.long, device=cond.device)  # the last two inputs
        return state

    def step(self, token: torch.Tensor, state: DecodeState) -> torch.Tensor:
        """Feed the token (B,) at position state.t; return logits (B, vocab) for position t+1.

        Equal (up to float rounding) to forward(tokens[:, :t+1], cond)[:, t]."""
        cond, pos = state.cond, state.t
        x = self.embed(token[:, None], pos)  # (B, 1, d)
        visited = []  # (residual, position) per level this token reaches
        fresh = True  # does x hold a new inner output for the level we climb back to?
        for lvl, k in enumerate(self.cfg.shorten):
            x = self.pre[lvl](x, cond, state.pre[lvl])
            state.group[lvl] = torch.cat([state.group[lvl][:, 1:], x], dim=1)
            visited.append((x, pos))
            if pos % k:  # group not complete: the levels below have nothing new
                fresh = False
                break
            x = self.down[lvl].pool(state.group[lvl][:, None])  # (B, 1, d)
            pos //= k
        else:
            x = self.mid(x, cond, state.mid)
        for lvl in reversed(range(len(visited))):
            res, p = visited[lvl]
            k = self.cfg.shorten[lvl]
            if fresh:  # a new group at level lvl+1: upsample it once, reuse for its k slots
                state.up[lvl] = self.up[lvl](x)  # (B, k, d)
            x = state.up[lvl][:, p % k : p % k + 1] + res
            density = None
            if lvl == 0 and self.lookup is not None:
                read, density = self.lookup(token[:, None], state.recent, *state.points, pos0=state.t)
                x = x + read
            x = self.post[lvl](x, cond, state.post[lvl])
            fresh = True
        t = state.t
        state.t += 1
        state.recent = torch.stack([state.recent[:, 1], token], dim=1)
        return self.logits(x, density, pos0=t)[:, 0]
