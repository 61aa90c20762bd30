"""Congruent parts (seamcrafter.copies): found vertex for vertex, and given their originals' islands."""

from __future__ import annotations

import numpy as np
import pytest

from seamcrafter.copies import copy_pieces, find_copies, mesh_parts
from seamcrafter.geometric import GeometricOptions
from seamcrafter.mesh import Mesh
from seamcrafter.metrics import evaluate
from seamcrafter.prediction import PredictOptions, predict_uv


def _blob(shapes, level=2):
    """An icosphere stretched to three different axes and bent: no symmetry, not even through its
    centre, that could match it to itself another way."""
    V, F = shapes.noisy_icosphere(level)  # noise: the search has no tie for the last bit to break
    return V * [1.0, 1.6, 2.3] + 0.15 * V[:, [1, 2, 0]] ** 2, F


def _turn(angle, axis):
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _join(*meshes):
    Vs, Fs, n = [], [], 0
    for V, F in meshes:
        Vs.append(V)
        Fs.append(F + n)
        n += len(V)
    return np.concatenate(Vs), np.concatenate(Fs)


def _check_correspondence(V, F, original_faces, c, similarity=None):
    """Every copy face is its original face with the corners in the order c.corners says."""
    got = F[c.faces]
    want = c.vertex(F[original_faces])
    assert np.array_equal(got, np.take_along_axis(want, c.corners, axis=1))
    if similarity is not None:  # the vertex map is the similarity that made the copy
        vo = np.unique(F[original_faces])
        assert np.allclose(V[c.vertex(vo)], similarity(V[vo]), atol=1e-9)


def test_a_moved_turned_and_scaled_copy_is_found_vertex_for_vertex(shapes):
    V, F = _blob(shapes)
    R = _turn(0.7, [1, 2, 3])
    make = lambda P: 2.5 * P @ R.T + [10.0, -3.0, 4.0]  # noqa: E731
    V2, F2 = _join((V, F), (make(V), F))
    originals, copies = find_copies(V2, F2)
    assert len(originals) == 1 and len(copies) == 1
    assert np.array_equal(originals[0], np.arange(len(F)))
    c = copies[0]
    assert c.original == 0 and not c.mirrored
    assert sorted(c.faces.tolist()) == list(range(len(F), 2 * len(F)))
    _check_correspondence(V2, F2, originals[0], c, make)


def test_a_mirrored_copy_wound_the_other_way_is_found_mirrored(shapes):
    V, F = _blob(shapes)
    make = lambda P: P * [-1.0, 1.0, 1.0] + [8.0, 0.0, 0.0]  # noqa: E731
    # a mirror image with its faces wound back (outward again), as modelling tools make it
    V2, F2 = _join((V, F), (make(V), F[:, ::-1]))
    originals, copies = find_copies(V2, F2)
    assert len(copies) == 1 and copies[0].mirrored
    _check_correspondence(V2, F2, originals[0], copies[0], make)
    # the same mirror image with its winding kept (inside out) is a copy that isn't mirrored:
    # its corners come in the original's order
    V3, F3 = _join((V, F), (make(V), F))
    _, copies = find_copies(V3, F3)
    assert len(copies) == 1 and not copies[0].mirrored


def test_a_copy_listed_in_another_order_is_found_by_its_shape(shapes):
    rng = np.random.default_rng(3)
    V, F = _blob(shapes)
    R = _turn(2.0, [0, 1, 1])
    perm = rng.permutation(len(V))  # the copy's vertex i is the original's perm[i]
    inv = np.argsort(perm)
    Fc = inv[F][rng.permutation(len(F))]
    Fc = np.stack([np.roll(f, int(rng.integers(3))) for f in Fc])  # each face from another corner
    make = lambda P: 0.5 * P @ R.T + [0.0, 5.0, 0.0]  # noqa: E731
    V2, F2 = _join((V, F), (make(V)[perm], Fc))
    originals, copies = find_copies(V2, F2)
    assert len(copies) == 1 and not copies[0].mirrored
    _check_correspondence(V2, F2, originals[0], copies[0], make)


