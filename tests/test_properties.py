"""Invariances of the scorer, checked over seeded random inputs (plain loops, no hypothesis)."""

import numpy as np
import pytest

from seamcrafter.metrics import evaluate

TRIALS = 25


def random_rotation(rng):
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    if np.linalg.det(Q) < 0:
        Q[:, 0] *= -1
    return Q


def bumpy_mesh_with_uv(shapes, rng):
    """A 5 x 4 grid lifted by random heights, UV = jittered xy, split into two islands.

    Curved in 3D and not isometric in UV, so distortion is well above 0.
    """
    V, F = shapes.grid(5, 4)
    V = V.copy()
    V[:, 2] = rng.uniform(-0.4, 0.4, len(V))
    uv = V[:, :2][F] + rng.uniform(-0.05, 0.05, (len(V), 2))[F]  # jitter per vertex keeps corners agreeing
    left = V[F].mean(axis=1)[:, 0] < 2.5
    uv[left] += [10.0, 0.0]
    return V, F, uv


def score_values(s):
    return {k: v for k, v in s.as_dict().items() if k != "seconds"}


def test_rigid_motion_and_uniform_scale_of_the_mesh_leave_scores_unchanged(shapes):
    rng = np.random.default_rng(2024)
    for _ in range(TRIALS):
        V, F, uv = bumpy_mesh_with_uv(shapes, rng)
        base = evaluate(V, F, uv)
        assert base.scores.distortion > 0.01  # a non-trivial case
        Q = random_rotation(rng)
        scale = float(np.exp(rng.uniform(np.log(1e-3), np.log(1e3))))
        shift = rng.uniform(-100, 100, 3)
        moved = evaluate((V @ Q.T) * scale + shift, F, uv)
        a, b = base.scores, moved.scores
        assert b.distortion == pytest.approx(a.distortion, rel=1e-9)
        assert b.symmetric_dirichlet == pytest.approx(a.symmetric_dirichlet, rel=1e-9)
        assert b.seam_length == pytest.approx(a.seam_length, rel=1e-9)  # normalised by sqrt(area)
        assert b.islands == a.islands == 2
        assert np.array_equal(moved.island_of_face, base.island_of_face)
        assert b.flipped_fraction == a.flipped_fraction
        assert b.overlap_fraction == a.overlap_fraction
        assert np.allclose(moved.face_distortion, base.face_distortion, rtol=1e-8, atol=1e-12)


def test_mirroring_the_mesh_in_3d_leaves_scores_unchanged(shapes):
    # each face is measured in its own right-handed frame, so a reflection of V changes nothing
    rng = np.random.default_rng(5)
    for _ in range(10):
        V, F, uv = bumpy_mesh_with_uv(shapes, rng)
        a = evaluate(V, F, uv).scores
        b = evaluate(V * [-1, 1, 1], F, uv).scores
        assert b.distortion == pytest.approx(a.distortion, rel=1e-9)
        assert b.flipped_fraction == a.flipped_fraction


def test_permuting_the_face_order_leaves_scores_unchanged(shapes):
    rng = np.random.default_rng(99)
    for _ in range(TRIALS):
        V, F, uv = bumpy_mesh_with_uv(shapes, rng)
        if rng.random() < 0.5:  # sometimes fold a vertex over so flips and overlap are non-zero
            uv = uv.copy()
            uv[F == 14] += [1.5, 0.0]
        perm = rng.permutation(len(F))
        base = evaluate(V, F, uv)
        shuffled = evaluate(V, F[perm], uv[perm])
        a, b = score_values(base.scores), score_values(shuffled.scores)
        for key in ("faces", "islands", "seam_edges", "degenerate_faces", "degenerate_islands", "zero_area_uv_faces",
                    "overlap_fraction", "flipped_fraction", "uv_coverage"):
            assert b[key] == a[key], key
        for key in ("distortion", "symmetric_dirichlet", "seam_length"):
            assert b[key] == pytest.approx(a[key], rel=1e-12), key
        # per-face results move with their faces
        assert np.allclose(shuffled.face_distortion, base.face_distortion[perm], rtol=1e-12, atol=1e-15)
        assert np.array_equal(shuffled.flipped, base.flipped[perm])
        assert shapes.partition(shuffled.island_of_face) == {frozenset(np.argsort(perm)[list(g)]) for g in
                                                             shapes.partition(base.island_of_face)}


def test_similarity_of_one_islands_uvs_leaves_scores_unchanged(shapes):
    rng = np.random.default_rng(3)
    for _ in range(TRIALS):
        V, F, uv = bumpy_mesh_with_uv(shapes, rng)
        base = evaluate(V, F, uv).scores
        th = rng.uniform(0, 2 * np.pi)
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        moved = uv.copy()
        left = uv[:, 0, 0] > 5  # the island shifted to u + 10
        moved[left] = moved[left] @ R.T * rng.uniform(0.1, 10) + rng.uniform(-3, 3, 2)
        s = evaluate(V, F, moved).scores
        assert s.islands == base.islands
        assert s.distortion == pytest.approx(base.distortion, rel=1e-9)
        assert s.symmetric_dirichlet == pytest.approx(base.symmetric_dirichlet, rel=1e-9)
