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
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from .decimate import decimate_to
from .metrics import face_geometry, normalised_jacobians
from .tolerances import TOL
from .ties import exact_sum_costs, tie_key
from .topology import (
    _components,
    edge_lengths,
    edge_lookup,
    edge_topology,
    face_components,
    face_links,
    shortest_edge_paths,
    weighted_graph,
)
from .unwrap import UnwrapOptions, _signed_areas, flatten_islands


@dataclass
class GeometricOptions:
    target_distortion: float = 0.04  # per island, area-weighted |s1^2 - s2^2| to reach
    max_cuts: int = 96  # cuts added per island at most
    cuts_per_round: int = 3  # cuts made between two flattenings, from vertices apart
    cut_spacing: float = 0.15  # ... at least this x sqrt(island area) apart
    faces_per_cut: int = 4000  # islands bigger than cuts_per_round x this take more per round
    cuts_per_round_growth: int = 16  # ... and so do islands with k x this cuts made (k per round)
    # ... and an island far over the target this many more per decade it is over: the first
    # cuts relieve the most, and fewer flattenings get there (measured on 146 corpus meshes of
    # 250-4,000 faces, 2 against 0: median time 0.93 -> 0.83 s, distortion 0.0201 -> 0.0194,
    # islands 21.5 either way; 4 gave the same per-mesh time ratio, 0.82, on the 73 tuned on,
    # and took the test's icosphere from 2 islands to 4)
    cuts_per_decade: float = 2.0
    # an island whose search layout overlaps itself once it has this many relief cuts is split
    # in two, not cut further (None: never); islands under split_min_faces are not split.
    # With the ARAP search, on 73 held-out corpus meshes run interleaved with None: mean
    # distortion 0.0237 -> 0.0213, islands +1.3%, but Table 1's median time 1.01 -> 1.18 s;
    # with the LSCM search it wins back part of what LSCM loses (mean 0.0320 -> 0.0282 on the
    # same 73 at 16, 0.0250 at 8) at no cost in time; 8 against 16 on both sets of 73: mean
    # 0.0282 -> 0.0250 and 0.0263 -> 0.0240, islands +1% (4: median worse, 0.0193 -> 0.0209)
    split_overlapping_after: int | None = 8
    split_min_faces: int = 40
    noise_islands: int = 200  # creases making more islands than components + max(this,
    noise_island_share: float = 0.02  # this x faces) are noise, not design: ignored; so are
    noise_slit_share: float = 0.75  # creases of which more than this share end in mid-surface
    noise_straightness: float = 0.8  # ... and whose runs turn more (median cosine below this)
    crease_weight: float = 0.1  # cost factor of a cut along a 180-degree crease (flat = 1)
    concave_weight: float = 0.6  # extra factor for concave edges
    # texel stretch in the search: each face's distortion is charged this much more per unit of
    # |ln r| (r its UV/3D area ratio relative to its island's, metrics.texel_stretch; near 1 it
    # is the scorer's area distortion less 1), so islands whose area stretches are over the target
    # too, cuts start where area stretches most, and no union is glued where it would stretch
    # (0: the paper's |s1^2 - s2^2| alone). Measured on 60 corpus meshes of at most 8,000
    # faces (a fixed rule: evenly spaced ranks of size), with the ARAP final map, medians of
    # per-mesh ratios to xatlas (docs/predict.md, 2026-12-25), weight 0 / 0.1 / 0.2 / 0.3:
    # islands x0.332 / 0.337 / 0.339 / 0.345, distortion x0.405 / 0.328 / 0.298 / 0.299,
    # meshes > 5% off 2x in texel density 6.7% / 1.7% / 1.7% / 5.0%, worst island's area
    # distortion <= 1.25 on 71.7% / 88.3% / 95.0% / 88.3% (xatlas: 0%, 78.3%)
    area_weight: float = 0.2
    min_gain: float = 0.02  # a cut "helps" when it lowers its island's distortion by this share
    patience: int = 4  # stop cutting an island after this many cuts in a row that didn't help
    # flattening used to rank cuts: "lscm", or "arap" (LSCM, then search_arap_iterations of
    # ARAP: sees area stretch). Table 1, lscm (with the splits below) against arap (without):
    # time ratio to xatlas 8.6x -> 7.1x, distortion ratio 0.386 -> 0.423 (docs/predict.md)
    search_method: str = "lscm"
    search_arap_iterations: int = 5  # ARAP iterations while searching, when search_method is arap
    # ... but meshes of at most this many faces are searched with arap whatever search_method
    # says: ARAP's extra cost is per face, a fraction of a second on them, and where LSCM's
    # ranking lost most (thin props: a sword 0.011 -> 0.061) they are small (0: never)
    search_arap_below: int = 1000
    # ... of which those of more than this many faces are first relieved by the LSCM ranking,
    # the cheaper, then by ARAP's, for the islands it still finds over the target (0: ARAP
    # from the start). Measured on the 46 corpus meshes of 501-1,000 faces, interleaved with
    # ARAP from the start: time -7% (sum), distortion median 0.0190 -> 0.0183, mean 0.0195 ->
    # 0.0181, islands 28 -> 26.5; on the 62 of at most 500 it saved no time and moved the
    # distortion both ways (a sword 0.013 -> 0.060), so they are searched with ARAP throughout
    search_lscm_first_above: int = 500
    merge: bool = True  # glue neighbouring islands back along creases where that stays flat
    merge_max_faces: int = 20000  # don't try merges making islands bigger than this
    # after unwrap: glue neighbouring islands back where the union lies flat (merge_islands),
    # trying at most this many flattenings of every face (plus work_faces), a union being at
    # most this much (share) more distorted than its parts were in unwrap's layout
    final_merge: bool = True
    final_merge_work: float = 2.0
    final_merge_slack: float = 0.25
    # rounds of merging at most: the last ones try a pair or two each (measured on zenith: 29
    # rounds for 39 merges, 37 of them in the first 10)
    final_merge_rounds: int = 10
    # a union is tried with the bigger island kept as it lies and the smaller laid out against
    # it (attach_island: a solve of the smaller only), not both flattened again; the islands so
    # grown are flattened whole once more at the end, kept so where that is flip-free, not
    # overlapping and no more distorted. On the whole corpus against flattening every union
    # whole: islands 17,572 -> 16,983, median distortion 0.0197 -> 0.0193, time the same (sum
    # 124.4 -> 123.9 s); on the 10 meshes over 20k faces x0.96 time (False: flattened whole)
    merge_attach: bool = True
    # at most this many islands, if it can be done: merging goes on past the slack (x2, x5, then
    # any union that lies flat, one piece with no flip and no overlap) until there are no more
    max_islands: int | None = None
    # Work budget for cutting and merging, counted in faces flattened (deterministic, unlike a
    # clock; ~100k faces flatten per second here): this, plus ...
    work_faces: int = 100_000
    work_per_face: float = 4.0  # ... this many flattenings of every face (valid whenever it stops)
    crease_angle: float = 89.0  # edges bent more than this (degrees) are cut from the start
    # Meshes with more faces than proxy_above are searched on a proxy: the mesh decimated to
    # proxy_faces (quadric edge collapse keeping vertices where they are, the topology and the
    # boundary), whose seams are then traced back onto the mesh along its cheapest edge paths.
    # The search flattens the mesh hundreds of times; on a proxy that costs a fraction.
    proxy_above: int = 12000
    proxy_faces: int = 6000
    # Meshes with more faces than parts_above that are made of several parts (connected
    # components) are predicted part by part: whole parts, in the order of their first face,
    # lumped into chunks of at least parts_faces faces, each chunk searched, unwrapped and
    # merged on its own with its share of the budgets (and of proxy_faces), then all islands
    # packed together. Parts share no island, so little is lost, and the chunks run in parallel
    # (PredictOptions.workers); the result doesn't depend on how many run at once. Small
    # meshes too: on 73 corpus meshes of 250-4,000 faces with two CPUs, chunks of 300 faces
    # took 11% less time than 4,000/2,500 (12 meshes changed, medians the same). A mesh too
    # small for two chunks of parts_faces (at most twice that) is cut in chunks of half as many:
    # on the 24 corpus meshes of 301-600 faces that then went in chunks, time -7%, every
    # layout's scores the same (at 150 for every mesh, those over 1,000 faces took 9-15% longer)
    parts_above: int = 300
    parts_faces: int = 300
    # ... and in at most this many chunks (0: any number), of a 32nd of its faces then: a scene
    # of hundreds of parts in chunks of 300 (scene_179f5b 148, the dutch ship 119) took 12-16%
    # longer and came out more distorted (0.037 against 0.040, 0.027 against 0.031) than in 32.
    # Meshes of up to 32 x parts_faces faces are never affected (docs/predict.md, session 29)
    parts_max_chunks: int = 32
    # parts of at least copies_min_faces faces that are copies of an earlier part (moved, turned,
    # mirrored or scaled; seamcrafter.copies) are not searched: they get that part's seams and
    # islands, so copies look alike in the texture. Only for meshes predicted in parts. Below
    # 20 faces a part costs little to search, and a ship's hundreds of rigging bits cost about
    # as much to match as they save (the dutch ship: at 1, 0.68 s of matching copies 38% of its
    # faces; at 20, 0.23 s copies 30%)
    copies: bool = True
    copies_min_faces: int = 20
    parts_budget: float = 2.0  # a chunk's work budgets: this x its share of the mesh's
    # islands of at most this many faces still over the target once the proxy's seams are
    # traced back get relief cuts on the mesh itself (0: none)
    proxy_relief_faces: int = 500
    # islands of more than this many faces once the proxy's seams are traced back are split in
    # halves (split_giant_islands) until none is: libigl's LSCM grows as ~n^1.65 (164k faces
    # 8.9 s), and a mesh of 1.3 M faces in four islands did not finish in 15 minutes. At 100k,
    # a 200k-face bumpy sphere (one island there) went 18 islands at 0.008 -> 10 at 0.036 in
    # the same time: below this, one more solve costs less than what the split loses (0: never)
    max_island_faces: int = 250_000
    # islands whose conformal map's area scale spans more than this many decades (1st to 99th
    # percentile: a limb on one island with a torso) are split where it crosses mid-range,
    # up to this many rounds; regions under max(min_faces, min_share x island) aren't split off
    collapse_range: float = 3.0
    collapse_split_rounds: int = 8
    collapse_min_faces: int = 20
    collapse_min_share: float = 0.005
    # a split stays only if it lowers distortion -- unless the scale spans more than this many
    # decades: the map is then numerically broken (areas of 1e-20 fold), whatever it measures
    collapse_force_range: float = 6.0
    collapse_smoothing: int = 4  # majority passes smoothing the line along which islands split


