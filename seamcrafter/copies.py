"""Congruent parts: the parts of a mesh that are copies of one another.

Real assets repeat parts: bolts, wheels, windows, a prop's mirrored halves, a cup and its twin.
A copy is a part that some similarity (a move, a turn, a mirror, a uniform scale) lays exactly
onto another part, vertex on vertex and face on face. ``predict`` searches and unwraps each
original once and gives every copy the original's seams and islands (:func:`copy_pieces`): a
similarity keeps every face's shape, so a copy's layout has its original's distortion, islands
and injectivity, and copies look alike in the texture.

Three ways a copy is recognised (:func:`find_copies`), each checked to the vertex:

- **by order**: the copy's faces list its vertices as the original's do, face by face, up to
  the same turn (or, mirrored, reversal) of each face's corners -- a part duplicated in the
  modelling tool, whatever its vertices' numbering;
- **by shape**: the two parts' vertices brought to their principal axes (each axis's sign
  tried both ways) fall on one another, and the faces with them -- a copy whose faces or
  vertices were listed in another order;
- **from a seed face**, for parts whose principal axes are not unique (round about an axis:
  a cup, a bolt, a wheel): a face of the original's rarest shape laid on each face of the
  copy of that shape, in each order of its corners, until every vertex lands on one.

A part matched to no earlier one is an original. Nothing here approximates: a part is a copy
only if every vertex lies within ``TOL.copy_rel`` of its match (relative to the part's size) --
or, for a small part far from the origin, within what the file's digits can say
(``TOL.copy_coordinate_rel`` of the largest coordinate), but never more than ``EPS_MAX``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tolerances import TOL
from .topology import _components

# however far from the origin a part lies, a copy must match it to this (over its RMS radius)
EPS_MAX = 1e-3
# a part is tried against at most this many earlier parts alike in size and spread: parts that
# no way matches (a cylinder's copies, listed in other orders) would otherwise be tried against
# each other, pair by pair
MAX_TRIES = 8
# ... and only when their faces' areas, sorted and as shares of the part's, agree to this many
# times the match's tolerance (relative), and their vertices' distances to the centroid to
# twice it: a copy's do; a part's near-copy (a rope's next segment, moved and bent by a hair)
# doesn't, and is sieved out before any match is tried
SIEVE = 20
# faces of the copy a seed face of its original is tried on (_match_by_seed_face)
SEED_TRIES = 64
# vertices paired up by principal frames are each within this of their match (over the RMS radius)
NEAR = 0.02

# the six orders of a face's three corners: the three turns, then the three reversals
_CORNER_ORDERS = np.array([[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1], [2, 1, 0], [1, 0, 2]])


@dataclass
class PartCopy:
    """One part that is a copy of another.

    faces (k,): the copy's faces, ``faces[i]`` matching face ``original_faces[i]`` of the
    original; corners (k, 3): corner j of ``faces[i]`` is corner ``corners[i, j]`` of its
    original face; pairs (p, 2): each vertex of the original (sorted) and the copy's vertex
    matching it; mirrored: the match reverses the faces' winding (its UVs are then mirrored,
    so its faces keep their orientation in UV).
    """

    original: int  # index into the originals' face lists find_copies returns
    faces: np.ndarray
    corners: np.ndarray
    pairs: np.ndarray
    mirrored: bool

    def vertex(self, ids: np.ndarray) -> np.ndarray:
        """The copy's vertices matching the original's vertices ``ids`` (any shape)."""
        return self.pairs[np.searchsorted(self.pairs[:, 0], ids), 1]


def mesh_parts(F: np.ndarray) -> tuple[int, np.ndarray]:
    """The parts of a mesh, faces joined through shared vertices: (count, part (m,) of each face)."""
    F = np.asarray(F, dtype=np.int64)
    if len(F) == 0:
        return 0, np.zeros(0, dtype=np.int64)
    n = int(F.max()) + 1
    _, lab = _components(n, np.concatenate([F[:, 0], F[:, 1]]), np.concatenate([F[:, 1], F[:, 2]]))
    # parts renumbered by first face (vertex numbering can put a later part's vertices first)
    raw = lab[F[:, 0]].astype(np.int64)
    first = np.full(int(raw.max()) + 1, len(F), dtype=np.int64)
    np.minimum.at(first, raw, np.arange(len(F)))
    used = np.flatnonzero(first < len(F))
    rank = np.empty(len(first), dtype=np.int64)
    rank[used[np.argsort(first[used], kind="stable")]] = np.arange(len(used))
    return len(used), rank[raw]


def _similarity_residual(A: np.ndarray, B: np.ndarray) -> float:
    """How far B (p, 3) is from the best similarity image of A (p, 3), row matched to row: the
    largest distance left, over B's RMS radius (inf when either is a point)."""
    a = A - A.mean(axis=0)
    b = B - B.mean(axis=0)
    na, nb = float(np.sqrt((a * a).sum())), float(np.sqrt((b * b).sum()))
    if na == 0 or nb == 0:
        return float("inf")
    U, S, Vt = np.linalg.svd(a.T @ b)  # orthogonal Procrustes (mirrors allowed), then the scale
    R = U @ Vt
    s = float(S.sum()) / na**2
    rms = nb / np.sqrt(len(b))
    return float(np.sqrt(((s * (a @ R) - b) ** 2).sum(axis=1).max()) / rms)


