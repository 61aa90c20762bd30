"""metrics.evaluate against hand-computed answers.

Reminder of the definitions (metrics.py docstrings, field-notes "The metrics, precisely"):
per face J is the 3D->UV Jacobian after each island's UV area is scaled to its 3D area;
distortion = area-weighted mean of |s1^2 - s2^2|; symmetric Dirichlet = area-weighted mean of
s1^2 + s2^2 + 1/s1^2 + 1/s2^2 (4 for an isometry); flipped = det J < 0 after the island's
orientation is fixed; overlap = share of covered pixel centres covered twice or more.
"""

import math

import numpy as np
import pytest

from seamcrafter.metrics import Scores, dominates, evaluate, packing_fill, singular_values


def rotation2d(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


# ----------------------------------------------------------------------------------------------
# isometric layouts
# ----------------------------------------------------------------------------------------------


def test_planar_grid_with_its_own_xy_as_uv_is_isometric(shapes):
    V, F = shapes.grid(4)
    s = evaluate(V, F, shapes.xy_uv(V, F)).scores
    assert s.faces == 32
    assert s.islands == 1
    assert s.distortion == pytest.approx(0.0, abs=1e-12)
    assert s.symmetric_dirichlet == pytest.approx(4.0, abs=1e-12)
    assert s.flipped_fraction == 0.0
    assert s.overlap_fraction == 0.0
    # only the open boundary is a seam: 4 sides x 4 edges = 16 edges of length 1, over sqrt(area 16)
    assert s.seam_edges == 16
    assert s.seam_length == pytest.approx(16 / 4)


@pytest.mark.parametrize("theta, scale, shift", [(0.7, 3.7, (5.0, -2.0)), (-2.1, 0.01, (0.0, 0.0)), (math.pi, 250.0, (-1e3, 7.0))])
def test_isometry_survives_rotating_and_uniformly_scaling_the_uvs(shapes, theta, scale, shift):
    # islands are rescaled to their 3D area, so a similarity of the UVs changes nothing
    V, F = shapes.grid(4, 3, spacing=0.5)
    uv = shapes.xy_uv(V, F) @ rotation2d(theta).T * scale + np.asarray(shift)
    s = evaluate(V, F, uv).scores
    assert s.distortion == pytest.approx(0.0, abs=1e-9)
    assert s.symmetric_dirichlet == pytest.approx(4.0, abs=1e-9)
    assert s.flipped_fraction == 0.0
    assert s.overlap_fraction == 0.0


def test_mirrored_island_is_not_counted_as_flipped(shapes):
    # u -> -u reverses every triangle's UV orientation; the island is mirrored back before measuring
    V, F = shapes.grid(3)
    uv = shapes.xy_uv(V, F)
    uv[..., 0] *= -1.0
    ev = evaluate(V, F, uv)
    assert ev.scores.flipped_fraction == 0.0
    assert not ev.flipped.any()
    assert ev.scores.distortion == pytest.approx(0.0, abs=1e-12)
    assert ev.scores.symmetric_dirichlet == pytest.approx(4.0, abs=1e-12)


# ----------------------------------------------------------------------------------------------
# a stretched triangle, by hand
# ----------------------------------------------------------------------------------------------


def test_right_triangle_stretched_2_by_1_in_uv():
    # 3D: right triangle (0,0),(1,0),(0,1), area 1/2.  UV: the same stretched by (2, 1), area 1.
    # Area normalisation scales the UVs by sqrt(1/2 / 1), so J = diag(2, 1) / sqrt(2):
    #   sigma1^2 = 4/2 = 2, sigma2^2 = 1/2
    #   distortion = |2 - 1/2| = 1.5
    #   symmetric Dirichlet = 2 + 1/2 + 1/2 + 2 = 5
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    F = np.array([[0, 1, 2]])
    uv = (V[:, :2] * [2.0, 1.0])[F]
    ev = evaluate(V, F, uv)
    assert ev.scores.distortion == pytest.approx(1.5, rel=1e-12)
    assert ev.scores.symmetric_dirichlet == pytest.approx(5.0, rel=1e-12)
    assert ev.face_distortion.tolist() == pytest.approx([1.5], rel=1e-12)
    assert ev.scores.flipped_fraction == 0.0
    assert ev.scores.islands == 1
    # the triangle's perimeter 2 + sqrt(2), over sqrt(area 1/2)
    assert ev.scores.seam_length == pytest.approx((2 + math.sqrt(2)) / math.sqrt(0.5))


def test_distortion_is_an_area_weighted_mean_over_islands():
    # island A: unit square (area 1), isometric -> 0 / SD 4
    # island B: the (2,1)-stretched right triangle above (area 1/2) -> 1.5 / SD 5
    # distortion = (1 * 0 + 0.5 * 1.5) / 1.5 = 0.5 ; SD = (1 * 4 + 0.5 * 5) / 1.5 = 13/3
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [5, 0, 0], [6, 0, 0], [5, 1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]])
    uv = V[:, :2][F].copy()
    uv[2] = [[10, 0], [12, 0], [10, 1]]
    s = evaluate(V, F, uv).scores
    assert s.islands == 2
    assert s.distortion == pytest.approx(0.5, rel=1e-12)
    assert s.symmetric_dirichlet == pytest.approx(13 / 3, rel=1e-12)


