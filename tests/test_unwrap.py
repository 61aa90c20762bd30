"""unwrap.unwrap: cut along seams, make disks, flatten, pack -- judged by metrics.evaluate."""

from dataclasses import replace

import numpy as np
import pytest

from seamcrafter.metrics import evaluate
from seamcrafter.topology import edge_topology, uv_seam_edges
from seamcrafter.unwrap import UnwrapOptions, unwrap

NO_SEAMS = np.zeros((0, 2), dtype=np.int64)


def assert_valid_layout(uv, m):
    assert uv.shape == (m, 3, 2)
    assert np.isfinite(uv).all()
    assert uv.min() >= -1e-12 and uv.max() <= 1 + 1e-12


# ----------------------------------------------------------------------------------------------
# an open tube cut along one vertical line: a developable strip
# ----------------------------------------------------------------------------------------------


@pytest.fixture
def cut_cylinder(shapes):
    V, F, seam = shapes.cylinder(32, 8)
    uv, rep, extra = unwrap(V, F, seam)
    return V, F, seam, uv, rep, extra


def test_cut_cylinder_unwraps_to_one_flip_free_non_overlapping_island(cut_cylinder):
    V, F, seam, uv, rep, extra = cut_cylinder
    assert_valid_layout(uv, len(F))
    assert rep.islands == 1
    assert rep.seam_edges == 8
    assert rep.extra_cut_edges == 0 and len(extra) == 0  # a cut tube is already a disk
    s = evaluate(V, F, uv).scores
    assert s.islands == 1
    assert s.flipped_fraction == 0.0
    assert s.overlap_fraction == 0.0


def test_cut_cylinder_layout_splits_exactly_at_the_cut_and_the_rims(cut_cylinder, shapes):
    V, F, seam, uv, _, _ = cut_cylinder
    topo = edge_topology(F)
    rims = shapes.edge_set(topo.E[topo.face_count == 1])
    assert len(rims) == 64  # 32 edges on each of the two rings
    assert shapes.edge_set(uv_seam_edges(F, uv)) == shapes.edge_set(seam) | rims


def test_cut_cylinder_flattens_without_distortion(cut_cylinder):
    V, F, _, uv, _, _ = cut_cylinder
    # a cut tube made of flat triangles is exactly developable: isometric flattening exists
    assert evaluate(V, F, uv).scores.distortion < 1e-3


def test_cut_cylinder_flattened_conformally_is_isometric(shapes):
    # LSCM alone (method="lscm") is exact on a developable strip: once the island is rescaled to
    # its 3D area, distortion is 0. (This is the contrast for the ARAP bug above.)
    V, F, seam = shapes.cylinder(32, 8)
    uv, rep, _ = unwrap(V, F, seam, UnwrapOptions(method="lscm"))
    s = evaluate(V, F, uv).scores
    assert rep.islands == s.islands == 1
    assert s.distortion < 1e-6
    assert s.symmetric_dirichlet == pytest.approx(4.0, abs=1e-6)


def test_cube_cut_along_its_net_seams_flattens_without_distortion(shapes):
    V, F, names = shapes.cube()
    seams = uv_seam_edges(F, shapes.cube_cross_net(V, F, names))
    uv, rep, _ = unwrap(V, F, seams)
    s = evaluate(V, F, uv).scores
    assert s.islands == 1
    assert s.distortion < 1e-3


def test_cube_cut_along_every_face_border_gives_six_undistorted_squares(shapes):
    V, F, names = shapes.cube()
    seams = uv_seam_edges(F, shapes.cube_six_layout(V, F, names))  # the 12 cube edges
    uv, rep, _ = unwrap(V, F, seams)
    assert_valid_layout(uv, len(F))
    assert rep.islands == 6
    s = evaluate(V, F, uv).scores
    assert s.islands == 6
    assert s.distortion == pytest.approx(0.0, abs=1e-9)
    assert s.flipped_fraction == 0.0
    assert s.overlap_fraction == 0.0


# ----------------------------------------------------------------------------------------------
# closed surfaces with no seams: unwrap must cut them to disks itself
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", ["cube", "icosahedron", "icosphere"])
def test_closed_genus_0_mesh_without_seams_is_cut_to_a_disk(shapes, shape):
    if shape == "cube":
        V, F, _ = shapes.cube()
    elif shape == "icosahedron":
        V, F = shapes.icosahedron()
    else:
        V, F = shapes.icosphere(2)
        assert (len(V), len(F)) == (162, 320)  # closed genus 0: 162 - 480 + 320 = 2
        assert len(V) - edge_topology(F).n_edges + len(F) == 2
    uv, rep, extra = unwrap(V, F, NO_SEAMS)
    assert_valid_layout(uv, len(F))
    assert rep.closed_islands_cut == 1
    assert rep.handle_islands_cut == 0
    assert rep.extra_cut_edges > 0
    assert len(extra) == rep.extra_cut_edges
    # the extra cuts are mesh edges, and they are exactly where the layout splits
    topo = edge_topology(F)
    assert shapes.edge_set(extra) <= shapes.edge_set(topo.E)
    assert shapes.edge_set(uv_seam_edges(F, uv)) == shapes.edge_set(extra)
    # a disk: one island, Euler characteristic 1, one boundary loop
    assert shapes.island_topology(F, uv) == [(1, 1)]
    s = evaluate(V, F, uv).scores
    assert s.islands == rep.islands == 1
    assert s.flipped_fraction == 0.0
    assert s.overlap_fraction == 0.0


def test_torus_without_seams_gets_handle_cuts_and_flattens_cleanly(shapes):
    V, F = shapes.torus(24, 12)
    # a closed torus: V - E + F = 288 - 864 + 576 = 0
    assert len(V) - edge_topology(F).n_edges + len(F) == 0
    uv, rep, extra = unwrap(V, F, NO_SEAMS)
    assert_valid_layout(uv, len(F))
    assert rep.handle_islands_cut == 1
    assert rep.extra_cut_edges > 0
    for chi, loops in shapes.island_topology(F, uv):
        assert (chi, loops) == (1, 1)  # every island is a disk
    s = evaluate(V, F, uv).scores
    assert s.islands == rep.islands
    assert s.flipped_fraction == 0.0
    assert s.overlap_fraction == 0.0