@pytest.mark.parametrize("seed", range(6))
def test_any_similarity_and_any_listing_order_is_found(shapes, seed):
    # property: a random turn (or mirror), scale and move, the vertices and faces shuffled,
    # each face's corners rolled (and all reversed with a mirror, as tools write mirrored
    # parts): always one copy, whose correspondence takes every face onto its original
    rng = np.random.default_rng(seed)
    V, F = _blob(shapes, level=rng.integers(1, 3))
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))  # any orthogonal map: det +1 or -1
    s, t = np.exp(rng.uniform(-2, 2)), rng.uniform(-50, 50, size=3)
    perm = rng.permutation(len(V))
    Fc = np.argsort(perm)[F][rng.permutation(len(F))]
    Fc = np.stack([np.roll(f, int(rng.integers(3))) for f in Fc])
    mirror = np.linalg.det(Q) < 0
    if mirror:
        Fc = Fc[:, ::-1]
    make = lambda P: s * P @ Q.T + t  # noqa: E731
    V2, F2 = _join((V, F), (make(V)[perm], Fc))
    originals, copies = find_copies(V2, F2)
    assert len(copies) == 1 and copies[0].mirrored == mirror
    _check_correspondence(V2, F2, originals[0], copies[0], make)


def test_a_round_part_listed_in_another_order_is_found_from_a_seed_face(shapes):
    # a tube is round about its axis: its principal frame turns freely, so the copy is found by
    # laying one face of the original on each face of the copy of its shape until all fit
    from seamcrafter.copies import _principal, _similarity_residual

    rng = np.random.default_rng(5)
    V, F, _ = shapes.cylinder(16, 4)
    assert _principal(V) is None
    perm = rng.permutation(len(V))
    Fc = np.argsort(perm)[F][rng.permutation(len(F))]
    V2, F2 = _join((V, F), (3.0 * V[perm] @ _turn(1.2, [1, 1, 0]).T + 7.0, Fc))
    originals, copies = find_copies(V2, F2)
    assert len(copies) == 1
    _check_correspondence(V2, F2, originals[0], copies[0])
    vo = np.unique(F)
    assert _similarity_residual(V2[vo], V2[copies[0].vertex(vo)]) < 1e-9


def test_small_copies_far_from_the_origin_match_to_the_files_digits(shapes, monkeypatch):
    # a part 0.1 across, 10 units from the origin, written with 6 decimals: each copy is off by
    # up to 5e-7 (1e-5 of its size), over TOL.copy_rel alone, within what the digits can say
    from dataclasses import replace

    import seamcrafter.copies as copies

    V, F = _blob(shapes)
    V = 0.05 * V
    V2, F2 = _join((V + [10.0, 0.0, 0.0], F), (V @ _turn(0.4, [0, 0, 1]).T + [10.3, 0.2, 0.0], F))
    V2 = np.round(V2, 6)
    assert len(find_copies(V2, F2)[1]) == 1
    monkeypatch.setattr(copies, "TOL", replace(copies.TOL, copy_coordinate_rel=0.0))
    assert find_copies(V2, F2) == ([], [])
    # ... but never further than EPS_MAX of the part's size, however far out it lies
    monkeypatch.setattr(copies, "TOL", replace(copies.TOL, copy_coordinate_rel=1.0))
    bent = V2.copy()
    bent[len(V):] += 0.01 * 0.05 * np.random.default_rng(0).normal(size=(len(V), 3))  # 1% of its size
    assert find_copies(bent, F2) == ([], [])


def test_near_copies_and_other_triangulations_are_not_copies(shapes):
    V, F = _blob(shapes)
    bent = V + [6.0, 0.0, 0.0]
    bent[0] += 1e-3  # one vertex moved by a thousandth of the part's size
    assert find_copies(*_join((V, F), (bent, F))) == ([], [])
    # the same vertices, one pair of faces split along the other diagonal of their quad
    t = F.copy()
    a, b, c = t[0]
    other = np.flatnonzero((np.isin(t, [a, b]).sum(axis=1) == 2) & (np.arange(len(t)) != 0))[0]
    d = [v for v in t[other] if v not in (a, b)][0]
    t[0], t[other] = [a, d, c], [d, b, c]  # the quad a-d-b-c cut along c-d, not a-b
    assert find_copies(*_join((V, F), (V + [6.0, 0.0, 0.0], t))) == ([], [])
    # parts too small to match are left alone
    assert find_copies(*_join((V, F), (V + [6.0, 0.0, 0.0], F)), min_faces=len(F) + 1) == ([], [])


