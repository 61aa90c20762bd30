"""Point clouds and augmentation (seamcrafter.pointcloud), on hand-built meshes."""

import numpy as np
import pytest

from seamcrafter.pointcloud import (
    Similarity,
    augment,
    fit_unit_cube,
    mesh_edges,
    random_similarity,
    sample_surface,
    sample_topology,
    vertex_normals,
)

# two triangles in z = 0, the second 3x the area of the first, sharing no vertex
TWO_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [5, 0, 0], [2, 2, 0]], dtype=np.float64)
TWO_F = np.array([[0, 1, 2], [3, 4, 5]])


def in_triangle(p, a, b, c, tol=1e-5):
    """Barycentric test in the xy plane (all our triangles lie in z = 0)."""
    T = np.array([[b[0] - a[0], c[0] - a[0]], [b[1] - a[1], c[1] - a[1]]])
    l1, l2 = np.linalg.solve(T, p[:2] - a[:2])
    return l1 >= -tol and l2 >= -tol and l1 + l2 <= 1 + tol


def test_surface_points_lie_on_the_mesh_with_its_normal(shapes):
    V, F, _ = shapes.cube()
    pts = sample_surface(V, F, 500, np.random.default_rng(0))
    assert pts.shape == (500, 6) and pts.dtype == np.float32
    xyz, nrm = pts[:, :3].astype(np.float64), pts[:, 3:].astype(np.float64)
    # on the unit cube's surface: inside [0,1]^3 and on (at least) one face plane
    assert (xyz >= -1e-6).all() and (xyz <= 1 + 1e-6).all()
    on_face = np.minimum(np.abs(xyz), np.abs(xyz - 1)).min(axis=1)
    assert on_face.max() < 1e-6
    # the normal is the outward axis of the face the point is on: +-e_k with the point at 0 or 1
    k = np.abs(nrm).argmax(axis=1)
    assert np.allclose(np.abs(nrm).max(axis=1), 1.0, atol=1e-6)
    coord = xyz[np.arange(len(xyz)), k]
    assert np.allclose(coord, (nrm[np.arange(len(nrm)), k] > 0).astype(float), atol=1e-6)


def test_surface_sampling_is_uniform_by_area():
    n = 40_000
    pts = sample_surface(TWO_V, TWO_F, n, np.random.default_rng(1))
    first = np.array([in_triangle(p, *TWO_V[:3]) for p in pts[:2000]])
    second = np.array([in_triangle(p, *TWO_V[3:]) for p in pts[:2000]])
    assert (first ^ second).all()  # every point in exactly one triangle
    # areas 0.5 and 3.0 (ratio 1:6): the first triangle gets 1/7 of the points
    frac = (pts[:, 0] < 1.5).mean()
    assert frac == pytest.approx(1 / 7, abs=4 * np.sqrt((1 / 7) * (6 / 7) / n))
    # and within the unit right triangle, uniform: the mean is its centroid (1/3, 1/3)
    inner = pts[pts[:, 0] < 1.5, :2]
    assert inner.mean(axis=0) == pytest.approx([1 / 3, 1 / 3], abs=0.01)


