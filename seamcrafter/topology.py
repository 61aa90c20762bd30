"""Mesh connectivity: edges, UV seams, UV islands, and cutting a mesh along seams.

Conventions (libigl's): face corner ``k`` of face ``f`` owns the half-edge
``F[f, k] -> F[f, (k + 1) % 3]``. Undirected edges are stored as sorted vertex pairs ``E (k, 2)``
and ``EMAP (m, 3)`` gives the edge of every face corner.

All functions are numpy in, numpy out, and vectorised: no Python loop over faces.
"""

from __future__ import annotations

import heapq
import math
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


# Sheets on a non-manifold edge: an edge of at most this many faces is paired from the table
# of every (forward, backward) pair of its faces, as it always was. An edge of more has its
# faces grouped first by direction and angle (a face stacked k times is one group of k on each
# of its edges) and is paired group by group, in time and memory linear in its faces: the table
# of a 576-face tube stacked 10,001 times (20,002 faces an edge) took 7.1 GB and 221 s.
SHEET_TABLE_FACES = 16
# ... from the table of its groups' pairs while there are at most this many (exactly the faces'
# table's choice, ties included), else around the ring of groups, where the closest pair is
# always two neighbours: O(faces log faces) for a fan of thousands of faces at distinct angles
SHEET_GROUP_TABLE = 1024


def _gaps(ti, tj):
    """Angle in [0, pi] between the third corners at angles ti and tj about an edge (pi: flat)."""
    return np.abs((ti - tj + np.pi) % (2 * np.pi) - np.pi)


def _sheet_pairs(V, F, topo: EdgeTopology, nm: np.ndarray):
    """face_links' pairs on the non-manifold edges nm (k,): (edge ids, corner a, corner b).

    Around each edge, every face's third corner gets an angle theta in a frame of the edge;
    pairs of opposite-direction faces are taken greedily, the one closest to flat (theta apart
    by nearest pi) first, ties in the order of the edge's corners. The frames and angles of all
    edges are computed at once (one edge at a time, a double-sided sphere of 10k faces spent
    24 s of its 26 here). Edges of few faces choose from the table of all their pairs
    (:func:`_table_pairs`), edges of many from their faces grouped by angle
    (:func:`_grouped_pairs`): the same pairs, in time and memory linear in the faces."""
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
    # rounding noise (-1.4e-17 or 0 picks 0 or pi), which one ULP in the input or another BLAS
    # kernel flips: it gets no angle (NaN), so such faces pair after every face that has one,
    # in the order of the edge's corners, the same on every machine
    noisy = ~(np.hypot(wx, wy) > 1e-9 * np.sqrt(_row_dots(w, w)))
    theta[noisy] = np.nan
    forward = Ff[cs] == lo[ce]  # half-edge lo -> hi
    first = np.concatenate([[0], np.cumsum(cnt)])  # edge k's corners are cs[first[k]:first[k + 1]]
    picks = [_table_pairs(np.flatnonzero(good & (cnt <= SHEET_TABLE_FACES)), cnt, first, forward, theta),
             _grouped_pairs(np.flatnonzero(good & (cnt > SHEET_TABLE_FACES)), cnt, first, forward, theta)]
    e, i, j = (np.concatenate([p[c] for p in picks]) for c in range(3))
    by_edge = np.argsort(e, kind="stable")  # edge by edge, each edge's pairs in the order chosen
    e, i, j = e[by_edge], i[by_edge], j[by_edge]
    return nm[e].astype(np.int64), cs[i].astype(np.int64), cs[j].astype(np.int64)


def _no_pairs():
    return tuple(np.zeros(0, dtype=np.int64) for _ in range(3))


def _table_pairs(edges, cnt, first, forward, theta):
    """_sheet_pairs' greedy choice on ``edges`` (positions in nm) from the table of every
    (forward, backward) pair of each edge's corners (cnt^2 entries an edge: few faces only).
    Returns (edge positions, corner positions a (forward), b (backward)) in the order chosen."""
    if len(edges) == 0:
        return _no_pairs()
    c = cnt[edges]
    # candidate pairs (a forward corner, a backward one) of each edge, in the order
    # np.nonzero gives them for the edge's (forward x backward) table: all (i, j) of an edge,
    # i, j in 0..cnt-1, row-major
    pairs_per = c * c
    pe_rep = np.repeat(edges, pairs_per)
    c_rep = np.repeat(c, pairs_per)
    r = np.arange(int(pairs_per.sum())) - np.repeat(np.cumsum(pairs_per) - pairs_per, pairs_per)
    i = first[pe_rep] + r // c_rep
    j = first[pe_rep] + r % c_rep
    keep = forward[i] & ~forward[j]
    i, j, pe_rep = i[keep], j[keep], pe_rep[keep]
    gap = _gaps(theta[i], theta[j])
    order = np.lexsort((np.arange(len(i)), np.pi - gap, pe_rep))
    used = bytearray(len(forward))
    out = []
    il, jl = i.tolist(), j.tolist()
    for k in order.tolist():
        a, b = il[k], jl[k]
        if used[a] or used[b]:
            continue
        used[a] = used[b] = 1
        out.append(k)
    out = np.asarray(out, dtype=np.int64)
    return pe_rep[out], i[out], j[out]


