"""The geometric seam generator: ``predict``'s default when no trained model is given.

Few islands first, then just enough cuts to bring distortion down:

1. every connected component starts as one island; a closed one is opened along the cheapest
   path between two far-apart vertices (handles are cut by ``unwrap``'s cut graph);
2. flatten (LSCM, then ARAP); while an island's distortion is above the target, cut from its
   worst-stretched vertex to the island's boundary along the cheapest edge path;
3. ``unwrap`` then splits only islands that would overlap themselves, and packs.

Step 2's relief cuts are :mod:`seamcrafter.relief`, the merges (of the search and after unwrap)
:mod:`seamcrafter.merge`, and what the search charges a layout :mod:`seamcrafter.charge`.

Cut costs make seams follow sharp creases and concave regions, where they are least visible:
an edge costs its length times a weight that is 1 on a flat surface and falls towards 0.1 on
sharp creases, concave ones cheaper still.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from scipy.sparse.csgraph import dijkstra

from .charge import _face_distortion, _over_target, _plain_distortion, _weighted
from .decimate import decimate_to
from .merge import _merge_across_creases
from .metrics import face_geometry
from .relief import _Budget, _loop_joining_paths, _relieve
from .solvers import _signed_areas
from .ties import exact_sum_costs
from .tolerances import TOL
from .topology import (
    _components,
    edge_lookup,
    edge_topology,
    face_components,
    face_links,
    shortest_edge_paths,
    weighted_graph,
)
from .unwrap import UnwrapOptions, flatten_islands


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
    # Meshes of up to 32 x parts_faces faces are never affected (docs/predict.md, 2026-12-18, 5db0ffc)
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
                 options: GeometricOptions | None = None, pairs_per_round: int = 4, max_pairs: int = 256) -> np.ndarray:
    """Seam edges (k, 2), k >= min(n_edges, what paths can reach): random vertex pairs joined by
    their cheapest edge paths (the generator's cut costs), ``pairs_per_round`` pairs at a time
    (one: the size overshoots n_edges by at most one path), ``max_pairs`` pairs at most. A random start
    for the search (``geometric_seams(..., initial_seams=)``), and the control that tells what a
    model's seams add over chance."""
    opt = options or GeometricOptions()
    rng = np.random.default_rng(seed)
    topo = edge_topology(F)
    cost = edge_costs(V, F, topo, opt)
    edges = np.zeros((0, 2), dtype=np.int64)
    for _ in range(max_pairs // pairs_per_round):
        pairs = rng.integers(0, len(V), size=(pairs_per_round, 2))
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