def test_closed_form_singular_values_match_numpy_svd():
    rng = np.random.default_rng(7)
    J = rng.normal(size=(200, 2, 2))
    s1, s2, det = singular_values(J)
    ref = np.linalg.svd(J, compute_uv=False)
    assert np.allclose(s1, ref[:, 0], rtol=1e-10, atol=1e-12)
    assert np.allclose(s2, ref[:, 1], rtol=1e-10, atol=1e-12)
    assert np.allclose(det, np.linalg.det(J), rtol=1e-10, atol=1e-12)


def test_single_random_triangle_matches_an_independent_jacobian():
    # Independent route: the linear map A (2x3) with A @ [e1 e2] = [w1 w2] on the triangle's plane
    # is A = W (E^T E)^-1 E^T; its singular values are the Jacobian's. Scale by sqrt(A3 / Auv).
    rng = np.random.default_rng(11)
    for _ in range(50):
        P = rng.normal(size=(3, 3))
        U = rng.normal(size=(3, 2))
        E = np.stack([P[1] - P[0], P[2] - P[0]], axis=1)  # 3 x 2
        W = np.stack([U[1] - U[0], U[2] - U[0]], axis=1)  # 2 x 2
        if np.linalg.det(W) < 0:  # keep the UV triangle counter-clockwise
            U[:, 0] *= -1
            W = np.stack([U[1] - U[0], U[2] - U[0]], axis=1)
        a3 = 0.5 * np.linalg.norm(np.cross(E[:, 0], E[:, 1]))
        auv = 0.5 * abs(np.linalg.det(W))
        A = W @ np.linalg.inv(E.T @ E) @ E.T * math.sqrt(a3 / auv)
        sig = np.linalg.svd(A, compute_uv=False)
        want_dist = abs(sig[0] ** 2 - sig[1] ** 2)
        # a face's energy counts at most SYMMETRIC_DIRICHLET_CAP (100: a 10x stretch)
        want_sd = min(sig[0] ** 2 + sig[1] ** 2 + sig[0] ** -2 + sig[1] ** -2, 100.0)
        s = evaluate(P, np.array([[0, 1, 2]]), U[None]).scores
        assert s.distortion == pytest.approx(want_dist, rel=1e-8, abs=1e-10)
        assert s.symmetric_dirichlet == pytest.approx(want_sd, rel=1e-8)
        assert s.flipped_fraction == 0.0


# ----------------------------------------------------------------------------------------------
# flips
# ----------------------------------------------------------------------------------------------


def fan_with_centre_pushed_out():
    """Unit square split into 4 triangles around its centre c; in UV, c is moved to (0.5, -0.5).

    Signed UV areas (x2): bottom [p00, p10, c] = -0.5  (flipped)
                          right  [p10, p11, c] = +0.5
                          top    [p11, p01, c] = +1.5
                          left   [p01, p00, c] = +0.5
    Total is positive, so the island is not mirrored: exactly 1 of 4 faces is flipped.
    """
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0]], dtype=float)
    F = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    P = V[:, :2].copy()
    P[4] = [0.5, -0.5]
    return V, F, P[F]


def test_one_face_folded_over_inside_an_island_is_flipped():
    V, F, uv = fan_with_centre_pushed_out()
    ev = evaluate(V, F, uv)
    assert ev.scores.islands == 1
    assert ev.scores.flipped_fraction == pytest.approx(1 / 4)
    assert ev.flipped.tolist() == [True, False, False, False]