def test_parts_are_numbered_by_first_face():
    # three triangles: the first and last share a vertex numbered after the middle one's
    F = np.array([[5, 6, 7], [0, 1, 2], [7, 8, 9]])
    k, part = mesh_parts(F)
    assert k == 2 and part.tolist() == [0, 1, 0]


@pytest.mark.parametrize("mirrored", [False, True])
def test_a_copys_islands_keep_each_face_and_its_orientation(shapes, mirrored):
    V, F = _blob(shapes, level=1)
    if mirrored:
        V2, F2 = _join((V, F), (V * [1.0, -1.0, 1.0], F[:, ::-1]))
    else:
        V2, F2 = _join((V, F), (V @ _turn(1.0, [1, 0, 0]).T + 5.0, F))
    originals, copies = find_copies(V2, F2)
    c = copies[0]
    assert c.mirrored == mirrored
    # two islands of the original, laid out any which way (a layout is a layout)
    rng = np.random.default_rng(0)
    halves = [np.arange(0, 40), np.arange(40, len(F))]
    pieces = []
    for faces in halves:
        verts, Fl = np.unique(F[faces], return_inverse=True)
        pieces.append((faces, Fl.reshape(-1, 3), rng.normal(size=(len(verts), 2))))
    made = copy_pieces(pieces, c, originals[0])
    assert len(made) == 2

    def signed(uv, Fl):
        a, b, cc = uv[Fl[:, 0]], uv[Fl[:, 1]], uv[Fl[:, 2]]
        return (b - a)[:, 0] * (cc - a)[:, 1] - (b - a)[:, 1] * (cc - a)[:, 0]

    for (faces, Fl, uv), (faces_c, Fl_c, uv_c) in zip(pieces, made):
        assert np.array_equal(faces_c, c.faces[faces])
        # each copy corner has its original corner's UV (mirrored: u -> -u) ...
        corner = np.take_along_axis(Fl, c.corners[faces], axis=1)
        assert np.allclose(uv_c[Fl_c], uv[corner] * ([-1.0, 1.0] if mirrored else [1.0, 1.0]))
        # ... so every face keeps its UV area and the orientation of its original
        assert np.allclose(signed(uv_c, Fl_c), signed(uv, Fl))


def _copies_mesh(shapes):
    """A blob, a moved and turned copy, a mirrored copy wound back, and a different part."""
    V, F = _blob(shapes)
    other = shapes.noisy_icosphere(2, seed=1)[0] * [2.0, 1.0, 1.0] + [0.0, 0.0, 12.0], shapes.icosphere(2)[1]
    return _join((V, F), (V @ _turn(0.9, [0, 0, 1]).T + [6.0, 0.0, 0.0], F),
                 (V * [-1.0, 1.0, 1.0] + [-6.0, 0.0, 0.0], F[:, ::-1]), other)


def test_predict_gives_copies_their_originals_islands(shapes):
    V, F = _copies_mesh(shapes)
    m = len(shapes.icosphere(2)[1])
    opt = PredictOptions(workers=1)
    uv, info = predict_uv(Mesh(V, F), opt)
    assert info["generator"]["parts_copied"] == 2 and info["generator"]["faces_copied"] == 2 * m
    ev = evaluate(V, F, uv)
    assert ev.scores.flipped_fraction == 0 and ev.scores.overlap_fraction == 0
    # each copy face is as distorted as its original face, and the copies have as many islands
    d = ev.face_distortion
    for k in (1, 2):
        assert np.allclose(d[k * m:(k + 1) * m], d[:m], rtol=1e-6, atol=1e-9)
        assert len(np.unique(ev.island_of_face[k * m:(k + 1) * m])) == len(np.unique(ev.island_of_face[:m]))
    # ... and as many seam edges: the original's, mapped onto it
    seams = info["seam_edges"]
    per_part = [np.isin(seams[:, 0], np.unique(F[k * m:(k + 1) * m])).sum() for k in range(3)]
    assert per_part[0] > 0 and per_part[0] == per_part[1] == per_part[2]
    # with copies off every part is searched: nothing copied, and still a clean layout
    off = PredictOptions(geometric=GeometricOptions(copies=False), workers=1)
    uv_off, info_off = predict_uv(Mesh(V, F), off)
    assert "parts_copied" not in info_off["generator"]
    s = evaluate(V, F, uv_off).scores
    assert s.flipped_fraction == 0 and s.overlap_fraction == 0