# distortion charged to a face flipped in a search flattening: well above any target
FLIP_DISTORTION = 1.0
# ... and to a face whose area shrinks below this share of its island's mean (area-normalised)
COLLAPSE_DET = 0.01


def surface_normals(V: np.ndarray, F: np.ndarray, topo, rounds: int = 4) -> np.ndarray:
    """(m, 3) unit normal of each face as the surface's bend is read from it: a needle face
    (``TOL.face_needle_rel``: no width to see, a zero-area sliver at a T-junction above all)
    takes the normal of the face across its longest edge, if that edge has two faces (a chain
    of needles, up to ``rounds`` deep); otherwise its own.

    A needle's own normal is noise or, exact, a bend no one can see: a sliver (a, b, m) with m
    on the edge ab of a smooth sphere read as three creases, and 100 such slivers took a
    5,120-face sphere from 3 islands to 42. Borrowed from across ab, the angles on its other
    two edges are the bend between the faces on either side of it."""
    p0, p1, p2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    dbl = np.linalg.norm(n, axis=1)
    n /= np.maximum(dbl, 1e-300)[:, None]
    sq = np.stack([((p1 - p0) ** 2).sum(1), ((p2 - p1) ** 2).sum(1), ((p0 - p2) ** 2).sum(1)], axis=1)
    needle = ~(dbl > TOL.face_needle_rel * sq.max(axis=1))
    if not needle.any():
        return n
    # the face across each needle's longest edge (corner k owns the edge k -> k + 1)
    faces = np.flatnonzero(needle)
    e = topo.EMAP[faces, np.argmax(sq[faces], axis=1)]
    two = topo.face_count[e] == 2
    faces, e = faces[two], e[two]
    c = topo.order[topo.start[e]]
    other = np.where(c // 3 == faces, topo.order[topo.start[e] + 1] // 3, c // 3)
    known = ~needle
    for _ in range(rounds):
        ready = known[other] & ~known[faces]
        if not ready.any():
            break
        n[faces[ready]] = n[other[ready]]
        known[faces[ready]] = True
    return n


def edge_costs(V: np.ndarray, F: np.ndarray, topo, opt: GeometricOptions | None = None) -> np.ndarray:
    """(k,) cut cost per edge: length x visibility weight (creases and concave edges cheap)."""
    opt = opt or GeometricOptions()
    E = topo.E
    length = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
    n = surface_normals(V, F, topo)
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
    # on a grid of one power of two: every path's cost is an exact sum, so two paths the
    # geometry makes equally cheap (a mirrored part's) tie exactly, whatever the last bits
    return exact_sum_costs(np.maximum(length * weight, 1e-12 * max(float(length.max()), 1e-300)))


def search_proxy(V: np.ndarray, F: np.ndarray, opt: GeometricOptions):
    """The decimated proxy a big mesh is searched on (more than ``proxy_above`` faces): (keep
    (p,) indices into V, Fp (q, 3) faces over them) as :func:`seamcrafter.decimate.decimate_to` gives it, or
    None for a mesh searched as it is (small enough, or the decimation failed)."""
    if not wants_proxy(F, opt):
        return None
    return decimate_to(V, F, opt.proxy_faces)


def wants_proxy(F: np.ndarray, opt: GeometricOptions) -> bool:
    """Whether a mesh of faces F is searched on a proxy (more than ``proxy_above`` faces)."""
    return bool(opt.proxy_above and len(F) > opt.proxy_above and opt.proxy_faces < len(F))


def geometric_seams(V: np.ndarray, F: np.ndarray, options: GeometricOptions | None = None,
                    unwrap_options: UnwrapOptions | None = None, return_flat: bool = False,
                    initial_seams: np.ndarray | None = None, proxy="decimate", creases: np.ndarray | None = None):
    """Seam edges (k, 2) for a mesh, and a dict of what was done; with ``return_flat`` also the
    conformal (LSCM) FlatIslands of the seams, or None, for ``unwrap(..., reuse=)``.

    initial_seams (s, 2): start from these seams (a model's candidate) instead of the creases:
    the search then only adds relief cuts, glues islands back across the given seams where the
    union stays under the target, and splits collapsed islands ("refining" the candidate). The
    whole mesh is searched then, not a proxy.

    V (n, 3) float64, F (m, 3) int64. Big meshes (more than ``proxy_above`` faces) are searched
    on a decimated proxy (see GeometricOptions): :func:`search_proxy`'s, or ``proxy`` when given
    as (keep, Fp) (the proxy of a bigger mesh this one is a part of); None: no proxy.
    creases (n,) bool: the vertices on design creases of the mesh searched (the proxy, if any),
    as :func:`search_creases` judged them on a bigger mesh this one is a part of; the search's
    creases are then the sharp edges between them, with no noise rule of its own.
    """
    opt = options or GeometricOptions()
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if initial_seams is not None:
        edges, info, flat = _search(V, F, opt, unwrap_options, initial_seams)
        return (edges, info, flat) if return_flat else (edges, info)
    if isinstance(proxy, str):
        proxy = search_proxy(V, F, opt)
    if proxy is not None:
        t0 = time.perf_counter()
        keep, Fp = proxy
        topo = edge_topology(F)
        # a proxy's layout folds where the decimated shape does, not where the mesh's will:
        # islands are not split for it (measured: scifihelmet 7.9 -> 10.8 s, the tea set 11.5
        # -> 13.1 s, more cuts traced back and more for unwrap to repair)
        popt = replace(opt, split_overlapping_after=None, search_method=search_flattening(opt, len(F)),
                       search_arap_below=0)  # the whole mesh's size decides
        if creases is None:
            on_crease, _ = _crease_vertices(V, F, topo, opt)
            edges_p, info, _ = _search(V[keep], Fp, popt, unwrap_options, crease_vertices=on_crease[keep])
        else:
            edges_p, info, _ = _search(V[keep], Fp, popt, unwrap_options, crease_vertices=creases[keep], judged=True)
        cost = edge_costs(V, F, topo, opt)
        edges = trace_edges(V, F, topo, keep[edges_p], cost)
        seam = np.zeros(topo.n_edges, dtype=bool)
        seam[edge_lookup(topo.E, len(V))(edges)] = True
        if opt.max_island_faces:
            info["giant_splits"] = split_giant_islands(V, F, topo, seam, opt.max_island_faces)
        info["collapse_splits"], flat = split_collapsed(V, F, topo, seam, opt)
        info["rings_opened"], flat = open_rings(V, F, topo, seam, cost, flat, opt)
        # small islands the proxy misjudged (a beam decimated to a few faces) are cheap to
        # relieve on the mesh itself: one batched flattening per round for all of them
        small = [f for f, _d in _over_target(V, F, flat, opt.target_distortion, opt.area_weight) if len(f) <= opt.proxy_relief_faces]
        if small and opt.proxy_relief_faces:
            uopt = unwrap_options or UnwrapOptions(method=popt.search_method, arap_iterations=opt.search_arap_iterations,
                                                   fallbacks=False)
            budget = _Budget(opt.work_per_face * sum(len(f) for f in small))
            info["mesh_relief_cuts"], splits = _relieve(V, F, topo, seam, cost, small, opt, uopt, budget)
            info["mesh_relief_splits"] = splits
            flat = None  # the final unwrap flattens the seams as they now are
        edges = topo.E[seam]
        info["proxy_faces"] = int(len(Fp))
        info["seconds"] = time.perf_counter() - t0
        return (edges, info, flat) if return_flat else (edges, info)
    edges, info, flat = _search(V, F, opt, unwrap_options, crease_vertices=creases, judged=creases is not None)
    return (edges, info, flat) if return_flat else (edges, info)


def search_creases(V: np.ndarray, F: np.ndarray, opt: GeometricOptions, proxy=None, on_mesh=None):
    """The vertices (n,) bool on the design creases the search of this mesh starts from, as
    :func:`geometric_seams` judges them (the noise rule included) -- on ``proxy`` (keep, Fp),
    when given, among the edges whose ends lie on a crease of the mesh itself -- and the number
    of crease edges the noise rule dropped. For a mesh searched in parts (``creases=``): the
    rule judges the whole surface, as it was tuned to. on_mesh: :func:`mesh_creases` of the
    mesh, when the caller has it (it needs no proxy: predict judges it while decimating)."""
    on, noise = mesh_creases(V, F, opt) if on_mesh is None else on_mesh
    if proxy is None:
        return on, noise
    keep, Fp = proxy
    tp = edge_topology(Fp)
    on_p, noise = _crease_vertices(V[keep], Fp, tp, opt, allowed=on[keep][tp.E].all(axis=1))
    on = np.zeros(len(V), dtype=bool)
    on[keep[on_p]] = True
    return on, noise


def mesh_creases(V: np.ndarray, F: np.ndarray, opt: GeometricOptions):
    """The first half of :func:`search_creases`, on the mesh itself: (on (n,) bool, noise)."""
    return _crease_vertices(V, F, edge_topology(F), opt)


def _crease_vertices(V, F, topo, opt: GeometricOptions, allowed=None):
    """(n,) bool the vertices on a design crease (:func:`design_creases`, noise rule included),
    and the number of crease edges the rule dropped."""
    links = face_links(V, F, topo)
    n_comp, _ = face_components(len(F), links, np.ones(topo.n_edges, dtype=bool))
    crease, noise = design_creases(V, F, topo, links, opt, n_comp, allowed)
    on = np.zeros(len(V), dtype=bool)
    on[topo.E[crease].reshape(-1)] = True
    return on, noise


def random_seams(V: np.ndarray, F: np.ndarray, n_edges: int, seed: int = 0,
                 options: GeometricOptions | None = None) -> np.ndarray:
    """Seam edges (k, 2), k >= min(n_edges, what paths can reach): random vertex pairs joined by
    their cheapest edge paths (the generator's cut costs), a few pairs at a time. A random start
    for the search (``geometric_seams(..., initial_seams=)``), and the control that tells what a
    model's seams add over chance."""
    opt = options or GeometricOptions()
    rng = np.random.default_rng(seed)
    topo = edge_topology(F)
    cost = edge_costs(V, F, topo, opt)
    edges = np.zeros((0, 2), dtype=np.int64)
    for _ in range(64):
        pairs = rng.integers(0, len(V), size=(4, 2))
        new = np.sort(shortest_edge_paths(V, topo.E, cost, pairs), axis=1)
        edges = np.unique(np.concatenate([edges, new]), axis=0)
        if len(edges) >= n_edges:
            break
    return edges


def trace_edges(V: np.ndarray, F: np.ndarray, topo, pairs: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """Edges (k, 2) of the cheapest edge paths joining each vertex pair (p, 2) on the mesh;
    cost (e,) per edge of ``topo`` (:func:`seamcrafter.topology.shortest_edge_paths`)."""
    return shortest_edge_paths(V, topo.E, cost, pairs)


def split_giant_islands(V, F, topo, seam, max_faces: int) -> int:
    """Split every island of more than ``max_faces`` faces in two halves, again until none is;
    updates ``seam`` (k,) bool in place and returns the number of splits.

    An island's halves are the faces nearer (graph distance over face centroids) to one or the
    other of two faces far apart -- one farthest from an arbitrary face, the other farthest from
    it -- at the median of the difference, so each has half the faces; the edges between them
    become seams. It is for meshes of hundreds of thousands of faces, whose flattening costs
    grow faster than their size, not for where seams look best. V (n, 3), F (m, 3)."""
    m = len(F)
    if not max_faces or m <= max_faces:
        return 0
    links = face_links(V, F, topo)
    fa, fb = links.a // 3, links.b // 3
    cen = V[F].mean(axis=1)
    w = np.linalg.norm(cen[fa] - cen[fb], axis=1)
    w = w + 1e-12 * (float(w.mean()) if len(w) else 0.0)  # no zero weights, whatever the units
    splits = 0
    while True:
        joined = ~seam
        n, comp = face_components(m, links, joined)
        big = np.flatnonzero(np.bincount(comp, minlength=n) > max_faces)
        if len(big) == 0:
            return splits
        inner = joined[links.edge] & (comp[fa] == comp[fb])
        for c in big.tolist():
            faces = np.flatnonzero(comp == c)
            local = np.full(m, -1, dtype=np.int64)
            local[faces] = np.arange(len(faces))
            sel = inner & (comp[fa] == c)
            a, b = local[fa[sel]], local[fb[sel]]
            G = weighted_graph(len(faces), a, b, w[sel])
            d0 = dijkstra(G, indices=0)
            d1 = dijkstra(G, indices=int(np.argmax(d0)))  # (an island is connected: all finite)
            d2 = dijkstra(G, indices=int(np.argmax(d1)))
            t = d1 - d2
            side = t > np.median(t)
            seam[links.edge[sel][side[a] != side[b]]] = True
            splits += 1


def split_collapsed(V, F, topo, seam, opt: GeometricOptions) -> int:
    """Split islands whose conformal (LSCM) map scales one region far below another.

    A conformal map's scale decays exponentially along a protrusion (a limb, a finger): on one
    island for a whole body it spans many decades and the shrunken end folds. Cuts don't fix
    that; an island of its own for the shrunken region does, and the natural place to split is
    an iso-line of the scale. Per round, every island whose face area scales (UV / 3D) span more
    than ``collapse_range`` decades between their 1st and 99th percentiles is split where the
    scale crosses the middle of that range (regions under ``collapse_min_share`` of the island
    stay with their surroundings). A split is undone when its parts don't flatten with less
    distortion than the island, unless the range exceeded ``collapse_force_range`` decades.
    Updates ``seam`` (k,) in place; returns (number of splits, the conformal FlatIslands of the
    final seams, or None) -- the final unwrap can reuse the latter's islands.
    """
    uopt = UnwrapOptions(method="lscm", fallbacks=False)
    m = len(F)
    two, c1, c2 = topo.manifold_pairs()
    f1, f2 = c1 // 3, c2 // 3
    area = face_geometry(V, F).area
    splits = 0
    pending = []  # (cut edge ids, faces, distortion before) of the last round's splits
    find = edge_lookup(topo.E, len(V))
    st = None
    # faces of islands whose split was undone: the same split would be found again (and undone
    # again) every round after
    kept_whole = np.zeros(m, dtype=bool)
    for _round in range(opt.collapse_split_rounds + 1):
        # islands no split touched keep their layout from the round before
        st = flatten_islands(V, F, topo.E[seam], uopt, reuse=st, topo=topo)
        # keep the cuts that made closed islands and handles disks: no need to find them again
        seam[find(st.extra)] = True
        uv = st.corner_uv(m)
        island = st.island_of_face(m)
        s = np.nan_to_num(_signed_areas(uv.reshape(-1, 2), np.arange(3 * m).reshape(-1, 3)))
        sign = np.sign(np.bincount(island[island >= 0], weights=s[island >= 0], minlength=len(st.pieces)))
        s = s * np.append(sign, 0.0)[island]
        # a split stays only if its parts flatten with less distortion (folds counted as 1)
        # than the island did: else the cut is undone and the island kept whole
        d = _plain_distortion(V, F, st) + (s <= 0)
        undone = False
        for edges, faces, before, extreme in pending:
            if not extreme and _weighted(d, area, faces) >= (1.0 - opt.min_gain) * before:
                seam[edges] = False
                splits -= 1
                undone = True
                kept_whole[faces] = True
        pending = []
        if undone:
            if _round == opt.collapse_split_rounds:
                st = None  # no flattening of the seams as they end up
            continue  # flattened again next round with the cuts undone
        if _round == opt.collapse_split_rounds:
            break
        with np.errstate(divide="ignore", invalid="ignore"):
            logscale = np.log10(np.maximum(s, 1e-300) / np.maximum(area, 1e-300))
        high = np.zeros(m, dtype=bool)
        split = np.zeros(m, dtype=bool)
        extreme = np.zeros(len(st.pieces), dtype=bool)
        for i, (faces, *_rest) in enumerate(st.pieces):
            if len(faces) < opt.collapse_min_faces or kept_whole[faces].all():
                continue
            ok = area[faces] > 0
            lo, hi = np.percentile(logscale[faces][ok], [1, 99]) if ok.sum() > 10 else (0.0, 0.0)
            if hi - lo <= opt.collapse_range:
                continue
            high[faces] = logscale[faces] > (lo + hi) / 2
            split[faces] = True
            extreme[i] = hi - lo > opt.collapse_force_range
        if not split.any():
            break
        inside = (island[f1] == island[f2]) & split[f1] & ~seam[two]
        # smooth the iso-line (majority of each face and its neighbours, a few passes): a
        # staircase boundary makes slivers that fold and islands that overlap themselves
        a_in, b_in = f1[inside], f2[inside]
        for _pass in range(opt.collapse_smoothing):
            vote = np.where(high, 1.0, -1.0)
            total = vote.copy()
            np.add.at(total, a_in, vote[b_in])
            np.add.at(total, b_in, vote[a_in])
            high = np.where(split, total > 0, high)
        # regions too small to be an island of their own join their surroundings
        for _pass in range(2):
            same = inside & (high[f1] == high[f2])
            _, region = _components(m, f1[same], f2[same])
            size = np.bincount(region)
            isl_size = np.bincount(island[island >= 0], minlength=len(st.pieces))
            small = split & (size[region] < np.maximum(opt.collapse_min_faces,
                                                       opt.collapse_min_share * isl_size[np.maximum(island, 0)]))
            high = np.where(small, ~high, high)
        cut = inside & (high[f1] != high[f2])
        if not cut.any():
            break
        for i in np.unique(island[f1[cut]]):
            mine = cut & (island[f1] == i)
            faces = st.pieces[int(i)][0]
            pending.append((two[mine], faces, _weighted(d, area, faces), bool(extreme[int(i)])))
            seam[two[mine]] = True
            splits += 1
    return splits, st


def open_rings(V, F, topo, seam, cost, st, opt: GeometricOptions, rounds: int = 8):
    """Cut open the islands of a conformal flattening that are rings -- two or more boundary
    loops, as a limb segment the scale splits cut off on both sides -- and over the target,
    along the cheapest path joining two of their loops (:func:`_loop_joining_paths`), until
    none is left (at most ``rounds`` times). st: FlatIslands of ``seam`` (LSCM, no fallbacks)
    or None. Updates ``seam`` (k,) in place; returns (cuts made, FlatIslands of the final seams).
    """
    from types import SimpleNamespace

    uopt = UnwrapOptions(method="lscm", fallbacks=False)
    find = edge_lookup(topo.E, len(V))
    whole = SimpleNamespace(F=F, find=find, cost=cost)  # the mesh as its own sub-mesh
    made = 0
    for _round in range(rounds):
        if st is None:
            st = flatten_islands(V, F, topo.E[seam], uopt, topo=topo)
            seam[find(st.extra)] = True
        d, w, island = _face_distortion(V, F, st, area_weight=opt.area_weight)
        if (island < 0).any():
            break
        P = len(st.pieces)
        num = np.bincount(island, weights=d * w, minlength=P)
        den = np.bincount(island, weights=w, minlength=P)
        over = (den > 0) & (num > opt.target_distortion * den)
        paths = _loop_joining_paths(whole, st, island, over) if over.any() else {}
        if not paths:
            break
        for ids in paths.values():
            seam[ids] = True
        made += len(paths)
        st = flatten_islands(V, F, topo.E[seam], uopt, reuse=st, topo=topo)
        seam[find(st.extra)] = True
    return made, st


def _plain_distortion(V, F, st):
    """(m,) the paper's per-face |s1^2 - s2^2| of a flattening (0 where not measured)."""
    m = len(F)
    geo = face_geometry(V, F)
    norm = normalised_jacobians(geo, np.nan_to_num(st.corner_uv(m)), st.island_of_face(m), len(st.pieces))
    return np.where(norm.measured, np.abs(norm.s1**2 - norm.s2**2), 0.0)


def _weighted(d, area, faces) -> float:
    w = area[faces]
    return float((d[faces] * w).sum() / w.sum()) if w.sum() > 0 else 0.0


def _search(V, F, opt: GeometricOptions, unwrap_options: UnwrapOptions | None, initial=None,
            crease_vertices=None, judged: bool = False):
    """geometric_seams on the mesh as given (no proxy); ``initial`` seam edges (s, 2) replace the
    creases as the starting cut and as the places merges may glue back. ``crease_vertices``
    (n,) bool: when searching a proxy, the vertices on a design crease of the original mesh."""
    # the search only needs to rank layouts: a few ARAP iterations are enough for that
    uopt = unwrap_options or UnwrapOptions(method=search_flattening(opt, len(F)),
                                           arap_iterations=opt.search_arap_iterations, fallbacks=False)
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
    # (on a proxy, decimation bends smooth surfaces into sharp-looking edges: only edges between
    # vertices on a crease of the original mesh count)
    allowed = None if crease_vertices is None else crease_vertices[topo.E].all(axis=1)
    crease, noise = design_creases(V, F, topo, links, opt, n_comp, allowed, judge=not judged)
    if noise:
        info["creases_ignored_as_noise"] = noise
    if initial is not None:
        ids = find(np.asarray(initial, dtype=np.int64).reshape(-1, 2))
        if (ids < 0).any():
            raise ValueError(f"{int((ids < 0).sum())} initial seam edges are not edges of the mesh")
        crease = np.zeros_like(crease)
        crease[ids] = True
        info["initial_seam_edges"] = int(crease.sum())
        info.pop("creases_ignored_as_noise", None)
    seam |= crease
    info["crease_edges"] = int(crease.sum()) if initial is None else 0

    # 1. open closed components along a cheap path between two far-apart vertices
    boundary = topo.face_count == 1
    comp_has_boundary = np.zeros(n_comp, dtype=bool)
    bf = topo.order[topo.start[:-1][boundary]] // 3
    comp_has_boundary[comp[bf]] = True
    # (a component the initial seams already cut is open: unwrap makes it a disk if need be)
    if initial is not None:
        comp_has_boundary[comp[seam[topo.EMAP].any(axis=1)]] = True
    closed = np.flatnonzero(~comp_has_boundary & (np.bincount(comp, minlength=n_comp) >= 2))
    for path in _far_paths(graph_all, F, comp, closed):
        if len(path) >= 2:
            seam[find(np.stack([path[:-1], path[1:]], axis=1))] = True
            info["opening_cuts"] += 1

    # 2. cut where it stretches, every island over the target at once, until each is under it
    # (an ARAP search of a mid-sized mesh ranks by LSCM first: search_lscm_first_above)
    passes = [uopt]
    if unwrap_options is None and lscm_first(opt, m):
        passes = [replace(uopt, method="lscm"), uopt]
    for k, u in enumerate(passes):
        st = flatten_islands(V, F, topo.E[seam], u, topo=topo)
        active = _over_target(V, F, st, opt.target_distortion, opt.area_weight)
        if k == 0:
            info["islands_over_target"] = len(active)
        if active:
            cuts, splits = _relieve(V, F, topo, seam, cost, [a[0] for a in active], opt, u, budget)
            info["relief_cuts"] += cuts
            info["relief_splits"] = info.get("relief_splits", 0) + splits
            info["stopped_at_work_budget"] = budget.exhausted

    # 3. merge neighbouring islands across creases while the union still flattens well
    if opt.merge:
        info["merges"] = _merge_across_creases(V, F, topo, seam, crease, cost, opt, uopt, budget)
    # 4. the final map is conformal: split islands where it would shrink a region to nothing
    info["collapse_splits"], flat = split_collapsed(V, F, topo, seam, opt)
    # 5. ... which, cutting a limb off on both sides, can leave rings: cut them open
    info["rings_opened"], flat = open_rings(V, F, topo, seam, cost, flat, opt)
    info["seconds"] = time.perf_counter() - t0
    return topo.E[seam], info, flat


def search_flattening(opt: GeometricOptions, faces: int) -> str:
    """The flattening the search ranks cuts by on a mesh of ``faces`` faces: "arap" at most
    ``search_arap_below`` faces, else ``search_method``."""
    return "arap" if faces <= opt.search_arap_below else opt.search_method


def lscm_first(opt: GeometricOptions, faces: int) -> bool:
    """Whether the search of a mesh of ``faces`` faces relieves by the LSCM ranking first, then
    by ARAP's (``search_lscm_first_above``)."""
    return search_flattening(opt, faces) == "arap" and 0 < opt.search_lscm_first_above < faces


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
    whose flip-free layout in ``st`` overlaps itself, split in two (``unwrap._split_faces``:
    between the two overlapping faces farthest apart on the surface, as unwrap's repair
    splits); the cut is made in ``sub.seam``."""
    from .unwrap import _bad_pieces, _split_faces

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


def _face_distortion(V, F, st, geo=None, area_weight: float = 0.0, angle_part: bool = False):
    """Per-face |s1^2 - s2^2| (0 where not measured) plus ``area_weight`` x its area
    distortion (:func:`_area_charge`), weights (3D area), island labels; with ``angle_part``
    also the per-face charge without the area term (from the same flattening's Jacobians).
    geo: face_geometry(V, F), if the caller has it."""
    m = len(F)
    uv = st.corner_uv(m)
    island = st.island_of_face(m)
    geo = face_geometry(V, F) if geo is None else geo
    norm = normalised_jacobians(geo, np.nan_to_num(uv), island, len(st.pieces))
    d0 = np.where(norm.measured, np.abs(norm.s1**2 - norm.s2**2), 0.0)
    d = d0 + area_weight * _area_charge(norm) if area_weight else d0
    # the search flattens without flip-free fallbacks; a flipped face counts as badly stretched
    # (|s1^2 - s2^2| doesn't see a flip), so relief cuts go where the layout folds.
    # So does a face shrunk to nothing: |s1^2 - s2^2| of a collapsed face is ~0, yet a
    # conformal map collapses protrusions (limbs, fingers) exponentially, and they fold next.
    # The charge grows with how far the face shrank (decades below COLLAPSE_DET; folds most):
    # a protrusion shrinks most at its tip, and a relief cut from the tip opens all of it.
    with np.errstate(divide="ignore", invalid="ignore"):
        decades = np.where(norm.det > 0, np.log10(COLLAPSE_DET / np.maximum(norm.det, 1e-300)), 10.0)
    collapsed = norm.measured & (norm.det < COLLAPSE_DET)
    charge = FLIP_DISTORTION + np.clip(decades, 0.0, 10.0)
    d = np.where(collapsed, charge, d)
    w = np.where(norm.measured, geo.area, 0.0)
    if angle_part:
        return d, w, island, np.where(collapsed, charge, d0)
    return d, w, island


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
    from .unwrap import _certainly_injective, _overlapping_pieces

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
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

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


def design_creases(V, F, topo, links, opt: GeometricOptions, n_components: int, allowed=None, judge: bool = True):
    """((k,) bool crease edges to cut from the start, number of crease edges ignored as noise).

    A crease is an edge bent more than ``opt.crease_angle``. Designed creases close into loops
    around parts; noise (a scanned or jittered mesh) makes scattered sharp edges that shatter
    the surface into many pieces or mostly end in the middle of a surface (slits: both faces of
    the edge lie in the same crease-bounded region). Either way they are all ignored.
    allowed (k,) bool: only these edges may be creases. judge False: no noise rule (the creases
    allowed were judged already).
    """
    m = len(F)
    crease = _dihedral(V, F, topo, links) > np.radians(opt.crease_angle)
    if allowed is not None:
        crease &= allowed
    if not judge:
        return crease, 0
    n_regions, region = face_components(m, links, ~crease)
    two, c1, c2 = topo.manifold_pairs()
    slit = np.zeros_like(crease)
    slit[two] = crease[two] & (region[c1 // 3] == region[c2 // 3])
    slit_share = float(slit.sum() / max(1, crease.sum()))
    many = n_regions > n_components + max(opt.noise_islands, opt.noise_island_share * m)
    slits = crease.sum() > opt.noise_islands and slit_share > opt.noise_slit_share
    # ... unless the slits run in straight lines: a rounded box's sharp runs that don't close
    # (a sofa's cushions, a plastic chair's rim) are design; noise zigzags (measured: median
    # continuation cosine 0.42-0.44 on jittered spheres, 0.97-1.0 on sofa_03 and the chair)
    if many or (slits and _straightness(V, topo.E[crease]) < opt.noise_straightness):
        return np.zeros_like(crease), int(crease.sum())
    return crease, 0


def _straightness(V, E) -> float:
    """Median cosine of the turn where a polyline of edges E (k, 2) goes on: at every vertex
    with exactly two of them, between one edge and the next (1 = straight on, 0 = a right
    angle); 0 when there is no such vertex."""
    ends = E.reshape(-1)
    deg = np.bincount(ends, minlength=len(V))
    o = np.argsort(ends, kind="stable")
    at, other = ends[o], E[:, ::-1].reshape(-1)[o]
    two = deg[at] == 2
    at, other = at[two], other[two]
    if len(at) == 0:
        return 0.0
    v, a, b = at[0::2], other[0::2], other[1::2]
    d1, d2 = V[a] - V[v], V[b] - V[v]
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = -(d1 * d2).sum(axis=1) / (np.linalg.norm(d1, axis=1) * np.linalg.norm(d2, axis=1))
    cos = cos[np.isfinite(cos)]
    return float(np.median(cos)) if len(cos) else 0.0


def _dihedral(V, F, topo, links=None) -> np.ndarray:
    """(k,) angle in radians between the normals of an edge's two faces (0 = flat). On a
    non-manifold edge, with ``links``: the sharpest angle between faces its links pair into a
    sheet (0 without them), so a sheet bent sharply there makes a crease as on a manifold edge
    (before, such edges never did: the cake's fans of double-sided cards, paired back onto
    themselves, stayed uncut and flattened at distortion 0.9-1.7)."""
    n = surface_normals(V, F, topo)
    out = np.zeros(topo.n_edges)
    two, c1, c2 = topo.manifold_pairs()
    out[two] = np.arccos(np.clip((n[c1 // 3] * n[c2 // 3]).sum(axis=1), -1.0, 1.0))
    if links is not None and (topo.face_count > 2).any():
        nm = topo.face_count[links.edge] > 2
        a, b = links.a[nm] // 3, links.b[nm] // 3
        np.maximum.at(out, links.edge[nm], np.arccos(np.clip((n[a] * n[b]).sum(axis=1), -1.0, 1.0)))
    return out


def _far_path(graph, verts):
    """Cheapest path between two far-apart vertices among ``verts`` (a double sweep)."""
    d0 = dijkstra(graph, indices=int(verts[0]))
    a = int(verts[np.argmax(np.where(np.isfinite(d0[verts]), d0[verts], -1))])
    da, pred = dijkstra(graph, indices=a, return_predecessors=True)
    b = int(verts[np.argmax(np.where(np.isfinite(da[verts]), da[verts], -1))])
    path = [b]
    while path[-1] != a and pred[path[-1]] >= 0:
        path.append(int(pred[path[-1]]))
    return np.array(path[::-1], dtype=np.int64)


def _far_paths(graph, F, comp, which):
    """For each component in ``which``: the cheapest path (vertex ids) between two far-apart
    vertices of it (a double sweep). The components are disjoint, so each sweep is one
    multi-source Dijkstra for all of them."""
    if len(which) == 0:
        return []
    n = graph.shape[0]
    sel = np.zeros(int(comp.max()) + 1, dtype=bool)
    sel[which] = True
    faces = np.flatnonzero(sel[comp])
    pairs = np.unique(np.stack([np.repeat(comp[faces], 3), F[faces].reshape(-1)], axis=1), axis=0)
    if len(np.unique(pairs[:, 1])) != len(pairs):
        # components sharing a vertex (faces a link can't join): their sweeps would meet, so
        # each gets its own, as a loop; the pairs are sorted by component, so each one's
        # vertices are a slice of them (picked out by a mask over all the pairs, each cost all
        # of them: quadratic in a face set stacked many times over, every copy a component)
        cuts = np.flatnonzero(np.diff(pairs[:, 0])) + 1
        return [_far_path(graph, verts) for verts in np.split(pairs[:, 1], cuts)]
    verts, vc = pairs[:, 1], pairs[:, 0]
    o = np.argsort(verts)
    verts, vc = verts[o], vc[o]

    def farthest(dist):
        # per component, its vertex farthest from the sweep's source (lowest id on ties)
        dv = np.where(np.isfinite(dist[verts]), dist[verts], -1.0)
        o = np.lexsort((verts, -dv, vc))
        first = o[np.concatenate([[True], vc[o][1:] != vc[o][:-1]])]
        return verts[first]

    start = farthest(np.zeros(n))  # any vertex of each: the lowest id
    a = farthest(dijkstra(graph, indices=start, min_only=True))
    da, pred, _ = dijkstra(graph, indices=a, return_predecessors=True, min_only=True)
    paths = []
    for b in farthest(da).tolist():
        path = [b]
        while pred[path[-1]] >= 0:
            path.append(int(pred[path[-1]]))
        paths.append(np.array(path[::-1], dtype=np.int64))
    return paths


def _over_target(V, F, st, target, area_weight: float = 0.0):
    """[(faces, distortion)] for flattened islands whose distortion exceeds the target."""
    d, w, island = _face_distortion(V, F, st, area_weight=area_weight)
    num = np.bincount(island, weights=d * w, minlength=len(st.pieces))
    den = np.bincount(island, weights=w, minlength=len(st.pieces))
    out = []
    for i, (faces, *_rest) in enumerate(st.pieces):
        if den[i] > 0 and num[i] / den[i] > target and len(faces) > 2:
            out.append((faces, float(num[i] / den[i])))
    return out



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
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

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
    from .unwrap import _bad_pieces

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
    from .unwrap import _bad_pieces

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
    from .unwrap import _certainly_injective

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


def _layout_distortion(geo, corner_uv, lab, n, area_weight: float = 0.0):
    """(m,) per-face |s1^2 - s2^2| of a layout, each island normalised, plus ``area_weight`` x
    its area distortion (:func:`_area_charge`); (m,) weights (3D area, 0 where not measured)."""
    norm = normalised_jacobians(geo, np.nan_to_num(corner_uv), lab, n)
    d = np.where(norm.measured, np.abs(norm.s1**2 - norm.s2**2), 0.0)
    if area_weight:
        d = d + area_weight * _area_charge(norm)
    return d, np.where(norm.measured, geo.area, 0.0)


#: the most _area_charge charges a face (one of zero UV area)
AREA_CHARGE_CAP = 20.0


def _area_charge(norm) -> np.ndarray:
    """(m,) how far each measured face's texel density strays from its island's: |ln r| with
    r = |det J| after the island's normalisation (metrics.texel_stretch), at most
    AREA_CHARGE_CAP (zero UV area); 0 where not measured. Near r = 1 it is max(r, 1/r) - 1, the
    scorer's area distortion less 1; unlike that measure it is not clipped at 10: a search that
    cuts a sphere open sees each cut relieve a region squeezed 1000x to 100x, where a clipped
    charge sees no gain and gives up."""
    r = np.abs(norm.det)
    live = norm.measured & (r > 0) & np.isfinite(r)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.minimum(np.abs(np.log(np.where(live, r, 1.0))), AREA_CHARGE_CAP)
    return np.where(live, a, np.where(norm.measured, AREA_CHARGE_CAP, 0.0))