def test_folded_face_stays_the_flipped_one_when_the_island_is_mirrored():
    # mirrored: raw signs are +,-,-,- ; the island's total is negative so it is mirrored back
    V, F, uv = fan_with_centre_pushed_out()
    uv[..., 0] *= -1
    ev = evaluate(V, F, uv)
    assert ev.scores.flipped_fraction == pytest.approx(1 / 4)
    assert ev.flipped.tolist() == [True, False, False, False]


def test_flipped_fraction_counts_one_reversed_face_in_a_grid(shapes):
    # one face's winding reversed in 3D (F row [a, b, d] -> [a, d, b]) with its corner UVs kept:
    # its UV corners still agree with its neighbours (same island) but run clockwise -> 1 of 18
    V, F = shapes.grid(3)
    F = F.copy()
    F[4] = F[4][[0, 2, 1]]
    ev = evaluate(V, F, shapes.xy_uv(V, F))
    assert ev.scores.islands == 1
    assert ev.scores.flipped_fraction == pytest.approx(1 / 18)
    assert np.flatnonzero(ev.flipped).tolist() == [4]


# ----------------------------------------------------------------------------------------------
# overlap
# ----------------------------------------------------------------------------------------------


def two_triangles(uv_second_offset):
    """Two separate unit right triangles in 3D, both with UV (0,0),(1,0),(0,1) + offset for the second."""
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [3, 0, 0], [4, 0, 0], [3, 1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [3, 4, 5]])
    tri = np.array([[0, 0], [1, 0], [0, 1]], dtype=float)
    return V, F, np.stack([tri, tri + np.asarray(uv_second_offset)])


def two_squares(uv_second_offset):
    """Two separate unit squares in 3D (two triangles each), both with UV [0, 1]^2 + offset for the second."""
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    V = np.concatenate([V, V + [5, 0, 0]])
    F = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    uv = V[:, :2][F].copy()
    uv[2:] += np.asarray(uv_second_offset, dtype=float) - [5.0, 0.0]
    return V, F, uv


def test_two_identical_uv_triangles_overlap_completely():
    V, F, uv = two_triangles((0.0, 0.0))
    s = evaluate(V, F, uv).scores
    assert s.islands == 2
    assert s.overlap_fraction == 1.0


def test_two_triangles_side_by_side_do_not_overlap():
    V, F, uv = two_triangles((1.5, 0.0))
    assert evaluate(V, F, uv).scores.overlap_fraction == 0.0


def test_two_triangles_sharing_a_uv_edge_do_not_overlap():
    # second triangle (1,0),(1,1),(0,1) fills the other half of the unit square: they meet on the diagonal
    V, F, _ = two_triangles((0.0, 0.0))
    uv = np.array([[[0, 0], [1, 0], [0, 1]], [[1, 0], [1, 1], [0, 1]]], dtype=float)
    assert evaluate(V, F, uv).scores.overlap_fraction == 0.0


def test_half_overlapping_squares_overlap_a_third_of_the_covered_area():
    # two unit squares in UV, the second shifted by 0.5 in u: covered 1.5, doubly covered 0.5 -> 1/3
    V, F, uv = two_squares((0.5, 0.0))
    s = evaluate(V, F, uv).scores
    assert s.islands == 2
    assert s.overlap_fraction == pytest.approx(1 / 3, abs=2e-3)


def test_a_square_fills_its_bounding_square_and_a_triangle_half_of_it():
    V, F, _ = two_triangles((0.0, 0.0))
    square = np.array([[[0, 0], [1, 0], [0, 1]], [[1, 0], [1, 1], [0, 1]]], dtype=float)
    assert evaluate(V, F, square).scores.packing_fill == 1.0
    one = two_triangles((0.0, 0.0))[2][:1]
    # the pixel centres under the diagonal of a 1024 grid: (1024 * 1023 / 2) of 1024^2
    assert packing_fill(one) == pytest.approx(0.5, abs=1e-3)


def test_two_squares_side_by_side_fill_half_their_bounding_square_and_overlap_counts_once():
    # a 2 x 1 layout: its bounding square is 2 x 2
    V, F, uv = two_squares((1.0, 0.0))
    assert evaluate(V, F, uv).scores.packing_fill == pytest.approx(0.5, abs=1e-3)
    V, F, uv = two_squares((0.5, 0.0))  # now the second overlaps the first by half: 1.5 of the 1.5 x 1.5 square
    s = evaluate(V, F, uv).scores
    assert s.packing_fill == pytest.approx(1.5 / 1.5**2, abs=2e-3)
    assert s.overlap_fraction == pytest.approx(1 / 3, abs=2e-3)


