"""Seam tokenisation: artist seam edges <-> the token sequences the seam generator models.

The paper's representation (sec. "Mesh Seam Tokenization", after SeamGPT): the seams of a mesh
are a set of straight 3D segments; each endpoint coordinate is quantised into ``B`` bins over
[-1, 1] (the curated meshes are normalised into that cube); points are written in yzx order
(y is up); the two endpoints of a segment are sorted lexicographically and the segments are
sorted by their first endpoint. The full layout (docs/tokens.md)::

    [BOS, a_y, a_z, a_x, b_y, b_z, b_x,  (next segment) ...,  EOS]  then PAD to batch length

    coordinate tokens 0 .. B-1,  BOS = B,  EOS = B + 1,  PAD = B + 2,  vocab size B + 3

Going from seam *edges* to segments (:func:`tokenize_mesh`):

1. the seam graph is split into chains: maximal paths whose inner vertices have seam degree 2
   (vertices of degree != 2 -- ends and junctions -- end chains; a closed loop is opened at its
   lowest vertex in (y, z, x), see :func:`seam_chains`);
2. each chain is cut greedily into straight pieces, each as long as it can be while (a) its
   inner vertices lie within a Douglas-Peucker tolerance of the chord and (b) *decoding* it gives
   the chain back: its quantised endpoints snap to the piece's end vertices and the shortest
   edge path between them is exactly that piece of the chain -- the same nearest-vertex +
   Dijkstra projection :func:`seamcrafter.seams.project_segments` applies to generated segments;
3. quantisation may move an endpoint's nearest vertex onto a neighbour on dense meshes (two
   vertices within one bin). Such an endpoint is written at a nearby bin (<= 2 bins off) whose
   centre does snap back to it; where none exists, splits prefer vertices that survive, pieces
   ending there are accepted with a small stated slack, and both cases are counted (``info``);
4. a sequence longer than ``max_tokens`` is retried with the Douglas-Peucker tolerance raised
   stepwise; if it still does not fit, the mesh is rejected (:class:`SequenceTooLong`).

The inverse (:func:`tokens_to_seam_edges`) decodes tokens to bin-centre segments and projects
them with :func:`seamcrafter.seams.project_segments`.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .errors import SeamcraftError
from .io_util import parquet_meta
from .seams import project_segments
from .topology import edge_topology, weighted_graph


class TokenError(SeamcraftError):
    """A token sequence breaks the grammar, or a tokens folder is unreadable or malformed."""


class SequenceTooLong(SeamcraftError):
    """A mesh's seams don't fit ``max_tokens`` even at the largest simplification tolerance."""


# ----------------------------------------------------------------------------------------------
# vocabulary and quantisation
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Vocab:
    """Token ids for ``bins`` coordinate bins: 0..bins-1 coordinates, then BOS, EOS, PAD."""

    bins: int = 1024

    @property
    def bos(self) -> int:
        return self.bins

    @property
    def eos(self) -> int:
        return self.bins + 1

    @property
    def pad(self) -> int:
        return self.bins + 2

    @property
    def size(self) -> int:
        return self.bins + 3

    def to_dict(self) -> dict:
        return {"bins": self.bins, "bos": self.bos, "eos": self.eos, "pad": self.pad, "size": self.size,
                "order": "yzx", "range": [-1.0, 1.0], "tokens_per_segment": 6}


def quantise(coords: np.ndarray, bins: int = 1024) -> np.ndarray:
    """Coordinates in [-1, 1] (any shape) -> bin ids, same shape, int64.

    bin = clip(floor((c + 1) / 2 * bins), 0, bins - 1); values outside [-1, 1] clip to the end bins.
    """
    c = np.asarray(coords, dtype=np.float64)
    return np.clip(np.floor((c + 1.0) * 0.5 * bins), 0, bins - 1).astype(np.int64)


def dequantise(q: np.ndarray, bins: int = 1024) -> np.ndarray:
    """Bin ids (any shape) -> bin-centre coordinates -1 + (q + 0.5) * 2 / bins, float64."""
    return -1.0 + (np.asarray(q, dtype=np.float64) + 0.5) * (2.0 / bins)


def _yzx(q: np.ndarray) -> np.ndarray:
    return q[..., [1, 2, 0]]


def _xyz(q: np.ndarray) -> np.ndarray:
    return q[..., [2, 0, 1]]


def canonical_segments(segments: np.ndarray, bins: int = 1024) -> np.ndarray:
    """Quantise and order segments the canonical way: (s, 2, 3) floats -> (s', 2, 3) bins in yzx.

    Endpoints within a segment sorted lexicographically by (y, z, x); segments sorted by
    (first, second) endpoint; degenerate (both ends in one bin) and duplicate segments dropped.
    """
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 3)
    q = _yzx(quantise(seg, bins))  # (s, 2, 3) yzx
    if len(q) == 0:
        return q
    a, b = q[:, 0], q[:, 1]
    # b < a lexicographically: first differing coordinate decides
    diff = a != b
    has = diff.any(axis=1)
    first = np.argmax(diff, axis=1)
    rows = np.arange(len(q))
    swap = has & (b[rows, first] < a[rows, first])
    q = np.where(swap[:, None, None], q[:, ::-1], q)
    q = q[has]  # degenerate segments carry no seam
    if len(q) == 0:
        return q.reshape(0, 2, 3)
    flat = np.unique(q.reshape(-1, 6), axis=0)  # np.unique sorts rows lexicographically
    return flat.reshape(-1, 2, 3)


def encode_segments(segments: np.ndarray, vocab: Vocab = Vocab()) -> np.ndarray:
    """Segments (s, 2, 3) xyz floats in [-1, 1] -> canonical token sequence int32 (2 + 6 s',).

    s' <= s: degenerate and duplicate segments (after quantisation) are dropped.
    """
    q = canonical_segments(segments, vocab.bins)
    return np.concatenate([[vocab.bos], q.reshape(-1), [vocab.eos]]).astype(np.int32)


def check_tokens(tokens, vocab: Vocab = Vocab()) -> np.ndarray:
    """Validate the grammar; return the coordinate tokens as (s, 2, 3) yzx bins (int64).

    Accepted: BOS, 6k coordinate tokens, EOS, then only PAD. Raises :class:`TokenError` saying
    what is wrong and where (token positions count from 0).
    """
    t = np.asarray(tokens)
    if t.ndim != 1:
        raise TokenError(None, f"token sequence must be 1-D, got shape {t.shape}")
    if t.size and not np.issubdtype(t.dtype, np.integer) and (
            not np.issubdtype(t.dtype, np.floating) or not np.isfinite(t).all() or (t != np.round(t)).any()):
        raise TokenError(None, "tokens must be integers")
    t = t.astype(np.int64)
    if len(t) < 2:
        raise TokenError(None, f"token sequence too short ({len(t)} tokens; at least BOS, EOS)")
    if t[0] != vocab.bos:
        raise TokenError(None, f"token 0 is {t[0]}, expected BOS ({vocab.bos})")
    bad = np.flatnonzero((t < 0) | (t >= vocab.size))
    if len(bad):
        raise TokenError(None, f"token {bad[0]} is {t[bad[0]]}, outside the vocabulary 0..{vocab.size - 1}")
    eos = np.flatnonzero(t == vocab.eos)
    if len(eos) == 0:
        raise TokenError(None, f"no EOS ({vocab.eos}) token")
    end = int(eos[0])
    tail = t[end + 1:]
    if (tail != vocab.pad).any():
        k = end + 1 + int(np.flatnonzero(tail != vocab.pad)[0])
        raise TokenError(None, f"token {k} is {t[k]} after EOS at {end}; only PAD ({vocab.pad}) may follow EOS")
    body = t[1:end]
    special = np.flatnonzero(body >= vocab.bins)
    if len(special):
        k = 1 + int(special[0])
        raise TokenError(None, f"token {k} is the special token {t[k]} between BOS and EOS; only coordinates 0..{vocab.bins - 1} go there")
    if len(body) % 6:
        raise TokenError(None, f"{len(body)} coordinate tokens between BOS and EOS, not a multiple of 6 (one segment = 6 tokens)")
    return body.reshape(-1, 2, 3)


def decode_tokens(tokens, vocab: Vocab = Vocab()) -> np.ndarray:
    """Token sequence -> segments (s, 2, 3) float64 xyz at bin centres. Raises TokenError on bad grammar.

    Any segment order is accepted (generated sequences need not be canonical)."""
    return dequantise(_xyz(check_tokens(tokens, vocab)), vocab.bins)


def tokens_to_seam_edges(V: np.ndarray, F: np.ndarray, tokens, vocab: Vocab = Vocab(), topo=None) -> np.ndarray:
    """Token sequence -> seam edges (k, 2) of the mesh (V normalised into [-1, 1]^3, as tokenised).

    Decodes to bin-centre segments and projects them (nearest vertex + shortest edge path)."""
    return project_segments(V, F, decode_tokens(tokens, vocab), topo=topo)


# ----------------------------------------------------------------------------------------------
# seam graph -> chains
# ----------------------------------------------------------------------------------------------


def _yzx_key_order(V: np.ndarray, vertices: np.ndarray, bins: int) -> np.ndarray:
    """vertices sorted by quantised (y, z, x), then by exact (y, z, x), then by id."""
    P = V[vertices]
    q = quantise(P, bins)
    return vertices[np.lexsort((vertices, P[:, 0], P[:, 2], P[:, 1], q[:, 0], q[:, 2], q[:, 1]))]


def seam_chains(V: np.ndarray, seam_edges: np.ndarray, bins: int = 1024) -> list[np.ndarray]:
    """Split a seam edge set into chains (vertex paths), deterministically.

    seam_edges (k, 2). Vertices of seam-graph degree != 2 end chains; every edge lies on exactly
    one chain. A closed loop (all its vertices of degree 2) is opened at its lowest vertex in
    quantised (y, z, x) order and returned as a path that starts and ends there.
    Returns a list of int64 vertex arrays (length >= 2), independent of the order of seam_edges.
    """
    E = np.unique(np.sort(np.asarray(seam_edges, dtype=np.int64).reshape(-1, 2), axis=1), axis=0)
    E = E[E[:, 0] != E[:, 1]]
    if len(E) == 0:
        return []
    verts, inv = np.unique(E, return_inverse=True)
    inv = inv.reshape(-1, 2)
    nv = len(verts)
    deg = np.bincount(inv.reshape(-1), minlength=nv)
    # CSR adjacency over local ids, neighbours sorted, with the edge id of each half-edge
    src = np.concatenate([inv[:, 0], inv[:, 1]])
    dst = np.concatenate([inv[:, 1], inv[:, 0]])
    eid = np.concatenate([np.arange(len(E)), np.arange(len(E))])
    order = np.lexsort((dst, src))
    src, dst, eid = src[order], dst[order], eid[order]
    start = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=nv))])
    used = np.zeros(len(E), dtype=bool)

    def walk(v0: int, k: int) -> list[int]:
        """From local vertex v0 along half-edge k until a vertex of degree != 2 (or back to v0)."""
        path = [v0]
        while True:
            used[eid[k]] = True
            v = int(dst[k])
            path.append(v)
            if deg[v] != 2 or v == v0:
                return path
            a, b = start[v], start[v] + 1
            k = a if not used[eid[a]] else b
            if used[eid[k]]:
                return path

    chains = []
    ends = np.flatnonzero(deg != 2)
    for v in ends[np.argsort(verts[ends])].tolist():
        for k in range(start[v], start[v + 1]):
            if not used[eid[k]]:
                chains.append(walk(v, k))
    # what is left are closed loops of degree-2 vertices
    if not used.all():
        left = np.unique(inv[~used])
        for g in _yzx_key_order(V, verts[left], bins).tolist():
            v = int(np.searchsorted(verts, g))
            a = start[v]
            if used[eid[a]]:
                continue
            # go first towards the lower of the two neighbours in (y, z, x) order, for determinism
            nb = verts[dst[a:a + 2]]
            k = a + int(_yzx_key_order(V, nb, bins)[0] != nb[0])
            chains.append(walk(v, k))
    return [verts[np.asarray(c, dtype=np.int64)] for c in chains]


# ----------------------------------------------------------------------------------------------
# chains -> segments that project back exactly
# ----------------------------------------------------------------------------------------------


@dataclass
class TokenizerConfig:
    """How seams become tokens.

    bins            quantisation bins per axis over [-1, 1] (vocab size bins + 3)
    tolerance       Douglas-Peucker tolerance (normalised units; 2/bins is one bin) on the first try
    tolerance_growth / max_tolerance  for a sequence over max_tokens the tolerance is multiplied by
                    tolerance_growth until it fits or would exceed max_tolerance (then rejected)
    max_tokens      longest sequence kept, BOS and EOS included (2 + 6 * segments)
    exact           require that each segment projects back onto exactly its piece of the chain
                    (the recovered edges then equal the artist seams, bar quantisation collisions)
    """

    bins: int = 1024
    tolerance: float = 0.02
    tolerance_growth: float = 2.0
    max_tolerance: float = 0.16
    max_tokens: int = 8192
    exact: bool = True

    @property
    def vocab(self) -> Vocab:
        return Vocab(self.bins)

    def tolerances(self) -> list[float]:
        out, t = [], self.tolerance
        while t <= self.max_tolerance * (1 + 1e-9):
            out.append(t)
            t *= self.tolerance_growth
        return out or [self.tolerance]

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TokenizerConfig:
        known = {k: d[k] for k in cls.__dataclass_fields__ if k in d}
        return cls(**known)


@dataclass
class TokenizeInfo:
    """What tokenising one mesh did (all counts are per mesh)."""

    n_seam_edges: int = 0
    n_chains: int = 0
    n_segments: int = 0           # segments in the sequence (after dropping degenerate/duplicates)
    n_tokens: int = 0
    tolerance: float = 0.0        # the Douglas-Peucker tolerance that fit
    tries: int = 0                # tolerances tried
    moved_vertices: int = 0       # chain vertices whose quantised position snaps to another vertex
    lost_vertices: int = 0        # of those, how many no nearby bin snaps back to (unrepresentable)
    inexact_segments: int = 0     # segments accepted although they don't project exactly
    dropped_segments: int = 0     # degenerate or duplicate after quantisation
    recall: float = 1.0           # of the seam edges, share the decoded sequence recovers
    precision: float = 1.0        # of the decoded edges, share that are seam edges
    seconds: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


class _Projector:
    """The projection of :func:`seamcrafter.seams.project_segments`, one segment at a time, cached.

    Same snapping (nearest used vertex), same graph and edge weights, and the search runs from
    the lower vertex id like project_segments does, so ties break the same way.
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, bins: int, topo=None):
        self.V = np.asarray(V, dtype=np.float64)
        self.bins = bins
        self.used = np.unique(np.asarray(F))
        self.tree = cKDTree(self.V[self.used])
        self._F, self._topo, self._G = F, topo, None  # the edge graph, built when a path is first asked for
        self.cache: dict = {}
        self._home: dict = {}
        grid = np.stack(np.meshgrid(*[np.arange(-2, 3)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
        ring = np.abs(grid).max(axis=1)
        self._offsets = {1: grid[ring == 1], 2: grid[ring == 2]}

    @property
    def G(self):
        if self._G is None:
            E = (self._topo or edge_topology(self._F)).E
            w = np.linalg.norm(self.V[E[:, 0]] - self.V[E[:, 1]], axis=1)
            w = np.maximum(w, 1e-12 * max(float(w.max()) if len(w) else 0.0, 1e-300))
            self._G = weighted_graph(len(self.V), E[:, 0], E[:, 1], w)
        return self._G

    def snap(self, vertices: np.ndarray) -> np.ndarray:
        """Vertex ids -> the vertex their plainly quantised position snaps to."""
        p = dequantise(quantise(self.V[vertices], self.bins), self.bins)
        _, i = self.tree.query(p)
        return self.used[np.asarray(i)]

    def homes(self, vertices: np.ndarray):
        """The bins to write for vertices (k,): (bins (k, 3) int64 xyz, good (k,) bool, snapped (k,)).

        A vertex's home is its quantised position when that snaps back to it. On dense meshes it
        may snap onto a neighbour instead; then the nearest bin within 2 bins per axis whose
        centre does snap to the vertex is used (the point moves by at most 2.5 bins per axis, and the
        projection stays exact). ``good`` is False where no bin works -- the vertex is closer to
        others than the bins resolve -- and ``snapped`` is where such a vertex's plain bin lands.
        """
        vertices = np.asarray(vertices, dtype=np.int64)
        q = quantise(self.V[vertices], self.bins)
        snapped = self.snap(vertices)
        good = snapped == vertices
        for k in np.flatnonzero(~good).tolist():
            v = int(vertices[k])
            if v not in self._home:
                self._home[v] = self._nudge(v, q[k])
            if self._home[v] is not None:
                q[k] = self._home[v]
                snapped[k] = v
                good[k] = True
        return q, good, snapped

    def _nudge(self, v: int, q0: np.ndarray):
        for r in (1, 2):
            cand = np.clip(q0 + self._offsets[r], 0, self.bins - 1)
            centres = dequantise(cand, self.bins)
            _, i = self.tree.query(centres)
            hit = np.flatnonzero(self.used[i] == v)
            if len(hit):
                d = np.linalg.norm(centres[hit] - self.V[v], axis=1)
                return cand[hit[int(np.argmin(d))]]  # offsets are in a fixed order: ties break the same way
        return None

    def path(self, u: int, v: int, limit: float) -> frozenset | None:
        """Edges of the shortest path between vertices u and v as a frozenset of (lo, hi), None if none."""
        if u == v:
            return frozenset()
        s, t = (u, v) if u < v else (v, u)
        key = (s, t)
        if key in self.cache:
            return self.cache[key]
        dist, pred = dijkstra(self.G, indices=s, return_predecessors=True, limit=limit)
        if not np.isfinite(dist[t]):
            dist, pred = dijkstra(self.G, indices=s, return_predecessors=True)
        out = None
        if np.isfinite(dist[t]):
            edges, x = [], t
            while x != s:
                y = int(pred[x])
                edges.append((min(x, y), max(x, y)))
                x = y
            out = frozenset(edges)
        self.cache[key] = out
        return out


def vertex_home_bins(V: np.ndarray, F: np.ndarray, bins: int = 1024) -> np.ndarray:
    """(k, 3) int64 yzx bins, sorted, unique: every bin a tokenised seam endpoint of the mesh V
    (n, 3) in [-1, 1], F (m, 3) can be written at -- each used vertex's home bin (where the
    tokenizer writes it, :meth:`_Projector.homes`) and its plainly quantised bin."""
    proj = _Projector(V, F, bins)
    return _endpoint_bins(proj, proj.homes(proj.used)[0])


def _endpoint_bins(proj: _Projector, home: np.ndarray) -> np.ndarray:
    """:func:`vertex_home_bins` from a projector and its used vertices' home bins (u, 3) xyz."""
    both = np.concatenate([_yzx(home), _yzx(quantise(proj.V[proj.used], proj.bins))])
    return np.unique(both, axis=0)


def _point_segment_distance(P: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (p,) of points P (p, 3) to the segment a-b (a point when a == b)."""
    d = b - a
    L2 = float(d @ d)
    if L2 == 0.0:
        return np.linalg.norm(P - a, axis=1)
    t = np.clip((P - a) @ d / L2, 0.0, 1.0)
    return np.linalg.norm(P - (a + t[:, None] * d), axis=1)


def simplify_chain(path: np.ndarray, proj: _Projector, tol: float, exact: bool = True):
    """Cut a chain (vertex path (n,)) into as few straight pieces as it greedily can.

    Returns (list of (i, j) index pairs into ``path``, covering it in order; n inexact pieces).
    Endpoints are written at the vertices' home bins (:meth:`_Projector.homes`); a vertex is
    good when its home snaps back to it. A piece i..j is accepted
    when every vertex between lies within ``tol`` of the chord a-b and (if ``exact``) the chord,
    quantised, projects onto exactly the piece's edges -- allowing 2 edges of slack per end vertex
    that is not good (it snaps onto a neighbour, which no choice of piece can avoid). A one-edge
    piece is always accepted.

    Greedy from the start: the piece is grown by doubling its length while accepted, then the
    longest accepted end is found by bisection (acceptance is nearly monotone in the end; the
    result is always a valid cover). An end vertex that is not good is pulled back to a good
    one when that keeps the piece accepted. O(log n) projections per piece.
    """
    V = proj.V
    P = V[path]
    n = len(path) - 1
    lo = np.minimum(path[:-1], path[1:])
    hi = np.maximum(path[:-1], path[1:])
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(P[1:] - P[:-1], axis=1))])
    q, good, snapped = proj.homes(path)
    memo: dict = {}

    def accept(i: int, j: int):
        """None if rejected, else True (exact) / False (accepted with slack)."""
        if (i, j) in memo:
            return memo[(i, j)]
        out = None
        if path[i] != path[j] and not (q[i] == q[j]).all():
            dev = _point_segment_distance(P[i + 1:j], P[i], P[j]) if j > i + 1 else np.zeros(0)
            if len(dev) == 0 or float(dev.max()) <= tol:
                if not exact:
                    out = True
                else:
                    slack = 2 * int(not good[i]) + 2 * int(not good[j])
                    # the piece is a path of its own length, so the projection's shortest path is
                    # no longer than that when both ends snap home: search that far (plus slack)
                    reach = (cum[j] - cum[i]) * (1.0 + 1e-9) if not slack else (cum[j] - cum[i]) * 4.0
                    got = proj.path(int(snapped[i]), int(snapped[j]), limit=reach + 1e-12)
                    if got is not None:
                        piece = frozenset(zip(lo[i:j].tolist(), hi[i:j].tolist()))
                        d = len(got ^ piece)
                        if d <= slack:
                            out = d == 0
        memo[(i, j)] = out
        return out

    pieces, inexact = [], 0
    i = 0
    while i < n:
        ok_j, bad_j = i + 1, None
        step = 1
        while ok_j < n:  # gallop
            j = min(i + 2 * step, n)
            step *= 2
            if accept(i, j) is None:
                bad_j = j
                break
            ok_j = j
        if bad_j is not None:  # bisect between the longest accepted and the first rejected end
            while bad_j - ok_j > 1:
                mid = (ok_j + bad_j) // 2
                if accept(i, mid) is None:
                    bad_j = mid
                else:
                    ok_j = mid
        j = ok_j
        if not good[j] and j < n:  # end on a vertex that survives quantisation, if one is near
            for k in range(j - 1, max(i, j - 4), -1):
                if good[k] and accept(i, k) is not None:
                    j = k
                    break
        res = accept(i, j)
        if j == i + 1 and res is None:
            res = not exact  # a single edge goes in whatever it projects to
        if exact and res is not True:
            inexact += 1
        pieces.append((i, j))
        i = j
    return pieces, inexact, q


def chains_to_segments(V, chains, proj: _Projector, tol: float, exact: bool = True):
    """Chains -> segments (s, 2, 3) xyz float at the endpoints' home bin centres, and n inexact."""
    segs, inexact = [], 0
    for path in chains:
        pieces, bad, q = simplify_chain(path, proj, tol, exact)
        inexact += bad
        for i, j in pieces:
            segs.append((q[i], q[j]))
    if not segs:
        return np.zeros((0, 2, 3)), inexact
    return dequantise(np.asarray(segs, dtype=np.int64), proj.bins), inexact


def tokenize_mesh(V: np.ndarray, F: np.ndarray, seam_edges: np.ndarray, cfg: TokenizerConfig | None = None,
                  verify: bool = True, topo=None):
    """Seam edges of a normalised mesh -> (tokens int32 (2 + 6 s,), :class:`TokenizeInfo`).

    V (n, 3) in [-1, 1]^3, F (m, 3), seam_edges (k, 2) vertex pairs. With ``verify`` the tokens
    are decoded and projected once more to measure edge recall/precision (``info``).
    Raises :class:`SequenceTooLong` when even ``cfg.max_tolerance`` gives more than ``cfg.max_tokens``.
    """
    import time

    t0 = time.perf_counter()
    cfg = cfg or TokenizerConfig()
    vocab = cfg.vocab
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if len(V) and not np.abs(V).max() <= 1.0 + 1e-6:  # also catches NaN
        raise TokenError(None, f"vertices outside [-1, 1]^3 (max |coordinate| {np.abs(V).max():g}): "
                               "tokens quantise the normalised mesh (normalise_vertices, as curate does)")
    topo = topo or edge_topology(F)
    E = np.unique(np.sort(np.asarray(seam_edges, dtype=np.int64).reshape(-1, 2), axis=1), axis=0)
    E = E[E[:, 0] != E[:, 1]]
    info = TokenizeInfo(n_seam_edges=len(E))
    chains = seam_chains(V, E, cfg.bins)
    info.n_chains = len(chains)
    proj = _Projector(V, F, cfg.bins, topo=topo)
    if chains:
        on_chain = np.unique(np.concatenate(chains))
        _, good, _ = proj.homes(on_chain)
        info.moved_vertices = int((proj.snap(on_chain) != on_chain).sum())
        info.lost_vertices = int((~good).sum())
    tokens = None
    for k, tol in enumerate(cfg.tolerances()):
        segs, inexact = chains_to_segments(V, chains, proj, tol, cfg.exact)
        tokens = encode_segments(segs, vocab)
        info.tries, info.tolerance, info.inexact_segments = k + 1, float(tol), inexact
        info.dropped_segments = int(len(segs) - (len(tokens) - 2) // 6)
        if len(tokens) <= cfg.max_tokens:
            break
    else:
        raise SequenceTooLong(None, f"{(len(tokens) - 2) // 6} segments = {len(tokens)} tokens at tolerance "
                                    f"{cfg.tolerances()[-1]:g}, over max_tokens {cfg.max_tokens}")
    info.n_segments = (len(tokens) - 2) // 6
    info.n_tokens = len(tokens)
    if verify:
        got = tokens_to_seam_edges(V, F, tokens, vocab, topo=topo)
        info.recall, info.precision = edge_recall_precision(got, E)
    info.seconds = time.perf_counter() - t0
    return tokens, info


def edge_recall_precision(got: np.ndarray, want: np.ndarray) -> tuple[float, float]:
    """(recall, precision) of edge set ``got`` against ``want`` (both (k, 2)); 1.0 for empty sets."""
    g = {tuple(e) for e in np.sort(np.asarray(got, dtype=np.int64).reshape(-1, 2), axis=1).tolist()}
    w = {tuple(e) for e in np.sort(np.asarray(want, dtype=np.int64).reshape(-1, 2), axis=1).tolist()}
    hit = len(g & w)
    return (hit / len(w) if w else 1.0), (hit / len(g) if g else 1.0)


def normalise_vertices(V: np.ndarray):
    """Centre the bounding box and scale its longest side to 2 (into [-1, 1]^3).

    Returns (V' (n, 3) float64, centre (3,), scale) with V = V' * scale + centre."""
    V = np.asarray(V, dtype=np.float64)
    lo, hi = V.min(axis=0), V.max(axis=0)
    centre = (lo + hi) / 2
    scale = float((hi - lo).max()) / 2 or 1.0
    return (V - centre) / scale, centre, scale


def split_of(mesh_id: str, val_fraction: float) -> str:
    """"train" or "val" for a source mesh, from a hash of its id (stable across runs and machines)."""
    h = int(hashlib.sha256(str(mesh_id).encode()).hexdigest()[:12], 16) / float(16 ** 12)
    return "val" if h < val_fraction else "train"


# ----------------------------------------------------------------------------------------------
# token shards: CURATED -> TOKENS (docs/tokens.md)
# ----------------------------------------------------------------------------------------------

TOKENS_FORMAT = "seamcraft-tokens"
TOKENS_SCHEMA_VERSION = 1
# bumped whenever the same settings would produce different tokens (part of each chunk's fingerprint)
TOKENIZER_VERSION = 2
TOKENS_META_KEY = b"seamcraft.tokens"
TOKENS_MANIFEST = "manifest.json"
TOKENS_REJECTED = "rejected.csv"
CHUNK_PREFIX = "tokens-"

# rejected.csv's ``reason`` column
REJECT_REASONS = {
    "too_long": "more than max_tokens even at max_tolerance",
    "internal_error": "a bug in seamcraft (detail has the exception)",
}

INFO_FIELDS = (("n_seam_edges", "int32"), ("n_chains", "int32"), ("tolerance", "float64"), ("tries", "int32"),
               ("moved_vertices", "int32"), ("lost_vertices", "int32"), ("inexact_segments", "int32"), ("dropped_segments", "int32"),
               ("recall", "float64"), ("precision", "float64"), ("seconds", "float64"))


def tokens_schema():
    import pyarrow as pa

    return pa.schema([
        ("id", pa.string()),
        ("source", pa.string()),
        ("split", pa.string()),  # "train" / "val", by a hash of id (split_of)
        ("tokens", pa.list_(pa.int32())),  # (2 + 6 n_segments,) BOS ... EOS, no PAD
        ("n_segments", pa.int32()),
        ("n_vertices", pa.int32()),
        ("n_faces", pa.int32()),
        ("V", pa.list_(pa.float32())),  # (n, 3) row-major, normalised into [-1, 1]^3 (as curated)
        ("F", pa.list_(pa.int32())),  # (m, 3)
        ("seam_edges", pa.list_(pa.int32())),  # (k, 2) the artist seams the tokens were made from
        ("centre", pa.list_(pa.float64(), 3)),  # original positions = V * scale + centre
        ("scale", pa.float64()),
        ("info", pa.struct([(n, getattr(pa, t)()) for n, t in INFO_FIELDS])),
    ])


def _list_array(parts, value_type):
    import pyarrow as pa

    np_dtype = np.float32 if value_type == pa.float32() else np.int32
    lengths = np.array([len(p) for p in parts], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int32)
    values = np.concatenate(parts).astype(np_dtype) if parts else np.zeros(0, np_dtype)
    return pa.ListArray.from_arrays(pa.array(offsets, type=pa.int32()), pa.array(values, type=value_type))


def _rows_table(rows: list[dict], meta: dict):
    import pyarrow as pa

    schema = tokens_schema()
    arrays = []
    for f in schema:
        if f.name in ("tokens", "V", "F", "seam_edges"):
            arrays.append(_list_array([np.ascontiguousarray(r[f.name]).reshape(-1) for r in rows], f.type.value_type))
        elif f.name == "centre":
            arrays.append(pa.array([[float(x) for x in r["centre"]] for r in rows], type=f.type))
        elif f.name == "info":
            arrays.append(pa.array([{n: r["info"][n] for n, _ in INFO_FIELDS} for r in rows], type=f.type))
        else:
            arrays.append(pa.array([r[f.name] for r in rows], type=f.type))
    kv = {TOKENS_META_KEY: json.dumps(meta, sort_keys=True).encode("utf-8")}
    return pa.Table.from_arrays(arrays, schema=schema.with_metadata(kv))


def _chunk_meta(path) -> dict:
    return parquet_meta(path, TOKENS_META_KEY, TOKENS_SCHEMA_VERSION, "seamcraft tokens shard", TokenError)


def _chunk_files(folder) -> list[Path]:
    return sorted(p for p in Path(folder).glob(f"{CHUNK_PREFIX}*.parquet") if p.is_file())


@dataclass
class TokenRow:
    """One tokenised mesh, as training reads it.

    tokens (2 + 6 s,) int32 BOS..EOS; V (n, 3) float32 normalised; F (m, 3) int32;
    seam_edges (k, 2) int32 artist seams; original positions = V * scale + centre.
    """

    id: str
    source: str
    split: str
    tokens: np.ndarray
    V: np.ndarray
    F: np.ndarray
    n_segments: int = 0
    seam_edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int32))
    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))
    scale: float = 1.0
    info: dict = field(default_factory=dict)


def read_tokens_manifest(folder) -> dict:
    """manifest.json of a finished tokens folder. Raises TokenError if absent or unreadable."""
    folder = Path(folder)
    if not folder.is_dir():
        raise TokenError(folder, "no such tokens folder")
    p = folder / TOKENS_MANIFEST
    if not p.is_file():
        raise TokenError(folder, "no manifest.json: not a tokens folder, or `seamcraft tokenize` did not finish "
                                 "(rerun it: it resumes)")
    try:
        m = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise TokenError(p, "unreadable manifest (rerun `seamcraft tokenize`: it rewrites it)") from None
    if m.get("format") != TOKENS_FORMAT:
        raise TokenError(p, f"not a tokens manifest (no \"format\": \"{TOKENS_FORMAT}\")")
    return m


def iter_tokens(folder, split: str | None = None, with_mesh: bool = True, batch_size: int = 64):
    """Every row of a finished tokens folder (shards in name order, rows in curated order).

    split: None for all, or "train" / "val". with_mesh=False skips V/F/seam_edges (faster when
    only tokens are needed; they are then empty arrays). Yields :class:`TokenRow`.
    """
    import pyarrow.parquet as pq

    if split not in (None, "train", "val"):
        raise ValueError(f"split must be None, 'train' or 'val', not {split!r}")
    folder = Path(folder)
    manifest = read_tokens_manifest(folder)
    heavy = ("V", "F", "seam_edges") if with_mesh else ()
    cols_wanted = ["id", "source", "split", "tokens", "n_segments", "centre", "scale", "info", *heavy]
    for entry in manifest["files"]:
        path = folder / entry["file"]
        if not path.is_file():
            raise TokenError(path, "listed in manifest.json but missing (rerun `seamcraft tokenize`)")
        _chunk_meta(path)
        pf = pq.ParquetFile(str(path))
        for batch in pf.iter_batches(batch_size=batch_size, columns=cols_wanted):
            c = {n: batch.column(n) for n in batch.schema.names}
            flat = {k: _flat(c[k]) for k in ("tokens", *heavy)}
            ids, sources, splits = c["id"].to_pylist(), c["source"].to_pylist(), c["split"].to_pylist()
            nseg, centres, scales, infos = (c["n_segments"].to_pylist(), c["centre"].to_pylist(),
                                            c["scale"].to_pylist(), c["info"].to_pylist())
            for i in range(batch.num_rows):
                if split is not None and splits[i] != split:
                    continue

                yield TokenRow(id=ids[i], source=sources[i], split=splits[i],
                               tokens=_row_part(flat, "tokens", i, (-1,), np.int32),
                               V=_row_part(flat, "V", i, (-1, 3), np.float32),
                               F=_row_part(flat, "F", i, (-1, 3), np.int32),
                               n_segments=int(nseg[i]), seam_edges=_row_part(flat, "seam_edges", i, (-1, 2), np.int32),
                               centre=np.asarray(centres[i], dtype=np.float64), scale=float(scales[i]),
                               info=infos[i])


def _row_part(flat: dict, key: str, i: int, shape, dtype) -> np.ndarray:
    """Row i of a flattened list column, reshaped, as a writable copy (empty if not read)."""
    if key not in flat:
        return np.zeros((0,) + tuple(shape[1:]), dtype=dtype)
    values, offsets = flat[key]
    return values[offsets[i]:offsets[i + 1]].reshape(shape).copy()


def _flat(arr):
    offsets = arr.offsets.to_numpy()
    values = arr.values.to_numpy(zero_copy_only=False)
    return values, (offsets - offsets[0]) if len(offsets) else offsets


def _content_hash(m) -> str:
    """Hash of what a curated row contributes to its token row."""
    h = hashlib.sha256()
    for a in (m.V, m.F, m.seam_edges, np.asarray(m.centre, dtype=np.float64), np.float64(m.scale)):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(str(m.source).encode())
    return h.hexdigest()[:16]


def _tokenize_one(V, F, seam_edges, cfg: TokenizerConfig):
    """Worker body: ('ok', tokens, info dict) or ('rejected', reason, detail)."""
    try:
        tokens, info = tokenize_mesh(V, F, seam_edges, cfg)
        return ("ok", tokens, info.to_dict())
    except SequenceTooLong as err:
        return ("rejected", "too_long", err.problem)
    except Exception as err:  # noqa: BLE001 -- a bug on one mesh must not lose the others: recorded, counted
        return ("rejected", "internal_error", f"{type(err).__name__}: {err}"[:300])


class TokenizeReporter:
    """Progress hooks; the CLI's draws a bar. The default does nothing."""

    def start(self, total: int) -> None: ...

    def advance(self, name: str, status: str) -> None: ...


def _cfg_fingerprint(cfg: TokenizerConfig, val_fraction: float) -> str:
    doc = json.dumps({"cfg": cfg.to_dict(), "val_fraction": val_fraction, "schema": TOKENS_SCHEMA_VERSION,
                      "tokenizer": TOKENIZER_VERSION}, sort_keys=True)
    return hashlib.sha256(doc.encode()).hexdigest()[:12]


def tokenize_curated(curated, out_dir, cfg: TokenizerConfig | None = None, val_fraction: float = 0.05,
                     workers: int = 1, chunk_size: int = 32, reporter: TokenizeReporter | None = None) -> dict:
    """Tokenise every mesh of a curated folder into ``out_dir``; resumes; returns the manifest.

    Rows are read with :func:`seamcrafter.curate.iter_curated` (its deterministic order) and cut
    into chunks of ``chunk_size``; each chunk becomes one Parquet file, written atomically, named
    after its members and the settings (so a rerun skips finished chunks and a killed run leaves
    only whole files). ``manifest.json`` and ``rejected.csv`` are rebuilt from the chunk files at
    the end. A folder holds one configuration: other settings raise TokenError.
    """
    from concurrent.futures import ProcessPoolExecutor
    from itertools import islice

    from .curate import iter_curated, read_manifest
    from .io_util import atomic_open, ensure_writable

    cfg = cfg or TokenizerConfig()
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), not {val_fraction}")
    reporter = reporter or TokenizeReporter()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise TokenError(out, "is a file, not a folder (-o takes the tokens folder)")
    curated = Path(curated)
    if not curated.is_dir():
        raise TokenError(curated, "no such curated folder")
    # reads every chunk's metadata: a broken curated folder fails here, before anything is written
    total = int(read_manifest(curated)["counts"]["accepted"])
    ensure_writable(out / TOKENS_MANIFEST)
    fp = _cfg_fingerprint(cfg, val_fraction)
    for p in _chunk_files(out):
        theirs = _chunk_meta(p).get("fingerprint")
        if theirs != fp:
            raise TokenError(out, "holds tokens made with other settings (bins/tolerance/max_tokens/val_fraction); "
                                  "tokenize into a new folder, or delete this one")
    for p in out.glob(f".{CHUNK_PREFIX}*"):  # temp files of a killed run
        p.unlink(missing_ok=True)

    import time

    t0 = time.perf_counter()
    meshes = iter_curated(curated)
    expected, written, resumed = set(), 0, 0
    pool = ProcessPoolExecutor(max_workers=workers) if workers > 1 else None
    try:
        reporter.start(total)
        for c in range(1 << 62):
            members = list(islice(meshes, chunk_size))
            if not members:
                break
            # named after the settings and the members' content (not just ids): a re-curated
            # folder with changed rows recomputes exactly the chunks whose rows changed
            h = hashlib.sha256(json.dumps([fp, [[m.id, _content_hash(m)] for m in members]]).encode()).hexdigest()[:8]
            name = f"{CHUNK_PREFIX}{c:05d}-{h}.parquet"
            expected.add(name)
            if (out / name).exists():
                resumed += 1
                for m in members:
                    reporter.advance(m.source, "resumed")
                continue
            args = [(m.V, m.F, m.seam_edges, cfg) for m in members]
            if pool is None:
                results = (_tokenize_one(*a) for a in args)
            else:
                results = pool.map(_tokenize_one, *zip(*args))
            rows, rejected = [], []
            for m, res in zip(members, results):
                if res[0] == "ok":
                    tokens, info = res[1], res[2]
                    rows.append({"id": m.id, "source": m.source, "split": split_of(m.id, val_fraction),
                                 "tokens": tokens, "n_segments": (len(tokens) - 2) // 6,
                                 "n_vertices": len(m.V), "n_faces": len(m.F), "V": m.V, "F": m.F,
                                 "seam_edges": m.seam_edges, "centre": m.centre, "scale": m.scale, "info": info})
                    reporter.advance(m.source, "ok")
                else:
                    rejected.append({"id": m.id, "source": m.source, "reason": res[1], "detail": res[2]})
                    reporter.advance(m.source, res[1])
            meta = {"format": TOKENS_FORMAT, "schema_version": TOKENS_SCHEMA_VERSION, "fingerprint": fp,
                    "chunk": c, "members": [m.id for m in members], "rejected": rejected}
            import pyarrow.parquet as pq

            with atomic_open(out / name, "wb") as fh:
                pq.write_table(_rows_table(rows, meta), fh, compression="zstd")
            written += 1
    finally:
        if pool is not None:
            pool.shutdown()
    for p in _chunk_files(out):  # chunks of an older curated folder
        if p.name not in expected:
            p.unlink(missing_ok=True)
    return rebuild_tokens_manifest(out, cfg, val_fraction, curated=str(curated),
                                   run={"chunks_written": written, "chunks_resumed": resumed, "workers": workers,
                                        "seconds": round(time.perf_counter() - t0, 3)})


def _stats(xs) -> dict | None:
    if len(xs) == 0:
        return None
    a = np.asarray(xs, dtype=np.float64)
    return {"min": float(a.min()), "median": float(np.median(a)), "p90": float(np.percentile(a, 90)),
            "p95": float(np.percentile(a, 95)), "max": float(a.max()), "mean": float(a.mean())}


def rebuild_tokens_manifest(folder, cfg: TokenizerConfig, val_fraction: float, curated: str | None = None,
                            run: dict | None = None) -> dict:
    """Write manifest.json and rejected.csv of a tokens folder from its chunk files."""
    import csv
    import io

    import pyarrow.parquet as pq

    from . import __version__
    from .io_util import atomic_write_all

    folder = Path(folder)
    files, rejected = [], []
    lengths, splits, recall, precision, moved, inexact = [], [], [], [], [], []
    for p in _chunk_files(folder):
        meta = _chunk_meta(p)
        t = pq.read_table(str(p), columns=["split", "tokens", "info"])
        toks = t.column("tokens").combine_chunks()
        lengths += np.diff(toks.offsets.to_numpy()).tolist() if len(toks) else []
        splits += t.column("split").to_pylist()
        for inf in t.column("info").to_pylist():
            recall.append(inf["recall"])
            precision.append(inf["precision"])
            moved.append(inf["moved_vertices"])
            inexact.append(inf["inexact_segments"])
        rejected += meta["rejected"]
        files.append({"file": p.name, "rows": t.num_rows, "rejected": len(meta["rejected"])})
    by_reason: dict = {}
    for r in rejected:
        by_reason[r["reason"]] = by_reason.get(r["reason"], 0) + 1
    vocab = cfg.vocab
    manifest = {
        "format": TOKENS_FORMAT,
        "schema_version": TOKENS_SCHEMA_VERSION,
        "seamcraft_version": __version__,
        "tokenizer_version": TOKENIZER_VERSION,
        "vocab": vocab.to_dict(),
        "cfg": cfg.to_dict(),
        "val_fraction": val_fraction,
        "curated": curated,
        "counts": {"rows": len(lengths), "train": splits.count("train"), "val": splits.count("val"),
                   "rejected": len(rejected), "rejected_by_reason": dict(sorted(by_reason.items()))},
        "tokens": _stats(lengths),
        "segments": _stats([(n - 2) // 6 for n in lengths]),
        "recall": _stats(recall),
        "precision": _stats(precision),
        "moved_vertices_total": int(sum(moved)),
        "inexact_segments_total": int(sum(inexact)),
        "run": run or {},
        "files": files,
    }
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["id", "source", "reason", "detail"])
    for r in sorted(rejected, key=lambda r: r["source"]):
        w.writerow([r["id"], r["source"], r["reason"], r["detail"]])
    atomic_write_all([(folder / TOKENS_MANIFEST, (json.dumps(manifest, indent=1) + "\n").encode("utf-8")),
                      (folder / TOKENS_REJECTED, buf.getvalue().encode("utf-8"))])
    return manifest


# ----------------------------------------------------------------------------------------------
# decoding to seams files
# ----------------------------------------------------------------------------------------------


def read_token_file(path) -> np.ndarray:
    """One token sequence from a file: ``.npy`` (1-D integers), ``.json`` (a list of integers,
    or an object with a ``"tokens"`` list), or text (integers separated by spaces, commas or
    newlines). Raises TokenError. The grammar is checked when it is decoded."""
    p = Path(path)
    if not p.exists():
        raise TokenError(path, "no such file")
    if p.is_dir():
        raise TokenError(path, "is a folder, not a token sequence file")
    try:
        if p.suffix.lower() == ".npy":
            try:
                t = np.load(p, allow_pickle=False)
            except ValueError as exc:
                raise TokenError(path, f"not a readable .npy array ({exc})") from None
        else:
            text = p.read_text(encoding="utf-8")
            if p.suffix.lower() == ".json":
                try:
                    doc = json.loads(text)
                except json.JSONDecodeError as exc:
                    raise TokenError(path, f"not JSON (line {exc.lineno}: {exc.msg})") from None
                if isinstance(doc, dict):
                    doc = doc.get("tokens")
                if not isinstance(doc, list) or not all(isinstance(x, int) and not isinstance(x, bool) for x in doc):
                    raise TokenError(path, "expected a JSON list of integer tokens (or {\"tokens\": [...]})")
                t = np.asarray(doc, dtype=np.int64)
            else:
                parts = text.replace(",", " ").split()
                try:
                    t = np.asarray([int(x) for x in parts], dtype=np.int64)
                except ValueError:
                    bad = next(x for x in parts if not x.lstrip("-").isdigit())
                    raise TokenError(path, f"not a list of integer tokens ({bad[:20]!r})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TokenError(path, f"can't read ({getattr(exc, 'strerror', None) or exc})") from None
    if t.ndim != 1:
        raise TokenError(path, f"expected one 1-D token sequence, got shape {t.shape}")
    return t


def seams_from_tokens(mesh, tokens, vocab: Vocab = Vocab(), centre=None, scale=None, **extra):
    """A :class:`~seamcrafter.seams.SeamSet` for ``mesh`` from a token sequence.

    The tokens are in the mesh's normalised frame: ``centre``/``scale`` (positions =
    normalised * scale + centre) default to the bounding box of the mesh's used vertices, as
    curate normalises. Segments are stored in the mesh's own coordinates, together with their
    projected edges. Raises TokenError on bad grammar.
    """
    from .seams import SeamSet

    V = np.asarray(mesh.V, dtype=np.float64)
    F = np.asarray(mesh.F, dtype=np.int64)
    if centre is None or scale is None:
        _, centre, scale = normalise_vertices(V[np.unique(F)])
    centre = np.asarray(centre, dtype=np.float64)
    segs = decode_tokens(tokens, vocab)
    # nearest vertices and shortest paths are unchanged by a uniform scale and a translation
    edges = project_segments((V - centre) / scale, F, segs)
    return SeamSet.for_mesh(mesh, edges=edges, segments=segs * scale + centre, source="tokens", **extra)


def decode_tokens_folder(folder, out_dir, split: str | None = None, onto: str = "source", reporter=None) -> list[dict]:
    """Seams files for the rows of a tokens folder: ``out_dir/<stem>-<id>.seams.json`` + index.jsonl.

    onto "source": project onto the source mesh file (seams usable with ``seamcraft unwrap`` on
    it), falling back to the curated copy when the source can't be loaded; "curated": always the
    curated copy (positions V * scale + centre, its vertex numbering). Returns index records.
    """
    from .errors import MeshError
    from .io_util import atomic_write_text, ensure_writable
    from .mesh import Mesh, load_mesh
    from .seams import write_seams

    if onto not in ("source", "curated"):
        raise ValueError(f"onto must be 'source' or 'curated', not {onto!r}")
    manifest = read_tokens_manifest(folder)
    vocab = Vocab(int(manifest["vocab"]["bins"]))
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise TokenError(out, "is a file, not a folder (-o takes the seams folder)")
    ensure_writable(out / "index.jsonl")
    records = []
    reporter = reporter or TokenizeReporter()
    reporter.start(int(manifest["counts"]["val" if split == "val" else "train"]) if split else int(manifest["counts"]["rows"]))
    for row in iter_tokens(folder, split=split):
        mesh, used = None, "curated"
        if onto == "source":
            try:
                mesh, used = load_mesh(row.source), "source"
            except MeshError:
                mesh = None
        if mesh is None:
            mesh = Mesh(V=row.V.astype(np.float64) * row.scale + row.centre, F=row.F.astype(np.int64),
                        source=row.source)
        seams = seams_from_tokens(mesh, row.tokens, vocab, centre=row.centre, scale=row.scale,
                                  token_row=row.id, projected_onto=used)
        name = f"{Path(row.source).stem}-{row.id}.seams.json"
        write_seams(out / name, seams)
        records.append({"id": row.id, "source": row.source, "split": row.split, "file": name, "onto": used,
                        "segments": len(seams.segments), "edges": len(seams.edges)})
        reporter.advance(row.source, used)
    atomic_write_text(out / "index.jsonl", "".join(json.dumps(r) + "\n" for r in records))
    return records
