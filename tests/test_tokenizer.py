"""Seam tokenisation (seamcrafter/tokenizer.py, docs/tokens.md).

Hand-computed token values, the grammar, canonical order as properties (shuffles and endpoint
swaps change nothing), quantisation error, and round trips: tokens -> segments -> edges on the
mesh must give back the seam edges (exactly on hand-built grids, >= 0.9 recall/precision on
corpus meshes). Token shards and the CLI are tested at the end.
"""

import itertools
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
    ((i - n/2) / (n/2), (j - n/2) / (n/2), 0), id j * (n + 1) + i. Never jittered by the ULP
    audit (``exact_grid``): these are hand-computed cases whose inputs are exact on every machine
    and whose answers sit on exact ties (bin boundaries, equal y) by design."""
    V, F = shapes.exact_grid(n)
    Vn, _, _ = normalise_vertices(V)
    return Vn, F


def vid(i, j, n=8):
    return j * (n + 1) + i


def path_edges(points, n=8):
    """Grid edges along a polyline of grid points (axis-aligned steps only)."""
    out = []
    for (i0, j0), (i1, j1) in itertools.pairwise(points):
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
    V, _ = grid_mesh(shapes)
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
    V, _ = grid_mesh(shapes)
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


def test_quantisation_collision_is_nudged_to_a_bin_that_snaps_home(shapes):
    V, F = grid_mesh(shapes)
    # move vertex (3,1) onto the bin centre of (3,0): (3,0)'s quantised position now snaps to (3,1)
    a, b = vid(3, 0), vid(3, 1)
    V = V.copy()
    V[b] = dequantise(quantise(V[a], B), B)
    E = path_edges([(0, 0), (3, 0)])  # ends at the colliding vertex
    tokens, info = tokenize_mesh(V, F, E)
    assert info.moved_vertices == 1 and info.lost_vertices == 0 and info.inexact_segments == 0
    # the end is written one or two bins off its plain quantisation, and decodes onto (3,0) again
    plain = quantise(V[a], B)[[1, 2, 0]]
    ends = tokens[1:-1].reshape(2, 3)
    written = next(e for e in ends if not np.array_equal(e, quantise(V[vid(0, 0)], B)[[1, 2, 0]]))
    assert 1 <= np.abs(written - plain).max() <= 2
    assert shapes.edge_set(tokens_to_seam_edges(V, F, tokens, VOCAB)) == shapes.edge_set(E)


def test_unrepresentable_vertices_are_counted(shapes):
    V, F = grid_mesh(shapes)
    # squeeze the 3 x 3 block around (4,4) into a 1e-4 patch: no bin centre lies nearer to
    # (4,4) (or its row neighbours) than to the others, whatever bin is chosen
    V = V.copy()
    block = [vid(i, j) for i in (3, 4, 5) for j in (3, 4, 5)]
    c = V[vid(4, 4)].copy()
    V[block] = c + (V[block] - c) * 4e-4
    E = path_edges([(0, 4), (8, 4)])
    tokens, info = tokenize_mesh(V, F, E)
    assert info.lost_vertices >= 1 and info.moved_vertices >= info.lost_vertices
    assert info.inexact_segments >= 1 and info.recall < 1.0
    got = shapes.edge_set(tokens_to_seam_edges(V, F, tokens, VOCAB))
    assert len(got & shapes.edge_set(E)) >= len(E) - 4  # only the edges inside the patch are lost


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


# ----------------------------------------------------------------------------------------------
# token shards and the CLI
# ----------------------------------------------------------------------------------------------


def _l_grid_uv(shapes, n=8):
    """The n x n grid with its xy layout, the cells x < 2, y >= 2 moved away in UV: an L-shaped
    interior seam (0,2)-(2,2)-(2,8) whose two ends lie on the open boundary."""
    V, F = shapes.grid(n)
    uv = shapes.xy_uv(V, F)
    c = V[F].mean(axis=1)
    moved = (c[:, 0] < 2) & (c[:, 1] > 2)
    uv[moved, :, 0] += 20.0
    return V, F, uv


@pytest.fixture(scope="module")
def curated(tmp_path_factory):
    """A curated folder of three hand-built meshes: the L grid, the cube's cross net (7 seams
    meeting at junctions), and a cylinder cut along one line."""
    import conftest as c

    from seamcrafter.curate import curate

    shapes = SimpleNamespace(**{k: getattr(c, k) for k in ("grid", "xy_uv", "cube", "cube_cross_net", "cylinder", "write_obj")})
    d = tmp_path_factory.mktemp("tok")
    src = d / "meshes"
    V, F, uv = _l_grid_uv(shapes)
    shapes.write_obj(src / "lgrid.obj", V, F, uv)
    V, F, names = shapes.cube()
    shapes.write_obj(src / "cube.obj", V * 3.0 - 1.0, F, shapes.cube_cross_net(V, F, names))
    V, F, _ = shapes.cylinder(16, 4)
    ang = np.arctan2(V[:, 1], V[:, 0]) % (2 * np.pi)
    uv = np.stack([ang[F], V[F][:, :, 2]], axis=2)
    wrap = uv[:, :, 0].max(axis=1) - uv[:, :, 0].min(axis=1) > np.pi
    uv[wrap, :, 0] = np.where(uv[wrap, :, 0] < np.pi, uv[wrap, :, 0] + 2 * np.pi, uv[wrap, :, 0])
    shapes.write_obj(src / "tube.obj", V, F, uv)
    out = d / "curated"
    curate([str(src)], out)
    return SimpleNamespace(dir=out, src=src)


def _interior_seams(path):
    from seamcrafter.mesh import load_mesh
    from seamcrafter.topology import edge_lookup, edge_topology, uv_seam_edges

    m = load_mesh(path)
    topo = edge_topology(m.F)
    s = uv_seam_edges(m.F, m.uv, topo)
    return m, s[topo.face_count[edge_lookup(topo.E, m.n_vertices)(s)] != 1]


def _rows(folder):
    from seamcrafter.tokenizer import iter_tokens

    return {r.id: r for r in iter_tokens(folder)}


def test_tokenize_cli_writes_rows_that_decode_to_the_artist_seams(cli, curated, tmp_path, shapes):
    from seamcrafter.curate import iter_curated

    out = tmp_path / "tokens"
    result = cli("tokenize", curated.dir, "-o", out, "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["counts"]["rows"] == 3 and summary["counts"]["rejected"] == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["vocab"] == {"bins": 1024, "bos": 1024, "eos": 1025, "pad": 1026, "size": 1027, "order": "yzx",
                                 "range": [-1.0, 1.0], "tokens_per_segment": 6}
    assert manifest["cfg"]["max_tokens"] == 8192 and manifest["tokens"]["max"] <= 8192
    rows = _rows(out)
    for m in iter_curated(curated.dir):
        r = rows[m.id]
        assert r.source == m.source and r.split == split_of(m.id, 0.05)
        assert np.array_equal(r.V, m.V) and np.array_equal(r.F, m.F) and np.array_equal(r.seam_edges, m.seam_edges)
        assert r.tokens.dtype == np.int32 and len(r.tokens) == 2 + 6 * r.n_segments
        got = tokens_to_seam_edges(r.V, r.F, r.tokens, VOCAB)
        assert shapes.edge_set(got) == shapes.edge_set(m.seam_edges), m.source
        assert r.info["recall"] == 1.0 and r.info["precision"] == 1.0
    by_name = {Path(r.source).name: r for r in rows.values()}
    assert by_name["lgrid.obj"].n_segments == 2 and by_name["tube.obj"].n_segments == 1
    assert by_name["cube.obj"].n_segments == 7  # 7 seam edges, each its own chain between junctions
    # iter_tokens filters by split and can skip the meshes
    from seamcrafter.tokenizer import iter_tokens

    assert sorted(r.id for r in iter_tokens(out, split="train")) == sorted(i for i, r in rows.items() if r.split == "train")
    light = list(iter_tokens(out, with_mesh=False))
    assert len(light) == 3 and all(len(r.V) == 0 and len(r.tokens) for r in light)


def _contents(folder):
    """Every row as comparable plain data (all but the timing)."""
    return {r.id: (r.source, r.split, r.tokens.tobytes(), r.V.tobytes(), r.F.tobytes(), r.seam_edges.tobytes(),
                   r.centre.tobytes(), r.scale, json.dumps({k: v for k, v in r.info.items() if k != "seconds"}))
            for r in _rows(folder).values()}


def test_tokenize_resumes_and_recomputes_a_lost_chunk_identically(cli, curated, tmp_path):
    out = tmp_path / "tokens"
    assert cli("tokenize", curated.dir, "-o", out, "--chunk-size", "1", "--workers", "2").exit_code == 0
    files = sorted(out.glob("tokens-*.parquet"))
    assert len(files) == 3
    before = _contents(out)
    again = cli("tokenize", curated.dir, "-o", out, "--chunk-size", "1", "--json")
    assert again.exit_code == 0, again.output
    assert json.loads(again.stdout)["run"]["chunks_resumed"] == 3
    files[1].unlink()
    (out / ".tokens-00001-dead.parquet.x.part").write_bytes(b"junk")  # a killed run's temp file
    assert cli("tokenize", curated.dir, "-o", out, "--chunk-size", "1").exit_code == 0
    assert sorted(p.name for p in out.glob("tokens-*.parquet")) == [p.name for p in files]
    assert _contents(out) == before
    assert not list(out.glob(".*.part"))


def test_validation_split_is_by_mesh_id(cli, curated, tmp_path):
    out = tmp_path / "tokens"
    assert cli("tokenize", curated.dir, "-o", out, "--val-fraction", "0.5").exit_code == 0
    rows = _rows(out)
    assert {r.split for r in rows.values()} <= {"train", "val"}
    assert all(r.split == split_of(r.id, 0.5) for r in rows.values())
    m = json.loads((out / "manifest.json").read_text())
    assert m["counts"]["train"] + m["counts"]["val"] == 3 and m["val_fraction"] == 0.5


def test_too_long_meshes_are_rejected_with_the_reason(cli, curated, tmp_path):
    out = tmp_path / "tokens"
    result = cli("tokenize", curated.dir, "-o", out, "--max-tokens", "8")
    assert result.exit_code == 0, result.output
    import csv

    with open(out / "rejected.csv", newline="") as fh:
        rej = {Path(r["source"]).name: r for r in csv.DictReader(fh)}
    assert set(rej) == {"lgrid.obj", "cube.obj"}  # the tube's straight cut is one segment: 8 tokens
    assert rej["cube.obj"]["reason"] == "too_long" and "over max_tokens 8" in rej["cube.obj"]["detail"]
    assert "rejected" in result.output and "too_long" in result.output


def test_decode_folder_writes_seams_files_for_the_source_meshes(cli, curated, tmp_path, shapes):
    from seamcrafter.seams import read_seams, seam_edges_for_mesh

    tokens, seams_dir = tmp_path / "tokens", tmp_path / "seams"
    assert cli("tokenize", curated.dir, "-o", tokens).exit_code == 0
    result = cli("tokenize", "--decode", tokens, "-o", seams_dir)
    assert result.exit_code == 0, result.output
    index = [json.loads(line) for line in (seams_dir / "index.jsonl").read_text().splitlines()]
    assert len(index) == 3 and all(r["onto"] == "source" for r in index)
    for r in index:
        mesh, want = _interior_seams(r["source"])
        s = read_seams(seams_dir / r["file"])
        assert shapes.edge_set(seam_edges_for_mesh(s, mesh, r["file"])) == shapes.edge_set(want)
        # segments are stored in the source mesh's own coordinates
        assert np.abs(s.segments).max() <= np.abs(mesh.V).max() + 0.01


@pytest.mark.parametrize("fmt", ["json", "txt", "npy"])
def test_decode_one_sequence_file_onto_a_mesh(cli, curated, tmp_path, shapes, fmt):
    from seamcrafter.seams import read_seams, seam_edges_for_mesh

    tokens = tmp_path / "tokens"
    assert cli("tokenize", curated.dir, "-o", tokens).exit_code == 0
    row = next(r for r in _rows(tokens).values() if Path(r.source).name == "cube.obj")
    seq = tmp_path / f"seq.{fmt}"
    if fmt == "json":
        seq.write_text(json.dumps({"tokens": row.tokens.tolist()}))
    elif fmt == "txt":
        seq.write_text(" ".join(map(str, row.tokens.tolist())) + "\n")
    else:
        np.save(seq, row.tokens)
    out = tmp_path / "cube.seams.json"
    result = cli("tokenize", "--decode", seq, "--mesh", row.source, "-o", out)
    assert result.exit_code == 0, result.output
    mesh, want = _interior_seams(row.source)
    assert shapes.edge_set(seam_edges_for_mesh(read_seams(out), mesh, out)) == shapes.edge_set(want)


def _one_line_error(result, name, code=1):
    assert result.exit_code == code, result.output
    assert "Traceback" not in result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and name in lines[0], result.output
    return lines[0]


def test_cli_errors_are_one_line_and_write_nothing(cli, curated, tmp_path):
    out = tmp_path / "out"
    line = _one_line_error(cli("tokenize", tmp_path / "nope", "-o", out), "nope")
    assert "no such curated folder" in line
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "no curated shards" in _one_line_error(cli("tokenize", empty, "-o", out), "empty")
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert "is a file" in _one_line_error(cli("tokenize", f, "-o", out), "file.txt")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "part-0000-of-0001-00000-deadbeef.parquet").write_bytes(b"not parquet")
    assert "Parquet" in _one_line_error(cli("tokenize", bad, "-o", out), "part-0000")
    assert not out.exists()
    # decoding: not a tokens folder, bad sequences, missing --mesh
    assert "no manifest.json" in _one_line_error(cli("tokenize", "--decode", empty, "-o", out), "empty")
    seq = tmp_path / "seq.json"
    seq.write_text(json.dumps([BOS, 1, 2, 3, EOS]))
    mesh = curated.src / "cube.obj"
    assert "multiple of 6" in _one_line_error(cli("tokenize", "--decode", seq, "--mesh", mesh, "-o", out / "s.json"), "seq.json")
    seq.write_text("[1, 2")
    assert "not JSON" in _one_line_error(cli("tokenize", "--decode", seq, "--mesh", mesh, "-o", out / "s.json"), "seq.json")
    assert not out.exists() and not list(tmp_path.rglob("*.part"))
    assert "--mesh" in _one_line_error(cli("tokenize", "--decode", seq, "-o", out), "--mesh", code=2)
    assert "--max-tolerance" in _one_line_error(cli("tokenize", curated.dir, "-o", out, "--tolerance", "0.5"), "tolerance", code=2)
    assert cli("tokenize", curated.dir, "-o", out, "--bins", "1").exit_code == 2


def test_a_folder_holds_one_setting(cli, curated, tmp_path):
    out = tmp_path / "tokens"
    assert cli("tokenize", curated.dir, "-o", out).exit_code == 0
    line = _one_line_error(cli("tokenize", curated.dir, "-o", out, "--bins", "512"), "tokens")
    assert "other settings" in line


def test_a_recurated_row_is_retokenised(cli, curated, tmp_path):
    """Chunk names hash the rows' content: changed curated rows under the same ids are redone."""
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    cur = tmp_path / "curated"
    shutil.copytree(curated.dir, cur)
    out = tmp_path / "tokens"
    assert cli("tokenize", cur, "-o", out, "--chunk-size", "1").exit_code == 0
    before = _contents(out)
    # move every vertex of one curated row a little (same id, same seams)
    part = min(cur.glob("part-*.parquet"))
    t = pq.read_table(part)
    i = t.schema.get_field_index("V")
    V = t.column("V").combine_chunks()
    shifted = pa.ListArray.from_arrays(V.offsets, pa.array(V.values.to_numpy() * np.float32(0.5), type=pa.float32()))
    pq.write_table(t.set_column(i, t.schema.field("V"), shifted), part)
    again = cli("tokenize", cur, "-o", out, "--chunk-size", "1", "--json")
    assert again.exit_code == 0, again.output
    assert json.loads(again.stdout)["run"]["chunks_written"] >= 1
    after = _contents(out)
    assert after.keys() == before.keys() and after != before
    assert len(list(out.glob("tokens-*.parquet"))) == 3


