"""Mesh connectivity: edges, UV seams, UV islands, and cutting a mesh along seams.

Conventions (libigl's): face corner ``k`` of face ``f`` owns the half-edge
``F[f, k] -> F[f, (k + 1) % 3]``. Undirected edges are stored as sorted vertex pairs ``E (k, 2)``
and ``EMAP (m, 3)`` gives the edge of every face corner.

All functions are numpy in, numpy out, and vectorised: no Python loop over faces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components


@dataclass
class EdgeTopology:
    """Undirected edges of a triangle mesh and their incident face corners.

    E           (k, 2) int64  sorted vertex pairs
    EMAP        (m, 3) int64  edge of each face corner
    face_count  (k,)   int64  faces on each edge (1 = open boundary, > 2 = non-manifold)
    order       (3m,)  int64  face-corner ids (f * 3 + c) sorted by edge
    start       (k + 1,)      edge e's corners are order[start[e]:start[e + 1]]
    """

    E: np.ndarray
    EMAP: np.ndarray
    face_count: np.ndarray
    order: np.ndarray
    start: np.ndarray

    @property
    def n_edges(self) -> int:
        return int(len(self.E))

    def manifold_pairs(self):
        """For edges with exactly two faces: (edge ids, corner id a, corner id b)."""
        two = np.flatnonzero(self.face_count == 2)
        first = self.order[self.start[two]]
        second = self.order[self.start[two] + 1]
        return two, first, second


def edge_topology(F: np.ndarray) -> EdgeTopology:
    F = np.asarray(F, dtype=np.int64)
    m = len(F)
    a = F.reshape(-1)
    b = F[:, [1, 2, 0]].reshape(-1)
    n = int(F.max()) + 1 if m else 0
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    # one int64 key per undirected edge: much faster to sort than rows. One stable sort gives
    # the edges (its distinct keys), each corner's edge, and the corners in edge order
    key = lo * n + hi
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    new = np.ones(len(key), dtype=bool)
    new[1:] = sorted_key[1:] != sorted_key[:-1]
    keys = sorted_key[new]
    inverse = np.empty(len(key), dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    E = np.stack([keys // max(n, 1), keys % max(n, 1)], axis=1)
    EMAP = inverse.reshape(m, 3)
    face_count = np.bincount(inverse, minlength=len(E))
    start = np.concatenate([[0], np.cumsum(face_count)])
    return EdgeTopology(E=E.astype(np.int64), EMAP=EMAP, face_count=face_count, order=order, start=start)


def edge_lookup(E: np.ndarray, n_vertices: int):
    """A function mapping vertex pairs (p, 2) to edge ids (p,), -1 where no such edge exists."""
    keys = E[:, 0] * n_vertices + E[:, 1]
    sorter = np.argsort(keys)
    sorted_keys = keys[sorter]

    def find(pairs) -> np.ndarray:
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        lo = np.minimum(pairs[:, 0], pairs[:, 1])
        hi = np.maximum(pairs[:, 0], pairs[:, 1])
        q = lo * n_vertices + hi
        pos = np.searchsorted(sorted_keys, q)
        pos = np.clip(pos, 0, max(len(sorted_keys) - 1, 0))
        found = (len(sorted_keys) > 0) & (sorted_keys[pos] == q) & (lo >= 0) & (hi < n_vertices) & (lo != hi)
        return np.where(found, sorter[pos], -1)

    return find


def edge_lengths(V: np.ndarray, E: np.ndarray) -> np.ndarray:
    """(k,) length of each edge (k, 2), kept above zero for graph searches (a zero weight is no
    edge to scipy's csgraph) by a margin relative to the mesh's own scale, so that the same mesh
    in other units takes the same paths."""
    length = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    return length + 1e-12 * (float(length.mean()) if len(length) else 0.0)


def weighted_graph(n: int, i: np.ndarray, j: np.ndarray, w: np.ndarray) -> sp.csr_matrix:
    """Symmetric sparse (n, n) graph with an edge of weight w[k] between i[k] and j[k]."""
    return sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n)).tocsr()


# graphs of at most this many nodes are labelled by pointer jumping in numpy (_jump_components):
# below it, scipy's sparse-matrix set-up costs more than the whole numpy labelling. Measured
# (medians of 7) on the helmet's first faces with 5% of edges cut: the corner graph cut_wedges
# labels, 2,100 / 6,000 / 15,000 nodes: 0.37 / 0.86 / 1.44 ms against scipy's 0.90 / 1.42 / 1.88;
# the face graph, 700 / 2,000 / 3,000 faces: 0.31 / 0.71 / 0.98 against 0.70 / 1.03 / 0.81
# (jumping's rounds grow with the graph's length; at 23k faces 13.5 against 9.8 ms)
SMALL_GRAPH_NODES = 2000


def _components(n: int, i: np.ndarray, j: np.ndarray):
    """Connected components of an n-node graph given as edge lists i, j: (count, labels (n,)
    int32), components numbered in the order of their lowest node (as scipy's csgraph does)."""
    if n <= SMALL_GRAPH_NODES:
        return _jump_components(n, i, j)
    # float64 data: csgraph converts anything else to it first (measured: 25-30% of a call on
    # the graphs of a few hundred nodes the search builds by the thousand)
    g = sp.csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    return connected_components(g, directed=False)


def _jump_components(n: int, i: np.ndarray, j: np.ndarray):
    """_components by hooking and pointer jumping: each node's parent is the lowest node it is
    known to be joined to (parent <= node, so the forest never cycles); every edge between two
    trees hooks the higher root under the lower, then every node jumps to its root, until no
    edge joins two trees. Each node ends under its component's lowest node."""
    parent = np.arange(n, dtype=np.int64)
    i = np.asarray(i, dtype=np.int64)
    j = np.asarray(j, dtype=np.int64)
    while len(i):
        ri, rj = parent[i], parent[j]
        apart = ri != rj
        if not apart.any():
            break
        i, j, ri, rj = i[apart], j[apart], ri[apart], rj[apart]
        np.minimum.at(parent, np.maximum(ri, rj), np.minimum(ri, rj))
        while True:
            up = parent[parent]
            if (up == parent).all():  # (np.array_equal's checks cost more than this, ~10x a call)
                break
            parent = up
    # a component's root is its lowest node (parent <= node): numbered in order, roots are
    # ranked by a running count (np.unique's sort cost a fifth of the call)
    root = parent == np.arange(n)
    rank = np.cumsum(root) - 1
    return int(rank[-1] + 1) if n else 0, rank[parent].astype(np.int32)


# ----------------------------------------------------------------------------------------------
# UV islands and artist seams (the scorer's definitions)
# ----------------------------------------------------------------------------------------------


def _float_bits(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64) + 0.0).view(np.int64)


def uv_islands(F: np.ndarray, uv: np.ndarray, topo: EdgeTopology | None = None):
    """UV islands: faces joined through edges whose UV corners agree on both faces.

    F (m, 3), uv (m, 3, 2) per-corner UVs (NaN rows = face without UV).
    Returns (n_islands, labels (m,) int64) with label -1 for faces without UV. Adjacency is by
    edge only (two faces touching at a vertex are not joined); on a non-manifold edge every pair
    of faces whose corners agree is joined.
    """
    F = np.asarray(F, dtype=np.int64)
    m = len(F)
    topo = topo or edge_topology(F)
    has_uv = np.isfinite(uv).all(axis=(1, 2))
    # For face corner (f, c): its edge, and the UVs it gives the edge's lower and higher vertex.
    uv_next = uv[:, [1, 2, 0]]
    a = F.reshape(-1)
    b = F[:, [1, 2, 0]].reshape(-1)
    ua = uv.reshape(-1, 2)
    ub = uv_next.reshape(-1, 2)
    swap = a > b
    u_lo = np.where(swap[:, None], ub, ua)
    u_hi = np.where(swap[:, None], ua, ub)
    key = np.concatenate([_float_bits(u_lo), _float_bits(u_hi)], axis=1)
    corner_has = np.repeat(has_uv, 3)
    # Two-face edges (nearly all of them): join the faces when both have UV and their keys
    # agree. Other edges: group their corners by (edge, key) and join each group.
    two, c1, c2 = topo.manifold_pairs()
    ok = corner_has[c1] & corner_has[c2] & (key[c1] == key[c2]).all(axis=1)
    i, j = [c1[ok] // 3], [c2[ok] // 3]
    n_nodes = m
    corners = np.flatnonzero((topo.face_count[topo.EMAP.reshape(-1)] > 2) & corner_has)
    if len(corners):
        gkey = np.concatenate([topo.EMAP.reshape(-1)[corners, None], key[corners]], axis=1)
        _, group = np.unique(gkey, axis=0, return_inverse=True)
        i.append(corners // 3)
        j.append(m + group.reshape(-1))  # group nodes after the face nodes
        n_nodes = m + int(group.max()) + 1
    _, labels = _components(n_nodes, np.concatenate(i), np.concatenate(j))
    labels = labels[:m]
    # renumber islands over faces with UV only, in order of first face
    out = np.full(m, -1, dtype=np.int64)
    if has_uv.any():
        _, first, inv = np.unique(labels[has_uv], return_index=True, return_inverse=True)
        order = np.argsort(first)
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        out[has_uv] = rank[inv.reshape(-1)]
        return int(len(first)), out
    return 0, out


def uv_seam_edges(F: np.ndarray, uv: np.ndarray, topo: EdgeTopology | None = None) -> np.ndarray:
    """Artist seams: edges (k, 2) where the UV is discontinuous, plus open boundary edges.

    An edge is a seam when its faces don't all agree about the UVs of its two endpoints, or when
    it has a single face; a non-manifold edge whose faces agree in pairs is no seam (each pair
    is a sheet continuous in UV). Faces without UV take no part (an edge with no UV faces is no seam).
    """
    topo = topo or edge_topology(F)
    return topo.E[uv_seam_mask(F, uv, topo)]


def uv_seam_mask(F, uv, topo: EdgeTopology) -> np.ndarray:
    F = np.asarray(F, dtype=np.int64)
    has_uv = np.isfinite(uv).all(axis=(1, 2))
    a = F.reshape(-1)
    b = F[:, [1, 2, 0]].reshape(-1)
    ua = uv.reshape(-1, 2)
    ub = uv[:, [1, 2, 0]].reshape(-1, 2)
    swap = a > b
    u_lo = np.where(swap[:, None], ub, ua)
    u_hi = np.where(swap[:, None], ua, ub)
    corner_key = np.concatenate([_float_bits(u_lo), _float_bits(u_hi)], axis=1)
    corner_has = np.repeat(has_uv, 3)
    e_of = topo.EMAP.reshape(-1)
    # an edge is continuous iff all its UV corners carry the same key and it has >= 2 of them
    sel = np.flatnonzero(corner_has)
    e_sel = e_of[sel]
    order = np.lexsort((*corner_key[sel].T[::-1], e_sel))
    e_sorted = e_sel[order]
    k_sorted = corner_key[sel][order]
    same_as_prev = np.zeros(len(order), dtype=bool)
    same_as_prev[1:] = (e_sorted[1:] == e_sorted[:-1]) & (k_sorted[1:] == k_sorted[:-1]).all(axis=1)
    new_key = ~same_as_prev  # start of a distinct (edge, key) run
    n_keys = np.bincount(e_sorted, weights=new_key, minlength=topo.n_edges)
    n_uv_corners = np.bincount(e_sel, minlength=topo.n_edges)
    seam = (n_uv_corners >= 1) & ((n_keys > 1) | (n_uv_corners == 1))
    # A non-manifold edge whose faces agree in pairs (two sheets, each continuous in UV) is no
    # seam: each sheet is continuous across it. Any other grouping is.
    run_id = np.cumsum(new_key) - 1
    run_size = np.bincount(run_id)
    odd_run = np.bincount(e_sorted[new_key], weights=(run_size != 2), minlength=topo.n_edges) > 0
    sheets = (n_uv_corners > 2) & ~odd_run
    return seam & ~sheets


# ----------------------------------------------------------------------------------------------
# cutting (the unwrapper's side)
# ----------------------------------------------------------------------------------------------


def _next_corner(c: np.ndarray) -> np.ndarray:
    return c - c % 3 + (c % 3 + 1) % 3


@dataclass
class Links:
    """Pairs of face corners glued across an edge: the connectivity a flattening may keep.

    edge (L,) edge id; a, b (L,) corner ids (f * 3 + c) owning the half-edges x->y and y->x.
    Every corner appears in at most one link, so the surface they describe is manifold.
    """

    edge: np.ndarray
    a: np.ndarray
    b: np.ndarray


def face_links(V: np.ndarray, F: np.ndarray, topo: EdgeTopology) -> Links:
    """Links across two-face edges traversed in opposite directions, plus, on non-manifold
    edges, faces paired into sheets: greedily the pair of opposite-direction faces closest to
    flat (dihedral angle nearest 180 deg) first. Exact duplicate faces thus form their own sheet
    instead of gluing onto the one they copy."""
    F = np.asarray(F, dtype=np.int64)
    Ff = F.reshape(-1)
    two, c1, c2 = topo.manifold_pairs()
    ok = Ff[c1] != Ff[c2]
    edges, ca, cb = [two[ok]], [c1[ok]], [c2[ok]]
    nm = np.flatnonzero(topo.face_count > 2)
    if len(nm):
        pe, pa, pb = _sheet_pairs(np.asarray(V, dtype=np.float64), F, topo, nm)
        edges.append(pe)
        ca.append(pa)
        cb.append(pb)
    return Links(np.concatenate(edges), np.concatenate(ca), np.concatenate(cb))


def _row_dots(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """(k,) dot product of each row of X and Y (k, 3), bit for bit what ``X[r] @ Y[r]`` gives
    one row (a sum of products rounds otherwise, in 1 row of 10 for norms)."""
    return np.matmul(X[:, None, :], Y[:, :, None])[:, 0, 0]


def _row_norms(X: np.ndarray) -> np.ndarray:
    """(k,) Euclidean norm of each row of X (k, 3), as np.linalg.norm gives one row."""
    return np.sqrt(_row_dots(X, X))


def _sheet_pairs(V, F, topo: EdgeTopology, nm: np.ndarray):
    """face_links' pairs on the non-manifold edges nm (k,): (edge ids, corner a, corner b).

    Around each edge, every face's third corner gets an angle theta in a frame of the edge;
    pairs of opposite-direction faces are taken greedily, the one closest to flat (theta apart
    by nearest pi) first, ties in the order of the edge's corners. The frames and angles of all
    edges are computed at once (one edge at a time, a double-sided sphere of 10k faces spent
    24 s of its 26 here); only the greedy choice, a few pairs an edge, is a Python loop."""
    Ff = F.reshape(-1)
    cnt = topo.face_count[nm]
    cs = topo.order[np.repeat(topo.start[nm], cnt) + (np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt))]
    ce = np.repeat(np.arange(len(nm)), cnt)  # each corner's position in nm
    lo, hi = topo.E[nm, 0], topo.E[nm, 1]
    d = V[hi] - V[lo]
    dn = _row_norms(d)
    good = dn > 0
    d = d / np.where(good, dn, 1.0)[:, None]
    helper = np.eye(3)[np.argmin(np.abs(d), axis=1)]
    x = np.cross(d, helper)
    x /= np.maximum(_row_norms(x), 1e-300)[:, None]
    y = np.cross(d, x)
    w = V[F[cs // 3, (cs % 3 + 2) % 3]] - V[lo[ce]]
    wy, wx = _row_dots(w, y[ce]), _row_dots(w, x[ce])
    theta = np.arctan2(wy, wx)
    # a face degenerate on the edge (its third corner on the edge's line) has an angle of
    # rounding noise (-1.4e-17 or 0 picks 0 or pi): on edges with one, the angles are computed
    # as they always were, edge by edge (a matrix-vector product rounds otherwise than a row's
    # dot product), so those faces pair as before (the wine rack moved 177 -> 186 islands)
    noisy = ~(np.hypot(wx, wy) > 1e-9 * np.sqrt(_row_dots(w, w)))
    for k in np.unique(ce[noisy]).tolist():
        sl = slice(int(np.searchsorted(ce, k)), int(np.searchsorted(ce, k, side="right")))
        theta[sl] = np.arctan2(w[sl] @ y[k], w[sl] @ x[k])
    forward = Ff[cs] == lo[ce]  # half-edge lo -> hi
    # candidate pairs (a forward corner, a backward one) of each edge, in the order
    # np.nonzero gives them for the edge's (forward x backward) table
    first = np.concatenate([[0], np.cumsum(cnt)])
    # all (i, j) of an edge: i, j in 0..cnt-1, row-major
    pairs_per = cnt * cnt
    pe_rep = np.repeat(np.arange(len(nm)), pairs_per)
    r = np.arange(int(pairs_per.sum())) - np.repeat(np.cumsum(pairs_per) - pairs_per, pairs_per)
    i = first[pe_rep] + r // cnt[pe_rep]
    j = first[pe_rep] + r % cnt[pe_rep]
    keep = forward[i] & ~forward[j] & good[pe_rep]
    i, j, pe_rep = i[keep], j[keep], pe_rep[keep]
    gap = np.abs((theta[i] - theta[j] + np.pi) % (2 * np.pi) - np.pi)  # in [0, pi]
    order = np.lexsort((np.arange(len(i)), np.pi - gap, pe_rep))
    out_e, out_a, out_b = [], [], []
    used = np.zeros(len(cs), dtype=bool)
    for k in order.tolist():
        a, b = int(i[k]), int(j[k])
        if used[a] or used[b]:
            continue
        used[a] = used[b] = True
        out_e.append(int(nm[pe_rep[k]]))
        out_a.append(int(cs[a]))
        out_b.append(int(cs[b]))
    return (np.array(out_e, dtype=np.int64), np.array(out_a, dtype=np.int64), np.array(out_b, dtype=np.int64))


def _as_links(F, topo_or_links) -> Links:
    if isinstance(topo_or_links, Links):
        return topo_or_links
    two, c1, c2 = topo_or_links.manifold_pairs()
    Ff = np.asarray(F).reshape(-1)
    ok = Ff[c1] != Ff[c2]
    return Links(two[ok], c1[ok], c2[ok])


def cut_wedges(F: np.ndarray, links, joined: np.ndarray):
    """Split vertices along every edge that is not ``joined``.

    links: :class:`Links` (or an EdgeTopology, meaning its consistently oriented two-face
    edges); joined (k,) bool per edge: links across joined edges keep the surface connected.
    Returns (n_wedges, wedge_of_corner (m, 3)): corners of one vertex that stay connected
    through joined links around it share a wedge -- the vertices of the cut mesh.
    """
    m = len(F)
    L = _as_links(F, links)
    ok = joined[L.edge]
    c1, c2 = L.a[ok], L.b[ok]
    # c1 owns x->y, c2 owns y->x: x's corner in face 1 is c1, in face 2 it's next(c2)
    i = np.concatenate([c1, _next_corner(c1)])
    j = np.concatenate([_next_corner(c2), c2])
    n, labels = _components(3 * m, i, j)
    return n, labels.reshape(m, 3)


def face_components(m: int, links, joined: np.ndarray, F: np.ndarray | None = None):
    """Components of faces connected through links across ``joined`` edges. Returns (n, labels (m,)).

    links: :class:`Links`, or an EdgeTopology (then F is needed to drop inconsistent edges;
    without F all two-face edges count)."""
    if isinstance(links, Links):
        L = links
    elif F is not None:
        L = _as_links(F, links)
    else:
        two, c1, c2 = links.manifold_pairs()
        L = Links(two, c1, c2)
    ok = joined[L.edge]
    return _components(m, L.a[ok] // 3, L.b[ok] // 3)


def shortest_edge_paths(V: np.ndarray, E: np.ndarray, weights: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Edges (k, 2) (sorted pairs, unique) of the cheapest edge paths joining each vertex pair.

    V (n, 3), E (e, 2) mesh edges, weights (e,) positive edge costs, pairs (p, 2) vertex ids.
    Each search is first bounded to a ball 4x the pair's straight-line distance (paths between
    nearby vertices stay local on big meshes), then unbounded. Pairs of one vertex, or of
    vertices in different components, contribute nothing.
    """
    from scipy.sparse.csgraph import dijkstra

    pairs = np.unique(np.sort(np.asarray(pairs, dtype=np.int64).reshape(-1, 2), axis=1), axis=0)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    G = weighted_graph(len(V), E[:, 0], E[:, 1], weights)
    out = []
    for src in np.unique(pairs[:, 0]):
        targets = pairs[pairs[:, 0] == src, 1]
        reach = float(np.linalg.norm(V[targets] - V[src], axis=1).max())
        dist, pred = dijkstra(G, indices=int(src), return_predecessors=True, limit=4.0 * reach + 1e-12)
        if not np.isfinite(dist[targets]).all():
            dist, pred = dijkstra(G, indices=int(src), return_predecessors=True)
        for t in targets:
            if not np.isfinite(dist[t]):
                continue
            v = int(t)
            while v != src:
                u = int(pred[v])
                out.append((min(u, v), max(u, v)))
                v = u
    if not out:
        return np.zeros((0, 2), dtype=np.int64)
    return np.unique(np.asarray(out, dtype=np.int64), axis=0)
