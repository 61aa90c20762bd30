"""Small meshes built in code, and helpers shared by the tests.

Every builder returns plain numpy arrays:  V (n, 3) float64, F (m, 3) int64 and, where a UV layout
is part of the shape, uv (m, 3, 2) per-corner UVs -- the form seamcrafter uses everywhere.

The builders are handed to tests through the ``shapes`` fixture (a namespace of functions), so a
test reads ``V, F = shapes.grid(4)``.

Every builder gives the same bits on every machine: coordinates are made with IEEE-exact
operations only (+ - * / and sqrt, elementwise), never through BLAS (``np.linalg.norm`` of a
3-vector goes through OpenBLAS's dot kernel, which rounds differently under another
``OPENBLAS_CORETYPE``), and trigonometry, whose last bit depends on the libm or SIMD kernel, is
rounded to float32 (:func:`settled`) so that bit cannot reach the mesh.

``SEAMCRAFT_TEST_ULP_SEED=N`` (an audit, not a setting of the suite) moves every builder's
coordinates by -1, 0 or +1 ULP at random (seed N): what another machine's last bit does to the
code under test. A test that fails under it asserts a knife edge (docs/testing.md).
"""

from __future__ import annotations

import functools
import math
import os
import types
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

# ----------------------------------------------------------------------------------------------
# builders
# ----------------------------------------------------------------------------------------------


def settled(x):
    """``x`` rounded to float32 and back: a value whose last float64 bits came from a machine-
    dependent kernel (libm, numpy's SIMD sin/cos) is the same on every machine, unless it lies
    within an ULP of a float32 rounding boundary (odds about 2**-28 a value)."""
    return np.asarray(x, dtype=np.float64).astype(np.float32).astype(np.float64)


def unit_rows(P):
    """Rows of ``P`` (n, 3) scaled to unit length with IEEE-exact elementwise operations only."""
    P = np.asarray(P, dtype=np.float64)
    length = np.sqrt(P[:, 0] * P[:, 0] + P[:, 1] * P[:, 1] + P[:, 2] * P[:, 2])
    return P / length[:, None]


def ulp_jitter(V, seed=None):
    """``V`` moved by -1, 0 or +1 ULP per coordinate, at random from ``seed`` -- or, with no
    seed given, only when the audit variable SEAMCRAFT_TEST_ULP_SEED is set (else ``V`` as is)."""
    if seed is None:
        env = os.environ.get("SEAMCRAFT_TEST_ULP_SEED")
        if not env:
            return V
        seed = int(env)
    V = np.asarray(V, dtype=np.float64)
    step = np.random.default_rng(seed).integers(-1, 2, size=V.shape)
    step[V == 0] = 0  # an exact zero (a plane's z) stays one: no kernel rounds 0 to a denormal
    return np.where(step > 0, np.nextafter(V, np.inf), np.where(step < 0, np.nextafter(V, -np.inf), V))


def _audited(builder):
    """The builder with its vertex positions passed through :func:`ulp_jitter` (a no-op unless
    the audit variable is set)."""

    @functools.wraps(builder)
    def build(*args, **kwargs):
        out = builder(*args, **kwargs)
        return (ulp_jitter(out[0]), *out[1:])

    return build


def grid_faces(nu: int, nv: int, wrap_u: bool = False, wrap_v: bool = False) -> np.ndarray:
    """Two CCW triangles per cell of an nu x nv grid of vertices numbered row by row.

    Vertex (i, j) has id j * cols + i (cols = nu, or nu + 1 when not wrapping in u). Each cell
    (i, j) -> (i+1, j+1) is split along its rising diagonal: [a, b, d] and [a, d, c].
    """
    cols = nu if wrap_u else nu + 1
    rows = nv if wrap_v else nv + 1
    out = []
    for j in range(nv):
        for i in range(nu):
            a = (j % rows) * cols + (i % cols)
            b = (j % rows) * cols + ((i + 1) % cols)
            c = ((j + 1) % rows) * cols + (i % cols)
            d = ((j + 1) % rows) * cols + ((i + 1) % cols)
            out += [[a, b, d], [a, d, c]]
    return np.asarray(out, dtype=np.int64)


