"""raster.coverage_counts: pixel-centre sampling with the half-open fill rule.

Pixel (i, j) -- column i, row j -- has its centre at (i + 0.5, j + 0.5); counts[j, i] says how
many triangles cover that centre.
"""

import numpy as np
import pytest

from seamcrafter.raster import coverage_counts, face_id_image, layout_transform


def unit_square_triangulation(shapes, n, rng=None, jitter=0.0, flip_diagonals=False):
    """n x n grid triangulation of [0, 1]^2 (interior vertices optionally jittered), as (t, 3, 2)."""
    V, F = shapes.grid(n, spacing=1.0 / n)
    P = V[:, :2].copy()
    if jitter:
        inner = ((P > 0) & (P < 1)).all(axis=1)
        P[inner] += rng.uniform(-jitter, jitter, (int(inner.sum()), 2)) / n
    if flip_diagonals:  # split each cell along the other diagonal: [a, b, c], [b, d, c]
        cells = F.reshape(-1, 2, 3)
        a, b, d, c = cells[:, 0, 0], cells[:, 0, 1], cells[:, 0, 2], cells[:, 1, 2]
        F = np.stack([np.stack([a, b, c], 1), np.stack([b, d, c], 1)], 1).reshape(-1, 3)
    return P[F]


def test_centres_on_a_shared_hypotenuse_go_to_exactly_one_of_the_two_triangles():
    # the 2 x 2 px square [2, 4] x [3, 5] split along its falling diagonal x + y = 7.
    # Centres: (2.5, 3.5) is below the diagonal; (3.5, 3.5) and (2.5, 4.5) lie ON it; (3.5, 4.5) above.
    # Half-open spans [x_left, x_right) give an on-diagonal centre to the triangle whose span starts
    # there, i.e. the upper-right one.
    lower = np.array([[[2.0, 3.0], [4.0, 3.0], [2.0, 5.0]]])
    upper = np.array([[[4.0, 3.0], [4.0, 5.0], [2.0, 5.0]]])
    lo, up = coverage_counts(lower, 8), coverage_counts(upper, 8)
    assert np.argwhere(lo).tolist() == [[3, 2]]  # (row, column) of centre (2.5, 3.5)
    assert np.argwhere(up).tolist() == [[3, 3], [4, 2], [4, 3]]
    both = coverage_counts(np.concatenate([lower, upper]), 8)
    assert both.sum() == 4 and both.max() == 1


def test_offset_grid_with_edges_through_pixel_centres_covers_each_centre_once(shapes):
    # [0.5, 9.5]^2 split into 3 x 3 cells of 3 px: every grid line x, y in {0.5, 3.5, 6.5, 9.5} and
    # every cell diagonal runs through pixel centres. Half-open: centres on the left/bottom border
    # (0.5) are in, centres on the right/top border (9.5) are out -> columns/rows 0..8 covered once.
    lo, hi, n = 0.5, 9.5, 3
    ii, jj = np.meshgrid(np.linspace(lo, hi, n + 1), np.linspace(lo, hi, n + 1))
    P = np.stack([ii.ravel(), jj.ravel()], axis=1)
    counts = coverage_counts(P[shapes.grid_faces(n, n)], 10)
    want = np.zeros((10, 10), dtype=np.int32)
    want[:9, :9] = 1
    assert np.array_equal(counts, want)


@pytest.mark.parametrize("flip", [False, True])
def test_triangulated_unit_square_covers_every_pixel_centre_exactly_once(shapes, flip):
    # grid lines at multiples of R / n; for n dividing R the diagonals run through pixel centres
    for n in (1, 2, 3, 4, 8):
        for R in (4, 8, 12, 16, 33, 64):
            tri = unit_square_triangulation(shapes, n, flip_diagonals=flip) * R
            counts = coverage_counts(tri, R)
            assert (counts == 1).all(), (n, R, np.unique(counts, return_counts=True))