def _grouped_pairs(edges, cnt, first, forward, theta):
    """_table_pairs' choice for edges of many corners, without their table: each edge's corners
    are grouped by direction and angle (every pair between two groups has one gap), and the
    greedy runs over the groups, each handing out its corners lowest first (the greedy's ties go
    to the lowest corner, so a group's used corners are always its first ones)."""
    if len(edges) == 0:
        return _no_pairs()
    c = cnt[edges]
    pos = np.repeat(first[edges], c) + (np.arange(int(c.sum())) - np.repeat(np.cumsum(c) - c, c))
    ek = np.repeat(np.arange(len(edges)), c)
    t, fw = theta[pos], forward[pos]
    # per edge: forward groups then backward ones, each by angle, a group's corners in order
    # (pos already ascends, and lexsort is stable)
    order = np.lexsort((t, ~fw, ek))
    pos, t, fw, ek = pos[order], t[order], fw[order], ek[order]
    new = np.ones(len(pos), dtype=bool)
    new[1:] = (ek[1:] != ek[:-1]) | (fw[1:] != fw[:-1]) | ~(t[1:] == t[:-1])  # (NaN: a group each)
    g_start = np.flatnonzero(new)
    g_size = np.diff(np.append(g_start, len(pos)))
    g_edge, g_fw, g_theta = ek[g_start], fw[g_start], t[g_start]
    e_groups = np.searchsorted(g_edge, np.arange(len(edges) + 1))  # edge k's groups: [e_groups[k], e_groups[k + 1])
    out_e, out_i, out_j = [], [], []
    for k in range(len(edges)):
        g0, g1 = int(e_groups[k]), int(e_groups[k + 1])
        nr = int(np.count_nonzero(g_fw[g0:g1]))
        if nr == 0 or nr == g1 - g0:
            continue  # one direction only: no pairs
        red, blue = np.arange(g0, g0 + nr), np.arange(g0 + nr, g1)
        pick = _group_table if nr * len(blue) <= SHEET_GROUP_TABLE else _group_ring
        i, j = pick(pos, g_start, g_size, g_theta, red, blue)
        out_e.append(np.full(len(i), edges[k], dtype=np.int64))
        out_i.append(i)
        out_j.append(j)
    if not out_e:
        return _no_pairs()
    return np.concatenate(out_e), np.concatenate(out_i), np.concatenate(out_j)


def _group_table(pos, g_start, g_size, g_theta, red, blue):
    """One edge's greedy from the table of its (forward group, backward group) pairs: group
    pairs of one gap (a level) are taken together, the highest gap first; within a level the
    greedy takes the lowest unused forward corner with the lowest unused backward corner of the
    groups it pairs with at that gap, so a level whose groups meet in one pair each is matched
    in bulk (corner for corner, in order). Returns corner positions (a, b) in the order chosen."""
    ri = np.repeat(red, len(blue))
    bj = np.tile(blue, len(red))
    gap = _gaps(g_theta[ri], g_theta[bj])
    gap = np.where(np.isnan(gap), -1.0, gap)  # NaN gaps last, as one level (the table sorts them last)
    order = np.argsort(-gap, kind="stable")
    ri, bj, gap = ri[order].tolist(), bj[order].tolist(), gap[order]
    level = np.flatnonzero(np.concatenate([[True], gap[1:] != gap[:-1], [True]]))
    front = dict.fromkeys(red.tolist() + blue.tolist(), 0)
    size = {g: int(g_size[g]) for g in front}
    left_red, left_blue = int(g_size[red].sum()), int(g_size[blue].sum())
    out_a, out_b = [], []
    for s, e in zip(level[:-1].tolist(), level[1:].tolist()):
        if left_red == 0 or left_blue == 0:
            break
        live = [(r, b) for r, b in zip(ri[s:e], bj[s:e]) if front[r] < size[r] and front[b] < size[b]]
        if not live:
            continue
        reds = {r for r, _ in live}
        if len(reds) == len(live) == len({b for _, b in live}):
            # each group in one pair: match corner for corner; the greedy takes them by forward corner
            a_, b_ = [], []
            for r, b in live:
                n = min(size[r] - front[r], size[b] - front[b])
                a_.append(pos[g_start[r] + front[r]:g_start[r] + front[r] + n])
                b_.append(pos[g_start[b] + front[b]:g_start[b] + front[b] + n])
                front[r] += n
                front[b] += n
            a_, b_ = np.concatenate(a_), np.concatenate(b_)
            by_a = np.argsort(a_, kind="stable")
            out_a.append(a_[by_a])
            out_b.append(b_[by_a])
            n = len(a_)
        else:
            a_, b_ = _level_greedy(pos, g_start, front, size, live)
            out_a.append(np.asarray(a_, dtype=np.int64))
            out_b.append(np.asarray(b_, dtype=np.int64))
            n = len(a_)
        left_red -= n
        left_blue -= n
    if not out_a:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(out_a), np.concatenate(out_b)