def test_predict_cli_says_how_many_parts_were_copies(cli, shapes, tmp_path):
    mesh = shapes.write_obj(tmp_path / "copies.obj", *_copies_mesh(shapes))
    out = cli("predict", mesh, "-o", tmp_path / "out", "--no-preview")
    assert out.exit_code == 0, out.output
    assert "and 2 copies of them" in out.output
    out = cli("predict", mesh, "-o", tmp_path / "off", "--no-preview", "--no-copies")
    assert out.exit_code == 0, out.output
    assert "copies of them" not in out.output and "in 4 chunks" in out.output
    out = cli("predict", mesh, "-o", tmp_path / "both", "--no-copies", "--stack-copies")
    assert out.exit_code == 2 and "--stack-copies" in out.output and "Traceback" not in out.output
    assert not (tmp_path / "both").exists()


def test_stacked_copies_share_their_originals_uvs(shapes):
    V, F = _copies_mesh(shapes)
    m = len(shapes.icosphere(2)[1])
    uv, info = predict_uv(Mesh(V, F), PredictOptions(workers=1, stack_copies=True))
    apart, _ = predict_uv(Mesh(V, F), PredictOptions(workers=1))
    ev = evaluate(V, F, uv)
    # every corner of a copy lies where its original corner lies (the mirrored copy too: it
    # shares the texture mirrored, as mirrored halves do)
    from seamcrafter.copies import find_copies as find

    originals, copies = find(V, F, min_faces=20)
    for c in copies:
        assert np.allclose(uv[c.faces], np.take_along_axis(uv[originals[c.original]], c.corners[:, :, None], axis=1))
    # the islands are as many, and as distorted, as laid apart; the layout now overlaps (by
    # design), and the originals' islands, packed without the copies', take more of the square
    s, t = ev.scores, evaluate(V, F, apart).scores
    assert s.islands == t.islands and np.isclose(s.distortion, t.distortion, rtol=1e-6)
    assert s.overlap_fraction > 0 and s.flipped_fraction == 0
    def uv_area(u):  # of the original's faces
        e1, e2 = u[:m, 1] - u[:m, 0], u[:m, 2] - u[:m, 0]
        return 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()

    # about 7 blob-sized areas to pack apart, 3 stacked: more texels for each (x2.3 here)
    assert uv_area(uv) > 1.5 * uv_area(apart)
    assert info["unwrap"]["islands"] == s.islands
    assert any("overlapping by design" in n for n in info["unwrap"]["notes"])


def test_a_gltf_mesh_instanced_three_times_is_searched_once(cli, shapes, tmp_path):
    # glTF scenes place one mesh at several nodes; loaded, the instances are copies
    import trimesh

    V, F = _blob(shapes, level=3)
    scene = trimesh.Scene()
    for k in range(3):
        T = trimesh.transformations.rotation_matrix(0.7 * k, [0, 0, 1])
        T[:3, 3] = [6.0 * k, 0, 0]
        scene.add_geometry(trimesh.Trimesh(V, F, process=False), node_name=f"n{k}", geom_name="blob", transform=T)
    scene.export(tmp_path / "instanced.glb")
    out = cli("predict", tmp_path / "instanced.glb", "-o", tmp_path / "out", "--no-preview")
    assert out.exit_code == 0, out.output
    assert "its parts in 1 chunk and 2 copies of them" in out.output