def test_seam_loop_around_a_torus_tube_leaves_an_annulus_with_no_extra_cut(shapes):
    # cutting the torus along one meridian (ring of tube vertices at angle t = 0) gives a
    # cylinder: genus 0, two boundary loops. It is flattened as it is, without extra cuts.
    nu, nv = 24, 12
    V, F = shapes.torus(nu, nv)
    meridian = np.array([[j * nu, ((j + 1) % nv) * nu] for j in range(nv)])
    # kept whole when any flip-free map will do (the ring is Tutte's, stretched ~10x) ...
    uv, rep, extra = unwrap(V, F, meridian, UnwrapOptions(fallback_max_distortion=np.inf, fallback_max_texel_off=1.0))
    assert rep.extra_cut_edges == 0 and rep.handle_islands_cut == 0
    assert shapes.island_topology(F, uv) == [(0, 2)]
    ring = evaluate(V, F, uv).scores
    assert ring.islands == 1
    assert ring.flipped_fraction == 0.0
    assert ring.overlap_fraction == 0.0
    # ... and by default split instead: pieces each far less stretched, in angles and in
    # texel density (a conformal retry that kept angles but smeared most of a piece's texture
    # is split too: 3 pieces at distortion 0.61 with 86% of the surface off 2x before, about
    # 20 at 0.08 with none off since)
    uv, rep, extra = unwrap(V, F, meridian)
    assert rep.extra_cut_edges == 0 and rep.split_islands >= 1
    s = evaluate(V, F, uv).scores
    assert 1 < s.islands <= 30
    assert s.distortion < ring.distortion / 5
    assert s.texel_off_2x < 0.05 and s.area_distortion_worst < 1.5
    assert s.flipped_fraction == 0.0 and s.overlap_fraction == 0.0
    # without Tutte fallbacks (what the repair loop uses on parts of islands whose every
    # fallback failed) the ring can't be kept whole even when any distortion would do
    uv, rep, extra = unwrap(V, F, meridian, UnwrapOptions(fallback_max_distortion=np.inf, tutte_fallbacks=False))
    assert rep.split_islands >= 1 and evaluate(V, F, uv).scores.islands > 1


def test_packed_islands_do_not_overlap_each_other(shapes):
    # two separate cut cylinders: two islands, packed into [0,1]^2 side by side
    V1, F1, s1 = shapes.cylinder(16, 4)
    n = len(V1)
    V = np.concatenate([V1, V1 + [5.0, 0, 0]])
    F = np.concatenate([F1, F1 + n])
    seams = np.concatenate([s1, s1 + n])
    uv, rep, _ = unwrap(V, F, seams)
    assert_valid_layout(uv, len(F))
    s = evaluate(V, F, uv).scores
    assert s.islands == rep.islands == 2
    assert s.overlap_fraction == 0.0


def test_seam_that_is_not_a_mesh_edge_is_rejected(shapes):
    V, F = shapes.grid(2)
    with pytest.raises(ValueError, match="not edges of the mesh"):
        unwrap(V, F, np.array([[0, 8]]))  # opposite corners of the grid


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["icosphere-5", "torus-160x80"])
def test_large_closed_meshes_unwrap_to_flip_free_disks(shapes, shape):
    V, F = shapes.icosphere(5) if shape == "icosphere-5" else shapes.torus(160, 80)
    uv, rep, _ = unwrap(V, F, NO_SEAMS)
    assert_valid_layout(uv, len(F))
    assert rep.closed_islands_cut == 1
    assert rep.handle_islands_cut == (1 if shape.startswith("torus") else 0)
    s = evaluate(V, F, uv).scores
    assert s.islands == rep.islands
    assert s.flipped_fraction == 0.0
    assert s.overlap_fraction == 0.0


def test_batched_flattening_matches_flattening_piece_by_piece(shapes, monkeypatch):
    # an icosphere cut into many pieces, plus a bumpy grid: one LSCM/ARAP solve for all pieces
    # must give every piece the layout it gets alone (same pins, block-diagonal system)
    from seamcrafter import unwrap as U

    V1, F1 = shapes.icosphere(3)
    V2, F2 = shapes.grid(6)
    V2 = V2 + [5.0, 0.0, 0.0]
    V2[:, 2] = 0.3 * np.sin(V2[:, 0]) * np.cos(V2[:, 1])
    V = np.concatenate([V1, V2])
    F = np.concatenate([F1, F2 + len(V1)])
    E = edge_topology(F).E
    seams = E[np.random.default_rng(3).random(len(E)) < 0.25]
    for opt in (UnwrapOptions(method="lscm", fallbacks=False), UnwrapOptions(method="arap", arap_iterations=5)):
        batched = U.flatten_islands(V, F, seams, opt)
        monkeypatch.setattr(U, "_flatten_pieces", lambda V_, pieces, w, wv, d, o, level=0: [
            U._flatten_piece(V_, f, w, wv, d, o, level) for f in pieces])
        alone = U.flatten_islands(V, F, seams, opt)
        monkeypatch.undo()
        assert len(batched.pieces) == len(alone.pieces) > 20
        for a, b in zip(batched.pieces, alone.pieces):
            assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
            assert a[4] == b[4]  # flipped faces
            # the same layout up to a rigid motion (a lone triangle is laid out in its own frame)
            ua, ub = a[2][a[1]], b[2][b[1]]
            for k in range(3):
                la = np.linalg.norm(ua[:, k] - ua[:, (k + 1) % 3], axis=1)
                lb = np.linalg.norm(ub[:, k] - ub[:, (k + 1) % 3], axis=1)
                np.testing.assert_allclose(la, lb, atol=1e-6 * max(1.0, lb.max()))


def test_flatten_islands_given_the_topology_and_geometry_is_the_same(shapes):
    # the search hands flatten_islands the edge topology and face geometry it already has:
    # the result must be exactly what flatten_islands computes on its own
    from seamcrafter.metrics import face_geometry
    from seamcrafter.unwrap import flatten_islands

    V, F = shapes.icosphere(3)
    topo = edge_topology(F)
    seams = topo.E[np.random.default_rng(5).random(topo.n_edges) < 0.1]
    opt = UnwrapOptions(method="arap", arap_iterations=5, fallbacks=False)
    a = flatten_islands(V, F, seams, opt)
    b = flatten_islands(V, F, seams, opt, topo=topo, geo=face_geometry(V, F))
    assert len(a.pieces) == len(b.pieces) > 1
    for x, y in zip(a.pieces, b.pieces):
        assert np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1]) and np.array_equal(x[2], y[2])
    assert np.array_equal(a.wedge_of_corner, b.wedge_of_corner)


def test_holes_are_filled_so_tutte_is_flip_free(shapes):
    # a 6 x 6 grid with its middle 2 x 2 cells removed: an annulus. Filling the hole adds one
    # vertex and a fan of 8 faces; Tutte's map of the filled disk folds none of the faces.
    from seamcrafter.solvers import _filled, _n_flipped, _tutte

    V, F = shapes.grid(6)
    V[:, 2] = 0.1 * ((V[:, 0] - 3) ** 2 + (V[:, 1] - 3) ** 2)
    cells = np.arange(len(F)) // 2
    ci, cj = cells % 6, cells // 6
    F = F[~((ci >= 2) & (ci < 4) & (cj >= 2) & (cj < 4))]
    used, F = np.unique(F, return_inverse=True)
    F = F.reshape(-1, 3)
    V = V[used]
    Vf, Ff = _filled(V, F)
    assert len(Vf) == len(V) + 1 and len(Ff) == len(F) + 8
    np.testing.assert_allclose(Vf[-1, :2], [3.0, 3.0])
    t = edge_topology(Ff)
    assert (t.face_count == 1).sum() == 24  # only the outer loop is left
    uv = _tutte(Vf, Ff)
    assert _n_flipped(uv, Ff) == 0
    assert _filled(V, F[:2]) is None  # one loop: nothing to fill