def test_jittered_triangulations_of_the_unit_square_cover_every_centre_once(shapes):
    rng = np.random.default_rng(17)
    for trial in range(60):
        n = int(rng.integers(1, 9))
        R = int(rng.integers(4, 48))
        tri = unit_square_triangulation(shapes, n, rng=rng, jitter=0.3, flip_diagonals=bool(trial % 2))
        if trial % 3 == 0:
            tri = tri[:, ::-1]  # clockwise triangles count the same
        counts = coverage_counts(tri * R, R)
        assert (counts == 1).all(), (trial, n, R)


def test_stacked_triangles_are_counted_per_layer(shapes):
    tri = unit_square_triangulation(shapes, 2) * 16
    counts = coverage_counts(np.concatenate([tri, tri, tri]), 16)
    assert (counts == 3).all()


def test_zero_area_and_non_finite_triangles_cover_nothing():
    tris = np.array([
        [[1.0, 1.0], [5.0, 5.0], [9.0, 9.0]],  # collinear
        [[2.0, 2.0], [2.0, 2.0], [2.0, 2.0]],  # a point
        [[np.nan, 0.0], [4.0, 0.0], [0.0, 4.0]],
    ])
    assert coverage_counts(tris, 10).sum() == 0


def test_face_id_image_names_the_covering_triangle(shapes):
    # the unit square as two triangles [a,b,d] (below the diagonal) and [a,d,c] (above), 4 x 4 px
    tri = unit_square_triangulation(shapes, 1) * 4
    img = face_id_image(tri, 4)
    # centre (i+.5, j+.5) is below the diagonal y = x when j < i; a centre ON the diagonal (i == j)
    # starts the lower triangle's span [x = y, 4) and ends the upper one's [0, x = y): it is face 0
    want = [[0 if i >= j else 1 for i in range(4)] for j in range(4)]
    assert img.tolist() == want


def test_layout_transform_fits_the_bounding_square():
    pts = np.array([[2.0, 1.0], [4.0, 1.5], [3.0, 2.0]])
    origin, scale = layout_transform(pts, 100)
    # side = max(2, 1) = 2, centred on (3, 1.5) -> origin (2, 0.5), 50 px per unit
    assert origin.tolist() == [2.0, 0.5]
    assert scale == 50.0



def test_coverage_of_random_triangles_matches_a_point_in_triangle_count():
    """Random triangles (no pixel centre on an edge, almost surely): each centre is counted by
    exactly the triangles that contain it, as a brute-force inside test over every centre says."""
    rng = np.random.default_rng(7)
    R = 24
    tri = rng.uniform(-2, R + 2, size=(60, 3, 2))
    got = coverage_counts(tri, R)
    cx, cy = np.meshgrid(np.arange(R) + 0.5, np.arange(R) + 0.5)
    want = np.zeros((R, R), dtype=np.int64)
    for t in tri:
        a, b, c = t
        def side(p, q):
            return (q[0] - p[0]) * (cy - p[1]) - (q[1] - p[1]) * (cx - p[0])
        s1, s2, s3 = side(a, b), side(b, c), side(c, a)
        want += ((s1 > 0) & (s2 > 0) & (s3 > 0)) | ((s1 < 0) & (s2 < 0) & (s3 < 0))
    assert np.array_equal(got, want)
    assert want.sum() > 100  # the triangles do cover the grid


def test_a_sliver_of_next_to_no_area_covers_nothing():
    # a 8 x 8 px square of two triangles whose diagonal runs through the pixel centres
    # (i + 1/2, i + 1/2), and a face laid along that diagonal off it by rounding: the sliver
    # catches no centre (the square's faces own them); a thin triangle of real area still does
    from seamcrafter.raster import coverage_counts

    a, b, c, d = [0.5, 0.5], [8.5, 0.5], [8.5, 8.5], [0.5, 8.5]
    square = np.array([[a, b, c], [a, c, d]], dtype=float)
    for off in (1e-13, -1e-13):  # (below the diagonal it would catch the centres on it)
        sliver = np.array([[a, [4.5, 4.5 + off], c]])
        counts = coverage_counts(np.concatenate([square, sliver]), 16)
        assert counts.max() == 1 and counts.sum() == coverage_counts(square, 16).sum()
    thin = np.array([[a, [4.5, 4.0], c]])  # area 2 px^2 below the diagonal
    assert coverage_counts(np.concatenate([square, thin]), 16).max() == 2