def test_tokenize_mesh_wants_the_normalised_mesh(shapes):
    V, F = shapes.grid(4)  # coordinates 0..4
    with pytest.raises(TokenError, match=r"outside \[-1, 1\]"):
        tokenize_mesh(V, F, path_edges([(0, 0), (1, 0)], n=4))


def test_reading_an_unfinished_tokens_folder_says_so(tmp_path):
    from seamcrafter.tokenizer import iter_tokens

    with pytest.raises(TokenError, match="no such tokens folder"):
        list(iter_tokens(tmp_path / "nope"))
    (tmp_path / "t").mkdir()
    with pytest.raises(TokenError, match="did not finish"):
        list(iter_tokens(tmp_path / "t"))
    with pytest.raises(ValueError, match="split"):
        list(iter_tokens(tmp_path / "t", split="test"))


@pytest.mark.parametrize("name, text, says", [
    ("a.txt", "1024 1 2 x", "not a list of integer tokens"),
    ("a.json", '{"tokens": [1024, true]}', "JSON list of integer tokens"),
    ("a.npy", None, "1-D"),
])
def test_token_files_are_read_or_refused_clearly(tmp_path, name, text, says):
    from seamcrafter.tokenizer import read_token_file

    p = tmp_path / name
    if text is None:
        np.save(p, np.zeros((2, 3), dtype=np.int64))
    else:
        p.write_text(text)
    with pytest.raises(TokenError, match=says):
        read_token_file(p)