# ----------------------------------------------------------------------------------------------
# degenerate input
# ----------------------------------------------------------------------------------------------


def test_degenerate_3d_face_is_counted_and_left_out_of_the_means(shapes):
    # grid(2) plus a needle: vertices 0, 1, 2 lie on one line (y = 0). Its corner UVs agree with the
    # grid's, so it sits in the grid's island; it must not disturb distortion 0 / SD 4.
    V, F = shapes.grid(2)
    F = np.concatenate([F, [[0, 1, 2]]])
    ev = evaluate(V, F, shapes.xy_uv(V, F))
    s = ev.scores
    assert s.faces == 9
    assert s.degenerate_faces == 1
    assert s.islands == 1
    assert s.degenerate_islands == 0
    assert s.distortion == pytest.approx(0.0, abs=1e-12)
    assert s.symmetric_dirichlet == pytest.approx(4.0, abs=1e-12)
    assert s.flipped_fraction == 0.0
    assert s.zero_area_uv_faces == 0
    assert not ev.measured[8] and ev.measured[:8].all()
    assert np.isnan(ev.face_distortion[8])


@pytest.mark.parametrize("collapse", ["point", "line"])
def test_island_collapsed_to_zero_uv_area_is_a_degenerate_island(shapes, collapse):
    # grid(2) (isometric) plus a separate triangle whose three UV corners coincide or are collinear
    V, F = shapes.grid(2)
    n = len(V)
    V = np.concatenate([V, [[5, 0, 0], [6, 0, 0], [5, 1, 0]]])
    F = np.concatenate([F, [[n, n + 1, n + 2]]])
    uv = shapes.xy_uv(V, F)
    uv[-1] = [[0.5, 0.5]] * 3 if collapse == "point" else [[7, 0], [8, 0], [9, 0]]
    ev = evaluate(V, F, uv)
    s = ev.scores
    assert s.islands == 2
    assert s.degenerate_islands == 1
    assert s.degenerate_faces == 0
    # only the grid is measured for the paper's distortion
    assert s.distortion == pytest.approx(0.0, abs=1e-12)
    assert not ev.measured[-1]
    # the stretch metrics see the collapsed island (area 1/2 beside the grid's 4): no texel
    # density at all there -- off 2x, area distortion at the clip (10), energy at the cap (100)
    assert s.texel_off_2x == pytest.approx(0.5 / 4.5, rel=1e-12)
    assert s.area_distortion_worst == pytest.approx(10.0, rel=1e-12)
    assert s.area_distortion_mean == pytest.approx((4 * 1.0 + 0.5 * 10.0) / 4.5, rel=1e-12)
    assert s.symmetric_dirichlet == pytest.approx((4 * 4.0 + 0.5 * 100.0) / 4.5, rel=1e-12)


def test_faces_without_uv_are_left_out_and_lower_the_coverage(shapes):
    V, F = shapes.grid(2)  # 8 faces
    uv = shapes.xy_uv(V, F)
    uv[[1, 6]] = np.nan
    ev = evaluate(V, F, uv)
    assert ev.scores.uv_coverage == pytest.approx(6 / 8)
    assert ev.island_of_face[[1, 6]].tolist() == [-1, -1]
    assert ev.scores.distortion == pytest.approx(0.0, abs=1e-12)


def test_zero_area_uv_face_inside_a_good_island_is_counted(shapes):
    # fan around the centre of a unit square; the centre's UV is put on corner p00, so the two
    # triangles touching p00 ([p00,p10,c] and [p01,p00,c]) get zero UV area, the others are fine
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0]], dtype=float)
    F = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    P = V[:, :2].copy()
    P[4] = P[0]
    s = evaluate(V, F, P[F]).scores
    assert s.zero_area_uv_faces == 2
    assert s.degenerate_islands == 0
    assert s.flipped_fraction == 0.0


def test_face_geometry_matches_numpys_cross_and_norm_exactly():
    """face_geometry's written-out cross product and norms give numpy's bits."""
    from seamcrafter.metrics import face_geometry

    rng = np.random.default_rng(3)
    V = rng.normal(size=(300, 3)) * 10.0 ** rng.integers(-6, 6, size=(300, 1))
    F = rng.integers(0, 300, size=(500, 3))
    g = face_geometry(V, F)
    e1, e2 = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    assert np.array_equal(g.area, 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1))
    assert np.array_equal(g.q1x, np.linalg.norm(e1, axis=1))


