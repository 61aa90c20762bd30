"""Point clouds for the encoder, and the training-time geometric augmentation.

SeamCrafter conditions its seam decoder on two point sets drawn from the mesh (paper, dual-branch
encoder): one sampled area-uniformly over the surface (geometry), one taken from the vertices and
along the edges (topology, the SeamGPT-style skeleton). Both are ``(n, 6)`` float32 arrays of
``[x, y, z, nx, ny, nz]``.

Everything here is numpy in, numpy out, and random only through the ``rng``
(``numpy.random.Generator``) it is given, so a seed reproduces a sample exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def face_normals_areas(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals (m, 3) and face areas (m,) of V (n, 3), F (m, 3).

    A zero-area face gets a zero normal (it has no direction) and area 0.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    cross = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    twice_area = np.linalg.norm(cross, axis=1)
    normals = np.zeros_like(cross)
    ok = twice_area > 0
    normals[ok] = cross[ok] / twice_area[ok, None]
    return normals, 0.5 * twice_area


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (n, 3); a vertex in no face (or only in flat-cancelling
    faces) gets a zero normal."""
    normals, areas = face_normals_areas(V, F)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    acc = np.zeros((len(V), 3))
    weighted = normals * areas[:, None]
    for k in range(3):
        np.add.at(acc, F[:, k], weighted)
    return _unit(acc)


def sample_surface(V: np.ndarray, F: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniform by area over the surface, each with its face's normal.

    V (v, 3), F (m, 3) -> (n, 6) float32 ``[xyz, normal]``. A face is drawn with probability
    proportional to its area, then a point uniform inside it (the square-root barycentric trick:
    with r1, r2 ~ U(0,1), ``(1 - sqrt r1) a + sqrt r1 (1 - r2) b + sqrt r1 r2 c``). A mesh whose
    faces all have zero area falls back to drawing faces uniformly.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    if len(F) == 0:
        raise ValueError("mesh has no faces to sample")
    normals, areas = face_normals_areas(V, F)
    total = areas.sum()
    p = areas / total if total > 0 else None
    faces = rng.choice(len(F), size=n, p=p)
    r1 = np.sqrt(rng.random(n))
    r2 = rng.random(n)
    a, b, c = V[F[faces, 0]], V[F[faces, 1]], V[F[faces, 2]]
    pts = (1 - r1)[:, None] * a + (r1 * (1 - r2))[:, None] * b + (r1 * r2)[:, None] * c
    return np.concatenate([pts, normals[faces]], axis=1).astype(np.float32)


def mesh_edges(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (e, 2) (sorted pairs) of F (m, 3), and for each of the 3m face
    sides the index of its edge (3m,), face-major (side k of face f at 3f + k)."""
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    sides = np.stack([F, np.roll(F, -1, axis=1)], axis=2).reshape(-1, 2)
    sides = np.sort(sides, axis=1)
    E, side_edge = np.unique(sides, axis=0, return_inverse=True)
    return E, side_edge.reshape(-1)


def sample_topology(V: np.ndarray, F: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points on the vertex-edge skeleton, each with a normal.

    V (v, 3), F (m, 3) -> (n, 6) float32 ``[xyz, normal]``. Policy: up to half the points are mesh
    vertices (all of them when the mesh has fewer than n/2 used vertices, else a random subset
    without replacement), with area-weighted vertex normals; the rest lie on edges, an edge drawn
    with probability proportional to its length and the point uniform along it, with the normal of
    the edge (normalised sum of its faces' area-weighted normals). Dense parts of the wireframe thus
    get more points, which is the topological cue this branch exists to carry.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    if len(F) == 0:
        raise ValueError("mesh has no faces to sample")
    used = np.unique(F)
    n_vert = min(len(used), n // 2)
    verts = rng.choice(used, size=n_vert, replace=False) if n_vert < len(used) else used
    vn = vertex_normals(V, F)
    E, side_edge = mesh_edges(F)
    fn, fa = face_normals_areas(V, F)
    en = np.zeros((len(E), 3))
    np.add.at(en, side_edge, np.repeat(fn * fa[:, None], 3, axis=0))
    en = _unit(en)
    n_edge = n - len(verts)
    length = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
    total = length.sum()
    pick = rng.choice(len(E), size=n_edge, p=length / total if total > 0 else None)
    t = rng.random(n_edge)[:, None]
    edge_pts = (1 - t) * V[E[pick, 0]] + t * V[E[pick, 1]]
    pts = np.concatenate([V[verts], edge_pts])
    nrm = np.concatenate([vn[verts], en[pick]])
    return np.concatenate([pts, nrm], axis=1).astype(np.float32)


@dataclass(frozen=True)
class Similarity:
    """x -> scale * R x + translation, with R a rotation about the y axis (the up axis)."""

    angle_deg: float
    scale: float
    translation: np.ndarray  # (3,)

    @property
    def rotation(self) -> np.ndarray:
        a = np.deg2rad(self.angle_deg)
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])

    def apply(self, P: np.ndarray) -> np.ndarray:
        """Points (..., 3) -> transformed points (..., 3), same dtype as float64 math allows."""
        P = np.asarray(P, dtype=np.float64)
        return self.scale * P @ self.rotation.T + np.asarray(self.translation, dtype=np.float64)

    def then_scale(self, factor: float) -> Similarity:
        """This transform followed by a uniform scale about the origin."""
        return Similarity(self.angle_deg, self.scale * factor, np.asarray(self.translation) * factor)


def random_similarity(rng: np.random.Generator, rotation_step_deg: float = 10.0,
                      scale_range: tuple[float, float] = (0.9, 1.1), translate: float = 0.1) -> Similarity:
    """The paper's augmentation: rotation about y by a random multiple of ``rotation_step_deg``
    (0, 10, ..., 350 degrees), a uniform scale in ``scale_range``, a translation with each
    coordinate in [-translate, translate]."""
    steps = max(int(round(360.0 / rotation_step_deg)), 1) if rotation_step_deg > 0 else 1
    angle = float(rng.integers(steps)) * (rotation_step_deg if rotation_step_deg > 0 else 0.0)
    scale = float(rng.uniform(*scale_range))
    t = rng.uniform(-translate, translate, size=3)
    return Similarity(angle, scale, t)


def fit_unit_cube(T: Similarity, V: np.ndarray) -> Similarity:
    """``T`` followed, where needed, by a uniform shrink about the origin so that T(V) lies inside
    [-1, 1]^3 (the tokeniser's quantisation range). Rotating a mesh that fills the cube by 45
    degrees pushes its corners out to sqrt(2); clipping would bend seams, a uniform rescale keeps
    the shape and only tempers the augmentation's scale and translation for such meshes."""
    reach = float(np.abs(T.apply(V)).max()) if len(V) else 0.0
    return T.then_scale(1.0 / reach) if reach > 1.0 else T


def augment(V: np.ndarray, rng: np.random.Generator, rotation_step_deg: float = 10.0,
            scale_range: tuple[float, float] = (0.9, 1.1), translate: float = 0.1) -> np.ndarray:
    """V (n, 3) -> V' (n, 3) float64 under :func:`random_similarity` (no refitting to the cube)."""
    return random_similarity(rng, rotation_step_deg, scale_range, translate).apply(V)


def _unit(x: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(x, axis=1, keepdims=True)
    return np.divide(x, norm, out=np.zeros_like(x), where=norm > 0)