def _match_by_order(A, B, FA, FB, eps=TOL.copy_rel):
    """Vertex pairs (p, 2) original -> copy where the copy's faces FB list the original's FA in
    the same order, every face's corners in one same order, and the vertices so matched are a
    similarity apart; else None. A (p, 3), B (p, 3) the parts' vertices, FA, FB into them."""
    a = FA.reshape(-1)
    for order in _CORNER_ORDERS:
        b = FB[:, order].reshape(-1)
        if _similarity_residual(A[a], B[b]) > eps:  # the corners first: no sort needed
            continue
        pairs = np.unique(np.stack([a, b], axis=1), axis=0)
        if len(pairs) == len(A) and len(np.unique(pairs[:, 1])) == len(B):  # one vertex for one vertex
            return pairs
    return None


def _spread(P):
    """The variances (3,) of P (p, 3) along its principal axes at unit RMS radius: the same for
    any similarity image of P."""
    c = P - P.mean(axis=0)
    r2 = float((c * c).sum(axis=1).mean())
    return np.linalg.eigvalsh(c.T @ c / len(c) / r2) if r2 > 0 else np.zeros(3)


def _rms(P):
    """P's (p, 3) RMS distance to its centroid."""
    return float(np.sqrt(((P - P.mean(axis=0)) ** 2).sum(axis=1).mean())) if len(P) else 0.0


def _radii(P):
    """P's (p, 3) distances to its centroid, sorted, over its RMS radius (the same for any
    similarity image of P; zeros for a point)."""
    d = np.linalg.norm(P - P.mean(axis=0), axis=1)
    r = float(np.sqrt((d * d).mean()))
    return np.sort(d) / r if r > 0 else np.zeros(len(d))


def _principal(P):
    """P (p, 3) centred, scaled to unit RMS radius, in its principal axes: (coordinates (p, 3),
    axes' variances (3,)), or None for a point or axes that are not unique."""
    c = P - P.mean(axis=0)
    r = float(np.sqrt((c * c).sum(axis=1).mean()))
    if r == 0:
        return None
    c = c / r
    w, E = np.linalg.eigh(c.T @ c / len(c))
    if (np.diff(w) < 1e-3 * np.maximum(w[1:], 1e-12)).any():  # two axes alike: the frame turns freely
        return None
    return c @ E, w


def _same_faces(FA, FB, to) -> bool:
    """Whether the map ``to`` of FA's vertex ids onto FB's takes FA's faces onto FB's (as sets of
    vertices; ids local to their part, so the keys fit in int64)."""
    n = len(to)
    w = np.array([n * n, n, 1], dtype=np.int64)
    return np.array_equal(np.sort(np.sort(to[FA], axis=1) @ w), np.sort(np.sort(FB, axis=1) @ w))


def _match_by_shape(A, B, FA, FB, frame_a=None, frame_b=None, eps=TOL.copy_rel):
    """Vertex pairs (p, 2) original -> copy where the parts' principal frames lay the vertices
    and faces of one on the other's, else None. The frames only pair the vertices up (each
    with its nearest, within NEAR of the radius: the axes are only as exact as the
    coordinates); the pairs must then pass the same similarity test as a match by order."""
    from scipy.spatial import cKDTree

    fa = frame_a if frame_a is not None else _principal(A)
    fb = frame_b if frame_b is not None else _principal(B)
    if fa is None or fb is None or not np.allclose(fa[1], fb[1], rtol=1e-3, atol=1e-9):
        return None
    tree = cKDTree(fb[0])
    for signs in np.array(np.meshgrid([1, -1], [1, -1], [1, -1])).T.reshape(-1, 3):
        d, j = tree.query(fa[0] * signs)
        if d.max() > NEAR or len(np.unique(j)) != len(j):
            continue
        if _similarity_residual(A, B[j]) <= eps and _same_faces(FA, FB, j):
            return np.stack([np.arange(len(A)), j], axis=1)
    return None


