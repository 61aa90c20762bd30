"""SeamCrafter model: encoder, hourglass decoder, KV-cached generation, decoding grammar, configs.

Everything runs on the tiny config (configs/tiny.toml) on CPU; causality and cache checks run in
float64 so that "unchanged" can mean 1e-9 rather than a float32 tolerance a real leak could hide in.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
import torch

from seamcrafter.hourglass import DecoderConfig, Shorten
from seamcrafter.model import (
    ModelConfig,
    SeamCrafter,
    SeamGrammar,
    loss,
    sample_next,
    sequence_logprobs,
)
from seamcrafter.vecset import farthest_point_sample

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def load_cfg(name: str) -> ModelConfig:
    with open(CONFIGS / f"{name}.toml", "rb") as fh:
        return ModelConfig.from_dict(tomllib.load(fh)["model"])


def tiny(**decoder) -> ModelConfig:
    cfg = load_cfg("tiny")
    for k, v in decoder.items():
        setattr(cfg.decoder, k, v)
    return cfg


def clouds(b: int, n: int = 256, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    pts = lambda: torch.rand(b, n, 6, generator=g) * 2 - 1
    return pts(), pts()


def canonical_tokens(n_segments: int, seed: int = 0, bins: int = 1024) -> torch.Tensor:
    """A canonical sequence [BOS, segments..., EOS] (1, 2 + 6 s) with random endpoints."""
    rng = np.random.default_rng(seed)
    segs = set()
    while len(segs) < n_segments:
        a, b = (tuple(int(v) for v in rng.integers(0, bins, 3)) for _ in range(2))
        if a != b:
            segs.add((min(a, b), max(a, b)))
    body = [c for a, b in sorted(segs) for c in (*a, *b)]
    return torch.tensor([[bins, *body, bins + 1]])


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """The tiny model's ops are far too small to split across threads; on a shared 2-core machine
    the thread pool's hand-offs cost 30x the work (1 ms per 64-wide linear instead of 30 us)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


# ----------------------------------------------------------------------------------------------
# configs
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["tiny", "small", "paper"])
def test_config_round_trip(name):
    cfg = load_cfg(name)
    again = ModelConfig.from_dict(cfg.to_dict())
    assert again == cfg
    assert again.to_dict() == cfg.to_dict()
    assert cfg.vocab_size == cfg.bins + 3 and (cfg.bos, cfg.eos, cfg.pad) == (1024, 1025, 1026)


def test_config_rejects_unknown_and_inconsistent_keys():
    with pytest.raises(ValueError, match="n_layer"):
        ModelConfig.from_dict({"decoder": {"n_layer": 4}})
    with pytest.raises(ValueError, match="unknown"):
        ModelConfig.from_dict({"encoder": {"latents": 4}})
    with pytest.raises(ValueError, match="depths"):
        DecoderConfig(depths=[1, 1, 1], shorten=[3, 2])


def test_vocab_matches_tokenizer():
    tok = pytest.importorskip("seamcrafter.tokenizer")
    v, cfg = tok.Vocab(bins=1024), ModelConfig()
    assert (v.bos, v.eos, v.pad, v.size) == (cfg.bos, cfg.eos, cfg.pad, cfg.vocab_size)


# ----------------------------------------------------------------------------------------------
# encoder
# ----------------------------------------------------------------------------------------------


def test_fps_hand_case_and_batching():
    # points on the x axis at 0, 1, 2, 10: from 0 the farthest is 10, then 2 (2 from 0, 8 from 10)
    line = torch.tensor([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [10, 0, 0]])
    assert farthest_point_sample(line[None], 3).tolist() == [[0, 3, 2]]
    # batched: each cloud on its own, and the same answer twice
    other = line[[3, 2, 1, 0]]  # reversed: start at 10, then 0, then 1... from {10, 0}: 2 is 2 away, 1 is 1
    got = farthest_point_sample(torch.stack([line, other]), 3)
    assert got.tolist() == [[0, 3, 2], [0, 3, 1]]
    pts = torch.randn(2, 500, 3)
    first = farthest_point_sample(pts, 50)
    assert torch.equal(first, farthest_point_sample(pts, 50))
    assert all(len(set(row.tolist())) == 50 for row in first)  # no point picked twice
    with pytest.raises(ValueError):
        farthest_point_sample(pts, 501)