# ----------------------------------------------------------------------------------------------
# texel stretch
# ----------------------------------------------------------------------------------------------


def _squashed_square(c):
    """The unit square as two right triangles T1 (0,0),(1,0),(0,1) and T2 (1,0),(1,1),(0,1), 3D
    area 1/2 each; in UV T1 as it is and T2's corner (1,1) moved to (c, c): T2's UV area is
    (2c - 1) / 2, one island (the diagonal's UVs agree)."""
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    F = np.array([[0, 1, 3], [1, 2, 3]])
    uv = np.array([[[0, 0], [1, 0], [0, 1]], [[1, 0], [c, c], [0, 1]]], dtype=float)
    return V, F, uv


def test_texel_stretch_of_an_island_half_squashed_by_hand():
    # c = 5/8: UV areas 1/2 and 1/8, 3D 1/2 and 1/2. Normalised (UV area := 3D area 1, a
    # factor 8/5), the area ratios are r1 = 8/5 and r2 = 2/5. T2 is off 2x (2/5 < 1/2), T1 not:
    # off = 1/2. Area distortion: (1/2 * 8/5 + 1/2 * 5/2) / 1 = 2.05, worst = mean (one island)
    V, F, uv = _squashed_square(0.625)
    s = evaluate(V, F, uv).scores
    assert s.islands == 1 and s.flipped_fraction == 0
    assert s.texel_off_2x == pytest.approx(0.5, rel=1e-12)
    assert s.area_distortion_worst == pytest.approx(2.05, rel=1e-12)
    assert s.area_distortion_mean == pytest.approx(2.05, rel=1e-12)
    # T1 is a uniform scale by sqrt(8/5): energy 8/5 + 8/5 + 5/8 + 5/8 = 4.45; T2 from its SVD
    J2 = np.array([[0.625 - 1.0, -1.0], [0.625, 1.0]]) @ np.linalg.inv(np.array([[0.0, -1.0], [1.0, 1.0]]))
    sig = np.linalg.svd(J2 * math.sqrt(8 / 5), compute_uv=False)
    e2 = sig[0] ** 2 + sig[1] ** 2 + sig[0] ** -2 + sig[1] ** -2
    assert s.symmetric_dirichlet == pytest.approx((4.45 + e2) / 2, rel=1e-10)


def test_a_conformal_map_that_shrinks_half_the_island_scores_near_zero_distortion_but_not_stretch(shapes):
    # the blind spot these metrics are for: a strip [0, 2] x [0, 0.05] mapped by exp(z), which
    # is conformal (angles kept: |s1^2 - s2^2| is the mesh's discretisation error, 0.016 here,
    # under half predict's target) while its area scale e^(2x) grows 55x along the strip: most
    # of the surface is off 2x from the island's texel density
    V, F = shapes.exact_grid(200, 4)
    V = V * [2.0 / 200, 0.05 / 4, 0.0]
    z = np.exp(V[:, 0] + 1j * V[:, 1])
    uv = np.stack([z.real, z.imag], axis=1)[F]
    s = evaluate(V, F, uv).scores
    assert s.islands == 1 and s.flipped_fraction == 0
    assert s.distortion < 0.02
    assert s.texel_off_2x > 0.6 and s.area_distortion_worst > 3.0
    # the same strip laid out isometrically: no stretch at all
    iso = evaluate(V, F, shapes.xy_uv(V, F)).scores
    assert iso.texel_off_2x == 0 and iso.area_distortion_worst == pytest.approx(1.0)


def test_a_collapsed_face_inside_an_island_counts_at_the_clip_and_the_cap():
    # T2's third corner at (3/4, 3/4) in 3D (area 1/4) and on the diagonal in UV (area 0): the
    # island's UV area 1/2 for 3D area 3/4, so T1's ratio r1 = 3/2 (not off), T2's 0 (off):
    # off = (1/4) / (3/4) = 1/3; area distortion (1/2 * 3/2 + 1/4 * 10) / (3/4) = 13/3;
    # energy: T1 a uniform scale by sqrt(3/2), 3/2 + 3/2 + 2/3 + 2/3 = 13/3; T2 at the cap 100
    V, F, uv = _squashed_square(0.5)
    V[2] = [0.75, 0.75, 0]
    s = evaluate(V, F, uv).scores
    assert s.zero_area_uv_faces == 1 and s.degenerate_islands == 0
    assert s.texel_off_2x == pytest.approx(1 / 3, rel=1e-12)
    assert s.area_distortion_worst == pytest.approx(13 / 3, rel=1e-12)
    assert s.symmetric_dirichlet == pytest.approx((0.5 * 13 / 3 + 0.25 * 100) / 0.75, rel=1e-12)