def test_surface_sampling_is_deterministic_under_a_seed(shapes):
    V, F, _ = shapes.cube()
    a = sample_surface(V, F, 100, np.random.default_rng(7))
    b = sample_surface(V, F, 100, np.random.default_rng(7))
    c = sample_surface(V, F, 100, np.random.default_rng(8))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_topology_points_are_vertices_and_edge_points(shapes):
    V, F, _ = shapes.cube()
    n = 400
    pts = sample_topology(V, F, n, np.random.default_rng(0))
    assert pts.shape == (n, 6) and pts.dtype == np.float32
    xyz = pts[:, :3].astype(np.float64)
    # the 8 vertices come first (fewer than n/2 of them: all are taken)
    assert sorted(map(tuple, xyz[:8])) == sorted(map(tuple, V))
    # every other point lies on one of the 18 edges of the triangulated cube
    E, _ = mesh_edges(F)
    assert len(E) == 18
    a, b = V[E[:, 0]], V[E[:, 1]]
    ab = b - a
    t = np.clip(np.einsum("pek,ek->pe", xyz[8:, None, :] - a[None], ab) / (ab * ab).sum(1), 0, 1)
    dist = np.linalg.norm(xyz[8:, None, :] - (a[None] + t[..., None] * ab[None]), axis=2).min(axis=1)
    assert dist.max() < 1e-6
    # unit normals; a cube vertex normal points out along the diagonal (each coordinate's sign
    # is the side of the cube the vertex is on)
    assert np.allclose(np.linalg.norm(pts[:, 3:], axis=1), 1.0, atol=1e-5)
    vn = vertex_normals(V, F)
    assert (np.sign(vn) == np.where(V > 0.5, 1, -1)).all()


def test_topology_takes_a_vertex_subset_when_the_mesh_is_dense(shapes):
    V, F = shapes.grid(10)  # 121 vertices
    pts = sample_topology(V, F, 40, np.random.default_rng(3))
    head = pts[:20, :3].astype(np.float64)
    # 20 = n/2 distinct mesh vertices
    assert len({tuple(p) for p in head}) == 20
    assert all((np.abs(V - p).sum(1) < 1e-6).any() for p in head)
    assert np.allclose(pts[:, 5], 1.0)  # the flat grid's normals are all +z


def test_augmentation_uses_ten_degree_steps_and_the_paper_ranges():
    rng = np.random.default_rng(0)
    for _ in range(200):
        T = random_similarity(rng)
        assert T.angle_deg % 10 == 0 and 0 <= T.angle_deg < 360
        assert 0.9 <= T.scale <= 1.1
        assert (np.abs(T.translation) <= 0.1).all()


def test_augmentation_keeps_the_mesh_in_the_expected_bounds(shapes):
    V, F, _ = shapes.cube()
    V = 2 * V - 1  # [-1, 1]^3: the normalised cube, corners at distance sqrt(3)
    rng = np.random.default_rng(5)
    for _ in range(100):
        W = augment(V, rng)
        # a similarity: distances scale by s in [0.9, 1.1], the y extent (rotation axis) is kept up to s
        d0 = np.linalg.norm(V[0] - V[7])
        s = np.linalg.norm(W[0] - W[7]) / d0
        assert 0.9 - 1e-9 <= s <= 1.1 + 1e-9
        assert np.allclose(np.linalg.norm(W[:, None] - W[None], axis=2), s * np.linalg.norm(V[:, None] - V[None], axis=2))
        # xz radius sqrt(2) at most, scaled, plus the translation; y within 1.1 + 0.1
        assert np.abs(W[:, 1]).max() <= 1.2 + 1e-9
        c = W.mean(axis=0)  # the cube's centre moves by the translation only
        assert (np.abs(c) <= 0.1 + 1e-9).all()


def test_fit_unit_cube_shrinks_only_when_needed():
    V = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 0.5, 0]])
    T = Similarity(45.0, 1.5, np.array([0.1, 0.0, 0.0]))  # reaches 1.5 cos 45 + 0.1 > 1
    fitted = fit_unit_cube(T, V)
    W = fitted.apply(V)
    assert np.abs(W).max() == pytest.approx(1.0)
    # the same shape: only a uniform scale about the origin was added
    assert np.allclose(W, T.apply(V) / np.abs(T.apply(V)).max())
    small = Similarity(0.0, 0.5, np.zeros(3))
    assert fit_unit_cube(small, V) == small


def test_rotation_is_about_y():
    T = Similarity(90.0, 1.0, np.zeros(3))
    # +x goes to -z, y is untouched (right-handed rotation about +y)
    assert np.allclose(T.apply(np.array([[1.0, 2.0, 0.0]])), [[0.0, 2.0, -1.0]])