def test_injectivity_proof_accepts_clean_layouts_and_rejects_overlaps(shapes):
    # a strip of 40 x 2 cells laid out along an arc: through 300 degrees it is injective;
    # through 450 degrees every triangle is still positive but the strip overlaps itself
    from seamcrafter.repair import _certainly_injective

    V, F = shapes.grid(40, 2)
    piece = (np.arange(len(F)), F)

    def arc(turn):
        th = V[:, 0] / 40 * turn
        r = 2.0 - 0.25 * V[:, 1]  # y inwards: keeps the orientation
        return np.stack([r * np.cos(th), r * np.sin(th)], axis=1)

    flat = V[:, :2].copy()
    flipped = flat.copy()
    flipped[45] = [4.0, 3.0]  # vertex (4, 1) pulled past its neighbours: faces fold
    layouts = [flat, arc(np.radians(300)), arc(np.radians(450)), flipped]
    got = _certainly_injective([(*piece, uv, False, 0, 0) for uv in layouts])
    assert got.tolist() == [True, True, False, False]
    # an annulus (a grid with its middle cells removed) laid out flat is proven injective too;
    # two pieces' worth of faces given as one piece (two outer loops) is not
    V6, F6 = shapes.grid(6)
    cells = np.arange(len(F6)) // 2
    ring = F6[~((cells % 6 >= 2) & (cells % 6 < 4) & (cells // 6 >= 2) & (cells // 6 < 4))]
    two = F[~((np.arange(len(F)) // 2 % 40 >= 10) & (np.arange(len(F)) // 2 % 40 < 12))]
    got = _certainly_injective([(np.arange(len(ring)), ring, V6[:, :2], False, 0, 0),
                                (np.arange(len(two)), two, flat, False, 0, 0)])
    assert got.tolist() == [True, False]


def test_injectivity_proof_names_overlapping_faces(shapes):
    from seamcrafter.repair import _certainly_injective

    # a fan of 8 positive triangles around boundary vertex 0, 50 degrees each: 400 degrees in
    # all, so its first face (sector 50-100) and its last (400-450, i.e. 40-90) overlap
    th = np.radians(50.0 * np.arange(1, 10))
    uv = np.concatenate([[[0.0, 0.0]], np.stack([np.cos(th), np.sin(th)], axis=1)])
    fan = np.array([[0, i, i + 1] for i in range(1, 9)])
    ids = np.arange(100, 108)  # global face ids of the piece's faces
    ok, wit = _certainly_injective([(ids, fan, uv, False, 0, 0)], witnesses=True)
    assert ok.tolist() == [False]
    assert sorted(wit[0].tolist()) == [0, 100, 107]
    # the two faces really overlap: a point inside both triangles
    from matplotlib.path import Path as _Path

    grid = np.stack(np.meshgrid(np.linspace(-1, 1, 200), np.linspace(-1, 1, 200)), -1).reshape(-1, 2)
    fa, fb = wit[0, 1] - 100, wit[0, 2] - 100
    assert (_Path(uv[fan[fa]]).contains_points(grid) & _Path(uv[fan[fb]]).contains_points(grid)).any()
    # a 40 x 2 strip wound as a spiral through 450 degrees: boundary edges cross but no fan
    # winds -- not proven, and left to the raster (no witness); a 300-degree arc is proven
    V, F = shapes.grid(40, 2)

    def spiral(turn, shrink):
        t = V[:, 0] / 40 * turn
        r = 2.0 - 0.25 * V[:, 1] - shrink * t / (2 * np.pi)
        return np.stack([r * np.cos(t), r * np.sin(t)], axis=1)

    pieces = [(np.arange(len(F)), F, spiral(np.radians(450), 0.3), False, 0, 0),
              (np.arange(len(F)), F, spiral(np.radians(300), 0.0), False, 0, 0)]
    ok, wit = _certainly_injective(pieces, witnesses=True)
    assert ok.tolist() == [False, True] and len(wit) == 0


def test_injectivity_proof_tells_a_vertex_wound_twice_apart_from_what_only_a_raster_could_show(shapes):
    from seamcrafter.repair import _certainly_injective

    # an interior vertex whose 8 positive faces turn 90 degrees each: 720 degrees around it
    k = np.arange(8)
    ring = (1.0 + 0.1 * k)[:, None] * np.stack([np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)], axis=1)
    twice = (np.arange(8), np.array([[0, 1 + i, 1 + (i + 1) % 8] for i in range(8)]),
             np.concatenate([[[0.0, 0.0]], ring]), False, 0, 0)
    # a boundary vertex's fan through 400 degrees; a flat grid; a strip spiralling through 450
    # degrees, its boundary crossing itself but no vertex wound
    th = np.radians(50.0 * np.arange(1, 10))
    fan = (np.arange(8), np.array([[0, i, i + 1] for i in range(1, 9)]),
           np.concatenate([[[0.0, 0.0]], np.stack([np.cos(th), np.sin(th)], axis=1)]), False, 0, 0)
    V, F = shapes.grid(40, 2)
    t = V[:, 0] / 40 * np.radians(450)
    r = 2.0 - 0.25 * V[:, 1] - 0.3 * t / (2 * np.pi)
    spiral = (np.arange(len(F)), F, np.stack([r * np.cos(t), r * np.sin(t)], axis=1), False, 0, 0)
    flat = (np.arange(len(F)), F, V[:, :2].copy(), False, 0, 0)
    ok, folded = _certainly_injective([twice, fan, spiral, flat], folded=True)
    assert ok.tolist() == [False, False, False, True]
    assert folded.tolist() == [True, True, False, False]
    ok0, folded0 = _certainly_injective([], folded=True)
    assert len(ok0) == len(folded0) == 0


def test_an_island_overlapping_below_a_pixel_of_the_shared_check_is_caught_alone(shapes):
    from dataclasses import replace

    from seamcrafter.repair import _bad_pieces, _certainly_injective

    # the spiral above, its turns lying over one another on a band 0.004 wide (a thousandth of
    # its width), rastered with 30 big bow ties (two triangles meeting at a vertex: no overlap,
    # but nothing the proof can clear either): packed by 3D area, it spans a pixel or two of the
    # shared grid, and only the raster of it alone, filling a grid of its own, shows the band
    V, F = shapes.grid(40, 2)
    t = V[:, 0] / 40 * np.radians(450)
    r = 2.0 - 0.25 * V[:, 1] - 0.496 * t / (2 * np.pi)
    spiral = (np.arange(len(F)), F, np.stack([r * np.cos(t), r * np.sin(t)], axis=1), False, 0, 0)
    tie_uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [-1.0, 0.0], [-1.0, -1.0]])
    tie_F = np.array([[0, 1, 2], [0, 3, 4]])
    ties = [(len(F) + 2 * k + np.arange(2), tie_F, tie_uv, False, 0, 0) for k in range(30)]
    m = len(F) + 60
    area = np.ones(m)
    area[: len(F)] = 1e-5
    centroids = np.zeros((m, 3))
    centroids[: len(F), 0] = np.arange(len(F))
    group = [*ties, spiral]
    assert not _certainly_injective(group).any()
    assert _bad_pieces(group, area, m, replace(UnwrapOptions(), alone_resolution=0), centroids) == {}
    bad = _bad_pieces(group, area, m, UnwrapOptions(), centroids)
    assert list(bad) == [30]
    fa, fb, offenders = bad[30]
    cell = offenders // 2 % 40  # the strip's cell, 11.25 degrees each
    assert ((cell <= 8) | (cell >= 32)).all() and (cell <= 8).any() and (cell >= 32).any()
    assert fb is not None and {fa // 2 % 40 <= 8, fb // 2 % 40 <= 8} == {True, False}
    assert _bad_pieces([spiral], area, m, replace(UnwrapOptions(), alone_resolution=0), centroids).keys() == {0}


# ---------------------------------------------------------------------------------------------
# untangling a local fold
# ---------------------------------------------------------------------------------------------


def _fold(shapes, vertex, to):
    from seamcrafter.solvers import _signed_areas

    V, F = shapes.grid(10)
    uv = V[:, :2].copy()
    uv[vertex] = to
    assert (_signed_areas(uv, F) <= 0).any()  # the move folds faces over
    return V, F, uv


def test_untangle_relays_an_interior_fold_and_keeps_the_rest(shapes):
    from seamcrafter.solvers import _signed_areas, _untangle

    # vertex (5, 5) of a 10 x 10 grid dragged past its neighbour (7, 5): its faces fold over
    V, F, uv = _fold(shapes, 5 * 11 + 5, (7.5, 5.2))
    out = _untangle(uv, V, F, max_share=0.02)
    assert out is not None and (_signed_areas(out, F) > 0).all()
    moved = np.flatnonzero(np.linalg.norm(out - uv, axis=1) > 0)
    # the vertices moved are near the fold: within a few rings, the grid's far side untouched
    assert len(moved) > 0 and np.abs(V[moved, :2] - [5, 5]).max() <= 8
    assert np.allclose(out[0], uv[0]) and np.allclose(out[120], uv[120])
    # on a regular grid Tutte's uniform weights put the freed vertices back where they were
    assert np.allclose(out, V[:, :2], atol=1e-9)


def test_untangle_straightens_a_folded_boundary(shapes):
    from seamcrafter.solvers import _signed_areas, _untangle

    # boundary vertex (5, 0) pulled up through the row above: the boundary folds over itself
    V, F, uv = _fold(shapes, 5, (5.0, 1.6))
    out = _untangle(uv, V, F, max_share=0.02)
    assert out is not None and (_signed_areas(out, F) > 0).all()
    assert abs(out[5, 1]) < 1e-9  # back on the straight boundary between its neighbours


def test_untangle_refuses_what_is_not_a_local_fold(shapes):
    from seamcrafter.solvers import _untangle

    V, F = shapes.grid(10)
    mirrored = V[:, :2] * [-1.0, 1.0]  # every face flipped: nothing local about it
    assert _untangle(mirrored, V, F, max_share=0.02) is None
    assert _untangle(V[:, :2].copy(), V, F, max_share=0.02) is None  # nothing to untangle


def test_split_with_balance_gives_each_side_a_quarter_of_the_faces(shapes):
    from seamcrafter.repair import _split_faces
    from seamcrafter.topology import edge_topology as _et
    from seamcrafter.topology import face_links

    # a 40 x 2 strip whose first 36 columns are squeezed into 4 units and last 4 stretched
    # over 36: the bisector of its two ends (x = 20) leaves the far end's side ~1.6 columns
    V, F = shapes.grid(40, 2)
    col = V[:, 0].copy()
    V[:, 0] = np.where(col <= 36, col / 9.0, 4.0 + (col - 36) * 9.0)
    links = face_links(V, F, _et(F))
    first = int(np.argmin(V[F].mean(axis=1)[:, 0]))
    faces = np.arange(len(F))
    for balance, lo, hi in ((False, 0.0, 0.1), (True, 0.24, 0.5)):
        joined = np.ones(_et(F).n_edges, dtype=bool)
        parts = _split_faces(V, F, faces, links, joined, (first, None), balance=balance)
        assert len(parts) == 2 and sum(len(p) for p in parts) == len(F)
        small = min(len(p) for p in parts) / len(F)
        assert lo <= small <= hi, (balance, small)


def test_a_split_between_mirror_image_seeds_is_the_same_under_any_last_bit(shapes):
    # a strip of 17 triangles (9 on a bottom rail, 8 on a top one) split between its two end
    # faces: the middle face is its own mirror image, exactly as far from both seeds, and one
    # ULP of noise on the coordinates (another machine's kernel) used to put it on the side its
    # last bit favoured. Path lengths are exact sums now (ties.exact_sum_costs): the tie
    # stands, and the split puts the face on the same side for every noise
    from seamcrafter.repair import _split_faces
    from seamcrafter.topology import face_links

    n = 9
    V = np.array([[i, 0.0, 0.0] for i in range(n + 1)] + [[i + 0.5, 1.0, 0.0] for i in range(n)])
    top = n + 1
    F = np.array([[i, i + 1, top + i] for i in range(n)] + [[i + 1, top + i + 1, top + i] for i in range(n - 1)])
    ends, middle = (0, n - 1), (n - 1) // 2

    def middle_side(Vj):
        topo = edge_topology(F)
        joined = np.ones(topo.n_edges, dtype=bool)
        parts = _split_faces(Vj, F, np.arange(len(F)), face_links(Vj, F, topo), joined, ends)
        assert len(parts) == 2 and sum(len(p) for p in parts) == len(F)
        return next(k for k, p in enumerate(parts) if middle in p.tolist()), sorted(len(p) for p in parts)

    want = middle_side(V)
    assert want[1] == [8, 9]  # the bisector: 8 faces a side, and the middle one on one of them
    for seed in range(1, 13):
        assert middle_side(shapes.ulp_jitter(V, seed)) == want


def test_a_repair_round_splits_an_island_at_each_separate_overlap_site(shapes):
    """An island the proof shows wound at two places far apart is split at both in one round
    (split_sites), not at one a round; a second pair of faces touching the first is no new site."""
    from seamcrafter.repair import _more_sites, _repair_round
    from seamcrafter.unwrap import UnwrapReport, flatten_islands

    V, F = shapes.grid(40, 2)  # x = column: faces of columns 9 | 10 and 29 | 30 meet across a line
    cen = V[F].mean(axis=1)

    def face(x, y):
        return int(np.argmin(np.abs(cen[:, 0] - x) + np.abs(cen[:, 1] - y)))

    site1, site2 = (face(9.7, 0.3), face(10.3, 0.3)), (face(29.7, 0.3), face(30.3, 0.3))
    near1 = (face(9.7, 0.7), face(10.3, 0.7))  # shares vertices with site 1
    sites = np.array([site1, near1, site2])
    assert _more_sites(F, sites, site1, 5) == [site2]
    for k, n_parts in ((1, 2), (8, 3)):
        opt = UnwrapOptions(method="lscm", split_sites=k)
        st = flatten_islands(V, F, np.zeros((0, 2), dtype=np.int64), opt)
        assert len(st.pieces) == 1
        bad = {0: (*site1, np.array(sorted(site1 + site2)), sites)}
        flat, new, _, _ = _repair_round(V, F, list(st.pieces), bad, 0, st.links, st.joined.copy(),
                                        st.degenerate, opt, UnwrapReport(), len(F))
        assert len(flat) == len(new) == n_parts
        part = {int(f): i for i, x in enumerate(flat) for f in x[0]}
        assert sorted(part) == list(range(len(F)))
        assert part[site1[0]] != part[site1[1]]
        assert (part[site2[0]] != part[site2[1]]) == (k > 1)
        assert all(x[4] == 0 for x in flat)  # each part flattened again, flip-free


def test_a_boundary_fan_wound_past_2pi_is_slit_in_the_middle():
    from seamcrafter.repair import _slit_wound_fans
    from seamcrafter.topology import edge_lookup, edge_topology, face_links

    # 8 triangles fan around boundary vertex 0, 50 degrees each (400 in all), ringed by a strip
    # so that rim vertices 2..8 are interior: the middle of the fan is edge (0, 5)
    th = np.radians(50.0 * np.arange(1, 10))
    rim = np.stack([np.cos(th), np.sin(th)], axis=1)
    uv = np.concatenate([[[0.0, 0.0]], rim, 2 * rim])  # 0 | rim 1..9 | outer 10..18
    fan = [[0, i, i + 1] for i in range(1, 9)]
    strip = [f for i in range(1, 9) for f in ([i, i + 9, i + 10], [i, i + 10, i + 1])]
    F = np.array(fan + strip)
    V = np.concatenate([uv, np.zeros((len(uv), 1))], axis=1)
    topo = edge_topology(F)
    links = face_links(V, F, topo)
    joined = np.ones(topo.n_edges, dtype=bool)
    corner_link = np.full(3 * len(F), -1, dtype=np.int64)
    corner_link[links.a] = np.arange(len(links.a))
    corner_link[links.b] = np.arange(len(links.b))
    piece = (np.arange(len(F)), F, uv, False, 0, 0)
    assert _slit_wound_fans(piece, links, joined, np.zeros(len(F), dtype=bool), corner_link) == 1
    cut = topo.E[~joined]
    assert cut.tolist() == [[0, 5]]
    # a fan that doesn't wind past 2 pi (the same, 40 degrees a face: 320) is left alone
    th = np.radians(40.0 * np.arange(1, 10))
    rim = np.stack([np.cos(th), np.sin(th)], axis=1)
    uv2 = np.concatenate([[[0.0, 0.0]], rim, 2 * rim])
    joined[:] = True
    assert _slit_wound_fans((piece[0], F, uv2, False, 0, 0), links, joined, np.zeros(len(F), dtype=bool), corner_link) == 0
    assert joined.all() and edge_lookup(topo.E, len(V))(np.array([[0, 5]]))[0] >= 0


def test_only_islands_up_to_slit_max_faces_are_slit_bigger_ones_are_split():
    """The 400-degree fan ringed by a strip (above), as a repair round finds it: slit and kept
    whole while it has at most slit_max_faces faces, split in two otherwise."""
    from seamcrafter.repair import _repair_round
    from seamcrafter.topology import edge_topology, face_links
    from seamcrafter.unwrap import UnwrapReport

    th = np.radians(50.0 * np.arange(1, 10))
    rim = np.stack([np.cos(th), np.sin(th)], axis=1)
    uv = np.concatenate([[[0.0, 0.0]], rim, 2 * rim])
    F = np.array([[0, i, i + 1] for i in range(1, 9)] + [f for i in range(1, 9) for f in ([i, i + 9, i + 10], [i, i + 10, i + 1])])
    V = np.concatenate([uv, np.zeros((len(uv), 1))], axis=1)
    topo = edge_topology(F)
    links = face_links(V, F, topo)
    piece = (np.arange(len(F)), F, uv, False, 0, 0)
    bad = {0: (0, 7, np.array([0, 7]), np.array([[0, 7]]))}  # the fan's first and last faces
    for limit, whole in ((len(F), True), (len(F) - 1, False)):
        joined = np.ones(topo.n_edges, dtype=bool)
        opt = UnwrapOptions(method="lscm", slit_max_faces=limit)
        flat, new, _, _ = _repair_round(V, F, [piece], bad, 0, links, joined, np.zeros(len(F), dtype=bool), opt,
                                        UnwrapReport(), len(F))
        assert (len(flat) == 1) == whole
        if whole:
            assert topo.E[~joined].tolist() == [[0, 5]]  # the slit
        assert sorted(int(f) for x in flat for f in x[0]) == list(range(len(F)))


def test_a_piece_that_came_apart_becomes_two_keeping_its_layout(shapes):
    """A cut through a strip of faces (as a cut along a non-manifold edge does to the other
    sheets on it) leaves one piece in two parts: each becomes a piece, with the same UVs."""
    from seamcrafter.repair import _connected_parts, _split_disconnected
    from seamcrafter.unwrap import flatten_islands

    V, F = shapes.grid(6, 1)  # one row of 12 triangles
    st = flatten_islands(V, F, np.zeros((0, 2), dtype=np.int64), UnwrapOptions(method="lscm"))
    assert len(st.pieces) == 1
    before = st.corner_uv(len(F))
    joined = st.joined.copy()
    topo = edge_topology(F)
    middle = np.flatnonzero((np.abs(V[topo.E, 0] - 3) < 1e-9).all(axis=1))  # the edge x = 3 across the strip
    assert len(middle) == 1
    joined[middle] = False
    parts = _connected_parts(st.pieces[0][0], st.links, joined, len(F))
    assert sorted(len(p) for p in parts) == [6, 6]
    split = _split_disconnected(st.pieces, st.links, joined, st.degenerate, len(F))
    assert len(split) == 2
    for faces, Fl, uv_l, *_ in split:
        assert np.array_equal(uv_l[Fl], before[faces])
    # nothing to split: the pieces come back as they were
    assert _split_disconnected(st.pieces, st.links, st.joined, st.degenerate, len(F))[0] is st.pieces[0]


def test_connected_parts_of_many_pieces_match_a_plain_component_search(shapes):
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    from seamcrafter.repair import _connected_parts, _connected_parts_many, _LinkIndex
    from seamcrafter.topology import face_links

    V, F = shapes.icosphere(3)
    topo = edge_topology(F)
    links = face_links(V, F, topo)
    rng = np.random.default_rng(7)
    for _trial in range(5):
        joined = rng.random(topo.n_edges) > 0.3  # cut 30% of the edges: many small parts
        pieces = np.array_split(rng.permutation(len(F)), 6)  # disjoint, scattered pieces
        got = _connected_parts_many(pieces, links, joined, len(F))
        assert len(got) == len(pieces)
        for faces, parts in zip(pieces, got):
            # the plain way: the piece's own links, through joined edges, and their components
            pos = {int(f): i for i, f in enumerate(faces)}
            a, b = [], []
            for k in range(len(links.a)):
                fa, fb = int(links.a[k] // 3), int(links.b[k] // 3)
                if fa in pos and fb in pos and joined[links.edge[k]]:
                    a.append(pos[fa])
                    b.append(pos[fb])
            n, lab = connected_components(sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(len(faces),) * 2),
                                          directed=False)
            assert len(parts) == n
            assert np.array_equal(np.concatenate(parts), faces[np.argsort(lab, kind="stable")])
            for p in parts:  # each part is one component, its faces in piece order
                assert len(np.unique(lab[[pos[int(f)] for f in p]])) == 1
                assert np.all(np.diff([pos[int(f)] for f in p]) > 0)
            assert [list(x) for x in _connected_parts(faces, links, joined, len(F), _LinkIndex(links, len(F)))] == \
                [list(x) for x in parts]


def test_a_noisy_surface_is_rough_a_smooth_or_creased_one_is_not(shapes):
    from seamcrafter.flatten import _rough

    V, F = shapes.icosphere(3)  # neighbouring faces ~5 degrees apart
    assert not _rough(V, F)
    noisy = V * (1 + 0.15 * np.random.default_rng(0).standard_normal((len(V), 1)))
    assert _rough(noisy, F)
    Vg, Fg = shapes.grid(6)
    assert not _rough(Vg, Fg)  # flat: 0 degrees
    # a sheet folded 90 degrees along every column line: a third of its edges bend, the
    # median (a flat diagonal or a straight edge) doesn't
    Vz = Vg.copy()
    Vz[:, 2] = np.where(np.round(Vg[:, 0]) % 2 == 1, 1.0, 0.0)
    assert not _rough(Vz, Fg)


def test_fallback_bar_on_a_rough_piece_reads_the_noise_at_each_faces_scale(shapes):
    from seamcrafter.flatten import FLATTEN_LEVELS, _distortion, _fallback_bar
    from seamcrafter.solvers import _lscm
    from seamcrafter.unwrap import UnwrapOptions

    V, F = shapes.icosphere(3)
    keep = V[F].mean(axis=1)[:, 2] < 0.6  # a sphere with a small hole: its conformal map
    F = np.unique(F[keep], return_inverse=True)[1].reshape(-1, 3)  # spans decades of scale
    V = V[np.unique(shapes.icosphere(3)[1][keep])]
    opt = UnwrapOptions(method="lscm")
    for noise, rough in ((0.0, False), (0.15, True)):
        Vn = V * (1 + noise * np.random.default_rng(1).standard_normal((len(V), 1)))
        cache = {"lscm": _lscm(Vn, F)}
        bar = _fallback_bar(Vn, F, opt, cache, FLATTEN_LEVELS.index("lscm"))
        at_piece = _distortion(cache["lscm"], Vn, F, median=True)
        at_face = _distortion(cache["lscm"], Vn, F, median=True, local=True)
        expect = max(at_piece, at_face) if rough else at_piece
        assert bar == pytest.approx(max(opt.fallback_max_distortion,
                                        min(opt.fallback_max_ratio * expect, opt.fallback_noise_cap)))
    assert at_face > at_piece  # the noisy one: its faces are anisotropic whatever their scale


def _t_junction_square():
    """A unit square: f2 = (b, a, y) below the edge a-b, (a, m, x) and (m, b, x) above it with m
    the midpoint of a-b, and the zero-area sliver (a, b, m) closing the T-junction."""
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0, 0], [0.5, -1, 0], [0.5, 1, 0]], float)
    a, b, m, y, x = range(5)
    F = np.array([[b, a, y], [a, m, x], [m, b, x], [a, b, m]])
    return V, F


def test_a_t_junction_is_closed_for_the_solve_by_splitting_the_face_across_it():
    from seamcrafter.flatten import _solve_faces

    V, F = _t_junction_square()
    S, src, (J, t) = _solve_faces(V, F, np.array([False, False, False, True]))
    # f2 (b, a, y) is solved as (b, m, y) and (m, a, y); the sliver is left out
    assert sorted(map(tuple, S.tolist())) == sorted([(0, 2, 4), (2, 1, 4), (1, 2, 3), (2, 0, 3)])
    assert sorted(src.tolist()) == [0, 0, 1, 2]
    assert J.tolist() == [[2, 0, 1, 3]] and np.allclose(t, [0.5])
    # no degenerate face: the faces as they are
    S, src, (J, _) = _solve_faces(V, F[:3], np.zeros(3, dtype=bool))
    assert np.array_equal(S, F[:3]) and len(J) == 0


def test_a_t_junction_sliver_neither_cracks_nor_overlaps_the_layout():
    # left out of the solve, the sliver would leave a free slit between f2 and the faces at m;
    # closed, the flat square lays out in one piece, m on the edge a-b but for a hair
    # (SLIVER_LIFT of it) towards the faces at m, so the sliver is positive in the layout
    from seamcrafter.flatten import SLIVER_LIFT

    V, F = _t_junction_square()
    uv, rep, _ = unwrap(V, F, np.zeros((0, 2), dtype=np.int64))
    s = evaluate(V, F, uv).scores
    assert s.islands == 1 and s.distortion < 10 * SLIVER_LIFT and s.flipped_fraction == 0 and s.overlap_fraction == 0
    a, b, m = uv[3, 0], uv[3, 1], uv[3, 2]  # the sliver's corners
    ab = np.linalg.norm(b - a)
    assert np.linalg.norm(m - (a + b) / 2) == pytest.approx(SLIVER_LIFT * ab, rel=1e-6)
    cross = (b - a)[0] * (m - a)[1] - (b - a)[1] * (m - a)[0]
    assert cross > 0  # the sliver (a, b, m) runs counter-clockwise, as its neighbours do


def test_a_sphere_with_t_junction_slivers_unwraps_as_the_sphere_does():
    # 40 T-junctions closed by zero-area slivers on an icosphere (benchmarks/defects.py makes
    # them): creases, the solve and the overlap checks all see through them (before: 42
    # islands on a bigger sphere where the sphere alone has 3)
    import importlib.util
    from pathlib import Path

    import trimesh

    from seamcrafter.geometric import geometric_seams

    spec = importlib.util.spec_from_file_location("defects", Path(__file__).resolve().parents[1] / "benchmarks" / "defects.py")
    defects = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(defects)
    s = trimesh.creation.icosphere(subdivisions=3)
    V, F = defects.split_with_slivers(s.vertices, s.faces, 40, np.random.default_rng(0))
    seams, _ = geometric_seams(V, F)
    uv, rep, _ = unwrap(V, F, seams)
    plain_seams, _ = geometric_seams(s.vertices, s.faces)
    plain = evaluate(s.vertices, s.faces, unwrap(s.vertices, s.faces, plain_seams)[0]).scores
    got = evaluate(V, F, uv).scores
    assert (F.max() + 1, len(F)) == (len(s.vertices) + 40, len(s.faces) + 80)
    assert got.flipped_fraction == 0 and got.overlap_fraction == 0
    assert got.islands <= plain.islands + 1


def test_a_zero_area_face_hanging_off_an_edge_joins_the_island_there():
    # a square of two triangles, and a zero-area face (a, c, m) on its diagonal a-c (m the
    # diagonal's midpoint): glued to nothing (the diagonal is non-manifold now), it was an
    # island of its own; laid onto the diagonal it joins the square, with zero area
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0]], float)
    F = np.array([[0, 1, 2], [0, 2, 3], [0, 2, 4]])
    uv, rep, _ = unwrap(V, F, np.zeros((0, 2), dtype=np.int64))
    s = evaluate(V, F, uv).scores
    assert s.islands == 1 and rep.islands == 1
    assert s.flipped_fraction == 0 and s.overlap_fraction == 0 and s.distortion < 1e-12
    a, c, m = uv[2]
    assert np.allclose(a, uv[0, 0]) and np.allclose(c, uv[0, 2]) and np.allclose(m, (a + c) / 2)


