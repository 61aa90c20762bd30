"""SeamCrafter: dual-branch VecSet encoder + hourglass decoder over seam tokens.

    geometry (B, Ng, 6) --E_g--> (B, l, d) --+ branch emb --+
                                                            +-- concat --> cond (B, 2l, d)
    topology (B, Nt, 6) --E_t--> (B, l, d) --+ branch emb --+
    tokens (B, T) + cond --hourglass decoder--> logits (B, T, vocab)   (logits[:, t] predicts t+1)

Configs are nested dataclasses (ModelConfig -> EncoderConfig, DecoderConfig) that mirror the
TOML sections [model], [model.encoder], [model.decoder]. The vocabulary is derived from the
number of coordinate bins, matching seamcrafter.tokenizer: coordinates 0..B-1, BOS = B,
EOS = B+1, PAD = B+2.

generate() decodes with a KV cache and a grammar (logit masks) so every output is a valid
token sequence in the tokenizer's canonical order; see SeamGrammar.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from seamcrafter.hourglass import SEGMENT, DecoderConfig, HourglassDecoder
from seamcrafter.tokenizer import Vocab
from seamcrafter.vecset import EncoderConfig, VecSetEncoder


@dataclass
class ModelConfig:
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    decoder: DecoderConfig = field(default_factory=DecoderConfig)
    bins: int = 1024  # coordinate quantisation bins (the tokenizer's B)
    freeze_geometry_encoder: bool = False
    # beyond the paper: the topology branch's embedded points themselves (its vertex and edge
    # samples, Fourier features of xyz and the normal, before the VecSet compression) are appended
    # to the condition, so the decoder can look up the vertices near the coordinates it has
    # emitted -- l FPS latents can't place a vertex to a bin (docs/training.md, 2026-12-25)
    point_memory: bool = False
    # a checkpoint (run or ckpt folder) of ours whose geometry encoder initialises E_g before
    # training starts (its [model.encoder] must match); with freeze_geometry_encoder this is the
    # paper's pretrained, frozen E_g. None: E_g starts random (and, frozen, stays random)
    geometry_encoder_from: str | None = None

    # the special tokens are the tokenizer's (one vocabulary: seamcrafter.tokenizer.Vocab)
    @property
    def bos(self) -> int:
        return Vocab(self.bins).bos

    @property
    def eos(self) -> int:
        return Vocab(self.bins).eos

    @property
    def pad(self) -> int:
        return Vocab(self.bins).pad

    @property
    def vocab_size(self) -> int:
        return Vocab(self.bins).size

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        """From nested dicts as in TOML: {bins, freeze_geometry_encoder, encoder: {...}, decoder: {...}}."""
        d = dict(d)
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown [model] keys: {sorted(unknown)}")
        enc = EncoderConfig.from_dict(d.pop("encoder", {}))
        dec = DecoderConfig.from_dict(d.pop("decoder", {}))
        return cls(encoder=enc, decoder=dec, **d)

    def to_dict(self) -> dict:
        return {
            "bins": self.bins,
            "freeze_geometry_encoder": self.freeze_geometry_encoder,
            "point_memory": self.point_memory,
            "geometry_encoder_from": self.geometry_encoder_from,
            "encoder": self.encoder.to_dict(),
            "decoder": self.decoder.to_dict(),
        }


def loss(logits: torch.Tensor, tokens: torch.Tensor, pad: int, allowed: torch.Tensor | None = None) -> torch.Tensor:
    """Mean next-token cross-entropy: logits (B, T, V) at t against tokens (B, T) at t+1,
    PAD targets ignored. ``allowed`` (B, T, V) bool: the softmax at t renormalised over the
    tokens allowed there (the vertex-constrained loss, seamcrafter.vertex_constraint)."""
    if allowed is not None:
        logits = logits.masked_fill(~allowed, float("-inf"))
    return F.cross_entropy(
        logits[:, :-1].reshape(-1, logits.size(-1)).float(), tokens[:, 1:].reshape(-1), ignore_index=pad
    )


def sequence_logprobs(logits: torch.Tensor, tokens: torch.Tensor, pad: int) -> torch.Tensor:
    """Summed next-token log-probabilities per sequence (B,), PAD targets left out -- the
    log pi(S | P) that DPO compares between policy and reference."""
    logp = F.log_softmax(logits[:, :-1].float(), dim=-1)
    target = tokens[:, 1:]
    picked = logp.gather(-1, target.clamp(max=logits.size(-1) - 1)[..., None])[..., 0]
    return (picked * (target != pad)).sum(-1)


class SeamCrafter(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        de, dd = cfg.encoder.d_model, cfg.decoder.d_model
        self.geometry_encoder = VecSetEncoder(cfg.encoder)
        self.topology_encoder = VecSetEncoder(cfg.encoder)
        # Learned branch embedding: tells the decoder which half of the condition is which.
        self.branch_emb = nn.Parameter(torch.zeros(3 if cfg.point_memory else 2, de))
        self.cond_proj = nn.Linear(de, dd) if de != dd else nn.Identity()
        self.decoder = HourglassDecoder(cfg.decoder, cfg.vocab_size, cfg.bos, cfg.eos, cfg.pad)
        self._init_weights()
        if cfg.freeze_geometry_encoder:
            self.freeze_geometry_encoder()

    # --- set-up ---------------------------------------------------------------------------------

    def _init_weights(self):
        """GPT-2 / nanoGPT initialisation: N(0, 0.02), residual projections scaled down by
        sqrt(2 * n_layers) so the residual stream does not grow with depth."""
        n_layers = self.cfg.decoder.n_layers + self.cfg.encoder.n_layers + 1
        for m in self.modules():
            if isinstance(m, nn.Linear):
                std = 0.02 / math.sqrt(2 * n_layers) if getattr(m, "is_residual_proj", False) else 0.02
                nn.init.normal_(m.weight, 0.0, std)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
            elif isinstance(m, nn.Embedding):
                nn.init.normal_(m.weight, 0.0, 0.02)
        nn.init.normal_(self.branch_emb, 0.0, 0.02)

    def freeze_geometry_encoder(self):
        """Keep E_g fixed (paper: pretrained and frozen): no gradients, eval mode, no autograd graph."""
        self.cfg.freeze_geometry_encoder = True
        for p in self.geometry_encoder.parameters():
            p.requires_grad_(False)
        self.geometry_encoder.eval()

    def train(self, mode: bool = True):
        super().train(mode)
        if self.cfg.freeze_geometry_encoder:
            self.geometry_encoder.eval()
        return self

    def param_groups(self, weight_decay: float) -> list[dict]:
        """Optimizer parameter groups: weight matrices of Linear layers decay; biases, LayerNorm
        gains, embeddings (token, slot, position, branch) do not; frozen parameters are left out
        (so a frozen geometry encoder gets no optimizer state and no weight decay)."""
        decay = {id(m.weight) for m in self.modules() if isinstance(m, nn.Linear)}
        params = [p for p in self.parameters() if p.requires_grad]
        return [
            {"params": [p for p in params if id(p) in decay], "weight_decay": weight_decay},
            {"params": [p for p in params if id(p) not in decay], "weight_decay": 0.0},
        ]

    def num_params(self, trainable_only: bool = False) -> int:
        return sum(p.numel() for p in self.parameters() if p.requires_grad or not trainable_only)

    # --- forward ---------------------------------------------------------------------------------

    def encode(self, geometry: torch.Tensor, topology: torch.Tensor) -> torch.Tensor:
        """geometry (B, Ng, 6), topology (B, Nt, 6) -> cond (B, 2l, d_decoder) = [E_t || E_g]
        (with point_memory, (B, 2l + Nt, d_decoder): the topology points' embeddings after)."""
        if self.cfg.freeze_geometry_encoder:
            with torch.no_grad():
                g = self.geometry_encoder(geometry)
        else:
            g = self.geometry_encoder(geometry)
        t = self.topology_encoder(topology)
        parts = [t + self.branch_emb[0], g + self.branch_emb[1]]
        if self.cfg.point_memory:  # (B, Nt, d): the topology samples, embedded, one token each
            enc = self.topology_encoder
            parts.append(enc.embed_points(topology[..., : enc.cfg.in_features]) + self.branch_emb[2])
        return self.cond_proj(torch.cat(parts, dim=1))

    def forward(self, tokens: torch.Tensor, geometry: torch.Tensor, topology: torch.Tensor) -> torch.Tensor:
        """tokens (B, T) long -> logits (B, T, vocab_size); logits[:, t] predicts tokens[:, t+1]."""
        return self.decoder(tokens, self.encode(geometry, topology), self.lookup_points(topology))

    def lookup_points(self, topology: torch.Tensor):
        """(embedded (B, Nt, d_decoder), xyz (B, Nt, 3)) of the topology samples for the decoder's
        vertex lookup, or None without one."""
        if not self.cfg.decoder.lookup:
            return None
        enc = self.topology_encoder
        return self.cond_proj(enc.embed_points(topology[..., : enc.cfg.in_features])), topology[..., :3]

    # --- generation ------------------------------------------------------------------------------

    @torch.no_grad()
    def generate(
        self,
        geometry: torch.Tensor,
        topology: torch.Tensor,
        max_tokens: int | None = None,
        temperature: float = 1.0,
        top_p: float = 1.0,
        generator: torch.Generator | None = None,
        num_samples: int = 1,
        min_segments: int = 0,
        return_logits: bool = False,
        vertex_sets=None,
    ):
        """Sample seam token sequences, num_samples per input mesh.

        geometry (B, Ng, 6), topology (B, Nt, 6). Returns a list of B * num_samples int32 arrays
        (mesh-major: mesh 0's samples first), each [BOS, 6 coordinates per segment..., EOS] and
        valid under SeamGrammar. vertex_sets: one :class:`seamcrafter.vertex_constraint.VertexSet`
        per mesh, or None: every sampled endpoint is then one of its mesh's vertices (vertex-
        constrained decoding). temperature 0 is greedy; top_p < 1 samples from the smallest
        set of tokens whose probability reaches top_p. Randomness comes only from generator (a
        CPU generator is fine on any device). With return_logits, also returns the raw model
        logits (B * num_samples, steps, vocab) of every step, before the grammar mask.
        """
        was_training = self.training
        self.eval()
        dec = self.decoder
        max_tokens = dec.cfg.max_len if max_tokens is None else max_tokens
        if max_tokens < 2 + SEGMENT * min_segments:
            raise ValueError(f"max_tokens {max_tokens} leaves no room for {min_segments} segments")
        # Encode each mesh once, then repeat the condition for its samples.
        cond = self.encode(geometry, topology).repeat_interleave(num_samples, dim=0)
        n = cond.size(0)
        points = self.lookup_points(topology)
        if points is not None:
            points = tuple(p.repeat_interleave(num_samples, dim=0) for p in points)
        state = dec.init_state(cond, max_tokens, points)
        rows = None if vertex_sets is None else [v for v in vertex_sets for _ in range(num_samples)]
        grammar = SeamGrammar(n, self.cfg.bins, max_tokens, min_segments, cond.device, vertex_sets=rows)
        tok = torch.full((n,), self.cfg.bos, dtype=torch.long, device=cond.device)
        out, raw = [tok], []
        for t in range(max_tokens - 1):
            logits = dec.step(tok, state).float()  # (n, V): distribution of position t+1
            if return_logits:
                raw.append(logits)
            allowed = grammar.allowed(t + 1)
            if rows is None:
                logits = logits.masked_fill(~allowed, float("-inf"))
            else:
                logits = keep_stop_mass(logits, allowed, self.cfg.bins, self.cfg.eos)
            tok = sample_next(logits, temperature, top_p, generator)
            grammar.advance(tok, t + 1)
            out.append(tok)
            if bool(grammar.done.all()):
                break
        self.train(was_training)
        seqs = torch.stack(out, dim=1).cpu().numpy().astype(np.int32)
        result = [s[: int(np.flatnonzero(s == self.cfg.eos)[0]) + 1] for s in seqs]
        if return_logits:
            return result, torch.stack(raw, dim=1)
        return result


def keep_stop_mass(logits: torch.Tensor, allowed: torch.Tensor, bins: int, eos: int) -> torch.Tensor:
    """Log-probabilities (n, V) for vertex-constrained sampling: where both EOS and some
    coordinate are allowed (a segment boundary), EOS keeps the probability the model gives it
    and the allowed coordinates share the rest in the model's proportions; elsewhere the allowed
    tokens are renormalised. Renormalising the boundary too would hand EOS the mass of every
    coordinate no vertex has -- samples stopped 5x too early (docs/training.md)."""
    logp = F.log_softmax(logits.float(), dim=-1)
    masked = logp.masked_fill(~allowed, float("-inf"))
    coords = torch.log_softmax(masked[:, :bins], dim=-1)  # NaN-free: a row with none is all -inf
    both = allowed[:, eos] & allowed[:, :bins].any(-1)
    p_stop = logp[:, eos].exp().clamp(1e-12, 1 - 1e-6)
    out = torch.log_softmax(masked, dim=-1)
    boundary = torch.cat([coords + torch.log1p(-p_stop)[:, None], out[:, bins:]], dim=-1)
    boundary[:, eos] = p_stop.log()
    boundary = boundary.masked_fill(~allowed, float("-inf"))
    return torch.where(both[:, None], boundary, out)


def sample_next(logits: torch.Tensor, temperature: float, top_p: float, generator=None) -> torch.Tensor:
    """logits (n, V) with -inf at forbidden tokens -> token ids (n,)."""
    if temperature <= 0:
        return logits.argmax(-1)
    probs = F.softmax(logits / temperature, dim=-1)
    if top_p < 1.0:
        # Nucleus: keep the most likely tokens until their mass reaches top_p (always >= 1 token).
        sp, idx = probs.sort(dim=-1, descending=True)
        drop = sp.cumsum(-1) - sp > top_p
        probs = torch.zeros_like(probs).scatter_(-1, idx, sp.masked_fill(drop, 0.0))
    if generator is not None and generator.device != probs.device:
        return torch.multinomial(probs.cpu(), 1, generator=generator)[:, 0].to(probs.device)
    return torch.multinomial(probs, 1, generator=generator)[:, 0]


class SeamGrammar:
    """Logit masks that keep every sampled sequence in the tokenizer's canonical form.

    An endpoint is the integer key y*B^2 + z*B + x, so the lexicographic (y, z, x) order is plain
    integer order. Canonical form (seamcrafter.tokenizer): inside a segment b > a (degenerate
    segments are dropped); segments strictly increase by (a, b) (sorted, duplicates dropped).
    So the next segment's first endpoint a must satisfy  lo_a <= a <= MAX - 1  with
    lo_a = a_prev (or a_prev + 1 when b_prev = MAX leaves no b > b_prev), and its second endpoint
    lo_b <= b <= MAX with lo_b = b_prev + 1 if a == a_prev else a + 1. Both are intervals, so each
    coordinate's allowed values form one contiguous range given the coordinates chosen so far:
    for coordinate i of an endpoint with prefix value P (coordinates 0..i-1) and s = B^(2-i),
    v in [lo // s - P*B, hi // s - P*B] clipped to [0, B-1]. Every such choice keeps a completion
    inside [lo, hi], so sampling never dead-ends.

    EOS is allowed only at a segment boundary, once min_segments are done, and forced when the
    next segment would not fit in max_tokens (length 2 + 6s) or no valid segment remains.
    Finished rows get PAD. All rows advance in lockstep, so the position is shared.
    """

    def __init__(self, n: int, bins: int, max_tokens: int, min_segments: int, device, vertex_sets=None):
        self.B = bins
        self.MAX = bins**3 - 1
        # vertex-constrained (seamcrafter.vertex_constraint): row r's endpoints are keys of
        # vertex_sets[r] -- each coordinate is masked to the values some vertex with the prefix
        # chosen so far has inside the grammar's interval, so the two constraints never dead-end
        # (a first endpoint stays below the mesh's largest key, which leaves a second one)
        self.vertex_sets = vertex_sets
        if vertex_sets is not None and len(vertex_sets) != n:
            raise ValueError(f"{len(vertex_sets)} vertex sets for {n} rows")
        self.bos, self.eos, self.pad, self.V = bins, bins + 1, bins + 2, bins + 3
        self.max_segments = (max_tokens - 2) // SEGMENT
        self.min_segments = min_segments
        z = lambda v: torch.full((n,), v, dtype=torch.long, device=device)
        self.n_seg, self.prev_a, self.prev_b = z(0), z(-1), z(-1)
        self.a, self.cur, self.lo, self.hi = z(0), z(0), z(0), z(0)
        self.done = torch.zeros(n, dtype=torch.bool, device=device)
        self.ar = torch.arange(self.V, device=device)

    def _coord_range(self, i: int):
        s = self.B ** (2 - i)
        base = self.cur * self.B if i else torch.zeros_like(self.cur)
        return (self.lo // s - base).clamp(0, self.B - 1), (self.hi // s - base).clamp(0, self.B - 1)

    def allowed(self, p: int) -> torch.Tensor:
        """Bool mask (n, V) of the tokens allowed at sequence position p >= 1."""
        slot = (p - 1) % SEGMENT
        coord_ok = torch.ones_like(self.done)
        eos_ok = torch.zeros_like(self.done)
        vs = self.vertex_sets
        top = self.MAX if vs is None else torch.tensor([v.max_key for v in vs], device=self.done.device)
        if slot == 0:  # segment boundary: EOS or the y of a new first endpoint
            first = self.prev_a < 0
            self.lo = torch.where(first, 0, torch.where(self.prev_b < top, self.prev_a, self.prev_a + 1))
            self.hi = torch.full_like(self.lo, self.MAX - 1) if vs is None else top - 1
            coord_ok = (self.lo <= self.hi) & (self.n_seg < self.max_segments)
            if vs is not None:
                lo, hi = self.lo.tolist(), self.hi.tolist()
                some = [v.count(a, b) > 0 for v, a, b in zip(vs, lo, hi)]
                coord_ok &= torch.tensor(some, dtype=torch.bool, device=self.done.device)
            eos_ok = (self.n_seg >= self.min_segments) | ~coord_ok
        elif slot == 3:  # second endpoint starts
            self.lo = torch.where(self.a == self.prev_a, self.prev_b + 1, self.a + 1)
            self.hi = torch.full_like(self.lo, self.MAX)
        vmin, vmax = self._coord_range(slot % 3)
        ar = self.ar[None]
        mask = (ar >= vmin[:, None]) & (ar <= vmax[:, None]) & (ar < self.B) & coord_ok[:, None]
        if vs is not None:
            i = slot % 3
            prefix = self.cur.tolist() if i else [0] * len(vs)
            lo, hi = self.lo.tolist(), self.hi.tolist()
            on = np.zeros((len(vs), self.V), dtype=bool)
            for r, v in enumerate(vs):
                on[r, : self.B] = v.allowed(i, int(prefix[r]), int(lo[r]), int(hi[r]))
            mask &= torch.from_numpy(on).to(mask.device)
        mask |= (ar == self.eos) & eos_ok[:, None]
        return torch.where(self.done[:, None], ar == self.pad, mask)

    def advance(self, tok: torch.Tensor, p: int):
        """Record the tokens chosen for position p."""
        slot = (p - 1) % SEGMENT
        live = ~self.done
        is_eos = tok == self.eos
        coord = tok.clamp(max=self.B - 1)
        self.cur = torch.where(live, coord if slot % 3 == 0 else self.cur * self.B + coord, self.cur)
        if slot == 2:
            self.a = torch.where(live, self.cur, self.a)
        elif slot == 5:
            self.prev_a = torch.where(live, self.a, self.prev_a)
            self.prev_b = torch.where(live, self.cur, self.prev_b)
            self.n_seg = self.n_seg + live.long()
        self.done = self.done | is_eos