def _level_greedy(pos, g_start, front, size, live):
    """One level of _group_table where groups meet in several pairs: forward corners lowest
    first, each with the lowest unused backward corner among its group's partners (advances
    ``front``). Returns the chosen (a, b) corner positions, in order."""
    partners: dict[int, list[int]] = {}
    for r, b in live:
        partners.setdefault(r, []).append(b)
    heap = [(int(pos[g_start[r] + front[r]]), r) for r in partners]
    heapq.heapify(heap)
    out_a, out_b = [], []
    while heap:
        a, r = heapq.heappop(heap)
        best, best_b = None, None
        for b in partners[r]:
            if front[b] < size[b]:
                p = int(pos[g_start[b] + front[b]])
                if best is None or p < best:
                    best, best_b = p, b
        if best is None:
            continue  # its partners are used up: its corners wait for a lower gap
        out_a.append(a)
        out_b.append(best)
        front[r] += 1
        front[best_b] += 1
        if front[r] < size[r]:
            heapq.heappush(heap, (int(pos[g_start[r] + front[r]]), r))
    return out_a, out_b


def _group_ring(pos, g_start, g_size, g_theta, red, blue):
    """One edge's greedy among many groups: a backward group at angle t sits at t + pi on a
    ring with the forward groups, where the gap of a pair is pi less their distance; the
    closest forward-backward pair is then always two neighbours on the ring (a group between
    them would be closer to one of them), so only neighbours are candidates, kept in a heap by
    (-gap, corners), and a group used up joins its two neighbours. Returns (a, b) positions.
    (Neighbours are placed by angles rounded once more, t + pi, and a gap between angles that
    differ by an ulp can round to a tie: the table of groups, exact, is used wherever it is
    affordable.)"""
    groups = np.concatenate([red, blue])
    n = len(groups)
    is_red = [True] * len(red) + [False] * len(blue)
    theta = g_theta[groups].tolist()
    at = np.concatenate([g_theta[red], g_theta[blue] + np.pi])
    ring = np.argsort(np.where(at > np.pi, at - 2 * np.pi, at), kind="stable").tolist()
    nxt, prv = [0] * n, [0] * n
    for u, v in zip(ring, ring[1:] + ring[:1]):
        nxt[u], prv[v] = v, u
    # this edge's corners (contiguous in pos), group by group
    base = int(g_start[groups].min())
    corners = pos[base:int((g_start[groups] + g_size[groups]).max())].tolist()
    start = (g_start[groups] - base).tolist()
    size = g_size[groups].tolist()
    front = [0] * n
    alive = [True] * n
    pi, tau = math.pi, 2 * math.pi

    def entry(u, v):
        """The heap entry of neighbours u, v (None unless one is forward, one backward)."""
        if u == v or is_red[u] == is_red[v]:
            return None
        r, b = (u, v) if is_red[u] else (v, u)
        gap = abs((theta[r] - theta[b] + pi) % tau - pi)  # _gaps, bit for bit
        return (-gap if gap == gap else math.inf, corners[start[r] + front[r]], corners[start[b] + front[b]], r, b)

    heap = [x for x in (entry(u, nxt[u]) for u in range(n)) if x is not None]
    heapq.heapify(heap)
    out_a, out_b = [], []
    while heap:
        _, a, b, r, bl = heapq.heappop(heap)
        if not (alive[r] and alive[bl]) or corners[start[r] + front[r]] != a or corners[start[bl] + front[bl]] != b:
            continue  # a group used up, or its corner taken, since this entry was made
        out_a.append(a)
        out_b.append(b)
        for g in (r, bl):
            front[g] += 1
            if front[g] == size[g]:
                alive[g] = False
                u, v = prv[g], nxt[g]
                nxt[u], prv[v] = v, u
        new = []
        for g in (r, bl):
            if alive[g]:
                new += [entry(g, prv[g]), entry(g, nxt[g])]
            elif alive[prv[g]] and alive[nxt[g]]:
                new.append(entry(prv[g], nxt[g]))
        for x in new:
            if x is not None:
                heapq.heappush(heap, x)
    return np.asarray(out_a, dtype=np.int64), np.asarray(out_b, dtype=np.int64)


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