def test_a_layout_overlapping_at_two_places_gives_a_split_site_for_each(shapes):
    """A strip laid along a prolate cycloid (x = t - 2 sin t, y = -2 cos t) crosses itself once
    in each of its two loops, and nowhere flips. The raster's seeds name both crossings: the
    first to split at, and one pair in each loop for the repair to split at in the same round."""
    from seamcrafter.metrics import face_geometry
    from seamcrafter.repair import _bad_pieces
    from seamcrafter.solvers import _signed_areas

    n = 240
    V, F = shapes.grid(n, 1)  # vertex (i, j): j * (n + 1) + i
    t = np.linspace(0.6, 6 * np.pi - 0.6, n + 1)  # loops about t = 2 pi and 4 pi
    centre = np.stack([t - 2 * np.sin(t), -2 * np.cos(t)], axis=1)
    tangent = np.stack([1 - 2 * np.cos(t), 2 * np.sin(t)], axis=1)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    uv = np.concatenate([centre - 0.1 * normal, centre + 0.1 * normal])
    assert (_signed_areas(uv, F) > 0).all()
    V = V * [0.1, 0.2, 0.0]  # a straight strip in 3D, as long as the curve about
    piece = (np.arange(len(F)), F, uv, False, 0, 0)
    bad = _bad_pieces([piece], face_geometry(V, F).area, len(F), UnwrapOptions(), V[F].mean(axis=1))
    fa, fb, offenders, sites, rastered = bad[0]
    assert rastered is True
    loop = np.arange(len(F)) // 2  # the cell along the strip: faces 2i and 2i + 1 are cell i
    first = np.abs(t[loop] - 2 * np.pi) < np.pi  # about the first loop, else the second
    assert len(sites) == 2
    assert {bool(first[a]) for a, b in sites} == {True, False}
    for a, b in sites:  # each site pairs two faces of one loop, far apart along the strip
        assert first[a] == first[b] and abs(int(loop[a]) - int(loop[b])) > n // 6
    assert (fa, fb) == tuple(sites[0])
    # the repair splits at one place in its first round (one split often lets the others go),
    # and at every place from round raster_sites_from_round (1) on
    from seamcrafter.repair import _repair_round
    from seamcrafter.unwrap import UnwrapReport, flatten_islands

    st = flatten_islands(V, F, np.zeros((0, 2), dtype=np.int64), UnwrapOptions(method="lscm"))
    for round_no, n_parts in ((0, 2), (1, 3)):
        flat, _, _, _ = _repair_round(V, F, [piece], {0: bad[0]}, round_no, st.links, st.joined.copy(), st.degenerate,
                                      UnwrapOptions(method="lscm"), UnwrapReport(), len(F))
        assert len(flat) == n_parts


