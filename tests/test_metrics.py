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

from seamcrafter.metrics import evaluate, packing_fill, singular_values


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
        want_sd = sig[0] ** 2 + sig[1] ** 2 + sig[0] ** -2 + sig[1] ** -2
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
    # only the grid is measured
    assert s.distortion == pytest.approx(0.0, abs=1e-12)
    assert s.symmetric_dirichlet == pytest.approx(4.0, abs=1e-12)
    assert not ev.measured[-1]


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
