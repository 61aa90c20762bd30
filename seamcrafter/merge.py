"""Islands glued back where the union lies flat.

Two places: the search's step 3, islands merged across design creases while the union stays
under the target (:func:`_merge_across_creases`), and ``predict``'s final merge of unwrap's
islands (:func:`merge_islands`), where the smaller island is laid out against the bigger one
as it lies (:func:`attach_island`) and the unions grown so are flattened whole at the end.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from .charge import _layout_distortion
from .metrics import face_geometry
from .relief import _Sub
from .solvers import _signed_areas
from .ties import tie_key
from .topology import (
    _components,
    edge_topology,
)
from .unwrap import flatten_islands

if TYPE_CHECKING:
    from .geometric import GeometricOptions


def _root(parent: np.ndarray, x: int) -> int:
    """The root of x in the union-find forest ``parent`` (halving the path on the way)."""
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


def _wound_alike(F, c1, c2) -> np.ndarray:
    """(k,) True where the two faces of a two-face edge (corners c1, c2 owning its half-edges)
    run it in opposite directions: wound alike, so a flattening may keep them glued. (An edge
    whose faces are wound against each other is always cut; on a sphere with half its faces
    wound backwards the search tried 2,600 merges across such edges, 22 of its 27 s, that
    could never hold.)"""
    Ff = np.asarray(F).reshape(-1)
    return Ff[c1] != Ff[c2]


def _merge_across_creases(V, F, topo, seam, crease, cost, opt, uopt, budget) -> int:
    """Greedily glue neighbouring islands back together along the creases between them, longest
    shared crease first, keeping a merge only if the union flattens under the target with no
    flipped face and no self-overlap. Updates ``seam``; returns the number of merges.

    Pairs are tried a round at a time: down the ranking, every pair whose two islands no earlier
    pick of the round touches, all of the round's unions in one flattening (per-call set-up,
    not faces, is what a small union's flattening costs: on a 322-face hard-surface prop, 70
    one-union flattenings were 1.2 s of its 1.7 s). A pair is tried once, with its islands as
    they are when its turn comes -- grown by earlier merges, as one at a time would have it."""
    from .repair import _certainly_injective, _overlapping_pieces

    if not (crease & seam).any():  # no crease is cut: nothing to glue (and no mesh to flatten)
        return 0
    m = len(F)
    st = flatten_islands(V, F, topo.E[seam], uopt, topo=topo)
    island = st.island_of_face(m)
    two, c1, c2 = topo.manifold_pairs()
    i1, i2 = island[c1 // 3], island[c2 // 3]
    # (faces wound against each other can't be glued: no union of theirs is one piece)
    cand = crease[two] & seam[two] & (i1 != i2) & (i1 >= 0) & (i2 >= 0) & _wound_alike(F, c1, c2)
    if not cand.any():
        return 0
    e = two[cand]
    P = len(st.pieces)
    a, b = np.minimum(i1[cand], i2[cand]), np.maximum(i1[cand], i2[cand])
    length = np.linalg.norm(V[topo.E[e, 0]] - V[topo.E[e, 1]], axis=1)
    keys, inv = np.unique(a * (P + 1) + b, return_inverse=True)
    shared = np.bincount(inv, weights=length)
    # the crease edges each pair shares, grouped by pair
    by_key = np.argsort(inv, kind="stable")
    key_start = np.searchsorted(inv[by_key], np.arange(len(keys) + 1))
    parent = np.arange(P)

    def root(x):
        return _root(parent, x)

    faces_of = {i: x[0] for i, x in enumerate(st.pieces)}
    ranked = np.argsort(-tie_key(shared), kind="stable")
    tried = np.zeros(len(keys), dtype=bool)
    merges = 0
    while not budget.exhausted:
        picked, used = [], set()
        for k in ranked:
            if tried[k]:
                continue
            ia, ib = root(int(keys[k] // (P + 1))), root(int(keys[k] % (P + 1)))
            if ia == ib:
                tried[k] = True
                continue
            if ia in used or ib in used:  # its turn comes once the round's union is known
                continue
            tried[k] = True
            size = len(faces_of[ia]) + len(faces_of[ib])
            if size > opt.merge_max_faces:
                continue
            picked.append((k, ia, ib))
            used |= {ia, ib}
            budget.spend(size)
            if budget.exhausted:
                break
        if not picked:
            break
        trial = seam.copy()
        glue = [e[by_key[key_start[k]:key_start[k + 1]]] for k, _, _ in picked]
        trial[np.concatenate(glue)] = False
        parts = [np.concatenate([faces_of[ia], faces_of[ib]]) for _, ia, ib in picked]
        faces = np.concatenate(parts)
        size_of = np.array([len(p) for p in parts])
        pair = np.repeat(np.arange(len(picked)), size_of)  # sub face -> pick
        sub = _Sub(V, F, faces, topo, trial, cost, opt.area_weight)
        dist, _, sst = sub.flatten(uopt, pair, len(picked))
        # a union holds if it stays one piece, unflipped, under the target, not overlapping itself
        whole = {}
        for x in sst.pieces:
            j = int(pair[x[0][0]])
            if len(x[0]) == size_of[j] and x[4] == 0 and dist[j] <= opt.target_distortion:
                whole[j] = x
        if not whole:
            continue
        js = sorted(whole)
        # proved not to overlap, or shown to (a vertex wound twice: no raster needed), or rastered
        proven, folded = _certainly_injective([whole[j] for j in js], folded=True)
        uvc = sst.corner_uv(len(sub.F))
        for j, ok, fold in zip(js, proven, folded):
            if fold or (not ok and _overlapping_pieces(uvc[whole[j][0]], [(np.arange(size_of[j]),)], 1024)):
                continue
            _, ia, ib = picked[j]
            seam[glue[j]] = False
            parent[ib] = ia
            faces_of[ia] = parts[j]
            merges += 1
    return merges


def merge_islands(V, F, uv, islands, opt: GeometricOptions, uopt, work: float | None = None,
                  slack: float | None = None, stop_at: int = 0):
    """Glue neighbouring islands of a finished layout back together where the union still
    unwraps whole: one piece, no flipped face, no self-overlap, and distortion no higher than
    max(target, (1 + final_merge_slack) x what its islands had in that layout, area-weighted).

    ``unwrap`` splits islands that fold or overlap in two, and again, until each lies flat; the
    search cut islands under an ARAP proxy of the final map. Many neighbours made so can be
    glued back once each lies flat on its own (a split's two halves rarely, a half and its
    other neighbour often). Pairs are tried smallest union first (longest shared seam among
    equals), a round of disjoint pairs at a time, glued along the longest run of seam they
    share: the smaller island laid out against the bigger one as it lies (``merge_attach``,
    :func:`attach_island`; the islands so grown flattened whole once more at the end where that
    does better), or every union of the round flattened whole at once; a pair is tried again
    when either side has grown since. Measured on the corpus against no merging, mesh by mesh:
    islands x0.71, distortion x1.07 (medians).

    uv (m, 3, 2): unwrap's layout; islands: its final islands (``unwrap(...,
    return_islands=True)``); uopt: the options it ran with; work: faces flattened at most
    (default ``opt.final_merge_work`` x m + ``opt.work_faces``); slack: instead of
    ``opt.final_merge_slack``; stop_at: stop once there are this many islands.
    Returns (seam edges (k, 2), merges, a checked FlatIslands of the merged layout for
    ``unwrap(..., reuse=)``, which then flattens nothing again).
    """
    from .unwrap import FlatIslands

    m = len(F)
    topo = edge_topology(F)
    # the edges unwrap cut (not the layout's UV seams: at a non-manifold edge unwrap pairs
    # faces into sheets, and cutting the edge instead would split the sheets apart)
    cut = ~islands.joined & (topo.face_count >= 2)
    pieces = list(islands.pieces)
    P = len(pieces)
    lab = np.full(m, -1, dtype=np.int64)
    for i, x in enumerate(pieces):
        lab[x[0]] = i
    geo = face_geometry(V, F)
    d, w = _layout_distortion(geo, islands.corner_uv(m), lab, P, opt.area_weight)
    # per island: distortion x area in unwrap's layout (what a union is held to) and area
    dw0 = np.bincount(lab[lab >= 0], weights=(d * w)[lab >= 0], minlength=P)
    ww = np.bincount(lab[lab >= 0], weights=w[lab >= 0], minlength=P)
    two, c1, c2 = topo.manifold_pairs()
    f1, f2 = c1 // 3, c2 // 3
    i1, i2 = lab[f1], lab[f2]
    cand = cut[two] & (i1 != i2) & (i1 >= 0) & (i2 >= 0) & _wound_alike(F, c1, c2)
    merges = 0
    if not cand.any() or P < 2:
        return topo.E[cut], merges, FlatIslands(pieces, None, None, None, None, None, None, None, None, checked=True)
    a, b = np.minimum(i1[cand], i2[cand]), np.maximum(i1[cand], i2[cand])
    e = two[cand]
    length = np.linalg.norm(V[topo.E[e, 0]] - V[topo.E[e, 1]], axis=1)
    keys, inv = np.unique(a * (P + 1) + b, return_inverse=True)
    shared = np.bincount(inv, weights=length)
    # smallest unions first (each merge is one island fewer whatever its size, and a small
    # union flattens cheaply: on the tea set, 71 islands for half a flattening of the mesh
    # where longest-seam-first left 92), the longest shared seam first among equals
    sizes = np.array([len(x[0]) for x in pieces])
    # the seam lengths as tie keys (ties.py): lengths the geometry makes equal (a cube's edges,
    # a mirrored part's) stay equal whatever their last bit, which moves with the machine's
    # BLAS kernel, and go in the pairs' order -- else that bit picks the merges, and the cube
    # glued down to 2 islands on one machine stops at 3 on another
    ranked = np.lexsort((-tie_key(shared), sizes[keys // (P + 1)] + sizes[keys % (P + 1)]))
    # a pair is tried again once either side has grown by another merge
    tried = {}  # key -> the (root, root) union last tried for it
    unions_tried = set()  # (root, root, faces, faces): islands only grow, so sizes tell them apart
    parent = np.arange(P)

    def root(x):
        return _root(parent, x)

    piece_of = dict(enumerate(pieces))
    left = (opt.final_merge_work * m + opt.work_faces) if work is None else work
    centroids_all = V[F].mean(axis=1)
    # a union is tried with the first solve only: one that folds is kept apart (the fallbacks
    # would cost many solves, and measured on five corpus meshes they add one merge in 130)
    trial_opt = replace(uopt, fallbacks=False, method="lscm")
    slack = opt.final_merge_slack if slack is None else slack
    attached, now_d = set(), {}  # islands last grown by attaching, and their distortion then
    for _round in range(opt.final_merge_rounds):
        if left <= 0 or P - merges <= stop_at:
            break
        picked, used = [], set()
        for k in ranked:
            ra, rb = root(int(keys[k] // (P + 1))), root(int(keys[k] % (P + 1)))
            if ra == rb or ra in used or rb in used or tried.get(k) == (ra, rb):
                continue
            tried[k] = (ra, rb)
            size = len(piece_of[ra][0]) + len(piece_of[rb][0])
            if size > opt.merge_max_faces:
                continue
            # another seam between the same two islands, as they were when tried: the same
            # union (glued along their longest shared run whichever pair of pieces led to it)
            union = (ra, rb, len(piece_of[ra][0]), len(piece_of[rb][0]))
            if union in unions_tried:
                continue
            unions_tried.add(union)
            picked.append((ra, rb))
            used |= {ra, rb}
            left -= size
            if left <= 0:
                break
        if not picked:
            break
        # every union of the round in one sub-mesh, each glued along its longest shared run
        roots = np.array([root(i) for i in range(P)])
        pair_of_root = np.full(P, -1, dtype=np.int64)
        for j, (ra, rb) in enumerate(picked):
            pair_of_root[[ra, rb]] = j
        pair = np.where(lab >= 0, pair_of_root[roots[np.maximum(lab, 0)]], -1)
        rl = roots[np.maximum(lab, 0)]
        gm = cut[two] & (pair[f1] >= 0) & (pair[f1] == pair[f2]) & (rl[f1] != rl[f2])
        glue, glue_pair = _longest_runs(V, topo.E, two[gm], pair[f1[gm]])
        if opt.merge_attach:
            cands = _attached_unions(V, F, geo, picked, piece_of, topo.E, glue, glue_pair, opt.area_weight)
        else:
            cands = _reflattened_unions(V, F, topo, cut, glue, glue_pair, pair, picked, trial_opt, uopt, centroids_all,
                                            opt.area_weight)
        for j, x, dq, wq, glued in cands:
            ra, rb = picked[j]
            if P - merges <= stop_at or dq > max(opt.target_distortion,
                                                 (1 + slack) * (dw0[ra] + dw0[rb]) / max(ww[ra] + ww[rb], 1e-300)):
                continue
            piece_of[ra] = x
            del piece_of[rb]
            attached.discard(rb)
            if opt.merge_attach:
                attached.add(ra)
                now_d[ra] = dq
            parent[rb] = ra
            ww[ra] = wq
            dw0[ra] += dw0[rb]
            cut[glued] = False
            merges += 1
    if attached:
        _relax_attached(V, F, topo, cut, piece_of, attached, now_d, trial_opt, uopt, centroids_all, opt.area_weight)
    return topo.E[cut], merges, FlatIslands(list(piece_of.values()), None, None, None, None, None, None, None, None,
                                            checked=True)


def _relax_attached(V, F, topo, cut, piece_of, attached, now_d, trial_opt, uopt, centroids_all,
                    area_weight: float = 0.0):
    """The islands grown by attaching (their first part kept as it lay) flattened whole once
    more; a new layout replaces the attached one where it is one piece, flip-free, not
    overlapping itself, and no more distorted. Updates ``piece_of`` in place."""
    from .repair import _bad_pieces

    roots = sorted(attached)
    faces = np.sort(np.concatenate([piece_of[r][0] for r in roots]))
    owner = np.full(len(F), -1, dtype=np.int64)
    for r in roots:
        owner[piece_of[r][0]] = r
    sub = _Sub(V, F, faces, topo, cut, np.ones(topo.n_edges), area_weight)
    st = flatten_islands(sub.V, sub.F, sub.topo.E[sub.seam], trial_opt, topo=sub.topo, geo=sub.geo)
    if len(st.extra):
        return
    group, rs = [], []
    for x in st.pieces:
        r = int(owner[faces[x[0][0]]])
        if x[4] == 0 and len(x[0]) == len(piece_of[r][0]):
            group.append(x)
            rs.append(r)
    if not group:
        return
    bad = _bad_pieces(group, st.area, len(sub.F), uopt, centroids_all[faces])
    sl = np.full(len(sub.F), -1, dtype=np.int64)
    for q, x in enumerate(group):
        sl[x[0]] = q
    du, wu = _layout_distortion(face_geometry(sub.V, sub.F), st.corner_uv(len(sub.F)), sl, len(group),
                                area_weight)
    for q, (x, r) in enumerate(zip(group, rs)):
        wq = float(wu[x[0]].sum())
        if q not in bad and float((du * wu)[x[0]].sum() / max(wq, 1e-300)) <= now_d[r]:
            piece_of[r] = (faces[x[0]], *x[1:])


def _reflattened_unions(V, F, topo, cut, glue, glue_pair, pair, picked, trial_opt, uopt, centroids_all,
                        area_weight: float = 0.0):
    """merge_islands' unions of a round, each flattened whole (all in one sub-mesh): [(j,
    the union as a piece in F's face ids, its distortion, its weight, the edges glued)] for the
    unions j that come out as one piece, flip-free, not closed up, not overlapping themselves."""
    from .repair import _bad_pieces

    trial = cut.copy()
    trial[glue] = False
    faces = np.flatnonzero(pair >= 0)
    sub = _Sub(V, F, faces, topo, trial, np.ones(topo.n_edges), area_weight)
    st = flatten_islands(sub.V, sub.F, sub.topo.E[sub.seam], trial_opt, topo=sub.topo, geo=sub.geo)
    pair_sub = pair[faces]
    size_of = np.bincount(pair_sub, minlength=len(picked))
    ok = np.zeros(len(picked), dtype=bool)
    whole = {}
    for q, x in enumerate(st.pieces):
        j = int(pair_sub[x[0][0]])
        if len(x[0]) == size_of[j] and x[4] == 0:
            ok[j] = True
            whole[j] = q
    if len(st.extra):  # the union closed up or grew a handle: it would be cut again
        ext = sub.find(np.asarray(st.extra).reshape(-1, 2))
        ef = sub.topo.order[np.concatenate([np.arange(sub.topo.start[x], sub.topo.start[x + 1]) for x in ext])] // 3
        ok[np.unique(pair_sub[ef])] = False
    cands = [j for j in range(len(picked)) if ok[j]]
    if not cands:
        return []
    group = [st.pieces[whole[j]] for j in cands]
    bad = _bad_pieces(group, st.area, len(sub.F), uopt, centroids_all[faces])
    sl = np.full(len(sub.F), -1, dtype=np.int64)
    for q in range(len(cands)):
        sl[group[q][0]] = q
    du, wu = _layout_distortion(face_geometry(sub.V, sub.F), st.corner_uv(len(sub.F)), sl, len(cands),
                                area_weight)
    out = []
    for q, j in enumerate(cands):
        if q not in bad:
            x = group[q]
            wq = float(wu[x[0]].sum())
            out.append((j, (faces[x[0]], *x[1:]), float((du * wu)[x[0]].sum() / max(wq, 1e-300)), wq,
                        glue[glue_pair == j]))
    return out


def _attached_unions(V, F, geo, picked, piece_of, E, glue, glue_pair, area_weight: float = 0.0):
    """merge_islands' unions of a round, the bigger island of each kept as it lies and the
    smaller laid out against it (:func:`attach_island`): as :func:`_reflattened_unions` (a union
    it can't make is not made)."""
    from .repair import _certainly_injective

    built = []
    for j, (ra, rb) in enumerate(picked):
        a, b = piece_of[ra], piece_of[rb]
        big, small = (a, b) if len(a[0]) >= len(b[0]) else (b, a)
        ids = glue[glue_pair == j]
        got = attach_island(V, F, big, small, E[ids], geo.degenerate)
        if got is not None:
            built.append((j, got[0], ids[got[1]]))
    if not built:
        return []
    group = [x for _, x, _ in built]
    # where the small island's free boundary leaves the glued run it can cross the big one's by
    # far less than a pixel, which a raster of another packing may show: only unions proven
    # injective are made (an attached layout is no LSCM solve the final check ever saw). The
    # unions are flip-free (attach_island), so the proof is the whole check: no raster
    proven = _certainly_injective(group)
    faces = np.concatenate([x[0] for x in group])
    sl = np.repeat(np.arange(len(group)), [len(x[0]) for x in group])
    corner_uv = np.concatenate([x[2][x[1]] for x in group])
    du, wu = _layout_distortion(face_geometry(V, F[faces]), corner_uv, sl, len(group), area_weight)
    out = []
    for q, (j, x, glued) in enumerate(built):
        if proven[q]:
            sel = sl == q
            wq = float(wu[sel].sum())
            out.append((j, x, float((du * wu)[sel].sum() / max(wq, 1e-300)), wq, glued))
    return out


def attach_island(V, F, big, small, glue_edges, degenerate):
    """Two flattened islands glued along ``glue_edges`` (g, 2) (vertex pairs, edges of both),
    the big one kept as it lies and the small one laid out against it: LSCM of the small one
    with its corners on the glued edges pinned where the big one has them. A union costs a
    solve of the smaller island only, not of both (merge_islands tries hundreds).

    big, small: pieces (faces (f,), Fl (f, 3) local wedges, uv (w, 2), used_fallback,
    n_flipped, level) of one mesh V (n, 3), F (m, 3); degenerate (m,) faces degenerate in 3D.
    Returns (the union as such a piece -- the big one's wedges first, its layout unchanged, its
    faces in increasing order -- and the indices of the glue edges glued: the run's longest
    stretch along which the big island meets it in one corner per vertex; a closed loop loses
    one edge first). None where it can't be made: the glue edges make no single path or loop,
    the small one has a degenerate face, the solve fails, or a face of the small one flips."""
    import igl

    fa, Fa, uva = big[0], big[1], big[2]
    fb, Fb = small[0], small[1]
    if len(glue_edges) == 0 or degenerate[fb].any():
        return None
    n = len(V)
    g = np.sort(np.asarray(glue_edges, dtype=np.int64), axis=1)
    key = g[:, 0] * n + g[:, 1]
    order = np.argsort(key)
    keys = key[order]
    wa, wb = np.empty((len(g), 2), dtype=np.int64), np.empty((len(g), 2), dtype=np.int64)
    wa[order], wb[order] = _glued_wedges(F, fa, Fa, keys, n), _glued_wedges(F, fb, Fb, keys, n)
    if (wa < 0).any() or (wb < 0).any():
        return None
    run = _run_order(g)
    if run is None:
        return None
    # where the big island meets the run in two corners (a cut of its own ends there: a relief
    # cut's mouth), gluing on past that vertex would join them and move its layout: glue the
    # longest stretch between such vertices
    edges, at_end = run
    corner_in = wa[edges, 1 - at_end]  # the big island's corner where each edge enters ...
    corner_out = wa[edges, at_end]  # ... and where it leaves, in run order
    breaks = np.flatnonzero(corner_out[:-1] != corner_in[1:]) + 1
    pieces = np.split(np.arange(len(edges)), breaks)
    keep = edges[max(pieces, key=len)]
    pairs = np.unique(np.stack([wb[keep].reshape(-1), wa[keep].reshape(-1)], axis=1), axis=0)
    # each glued corner of the small island meets one corner of the big one
    if len(np.unique(pairs[:, 0])) != len(pairs) or len(pairs) < 2:
        return None
    nb = len(small[2])
    Vb = np.empty((nb, 3))
    Vb[Fb.reshape(-1)] = V[F[fb].reshape(-1)]
    try:
        uvb, _ = igl.lscm(Vb, Fb, pairs[:, 0], uva[pairs[:, 1]])
        uvb = np.asarray(uvb, dtype=np.float64)
    except Exception:
        return None
    if uvb.shape != (nb, 2) or not np.isfinite(uvb).all():
        return None
    # the union's wedges: the big island's, then the small one's not glued, in order
    to = np.full(nb, -1, dtype=np.int64)
    to[pairs[:, 0]] = pairs[:, 1]
    free = np.flatnonzero(to < 0)
    to[free] = len(uva) + np.arange(len(free))
    Fl = np.concatenate([Fa, to[Fb]])
    uv = np.concatenate([uva, uvb[free]])
    s = _signed_areas(uv, to[Fb])
    if not (s > 0).all():
        return None
    faces = np.concatenate([fa, fb])
    o = np.argsort(faces, kind="stable")  # faces in increasing order, as unwrap lists an island's
    return (faces[o], Fl[o], uv, False, 0, 0), keep


def _run_order(g):
    """The edges g (k, 2) of a run in order from one end: (edge indices, 0 or 1 for each: which
    column of the edge is the vertex it leaves by), or None unless they make one path or loop
    (a loop loses its first edge)."""
    if len(g) == 1:
        return np.array([0]), np.array([1])
    verts, inv = np.unique(g, return_inverse=True)
    inv = inv.reshape(-1, 2)
    deg = np.bincount(inv.reshape(-1), minlength=len(verts))
    if (deg > 2).any():
        return None
    ends = np.flatnonzero(deg == 1)
    if len(ends) == 0:
        # a closed loop (a small island filling a hole of the big one): open it at its first
        # edge, which stays cut; with both its ends glued, the two sides of it meet in the same
        # corners, so it is no seam in the layout
        rest = _run_order(g[1:])
        return None if rest is None else (rest[0] + 1, rest[1])
    if len(ends) != 2:
        return None
    inc = [[] for _ in verts]
    for e, (a, b) in enumerate(inv.tolist()):
        inc[a].append(e)
        inc[b].append(e)
    edges, leave = [], []
    v, prev = int(ends[0]), -1
    while True:
        nxt = [e for e in inc[v] if e != prev]
        if not nxt:
            break
        e = nxt[0]
        side = 1 if inv[e, 0] == v else 0
        edges.append(e)
        leave.append(side)
        v, prev = int(inv[e, side]), e
    if len(edges) != len(g):
        return None
    return np.array(edges), np.array(leave)


def _glued_wedges(F, faces, Fl, keys, n):
    """(g, 2) the wedges of a piece at the two ends (smaller vertex id first) of each edge
    (sorted keys lo * n + hi) where a face of the piece has it; -1 where none has."""
    out = np.full((len(keys), 2), -1, dtype=np.int64)
    Fg = F[faces]
    for k in range(3):
        a, b = Fg[:, k], Fg[:, (k + 1) % 3]
        key = np.minimum(a, b) * n + np.maximum(a, b)
        at = np.searchsorted(keys, key)
        hit = np.flatnonzero((at < len(keys)) & (keys[np.minimum(at, len(keys) - 1)] == key))
        lo_first = a[hit] < b[hit]
        out[at[hit], 0] = np.where(lo_first, Fl[hit, k], Fl[hit, (k + 1) % 3])
        out[at[hit], 1] = np.where(lo_first, Fl[hit, (k + 1) % 3], Fl[hit, k])
    return out


def _longest_runs(V, E, edges, group):
    """Of the ``edges`` (k,) (ids into E) shared by each group's two islands, the longest run
    of edges joined end to end: (edge ids, their groups). Two islands meeting along two
    separate runs glued along both would enclose a hole (a ring around a cube from two
    bands of faces); glued along one, a disk stays a disk."""
    if len(edges) == 0:
        return edges, group
    n = len(V)
    # nodes: (group, vertex), so that runs of different groups meeting at a vertex stay apart
    ends = group[:, None] * n + E[edges]
    nodes, idx = np.unique(ends.reshape(-1), return_inverse=True)
    idx = idx.reshape(-1, 2)
    _, run_of_node = _components(len(nodes), idx[:, 0], idx[:, 1])
    run = run_of_node[idx[:, 0]]
    length = np.linalg.norm(V[E[edges, 0]] - V[E[edges, 1]], axis=1)
    total = np.bincount(run, weights=length)
    # per group, the run with the most length (ties: the lower run id)
    run_group = np.empty(len(total), dtype=np.int64)
    run_group[run] = group  # a run's edges all belong to one group (nodes carry it)
    o = np.lexsort((np.arange(len(total)), -tie_key(total), run_group))
    best = o[np.concatenate([[True], run_group[o][1:] != run_group[o][:-1]])]
    keep = np.isin(run, best)
    return edges[keep], group[keep]