def test_a_patch_crushed_to_a_flip_is_cut_off_not_the_island_halved(shapes):
    """A flat 12 x 12 grid laid out as it lies, but for one vertex pulled across its
    neighbour's edge: two faces flip and those about them are crushed. The repair cuts that
    patch (the crushed faces and one ring) off the island, and the rest, whole, flattens flat
    again; with crushed_max_share 0 it halves the island instead."""
    from seamcrafter.repair import _crushed_region, _LinkIndex, _repair_round
    from seamcrafter.unwrap import UnwrapReport, flatten_islands

    V, F = shapes.grid(12, 12)
    for share, n_parts in ((0.1, 2), (0.0, 2)):
        opt = UnwrapOptions(method="lscm", crushed_max_share=share)
        st = flatten_islands(V, F, np.zeros((0, 2), dtype=np.int64), opt)
        faces, Fl, uv, *_ = st.pieces[0]
        uv = uv.copy()
        v = 6 * 13 + 6  # the middle vertex, pulled past vertex (7, 6)
        w = Fl[np.argwhere(F == v)[0][0], np.argwhere(F == v)[0][1]]
        w7 = Fl[np.argwhere(F == v + 1)[0][0], np.argwhere(F == v + 1)[0][1]]
        uv[w] = uv[w7] + 0.3 * (uv[w7] - uv[w])
        from seamcrafter.solvers import _signed_areas
        flipped = np.flatnonzero(_signed_areas(uv, Fl) <= 0)
        assert 1 <= len(flipped) <= 6
        piece = (faces, Fl, uv, True, len(flipped), 0)
        index = _LinkIndex(st.links, len(F))
        region = _crushed_region(V, F, piece, st.links, st.joined, st.degenerate, index, 0.3, 0.1)
        assert region is not None and region[np.isin(faces, faces[flipped])].all()
        assert region.sum() <= 0.1 * len(F)
        assert np.isin(F[faces[region]], [v]).any()  # the patch is about the pulled vertex
        assert _crushed_region(V, F, piece, st.links, st.joined, st.degenerate, index, 0.3, 0.001) is None
        bad = {0: (int(faces[flipped[0]]), None, faces[flipped])}
        flat, new, _, _ = _repair_round(V, F, [piece], bad, 0, st.links, st.joined.copy(), st.degenerate, opt,
                                        UnwrapReport(), len(F))
        sizes = sorted(len(x[0]) for x in flat)
        assert len(flat) == n_parts and all(x[4] == 0 for x in flat)
        if share:
            assert sizes[0] == region.sum()  # the patch, and the rest of the island whole
        else:
            assert sizes[0] >= 0.25 * len(F)  # halved: each side at least a quarter