def grid(n: int, m: int | None = None, spacing: float = 1.0):
    """Planar (n x m)-cell grid in z = 0, vertex (i, j) at (i, j, 0) * spacing, id j * (n + 1) + i."""
    m = n if m is None else m
    ii, jj = np.meshgrid(np.arange(n + 1), np.arange(m + 1))
    V = np.stack([ii.ravel(), jj.ravel(), np.zeros(ii.size)], axis=1).astype(np.float64) * spacing
    return V, grid_faces(n, m)


def xy_uv(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """The 'own xy' UV layout: each corner gets its vertex's (x, y)."""
    return V[:, :2][F].astype(np.float64)


CUBE_FACES = ("down", "top", "front", "back", "left", "right")


def cube():
    """Unit cube [0, 1]^3: 8 vertices (id x + 2y + 4z), 12 outward-wound triangles.

    Returns V, F and the name of the cube face each triangle belongs to (two per face).
    """
    V = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=np.float64)

    def i(x, y, z):
        return x + 2 * y + 4 * z

    quads = {  # corners counter-clockwise seen from outside
        "down": [i(0, 0, 0), i(0, 1, 0), i(1, 1, 0), i(1, 0, 0)],
        "top": [i(0, 0, 1), i(1, 0, 1), i(1, 1, 1), i(0, 1, 1)],
        "front": [i(0, 0, 0), i(1, 0, 0), i(1, 0, 1), i(0, 0, 1)],
        "back": [i(0, 1, 0), i(0, 1, 1), i(1, 1, 1), i(1, 1, 0)],
        "left": [i(0, 0, 0), i(0, 0, 1), i(0, 1, 1), i(0, 1, 0)],
        "right": [i(1, 0, 0), i(1, 1, 0), i(1, 1, 1), i(1, 0, 1)],
    }
    F, names = [], []
    for name in CUBE_FACES:
        q = quads[name]
        F += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
        names += [name, name]
    return V, np.asarray(F, dtype=np.int64), names


def cube_six_layout(V, F, names):
    """Every cube face its own unit UV square, the k-th face at u in [2k, 2k + 1] (6 islands)."""

    def local(name, x, y, z):
        a, b = {"down": (x, y), "top": (x, y), "front": (x, z), "back": (x, z), "left": (y, z), "right": (y, z)}[name]
        return (a + 2 * CUBE_FACES.index(name), b)

    return np.array([[local(n, *V[v]) for v in f] for f, n in zip(F, names)], dtype=np.float64)


def cube_cross_net(V, F, names):
    """The cross-shaped cube net (one island, isometric)::

              [top]        v in [3, 4]
              [back]       v in [2, 3]
        [left][down][right]  v in [1, 2]
              [front]      v in [0, 1]

    Each face is unfolded about the edge it shares with its neighbour towards 'down', so the
    5 edges down-front, down-back, down-left, down-right and back-top keep their UVs; the other
    7 cube edges are seams.
    """
    net = {
        "down": lambda x, y, z: (1 + x, 1 + y),
        "front": lambda x, y, z: (1 + x, 1 - z),
        "back": lambda x, y, z: (1 + x, 2 + z),
        "top": lambda x, y, z: (1 + x, 4 - y),
        "left": lambda x, y, z: (1 - z, 1 + y),
        "right": lambda x, y, z: (2 + z, 1 + y),
    }
    return np.array([[net[n](*V[v]) for v in f] for f, n in zip(F, names)], dtype=np.float64)


def cylinder(nu: int = 32, nv: int = 8, radius: float = 1.0, height: float = 2.0):
    """Open tube: nu vertices around, nv rings of cells; vertex (i, j) = ring j, angle i.

    Returns V, F and the seam along the vertical line through angle 0: edges (j*nu, (j+1)*nu).
    """
    th = 2 * np.pi * np.arange(nu) / nu
    z = np.arange(nv + 1) / nv * height
    c, s = settled(np.cos(th)), settled(np.sin(th))
    V = np.array([[radius * c[i], radius * s[i], h] for h in z for i in range(nu)])
    F = grid_faces(nu, nv, wrap_u=True)
    seam = np.array([[j * nu, (j + 1) * nu] for j in range(nv)], dtype=np.int64)
    return V, F, seam


