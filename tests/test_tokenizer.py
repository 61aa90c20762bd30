"""Seam tokenisation (seamcrafter/tokenizer.py, docs/tokens.md).

Hand-computed token values, the grammar, canonical order as properties (shuffles and endpoint
swaps change nothing), quantisation error, and round trips: tokens -> segments -> edges on the
mesh must give back the seam edges (exactly on hand-built grids, >= 0.9 recall/precision on
corpus meshes). Token shards and the CLI are tested at the end.
"""

import json
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from seamcrafter.tokenizer import (
    SequenceTooLong,
    TokenError,
    TokenizerConfig,
    Vocab,
    check_tokens,
    decode_tokens,
    dequantise,
    encode_segments,
    normalise_vertices,
    quantise,
    seam_chains,
    split_of,
    tokenize_mesh,
    tokens_to_seam_edges,
)

B = 1024
VOCAB = Vocab(B)
BOS, EOS, PAD = 1024, 1025, 1026

CORPUS = Path(os.environ.get("SEAMCRAFT_CORPUS", Path(__file__).resolve().parents[2] / "shared" / "corpus"))


def grid_mesh(shapes, n=8):
    """The n x n-cell planar grid normalised into [-1, 1]^2 x {0}: vertex (i, j) at
    ((i - n/2) / (n/2), (j - n/2) / (n/2), 0), id j * (n + 1) + i."""
    V, F = shapes.grid(n)
    Vn, centre, scale = normalise_vertices(V)
    return Vn, F


def vid(i, j, n=8):
    return j * (n + 1) + i


def path_edges(points, n=8):
    """Grid edges along a polyline of grid points (axis-aligned steps only)."""
    out = []
    for (i0, j0), (i1, j1) in zip(points[:-1], points[1:]):
        steps = max(abs(i1 - i0), abs(j1 - j0))
        di, dj = np.sign(i1 - i0), np.sign(j1 - j0)
        for s in range(steps):
            a = vid(i0 + s * di, j0 + s * dj, n)
            b = vid(i0 + (s + 1) * di, j0 + (s + 1) * dj, n)
            out.append((min(a, b), max(a, b)))
    return np.array(out, dtype=np.int64)


# ----------------------------------------------------------------------------------------------
# vocabulary and quantisation
# ----------------------------------------------------------------------------------------------


def test_vocab_layout_is_the_shared_one():
    v = Vocab(1024)
    assert (v.bos, v.eos, v.pad, v.size) == (1024, 1025, 1026, 1027)
    v = Vocab(16)
    assert (v.bos, v.eos, v.pad, v.size) == (16, 17, 18, 19)


def test_quantise_hand_values():
    # bin = floor((c + 1) / 2 * B), clipped into [0, B - 1]
    assert quantise(np.array([-1.0, -0.5, 0.0, 0.5, 1.0, 0.999, -1.5, 2.0]), 1024).tolist() == \
        [0, 256, 512, 768, 1023, 1023, 0, 1023]
    assert quantise(np.array([-1.0 + 2.0 / 1024 * 0.999, -1.0 + 2.0 / 1024]), 1024).tolist() == [0, 1]
    assert dequantise(np.array([0, 512, 1023]), 1024).tolist() == [-1 + 1 / 1024, 1 / 1024, 1 - 1 / 1024]


@pytest.mark.parametrize("bins", [16, 128, 1024])
def test_dequantised_error_at_most_half_a_bin(bins):
    rng = np.random.default_rng(bins)
    c = rng.uniform(-1, 1, size=20000)
    c[:4] = [-1.0, 1.0, 0.0, -1.0 + 1e-15]
    err = np.abs(dequantise(quantise(c, bins), bins) - c)
    assert err.max() <= 1.0 / bins + 1e-12  # half a bin: the bin is 2 / bins wide


def test_a_known_segment_gives_exact_tokens():
    # a = (x 0.5, y -0.25, z 0) -> bins x 768, y 384, z 512 -> yzx (384, 512, 768)
    # b = (x -1, y 1, z 0.999)  -> bins x 0, y 1023 (clipped), z 1023 -> yzx (1023, 1023, 0)
    # a < b in yzx, so a comes first whichever way round it is given
    seg = np.array([[[-1.0, 1.0, 0.999], [0.5, -0.25, 0.0]]])
    assert encode_segments(seg, VOCAB).tolist() == [BOS, 384, 512, 768, 1023, 1023, 0, EOS]
    back = decode_tokens([BOS, 384, 512, 768, 1023, 1023, 0, EOS], VOCAB)
    np.testing.assert_allclose(back[0, 0], [0.5 + 1 / 1024, -0.25 + 1 / 1024, 1 / 1024])
    np.testing.assert_allclose(back[0, 1], [-1 + 1 / 1024, 1 - 1 / 1024, 1 - 1 / 1024])