def test_the_overlap_raster_of_pieces_that_cover_no_pixel_centre_finds_nothing():
    # zero-area pieces (a face collapsed to a segment) give the rasteriser spans, all empty
    from seamcrafter.repair import _overlapping_pieces

    corner_uv = np.array([[[0.0, 0.0], [1.0, 1.0], [0.5, 0.5]], [[2.0, 2.0], [3.0, 3.0], [2.5, 2.5]]])
    assert _overlapping_pieces(corner_uv, [(np.array([0]),), (np.array([1]),)], 64) == {}


def test_faces_stacked_many_times_over_unwrap_as_that_many_flat_sheets(shapes):
    # a grid whose faces are all given 40 times over (the same vertex ids): every inner edge
    # carries 80 faces, past the table of pairs, and its faces pair copy by copy, so the
    # copies make 40 sheets, each the grid laid flat, packed apart
    V, F = shapes.grid(6)
    k = 40
    Fk = np.concatenate([F] * k)
    uv, rep, _ = unwrap(V, Fk, NO_SEAMS)
    assert_valid_layout(uv, len(Fk))
    s = evaluate(V, Fk, uv).scores
    assert rep.islands == s.islands == k
    assert s.flipped_fraction == 0 and s.overlap_fraction == 0 and s.distortion < 1e-9
    from seamcrafter.topology import uv_islands

    _, lab = uv_islands(Fk, uv)
    assert (lab.reshape(k, len(F)) == lab.reshape(k, len(F))[:, :1]).all()  # copy i: one island