def torus(nu: int = 24, nv: int = 12, R: float = 2.0, r: float = 0.7):
    """Closed torus (genus 1), nu x nv quads, outward wound."""
    cp, sp = settled(np.cos(2 * np.pi * np.arange(nv) / nv)), settled(np.sin(2 * np.pi * np.arange(nv) / nv))
    ct, st = settled(np.cos(2 * np.pi * np.arange(nu) / nu)), settled(np.sin(2 * np.pi * np.arange(nu) / nu))
    V = np.array([
        [(R + r * cp[j]) * ct[i], (R + r * cp[j]) * st[i], r * sp[j]]
        for j in range(nv)
        for i in range(nu)
    ])
    return V, grid_faces(nu, nv, wrap_u=True, wrap_v=True)


def icosahedron():
    """Regular icosahedron (12 vertices, 20 faces), closed genus 0, outward wound."""
    from scipy.spatial import ConvexHull

    g = (1 + math.sqrt(5)) / 2
    V = []
    for a in (-1, 1):
        for b in (-g, g):
            V += [[0, a, b], [a, b, 0], [b, 0, a]]
    V = np.asarray(V, dtype=np.float64)
    F = ConvexHull(V).simplices.astype(np.int64)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    inward = (n * V[F].mean(axis=1)).sum(axis=1) < 0
    F[inward] = F[inward][:, ::-1]
    return V, F


def icosphere(level: int = 2):
    """Icosahedron subdivided ``level`` times (each triangle into 4, new points pushed onto the
    unit sphere): 20 * 4**level faces, closed genus 0, outward wound."""
    V, F = icosahedron()
    V = unit_rows(V)
    for _ in range(level):
        points = list(V)
        mid = {}  # edge -> id of its midpoint

        def midpoint(a, b):
            key = (min(a, b), max(a, b))
            if key not in mid:
                p = (points[a] + points[b]) / 2
                mid[key] = len(points)
                points.append(unit_rows(p[None])[0])
            return mid[key]

        out = []
        for a, b, c in F.tolist():
            ab, bc, ca = midpoint(a, b), midpoint(b, c), midpoint(c, a)
            out += [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
        V, F = np.asarray(points), np.asarray(out, dtype=np.int64)
    return V, F


def noisy_icosphere(level: int = 3, amount: float = 0.01, seed: int = 0):
    """:func:`icosphere` with each vertex moved radially by N(0, ``amount``) of the radius
    (seeded, :func:`settled`): no exact symmetry left for the search to break by a coin toss of
    the last bit. The smooth icosphere's seams change with one ULP of noise (another machine's
    BLAS kernel); this one's stay the same (docs/testing.md)."""
    V, F = icosphere(level)
    r = 1 + amount * np.random.default_rng(seed).standard_normal(len(V))
    return settled(V * r[:, None]), F


def mirrored_ellipsoid(level: int = 3):
    """An ellipsoid (1.6 x 1 x 0.8) of :func:`icosphere`'s faces, bumpy by 2% radially, whose
    bumps are a function of (|x|, y, z): the mirror x -> -x maps it onto itself exactly, as a
    modelled chair's halves do -- no tie but the mirror's for the search to break."""
    V, F = icosphere(level)
    key = np.round(np.abs(V) * 1e6).astype(np.int64) @ np.array([73856093, 19349663, 83492791])
    r = settled(1 + 0.02 * np.sin(key % 1000))
    return V * r[:, None] * np.array([1.6, 1.0, 0.8]), F


# ----------------------------------------------------------------------------------------------
# files
# ----------------------------------------------------------------------------------------------


def obj_text(V, F, uv=None) -> str:
    """OBJ text written independently of seamcrafter: one vt per face corner (f v/vt)."""
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(V, dtype=float).tolist()]
    F = np.asarray(F)
    if uv is None:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F.tolist()]
    else:
        lines += [f"vt {u!r} {v!r}" for u, v in np.asarray(uv, dtype=float).reshape(-1, 2).tolist()]
        for k, (a, b, c) in enumerate(F.tolist()):
            t = 3 * k + 1
            lines.append(f"f {a + 1}/{t} {b + 1}/{t + 1} {c + 1}/{t + 2}")
    return "\n".join(lines) + "\n"