def test_token_file_formats_agree(tmp_path):
    from seamcrafter.tokenizer import read_token_file

    t = [BOS, 1, 2, 3, 4, 5, 6, EOS]
    (tmp_path / "a.txt").write_text("1024, 1, 2, 3,\n4 5 6 1025\n")
    (tmp_path / "a.json").write_text(json.dumps(t))
    np.save(tmp_path / "a.npy", np.array(t, dtype=np.int32))
    for name in ("a.txt", "a.json", "a.npy"):
        assert read_token_file(tmp_path / name).tolist() == t


@pytest.mark.slow
def test_whole_corpus_meets_the_issue_bars():
    """decode(tokenize(artist seams)) over every corpus mesh: median edge recall and precision
    >= 0.9 and the island count of the mesh cut along the recovered seams equal to the artist
    cut's on >= 80% of meshes (benchmarks/tokenize_corpus.py prints the full figures)."""
    import importlib.util

    files = sorted(CORPUS.glob("*.obj"))
    if not files:
        pytest.skip("corpus not available")
    spec = importlib.util.spec_from_file_location("tokenize_corpus", Path(__file__).resolve().parents[1] / "benchmarks" / "tokenize_corpus.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    cfg = TokenizerConfig()
    rows = []
    for p in files:
        item = bench.load_corpus_mesh(str(p))
        if item is not None:
            rows.append(bench.measure(item, cfg))
    ok = [r for r in rows if "rejected" not in r]
    assert len(ok) >= 0.8 * len(rows)
    assert np.median([r["recall"] for r in ok]) >= 0.9
    assert np.median([r["precision"] for r in ok]) >= 0.9
    assert np.mean([r["islands_match"] for r in ok]) >= 0.8
    assert all(r["tokens"] <= cfg.max_tokens for r in ok)