def test_zero_area_faces_stacked_on_an_edge_all_join_the_island_there():
    # the square and its zero-area face on the diagonal (above), the face given 300 times: each
    # copy is laid onto the diagonal (each edge's first face of a real island found once for
    # all of them, not by listing the edge's faces for each)
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0]], float)
    F = np.array([[0, 1, 2], [0, 2, 3]] + [[0, 2, 4]] * 300)
    uv, rep, _ = unwrap(V, F, NO_SEAMS)
    s = evaluate(V, F, uv).scores
    assert s.islands == 1 and rep.islands == 1
    assert s.flipped_fraction == 0 and s.overlap_fraction == 0
    assert np.allclose(uv[2:, 0], uv[0, 0]) and np.allclose(uv[2:, 1], uv[0, 2])
    assert np.allclose(uv[2:, 2], (uv[0, 0] + uv[0, 2]) / 2)


def test_texel_off_of_a_piece_by_hand():
    # the unit square's two triangles, the second's far corner pulled in to (5/8, 5/8) in UV:
    # area ratios 8/5 and 2/5 against the piece's (docs/metrics.md), the second off 2x: half
    from seamcrafter.flatten import _texel_off

    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    F = np.array([[0, 1, 3], [1, 2, 3]])
    uv = np.array([[0, 0], [1, 0], [0.625, 0.625], [0, 1]], dtype=float)
    assert _texel_off(uv, V, F) == pytest.approx(0.5)
    assert _texel_off(V[:, :2], V, F) == 0.0
    uv[2] = [0.5, 0.5]  # the second collapsed: off, and the first at 2x exactly is not
    assert _texel_off(uv, V, F) == pytest.approx(0.5)


