"""The geometric seam generator: ``predict``'s default when no trained model is given.

Few islands first, then just enough cuts to bring distortion down:

1. every connected component starts as one island; a closed one is opened along the cheapest
   path between two far-apart vertices (handles are cut by ``unwrap``'s cut graph);
2. flatten (LSCM, then ARAP); while an island's distortion is above the target, cut from its
   worst-stretched vertex to the island's boundary along the cheapest edge path;
3. ``unwrap`` then splits only islands that would overlap themselves, and packs.

Cut costs make seams follow sharp creases and concave regions, where they are least visible:
an edge costs its length times a weight that is 1 on a flat surface and falls towards 0.1 on
sharp creases, concave ones cheaper still.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import dijkstra

from .metrics import face_geometry, normalised_jacobians
from .topology import edge_lookup, edge_topology, face_components, face_links, weighted_graph
from .unwrap import UnwrapOptions, flatten_islands


@dataclass
class GeometricOptions:
    target_distortion: float = 0.04  # per island, area-weighted |s1^2 - s2^2| to reach
    max_cuts: int = 48  # cuts added per island at most
    cuts_per_round: int = 3  # cuts made between two flattenings, from vertices apart
    cut_spacing: float = 0.15  # ... at least this x sqrt(island area) apart
    faces_per_cut: int = 4000  # islands bigger than cuts_per_round x this take more per round
    noise_islands: int = 200  # creases making more islands than components + max(this,
    noise_island_share: float = 0.02  # this x faces) are noise, not design: ignored; so are
    noise_slit_share: float = 0.75  # creases of which more than this share end in mid-surface
    crease_weight: float = 0.1  # cost factor of a cut along a 180-degree crease (flat = 1)
    concave_weight: float = 0.6  # extra factor for concave edges
    min_gain: float = 0.02  # a cut "helps" when it lowers its island's distortion by this share
    patience: int = 4  # stop cutting an island after this many cuts in a row that didn't help
    search_method: str = "arap"  # flattening used to rank cuts: ARAP keeps area stretch in view
    search_arap_iterations: int = 5  # ARAP iterations while searching, when search_method is arap
    merge: bool = True  # glue neighbouring islands back along creases where that stays flat
    merge_max_faces: int = 20000  # don't try merges making islands bigger than this
    # Work budget for cutting and merging, counted in faces flattened (deterministic, unlike a
    # clock; ~100k faces flatten per second here): this, plus ...
    work_faces: int = 100_000
    work_per_face: float = 4.0  # ... this many flattenings of every face (valid whenever it stops)
    crease_angle: float = 89.0  # edges bent more than this (degrees) are cut from the start


def edge_costs(V: np.ndarray, F: np.ndarray, topo, opt: GeometricOptions | None = None) -> np.ndarray:
    """(k,) cut cost per edge: length x visibility weight (creases and concave edges cheap)."""
    opt = opt or GeometricOptions()
    E = topo.E
    length = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    weight = np.ones(len(E))
    two, c1, c2 = topo.manifold_pairs()
    f1, f2 = c1 // 3, c2 // 3
    cos = np.clip((n[f1] * n[f2]).sum(axis=1), -1.0, 1.0)  # 1 = flat, -1 = folded back
    sharp = (1.0 - cos) / 2.0  # 0 flat .. 1 fully folded
    w = 1.0 - (1.0 - opt.crease_weight) * np.sqrt(sharp)
    # concave: the far corner of face 2 lies on the front side of face 1
    far2 = F[f2, (c2 % 3 + 2) % 3]
    concave = ((V[far2] - V[F[f1, c1 % 3]]) * n[f1]).sum(axis=1) > 1e-12 * length[two]
    w = np.where(concave, w * opt.concave_weight, w)
    weight[two] = w
    return np.maximum(length * weight, 1e-12 * max(float(length.max()), 1e-300))


def geometric_seams(V: np.ndarray, F: np.ndarray, options: GeometricOptions | None = None,
                    unwrap_options: UnwrapOptions | None = None):
    """Seam edges (k, 2) for a mesh, and a dict of what was done.

    V (n, 3) float64, F (m, 3) int64.
    """
    opt = options or GeometricOptions()
    # the search only needs to rank layouts: a few ARAP iterations are enough for that
    uopt = unwrap_options or UnwrapOptions(method=opt.search_method, arap_iterations=opt.search_arap_iterations)
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    t0 = time.perf_counter()
    m = len(F)
    topo = edge_topology(F)
    links = face_links(V, F, topo)
    cost = edge_costs(V, F, topo, opt)
    graph_all = weighted_graph(len(V), topo.E[:, 0], topo.E[:, 1], cost)
    find = edge_lookup(topo.E, len(V))
    seam = np.zeros(topo.n_edges, dtype=bool)
    info = {"components": 0, "crease_edges": 0, "opening_cuts": 0, "relief_cuts": 0, "islands_over_target": 0}
    budget = _Budget(opt.work_faces + opt.work_per_face * m)
    n_comp, comp = face_components(m, links, np.ones(topo.n_edges, dtype=bool))
    info["components"] = int(n_comp)
    # hard creases are where an artist cuts a hard-surface model: cut them from the start --
    # unless they shatter the surface, which is noise (a scanned or jittered mesh), not design
    crease = _dihedral(V, F, topo) > np.radians(opt.crease_angle)
    n_crease_isl, crease_isl = face_components(m, links, ~crease)
    # Designed creases close into loops around parts; noise makes scattered sharp edges that
    # mostly end in the middle of a surface (slits)
    two, c1, c2 = topo.manifold_pairs()
    slit = np.zeros_like(crease)
    slit[two] = crease_isl[c1 // 3] == crease_isl[c2 // 3]
    slit_share = float(slit.sum() / max(1, crease.sum()))
    many = n_crease_isl > n_comp + max(opt.noise_islands, opt.noise_island_share * m)
    if many or (crease.sum() > opt.noise_islands and slit_share > opt.noise_slit_share):
        info["creases_ignored_as_noise"] = int(crease.sum())
        crease = np.zeros_like(crease)
    seam |= crease
    info["crease_edges"] = int(crease.sum())

    # 1. open closed components along a cheap path between two far-apart vertices
    boundary = topo.face_count == 1
    comp_has_boundary = np.zeros(n_comp, dtype=bool)
    bf = topo.order[topo.start[:-1][boundary]] // 3
    comp_has_boundary[comp[bf]] = True
    for c in np.flatnonzero(~comp_has_boundary):
        faces = np.flatnonzero(comp == c)
        verts = np.unique(F[faces])
        if len(faces) < 2:
            continue
        path = _far_path(graph_all, verts)
        if len(path) >= 2:
            seam[find(np.stack([path[:-1], path[1:]], axis=1))] = True
            info["opening_cuts"] += 1

    # 2. cut where it stretches, island by island, until each is under the target
    st = flatten_islands(V, F, topo.E[seam], uopt)
    active = _over_target(V, F, st, opt.target_distortion)
    info["islands_over_target"] = len(active)
    for faces, _dist in sorted(active, key=lambda a: -len(a[0])):
        if budget.exhausted:
            info["stopped_at_work_budget"] = True
            break
        sub = _Sub(V, F, faces, topo, seam, cost)
        info["relief_cuts"] += sub.relieve(opt, uopt, budget)
        seam[sub.global_edges[sub.seam]] = True

    # 3. merge neighbouring islands across creases while the union still flattens well
    if opt.merge:
        info["merges"] = _merge_across_creases(V, F, topo, seam, crease, cost, opt, uopt, budget)
    info["seconds"] = time.perf_counter() - t0
    return topo.E[seam], info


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

    def __init__(self, V, F, faces, topo, seam, cost):
        self.faces = faces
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

    def flatten(self, uopt):
        """(distortion, per-face distortion, FlatIslands) of the island cut along its seams."""
        st = flatten_islands(self.V, self.F, self.topo.E[self.seam], uopt)
        d, w, island = _face_distortion(self.V, self.F, st)
        total = float((d * w).sum() / w.sum()) if w.sum() > 0 else 0.0
        return total, d, st

    def relieve(self, opt, uopt, budget=None) -> int:
        """Add relief cuts until under target; returns how many cuts were made.

        Each round flattens once and then cuts from up to ``cuts_per_round`` worst-stretched
        vertices that lie apart from each other (a cut changes the stretch near it, so
        vertices close to one just cut wait for the next round)."""
        dist, d, st = self.flatten(uopt)
        best, misses, cuts = dist, 0, 0
        area = face_geometry(self.V, self.F).area
        radius = opt.cut_spacing * np.sqrt(area.sum())
        # big islands take several cuts per flattening: a flattening is what costs
        per_round = max(opt.cuts_per_round, len(self.F) // opt.faces_per_cut)
        budget = budget or _Budget(float("inf"))
        while cuts < opt.max_cuts and not budget.exhausted:
            if dist <= opt.target_distortion or misses >= opt.patience:
                break
            made = 0
            taken = np.zeros(len(self.V), dtype=bool)
            for _ in range(per_round):
                path, worst = _relief_path(self.V, self.F, d, self.topo, self.seam, self.cost, taken)
                if path is None or len(path) == 0:
                    break
                self.seam[path] = True
                made += 1
                # keep the next cut of this round away from this one
                near = dijkstra(self._graph(), indices=worst, limit=radius)
                taken |= np.isfinite(near)
            if not made:
                break
            cuts += made
            budget.spend(len(self.F))
            dist, d, st = self.flatten(uopt)
            if dist < best * (1 - opt.min_gain):
                best, misses = dist, 0
            else:
                misses += 1
        return cuts

    def _graph(self):
        E = self.topo.E
        return weighted_graph(len(self.V), E[:, 0], E[:, 1], np.linalg.norm(self.V[E[:, 0]] - self.V[E[:, 1]], axis=1) + 1e-12)


def _face_distortion(V, F, st):
    """Per-face |s1^2 - s2^2| (0 where not measured), weights (3D area), island labels."""
    m = len(F)
    uv = st.corner_uv(m)
    island = st.island_of_face(m)
    geo = face_geometry(V, F)
    norm = normalised_jacobians(geo, np.nan_to_num(uv), island, len(st.pieces))
    d = np.where(norm.measured, np.abs(norm.s1**2 - norm.s2**2), 0.0)
    w = np.where(norm.measured, geo.area, 0.0)
    return d, w, island


def _relief_path(V, F, d, topo, seam, cost, taken=None):
    """(edge ids, start vertex) of the cheapest path from the worst-stretched interior vertex
    (not ``taken``) to the boundary; (None, None) if there is no such vertex."""
    n = len(V)
    area = face_geometry(V, F).area
    score = np.bincount(F.reshape(-1), weights=np.repeat(d * area, 3), minlength=n)
    inner = ~seam & (topo.face_count == 2)
    on_boundary = np.zeros(n, dtype=bool)
    on_boundary[topo.E[~inner].reshape(-1)] = True
    candidates = ~on_boundary if taken is None else ~on_boundary & ~taken
    if not candidates.any() or not on_boundary.any():
        return None, None
    worst = int(np.argmax(np.where(candidates, score, -1.0)))
    ie = np.flatnonzero(inner)
    G = weighted_graph(n, topo.E[ie, 0], topo.E[ie, 1], cost[ie])
    dist, pred = dijkstra(G, indices=worst, return_predecessors=True)
    targets = np.flatnonzero(on_boundary & np.isfinite(dist))
    if len(targets) == 0:
        return None, None
    t = int(targets[np.argmin(dist[targets])])
    path = [t]
    while path[-1] != worst and pred[path[-1]] >= 0:
        path.append(int(pred[path[-1]]))
    p = np.array(path, dtype=np.int64)
    return edge_lookup(topo.E, n)(np.stack([p[:-1], p[1:]], axis=1)), worst


def _merge_across_creases(V, F, topo, seam, crease, cost, opt, uopt, budget) -> int:
    """Greedily glue neighbouring islands back together along the creases between them, longest
    shared crease first, keeping a merge only if the union flattens under the target with no
    flipped face and no self-overlap. Updates ``seam``; returns the number of merges."""
    from .unwrap import _overlapping_pieces

    m = len(F)
    st = flatten_islands(V, F, topo.E[seam], uopt)
    island = st.island_of_face(m)
    two, c1, c2 = topo.manifold_pairs()
    i1, i2 = island[c1 // 3], island[c2 // 3]
    cand = crease[two] & seam[two] & (i1 != i2) & (i1 >= 0) & (i2 >= 0)
    if not cand.any():
        return 0
    e = two[cand]
    a, b = np.minimum(i1[cand], i2[cand]), np.maximum(i1[cand], i2[cand])
    length = np.linalg.norm(V[topo.E[e, 0]] - V[topo.E[e, 1]], axis=1)
    pair_key = a * (len(st.pieces) + 1) + b
    keys, inv = np.unique(pair_key, return_inverse=True)
    shared = np.bincount(inv, weights=length)
    parent = list(range(len(st.pieces)))

    def root(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    faces_of = {i: x[0] for i, x in enumerate(st.pieces)}
    merges = 0
    for k in np.argsort(-shared):
        if budget.exhausted:
            break
        ia, ib = root(int(keys[k] // (len(st.pieces) + 1))), root(int(keys[k] % (len(st.pieces) + 1)))
        if ia == ib:
            continue
        faces = np.concatenate([faces_of[ia], faces_of[ib]])
        if len(faces) > opt.merge_max_faces:
            continue
        glue = e[(inv == k)]
        trial = seam.copy()
        trial[glue] = False
        sub = _Sub(V, F, faces, topo, trial, cost)
        budget.spend(len(faces))
        dist, _, sst = sub.flatten(uopt)
        if dist > opt.target_distortion or any(x[4] for x in sst.pieces) or len(sst.pieces) != 1:
            continue
        uvc = sst.corner_uv(len(sub.F))
        if _overlapping_pieces(uvc, [(np.arange(len(sub.F)),)], 1024):
            continue
        seam[glue] = False
        parent[ib] = ia
        faces_of[ia] = faces
        merges += 1
    return merges


def _dihedral(V, F, topo) -> np.ndarray:
    """(k,) angle in radians between the normals of an edge's two faces (0 = flat); 0 elsewhere."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    out = np.zeros(topo.n_edges)
    two, c1, c2 = topo.manifold_pairs()
    out[two] = np.arccos(np.clip((n[c1 // 3] * n[c2 // 3]).sum(axis=1), -1.0, 1.0))
    return out


def _far_path(graph, verts):
    """Cheapest path between two far-apart vertices of one component (double sweep)."""
    d0 = dijkstra(graph, indices=int(verts[0]))
    a = int(verts[np.argmax(np.where(np.isfinite(d0[verts]), d0[verts], -1))])
    da, pred = dijkstra(graph, indices=a, return_predecessors=True)
    b = int(verts[np.argmax(np.where(np.isfinite(da[verts]), da[verts], -1))])
    path = [b]
    while path[-1] != a and pred[path[-1]] >= 0:
        path.append(int(pred[path[-1]]))
    return np.array(path[::-1], dtype=np.int64)


def _over_target(V, F, st, target):
    """[(faces, distortion)] for flattened islands whose distortion exceeds the target."""
    d, w, island = _face_distortion(V, F, st)
    num = np.bincount(island, weights=d * w, minlength=len(st.pieces))
    den = np.bincount(island, weights=w, minlength=len(st.pieces))
    out = []
    for i, (faces, *_rest) in enumerate(st.pieces):
        if den[i] > 0 and num[i] / den[i] > target and len(faces) > 2:
            out.append((faces, float(num[i] / den[i])))
    return out