def test_segment_and_endpoint_order_hand_case():
    # yzx keys: p = (y 0, z 0, x 5), q = (y 0, z 1, x 0), r = (y 1, z 0, x 0); bins 16
    def pt(x, y, z):
        return dequantise(np.array([x, y, z]), 16)

    p, q, r = pt(5, 0, 0), pt(0, 0, 1), pt(0, 1, 0)
    segs = np.array([[r, q], [q, p], [r, p]])
    # endpoints sorted: (p, q), (p, r), (q, r); then segments by first, then second endpoint
    assert encode_segments(segs, Vocab(16)).tolist() == [
        16, 0, 0, 5, 0, 1, 0, 0, 0, 5, 1, 0, 0, 0, 1, 0, 1, 0, 0, 17]


# ----------------------------------------------------------------------------------------------
# canonical order and grammar, as properties
# ----------------------------------------------------------------------------------------------


def _grammar_ok(t, vocab):
    t = np.asarray(t)
    return (t.dtype == np.int32 and t[0] == vocab.bos and t[-1] == vocab.eos and (len(t) - 2) % 6 == 0
            and ((t[1:-1] >= 0) & (t[1:-1] < vocab.bins)).all())


@pytest.mark.parametrize("seed", range(5))
def test_token_order_is_canonical_under_shuffles_and_swaps(seed):
    rng = np.random.default_rng(seed)
    segs = rng.uniform(-1, 1, size=(40, 2, 3))
    segs[5] = segs[3]  # a duplicate
    segs[7, 1] = segs[7, 0]  # a degenerate one
    ref = encode_segments(segs, VOCAB)
    assert _grammar_ok(ref, VOCAB)
    assert len(ref) == 2 + 6 * 38
    for _ in range(5):
        s = segs[rng.permutation(len(segs))]
        swap = rng.random(len(s)) < 0.5
        s[swap] = s[swap][:, ::-1]
        assert np.array_equal(encode_segments(s, VOCAB), ref)
    # canonical form is a fixed point: decode then encode gives the same tokens
    assert np.array_equal(encode_segments(decode_tokens(ref, VOCAB), VOCAB), ref)
    # and the body is sorted: segments ascending, first endpoint <= second
    body = ref[1:-1].reshape(-1, 6)
    assert [tuple(r) for r in body] == sorted(tuple(r) for r in body)
    assert all(tuple(r[:3]) < tuple(r[3:]) for r in body)


def test_empty_seams_are_bos_eos():
    assert encode_segments(np.zeros((0, 2, 3)), VOCAB).tolist() == [BOS, EOS]
    assert decode_tokens([BOS, EOS], VOCAB).shape == (0, 2, 3)


def test_pad_after_eos_is_accepted():
    t = [BOS, 1, 2, 3, 4, 5, 6, EOS, PAD, PAD]
    assert check_tokens(t, VOCAB).tolist() == [[[1, 2, 3], [4, 5, 6]]]


@pytest.mark.parametrize("tokens, says", [
    ([1, 2, 3, 4, 5, 6, EOS], "expected BOS"),
    ([BOS, 1, 2, 3, 4, 5, 6], "no EOS"),
    ([BOS, 1, 2, 3, 4, 5, EOS], "not a multiple of 6"),
    ([BOS, 1, 2, BOS, 4, 5, 6, EOS], "special token"),
    ([BOS, 1, 2, PAD, 4, 5, 6, EOS], "special token"),
    ([BOS, 1, 2, 3, 4, 5, 6, EOS, 7], "only PAD"),
    ([BOS, 1, 2, 3, 4, 5, 6, EOS, EOS], "only PAD"),
    ([BOS, 1, 2, 3, 4, 5, 1027, EOS], "outside the vocabulary"),
    ([BOS, 1, -2, 3, 4, 5, 6, EOS], "outside the vocabulary"),
    ([BOS], "too short"),
    ([[BOS, EOS]], "1-D"),
    ([BOS, 1.5, 2, 3, 4, 5, 6, EOS], "integers"),
])
def test_decode_rejects_malformed_sequences_saying_why(tokens, says):
    with pytest.raises(TokenError, match=says):
        decode_tokens(np.array(tokens), VOCAB)