def _match_by_seed_face(A, B, FA, FB, eps=TOL.copy_rel):
    """Vertex pairs (p, 2) original -> copy, for parts whose principal frame is not unique (a
    cup, a bolt, a wheel: round about an axis), else None. One face of the original, of the
    shape fewest of its faces share, must land on a face of the copy of the same shape: each
    such face, in each order of its corners that fits, fixes a turn (or mirror) about the
    centroids, which pairs every vertex with its nearest; the pairs then pass the same tests
    as any match. At most SEED_TRIES faces are tried."""
    from scipy.spatial import cKDTree

    ca, cb = A.mean(axis=0), B.mean(axis=0)
    ra, rb = _rms(A), _rms(B)
    if ra == 0 or rb == 0:
        return None

    def lengths(P, FF, r, order=(0, 1, 2)):  # edge lengths of each face, in its corner order, over r
        T = P[FF[:, list(order)]]
        return np.linalg.norm(T - np.roll(T, -1, axis=1), axis=2) / r

    la, lb = lengths(A, FA, ra), lengths(B, FB, rb)
    sa, sb = np.sort(la, axis=1), np.sort(lb, axis=1)
    tol = 4 * eps
    # the seed: a face of the rarest shape (shapes rounded only to pick it), the biggest of those
    _, inv, count = np.unique(np.round(sa / (10 * tol)), axis=0, return_inverse=True, return_counts=True)
    rare = count[inv.reshape(-1)]
    seed = int(np.lexsort((-sa.prod(axis=1), rare))[0])
    cand = np.flatnonzero((np.abs(sb - sa[seed]) <= tol).all(axis=1))[:SEED_TRIES]
    tree = cKDTree(B)
    a = A[FA[seed]] - ca
    probe = np.unique(np.linspace(0, len(A) - 1, 32).astype(np.int64))  # a few vertices first
    for j in cand:
        for order in _CORNER_ORDERS:
            if not (np.abs(lengths(B, FB[j:j + 1], rb, order)[0] - la[seed]) <= tol).all():
                continue
            U, _, Vt = np.linalg.svd(a.T @ (B[FB[j, order]] - cb))  # the orthogonal map (mirrors allowed)
            R = U @ Vt * (rb / ra)
            if tree.query((A[probe] - ca) @ R + cb)[0].max() > NEAR * rb:
                continue  # a wrong turn: most tries end here, after 32 vertices, not all
            d, k = tree.query((A - ca) @ R + cb)
            if d.max() > NEAR * rb or len(np.unique(k)) != len(k):
                continue
            if _similarity_residual(A, B[k]) <= eps and _same_faces(FA, FB, k):
                return np.stack([np.arange(len(A)), k], axis=1)
    return None


def _face_correspondence(FA, FB, pairs):
    """For vertex pairs (p, 2) that map FA's faces onto FB's (ids local to their parts): (faces
    (k,) of FB matching FA's in order, corners (k, 3), mirrored) or None where the winding
    flips on some faces only."""
    n = len(pairs)
    to = np.full(n, -1, dtype=np.int64)
    to[pairs[:, 0]] = pairs[:, 1]
    M = to[FA]  # FA's faces in the copy's vertices
    w = np.array([n * n, n, 1], dtype=np.int64)
    kb = np.sort(FB, axis=1) @ w
    ob = np.argsort(kb, kind="stable")
    pos = np.searchsorted(kb[ob], np.sort(M, axis=1) @ w)
    faces = ob[np.minimum(pos, len(ob) - 1)]
    if not np.array_equal(np.sort(FB[faces], axis=1), np.sort(M, axis=1)) or len(np.unique(faces)) != len(faces):
        return None
    # corner j of the copy's face is the original face's corner c where M[c] == FB[face][j]
    C = FB[faces]
    corners = np.argmax(M[:, None, :] == C[:, :, None], axis=2)  # (k, 3)
    if not (np.sort(corners, axis=1) == np.arange(3)).all():
        return None  # a face with a repeated vertex: no one order of its corners
    odd = (corners[:, 1] - corners[:, 0]) % 3 != 1  # (0,1,2), (1,2,0), (2,0,1) are turns
    if odd.any() and not odd.all():
        return None
    return faces, corners, bool(odd.all())