def test_a_few_nearly_collapsed_faces_cannot_blow_the_energy_up(shapes):
    # a 10 x 10 isometric grid beside one needle of an island stretched 1e5 x 1 in UV: its own
    # energy is 2e10 (1e10 and 1e-10 after normalisation); capped at 100 it moves the mean by
    # its share of the area, no more
    V, F = shapes.exact_grid(10)
    n = len(V)
    V = np.concatenate([V, [[20, 0, 0], [21, 0, 0], [20, 1, 0]]])
    F = np.concatenate([F, [[n, n + 1, n + 2]]])
    uv = shapes.xy_uv(V, F)
    uv[-1] = [[0, 0], [1e5, 0], [0, 1]]
    s = evaluate(V, F, uv).scores
    assert s.symmetric_dirichlet == pytest.approx((100 * 4.0 + 0.5 * 100.0) / 100.5, rel=1e-9)
    assert s.area_distortion_worst == pytest.approx(1.0) and s.texel_off_2x == 0  # alone: uniform


def test_two_islands_worst_and_mean_area_distortion():
    # island A: the unit square isometric (area 1, distortion 1); island B: the squashed square
    # of 2.05 moved aside (area 1): worst 2.05, mean (1 + 2.05) / 2
    V, F, uv = _squashed_square(0.625)
    VA = V + [5, 0, 0]
    V2 = np.concatenate([V, VA])
    F2 = np.concatenate([F, F + 4])
    uv2 = np.concatenate([uv, VA[:, :2][F] + [10, 0]])
    s = evaluate(V2, F2, uv2).scores
    assert s.islands == 2
    assert s.area_distortion_worst == pytest.approx(2.05, rel=1e-12)
    assert s.area_distortion_mean == pytest.approx(3.05 / 2, rel=1e-12)
    assert s.texel_off_2x == pytest.approx(0.25, rel=1e-12)


def test_texel_stretch_ignores_similarities_and_mirrors_of_the_layout(shapes):
    V, F, uv = _squashed_square(0.625)
    base = evaluate(V, F, uv).scores
    for M, k in ((rotation2d(0.9) * 7.0, (3.0, -1.0)), (np.diag([-1.0, 1.0]) * 0.01, (0.0, 0.0))):
        s = evaluate(V, F, uv @ M.T + np.asarray(k)).scores
        for name in ("texel_off_2x", "area_distortion_worst", "area_distortion_mean", "symmetric_dirichlet"):
            assert getattr(s, name) == pytest.approx(getattr(base, name), rel=1e-9)


def _scores(**kw):
    base = dict(faces=10, uv_coverage=1.0, islands=5, distortion=0.1, symmetric_dirichlet=4.5, texel_off_2x=0.1,
                area_distortion_worst=1.3, area_distortion_mean=1.1, flipped_fraction=0.0, overlap_fraction=0.0,
                packing_fill=0.5, seam_length=1.0, seam_edges=10, degenerate_faces=0, degenerate_islands=0,
                zero_area_uv_faces=0)
    return Scores(**{**base, **kw})


def test_dominates_takes_its_metric_set():
    b = _scores()
    # the paper's rule: strictly lower distortion AND strictly fewer islands
    assert dominates(_scores(islands=4, distortion=0.09), b)
    assert not dominates(_scores(islands=5, distortion=0.09), b)  # as many islands: no
    # one metric alone (the ablation's single-metric rules)
    assert dominates(_scores(islands=9, distortion=0.09), b, metrics=("distortion",))
    assert dominates(_scores(islands=4, distortion=0.5), b, metrics=("islands",))
    # both, and texel stretch no worse: equal stretch passes, more stretch does not
    better = dict(islands=4, distortion=0.09)
    assert dominates(_scores(**better, texel_off_2x=0.1), b, no_worse=("texel_off_2x",))
    assert not dominates(_scores(**better, texel_off_2x=0.11), b, no_worse=("texel_off_2x",))
    # NaN never wins; an unknown name is an error, not a silent False
    assert not dominates(_scores(islands=4, distortion=float("nan")), b)
    with pytest.raises(ValueError, match="unknown metric"):
        dominates(b, b, metrics=("packing",))