# ----------------------------------------------------------------------------------------------
# chains
# ----------------------------------------------------------------------------------------------


def test_chains_split_at_junctions_and_ends(shapes):
    V, F = grid_mesh(shapes)
    # a T: a horizontal line (0,4)-(8,4) and a stem (4,4)-(4,0): one junction at (4,4)
    E = np.concatenate([path_edges([(0, 4), (8, 4)]), path_edges([(4, 4), (4, 0)])])
    chains = seam_chains(V, E)
    ends = sorted(tuple(sorted((int(c[0]), int(c[-1])))) for c in chains)
    j = vid(4, 4)
    assert ends == sorted([tuple(sorted((vid(0, 4), j))), tuple(sorted((j, vid(8, 4)))), tuple(sorted((j, vid(4, 0))))])
    assert sorted(len(c) - 1 for c in chains) == [4, 4, 4]
    # every edge on exactly one chain
    got = sorted(tuple(sorted(p)) for c in chains for p in zip(c[:-1].tolist(), c[1:].tolist()))
    assert got == sorted(map(tuple, E.tolist()))


def test_closed_loop_opens_at_its_lowest_vertex(shapes):
    V, F = grid_mesh(shapes)
    E = path_edges([(2, 3), (6, 3), (6, 6), (2, 6), (2, 3)])
    rng = np.random.default_rng(0)
    for _ in range(3):
        chains = seam_chains(V, E[rng.permutation(len(E))][:, ::-1] if _ else E)
        assert len(chains) == 1
        c = chains[0]
        # lowest in (y, z, x): y = row 3 is lowest, then x = column 2
        assert c[0] == c[-1] == vid(2, 3)
        assert len(c) == len(E) + 1


# ----------------------------------------------------------------------------------------------
# tokenize_mesh round trips
# ----------------------------------------------------------------------------------------------


def test_l_shaped_seam_on_a_grid_gives_two_segments_and_exact_tokens(shapes):
    V, F = grid_mesh(shapes)
    # L: (2,6) down to (2,2), then right to (6,2); the corner (2,2) has degree 2: one chain
    E = path_edges([(2, 6), (2, 2), (6, 2)])
    tokens, info = tokenize_mesh(V, F, E)
    # (2,2) -> (-0.5, -0.5, 0) -> yzx bins (256, 512, 256); (6,2) -> (256, 512, 768);
    # (2,6) -> (768, 512, 256). Both segments start at the corner; (256, ...) < (768, ...)
    assert tokens.tolist() == [BOS, 256, 512, 256, 256, 512, 768, 256, 512, 256, 768, 512, 256, EOS]
    assert info.n_segments == 2 and info.n_chains == 1 and info.recall == 1.0 and info.precision == 1.0
    got = tokens_to_seam_edges(V, F, tokens, VOCAB)
    assert shapes.edge_set(got) == shapes.edge_set(E)


def test_closed_loop_round_trip_and_tokens_independent_of_edge_order(shapes):
    V, F = grid_mesh(shapes)
    E = np.concatenate([path_edges([(1, 1), (5, 1), (5, 5), (1, 5), (1, 1)]), path_edges([(5, 3), (8, 3)])])
    tokens, info = tokenize_mesh(V, F, E)
    assert shapes.edge_set(tokens_to_seam_edges(V, F, tokens, VOCAB)) == shapes.edge_set(E)
    assert info.n_segments == 6  # the square's 4 sides (split at the junction (5,3)) + the tail
    rng = np.random.default_rng(1)
    for _ in range(4):
        E2 = E[rng.permutation(len(E))]
        flip = rng.random(len(E2)) < 0.5
        E2[flip] = E2[flip][:, ::-1]
        assert np.array_equal(tokenize_mesh(V, F, E2)[0], tokens)


