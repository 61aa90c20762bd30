"""From seams to a UV map: cut, make every island a disk, flatten, pack.

``unwrap(V, F, seam_edges)`` is the whole stage:

1. **cut** the mesh along the seam edges; faces meeting at a non-manifold edge are paired into
   sheets (flattest opposite-direction pairs first), edges whose two faces disagree about
   orientation are cut (no flattening can keep them), and faces degenerate in 3D are attached
   to one neighbouring island so they never glue two flat pieces together;
2. **make disks**: an island that is closed (no boundary) or has handles (genus > 0) can't be
   flattened; it gets a minimal cut graph (dual spanning tree, pruned), or for a closed sphere
   the shortest path between two far-apart vertices. Islands with holes are left as they are;
3. **flatten** each island: LSCM (two pinned boundary vertices far apart), then ARAP from that
   start; if faces flip, fall back to LSCM alone, then to Tutte + SLIM (flip-free by
   construction on a disk). Mirrored results are mirrored back;
4. **pack**: each island scaled so its UV area equals its 3D area (uniform texel density),
   rotated to its smallest bounding rectangle, shelf-packed, and the whole layout fitted to
   the unit square with a gap between islands.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from .metrics import face_geometry
from .pack import pack_islands
from .raster import layout_transform
from .ties import exact_sum_costs, tie_key
from .topology import (
    _components,
    cut_wedges,
    edge_lengths,
    edge_lookup,
    edge_topology,
    face_components,
    face_links,
    weighted_graph,
)


@dataclass
class UnwrapOptions:
    arap_iterations: int = 20
    slim_iterations: int = 20
    # SLIM costs ~0.25 s per iteration per 50k faces: islands bigger than this get fewer
    # iterations (slim_iterations x slim_max_faces face-iterations in all, at least 3) -- a
    # bare Tutte map, the only other flip-free one, stretches far worse
    slim_max_faces: int = 20000
    slim_cap_faces: int = 50000  # beyond this, no SLIM at all (each repair round would redo it)
    gap: float = 0.004  # space between packed islands, as a fraction of the layout's side
    # how the islands are packed (seamcrafter.pack): "nest" (they fit into each other's gaps:
    # predict's median layout fills 0.47 of its square, not 0.36; ~17 ms a mesh) or "shelf" (their
    # bounding rectangles in rows: quicker)
    packing: str = "nest"
    method: str = "arap"  # "arap" (angles and areas) or "lscm" (conformal: angles only)
    max_split_rounds: int = 30  # rounds of re-flattening / splitting islands that flip or overlap
    voronoi_split_rounds: int = 20  # of which the first split in two; later ones cut faces loose
    slit_rounds: int = 2  # ... but in the first rounds an island folding at boundary vertices is slit there first
    # ... if it has at most this many faces: a slit of one edge rarely opens the fold of a big
    # island (one of 5,184 faces on the tea set went 17 -> 14 -> 13 wound fans in its two slit
    # rounds, each flattening it again). Measured with split_sites 8 on the 10 corpus meshes
    # over 20k faces: no slits at all x0.95 time against 2,000, 500 x0.97; but on the whole
    # corpus no slits took the median distortion 0.0197 -> 0.0203 (worse on 100 meshes, better
    # on 65: small props' islands), 500 kept it (0.0197; mean per-mesh ratio 0.97)
    slit_max_faces: int = 500
    overlap_resolution: int = 4096  # grid on which self-overlap is looked for (4x score's default)
    # ... in a frame holding the islands checked together, where each spans only part of it;
    # an island the proof can't clear is also rastered alone, filling a grid of this many
    # pixels (score's default): what no packing at that resolution could show (0: not)
    alone_resolution: int = 1024
    # a repair round splits an island at up to this many of its boundary fans wound past 2 pi
    # (apart from one another), not at one: an island traced from a proxy often has a dozen
    # (the tea set: one of 5,184 faces with 10 after its slit rounds, one fewer per round), and
    # one split a round flattens it again for each. 8 against 1 (with slit_max_faces 500): on
    # the whole corpus median distortion 0.0197 either way, islands 17,585 -> 17,572; on the 10
    # meshes over 20k faces, time x0.92 (32: no faster than 8)
    split_sites: int = 8
    # ... and so at each place the raster finds an island overlapping (the two sides of a slit
    # that cross), from this repair round on: in the first, one split often lets the others
    # go (spot split at all 4 places in round 0: 16 islands at 0.055; at one: 12 at 0.047). On
    # the tea set the repair flattened 134,641 faces again with one place a round, 98,976 so
    # (from round 1), 94,854 from round 0
    raster_sites_from_round: int = 1
    # an island whose map flips where it crushes a few badly shaped faces (UV/3D area scale
    # under crushed_scale x its median, around the flipped ones) has that patch cut off, when
    # it holds at most crushed_max_share of the island's faces (0: never), instead of being
    # halved: halving keeps the patch in a half, which flips again (a makehuman body: the same
    # two faces flipped through 7 halvings, from 26k faces to 4.6k)
    crushed_scale: float = 0.3
    crushed_max_share: float = 0.1
    # a Tutte (+ SLIM) map is kept for a piece only up to this distortion; past it the piece is
    # split instead (measured on makehuman bodies: Tutte + SLIM leaves 1.4-8, LSCM pieces 0.1-0.3)
    fallback_max_distortion: float = 0.5
    # ... and, with the ARAP method, at most this share of a piece's surface off 2x from its
    # texel density: past it the piece is split rather than smeared
    fallback_max_texel_off: float = 0.2
    fallback_max_ratio: float = 8.0  # ... or this x the first solve's median face distortion, if more
    fallback_noise_cap: float = 4.0  # ... but never more than this (a first solve that broken is no noise floor)
    # a map with at most this share of its faces flipped is first untangled locally (the faces
    # around the flips relaid by Tutte's weights) before anything else is tried
    untangle_max_share: float = 0.02
    # False: one solve per island (``method``), flips and all -- for searches that only rank
    # layouts; the flip-free fallbacks (Tutte + SLIM above all) cost many times a solve
    fallbacks: bool = True
    # False: no Tutte (+ SLIM) fallback. The repair loop flattens the parts of an island whose
    # every fallback failed without them: on a part of such an island they fail again (measured:
    # a 200k-face sphere spent 4 s a round on them), and the parts are split further anyway
    tutte_fallbacks: bool = True


@dataclass
class UnwrapReport:
    islands: int = 0
    seam_edges: int = 0
    extra_cut_edges: int = 0  # edges cut beyond the given seams to make islands disks
    closed_islands_cut: int = 0
    handle_islands_cut: int = 0
    nonmanifold_edges: int = 0  # non-manifold edges, their faces paired into sheets
    orientation_edges_cut: int = 0
    flip_fallbacks: int = 0  # islands where ARAP flipped faces and a fallback was used
    split_islands: int = 0  # islands split because every flattening flipped or overlapped
    notes: list[str] = field(default_factory=list)
    seconds: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)


@dataclass
class FlatIslands:
    """Islands cut and flattened, not yet repaired or packed (``flatten_islands``).

    pieces: list of (faces (f,), Fl (f, 3) local wedge faces, uv_l (w, 2), used_fallback,
    n_flipped, level); the rest is the cutting state the repair stage keeps working on.
    checked: the layouts are final -- flip-free and checked for self-overlap by an unwrap with
    the same options (``unwrap(..., return_islands=True)``, or a merge of its islands): as
    ``reuse``, they are kept whatever flattening made them, and not checked again.
    verified: indices of the pieces kept from such a checked ``reuse``.
    """

    pieces: list
    links: object
    joined: np.ndarray
    wedge_of_corner: np.ndarray
    wedge_vertex: np.ndarray
    degenerate: np.ndarray
    area: np.ndarray
    extra: np.ndarray
    report: UnwrapReport
    checked: bool = False
    verified: list = field(default_factory=list)
    # (pieces,) boundary loops of each piece, as the disk check counted them (None: not
    # counted, or some piece was cut open since)
    loops: np.ndarray | None = None

    def corner_uv(self, m: int) -> np.ndarray:
        """(m, 3, 2) per-corner UVs, each island in its own frame (islands may overlap)."""
        uv = np.full((m, 3, 2), np.nan)
        for faces, Fl, uv_l, *_ in self.pieces:
            uv[faces] = uv_l[Fl]
        return uv

    def island_of_face(self, m: int) -> np.ndarray:
        lab = np.full(m, -1, dtype=np.int64)
        for i, x in enumerate(self.pieces):
            lab[x[0]] = i
        return lab


def flatten_islands(V: np.ndarray, F: np.ndarray, seam_edges: np.ndarray, options: UnwrapOptions | None = None,
                    reuse: FlatIslands | None = None, topo=None, geo=None, links=None) -> FlatIslands:
    """Steps 1-3 of unwrap: cut along the seams, make disks, flatten each island on its own.

    reuse: an earlier result on the same mesh, by a flattening that gives what ``options``
    would (the same method; fallbacks aside): its islands that are still there, cut the same
    way and flip-free, keep their layouts instead of being flattened again.
    topo, geo, links: ``edge_topology(F)``, ``face_geometry(V, F)`` and ``face_links(V, F, topo)``
    when the caller has them (the search flattens the same mesh hundreds of times).
    Raises ValueError if a seam edge is not an edge of the mesh.
    """
    opt = options or UnwrapOptions()
    rep = UnwrapReport()
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    m = len(F)
    t0 = time.perf_counter()

    topo = edge_topology(F) if topo is None else topo
    seam_edges = np.asarray(seam_edges, dtype=np.int64).reshape(-1, 2)
    ids = edge_lookup(topo.E, len(V))(seam_edges)
    if (ids < 0).any():
        raise ValueError(f"{int((ids < 0).sum())} seam edges are not edges of the mesh")
    joined = np.ones(topo.n_edges, dtype=bool)
    joined[ids] = False
    rep.seam_edges = int(len(np.unique(ids)))
    # which corners stay glued: opposite-direction face pairs (non-manifold edges paired into
    # sheets); an edge whose two faces disagree about orientation is cut
    links = face_links(V, F, topo) if links is None else links
    rep.nonmanifold_edges = int((topo.face_count > 2).sum())
    linked = np.zeros(topo.n_edges, dtype=bool)
    linked[links.edge] = True
    rep.orientation_edges_cut = int(((topo.face_count == 2) & ~linked & joined).sum())

    geo = face_geometry(V, F) if geo is None else geo
    joined = _attach_degenerate_faces(m, links, joined, geo.degenerate, V, F)
    n_isl, island = face_components(m, links, joined)
    rep.seconds["cut"] = time.perf_counter() - t0

    t = time.perf_counter()
    extra, wedges, loops = _make_disks(V, F, topo, links, joined, island, n_isl, rep)
    rep.extra_cut_edges = int(len(extra))
    n_wedges, wedge_of_corner = wedges if len(extra) == 0 else cut_wedges(F, links, joined)
    wedge_vertex = np.empty(n_wedges, dtype=np.int64)
    wedge_vertex[wedge_of_corner.reshape(-1)] = F.reshape(-1)
    rep.seconds["disks"] = time.perf_counter() - t

    t = time.perf_counter()
    order = np.argsort(island, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(np.bincount(island, minlength=n_isl))])
    pieces = [order[bounds[i] : bounds[i + 1]] for i in range(n_isl)]
    kept, flipped = _reusable(V, pieces, wedge_of_corner, wedge_vertex, reuse, opt) if reuse is not None else ({}, {})
    flat = [None] * n_isl
    if opt.fallbacks and opt.method == "lscm":
        # an island the earlier (conformal) flattening folded goes straight to the fallbacks,
        # that flattening standing for their first solve (on 200k faces, a 2 s LSCM solve)
        for i, x in flipped.items():
            faces = pieces[i]
            Vl = V[wedge_vertex[np.unique(wedge_of_corner[faces])]]
            cache = {"lscm": x[2][np.unique(_solve_faces(Vl, x[1], geo.degenerate[faces])[0])]}
            flat[i] = _flatten_piece(V, faces, wedge_of_corner, wedge_vertex, geo.degenerate, opt, 0, cache)
            kept[i] = flat[i]
    todo = [i for i in range(n_isl) if i not in kept]
    fresh = _flatten_pieces(V, [pieces[i] for i in todo], wedge_of_corner, wedge_vertex, geo.degenerate, opt)
    for i, x in kept.items():
        flat[i] = x
    for i, x in zip(todo, fresh):
        flat[i] = x
    rep.flip_fallbacks = sum(int(x[3]) for x in flat)
    rep.seconds["flatten"] = time.perf_counter() - t
    verified = sorted(set(kept) - set(flipped)) if reuse is not None and reuse.checked else []
    return FlatIslands(flat, links, joined, wedge_of_corner, wedge_vertex, geo.degenerate, geo.area, extra, rep,
                       verified=verified, loops=loops if len(extra) == 0 else None)


def unwrap(V: np.ndarray, F: np.ndarray, seam_edges: np.ndarray, options: UnwrapOptions | None = None,
           reuse: FlatIslands | None = None, return_islands: bool = False, rotations: dict | None = None):
    """Cut a mesh along seams and compute a packed, flip-free UV map.

    reuse: see :func:`flatten_islands` (islands an earlier flattening already laid out).
    rotations: ``pack_islands``' memory of island rotations, to share with other packings of
    the same islands (an unwrap after a merge, the packing of a mesh's chunks together).

    V (n, 3) float64, F (m, 3) int64, seam_edges (s, 2) vertex pairs that are edges of F.
    Returns (uv (m, 3, 2) per-corner UVs in [0, 1]^2, UnwrapReport, extra_cuts (c, 2)), and
    with ``return_islands`` also the final islands before packing (a checked FlatIslands).
    Raises ValueError if a seam edge is not an edge of the mesh.
    """
    opt = options or UnwrapOptions()
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    m = len(F)
    t0 = time.perf_counter()
    st = flatten_islands(V, F, seam_edges, opt, reuse)
    rep, flat, links, joined, extra = st.report, st.pieces, st.links, st.joined, st.extra
    wedge_of_corner, wedge_vertex = st.wedge_of_corner, st.wedge_vertex
    degenerate, area = st.degenerate, st.area
    # Islands that still flip or overlap themselves are split between the offending faces and
    # flattened again. Self-overlap is a property of an island alone, so each round checks only
    # the pieces made in the round before, packed on their own.
    t = time.perf_counter()
    verified = set(st.verified)
    unchecked = [i for i in range(len(flat)) if i not in verified]
    centroids = V[F].mean(axis=1)
    t_pack = 0.0
    final_attempts = 6
    # islands kept from one packing attempt to the next keep their rotation
    rotations = {} if rotations is None else rotations
    for attempt in range(final_attempts):
        for _round in range(opt.max_split_rounds + 1):
            if not unchecked:
                break
            group = [flat[i] for i in unchecked]
            bad = _bad_pieces(group, area, m, opt, centroids)
            bad = {unchecked[i]: seeds for i, seeds in bad.items() if len(flat[unchecked[i]][0]) > 1}
            if not bad:
                break
            if _round == opt.max_split_rounds:
                rep.notes.append(f"{len(bad)} islands still flip or overlap after {opt.max_split_rounds} rounds of splitting")
                break
            flat, unchecked, wedge_of_corner, wedge_vertex = _repair_round(
                V, F, flat, bad, _round, links, joined, degenerate, opt, rep, m)
        # pack, then look once more at the final layout: its pixel grid falls differently, and
        # an overlap smaller than a pixel of the check may show there
        t0p = time.perf_counter()
        placed = pack_islands([(uv_l, Fl, area[faces]) for faces, Fl, uv_l, *_ in flat], gap=opt.gap,
                              rotations=rotations, method=opt.packing)
        corner_uv = np.empty((m, 3, 2))
        for (faces, Fl, *_), uv_p in zip(flat, placed):
            corner_uv[faces] = uv_p[Fl]
        t_pack += time.perf_counter() - t0p
        # two grids: one point grid can miss a sliver thinner than its spacing that the other,
        # offset by a fraction of a pixel, catches (1024 is also score's default)
        # pieces proven injective need no raster (packing moves each rigidly and scales it)
        proven, shown = _certainly_injective(flat, witnesses=True)
        found = {i: [[(fa, fb)], set(off.tolist())] for i, (fa, fb, off, _) in _split_seeds(shown, centroids).items()}
        unsure = np.flatnonzero(~proven & ~np.isin(np.arange(len(flat)), list(found)))
        if len(unsure):
            sub_faces = np.concatenate([flat[i][0] for i in unsure])
            sub = [(np.arange(len(flat[i][0])) + off,) for i, off in
                   zip(unsure, np.cumsum([0] + [len(flat[i][0]) for i in unsure])[:-1])]
            for res in (opt.overlap_resolution, 1024):
                frame = layout_transform(corner_uv, res)
                for k, (pairs, allf) in _overlapping_pieces(corner_uv[sub_faces], sub, res, frame).items():
                    found.setdefault(int(unsure[k]), [[(sub_faces[a], sub_faces[b]) for a, b in pairs],
                                                      {int(sub_faces[f]) for f in allf}])
            # ... and each alone, filling the grid: in a layout of many islands each spans a
            # few hundred pixels, and a crossing of its boundary that no pixel centre of the
            # whole layout caught here can show in another packing (_overlaps_alone)
            rest = [i for i in unsure.tolist() if i not in found]
            for i, hit in zip(rest, _overlaps_alone([flat[i] for i in rest], opt.alone_resolution)):
                if hit is not None:
                    found[i] = [hit[0], set(hit[1].tolist())]
        bad = {}
        for i, (pairs, allf) in found.items():
            if len(flat[i][0]) > 1:
                fa, fb = (pairs[0] if pairs else (min(allf), None))
                bad[i] = (int(fa), None if fb is None else int(fb), np.array(sorted(allf)))
        if not bad or attempt == final_attempts - 1:
            if bad:
                rep.notes.append(f"{len(bad)} islands overlap themselves by less than a pixel of the check")
            break
        # split in two first; if that keeps failing, cut the overlapping faces loose
        flat, unchecked, wedge_of_corner, wedge_vertex = _repair_round(
            V, F, flat, bad, opt.voronoi_split_rounds + 1, links, joined, degenerate, opt, rep, m, force_split=True,
            isolate=attempt >= final_attempts // 2)
    rep.seconds["repair"] = time.perf_counter() - t - t_pack
    rep.seconds["pack"] = t_pack
    n_isl = len(flat)
    rep.islands = int(n_isl) - snap_degenerate_islands(V, F, corner_uv)
    rep.seconds["total"] = time.perf_counter() - t0
    if return_islands:
        final = FlatIslands(flat, links, joined, wedge_of_corner, wedge_vertex, degenerate, area, extra, rep,
                            checked=True)
        return corner_uv, rep, extra, final
    return corner_uv, rep, extra


def _repair_round(V, F, flat, bad, round_no, links, joined, degenerate, opt, rep, m, force_split=False,
                  isolate=False):
    """Re-flatten or split the ``bad`` pieces; returns (flat, indices of new pieces, wedges)."""
    new_parts, retry = [], []
    hopeless = []  # per new part: its island had tried every fallback, and still flipped
    corner_link = np.full(3 * m, -1, dtype=np.int64)
    corner_link[links.a] = np.arange(len(links.a))
    corner_link[links.b] = np.arange(len(links.b))
    index = _LinkIndex(links, m)
    for i, (fa, fb, offenders, *sites) in bad.items():
        rastered = len(sites) > 1  # the places the raster found (not the proof's wound fans)
        more = opt.split_sites - 1 if not rastered or round_no >= opt.raster_sites_from_round else 0
        level = flat[i][5]
        n_before = len(new_parts)
        if isolate:
            new_parts.extend(_isolate_faces(flat[i][0], offenders, links, joined, m, index))
            rep.split_islands += 1
        elif not force_split and flat[i][4] == 0 and level == 0 and opt.method == "arap":
            # overlaps itself: try a conformal map first (Tutte's would not overlap but
            # stretches far too much to be worth it; splitting is better then)
            retry.append((flat[i][0], 1))
        elif (not force_split and flat[i][4] == 0 and round_no < opt.slit_rounds
              and len(flat[i][0]) <= opt.slit_max_faces
              and _slit_wound_fans(flat[i], links, joined, degenerate, corner_link) > 0):
            # its boundary folds over at a few vertices: a slit into each of them lets the fold
            # open, and the island stays whole (flattened again next round, and checked)
            new_parts.append(flat[i][0])
        elif (not force_split and flat[i][4] > 0 and opt.crushed_max_share > 0
              and (region := _crushed_region(V, F, flat[i], links, joined, degenerate, index,
                                             opt.crushed_scale, opt.crushed_max_share)) is not None):
            # it flips where its map crushes a few faces to nothing (a badly shaped patch): cut
            # that patch off; the rest keeps its shape, and halving it would only move the
            # flip into a half that flips again
            ids, a, b = index.inside(flat[i][0], joined)
            joined[links.edge[ids[region[a] != region[b]]]] = False
            new_parts.extend([flat[i][0][region], flat[i][0][~region]])
            rep.split_islands += 1
        elif round_no < opt.voronoi_split_rounds + 1 or force_split:
            parts = _split_faces(V, F, flat[i][0], links, joined, (fa, fb), balance=fb is None, index=index)
            for sa, sb in _more_sites(F, sites[0] if sites else None, (fa, fb), more):
                for j, p in enumerate(parts):
                    if len(p) > 1 and np.isin([sa, sb], p).all():
                        parts[j:j + 1] = _split_faces(V, F, p, links, joined, (sa, sb), index=index)
                        break
            new_parts.extend(parts)
            rep.split_islands += 1
        else:  # splitting in two didn't settle it: cut the offending faces loose
            new_parts.extend(_isolate_faces(flat[i][0], offenders, links, joined, m, index))
            rep.split_islands += 1
        hopeless += [bool(flat[i][3] and flat[i][4] > 0)] * (len(new_parts) - n_before)
    # a split side (a level set) can come in several blobs, slits can cut a strip through, and
    # a cut along a non-manifold edge cuts every sheet on it: each connected part is a piece
    parts = _connected_parts_many(new_parts, links, joined, m, index)
    new_parts = [p for ps in parts for p in ps]
    hopeless = [h for ps, h in zip(parts, hopeless) for _ in ps]
    _, wedge_of_corner = cut_wedges(F, links, joined)
    wedge_vertex = np.empty(wedge_of_corner.max() + 1, dtype=np.int64)
    wedge_vertex[wedge_of_corner.reshape(-1)] = F.reshape(-1)
    flat = [x for i, x in enumerate(flat) if i not in bad]
    if rep.nonmanifold_edges:
        # a cut along a non-manifold edge cuts every sheet on it: a piece of another sheet
        # there may have come apart. Its layout still holds, part by part
        flat = _split_disconnected(flat, links, joined, degenerate, m)
    unchecked = list(range(len(flat), len(flat) + len(new_parts) + len(retry)))
    flat += _flatten_pieces(V, [f for f, h in zip(new_parts, hopeless) if not h], wedge_of_corner, wedge_vertex,
                            degenerate, opt)
    flat += _flatten_pieces(V, [f for f, h in zip(new_parts, hopeless) if h], wedge_of_corner, wedge_vertex,
                            degenerate, replace(opt, tutte_fallbacks=False))
    flat += _flatten_pieces(V, [f for f, _ in retry], wedge_of_corner, wedge_vertex, degenerate, opt, 1)
    return flat, unchecked, wedge_of_corner, wedge_vertex


# ----------------------------------------------------------------------------------------------
# cutting helpers
# ----------------------------------------------------------------------------------------------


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


# ----------------------------------------------------------------------------------------------
# flattening
# ----------------------------------------------------------------------------------------------


def _flatten_piece(V, faces, wedge_of_corner, wedge_vertex, degenerate, opt, level=0, cache=None):
    """Flatten the island made of ``faces`` starting at FLATTEN_LEVELS[level].

    Returns (faces, Fl, uv_l, used_fallback, n_flipped, level)."""
    w_local, Fl = np.unique(wedge_of_corner[faces], return_inverse=True)
    Fl = Fl.reshape(-1, 3)
    Vl = V[wedge_vertex[w_local]]
    uv_l, fell_back = _flatten_island(Vl, Fl, degenerate[faces], opt, level, cache)
    solid = Fl[~degenerate[faces]]
    flipped = _n_flipped(uv_l, solid) if len(solid) else 0
    return faces, Fl, uv_l, fell_back, flipped, level


def _reusable(V, pieces, wedge_of_corner, wedge_vertex, reuse: FlatIslands, opt):
    """({index in pieces: reuse's piece tuple} for pieces of ``reuse`` that are still there with
    the same faces, cut so that the layout still fits (corners on one wedge now had one UV then),
    flip-free (and, with fallbacks, not wildly stretched); the same for those that are there but
    flip: their layout is the fallback cascade's first solve. A checked ``reuse`` is kept
    whatever flattening made it, and not checked for stretch again."""
    def key(faces):
        return (len(faces), int(faces[0]), int(faces[-1]), int(faces.sum())) if len(faces) else None

    prev = {key(x[0]): x for x in reuse.pieces if reuse.checked or (not x[3] and x[5] == 0)}
    kept, flipped = {}, {}
    for i, faces in enumerate(pieces):
        x = prev.get(key(faces))
        if x is None or not np.array_equal(x[0], faces):
            continue
        w_local, Fl = np.unique(wedge_of_corner[faces], return_inverse=True)
        Fl = Fl.reshape(-1, 3)
        if not np.array_equal(Fl, x[1]):
            # wedges numbered (or cut) otherwise: carry the layout over corner by corner
            corner = x[2][x[1]].reshape(-1, 2)
            uv = np.empty((len(w_local), 2))
            uv[Fl.reshape(-1)] = corner
            if not np.array_equal(uv[Fl.reshape(-1)], corner):
                continue  # two corners on one wedge now had two UVs then: glued since
            x = (x[0], Fl, uv, *x[3:])
        (kept if x[4] == 0 else flipped)[i] = x
    if opt.fallbacks and kept and not reuse.checked:
        # the cascade would not have kept an insane layout: check it as _flatten_pieces does
        idx = list(kept)
        uv = np.concatenate([kept[i][2] for i in idx])
        nw = np.cumsum([0] + [len(kept[i][2]) for i in idx])
        Fl = np.concatenate([kept[i][1] + nw[k] for k, i in enumerate(idx)])
        Vw = np.concatenate([V[wedge_vertex[np.unique(wedge_of_corner[pieces[i]])]] for i in idx])
        fp = np.repeat(np.arange(len(idx)), [len(kept[i][1]) for i in idx])
        sane = _sane_stretch_grouped(uv, Vw, Fl, fp, len(idx))
        kept = {i: kept[i] for k, i in enumerate(idx) if sane[k]}
    return kept, flipped


def _flatten_pieces(V, pieces, wedge_of_corner, wedge_vertex, degenerate, opt, level=0):
    """``_flatten_piece`` for many pieces at once: [(faces, Fl, uv_l, used_fallback, n_flipped,
    level)] in the order of ``pieces``.

    Pieces share no wedge, so LSCM (and ARAP from it) of all of them is one block-diagonal
    system: one solve instead of one per piece, whose per-call overhead dominates on meshes
    made of many small parts. Each block is pinned as ``_lscm`` pins a piece alone, so the
    result is the same. Pieces the batch can't take (no solid face, solid faces in several
    parts, a failed solve) and, with ``opt.fallbacks``, pieces that flip or stretch wildly go
    through ``_flatten_piece`` (which reuses the batch's solve as its first attempt).
    """

    out = [None] * len(pieces)
    first = level if opt.method == "arap" else max(level, 1)
    if len(pieces) == 0:
        return []
    sizes = np.array([len(f) for f in pieces], dtype=np.int64)
    if first > 1 or sizes.sum() == 0:
        return [_flatten_piece(V, f, wedge_of_corner, wedge_vertex, degenerate, opt, level) for f in pieces]
    P = len(pieces)
    faces = np.concatenate(pieces)
    face_piece = np.repeat(np.arange(P), sizes)
    # wedges numbered piece by piece, each piece's in increasing wedge id: exactly the local
    # numbering _flatten_piece gives it (np.unique), offset by the piece's first wedge
    w_all, Fw = np.unique(wedge_of_corner[faces], return_inverse=True)
    Fw = Fw.reshape(-1, 3)
    w_piece = np.empty(len(w_all), dtype=np.int64)
    w_piece[Fw.reshape(-1)] = np.repeat(face_piece, 3)
    order = np.lexsort((w_all, w_piece))
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    Fw = rank[Fw]
    w_piece = w_piece[order]
    Vw = V[wedge_vertex[w_all[order]]]
    w_start = np.concatenate([[0], np.cumsum(np.bincount(w_piece, minlength=P))])
    f_start = np.concatenate([[0], np.cumsum(sizes)])
    deg = degenerate[faces]

    # the faces solved for (the solid, non-degenerate ones, T-junctions closed: _solve_faces)
    # of the pieces the batch takes: one part each
    S, S_src, junctions = _solve_faces(Vw, Fw, deg)
    S_piece = face_piece[S_src]
    ok = np.bincount(S_piece, minlength=P) > 0
    Fs = S[ok[S_piece]]
    n_w = len(Vw)
    if len(Fs):
        _, comp = _components(n_w, np.concatenate([Fs[:, 0], Fs[:, 1]]), np.concatenate([Fs[:, 1], Fs[:, 2]]))
        used = np.zeros(n_w, dtype=bool)
        used[Fs.reshape(-1)] = True
        pc = np.unique(w_piece[used] * (n_w + 1) + comp[used])
        ok &= np.bincount(pc // (n_w + 1), minlength=P) <= 1
    uv_w = np.full((n_w, 2), np.nan)
    lscm_w = arap_w = None
    if ok.any():
        Fs, sp_face = S[ok[S_piece]], S_piece[ok[S_piece]]
        pins, ok = _batch_pins(Vw, Fs, w_piece, ok)
        Fs, sp_face = S[ok[S_piece]], S_piece[ok[S_piece]]
    if ok.any():
        pin_of = np.full((P, 2), -1, dtype=np.int64)
        pin_of[w_piece[pins[:, 0]]] = pins
        lscm_w = _lscm_blocks(Vw, Fs, sp_face, pin_of, np.flatnonzero(ok))
        s = _signed_areas(lscm_w, Fs)
        bad_p = np.bincount(sp_face[~np.isfinite(s)], minlength=P) > 0
        area_abs = np.bincount(sp_face, weights=np.where(np.isfinite(s), np.abs(s), 0.0), minlength=P)
        ok &= ~bad_p & (area_abs > 0)
        Fs, sp_face = S[ok[S_piece]], S_piece[ok[S_piece]]
        uv_w = lscm_w.copy()
        if first == 0 and opt.arap_iterations > 0 and len(Fs):
            sv = np.unique(Fs)
            Fs_l = np.searchsorted(sv, Fs)
            start = _area_matched_grouped(lscm_w[sv], Vw[sv], Fs_l, sp_face, w_piece[sv], P)
            # each piece at its own scale, as alone (its mean edge length)
            t = edge_topology(Fs_l)
            ell = np.linalg.norm(Vw[sv][t.E[:, 0]] - Vw[sv][t.E[:, 1]], axis=1)
            e_piece = w_piece[sv][t.E[:, 0]]
            mean_edge = np.bincount(e_piece, weights=ell, minlength=P) / np.maximum(np.bincount(e_piece, minlength=P), 1)
            uv_a = _arap(Vw[sv], Fs_l, start, opt.arap_iterations, scale=mean_edge[w_piece[sv]])
            if uv_a is None:
                ok[:] = False  # per piece, as before, finds which piece broke the solve
            else:
                arap_w = np.full((n_w, 2), np.nan)
                arap_w[sv] = uv_a
                uv_w = arap_w.copy()
    if ok.any():
        _close_t_junctions(uv_w, junctions)
        # mirror pieces laid out clockwise; count flips; with fallbacks, check the stretch
        s = _signed_areas(uv_w, Fs)
        mirror = np.bincount(sp_face, weights=np.nan_to_num(s), minlength=P) < 0
        uv_w[:, 0] = np.where(mirror[w_piece], -uv_w[:, 0], uv_w[:, 0])
        s = np.where(mirror[sp_face], -s, s)
        flipped = np.bincount(sp_face, weights=(~(s > 0)).astype(float), minlength=P).astype(np.int64)
        if opt.fallbacks:
            sane = _sane_stretch_grouped(uv_w, Vw, Fs, sp_face, P)
            redo = ok & ((flipped > 0) | ~sane)
        else:
            redo = np.zeros(P, dtype=bool)
    leftover = np.bincount(w_piece[np.isnan(uv_w[:, 0])], minlength=P) > 0
    for p in range(P):
        f = pieces[p]
        if ok[p] and not redo[p]:
            Fl = Fw[f_start[p]:f_start[p + 1]] - w_start[p]
            uv_l = uv_w[w_start[p]:w_start[p + 1]].copy()
            if leftover[p]:
                _place_leftovers(Vw[w_start[p]:w_start[p + 1]], Fl, uv_l)
            n_flipped = int(flipped[p])
            if (level > 0 and opt.method == "arap" and opt.fallbacks and n_flipped == 0
                    and _texel_off(uv_l, Vw[w_start[p]:w_start[p + 1]], Fl) > opt.fallback_max_texel_off):
                # the repair's conformal retry of a piece ARAP laid over itself: flat and
                # flip-free, but smearing a texture over much of it -- counted as a fold, so
                # that the repair splits it and flattens the halves with ARAP again
                n_flipped = 1
            out[p] = (f, Fl, uv_l, False, n_flipped, level)
        else:
            cache = {}
            if ok[p]:  # the batch's solve is the cascade's first attempt: don't redo it
                sl = slice(w_start[p], w_start[p + 1])
                sv_p = np.unique(S[S_piece == p]) - w_start[p]
                if lscm_w is not None:
                    cache["lscm"] = lscm_w[sl][sv_p]
                if arap_w is not None:
                    cache["arap"] = arap_w[sl][sv_p]
            out[p] = _flatten_piece(V, f, wedge_of_corner, wedge_vertex, degenerate, opt, level, cache)
    return out


def _lscm_blocks(Vw, Fs, face_piece, pin_of, pieces):
    """LSCM of the listed pieces in one solve: (n, 2) UVs of the wedges Vw (n, 3), NaN where
    not solved. Fs (f, 3) solid faces, face_piece (f,) their pieces, pin_of (P, 2) each piece's
    two pinned wedges. A solve that fails (one singular piece is enough) is retried on each
    half of the pieces, so a bad piece costs log(P) solves and doesn't sink the others."""
    import igl

    out = np.full((len(Vw), 2), np.nan)
    todo = [np.asarray(pieces, dtype=np.int64)]
    want = np.zeros(len(pin_of), dtype=bool)
    while todo:
        group = todo.pop()
        want[:] = False
        want[group] = True
        Fg = Fs[want[face_piece]]
        if len(Fg) == 0:
            continue
        sv, Fl = np.unique(Fg, return_inverse=True)
        Fl = Fl.reshape(-1, 3)
        pins = pin_of[group]
        b = np.searchsorted(sv, pins.reshape(-1))
        d = np.linalg.norm(Vw[pins[:, 0]] - Vw[pins[:, 1]], axis=1)
        bc = np.zeros((len(b), 2))
        bc[1::2, 0] = np.where(d > 0, d, 1.0)
        try:
            uv, _ = igl.lscm(Vw[sv], Fl, b, bc)
            uv = np.asarray(uv, dtype=np.float64)
            solved = uv.shape == (len(sv), 2)
        except Exception:
            solved = False
        if solved:
            out[sv] = uv
        elif len(group) > 1:
            todo += [group[: len(group) // 2], group[len(group) // 2:]]
    return out


def _batch_pins(Vw, Fs, w_piece, ok):
    """Two pinned vertices (p, 2) per piece, as ``_far_boundary_pair`` picks them for a piece
    alone: the boundary vertex with the least x + y + z, and the boundary vertex farthest from
    it (all the piece's vertices when it has under two on its boundary). Pieces whose two pins
    coincide are dropped from ``ok`` (returned updated)."""
    P = len(ok)
    t = edge_topology(Fs)
    used = np.zeros(len(Vw), dtype=bool)
    used[Fs.reshape(-1)] = True
    on_b = np.zeros(len(Vw), dtype=bool)
    on_b[t.E[t.face_count == 1].reshape(-1)] = True
    few = np.bincount(w_piece[on_b], minlength=P) < 2
    cand = np.flatnonzero(used & (on_b | few[w_piece]))
    cp = w_piece[cand]
    key = Vw[cand].sum(axis=1)
    o = np.lexsort((cand, key, cp))
    firsts = o[np.concatenate([[True], cp[o][1:] != cp[o][:-1]])]
    a_of = np.full(P, -1, dtype=np.int64)
    a_of[cp[firsts]] = cand[firsts]
    dist = np.linalg.norm(Vw[cand] - Vw[a_of[cp]], axis=1)
    o = np.lexsort((cand, -dist, cp))
    firsts = o[np.concatenate([[True], cp[o][1:] != cp[o][:-1]])]
    b_of = np.full(P, -1, dtype=np.int64)
    b_of[cp[firsts]] = cand[firsts]
    ok = ok & (a_of >= 0) & (b_of >= 0) & (a_of != b_of)
    return np.stack([a_of, b_of], axis=1)[ok], ok


def _area_matched_grouped(uv, Vs, Fs, face_piece, vert_piece, P):
    """``_area_matched`` piece by piece: each piece scaled about its centroid so its UV area
    equals its 3D area."""
    a_uv = np.bincount(face_piece, weights=np.abs(_signed_areas(uv, Fs)), minlength=P)
    a_3d = np.bincount(face_piece, weights=face_geometry(Vs, Fs).area, minlength=P)
    cnt = np.maximum(np.bincount(vert_piece, minlength=P), 1)
    c = np.stack([np.bincount(vert_piece, weights=uv[:, k], minlength=P) for k in range(2)], axis=1) / cnt[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where((a_uv > 0) & (a_3d > 0), np.sqrt(a_3d / a_uv), 1.0)
    return c[vert_piece] + (uv - c[vert_piece]) * f[vert_piece, None]


def _sane_stretch_grouped(uv_w, Vw, Fs, face_piece, P, limit: float = 1e3):
    """``_sane_stretch`` piece by piece: (P,) False where a face stretches over ``limit``."""
    from .metrics import jacobians, singular_values

    geo = face_geometry(Vw, Fs)
    vert_piece = np.zeros(len(Vw), dtype=np.int64)
    vert_piece[Fs.reshape(-1)] = np.repeat(face_piece, 3)
    uvm = _area_matched_grouped(np.nan_to_num(uv_w), Vw, Fs, face_piece, vert_piece, P)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        s1, s2, _ = singular_values(jacobians(geo, uvm[Fs]))
        worst = np.where(~geo.degenerate, np.maximum(s1, 1.0 / np.maximum(s2, 1e-300)), 0.0)
    worst = np.where(np.isfinite(worst), worst, np.inf)
    top = np.zeros(P)
    np.maximum.at(top, face_piece, worst)
    return top < limit


def _bad_pieces(group, area, m, opt, centroids):
    """{index in group: (face, other face or None, offending faces[, pairs[, True]])} for pieces
    that flip or overlap themselves; pairs (w, 2): one face pair per wound fan for those the
    proof shows wound (``_split_seeds``), one per place (and True) for those the raster finds
    overlapping at several (``_split_seed``)."""
    # only flip-free pieces are rastered: a broken one (flipped, maybe flung far) would dwarf
    # the others in the shared frame and hide their overlaps
    clean = [i for i, x in enumerate(group) if x[4] == 0]
    # of those, the ones proven injective need no raster either, nor do the ones the proof
    # shows to overlap (a boundary fan wound past 2 pi)
    bad = {}
    if clean:
        proven, shown = _certainly_injective([group[i] for i in clean], witnesses=True)
        bad = {clean[k]: v for k, v in _split_seeds(shown, centroids).items()}
        clean = [i for i, ok in zip(clean, proven) if not ok and i not in bad]
    found = _overlap_in_group([group[i] for i in clean], area, opt, centroids) if clean else {}
    # rastered together, each piece spans only part of the grid: each also alone (see unwrap)
    rest = [k for k in range(len(clean)) if k not in found]
    for k, hit in zip(rest, _overlaps_alone([group[clean[k]] for k in rest], opt.alone_resolution)):
        if hit is not None:
            found[k] = _split_seed(hit, centroids, group[clean[k]])
    bad.update({clean[i]: v for i, v in found.items()})
    for i, (faces, Fl, uv_l, _, n_flipped, _) in enumerate(group):
        if n_flipped and i not in bad:
            s = _signed_areas(uv_l, Fl)
            s = s if s.sum() >= 0 else -s
            bad[i] = (int(faces[int(np.argmin(s))]), None, faces[s <= 0])
    return bad


def _more_sites(F, pairs, first, k):
    """Up to k more seed pairs (face, face) of ``pairs`` (c, 2), none touching (sharing a vertex
    with) the faces of ``first`` or of a pair taken before: one per separate wound fan."""
    if k <= 0 or pairs is None or len(pairs) < 2:
        return []
    near = set(F[list(first)].reshape(-1).tolist()) if first[1] is not None else set(F[first[0]].tolist())
    out = []
    for a, b in pairs:
        vs = set(F[[a, b]].reshape(-1).tolist())
        if vs & near:
            continue
        out.append((int(a), int(b)))
        near |= vs
        if len(out) == k:
            break
    return out


def _split_seeds(witnesses, centroids) -> dict:
    """{piece: (face, face, offending faces, pairs (w, 2))} from the proof's witnesses (c, 3)
    (piece, face, face): per piece, the pair of faces farthest apart on the surface (as the
    raster's pairs are chosen), all faces of its witnesses, and its witnesses' face pairs, the
    farthest apart first (one per wound fan: where else the repair may split it in the same
    round, ``_more_sites``)."""
    out = {}
    if len(witnesses) == 0:
        return out
    gap = np.linalg.norm(centroids[witnesses[:, 1]] - centroids[witnesses[:, 2]], axis=1)
    o = np.lexsort((-gap, witnesses[:, 0]))
    c = witnesses[o]
    starts = np.flatnonzero(np.concatenate([[True], c[1:, 0] != c[:-1, 0]]))
    for k, st in enumerate(starts):
        end = starts[k + 1] if k + 1 < len(starts) else len(c)
        out[int(c[st, 0])] = (int(c[st, 1]), int(c[st, 2]), np.unique(c[st:end, 1:]), c[st:end, 1:])
    return out


def _overlap_in_group(group, area, opt, centroids):
    """{index in group: (face, other face or None, offending faces)} for pieces whose layout
    overlaps itself, the pieces packed side by side in one frame and rastered together."""
    placed = pack_islands([(uv_l, Fl, area[faces]) for faces, Fl, uv_l, *_ in group], gap=opt.gap, rotate=False)
    faces_all = np.concatenate([x[0] for x in group])
    corner_uv = np.concatenate([uv_p[x[1]] for x, uv_p in zip(group, placed)])
    sub = [(np.arange(len(x[0])) + off,) for x, off in zip(group, np.cumsum([0] + [len(x[0]) for x in group])[:-1])]
    # a coarser grid while splitting; the final layout is checked on the full one
    found = _overlapping_pieces(corner_uv, sub, opt.overlap_resolution // 2)
    bad = {}
    for i, (pairs, allf) in found.items():
        bad[i] = _split_seed([[(faces_all[a], faces_all[b]) for a, b in pairs], faces_all[sorted(allf)]], centroids,
                             group[i])
    return bad


def _split_seed(hit, centroids, piece=None):
    """(face, other face or None, offending faces (k,)[, pairs (w, 2), True]) from a raster's
    [overlapping face pairs, all overlapping faces in their piece's order] (global ids). With
    the ``piece`` (faces, Fl, ...) they lie in, also one pair for each other place it overlaps
    (``_overlap_sites``), where the repair may split it in the same round (``_more_sites``),
    and True: the places are the raster's (``UnwrapOptions.raster_sites_from_round``)."""
    pairs, allf = hit
    allf = np.asarray(allf, dtype=np.int64)
    fb = None
    if pairs:
        # of the faces lying on top of each other, split between the pair farthest apart on
        # the surface: they belong to the two layers that fold over one another
        p = np.asarray(pairs, dtype=np.int64)
        k = int(np.argmax(np.linalg.norm(centroids[p[:, 0]] - centroids[p[:, 1]], axis=1)))
        fa, fb = int(p[k, 0]), int(p[k, 1])
        if piece is not None:
            sites = _overlap_sites(piece[0], piece[1], p, allf, centroids)
            if len(sites) > 1:
                return fa, fb, allf, sites, True
    else:
        fa = int(allf[0])
    return fa, fb, allf


def _overlap_sites(faces, Fl, pairs, offenders, centroids):
    """(s, 2) one overlapping face pair per separate place a piece overlaps itself, the pair
    farthest apart on the surface of each, those places ordered by it (farthest first).
    faces (f,) the piece's faces, Fl (f, 3) their wedges, pairs (c, 2) overlapping face pairs
    and offenders (k,) all overlapping faces (global ids). A place is a group of offending
    faces joined through shared corners in the layout or by lying on one another: the two
    sides of a slit that cross, or one fold of the boundary."""
    order = np.argsort(faces, kind="stable")

    def local(g):
        return order[np.searchsorted(faces[order], g)]

    off = local(offenders)
    k = len(off)
    rank = np.full(len(faces), -1, dtype=np.int64)
    rank[off] = np.arange(k)
    pa, pb = rank[local(pairs[:, 0])], rank[local(pairs[:, 1])]
    keep = (pa >= 0) & (pb >= 0)
    pairs, pa, pb = pairs[keep], pa[keep], pb[keep]
    if len(pairs) == 0:
        return pairs
    W = Fl[off]
    _, lab = _components(k + int(Fl.max()) + 1, np.concatenate([np.repeat(np.arange(k), 3), pa]),
                         np.concatenate([k + W.reshape(-1), pb]))
    site = lab[pa]
    gap = np.linalg.norm(centroids[pairs[:, 0]] - centroids[pairs[:, 1]], axis=1)
    o = np.lexsort((-gap, site))
    first = o[np.concatenate([[True], site[o][1:] != site[o][:-1]])]
    first = first[np.argsort(-gap[first], kind="stable")]
    return pairs[first]


def _certainly_injective(pieces, witnesses: bool = False, folded: bool = False):
    """(p,) True for each piece whose layout provably doesn't overlap itself (False: not known).
    With ``witnesses``, also the proof that some overlap: (ok, witnesses (c, 3) rows of (piece,
    face, face): two faces (global ids, ``piece[0]``) that overlap -- the first and last faces
    around a boundary vertex whose (all positive) faces wind more than once around it; they
    cover the same sector next to it. (Boundary edges that cross are an overlap too, but often
    one far below a pixel of the checks: those islands are left to the raster, which judges
    what shows.) With ``folded`` instead, also (p,) True for each piece shown to overlap itself
    at a vertex: every face positive, and an interior vertex's angles summing to 4 pi or more
    (its fan wound twice), or a boundary vertex's past 2 pi -- an overlap whatever a raster of it
    would show.

    A piecewise-linear map with every triangle positively oriented is locally injective where
    each interior vertex's angles sum to 2 pi and each boundary vertex's to at most 2 pi. It is
    then injective if its boundary loops are simple, don't touch one another, and exactly one of
    them (the outer) runs counter-clockwise: each point is covered by as many layers as the sum
    of the loops' winding numbers around it, which is then 0 or 1. Checked exactly (segment
    pairs found through a grid, tests by orientation signs, touching counted as crossing), so
    this is much cheaper than rastering and misses nothing a raster would find.
    """
    P = len(pieces)
    ok = np.ones(P, dtype=bool)
    none = np.zeros((0, 3), dtype=np.int64)
    if P == 0:
        return (ok, none) if witnesses else (ok, ok.copy()) if folded else ok
    nw = np.array([len(x[2]) for x in pieces], dtype=np.int64)
    woff = np.concatenate([[0], np.cumsum(nw)])
    Fl = np.concatenate([x[1] + woff[i] for i, x in enumerate(pieces)])
    uv = np.concatenate([x[2] for x in pieces]).astype(np.float64)
    fp = np.repeat(np.arange(P), [len(x[1]) for x in pieces])
    wp = np.repeat(np.arange(P), nw)
    finite = np.isfinite(uv).all(axis=1)
    ok[wp[~finite]] = False
    uv = np.where(finite[:, None], uv, 0.0)
    # each piece relative to one of its points: cross products of nearby points stay exact-ish
    uv = uv - uv[woff[:-1]][wp] if len(uv) else uv
    s = _signed_areas(uv, Fl)
    ok[fp[~(s > 0)]] = False
    positive = ok.copy()
    # angle sums
    ang = _corner_angles(uv, Fl)
    total = np.bincount(Fl.reshape(-1), weights=ang.reshape(-1), minlength=len(uv))
    t = edge_topology(Fl)
    ok[fp[t.order[t.start[:-1][t.face_count > 2]] // 3]] = False
    bnd = np.flatnonzero(t.face_count == 1)
    on_b = np.zeros(len(uv), dtype=bool)
    on_b[t.E[bnd].reshape(-1)] = True
    used = np.zeros(len(uv), dtype=bool)
    used[Fl.reshape(-1)] = True
    inner_bad = used & ~on_b & (np.abs(total - 2 * np.pi) > 1e-6)
    bnd_bad = on_b & (total > 2 * np.pi * (1 + 1e-9))
    ok[wp[inner_bad | bnd_bad]] = False
    fold = positive & (np.bincount(wp[inner_bad | bnd_bad], minlength=P) > 0)

    def done(ok, fans):
        return (ok, fans) if witnesses else (ok, fold) if folded else ok

    if len(bnd) == 0:
        return done(ok, none)
    deg = np.bincount(t.E[bnd].reshape(-1), minlength=len(uv))
    ok[wp[on_b & (deg != 2)]] = False
    # boundary half-edges as the faces run them, and each loop's signed area
    corner = t.order[t.start[:-1][bnd]]
    f, k = corner // 3, corner % 3
    ha, hb = Fl[f, k], Fl[f, (k + 1) % 3]
    glob = np.concatenate([np.asarray(x[0], dtype=np.int64) for x in pieces]) if witnesses else None
    fans = none
    if witnesses:
        # a boundary vertex wound more than once: the faces of its boundary edges overlap
        wound = np.flatnonzero(bnd_bad & positive[wp] & (deg == 2))
        f_in = np.full(len(uv), -1, dtype=np.int64)
        f_in[hb] = f
        f_out = np.full(len(uv), -1, dtype=np.int64)
        f_out[ha] = f
        keep = (f_in[wound] >= 0) & (f_out[wound] >= 0) & (f_in[wound] != f_out[wound])
        wound = wound[keep]
        fans = np.stack([wp[wound], glob[f_in[wound]], glob[f_out[wound]]], axis=1)
    n_loops, loop = _components(len(uv), ha, hb)
    contrib = 0.5 * (uv[ha, 0] * uv[hb, 1] - uv[ha, 1] * uv[hb, 0])
    larea = np.bincount(loop[ha], weights=contrib, minlength=n_loops)
    lpiece = np.full(n_loops, -1, dtype=np.int64)
    lpiece[loop[ha]] = wp[ha]
    real = lpiece >= 0
    pos = np.bincount(lpiece[real], weights=(larea[real] > 0).astype(float), minlength=P)
    zero = np.bincount(lpiece[real], weights=(larea[real] == 0).astype(float), minlength=P)
    ok &= (pos == 1) & (zero == 0)
    # segment pairs sharing a grid cell (cells twice a piece's mean boundary edge)
    seg_p = wp[ha]
    length = np.linalg.norm(uv[hb] - uv[ha], axis=1)
    h = 2.0 * np.bincount(seg_p, weights=length, minlength=P) / np.maximum(np.bincount(seg_p, minlength=P), 1)
    h = np.where(h > 0, h, 1.0)[seg_p]
    lo = np.floor(np.minimum(uv[ha], uv[hb]) / h[:, None]).astype(np.int64)
    hi = np.floor(np.maximum(uv[ha], uv[hb]) / h[:, None]).astype(np.int64)
    nx, ny = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    many = nx * ny > 256
    ok[seg_p[many]] = False
    live = np.flatnonzero(ok[seg_p] & ~many)
    if len(live) == 0:
        return done(ok, fans)
    cnt = (nx * ny)[live]
    seg = np.repeat(live, cnt)
    r = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    cx = lo[seg, 0] + r % nx[seg]
    cy = lo[seg, 1] + r // nx[seg]
    cx -= cx.min()
    cy -= cy.min()
    key = (seg_p[seg] * (int(cx.max()) + 1) + cx) * (int(cy.max()) + 1) + cy
    o = np.argsort(key, kind="stable")
    key, seg = key[o], seg[o]
    starts = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1]]))
    size = np.diff(np.concatenate([starts, [len(key)]]))
    # every pair within a cell: element i of a cell pairs with the ones after it
    pos_in = np.arange(len(key)) - np.repeat(starts, size)
    after = np.repeat(size, size) - pos_in - 1
    if int(after.sum()) > 5_000_000:
        ok[:] = False
        return done(ok, fans)
    i = np.repeat(np.arange(len(key)), after)
    j = i + 1 + (np.arange(len(i)) - np.repeat(np.cumsum(after) - after, after))
    A, B = seg[i], seg[j]
    share = (ha[A] == ha[B]) | (ha[A] == hb[B]) | (hb[A] == ha[B]) | (hb[A] == hb[B])
    A, B = A[~share], B[~share]

    def orient(p, q, r_):
        return (q[:, 0] - p[:, 0]) * (r_[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r_[:, 0] - p[:, 0])

    p1, p2, q1, q2 = uv[ha[A]], uv[hb[A]], uv[ha[B]], uv[hb[B]]
    o1, o2 = orient(p1, p2, q1), orient(p1, p2, q2)
    cross = (o1 * o2 <= 0) & (orient(q1, q2, p1) * orient(q1, q2, p2) <= 0)
    # collinear segments meet only where their extents overlap
    lo_p, hi_p = np.minimum(p1, p2), np.maximum(p1, p2)
    lo_q, hi_q = np.minimum(q1, q2), np.maximum(q1, q2)
    overlap = (np.maximum(lo_p, lo_q) <= np.minimum(hi_p, hi_q)).all(axis=1)
    cross &= ~((o1 == 0) & (o2 == 0)) | overlap
    ok[seg_p[A[cross]]] = False
    return done(ok, fans)


def _overlapping_pieces(corner_uv, flat, resolution, frame=None):
    """Pieces with a triangle that shares a pixel centre with another triangle.

    Returns {piece index: [overlapping face pairs of the piece, all its overlapping faces]}.
    frame: (origin, scale) of the pixel grid, by default the layout's own (layout_transform).

    Works on the rasteriser's row spans: sorted by (row, first column), a span overlaps an
    earlier one of its row iff it starts before the furthest end seen so far in that row.
    """
    from .raster import layout_transform, spans

    piece_of_face = np.empty(len(corner_uv), dtype=np.int64)
    for i, x in enumerate(flat):
        piece_of_face[x[0]] = i
    origin, scale = frame if frame is not None else layout_transform(corner_uv, resolution)
    chunks = list(spans((corner_uv - origin) * scale, resolution))
    if not chunks:
        return {}
    tri, row, c0, c1 = (np.concatenate(x) for x in zip(*chunks))
    stride = resolution + 1
    # by (row, first column): one stable sort of one int64 key, ~3x faster than lexsort
    order = np.argsort(row * stride + c0, kind="stable")
    tri, row, c0, c1 = tri[order], row[order], c0[order], c1[order]
    n = len(tri)
    if n == 0:  # (spans in chunks, all of them empty: zero-area pieces cover no centre)
        return {}
    # running max of (row, end) with the index of the span that reached it
    key = (row * stride + c1) * n + np.arange(n)
    run = np.maximum.accumulate(key)
    prev = np.empty(n, dtype=np.int64)
    prev[0] = -1
    prev[1:] = run[:-1]
    hit = (prev >= 0) & (prev // n > row * stride + c0)
    a, b = tri[hit], tri[prev[hit] % n]
    out = {}
    for fa, fb in zip(a.tolist(), b.tolist()):
        pa, pb = int(piece_of_face[fa]), int(piece_of_face[fb])
        if pa == pb:  # one island over itself
            rec = out.setdefault(pa, [[], set()])
            rec[0].append((fa, fb))
            rec[1].update((fa, fb))
        else:  # (packing keeps islands apart, so this is only a safety net)
            out.setdefault(pa, [[], set()])[1].add(fa)
            out.setdefault(pb, [[], set()])[1].add(fb)
    return out


def _overlaps_alone(pieces, resolution):
    """Per piece, None or [overlapping face pairs, all its overlapping faces] (global face ids,
    ``piece[0]``) when the piece, rastered alone with its bounding square filling a grid of
    ``resolution`` pixels, has a pixel centre covered twice (the faces in the piece's order):
    the finest any packing at that resolution shows it (a crossing of two boundary edges far
    below a pixel there is left, as by every raster). All None for a resolution of 0."""
    out = []
    if not resolution:
        return [None] * len(pieces)
    for faces, Fl, uv_l, *_ in pieces:
        hit = _overlapping_pieces(uv_l[Fl], [(np.arange(len(faces)),)], resolution).get(0)
        out.append(None if hit is None else [[(int(faces[a]), int(faces[b])) for a, b in hit[0]],
                                             faces[sorted(hit[1])]])
    return out


def _split_disconnected(flat, links, joined, degenerate, m):
    """The pieces of ``flat`` with those whose faces no longer connect (through joined links)
    replaced by their parts, each keeping its share of the layout."""
    _, comp = face_components(m, links, joined)
    out = []
    for x in flat:
        faces, Fl, uv_l = x[0], x[1], x[2]
        c = comp[faces]
        if (c == c[0]).all():
            out.append(x)
            continue
        for lab in np.unique(c):
            idx = np.flatnonzero(c == lab)
            w, Fp = np.unique(Fl[idx], return_inverse=True)
            Fp = Fp.reshape(-1, 3)
            uv = uv_l[w]
            solid = Fp[~degenerate[faces[idx]]]
            out.append((faces[idx], Fp, uv, x[3], _n_flipped(uv, solid) if len(solid) else 0, x[5]))
    return out


class _LinkIndex:
    """The links of each face (as the first face of the link), so that a piece's own links are
    found in time proportional to the piece, not to the mesh: the repair cuts hundreds of
    small pieces per round on a mesh of many parts."""

    def __init__(self, links, m):
        self.f1, self.f2 = links.a // 3, links.b // 3
        self.edge = links.edge
        self.order = np.argsort(self.f1, kind="stable")
        self.start = np.concatenate([[0], np.cumsum(np.bincount(self.f1, minlength=m))])
        self.local = np.full(m, -1, dtype=np.int64)  # scratch, -1 outside the piece being read

    def inside(self, faces, joined):
        """Link ids (sorted) joining two faces of ``faces`` through a joined edge, and both
        faces' positions in ``faces``."""
        lo, hi = self.start[faces], self.start[faces + 1]
        count = hi - lo
        total = int(count.sum())
        offset = np.repeat(lo - np.cumsum(count) + count, count)
        ids = np.sort(self.order[offset + np.arange(total)])
        self.local[faces] = np.arange(len(faces))
        a, b = self.local[self.f1[ids]], self.local[self.f2[ids]]
        self.local[faces] = -1
        keep = (b >= 0) & joined[self.edge[ids]]
        return ids[keep], a[keep], b[keep]


def _connected_parts(faces, links, joined, m, index: _LinkIndex | None = None):
    """The connected parts (face sets) of the piece ``faces``, through its joined links."""
    return _connected_parts_many([faces], links, joined, m, index)[0]


def _connected_parts_many(pieces, links, joined, m, index: _LinkIndex | None = None):
    """``_connected_parts`` of each of the disjoint ``pieces``, all in one pass: a list of each
    piece's parts, ordered by their first face in the piece, faces in piece order."""
    if any(len(p) == 0 for p in pieces):
        full = [i for i, p in enumerate(pieces) if len(p)]
        parts = dict(zip(full, _connected_parts_many([pieces[i] for i in full], links, joined, m, index)))
        return [parts.get(i, []) for i in range(len(pieces))]
    if not pieces:
        return []
    index = index or _LinkIndex(links, m)
    faces = np.concatenate(pieces)
    _, a, b = index.inside(faces, joined)
    sizes = np.array([len(p) for p in pieces])
    piece = np.repeat(np.arange(len(pieces)), sizes)
    same = piece[a] == piece[b]  # the pieces are disjoint: a link between two is not theirs
    k, lab = _components(len(faces), a[same], b[same])
    # labels follow the first node of each component, and pieces are contiguous: each piece's
    # parts get consecutive labels, in order of their first face
    order = np.argsort(lab, kind="stable")
    parts = [faces[p] for p in np.split(order, np.cumsum(np.bincount(lab, minlength=k))[:-1])]
    first_label = np.minimum.reduceat(lab, np.cumsum(sizes) - sizes)
    n_parts = np.diff(np.append(first_label, k))
    out, at = [], 0
    for p, n in zip(pieces, n_parts.tolist()):
        out.append([p] if n == 1 else parts[at:at + n])
        at += n
    return out


def _isolate_faces(faces, offenders, links, joined, m, index: _LinkIndex | None = None):
    """Cut every joined edge of the ``offenders`` faces within the piece ``faces``; return the
    piece's connected parts (each offender becomes an island of its own)."""
    index = index or _LinkIndex(links, m)
    ids, a, b = index.inside(faces, joined)
    off = np.isin(faces, offenders)
    joined[links.edge[ids[off[a] | off[b]]]] = False
    return _connected_parts(faces, links, joined, m, index)


def _crushed_region(V, F, piece, links, joined, degenerate, index, scale: float, max_share: float):
    """(f,) bool over a flipped piece's faces: the patches its layout crushes, around its
    flipped faces -- each flipped face and the faces joined to it whose UV/3D area scale is
    under ``scale`` x the piece's median, one ring of faces more -- or None when they hold
    more than ``max_share`` of the piece's faces (a limb the conformal map shrinks: a split
    across it, not a patch cut off, is the fix)."""
    faces, Fl, uv = piece[0], piece[1], piece[2]
    solid = ~degenerate[faces]
    s = _signed_areas(uv, Fl)
    if s[solid].sum() < 0:
        s = -s
    flipped = solid & ~(s > 0)
    if not flipped.any() or not np.isfinite(s[solid]).all():
        return None
    area = face_geometry(V, F[faces]).area
    ratio = np.where(solid, np.abs(s) / np.where(solid, area, 1.0), np.inf)
    low = flipped | (solid & (ratio < scale * np.median(ratio[solid]))) | ~solid
    _, a, b = index.inside(faces, joined)
    both = low[a] & low[b]
    k, lab = _components(len(faces), a[both], b[both])
    region = np.isin(lab, np.unique(lab[flipped]))
    core = region.copy()
    region[a[core[b]]] = True  # one ring more
    region[b[core[a]]] = True
    if region.sum() > max_share * len(faces) or region.all():
        return None
    return region


SPLIT_MIN_SHARE = 0.25


def _slit_wound_fans(piece, links, joined, degenerate, corner_link) -> int:
    """Cut one edge into the piece at each boundary vertex whose fan of faces winds past 2 pi
    in its layout (LSCM's free boundary folding over a concave corner): the edge in the middle
    of the fan, by angle, when it leads to an interior vertex. Updates ``joined``; returns the
    number of edges cut."""
    faces, Fl, uv = piece[0], piece[1], piece[2]
    solid = ~degenerate[faces]
    if not np.isfinite(uv[Fl[solid]]).all():
        return 0
    ang = _corner_angles(uv, Fl)
    ang = np.where(solid[:, None], ang, 0.0)
    total = np.bincount(Fl.reshape(-1), weights=ang.reshape(-1), minlength=len(uv))
    t = edge_topology(Fl)
    on_b = np.zeros(len(uv), dtype=bool)
    on_b[t.E[t.face_count == 1].reshape(-1)] = True
    cut = 0
    for v in np.flatnonzero(on_b & (total > 2 * np.pi * (1 + 1e-9))):
        fk = np.argwhere(Fl == v)  # (face, corner) at v
        nxt = {int(Fl[f, (k + 1) % 3]): (int(f), int(k)) for f, k in fk}  # keyed by p of (v, p, q)
        q_of = {int(Fl[f, (k + 2) % 3]) for f, k in fk}
        starts = [key for key in nxt if key not in q_of]  # p of the fan's first face
        if len(starts) != 1 or len(nxt) != len(fk):
            continue
        fan, p = [], starts[0]
        while p in nxt and len(fan) < len(fk):
            f, k = nxt[p]
            fan.append((f, k))
            p = int(Fl[f, (k + 2) % 3])
        if len(fan) != len(fk) or len(fan) < 2:
            continue
        run = np.cumsum([ang[f, k] for f, k in fan])
        j = min(int(np.searchsorted(run, run[-1] / 2)), len(fan) - 2)
        f, k = fan[j]
        if on_b[Fl[f, (k + 2) % 3]]:
            continue  # the middle edge runs to the boundary: cutting it would split the piece
        link = corner_link[3 * faces[f] + (k + 2) % 3]  # the half-edge q -> v of face f
        if link >= 0 and joined[links.edge[link]]:
            joined[links.edge[link]] = False
            cut += 1
    return cut


def _split_faces(V, F, faces, links, joined, seeds=(None, None), balance: bool = False,
                 index: _LinkIndex | None = None):
    """Split an island in two between two seed faces, along the level set of (graph distance
    over face centroids to the first seed - to the second): 0, or with ``balance`` the level
    nearest 0 that gives each side at least a quarter of the faces. Cuts the edges between the
    parts in ``joined``. Returns the parts' face sets.

    seeds: global face ids; a missing second seed is the face farthest from the first, a
    missing first seed the face farthest from an arbitrary one."""
    from scipy.sparse.csgraph import dijkstra as _dijkstra

    index = index or _LinkIndex(links, len(F))
    ids, a, b = index.inside(faces, joined)
    e_ids = links.edge[ids]

    def local(f):  # a global face id's position in the piece (-1: not in it)
        at = np.flatnonzero(faces == f)
        return int(at[0]) if len(at) else -1

    cen = V[F[faces]].mean(axis=1)
    w = np.linalg.norm(cen[a] - cen[b], axis=1)
    w = w + 1e-12 * (float(w.mean()) if len(w) else 0.0)  # no zero weights, whatever the units
    # exact path sums (ties.py): faces the geometry puts as far from both seeds are as far to
    # the bit, and the bisector puts them on one side whatever the machine's last bit
    w = exact_sum_costs(w)
    n = len(faces)
    G = weighted_graph(n, a, b, w)
    if seeds[0] is None:
        d0 = _dijkstra(G, indices=0)
        s0 = int(np.argmax(tie_key(np.where(np.isfinite(d0), d0, -1))))
    else:
        s0 = local(seeds[0])
    d1 = _dijkstra(G, indices=s0)
    if seeds[1] is None or local(seeds[1]) == s0:
        s1 = int(np.argmax(tie_key(np.where(np.isfinite(d1), d1, -1))))
    else:
        s1 = local(seeds[1])
    if s1 == s0:
        s1 = (s0 + 1) % n
    d2 = _dijkstra(G, indices=s1)
    # the bisector of the two seeds (d1 = d2), with balance moved along d1 - d2 as far as it
    # takes for each side to get at least a quarter of the faces: the plain bisector can leave
    # a tenth of a body on one side where the faces are coarse, and peeling a tenth off per
    # round takes the repair ten rounds, not two or three
    both = np.isfinite(d1) & np.isfinite(d2)
    t = np.full(len(d1), np.inf)  # unreachable from s0: s1's side
    t[np.isfinite(d1) & ~np.isfinite(d2)] = -np.inf
    t[both] = d1[both] - d2[both]
    level = 0.0
    if balance and both.any():
        # quantiles over the faces reachable from both (infinite ones would make them NaN)
        lo, hi = np.quantile(t[both], [SPLIT_MIN_SHARE, 1 - SPLIT_MIN_SHARE])
        level = float(np.clip(0.0, lo, hi))
    side = t > level  # True: nearer s1
    side[s0], side[s1] = False, True
    joined[e_ids[side[a] != side[b]]] = False
    # ties in distance can leave a half in several pieces: return connected parts
    same = side[a] == side[b]
    k, lab = _components(n, a[same], b[same])
    order = np.argsort(lab, kind="stable")
    cuts = np.cumsum(np.bincount(lab, minlength=k))[:-1]
    return [faces[p] for p in np.split(order, cuts)]


def _corner_angles(uv, F) -> np.ndarray:
    """(f, 3) signed angle of each face's corners in the layout uv (n, 2) (negative where the
    face is flipped): summed around a vertex, how far its faces wind."""
    # column by column: numpy is slow on rows of length 2 and 3 (3-4x; the same bits)
    X, Y = uv[:, 0][F], uv[:, 1][F]
    out = np.empty(F.shape)
    for k in range(3):
        i, j, l = k, (k + 1) % 3, (k + 2) % 3
        ux, uy = X[:, j] - X[:, i], Y[:, j] - Y[:, i]
        wx, wy = X[:, l] - X[:, i], Y[:, l] - Y[:, i]
        out[:, k] = np.arctan2(ux * wy - uy * wx, ux * wx + uy * wy)
    return out


def _signed_areas(uv, F):
    # column by column (4x faster than gathering (f, 2) rows; the same bits)
    x, y = uv[:, 0], uv[:, 1]
    x0, y0 = x[F[:, 0]], y[F[:, 0]]
    return 0.5 * ((x[F[:, 1]] - x0) * (y[F[:, 2]] - y0) - (y[F[:, 1]] - y0) * (x[F[:, 2]] - x0))


def _n_flipped(uv, F):
    s = _signed_areas(uv, F)
    if not np.isfinite(s).all():
        return len(F)
    sign = 1.0 if s.sum() >= 0 else -1.0
    return int((s * sign <= 0).sum())


def _isometric_triangle(Vl, tri):
    p0, p1, p2 = Vl[tri]
    e1, e2 = p1 - p0, p2 - p0
    l1 = np.linalg.norm(e1)
    x = e2 @ e1 / l1 if l1 > 0 else 0.0
    y = np.linalg.norm(np.cross(e1, e2)) / l1 if l1 > 0 else 0.0
    return np.array([[0.0, 0.0], [l1, 0.0], [x, y]])


def _solve_faces(V, F, degenerate):
    """The faces (k, 3) a flattening solves for -- F's non-degenerate ones, every T-junction
    closed -- the face of F (k,) each came from, and the T-junctions closed: (j, 4) rows
    (m, a, b, y) and (j,) t, m at a + t (b - a) in 3D, y the far corner of the face across a-b.

    V (n, 3), F (m, 3), degenerate (m,) bool (faces degenerate in 3D: no solve can weigh them).
    A degenerate face (a, b, m) has its third vertex m on its longest edge a-b. Left out of the
    solve, it would leave a crack there: the face g = (b, a, y) across a-b on one side, the
    faces ending at m on the other, joined only at a and b -- a free boundary inside the
    surface, which a conformal map opens or folds over (100 such slivers took a 5,120-face
    sphere from 3 islands to 42: every fold is an overlap the repair splits). So g is split at m
    into (b, m, y) and (m, a, y) for the solve instead: the surface is whole again and m is
    laid out between a and b. g keeps its own corners in the layout (its UVs are a, b, y's),
    so a straight edge a-b in the layout: ``_close_t_junctions`` then puts m on it.

    Only clean T-junctions: each of the sliver's edges glued to exactly one other face, none of
    them degenerate, each g split once. Chains of slivers (the wine rack's runs of 2-3 along a
    slat) are left out of the solve as before: closed one by one they put some m far off its
    edge, and moving it back tore the faces around it (measured: distortion 0.029 -> 0.11).
    """
    F = np.asarray(F, dtype=np.int64)
    src = np.arange(len(F))
    none = (np.zeros((0, 4), dtype=np.int64), np.zeros(0))
    keep = ~degenerate
    if not degenerate.any():
        return F, src, none
    # half-edges of the faces touching a degenerate face's vertices (the only ones looked up)
    hot = np.zeros(int(F.max()) + 1, dtype=bool)
    hot[F[degenerate].reshape(-1)] = True
    near = np.flatnonzero(hot[F].any(axis=1))
    half, count = {}, {}
    for f, c in zip(near.tolist(), F[near].tolist()):
        for k in range(3):
            h = (c[k], c[(k + 1) % 3])
            half[h] = f
            count[h] = count.get(h, 0) + 1
    split, junctions, added, added_src = set(), [], [], []
    for d in np.flatnonzero(degenerate).tolist():
        c = F[d].tolist()
        across = []
        for k in range(3):
            h = (c[(k + 1) % 3], c[k])
            across.append(half.get(h) if count.get(h, 0) == 1 and count.get(h[::-1], 0) == 1 else None)
        if any(g is None or g == d or degenerate[g] for g in across) or len(set(c)) < 3:
            continue
        lens = [float(((V[c[(k + 1) % 3]] - V[c[k]]) ** 2).sum()) for k in range(3)]
        k = int(np.argmax(lens))
        a, b, m = c[k], c[(k + 1) % 3], c[(k + 2) % 3]
        g = across[k]
        if g in split:
            continue
        cg = F[g].tolist()
        j = cg.index(b)
        y = cg[(j + 2) % 3]
        if cg[(j + 1) % 3] != a or y == m:
            continue
        split.add(g)
        ab = V[b] - V[a]
        den = float(ab @ ab)
        junctions.append((m, a, b, y, float((V[m] - V[a]) @ ab / den) if den > 0 else 0.5))
        added += [(b, m, y), (m, a, y)]
        added_src += [g, g]
    if not split:
        return F[keep], src[keep], none
    keep[list(split)] = False
    S = np.concatenate([F[keep], np.array(added, dtype=np.int64)])
    J = np.array([j[:4] for j in junctions], dtype=np.int64)
    return S, np.concatenate([src[keep], np.array(added_src, dtype=np.int64)]), (J, np.array([j[4] for j in junctions]))


# how far a T-junction's middle vertex is laid off its edge, as a share of the edge: enough for
# the zero-area sliver to stay positive in float32 UVs, too little to change any measure
SLIVER_LIFT = 1e-4


def _close_t_junctions(uv, junctions) -> None:
    """Put each T-junction's middle vertex on the edge it lies on (``_solve_faces``), in place:
    uv (n, 2), junctions ((j, 4) rows (m, a, b, y), (j,) t): uv[m] = uv[a] + t (uv[b] - uv[a]),
    then ``SLIVER_LIFT`` x |ab| off the line, away from y.

    The face across a-b keeps a straight edge there in any layout, while the solve lays m out
    by its own faces, a little off that line: to one side the sliver opens (harmless), to the
    other the faces at m overlap the face across (measured: every island of a sphere with 100
    slivers overlapped). On the line nothing overlaps; a hair off it, away from the face
    across, the sliver keeps a positive orientation once positions and UVs are rounded to
    float32 (a GLB file), where it may no longer be degenerate (exactly on the line, a GLB of
    craft_speederd re-scored with one such face flipped)."""
    J, t = junctions
    if len(J) == 0:
        return
    m, a, b, y = J[:, 0], J[:, 1], J[:, 2], J[:, 3]
    ok = np.isfinite(uv[a]).all(axis=1) & np.isfinite(uv[b]).all(axis=1) & np.isfinite(uv[y]).all(axis=1)
    m, a, b, y, t = m[ok], a[ok], b[ok], y[ok], t[ok]
    ab = uv[b] - uv[a]
    left = np.stack([-ab[:, 1], ab[:, 0]], axis=1)  # ab turned left
    y_side = np.sign(ab[:, 0] * (uv[y, 1] - uv[a, 1]) - ab[:, 1] * (uv[y, 0] - uv[a, 0]))
    uv[m] = uv[a] + t[:, None] * ab - (SLIVER_LIFT * y_side)[:, None] * left


def _flatten_island(Vl, Fl, degenerate, opt: UnwrapOptions, level: int = 0, cache=None):
    """UVs (w, 2) for one island's local vertices, oriented counter-clockwise.

    Vl (w, 3), Fl (f, 3) local indices, degenerate (f,) faces degenerate in 3D (they are left
    out of the solve; their vertices are placed afterwards). Returns (uv, used_fallback).
    """
    uv = np.full((len(Vl), 2), np.nan)
    solid, _, junctions = _solve_faces(Vl, Fl, degenerate)
    if len(solid) == 0:
        # an island made only of degenerate faces: lay its points along its longest direction
        c = Vl - Vl.mean(axis=0)
        d = np.linalg.svd(c, full_matrices=False)[2][0] if len(Vl) > 1 else np.zeros(3)
        uv[:, 0] = c @ d
        uv[:, 1] = 0.0
        return uv, False
    used, Fs = np.unique(solid, return_inverse=True)
    Fs = Fs.reshape(-1, 3)
    Vs = Vl[used]
    fell_back = False
    if len(Fs) == 1:
        uvs = _isometric_triangle(Vs, Fs[0])
    else:
        uvs, fell_back = _flatten_solid(Vs, Fs, opt, level, cache)
    uv[used] = uvs
    _close_t_junctions(uv, junctions)
    if len(used) < len(Vl):
        _place_leftovers(Vl, Fl, uv)
    return uv, fell_back


# Flattening methods, tried in this order until one gives no flipped face. A piece that
# overlaps itself under ARAP is flattened again from LSCM on (see unwrap's repair loop).
FLATTEN_LEVELS = ("arap", "lscm", "lscm+untangled", "lscm+filled", "tutte+slim", "tutte")


def _flatten_solid(Vs, Fs, opt: UnwrapOptions, level: int = 0, cache=None):
    """UVs for a connected piece of non-degenerate faces; returns (uv, used_fallback)."""
    planar = _planar_layout(Vs, Fs)
    if planar is not None and level == 0:
        return planar, False
    first = level if opt.method == "arap" else max(level, 1)
    cache = {} if cache is None else cache  # solves already made for this piece, by level name
    if not opt.fallbacks:
        uv = _flatten_with(FLATTEN_LEVELS[first], Vs, Fs, opt, cache)
        if uv is not None and np.isfinite(uv).all():
            return _orient(uv, Fs), False
    for k in range(first, len(FLATTEN_LEVELS)):
        if FLATTEN_LEVELS[k].startswith("tutte") and not opt.tutte_fallbacks:
            break
        uv = _flatten_with(FLATTEN_LEVELS[k], Vs, Fs, opt, cache)
        if uv is not None and _n_flipped(uv, Fs) == 0 and _sane_stretch(uv, Vs, Fs):
            # fallbacks (Tutte's maps above all) are flip-free but can stretch a piece far more
            # than splitting it would: past the bar (_fallback_bar: fallback_max_distortion, or
            # the noise floor on a noisy surface, where split pieces would fold again) the
            # piece is left to the repair loop
            if k > first and _distortion(uv, Vs, Fs) > _fallback_bar(Vs, Fs, opt, cache, first):
                continue
            if k > first and opt.method == "arap" and _texel_off(uv, Vs, Fs) > opt.fallback_max_texel_off:
                # a fallback that keeps angles but not areas (Tutte's above all) smears a
                # texture over much of the piece: the repair splits the piece instead
                continue
            return _orient(uv, Fs), k > first
    # nothing is flip-free: the least bad layout we have, with at least one face flipped so
    # that the repair loop splits the piece
    tried = [uv for uv in (cache.get(n) for n in FLATTEN_LEVELS) if uv is not None]
    if tried:
        flipped = [uv for uv in tried if _n_flipped(uv, Fs) > 0]
        if flipped:
            return _orient(min(flipped, key=lambda uv: (not _sane_stretch(uv, Vs, Fs), _n_flipped(uv, Fs))), Fs), True
        return _flip_smallest(_orient(tried[0], Fs), Fs), True
    return _orient(_planar_projection(Vs), Fs), True


def _texel_off(uv, Vs, Fs) -> float:
    """Share of one piece's 3D area whose UV/3D area ratio is off 2x from the piece's
    (metrics.texel_stretch's texel_off_2x for the piece alone; zero-UV-area faces are off)."""
    a3 = face_geometry(Vs, Fs).area
    auv = np.abs(_signed_areas(uv, Fs))
    t3, tuv = float(a3.sum()), float(auv.sum())
    if not (t3 > 0 and tuv > 0):
        return 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (auv / tuv) / (a3 / t3)
    off = ~((r >= 0.5) & (r <= 2.0)) & (a3 > 0)
    return float(a3[off].sum() / t3)


def _fallback_bar(Vs, Fs, opt, cache, first) -> float:
    """The most distortion a fallback map may have: fallback_max_distortion, or, on a surface
    where the first solve itself is that distorted (noise: every piece folds somewhere and
    splitting can't get below the noise), fallback_max_ratio x the first solve's, up to
    fallback_noise_cap. The noise is the first solve's median face distortion: spread over the
    whole surface it is noise, piled on a few faces it is a collapse that splitting fixes.""" 
    first_uv = cache.get(FLATTEN_LEVELS[first])
    if first_uv is None or not np.isfinite(first_uv).all():
        return opt.fallback_max_distortion
    noise = _distortion(first_uv, Vs, Fs, median=True)
    if _rough(Vs, Fs):
        # on a rough surface the median at the piece's scale is no measure of the noise: a
        # sphere with 2% noise opened by a short cut spans decades of scale, and its median
        # face swung from 0.33 to 0.08 with the cut (one island, or 1,100). Each face at its
        # own scale it stays at 1.0. (Not on smooth pieces: there a collapsed limb, not
        # noise, is what makes faces anisotropic, and is split)
        noise = max(noise, _distortion(first_uv, Vs, Fs, median=True, local=True))
    noise = min(opt.fallback_max_ratio * noise, opt.fallback_noise_cap)
    return max(opt.fallback_max_distortion, noise)


# a piece is rough (noise, a scan) when the median angle between neighbouring faces is over
# this many degrees: 45 on a sphere with 2% radial noise, 34 with 1%; smooth bodies ~5-10
ROUGH_DIHEDRAL_DEG = 30.0


def _rough(Vs, Fs) -> bool:
    """Whether the median angle between the normals of neighbouring faces of the piece Vs (n, 3),
    Fs (f, 3) exceeds ROUGH_DIHEDRAL_DEG."""
    t = edge_topology(Fs)
    two, c1, c2 = t.manifold_pairs()
    if len(two) == 0:
        return False
    n = np.cross(Vs[Fs[:, 1]] - Vs[Fs[:, 0]], Vs[Fs[:, 2]] - Vs[Fs[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    cos = np.clip((n[c1 // 3] * n[c2 // 3]).sum(axis=1), -1.0, 1.0)
    return bool(np.median(cos) < np.cos(np.radians(ROUGH_DIHEDRAL_DEG)))


def _distortion(uv, Vs, Fs, median: bool = False, local: bool = False) -> float:
    """The paper's area-weighted |s1^2 - s2^2| of one piece's layout (scaled to its 3D area);
    with ``median``, the area-weighted median face's instead of the mean: what most of the
    surface has (noise spreads distortion everywhere; a collapse piles it on a few faces);
    with ``local``, each face at its own area scale (|s1^2 - s2^2| / (s1 s2) = |s1/s2 - s2/s1|):
    its anisotropy alone, whatever the map does to areas elsewhere."""
    from .metrics import jacobians, singular_values

    geo = face_geometry(Vs, Fs)
    ok = ~geo.degenerate
    if not ok.any():
        return 0.0
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        s1, s2, _ = singular_values(jacobians(geo, _area_matched(uv, Vs, Fs)[Fs]))
        d = np.abs(s1**2 - s2**2)
        if local:
            d = d / (s1 * s2)
    if median:
        d, w = np.nan_to_num(d[ok], nan=np.inf), geo.area[ok]
        o = np.argsort(d)
        c = np.cumsum(w[o])
        return float(d[o][min(int(np.searchsorted(c, c[-1] / 2)), len(o) - 1)])
    return float(np.nansum(np.where(ok, d * geo.area, 0.0)) / geo.area[ok].sum())


def _flip_smallest(uv, Fs):
    """A flip-free layout marked for splitting: the vertices of its most shrunken face are
    mirrored through that face's first edge (the repair loop splits from there)."""
    s = _signed_areas(uv, Fs)
    f = Fs[int(np.argmin(s))]
    uv = uv.copy()
    a, b, c = uv[f[0]], uv[f[1]], uv[f[2]]
    e = (b - a) / max(float(np.linalg.norm(b - a)), 1e-300)
    p = c - a
    uv[f[2]] = a + 2 * (p @ e) * e - p
    return uv


def _flatten_with(name, Vs, Fs, opt, cache):
    import igl

    if name in cache:
        return cache[name]
    uv = None
    if name == "lscm":
        uv = _lscm(Vs, Fs)
    elif name == "lscm+untangled":
        # a few flipped faces in an otherwise good map (slivers, a fold at one vertex): relaid
        # locally, the rest of the map kept -- far cheaper than splitting the piece, and no
        # extra island
        start = _flatten_with("lscm", Vs, Fs, opt, cache)
        if start is not None and np.isfinite(start).all():
            uv = _untangle(_orient(start, Fs), Vs, Fs, opt.untangle_max_share)
    elif name == "lscm+filled":
        # LSCM's free boundary folds most easily around holes: closed by fill faces (dropped
        # afterwards), they stay open and flat. Only worth a solve when there are holes.
        filled = _filled_cached(Vs, Fs, cache)
        uvf = _lscm(*filled) if filled is not None else None
        uv = None if uvf is None else uvf[: len(Vs)]
    elif name == "arap":
        start = _flatten_with("lscm", Vs, Fs, opt, cache)
        if start is not None and opt.arap_iterations > 0:
            # ARAP's local-global iterations don't rescale well: started from a layout smaller
            # or larger than the surface they stall far from the isometry. Match areas first.
            uv = _arap(Vs, Fs, _area_matched(start, Vs, Fs), opt.arap_iterations)
        else:
            uv = start
    elif name == "tutte":
        # Tutte's embedding is a bijection only for a disk: holes are closed first (a fan
        # around a new vertex each), and their fill faces dropped afterwards
        filled = _filled_cached(Vs, Fs, cache)
        Vf, Ff = filled if filled is not None else (Vs, Fs)
        uvf = _tutte(Vf, Ff)
        cache["tutte_filled"] = (Vf, Ff, uvf)
        uv = None if uvf is None else uvf[: len(Vs)]
    elif name == "tutte+slim":
        # Tutte's embedding is flip-free on a disk; SLIM then lowers distortion keeping it so
        # (on the hole-filled piece: the fill faces keep holes from folding over the surface)
        start = _flatten_with("tutte", Vs, Fs, opt, cache)
        Vf, Ff, startf = cache["tutte_filled"]
        iterations = min(opt.slim_iterations, max(3, opt.slim_iterations * opt.slim_max_faces // max(len(Ff), 1)))
        # SLIM's few iterations take a Tutte map's distortion down by 2-3x, not more (measured
        # on makehuman pieces): from far past fallback_max_distortion it can't get under it, so
        # don't try (on a noisy surface the bare Tutte map may still pass the noise bar)
        if (start is not None and _n_flipped(startf, Ff) == 0 and opt.slim_iterations > 0
                and len(Ff) <= opt.slim_cap_faces
                and _distortion(start, Vs, Fs) <= 3 * opt.fallback_max_distortion):
            try:
                sd = igl.slim_precompute(
                    np.asfortranarray(Vf), np.asfortranarray(Ff.astype(np.int32)), np.asfortranarray(startf),
                    igl.MappingEnergyType.SYMMETRIC_DIRICHLET, np.zeros(0, dtype=np.int32), np.zeros((0, 2)), 0.0,
                )
                uv = np.asarray(igl.slim_solve(sd, iterations))[: len(Vs), :2]
                if not np.isfinite(uv).all():
                    uv = None
            except Exception:
                uv = None
    cache[name] = uv
    return uv


def _planar_layout(Vs, Fs, cos_tol: float = 1e-7):
    """Exact isometric layout of a flat island (all normals within ~0.03 deg): its projection
    onto its own plane. None if the island is not flat or the projection folds."""
    n = np.cross(Vs[Fs[:, 1]] - Vs[Fs[:, 0]], Vs[Fs[:, 2]] - Vs[Fs[:, 0]])
    total = n.sum(axis=0)
    norm = np.linalg.norm(total)
    lengths = np.linalg.norm(n, axis=1)
    if norm <= 0 or (lengths <= 0).any():
        return None
    axis = total / norm
    if ((n @ axis) / lengths < 1.0 - cos_tol).any():
        return None
    helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    uv = np.stack([Vs @ u, Vs @ v], axis=1)
    return uv if _n_flipped(uv, Fs) == 0 and _signed_areas(uv, Fs).sum() > 0 else None


def _sane_stretch(uv, Vs, Fs, limit: float = 1e3) -> bool:
    """False for a broken solve: some face stretched over ``limit`` times (after matching the
    layout's area to the surface's), e.g. one vertex flung far away."""
    from .metrics import jacobians, singular_values

    geo = face_geometry(Vs, Fs)
    ok = ~geo.degenerate
    if not ok.any():
        return True
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        s1, s2, _ = singular_values(jacobians(geo, _area_matched(uv, Vs, Fs)[Fs]))
        worst = np.nanmax(np.where(ok, np.maximum(s1, 1.0 / np.maximum(s2, 1e-300)), 0.0))
    return bool(np.isfinite(worst) and worst < limit)


def _area_matched(uv, Vs, Fs):
    """uv scaled about its centroid so its total (unsigned) area equals the 3D area."""
    a_uv = float(np.abs(_signed_areas(uv, Fs)).sum())
    a_3d = float(face_geometry(Vs, Fs).area.sum())
    if a_uv <= 0 or a_3d <= 0:
        return uv
    c = uv.mean(axis=0)
    return c + (uv - c) * np.sqrt(a_3d / a_uv)


def _lscm(Vs, Fs):
    import igl

    b = _far_boundary_pair(Vs, Fs)
    d = float(np.linalg.norm(Vs[b[0]] - Vs[b[1]])) or 1.0
    try:
        uv, _ = igl.lscm(Vs, Fs, b, np.array([[0.0, 0.0], [d, 0.0]]))
    except Exception:
        return None
    uv = np.asarray(uv)
    if uv.shape != (len(Vs), 2) or not np.isfinite(uv).all() or np.abs(_signed_areas(uv, Fs)).sum() <= 0:
        return None
    return uv


# ARAP's working scale: each piece's mean edge length (a power of two keeps rescaling exact).
# Measured on the corpus against the mean edge at 1 (dynamics at full weight): median
# distortion 0.026 against 0.036, the same islands
ARAP_EDGE = 2.0**-8


def _arap(Vs, Fs, uv0, iterations, scale=None):
    """``iterations`` of ARAP from uv0 (n, 2); None when the solve fails.

    libigl's ARAP without pins needs its dynamics term (an inertia that keeps the global step
    well posed), whose weight against the elastic energy grows with the square of the mesh's
    units: in millimetres the iterations would barely move, in kilometres the term vanishes.
    So each piece is solved at a scale where its mean edge is ``ARAP_EDGE``, small enough for
    the inertia to be negligible, and scaled back: the same surface in other units gets the
    same layout, scaled. scale (n,): each vertex's piece's mean edge length (default: one
    piece, Fs's)."""
    import igl

    if scale is None:
        t = edge_topology(Fs)
        ell = np.linalg.norm(Vs[t.E[:, 0]] - Vs[t.E[:, 1]], axis=1)
        scale = np.full(len(Vs), float(ell.mean()) if len(ell) else 1.0)
    scale = (np.where(scale > 0, scale, 1.0) / ARAP_EDGE)[:, None]
    try:
        data = igl.ARAPData()
        data.with_dynamics = True
        data.max_iter = int(iterations)
        igl.arap_precomputation(np.ascontiguousarray(Vs / scale), Fs, 2, np.zeros(0, dtype=np.int32), data)
        uv = np.asarray(igl.arap_solve(np.zeros((0, 2)), data, np.ascontiguousarray(uv0 / scale))) * scale
    except Exception:
        return None
    if uv.shape != uv0.shape or not np.isfinite(uv).all():
        return None
    return uv


def _far_boundary_pair(Vs, Fs):
    t = edge_topology(Fs)
    bv = np.unique(t.E[t.face_count == 1])
    if len(bv) < 2:
        bv = np.arange(len(Vs))
    a = bv[np.argmin(Vs[bv, 0] + Vs[bv, 1] + Vs[bv, 2])]
    b = bv[np.argmax(np.linalg.norm(Vs[bv] - Vs[a], axis=1))]
    if a == b:
        b = bv[0] if bv[0] != a else bv[-1]
    return np.array([a, b], dtype=np.int64)


def _tutte(Vs, Fs):
    """Uniform-weight Tutte embedding with the longest boundary loop on a circle."""
    import igl

    loop = np.asarray(igl.boundary_loop(Fs))
    if len(loop) < 3:
        return None
    n = len(Vs)
    seg = np.linalg.norm(Vs[np.roll(loop, -1)] - Vs[loop], axis=1)
    ang = 2 * np.pi * np.concatenate([[0], np.cumsum(seg)[:-1]]) / max(seg.sum(), 1e-300)
    r = np.sqrt(max(float(np.abs(face_geometry(Vs, Fs).area).sum()), 1e-300) / np.pi)
    fixed = np.zeros(n, dtype=bool)
    fixed[loop] = True
    uv = np.zeros((n, 2))
    uv[loop] = r * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    t = edge_topology(Fs)
    E = t.E
    A = weighted_graph(n, E[:, 0], E[:, 1], np.ones(len(E)))
    L = sp.diags(np.asarray(A.sum(axis=1)).ravel()) - A
    free = np.flatnonzero(~fixed)
    if len(free):
        from scipy.sparse.linalg import spsolve

        Lff = L[free][:, free].tocsc()
        rhs = -(L[free][:, loop] @ uv[loop])
        try:
            with warnings.catch_warnings():  # a singular system (not a disk) is handled below
                warnings.simplefilter("ignore")
                sol = spsolve(Lff, rhs)
        except Exception:
            return None
        uv[free] = np.asarray(sol).reshape(-1, 2)
    if not np.isfinite(uv).all():
        return None
    return uv


def _untangle(uv, Vs, Fs, max_share: float, rings=(2, 6)):
    """The layout uv (n, 2) of faces Fs (f, 3) over Vs (n, 3) with its flipped faces relaid: the vertices
    around them (a few rings of faces, growing until it works) placed by Tutte's uniform
    weights inside the ring of vertices that stay where they are. None when that leaves a face
    flipped or wildly stretched (``_sane_stretch``), or more than ``max_share`` of the faces
    flip (then it isn't a local fold).

    Tutte's embedding is flip-free when the fixed ring is convex; around a local fold it is
    usually close enough, and the result is checked, never assumed.
    """
    from scipy.sparse.linalg import spsolve

    bad = ~(_signed_areas(uv, Fs) > 0)
    if not bad.any() or bad.sum() > max(1, max_share * len(Fs)):
        return None
    n = len(uv)
    vf = sp.csr_matrix((np.ones(3 * len(Fs)), (Fs.reshape(-1), np.repeat(np.arange(len(Fs)), 3))),
                       shape=(n, len(Fs)))
    region = bad.copy()
    done = 0
    for r in rings:
        for _ in range(r - done):  # grow the region by one ring of faces
            verts = np.unique(Fs[region])
            region[vf[verts].indices] = True
        done = r
        # everything below is local to the region: the rest of the layout stays as it is
        faces = np.flatnonzero(region)
        verts, Fr = np.unique(Fs[faces], return_inverse=True)
        Fr = Fr.reshape(-1, 3)
        # vertices with a face outside the region stay fixed
        touching = vf[verts]
        outside = np.bincount(np.repeat(np.arange(len(verts)), np.diff(touching.indptr)),
                              weights=~region[touching.indices], minlength=len(verts)) > 0
        t = edge_topology(Fr)
        border = t.E[t.face_count == 1]
        on_boundary = np.zeros(len(verts), dtype=bool)  # of the piece (a region-only border
        on_boundary[border.reshape(-1)] = True          # edge has a fixed end: no matter)
        # interior vertices average all their neighbours; boundary vertices only their two
        # neighbours along the boundary (a fold of the free boundary is straightened, not
        # pulled in)
        A_in = weighted_graph(len(verts), t.E[:, 0], t.E[:, 1], np.ones(len(t.E)))
        A_b = weighted_graph(len(verts), border[:, 0], border[:, 1], np.ones(len(border)))
        A = (sp.diags(on_boundary.astype(float)) @ A_b + sp.diags((~on_boundary).astype(float)) @ A_in).tocsr()
        uv_r = uv[verts]
        # free: vertices whose faces are all in the region (on the boundary: a second try)
        for with_boundary in (False, True):
            free = np.flatnonzero(~outside & (with_boundary | ~on_boundary))
            if len(free) == 0 or (with_boundary and not on_boundary[free].any()):
                continue
            fixed_uv = uv_r.copy()
            fixed_uv[free] = 0.0
            Af = A[free]
            L = sp.diags(np.asarray(Af.sum(axis=1)).ravel()) - Af[:, free]
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    sol = np.asarray(spsolve(L.tocsc(), Af @ fixed_uv)).reshape(-1, 2)
            except Exception:
                return None
            out_r = uv_r.copy()
            out_r[free] = sol
            if np.isfinite(out_r).all() and (_signed_areas(out_r, Fr) > 0).all() and _sane_stretch(out_r, Vs[verts], Fr):
                out = uv.copy()
                out[verts] = out_r
                return out
    return None


def _filled_cached(Vs, Fs, cache):
    """``_filled``, computed once per piece (LSCM's and Tutte's fallbacks both want it)."""
    if "filled" not in cache:
        cache["filled"] = _filled(Vs, Fs)
        cache["holes"] = cache["filled"] is not None
    return cache["filled"]


def _filled(Vs, Fs):
    """The piece with its holes closed: every boundary loop but the longest gets a fan of faces
    around a new vertex at the loop's centroid. Returns (V (n + h, 3), F (f + k, 3)) with the
    piece's vertices and faces first, or None when there is one loop, the boundary isn't a set
    of simple loops, or a fill face would be degenerate."""
    import igl

    t = edge_topology(Fs)
    n_boundary = int((t.face_count == 1).sum())
    if n_boundary == 0:
        return None
    try:
        loops = [np.asarray(x, dtype=np.int64) for x in igl.boundary_loop_all(Fs)]
    except Exception:
        return None
    if len(loops) < 2 or sum(len(x) for x in loops) != n_boundary:
        return None
    allv = np.concatenate(loops)
    if len(np.unique(allv)) != len(allv) or any(len(x) < 3 for x in loops):
        return None
    perimeter = [float(np.linalg.norm(Vs[np.roll(x, -1)] - Vs[x], axis=1).sum()) for x in loops]
    outer = int(np.argmax(perimeter))
    n = len(Vs)
    half = set((Fs[:, [0, 1, 2]] * n + Fs[:, [1, 2, 0]]).reshape(-1).tolist())
    newV, newF = [], []
    for k, loop in enumerate(loops):
        if k == outer:
            continue
        c = n + len(newV)
        newV.append(Vs[loop].mean(axis=0))
        a, b = loop, np.roll(loop, -1)
        # a fill face runs each boundary edge the other way round from the face that owns it
        if int(a[0]) * n + int(b[0]) in half:
            newF.append(np.stack([b, a, np.full(len(a), c)], axis=1))
        else:
            newF.append(np.stack([a, b, np.full(len(a), c)], axis=1))
    Vf = np.vstack([Vs, np.array(newV)])
    fill = np.concatenate(newF)
    if face_geometry(Vf, fill).degenerate.any():
        return None
    return Vf, np.vstack([Fs, fill])


def _planar_projection(Vs):
    c = Vs - Vs.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    return c @ vt[:2].T


def _orient(uv, F):
    """Mirror a layout whose total signed area is negative (no mirrored islands)."""
    if _signed_areas(uv, F).sum() < 0:
        uv = uv.copy()
        uv[:, 0] *= -1
    return uv


def _place_leftovers(Vl, Fl, uv):
    """Place vertices used only by degenerate faces, on the segment of their face's others."""
    for _ in range(len(Vl)):
        missing = np.isnan(uv[:, 0])
        if not missing.any():
            return
        progress = False
        for f in Fl[missing[Fl].any(axis=1)]:
            known = [v for v in f if not np.isnan(uv[v, 0])]
            unknown = [v for v in f if np.isnan(uv[v, 0])]
            if len(known) == 2:
                a, b = known
                ab = Vl[b] - Vl[a]
                den = float(ab @ ab)
                for v in unknown:
                    s = float((Vl[v] - Vl[a]) @ ab / den) if den > 0 else 0.0
                    uv[v] = uv[a] + s * (uv[b] - uv[a])
                progress = True
            elif len(known) == 1:
                for v in unknown:
                    uv[v] = uv[known[0]]
                progress = True
        if not progress:
            uv[missing] = 0.0
            return