def write_obj(path, V, F, uv=None) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(obj_text(V, F, uv))
    return p


# ----------------------------------------------------------------------------------------------
# independent checks
# ----------------------------------------------------------------------------------------------


def edge_set(E) -> set:
    """Edges (k, 2) as a set of sorted vertex-index pairs."""
    return {tuple(sorted(map(int, e))) for e in np.asarray(E).reshape(-1, 2)}


def partition(labels) -> set:
    """Face labels as a set of frozensets of face ids (label values themselves don't matter)."""
    groups: dict = {}
    for f, lab in enumerate(np.asarray(labels).tolist()):
        groups.setdefault(lab, set()).add(f)
    return {frozenset(g) for g in groups.values()}


def island_topology(F, uv):
    """For each UV island of a per-corner UV map: (Euler characteristic, boundary loops).

    Written from scratch: a UV vertex is a (3D vertex, exact UV) pair; an island is a set of
    faces connected through UV edges (pairs of UV vertices) that two faces share.
    """
    F = np.asarray(F)
    uv = np.asarray(uv, dtype=np.float64)
    wid: dict = {}
    Fw = [[wid.setdefault((int(F[f, k]), float(uv[f, k, 0]) + 0.0, float(uv[f, k, 1]) + 0.0), len(wid))
           for k in range(3)] for f in range(len(F))]
    parent = list(range(len(F)))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    edge_faces: dict = {}
    for f, (a, b, c) in enumerate(Fw):
        for e in ((a, b), (b, c), (c, a)):
            edge_faces.setdefault(tuple(sorted(e)), []).append(f)
    for faces in edge_faces.values():
        for g in faces[1:]:
            parent[find(g)] = find(faces[0])
    out = []
    for root in sorted({find(f) for f in range(len(F))}):
        faces = [f for f in range(len(F)) if find(f) == root]
        verts = {w for f in faces for w in Fw[f]}
        edges = {e for e, fs in edge_faces.items() if find(fs[0]) == root}
        boundary = [e for e in edges if len(edge_faces[e]) == 1]
        # boundary loops: components of the boundary edges
        bp = {v: v for e in boundary for v in e}

        def bfind(a):
            while bp[a] != a:
                bp[a] = bp[bp[a]]
                a = bp[a]
            return a

        for a, b in boundary:
            bp[bfind(a)] = bfind(b)
        loops = len({bfind(v) for v in bp})
        out.append((len(verts) - len(edges) + len(faces), loops))
    return out


# ----------------------------------------------------------------------------------------------
# fixtures
# ----------------------------------------------------------------------------------------------


@pytest.fixture
def shapes():
    """The builders and helpers above, as one namespace."""
    return types.SimpleNamespace(
        grid=_audited(grid), exact_grid=grid, grid_faces=grid_faces, xy_uv=xy_uv, cube=_audited(cube), cube_six_layout=cube_six_layout,
        cube_cross_net=cube_cross_net, cylinder=_audited(cylinder), torus=_audited(torus),
        icosahedron=_audited(icosahedron), icosphere=_audited(icosphere),
        noisy_icosphere=_audited(noisy_icosphere), mirrored_ellipsoid=_audited(mirrored_ellipsoid),
        settled=settled, unit_rows=unit_rows,
        ulp_jitter=ulp_jitter,
        obj_text=obj_text, write_obj=write_obj, edge_set=edge_set, partition=partition,
        island_topology=island_topology,
    )


@pytest.fixture
def runner():
    return CliRunner()


@pytest.fixture
def cli(runner):
    """Invoke the ``seamcraft`` command with string arguments; returns click's Result."""
    from seamcrafter.cli.main import main

    def invoke(*args):
        return runner.invoke(main, [str(a) for a in args])

    return invoke