def test_area_distortion_of_pieces_by_hand():
    # the unit square's two triangles (3D areas 1/2), the second's far corner pulled in to
    # (5/8, 5/8) in UV: UV areas 1/2 and 1/8, ratios to the piece's (5/8 : 1) 1.6 and 0.4, so
    # max(r, 1/r) 1.6 and 2.5, mean 2.05; the same square laid flat: 1; a collapsed face: 10
    from seamcrafter.flatten import _area_distortion_grouped

    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    F = np.array([[0, 1, 3], [1, 2, 3]])
    uv = np.array([[0, 0], [1, 0], [0.625, 0.625], [0, 1]], dtype=float)
    Vs = np.concatenate([V, V, V])
    uvs = np.concatenate([uv, V[:, :2], np.array([[0, 0], [1, 0], [0.5, 0.5], [0, 1]])])
    Fs = np.concatenate([F, F + 4, F + 8])
    d = _area_distortion_grouped(uvs, Vs, Fs, np.repeat([0, 1, 2], 2), 3)
    assert d[0] == pytest.approx(2.05) and d[1] == pytest.approx(1.0)
    # third: UV areas 1/2 and 0 -> ratios 2 and 0: (2 + 10) / 2
    assert d[2] == pytest.approx(6.0)


def test_a_piece_whose_conformal_map_keeps_areas_keeps_it(shapes):
    # a developable piece (z = f(x) over a grid: planar strips) flattens isometrically under
    # LSCM, area distortion 1: with conformal_max_area_distortion it keeps that map, exactly the
    # LSCM-only one; a hemisphere's conformal map shrinks its rim, so it still gets ARAP
    from seamcrafter.unwrap import flatten_islands

    V, F = shapes.grid(8)
    V = V.astype(float)
    V[:, 2] = 0.08 * V[:, 0] ** 2
    none = np.zeros((0, 2), dtype=np.int64)
    kept = flatten_islands(V, F, none, UnwrapOptions(conformal_max_area_distortion=1.05)).pieces[0][2]
    lscm_only = flatten_islands(V, F, none, UnwrapOptions(arap_iterations=0)).pieces[0][2]
    arap = flatten_islands(V, F, none, UnwrapOptions(conformal_max_area_distortion=None)).pieces[0][2]
    assert np.array_equal(kept, lscm_only) and not np.array_equal(kept, arap)

    Vh, Fh = shapes.icosphere(3)
    keep = Vh[Fh].mean(axis=1)[:, 2] > 0.0
    used, Fh = np.unique(Fh[keep], return_inverse=True)
    Vh, Fh = Vh[used], Fh.reshape(-1, 3)
    kept = flatten_islands(Vh, Fh, none, UnwrapOptions(conformal_max_area_distortion=1.05)).pieces[0][2]
    arap = flatten_islands(Vh, Fh, none, UnwrapOptions(conformal_max_area_distortion=None)).pieces[0][2]
    lscm_only = flatten_islands(Vh, Fh, none, UnwrapOptions(arap_iterations=0)).pieces[0][2]
    assert np.array_equal(kept, arap) and not np.array_equal(kept, lscm_only)


def test_an_island_stretched_in_area_is_relaxed_flip_free(shapes):
    # a flat 6 x 6 grid laid out with u = x (1 + x / 3): flip-free, its area scale 1 to 5 across
    # it, area distortion far over 1.25; SLIM's iterations take it towards the isometry
    from seamcrafter.flatten import _area_distortion_grouped
    from seamcrafter.solvers import _n_flipped
    from seamcrafter.unwrap import _relax_area

    V, F = shapes.grid(6)
    V = V.astype(float)
    uv = np.stack([V[:, 0] * (1 + V[:, 0] / 3), V[:, 1]], axis=1)
    one = np.zeros(len(F), dtype=np.int64)
    before = _area_distortion_grouped(uv, V, F, one, 1)[0]
    assert before > 1.25
    piece = (np.arange(len(F)), F, uv, False, 0, 0)
    area = np.full(len(F), 0.5)
    args = (F, np.arange(len(V)), np.zeros(len(F), dtype=bool), area, len(F), UnwrapOptions(), V[F].mean(axis=1))
    (relaxed,) = _relax_area(V, [piece], *args, set())
    after = _area_distortion_grouped(relaxed[2], V, F, one, 1)[0]
    assert after < before - 0.1 and _n_flipped(relaxed[2], F) == 0
    # under the bar, or folded (the repair's job), or looked at before: left as it is
    assert _relax_area(V, [piece], *args[:5], UnwrapOptions(relax_above_area_distortion=10.0), args[6], set())[0] is piece
    folded = (piece[0], F, uv, False, 1, 0)
    assert _relax_area(V, [folded], *args, set())[0] is folded
    seen = set()
    _relax_area(V, [piece], *args, seen)
    assert _relax_area(V, [piece], *args, seen)[0] is piece


def test_an_island_smearing_its_texture_is_relaxed_by_arap_on_the_angle_only_path(shapes):
    # the same stretched grid under the lscm method: SLIM never runs there (angles alone), but
    # relax_with="arap" (predict's path for big meshes) takes it towards the isometry, and
    # lowers the share of it off 2x in texel density
    from seamcrafter.flatten import _area_distortion_grouped, _texel_off
    from seamcrafter.unwrap import _relax_area

    V, F = shapes.grid(6)
    V = V.astype(float)
    uv = np.stack([V[:, 0] * (1 + V[:, 0] / 3), V[:, 1]], axis=1)
    piece = (np.arange(len(F)), F, uv, False, 0, 0)
    one = np.zeros(len(F), dtype=np.int64)
    args = (F, np.arange(len(V)), np.zeros(len(F), dtype=bool), np.full(len(F), 0.5), len(F))
    lscm = UnwrapOptions(method="lscm")
    assert _relax_area(V, [piece], *args, lscm, V[F].mean(axis=1), set())[0] is piece
    (relaxed,) = _relax_area(V, [piece], *args, replace(lscm, relax_with="arap"), V[F].mean(axis=1), set())
    assert _texel_off(uv, V, F) > 0.05 and _texel_off(relaxed[2], V, F) < _texel_off(uv, V, F)
    assert _area_distortion_grouped(relaxed[2], V, F, one, 1)[0] < _area_distortion_grouped(uv, V, F, one, 1)[0]