def find_copies(V: np.ndarray, F: np.ndarray, parts: tuple[int, np.ndarray] | None = None,
                min_faces: int = 1):
    """The parts of a mesh V (n, 3), F (m, 3) that are copies of earlier ones (module doc).

    parts: (count, part (m,)) as :func:`mesh_parts` gives it (computed when None). Parts of
    fewer than ``min_faces`` faces are not matched. Returns (originals, copies): the face
    indices (k,) of every part some copy is a copy of, and a list of :class:`PartCopy`, whose
    ``original`` indexes ``originals``. Parts are matched in order, each to the earliest part it
    copies, so every original comes before its copies.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    k, part = parts if parts is not None else mesh_parts(F)
    if k < 2:
        return [], []
    order = np.argsort(part, kind="stable")
    groups = np.split(order, np.cumsum(np.bincount(part, minlength=k))[:-1])
    verts = {}
    alike: dict[tuple, list[int]] = {}  # parts of one size and spread (a similarity keeps both)
    for p, g in enumerate(groups):
        if len(g) >= max(1, min_faces):
            verts[p] = np.unique(F[g])
            alike.setdefault((len(g), len(verts[p]), *np.round(_spread(V[verts[p]]), 4)), []).append(p)
    area = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    # how exactly a part's copies can match, over its RMS radius: TOL.copy_rel, or what the
    # file's digits leave of a small part far from the origin
    quantum = TOL.copy_coordinate_rel * (float(np.abs(V).max()) if len(V) else 0.0)
    originals: list[np.ndarray] = []
    index_of: dict[int, int] = {}
    copies: list[PartCopy] = []
    for same in alike.values():
        if len(same) < 2:
            continue
        # each part's face areas, sorted, as shares of its area: equal for a similar copy
        S = np.sort(area[np.stack([groups[p] for p in same])], axis=1)
        S /= np.maximum(S.sum(axis=1, keepdims=True), 1e-300)
        # ... and its vertices' distances to its centroid, sorted, over its RMS radius
        R = np.stack([_radii(V[verts[p]]) for p in same])
        eps = np.array([min(max(TOL.copy_rel, quantum / max(_rms(V[verts[p]]), 1e-300)), EPS_MAX) for p in same])
        kept: list[int] = []  # indices into same of the parts matched to none before them
        frames: dict[int, object] = {}
        for i, p in enumerate(same):
            hit = None
            if kept:
                e = np.maximum(eps[kept], eps[i])[:, None]
                near = (np.abs(S[kept] - S[i]) <= SIEVE * e * S[i] + 1e-12).all(axis=1)
                near &= (np.abs(R[kept] - R[i]) <= 2 * e).all(axis=1)
                for j in np.asarray(kept)[near][:MAX_TRIES]:
                    q = same[j]
                    hit = _match(V, F, groups[q], groups[p], verts[q], verts[p], frames, q, p,
                                 max(eps[j], eps[i]))
                    if hit is not None:
                        if q not in index_of:
                            index_of[q] = len(originals)
                            originals.append(groups[q])
                        faces, corners, mirrored, pairs = hit
                        pairs = pairs[np.argsort(pairs[:, 0], kind="stable")]
                        copies.append(PartCopy(index_of[q], groups[p][faces], corners, pairs, mirrored))
                        break
            if hit is None:
                kept.append(i)
    return originals, copies


def _match(V, F, ga, gb, va, vb, frames, qa, qb, eps):
    """(faces, corners, mirrored, vertex pairs (p, 2) in the mesh's ids) when part gb (faces)
    copies part ga to within eps (over its RMS radius), else None. va, vb: the parts' sorted
    vertex ids; frames: a cache of principal frames by part."""
    A, B = V[va], V[vb]
    FA, FB = np.searchsorted(va, F[ga]), np.searchsorted(vb, F[gb])  # ids local to each part
    pairs = _match_by_order(A, B, FA, FB, eps)
    if pairs is None:
        for q, P in ((qa, A), (qb, B)):
            if q not in frames:
                frames[q] = _principal(P)
        pairs = _match_by_shape(A, B, FA, FB, frames[qa], frames[qb], eps)
        if pairs is None and (frames[qa] is None or frames[qb] is None):
            pairs = _match_by_seed_face(A, B, FA, FB, eps)
    if pairs is None:
        return None
    corr = _face_correspondence(FA, FB, pairs)
    if corr is None:
        return None
    faces, corners, mirrored = corr
    return faces, corners, mirrored, np.stack([va[pairs[:, 0]], vb[pairs[:, 1]]], axis=1)


def copy_pieces(pieces, copy: PartCopy, original_faces: np.ndarray):
    """A copy's islands from its original's: ``pieces`` a list of (faces (f,) global face ids on
    the original, Fl (f, 3) corners into the island's vertices, uv (q, 2)); returns the same
    for the copy. A mirrored copy's UVs are mirrored (u -> -u), so its faces, wound the other
    way, keep their orientation in UV."""
    slot = np.full(int(original_faces.max()) + 1, -1, dtype=np.int64)
    slot[original_faces] = np.arange(len(original_faces))
    out = []
    for faces, Fl, uv in pieces:
        i = slot[faces]
        c = copy.corners[i]
        Fc = np.take_along_axis(Fl, c, axis=1)
        uvc = uv * np.array([-1.0, 1.0]) if copy.mirrored else uv.copy()
        out.append((copy.faces[i], Fc, uvc))
    return out
