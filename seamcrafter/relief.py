"""Relief cuts: the geometric search's step 2, cutting islands where they stretch.

:func:`_relieve` cuts every island over the target at once, round by round, from its worst-
stretched vertices to its boundary along the cheapest edge paths (tubes first opened from loop
to loop), splitting an island that overlaps itself in two instead; :class:`_Sub` is one or
more islands as a mesh of their own, flattened each round.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from .charge import FLIP_DISTORTION, _face_distortion
from .metrics import face_geometry
from .ties import tie_key
from .topology import (
    _components,
    edge_lengths,
    edge_lookup,
    edge_topology,
    face_links,
    weighted_graph,
)
from .unwrap import flatten_islands

if TYPE_CHECKING:
    from .geometric import GeometricOptions


class _Budget:
    """Work left, in faces flattened."""

    def __init__(self, total: float):
        self.left = total

    def spend(self, faces: int) -> None:
        self.left -= faces

    @property
    def exhausted(self) -> bool:
        return self.left <= 0


class _Sub:
    """One island as a mesh of its own: faces, local vertices/edges, which edges are cut."""

    def __init__(self, V, F, faces, topo, seam, cost, area_weight: float = 0.0):
        self.faces = faces
        self.area_weight = area_weight  # GeometricOptions.area_weight: what flatten() charges
        verts, Fl = np.unique(F[faces], return_inverse=True)
        self.verts = verts
        self.V = V[verts]
        self.F = Fl.reshape(-1, 3)
        self.topo = edge_topology(self.F)
        gE = verts[self.topo.E]
        self.global_edges = edge_lookup(topo.E, len(V))(gE)
        self.seam = seam[self.global_edges] & (self.topo.face_count == 2)
        self.cost = cost[self.global_edges]
        self.find = edge_lookup(self.topo.E, len(self.V))

    @property
    def geo(self):
        """face_geometry of the sub-mesh (computed once: the search reads it every round)."""
        if getattr(self, "_geo", None) is None:
            self._geo = face_geometry(self.V, self.F)
        return self._geo

    @property
    def links(self):
        """face_links of the sub-mesh (computed once, as geo)."""
        if getattr(self, "_links", None) is None:
            self._links = face_links(self.V, self.F, self.topo)
        return self._links

    def length_graph(self):
        """The sub-mesh's edges as a graph weighted by length (built once)."""
        if getattr(self, "_lengths", None) is None:
            E = self.topo.E
            self._lengths = weighted_graph(len(self.V), E[:, 0], E[:, 1], edge_lengths(self.V, E))
        return self._lengths

    def flatten(self, uopt, group, n):
        """The sub-mesh cut along its seams and flattened, its faces in ``n`` groups (``group``
        (f,) in 0..n-1: the islands being cut, or the unions being tried): (distortion (n,) of
        each group, area-weighted; per-face distortion (f,); FlatIslands)."""
        st = flatten_islands(self.V, self.F, self.topo.E[self.seam], uopt, topo=self.topo, geo=self.geo,
                             links=self.links)
        d, w, _, d0 = _face_distortion(self.V, self.F, st, self.geo, self.area_weight, angle_part=True)
        num = np.bincount(group, weights=d * w, minlength=n)
        den = np.bincount(group, weights=w, minlength=n)
        if self.area_weight:
            # the angle part alone, per group: a cut that relieves angles counts as a gain even
            # while the area part, slow to move on a closed surface cut open, hides it
            self.angle_part = np.where(den > 0, np.bincount(group, weights=d0 * w, minlength=n) / np.maximum(den, 1e-300), 0.0)
        else:
            self.angle_part = None
        return np.where(den > 0, num / np.maximum(den, 1e-300), 0.0), d, st


