"""Cutting a mesh along its seams into disks: unwrap's steps 1-2.

Degenerate faces go to one neighbouring island each (:func:`_attach_degenerate_faces`); islands
that are closed or have handles are cut open along a cut graph until each is a disk
(:func:`_make_disks`); islands made only of zero-area faces are laid on a neighbour's edge after
packing (:func:`snap_degenerate_islands`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from .metrics import face_geometry
from .topology import (
    _components,
    cut_wedges,
    edge_lengths,
    edge_lookup,
    edge_topology,
    weighted_graph,
)


def snap_degenerate_islands(V: np.ndarray, F: np.ndarray, uv: np.ndarray, degenerate: np.ndarray | None = None) -> int:
    """Lay each UV island made only of faces degenerate in 3D onto a neighbour's edge, in
    place; returns how many islands went.

    V (n, 3), F (m, 3), uv (m, 3, 2) per-corner UVs. A zero-area face that no flat face is glued
    to (one hanging off a non-manifold edge, say) comes out of the unwrap as an island of its
    own: nothing to see or texture, yet one more island to count (3 corpus meshes had 2 each).
    Its two corners on an edge it shares with a face of a real island take that face's UVs
    there, the third goes on the segment between them (where it lies in 3D): the face then
    joins that island (islands join across non-manifold edges whose corners agree), with zero
    area, so it can neither flip nor overlap anything. A few rounds, for chains of them.
    degenerate (m,) bool: ``face_geometry(V, F).degenerate``, when the caller has it.
    """
    from .topology import uv_islands

    degenerate = face_geometry(V, F).degenerate if degenerate is None else degenerate
    if not degenerate.any():
        return 0
    n, lab = uv_islands(F, uv)
    if n == 0:
        return 0
    real = np.bincount(lab[(lab >= 0) & ~degenerate], minlength=n) > 0
    todo = np.flatnonzero(degenerate & (lab >= 0) & ~real[np.maximum(lab, 0)])
    if len(todo) == 0:
        return 0
    lone = set(np.unique(lab[todo]).tolist())
    topo = edge_topology(F)
    good = (lab >= 0) & real[np.maximum(lab, 0)]
    m = len(F)
    e_of = topo.EMAP.reshape(-1)
    f_of = np.repeat(np.arange(m), 3)
    for _ in range(4):
        # each edge's lowest face of a real island (m: none), the face a lone face on it takes
        # its UVs from: one pass over the corners (listing each edge's faces for each lone face
        # cost a face stacked 10,000 times over 10,000^2: 49 s of predict's 52)
        first_good = np.full(topo.n_edges, m, dtype=np.int64)
        np.minimum.at(first_good, e_of[good[f_of]], f_of[good[f_of]])
        moved = []
        for d in todo.tolist():
            for k in range(3):
                g = int(first_good[topo.EMAP[d, k]])
                if g == m:
                    continue
                a, b, c = F[d, k], F[d, (k + 1) % 3], F[d, (k + 2) % 3]
                ga = uv[g, list(F[g]).index(a)]
                gb = uv[g, list(F[g]).index(b)]
                ab = V[b] - V[a]
                den = float(ab @ ab)
                t = float(np.clip((V[c] - V[a]) @ ab / den, 0.0, 1.0)) if den > 0 else 0.5
                uv[d, k], uv[d, (k + 1) % 3], uv[d, (k + 2) % 3] = ga, gb, ga + t * (gb - ga)
                moved.append(d)
                break
        if not moved:
            break
        good[moved] = True
        todo = np.setdiff1d(todo, moved)
        if len(todo) == 0:
            break
    left = set(np.unique(lab[todo]).tolist()) if len(todo) else set()
    return len(lone) - len(left)


def _attach_degenerate_faces(m, links, joined, degenerate, V=None, F=None):
    """Give each face degenerate in 3D to exactly one neighbouring flat piece.

    Islands are grown from the non-degenerate faces; a degenerate face joins the island that
    reaches it first. Edges between different islands are then cut, so no chain of zero-area
    faces can glue two pieces that have to be flattened separately -- except across a
    T-junction sliver (with V (n, 3), F (m, 3)): a degenerate face glued on all three edges to
    non-degenerate faces, which the solve closes (``_solve_faces``) into one surface with them.
    """
    if not degenerate.any():
        return joined
    ok = joined[links.edge]
    f1, f2, e_ids = links.a[ok] // 3, links.b[ok] // 3, links.edge[ok]
    good = ~degenerate[f1] & ~degenerate[f2]
    extra = _t_junction_links(m, links.a[ok], links.b[ok], degenerate, V, F) if V is not None else np.zeros((0, 2), np.int64)
    n, lab = _components(m, np.concatenate([f1[good], extra[:, 0]]), np.concatenate([f2[good], extra[:, 1]]))
    label = np.where(degenerate, -1, lab)
    while True:  # multi-source BFS, one ring per round
        a_set, b_set = label[f1] >= 0, label[f2] >= 0
        grow_b = a_set & ~b_set
        grow_a = b_set & ~a_set
        if not (grow_a.any() or grow_b.any()):
            break
        label[f2[grow_b]] = label[f1[grow_b]]
        label[f1[grow_a]] = label[f2[grow_a]]
    lone = label < 0  # degenerate faces with no flat neighbour: islands of their own
    if lone.any():
        sel = lone[f1] & lone[f2]
        _, lab2 = _components(m, f1[sel], f2[sel])
        label[lone] = n + lab2[lone]
    joined = joined.copy()
    joined[e_ids[label[f1] != label[f2]]] = False
    return joined


def _t_junction_links(m, ca, cb, degenerate, V, F):
    """(t, 2) pairs of non-degenerate faces joined through a T-junction sliver: for each
    degenerate face glued (corner pairs ca, cb) on all three edges to non-degenerate faces, the
    face across its longest edge paired with each of the two across its others."""
    partner = np.full(3 * m, -1, dtype=np.int64)
    partner[ca] = cb
    partner[cb] = ca
    d = np.flatnonzero(degenerate)
    corners = d[:, None] * 3 + np.arange(3)
    across = np.where(partner[corners] >= 0, partner[corners] // 3, -1)
    full = (across >= 0).all(axis=1)
    full[full] &= ~degenerate[across[full]].any(axis=1)
    d, across = d[full], across[full]
    if len(d) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    P = V[F[d]]
    sq = ((P[:, [1, 2, 0]] - P) ** 2).sum(axis=2)  # edge k: corner k -> k + 1
    k = np.argmax(sq, axis=1)
    long_face = across[np.arange(len(d)), k]
    others = across[np.arange(len(d))[:, None], (k[:, None] + np.array([1, 2])) % 3]
    return np.stack([np.repeat(long_face, 2), others.reshape(-1)], axis=1)


def _make_disks(V, F, topo, links, joined, island, n_isl, rep):
    """Cut islands that are closed or have handles until each is a disk (holes allowed).

    Updates ``joined`` in place; returns the extra cut edges (c, 2) as vertex pairs,
    cut_wedges(F, links, joined) as it was before them (the cut mesh itself when none), and
    each island's boundary loops (n_isl,) before them.
    """
    wedges = cut_wedges(F, links, joined)
    Fw = wedges[1]
    wt = edge_topology(Fw)
    e_island = island[wt.order[wt.start[:-1]] // 3]
    n_faces = np.bincount(island, minlength=n_isl)
    n_edges = np.bincount(e_island, minlength=n_isl)
    w_island = np.empty(Fw.max() + 1, dtype=np.int64)
    w_island[Fw.reshape(-1)] = np.repeat(island, 3)
    n_verts = np.bincount(w_island, minlength=n_isl)
    bnd = wt.E[wt.face_count == 1]
    loops = np.zeros(n_isl, dtype=np.int64)
    if len(bnd):
        bv = np.unique(bnd)
        r = np.searchsorted(bv, bnd)
        _, loop_lab = _components(len(bv), r[:, 0], r[:, 1])
        first_v = np.zeros(loop_lab.max() + 1, dtype=np.int64)
        first_v[loop_lab] = bv
        loops = np.bincount(w_island[first_v], minlength=n_isl)
    chi = n_verts - n_edges + n_faces
    genus = (2 - chi - loops) // 2
    need = np.flatnonzero((loops == 0) | (genus > 0))
    if len(need) == 0:
        return np.zeros((0, 2), dtype=np.int64), wedges, loops
    find = edge_lookup(topo.E, len(V))
    extra = []
    faces_of = np.argsort(island, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(n_faces)])
    # each wedge's vertex, once: made for each island, its mesh-sized array cost the mesh per
    # island (a sphere stacked k times is k closed islands)
    wedge_vertex = _wedge_vertices(F, Fw)
    for i in need:
        faces = faces_of[bounds[i] : bounds[i + 1]]
        w_local, Fl = np.unique(Fw[faces], return_inverse=True)
        Fl = Fl.reshape(-1, 3)
        if loops[i] == 0 and genus[i] == 0:
            cut = _sphere_cut(V[wedge_vertex[w_local]], Fl)
            rep.closed_islands_cut += 1
        else:
            cut = _cut_graph(Fl)
            rep.handle_islands_cut += int(genus[i] > 0)
            rep.closed_islands_cut += int(loops[i] == 0 and genus[i] > 0)
        if len(cut):
            pairs = wedge_vertex[w_local][cut]
            extra.append(pairs)
    if not extra:
        return np.zeros((0, 2), dtype=np.int64), wedges, loops
    extra = np.concatenate(extra)
    joined[find(extra)] = False
    return extra, wedges, loops


def _wedge_vertices(F, Fw):
    """(w,) the mesh vertex of each wedge of Fw (m, 3), the cut mesh of F (m, 3)."""
    wv = np.empty(Fw.max() + 1, dtype=np.int64)
    wv[Fw.reshape(-1)] = F.reshape(-1)
    return wv


def _sphere_cut(Vl, Fl):
    """A closed genus-0 island: cut the shortest path between two far-apart vertices."""
    t = edge_topology(Fl)
    E = t.E
    w = edge_lengths(Vl, E)
    n = len(Vl)
    G = weighted_graph(n, E[:, 0], E[:, 1], w)
    d0 = dijkstra(G, indices=0)
    a = int(np.argmax(np.where(np.isfinite(d0), d0, -1)))
    da, pred = dijkstra(G, indices=a, return_predecessors=True)
    b = int(np.argmax(np.where(np.isfinite(da), da, -1)))
    path = [b]
    while path[-1] != a and pred[path[-1]] >= 0:
        path.append(int(pred[path[-1]]))
    p = np.array(path)
    return np.stack([p[:-1], p[1:]], axis=1)


def _cut_graph(Fl):
    """Minimal cut graph of a manifold island: edges (c, 2) (local vertex pairs) not already on
    the boundary whose removal leaves a topological disk.

    Dual spanning tree by BFS over faces; the primal edges it does not cross, pruned of
    dangling branches, form the cut graph (boundary loops, plus one loop per handle generator,
    plus paths joining the boundary loops).
    """
    t = edge_topology(Fl)
    m = len(Fl)
    two, c1, c2 = t.manifold_pairs()
    f1, f2 = c1 // 3, c2 // 3
    adj = sp.coo_matrix((np.arange(1, len(two) + 1), (f1, f2)), shape=(m, m))
    adj = (adj + adj.T).tocsr()
    from scipy.sparse.csgraph import breadth_first_order

    _, pred = breadth_first_order(adj, 0, directed=False, return_predecessors=True)
    # an edge is crossed by the dual tree when it joins a face to its BFS parent (a face pair
    # shares at most one edge in a manifold mesh, so each tree link crosses exactly one edge)
    crossed = np.zeros(t.n_edges, dtype=bool)
    link = (pred[f1] == f2) | (pred[f2] == f1)
    _, first = np.unique(np.stack([np.minimum(f1, f2), np.maximum(f1, f2)], 1)[link], axis=0, return_index=True)
    crossed[two[link][first]] = True
    keep = ~crossed
    E = t.E
    deg = np.bincount(E[keep].reshape(-1), minlength=Fl.max() + 1)
    inc = [[] for _ in range(len(deg))]
    for e in np.flatnonzero(keep).tolist():
        inc[E[e, 0]].append(e)
        inc[E[e, 1]].append(e)
    stack = [v for v in range(len(deg)) if deg[v] == 1]
    while stack:
        v = stack.pop()
        if deg[v] != 1:
            continue
        for e in inc[v]:
            if keep[e]:
                keep[e] = False
                u = E[e, 0] if E[e, 1] == v else E[e, 1]
                deg[v] -= 1
                deg[u] -= 1
                if deg[u] == 1:
                    stack.append(u)
                break
    boundary = t.face_count == 1
    return E[keep & ~boundary]
