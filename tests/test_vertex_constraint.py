"""Vertex-constrained decoding and loss: hand cases, the grammar with vertex sets, the baseline."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from seamcrafter.diagnostics import CopyBaseline
from seamcrafter.model import SeamGrammar
from seamcrafter.tokenizer import Vocab
from seamcrafter.vertex_constraint import VertexSet, target_masks

B = 8  # bins: keys are y*64 + z*8 + x
# four vertices (y, z, x): two share y=1, z=2
Q = np.array([[1, 2, 3], [1, 2, 5], [1, 4, 0], [6, 0, 7]])


def key(y, z, x):
    return (y * B + z) * B + x


def on(mask):
    return np.flatnonzero(mask).tolist()


def test_allowed_values_follow_the_prefix_and_the_interval():
    vs = VertexSet(Q, B)
    assert on(vs.allowed(0, 0)) == [1, 6]  # the y's
    assert on(vs.allowed(1, 1)) == [2, 4]  # z of the vertices with y = 1
    assert on(vs.allowed(2, 1 * B + 2)) == [3, 5]  # x of the vertices at y = 1, z = 2
    assert on(vs.allowed(1, 6)) == [0]
    assert on(vs.allowed(1, 5)) == []  # no vertex has y = 5
    # the grammar's interval: endpoints above (1, 4, 0) leave y = 6 alone
    assert on(vs.allowed(0, 0, lo=key(1, 4, 1))) == [6]
    assert on(vs.allowed(2, 1 * B + 2, lo=key(1, 2, 4))) == [5]
    assert vs.count(key(1, 2, 4), key(1, 4, 0)) == 2 and vs.max_key == key(6, 0, 7)


def test_target_masks_by_hand():
    voc = Vocab(B)
    vs = VertexSet(Q, B)
    toks = np.array([voc.bos, 1, 2, 3, 1, 4, 0, 1, 2, 5, 6, 0, 7, voc.eos, voc.pad])
    m = target_masks(toks, vs, voc)
    want = {0: [1, 6, voc.eos], 1: [2, 4], 2: [3, 5], 3: [1, 6], 4: [2, 4], 5: [0], 6: [1, 6, voc.eos],
            7: [2, 4], 8: [3, 5], 9: [1, 6], 10: [0], 11: [7], 12: [1, 6, voc.eos]}
    for t, allowed in want.items():
        assert on(m[t]) == allowed, t
    assert m[13].all() and m[14].all()  # next targets PAD / past the end: nothing masked
    # property: every real target is allowed, so the constrained loss is finite
    assert m[np.arange(13), toks[1:14]].all()


def _sample_rows(vs_list, max_tokens, seed, min_segments=0):
    """Random (uniform over allowed) decoding under SeamGrammar with vertex sets."""
    n = len(vs_list)
    g = SeamGrammar(n, B, max_tokens, min_segments, "cpu", vertex_sets=vs_list)
    gen = torch.Generator().manual_seed(seed)
    out = [torch.full((n,), B)]
    for t in range(max_tokens - 1):
        mask = g.allowed(t + 1)
        assert mask.any(dim=1).all(), "dead end"
        tok = torch.multinomial(mask.float(), 1, generator=gen)[:, 0]
        g.advance(tok, t + 1)
        out.append(tok)
        if g.done.all():
            break
    return torch.stack(out, 1).numpy()


@pytest.mark.parametrize("seed", range(8))
def test_vertex_constrained_grammar_never_dead_ends_and_every_endpoint_is_a_vertex(seed):
    rng = np.random.default_rng(seed)
    sets = [Q, Q[:1], Q[[0, 3]], rng.integers(0, B, (12, 3)), np.array([[7, 7, 7], [7, 7, 6]])]
    vs = [VertexSet(q, B) for q in sets]
    keys = [set(map(tuple, np.unique(q, axis=0).tolist())) for q in sets]
    seqs = _sample_rows(vs, max_tokens=80, seed=seed)
    for r, s in enumerate(seqs):
        body = s[1:]
        end = np.flatnonzero(body == B + 1)
        coords = body[: end[0]] if len(end) else body[body < B]
        seg = coords.reshape(-1, 2, 3)
        assert all(tuple(e) in keys[r] for e in seg.reshape(-1, 3).tolist())
        k = (seg[..., 0] * B + seg[..., 1]) * B + seg[..., 2]
        assert (k[:, 1] > k[:, 0]).all()  # b > a within a segment
        flat = k[:, 0] * B**3 + k[:, 1]
        assert (np.diff(flat) > 0).all()  # segments strictly increasing
        if len(sets[r]) == 1:
            assert len(seg) == 0  # one vertex: no segment possible, EOS at once


def test_constrained_baseline_renormalises_over_the_allowed_set():
    voc = Vocab(B)
    vs = VertexSet(Q, B)
    toks = np.array([voc.bos, 1, 2, 3, 1, 4, 0, 1, 2, 5, 6, 0, 7, voc.eos])
    base = CopyBaseline(bins=B).fit([toks, toks[[0, 1, 2, 3, 6, 5, 4, 13]]])
    full, slot = base.target_nll(toks, toks)
    masked, slot2 = base.target_nll(toks, toks, target_masks(toks, vs, voc))
    assert np.array_equal(slot, slot2)
    assert (masked <= full + 1e-12).all() and (masked < full - 1e-3).any()
    # an x with only one vertex at its (y, z) is certain under the mask
    assert masked[10] == pytest.approx(0.0, abs=1e-9)  # target 11: x = 7 at (6, 0)


def test_constrained_sampling_keeps_the_models_stop_probability():
    # at a boundary EOS keeps its own probability and the allowed coordinates share the rest in
    # the model's proportions; mid-segment the allowed tokens are simply renormalised
    from seamcrafter.model import keep_stop_mass

    b, eos = 4, 5
    logits = torch.tensor([[0.0, 1.0, 2.0, 3.0, 0.0, 0.5, 0.0], [0.0, 1.0, 2.0, 3.0, 0.0, 0.5, 0.0]])
    allowed = torch.tensor([[True, False, True, False, False, True, False],
                            [True, True, False, False, False, False, False]])
    p = keep_stop_mass(logits, allowed, b, eos).exp()
    raw = torch.softmax(logits, -1)
    assert p[0, eos] == pytest.approx(float(raw[0, eos]), rel=1e-6)
    rest = 1 - float(raw[0, eos])
    share = float(raw[0, 0] / (raw[0, 0] + raw[0, 2]))
    assert p[0, 0] == pytest.approx(rest * share, rel=1e-6) and p[0, 2] == pytest.approx(rest * (1 - share), rel=1e-6)
    assert p[1, 0] == pytest.approx(float(raw[1, 0] / (raw[1, 0] + raw[1, 1])), rel=1e-6)
    assert torch.allclose(p.sum(-1), torch.ones(2)) and (p[~allowed] == 0).all()