def _relieve(V, F, topo, seam, cost, islands, opt: GeometricOptions, uopt, budget: _Budget) -> tuple[int, int]:
    """Add relief cuts to the ``islands`` (face index arrays) until each is under the target;
    updates ``seam`` and returns how many cuts were made, and how many islands were split.

    All islands advance together, round by round: one flattening of every island still being
    cut (per-call overhead, not faces, is what costs on meshes of many small parts), then up to
    ``cuts_per_round`` cuts per island from its worst-stretched vertices, apart from each other
    (a cut changes the stretch near it: vertices close to one just cut wait for the next round).
    An island stops when under the target, after ``patience`` rounds that didn't lower its
    distortion by ``min_gain``, after ``max_cuts``, or when no path is left; all stop when the
    work budget is spent. An island whose layout overlaps itself once it has
    ``split_overlapping_after`` cuts is split in two instead (``_split_overlapping``), and each
    part is cut on its own from there, afresh."""
    islands = list(islands)
    K = len(islands)
    sizes = np.array([len(f) for f in islands], dtype=np.int64)
    area = face_geometry(V, F).area
    radius = opt.cut_spacing * np.sqrt(np.array([area[f].sum() for f in islands]))
    # big islands take several cuts per flattening: a flattening is what costs
    per_round = np.maximum(opt.cuts_per_round, sizes // opt.faces_per_cut)
    best = np.full(K, np.inf)
    best_angle = np.full(K, np.inf)
    misses = np.zeros(K, dtype=np.int64)
    cuts = np.zeros(K, dtype=np.int64)
    live = np.ones(K, dtype=bool)
    first = True
    sub_ids = None
    total = splits = 0  # cuts made, islands split
    while True:
        ids = np.flatnonzero(live)
        if sub_ids is None or not np.array_equal(ids, sub_ids):
            # the same islands as last round: their sub-mesh (topology, geometry, graphs) stands,
            # and its seams are already this round's (cuts are made on it)
            sub = _Sub(V, F, np.concatenate([islands[i] for i in ids]), topo, seam, cost, opt.area_weight)
            lab = np.repeat(np.arange(len(ids)), sizes[ids])  # sub face -> position in ids
            sub_ids = ids
        dist, d, st = sub.flatten(uopt, lab, len(ids))
        # the best so far moves only on a real gain (small gains add up until they are one):
        # of the whole charge, or of its angle part alone (area_weight)
        improved = dist < best[ids] * (1 - opt.min_gain)
        if sub.angle_part is not None:
            improved_angle = sub.angle_part < best_angle[ids] * (1 - opt.min_gain)
            best_angle[ids] = np.where(improved_angle, sub.angle_part, best_angle[ids])
            improved |= improved_angle
        if not first:
            misses[ids] = np.where(improved, 0, misses[ids] + 1)
        best[ids] = np.where(improved, np.minimum(dist, best[ids]), best[ids])
        first = False
        go = (dist > opt.target_distortion) & (misses[ids] < opt.patience) & (cuts[ids] < opt.max_cuts)
        live[ids[~go]] = False
        if opt.split_overlapping_after is not None and go.any() and not budget.exhausted:
            # an island whose layout overlaps itself after this many cuts is split in two
            # instead of cut further: more slits fold it more (a "hedgehog"), and unwrap's
            # repair would halve it anyway, on the mesh, round after round
            check = go & (cuts[ids] >= opt.split_overlapping_after) & (sizes[ids] >= opt.split_min_faces)
            parts = _split_overlapping(sub, st, lab, check, uopt) if check.any() else {}
        else:
            parts = {}
        for j, ps in parts.items():
            live[ids[j]] = False
            go[j] = False
            islands += [sub.faces[p] for p in ps]
        if parts:
            new = len(islands) - K
            sizes = np.concatenate([sizes, [len(f) for f in islands[K:]]])
            radius = np.concatenate([radius, opt.cut_spacing * np.sqrt([area[f].sum() for f in islands[K:]])])
            per_round = np.maximum(opt.cuts_per_round, sizes // opt.faces_per_cut)
            best = np.concatenate([best, np.full(new, np.inf)])
            best_angle = np.concatenate([best_angle, np.full(new, np.inf)])
            misses = np.concatenate([misses, np.zeros(new, dtype=np.int64)])
            # each part is cut afresh (docs/predict.md: counting its island's cuts against
            # max_cuts, stopping it, or capping its cuts lower saved no time at the same quality)
            cuts = np.concatenate([cuts, np.zeros(new, dtype=np.int64)])
            live = np.concatenate([live, np.ones(new, dtype=bool)])
            K = len(islands)
            splits += len(parts)
            seam[sub.global_edges[sub.seam]] = True
        if not go.any() or budget.exhausted:
            if parts and not budget.exhausted and live.any():
                continue  # the parts are flattened next round
            break
        made = np.zeros(len(ids), dtype=np.int64)
        taken = np.zeros(len(sub.V), dtype=bool)
        # a tube or a band (an island with two or more boundary loops) is first cut open from
        # loop to loop: no slit from inside it to its boundary undoes the annulus' stretch
        for j, path in _loop_joining_paths(sub, st, lab, go).items():
            sub.seam[path] = True
            made[j] = 1
        opened = made > 0  # ... and waits for the next flattening
        # an island still over the target after many cuts takes more per flattening
        quota = np.maximum(per_round[ids], cuts[ids] // opt.cuts_per_round_growth) if opt.cuts_per_round_growth else per_round[ids]
        if opt.cuts_per_decade:  # ... and so does one far over it
            decades = np.log10(np.maximum(dist, 1e-300) / max(opt.target_distortion, 1e-300))
            quota = quota + np.floor(opt.cuts_per_decade * np.clip(decades, 0.0, None)).astype(np.int64)
        stretch = _stretch_at_vertices(sub, d, lab)
        for k in range(int(quota.max())):
            want = go & ~opened & (made == k) & (k < quota)  # islands whose every cut so far worked
            if not want.any():
                break
            for j, (path, worst) in _relief_paths(sub, want, taken, stretch).items():
                sub.seam[path] = True
                made[j] += 1
                # keep this island's next cut of this round away from this one
                near = dijkstra(sub.length_graph(), indices=worst, limit=radius[ids[j]])
                taken |= np.isfinite(near)
        seam[sub.global_edges[sub.seam]] = True
        cuts[ids] += made
        total += int(made.sum())
        live[ids[made == 0]] = False  # no path left
        budget.spend(int(sizes[ids[made > 0]].sum()))
        if not live.any():
            break
    return total, splits


def _loop_joining_paths(sub, st, lab, want):
    """{island j: edge ids of ``sub``}: for each wanted island j (``lab`` (f,) its faces'
    islands) whose flattening ``st`` has a piece with two or more boundary loops, the cheapest
    path (cut costs) joining two of that piece's loops. Cut along it, a tube opens into a strip.

    Worked on the cut mesh (wedges), where islands share nothing and a loop is one component
    of boundary edges: one Dijkstra from every boundary wedge at once; the cheapest path
    between two loops crosses the edge whose ends were reached from different loops with the
    least distance + cost + distance."""
    m = len(sub.F)
    Fw = st.wedge_of_corner
    piece = st.island_of_face(m)
    if len(st.pieces) == 0 or (piece < 0).any():
        return {}
    P = len(st.pieces)
    piece_j = np.zeros(P, dtype=np.int64)
    piece_j[piece] = lab
    if st.loops is not None and not ((st.loops >= 2) & want[piece_j]).any():
        return {}  # the flattening counted every piece's loops: no wanted one is a tube
    wt = edge_topology(Fw)
    n_w = int(Fw.max()) + 1
    bE = wt.E[wt.face_count == 1]
    if len(bE) == 0:
        return {}
    _, loop = _components(n_w, bE[:, 0], bE[:, 1])
    on_b = np.zeros(n_w, dtype=bool)
    on_b[bE.reshape(-1)] = True
    w_piece = np.empty(n_w, dtype=np.int64)
    w_piece[Fw.reshape(-1)] = np.repeat(piece, 3)
    loops = np.unique(loop[on_b])
    first_w = np.zeros(len(loop), dtype=np.int64)
    first_w[loop[on_b]] = np.flatnonzero(on_b)
    n_loops = np.bincount(w_piece[first_w[loops]], minlength=P)
    cand = (n_loops >= 2) & want[piece_j]
    if not cand.any():
        return {}
    wv = st.wedge_vertex
    sel = np.flatnonzero((wt.face_count == 2) & cand[w_piece[wt.E[:, 0]]])
    if len(sel) == 0:
        return {}
    a, b = wt.E[sel, 0], wt.E[sel, 1]
    e_sub = sub.find(np.stack([wv[a], wv[b]], axis=1))
    if (e_sub < 0).any():
        return {}
    c = sub.cost[e_sub]
    G = weighted_graph(n_w, a, b, c)
    sources = np.flatnonzero(on_b & cand[w_piece])
    dist, pred, src = dijkstra(G, indices=sources, return_predecessors=True, min_only=True)
    ok = (src[a] >= 0) & (src[b] >= 0)
    ok &= loop[np.maximum(src[a], 0)] != loop[np.maximum(src[b], 0)]
    if not ok.any():
        return {}
    k = np.flatnonzero(ok)
    total = dist[a[k]] + c[k] + dist[b[k]]
    kp = w_piece[a[k]]
    o = np.lexsort((k, total, kp))
    best = k[o[np.concatenate([[True], kp[o][1:] != kp[o][:-1]])]]
    out = {}
    for e in best.tolist():
        j = int(piece_j[w_piece[a[e]]])
        if j in out:  # one piece per island per round
            continue
        chain = []
        for start in (int(a[e]), int(b[e])):
            walk = [start]
            while pred[walk[-1]] >= 0:
                walk.append(int(pred[walk[-1]]))
            chain.append(walk)
        wedges = chain[0][::-1] + chain[1]
        pairs = np.stack([wv[wedges[:-1]], wv[wedges[1:]]], axis=1)
        ids = sub.find(pairs)
        out[j] = ids[ids >= 0]
    return out


def _split_overlapping(sub, st, lab, check, uopt):
    """{island j: [its parts' faces, sub-mesh ids]} for each ``check``-ed island j of ``sub``
    whose flip-free layout in ``st`` overlaps itself, split in two (``repair._split_faces``:
    between the two overlapping faces farthest apart on the surface, as unwrap's repair
    splits); the cut is made in ``sub.seam``."""
    from .repair import _bad_pieces, _split_faces

    group, owner = [], []
    for x in st.pieces:
        j = int(lab[x[0][0]]) if len(x[0]) else -1
        if j >= 0 and check[j] and x[4] == 0:
            group.append(x)
            owner.append(j)
    if not group:
        return {}
    # flip-free pieces only: what unwrap's repair would find overlapping in them (proof, then raster)
    bad = _bad_pieces(group, sub.geo.area, len(sub.F), uopt, sub.V[sub.F].mean(axis=1))
    out = {}
    joined = st.joined.copy()
    for k, (fa, fb, *_) in bad.items():
        out[owner[k]] = _split_faces(sub.V, sub.F, group[k][0], st.links, joined, (fa, fb), balance=fb is None)
    sub.seam |= st.joined & ~joined & (sub.topo.face_count == 2)
    return out


def _stretch_at_vertices(sub, d, lab):
    """What ``_relief_paths`` reads of a flattening, the same for every cut of a round: per
    vertex of ``sub``, its faces' distortion x area summed and at most, and its island (-1: no
    face); per island, its faces' distortion at most."""
    F = sub.F
    n = len(sub.V)
    score = np.bincount(F.reshape(-1), weights=np.repeat(d * sub.geo.area, 3), minlength=n)
    # an interior vertex's faces all lie in one island
    v_isl = np.full(n, -1, dtype=np.int64)
    v_isl[F.reshape(-1)] = np.repeat(lab, 3)
    dmax = np.zeros(int(lab.max()) + 1)
    np.maximum.at(dmax, lab, d)
    vmax = np.zeros(n)
    np.maximum.at(vmax, F.reshape(-1), np.repeat(d, 3))
    return score, v_isl, dmax, vmax


def _relief_paths(sub, want, taken, stretch):
    """{island j: (edge ids, start vertex)} of a relief cut for each wanted island j of ``sub``:
    the cheapest path from the island's worst-stretched interior vertex (not ``taken``) to its
    boundary, all islands in one Dijkstra. ``stretch``: ``_stretch_at_vertices(sub, d, lab)`` of
    the round's flattening (``d`` per-face distortion, ``lab`` (f,) the faces' islands)."""
    V, topo, seam, cost = sub.V, sub.topo, sub.seam, sub.cost
    n = len(V)
    score, v_isl, dmax, vmax = stretch
    J = len(dmax)
    inner = ~seam & (topo.face_count == 2)
    on_boundary = np.zeros(n, dtype=bool)
    on_boundary[topo.E[~inner].reshape(-1)] = True
    cand = ~on_boundary & ~taken & (v_isl >= 0)
    cand &= want[np.maximum(v_isl, 0)]
    if not cand.any():
        return {}
    # islands with folded or collapsed faces: start from the vertex touching the most collapsed
    # one (the tip of a protrusion), not from where the most area is
    smax = np.zeros(J)
    np.maximum.at(smax, v_isl[cand], score[cand])
    folded = dmax[np.maximum(v_isl, 0)] >= FLIP_DISTORTION
    # (vertices that are no candidate may exceed their island's smax, or sit on an island with
    # none: their ratio is never read)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        score = np.where(folded, vmax + score / np.maximum(smax[np.maximum(v_isl, 0)], 1e-300), score)
    c = np.flatnonzero(cand)
    ci = v_isl[c]
    # mirror-image vertices: the lower id. Keys relative to each island's top score: a folded
    # island's scores (unit-free) and another's (area: units squared) share no scale, and one
    # grid for both would round the first to ties in some units and not in others
    top = np.zeros(J)
    np.maximum.at(top, ci, np.abs(score[c]))
    o = np.lexsort((c, -tie_key(score[c] / np.maximum(top[ci], 1e-300)), ci))
    worst = c[o[np.concatenate([[True], ci[o][1:] != ci[o][:-1]])]]
    # paths run along inner edges; boundary vertices end them (no edge leaves one), so each
    # search stays inside its island and all islands share one multi-source Dijkstra
    ie = np.flatnonzero(inner)
    a, b, w = topo.E[ie, 0], topo.E[ie, 1], cost[ie]
    i = np.concatenate([a, b])
    j = np.concatenate([b, a])
    out_ok = ~on_boundary[i]
    G = sp.coo_matrix((np.concatenate([w, w])[out_ok], (i[out_ok], j[out_ok])), shape=(n, n)).tocsr()
    dist, pred, src = dijkstra(G, indices=worst, return_predecessors=True, min_only=True)
    t = np.flatnonzero(on_boundary & np.isfinite(dist) & (src >= 0))
    if len(t) == 0:
        return {}
    ts = src[t]
    o = np.lexsort((t, dist[t], ts))
    firsts = o[np.concatenate([[True], ts[o][1:] != ts[o][:-1]])]
    find = sub.find
    out = {}
    for target in t[firsts].tolist():
        path = [target]
        while pred[path[-1]] >= 0:
            path.append(int(pred[path[-1]]))
        if len(path) < 2:
            continue
        p = np.array(path, dtype=np.int64)
        out[int(v_isl[path[-1]])] = (find(np.stack([p[:-1], p[1:]], axis=1)), path[-1])
    return out