def test_encode_shapes_and_branch_order():
    torch.manual_seed(0)
    m = SeamCrafter(tiny()).eval()
    g, t = clouds(2)
    cond = m.encode(g, t)
    le = m.cfg.encoder.n_latents
    assert cond.shape == (2, 2 * le, m.cfg.decoder.d_model)
    # first half comes from the topology branch, second from the geometry branch: changing the
    # geometry cloud changes only the second half
    g2 = g.clone()
    g2[:, 5:, :3] += 0.1
    cond2 = m.encode(g2, t)
    assert torch.allclose(cond[:, :le], cond2[:, :le])
    assert not torch.allclose(cond[:, le:], cond2[:, le:])


def test_every_position_s_logits_depend_on_each_point_cloud():
    # the condition reaches every token's prediction, through either branch: a decoder whose
    # cross-attention ignored the point clouds (or one branch of them) fails here
    torch.manual_seed(0)
    m = SeamCrafter(tiny()).eval()
    g, t = clouds(1)
    tokens = canonical_tokens(3)  # (1, T)
    with torch.no_grad():
        base = m(tokens, g, t)
        g2, t2 = g.clone(), t.clone()
        g2[:, :, :3] = g2[:, :, :3] * 0.8 + 0.05
        t2[:, :, :3] = t2[:, :, :3] * 0.8 + 0.05
        for other in (m(tokens, g2, t), m(tokens, g, t2)):
            moved = (other - base).abs().amax(dim=-1)[0]  # (T,) per position
            assert (moved > 1e-5).all(), moved


# ----------------------------------------------------------------------------------------------
# decoder: causality and the KV cache
# ----------------------------------------------------------------------------------------------


def leaky_positions(model, tokens, cond, points=None) -> list[int]:
    """Positions t where changing token t+1 (and every later token) changes some logits <= t."""
    base = model.decoder(tokens, cond, points)
    g = torch.Generator().manual_seed(1)
    out = []
    for t in range(tokens.size(1) - 1):
        other = tokens.clone()
        other[:, t + 1 :] = torch.randint(0, 1024, (tokens.size(1) - t - 1,), generator=g)
        if not torch.allclose(model.decoder(other, cond, points)[:, : t + 1], base[:, : t + 1], atol=1e-10, rtol=0):
            out.append(t)
    return out


# the paper's decoder (none of the additions) and each addition alone (tiny has them all)
PLAIN = dict(rope=False, coord_freqs=0, tie_head=False, lookup=False)
VARIANTS = {"paper": PLAIN, "rope": {**PLAIN, "rope": True}, "coord+tie": {**PLAIN, "coord_freqs": 10, "tie_head": True},
            "lookup": {**PLAIN, "lookup": True, "lookup_gain_init": 0.5}, "tiny": {}}