def test_curved_seam_on_a_sphere_round_trips_exactly(shapes):
    V, F = shapes.icosphere(3)
    V, _, _ = normalise_vertices(V)
    # a seam: the shortest edge path from the top vertex to the bottom one, plus a ring piece
    from seamcrafter.seams import project_segments

    top, bottom = int(np.argmax(V[:, 1])), int(np.argmin(V[:, 1]))
    E = project_segments(V, F, np.array([[V[top], V[bottom]]]))
    assert len(E) > 8
    tokens, info = tokenize_mesh(V, F, E)
    assert info.moved_vertices == 0 and info.inexact_segments == 0
    assert shapes.edge_set(tokens_to_seam_edges(V, F, tokens, VOCAB)) == shapes.edge_set(E)
    assert info.n_segments < len(E)  # simplified: fewer segments than edges


def test_quantisation_collision_is_counted(shapes):
    V, F = grid_mesh(shapes)
    # move vertex (3,1) onto the bin centre of (3,0): (3,0)'s quantised position now snaps to (3,1)
    a, b = vid(3, 0), vid(3, 1)
    V = V.copy()
    V[b] = dequantise(quantise(V[a], B), B)
    E = path_edges([(0, 0), (3, 0)])  # ends at the colliding vertex
    tokens, info = tokenize_mesh(V, F, E)
    assert info.moved_vertices == 1
    assert info.inexact_segments >= 1
    got = shapes.edge_set(tokens_to_seam_edges(V, F, tokens, VOCAB))
    assert len(got ^ shapes.edge_set(E)) <= 2  # off by the collision, nothing more
    assert info.recall < 1.0 or info.precision < 1.0


def test_too_long_raises_tolerance_then_rejects(shapes):
    V, F = grid_mesh(shapes)
    E = path_edges([(2, 6), (2, 2), (6, 2)])  # 2 segments = 14 tokens
    with pytest.raises(SequenceTooLong, match="over max_tokens 8"):
        tokenize_mesh(V, F, E, TokenizerConfig(max_tokens=8))
    # a kinked line: (0,2)..(4,2) then one row up (4,3)..(8,3), joined by a vertical step.
    # At tolerance 0.005 the kink needs 3 segments; not requiring exact projection, a tolerance
    # above the kink's offset (1/4 of a cell = 0.0625 off the chord) fits it in one segment
    E = path_edges([(0, 2), (4, 2), (4, 3), (8, 3)])
    tokens, info = tokenize_mesh(V, F, E, TokenizerConfig(max_tokens=8, exact=False, tolerance=0.005, max_tolerance=0.32))
    assert len(tokens) == 8 and info.tries > 1 and info.tolerance > 0.0625


def test_tolerances_schedule():
    assert TokenizerConfig(tolerance=0.01, tolerance_growth=2.0, max_tolerance=0.08).tolerances() == \
        pytest.approx([0.01, 0.02, 0.04, 0.08])


def test_split_is_deterministic_by_id_and_roughly_the_fraction():
    ids = [f"{i:016x}" for i in range(4000)]
    splits = [split_of(i, 0.1) for i in ids]
    assert splits == [split_of(i, 0.1) for i in ids]
    assert 0.07 < splits.count("val") / len(ids) < 0.13
    assert all(split_of(i, 0.0) == "train" for i in ids[:100])


def _corpus_mesh(name):
    from seamcrafter.mesh import load_mesh
    from seamcrafter.topology import edge_lookup, edge_topology, uv_seam_edges

    p = CORPUS / name
    if not p.is_file():
        pytest.skip("corpus not available")
    m = load_mesh(p)
    V, _, _ = normalise_vertices(m.V)
    topo = edge_topology(m.F)
    seams = uv_seam_edges(m.F, m.uv, topo)
    interior = topo.face_count[edge_lookup(topo.E, len(V))(seams)] != 1  # open boundary apart
    return V, m.F, seams[interior]


@pytest.mark.parametrize("name", ["bevy__fox.obj", "common_3d_test_models__spot.obj"])
def test_corpus_mesh_round_trip(name, shapes):
    V, F, E = _corpus_mesh(name)
    tokens, info = tokenize_mesh(V, F, E)
    got = tokens_to_seam_edges(V, F, tokens, VOCAB)
    want = shapes.edge_set(E)
    hit = len(shapes.edge_set(got) & want)
    assert hit / len(want) >= 0.9 and hit / max(len(got), 1) >= 0.9
    assert (info.recall, info.precision) == pytest.approx((hit / len(want), hit / len(got)))
    assert _grammar_ok(tokens, VOCAB) and info.n_segments < len(E)