def near_vertex_clouds(tokens, n=64, seed=0):
    """Point clouds whose first points sit on the tokens' endpoints (bin centres): the lookup
    then matches something at every z and x."""
    g, t = clouds(1, n, seed)
    q = tokens[0, 1:-1][: (tokens.size(1) - 2) // 3 * 3].reshape(-1, 3)
    xyz = ((q[:, [2, 0, 1]].double() + 0.5) / 1024 * 2 - 1).float()
    t[0, : len(xyz), :3] = xyz[:n]
    return g, t


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("upsample", ["linear", "repeat"])
def test_no_future_leak_at_any_group_offset(upsample, variant):
    torch.manual_seed(0)
    m = SeamCrafter(tiny(upsample=upsample, **VARIANTS[variant])).double().eval()
    tokens = canonical_tokens(4)  # 26 tokens: t covers every offset mod 6 (and mod 3, 2) 4 times
    g, t = near_vertex_clouds(tokens)
    cond = m.encode(g.double(), t.double())
    pts = m.lookup_points(t.double())
    assert leaky_positions(m, tokens, cond, pts) == []
    # ...and the future does matter: changing token t+1 changes logits at t+1
    other = tokens.clone()
    other[0, 10] = (other[0, 10] + 7) % 1024
    assert not torch.allclose(m.decoder(other, cond, pts)[:, 10], m.decoder(tokens, cond, pts)[:, 10])


def test_leak_probe_catches_a_shortening_without_the_shift(monkeypatch):
    """The probe above must fail for a hourglass that pools groups without shifting first."""

    def unshifted(self, x):
        B, T, d = x.shape
        n = -(-T // self.k)
        x = torch.nn.functional.pad(x, (0, 0, 0, n * self.k - T))
        return self.pool(x.reshape(B, n, self.k, d))

    torch.manual_seed(0)
    m = SeamCrafter(tiny()).double().eval()
    tokens = canonical_tokens(2)
    g, t = clouds(1)
    cond = m.encode(g.double(), t.double())
    monkeypatch.setattr(Shorten, "forward", unshifted)
    assert len(leaky_positions(m, tokens, cond, m.lookup_points(t.double()))) > 0


def test_shortening_groups_one_vertex_and_one_segment():
    """Level-1 group j holds positions 3j-2..3j (vertex j-1), level-2 group i holds level-1 tokens
    2i-1..2i (segment i-1): perturb one position, see which groups change."""
    torch.manual_seed(0)
    for k, T in [(3, 14), (2, 9)]:
        sh = Shorten(4, k).double()
        x = torch.randn(1, T, 4, dtype=torch.float64)
        base = sh(x)
        assert base.shape == (1, -(-T // k), 4)
        for p in range(T):
            y = x.clone()
            y[0, p] += 1.0
            changed = ((sh(y) - base).abs().amax(-1)[0] > 0).nonzero().flatten().tolist()
            j = -(-p // k)  # ceil(p / k); the last position feeds a group no position needs
            assert changed == ([j] if j < base.size(1) else [])


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("upsample", ["linear", "repeat"])
def test_step_by_step_equals_full_forward(upsample, variant):
    torch.manual_seed(0)
    m = SeamCrafter(tiny(upsample=upsample, **VARIANTS[variant])).double().eval()
    tokens = torch.randint(0, 1024, (2, 23))  # 23: ends mid-group at every level
    tokens[:, 0] = m.cfg.bos
    g, t = near_vertex_clouds(tokens[:1])
    g, t = g.repeat(2, 1, 1), t.repeat(2, 1, 1)
    cond = m.encode(g.double(), t.double())
    pts = m.lookup_points(t.double())
    full = m.decoder(tokens, cond, pts)
    state = m.decoder.init_state(cond, 30, pts)
    steps = torch.stack([m.decoder.step(tokens[:, i], state) for i in range(tokens.size(1))], dim=1)
    torch.testing.assert_close(steps, full, atol=1e-9, rtol=0)


def reference_greedy(model, g, t, max_tokens):
    """Greedy decoding by full recomputation (no cache): the slow, obviously right version."""
    cfg = model.cfg
    grammar = SeamGrammar(1, cfg.bins, max_tokens, 0, "cpu")
    cond = model.encode(g, t)
    pts = model.lookup_points(t)
    seq, logits = [cfg.bos], []
    for p in range(1, max_tokens):
        out = model.decoder(torch.tensor([seq]), cond, pts)[:, -1].float()
        logits.append(out)
        nxt = out.masked_fill(~grammar.allowed(p), float("-inf")).argmax(-1)
        grammar.advance(nxt, p)
        seq.append(int(nxt))
        if seq[-1] == cfg.eos:
            break
    return np.array(seq), torch.stack(logits, dim=1)


def test_cached_greedy_generation_equals_full_recomputation():
    torch.manual_seed(0)
    m = SeamCrafter(tiny()).eval()
    g, t = clouds(1)
    seqs, raw = m.generate(g, t, max_tokens=50, temperature=0.0, return_logits=True)
    want, want_logits = reference_greedy(m, g, t, 50)
    assert len(want) >= 14  # long enough to cross several vertex and segment groups
    assert np.array_equal(seqs[0], want)
    torch.testing.assert_close(raw[:, : want_logits.size(1)], want_logits, atol=1e-4, rtol=1e-4)


# ----------------------------------------------------------------------------------------------
# generation and its grammar
# ----------------------------------------------------------------------------------------------


def assert_canonical(seq: np.ndarray, max_tokens: int):
    """seq is BOS, whole segments in the tokenizer's canonical order, EOS; within the cap."""
    assert seq[0] == 1024 and seq[-1] == 1025 and len(seq) <= max_tokens and (len(seq) - 2) % 6 == 0
    body = seq[1:-1].reshape(-1, 2, 3)
    assert (body < 1024).all()
    keys = [tuple(s.reshape(-1)) for s in body]
    for s in body:
        assert tuple(s[1]) > tuple(s[0])  # lexicographic (y, z, x)
    assert keys == sorted(set(keys))  # strictly increasing (a, b): sorted, no duplicates


@pytest.mark.parametrize("top_p", [1.0, 0.9])
def test_sampled_sequences_are_valid_and_canonical(top_p):
    torch.manual_seed(0)
    m = SeamCrafter(tiny()).eval()
    g, t = clouds(2)
    seqs = m.generate(g, t, max_tokens=80, temperature=1.0, top_p=top_p, num_samples=3,
                      generator=torch.Generator().manual_seed(0))
    assert len(seqs) == 6
    tok = pytest.importorskip("seamcrafter.tokenizer")
    for s in seqs:
        assert_canonical(s, 80)
        segs = tok.decode_tokens(s)
        # canonical form is a fixed point of the tokenizer: decode -> encode gives s back
        assert np.array_equal(tok.encode_segments(segs), s)


def test_batched_generation_equals_one_at_a_time():
    """Rows of a batch are independent: two meshes x 3 greedy candidates give each mesh's own
    greedy sequence, even though rows finish at different steps (finished rows keep stepping)."""
    torch.manual_seed(0)
    m = SeamCrafter(tiny()).eval()
    g, t = clouds(2)
    both = m.generate(g, t, max_tokens=62, temperature=0.0, num_samples=3)
    for i in range(2):
        alone = m.generate(g[i : i + 1], t[i : i + 1], max_tokens=62, temperature=0.0)[0]
        for j in range(3):
            assert np.array_equal(both[3 * i + j], alone)


def test_bf16_autocast_forward_backward_generate():
    """The CUDA training path (bf16 autocast) exercised on CPU: dtypes mix without errors and
    the cached logits still follow the full forward."""
    torch.manual_seed(0)
    m = SeamCrafter(tiny())
    g, t = clouds(2)
    tokens = canonical_tokens(4).repeat(2, 1)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        logits = m(tokens, g, t)
        assert logits.dtype == torch.bfloat16
        loss(logits, tokens, m.cfg.pad).backward()
        seqs, raw = m.generate(g[:1], t[:1], max_tokens=32, temperature=0.0, return_logits=True)
        full = m.decoder(torch.tensor(seqs[0][None], dtype=torch.long), m.encode(g[:1], t[:1]), m.lookup_points(t[:1]))
    assert all(p.grad is not None for p in m.decoder.parameters())
    # cache and recomputation agree to bf16's rounding (a few parts in a thousand of the logits)
    scale = full.float().abs().max().item()
    assert (full[:, : raw.size(1)].float() - raw).abs().max().item() < 0.02 * scale


def test_generation_is_seeded():
    torch.manual_seed(0)
    m = SeamCrafter(tiny()).eval()
    g, t = clouds(1)
    run = lambda seed: m.generate(g, t, max_tokens=40, generator=torch.Generator().manual_seed(seed))
    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a[0], b[0])
    assert not np.array_equal(a[0], c[0])


def test_sample_next_nucleus_and_greedy():
    logits = torch.tensor([[0.5, 0.3, 0.15, 0.05]]).log().repeat(4000, 1)
    assert sample_next(logits[:3], 0.0, 1.0).tolist() == [0, 0, 0]
    got = sample_next(logits, 1.0, 0.7, torch.Generator().manual_seed(0))
    # top_p 0.7 keeps {0: 0.5, 1: 0.3} (0.5 < 0.7, then 0.8 >= 0.7), renormalised to 5/8, 3/8
    assert set(got.tolist()) == {0, 1}
    assert abs((got == 0).float().mean().item() - 5 / 8) < 0.03
    # a forbidden (-inf) token is never drawn, at any temperature
    masked = logits.clone()
    masked[:, 0] = float("-inf")
    assert 0 not in sample_next(masked, 2.0, 1.0, torch.Generator().manual_seed(1)).tolist()


def test_generate_respects_min_segments_and_limits():
    torch.manual_seed(0)
    m = SeamCrafter(tiny()).eval()
    g, t = clouds(1)
    seqs = m.generate(g, t, max_tokens=14, min_segments=2, num_samples=4,
                      generator=torch.Generator().manual_seed(0))
    assert all(len(s) == 14 for s in seqs)  # exactly 2 segments: at least 2, and no room for 3
    with pytest.raises(ValueError, match="max_len"):
        m.generate(g, t, max_tokens=m.cfg.decoder.max_len + 1)
    with pytest.raises(ValueError, match="no room"):
        m.generate(g, t, max_tokens=10, min_segments=2)


def drive(grammar, tokens):
    for p, tk in enumerate(tokens[1:], start=1):
        assert grammar.allowed(p)[0, tk], f"token {tk} at {p} refused"
        grammar.advance(torch.tensor([tk]), p)


def allowed_coords(grammar, p):
    mask = grammar.allowed(p)[0]
    ids = mask.nonzero().flatten().tolist()
    return ids


def test_grammar_hand_cases():
    B, MAXC = 1024, 1023
    # EOS only at a segment boundary; never at p = 1 with min_segments = 1; forced at the cap
    gr = SeamGrammar(1, B, max_tokens=14, min_segments=1, device="cpu")
    assert 1025 not in allowed_coords(gr, 1)
    drive(gr, [1024, 5, 5, 5, 5, 5, 9])
    ids = allowed_coords(gr, 7)
    assert 1025 in ids and ids[0] == 5 and 1024 not in ids and 1026 not in ids  # next a >= (5,5,5)
    gr.advance(torch.tensor([5]), 7)
    assert allowed_coords(gr, 8)[0] == 5  # still tight on y: z >= 5
    gr.advance(torch.tensor([5]), 8)
    assert allowed_coords(gr, 9)[0] == 5  # a == a_prev allowed (b_prev is not MAX)
    gr.advance(torch.tensor([5]), 9)
    # a == a_prev -> b > b_prev = (5,5,9): y >= 5, then z >= 5, then x >= 10
    assert allowed_coords(gr, 10)[0] == 5
    gr.advance(torch.tensor([5]), 10)
    gr.advance(torch.tensor([5]), 11)
    assert allowed_coords(gr, 12)[0] == 10
    gr.advance(torch.tensor([10]), 12)
    assert allowed_coords(gr, 13) == [1025]  # 14-token cap: 2 segments, EOS forced
    # within a segment b > a: a = (7, 1023, 1023) -> b_y >= 8
    gr = SeamGrammar(1, B, max_tokens=100, min_segments=0, device="cpu")
    drive(gr, [1024, 7, MAXC, MAXC])
    assert allowed_coords(gr, 4)[0] == 8
    # the largest first endpoint (MAX) is never offered: after y = z = 1023, x <= 1022
    gr = SeamGrammar(1, B, max_tokens=100, min_segments=0, device="cpu")
    drive(gr, [1024, MAXC, MAXC])
    assert allowed_coords(gr, 3)[-1] == MAXC - 1
    # after a segment ending at MAX, the next first endpoint must be strictly larger
    gr = SeamGrammar(1, B, max_tokens=100, min_segments=1, device="cpu")
    drive(gr, [1024, MAXC, MAXC, MAXC - 1, MAXC, MAXC, MAXC])
    assert allowed_coords(gr, 7) == [1025]  # no segment can follow: EOS forced
    # finished rows only take PAD
    gr.advance(torch.tensor([1025]), 7)
    assert allowed_coords(gr, 8) == [1026]


def test_grammar_never_dead_ends_on_extreme_choices():
    """Walk the grammar always taking the smallest or largest allowed coordinate (the boundary
    cases of every interval) and check the result is canonical."""
    rng = np.random.default_rng(0)
    for _trial in range(40):
        max_tokens = 2 + 6 * 12
        gr = SeamGrammar(1, 1024, max_tokens, 0, "cpu")
        seq = [1024]
        for p in range(1, max_tokens):
            ids = allowed_coords(gr, p)
            assert ids, f"dead end at {p}: {seq}"
            coords = [i for i in ids if i < 1024]
            if not coords or (1025 in ids and rng.random() < 0.05):
                nxt = ids[-1] if 1025 in ids else ids[0]
            else:
                nxt = coords[0] if rng.random() < 0.5 else coords[-1]
            gr.advance(torch.tensor([nxt]), p)
            seq.append(nxt)
            if nxt == 1025:
                break
        assert_canonical(np.array(seq), max_tokens)


# ----------------------------------------------------------------------------------------------
# loss, freezing, size
# ----------------------------------------------------------------------------------------------


def test_loss_hand_case_ignores_pad():
    V, pad = 5, 4
    logits = torch.zeros(1, 4, V)
    logits[0, 0, 2] = 1.0  # predicts token 1 (= 2): p = e / (e + 4)
    tokens = torch.tensor([[0, 2, 3, pad]])
    want = (-np.log(np.e / (np.e + 4)) + np.log(5)) / 2  # targets 2 and 3; the PAD target ignored
    assert loss(logits, tokens, pad).item() == pytest.approx(want, rel=1e-6)


def test_sequence_logprobs_agree_with_loss():
    torch.manual_seed(0)
    logits = torch.randn(3, 8, 7)
    tokens = torch.randint(0, 6, (3, 8))
    tokens[1, 5:] = 6  # PAD = 6
    lp = sequence_logprobs(logits, tokens, pad=6)
    n_targets = (tokens[:, 1:] != 6).sum()
    assert lp.shape == (3,)
    assert (-lp.sum() / n_targets).item() == pytest.approx(loss(logits, tokens, 6).item(), rel=1e-6)
    # row 1's padded tail does not count: changing its logits leaves its log-prob alone
    other = logits.clone()
    other[1, 5:] += 5.0
    assert sequence_logprobs(other, tokens, 6)[1].item() == pytest.approx(lp[1].item(), rel=1e-6)


def test_freeze_geometry_encoder():
    torch.manual_seed(0)
    cfg = tiny()
    cfg.freeze_geometry_encoder = True
    m = SeamCrafter(cfg).train()
    assert not m.geometry_encoder.training and m.topology_encoder.training
    assert all(not p.requires_grad for p in m.geometry_encoder.parameters())
    in_groups = {id(p) for grp in m.param_groups(0.1) for p in grp["params"]}
    assert not in_groups & {id(p) for p in m.geometry_encoder.parameters()}
    assert in_groups == {id(p) for p in m.parameters() if p.requires_grad}
    before = {k: v.clone() for k, v in m.geometry_encoder.state_dict().items()}
    opt = torch.optim.AdamW(m.param_groups(0.1), lr=1e-2)
    g, t = clouds(2)
    tokens = canonical_tokens(3)
    loss(m(tokens.repeat(2, 1), g, t), tokens.repeat(2, 1), cfg.pad).backward()
    assert all(p.grad is None for p in m.geometry_encoder.parameters())
    assert all(p.grad is not None for p in m.topology_encoder.parameters())
    opt.step()
    after = m.geometry_encoder.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)
    assert m.num_params(trainable_only=True) == m.num_params() - sum(v.numel() for v in before.values())


def hand_param_count(cfg: ModelConfig) -> int:
    """Parameters of SeamCrafter written out from the architecture (see vecset.py / hourglass.py)."""
    e, dec = cfg.encoder, cfg.decoder
    ln = lambda d: 2 * d
    mlp = lambda d, r: d * r * d + r * d + r * d * d + d
    attn = lambda d: 4 * d * d + 4 * d  # q, k, v, out projections with biases
    de = e.d_model
    fourier = 3 * (1 + 2 * e.n_freqs) + (e.in_features - 3)
    enc_block = ln(de) + attn(de) + ln(de) + mlp(de, e.mlp_ratio)
    encoder = (fourier * de + de) + (enc_block + ln(de)) + e.n_layers * enc_block + ln(de)
    d = dec.d_model
    self_block = ln(d) + attn(d) + ln(d) + mlp(d, dec.mlp_ratio)
    cross_extra = ln(d) + ln(d) + attn(d)  # ln before cross-attention, ln on the condition
    n_cross = sum(-(-depth // dec.cross_every) for depth in dec.depths)
    shorten = sum(k * d * d + d for k in dec.shorten)
    upsample = sum(d * k * d + k * d for k in dec.shorten) if dec.upsample == "linear" else 0
    V = cfg.vocab_size
    head = 0 if dec.tie_head else V * d  # tied: the head is the token table
    coord = 2 * dec.coord_freqs * d  # value features -> d, no bias
    lookup = (ln(d) + 2 * d * d + d * d + d + 3) if dec.lookup else 0  # norm, 2 value maps, proj, 3 gains
    decoder = (V + 9 + dec.max_len) * d + dec.n_layers * self_block + n_cross * cross_extra \
        + shorten + upsample + ln(d) + head + coord + lookup
    cond_proj = 0 if de == d else de * d + d
    return 2 * encoder + (3 if cfg.point_memory else 2) * de + cond_proj + decoder


def test_paper_config_on_meta_device():
    cfg = load_cfg("paper")
    with torch.device("meta"):
        m = SeamCrafter(cfg)
    n = m.num_params()
    print(f"paper config: {n:,} parameters ({m.num_params(trainable_only=True):,} trainable)")
    # by hand: decoder 24 blocks x 12 d^2 = 302M + 6 cross-attentions x 4 d^2 = 25M + embeddings,
    # shortening/upsampling, head ~ 21M; each encoder 9 blocks x 12 d^2 = 113M
    assert 560e6 < n < 590e6
    assert n == hand_param_count(cfg)
    assert sum(isinstance(mod, type(m.decoder.mid.blocks[0].cross)) for mod in m.decoder.modules()) == 6
    assert n - m.num_params(trainable_only=True) == sum(p.numel() for p in m.geometry_encoder.parameters())


def test_hand_count_matches_tiny():
    assert SeamCrafter(tiny()).num_params() == hand_param_count(tiny())
    assert SeamCrafter(tiny(upsample="repeat")).num_params() == hand_param_count(tiny(upsample="repeat"))
    plain = tiny(**PLAIN)
    assert SeamCrafter(plain).num_params() == hand_param_count(plain)
    plain.point_memory = True
    assert SeamCrafter(plain).num_params() == hand_param_count(plain)
