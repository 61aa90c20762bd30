"""From seams to a UV map: cut, make every island a disk, flatten, pack.

``unwrap(V, F, seam_edges)`` is the whole stage:

1. **cut** the mesh along the seam edges; faces meeting at a non-manifold edge are paired into
   sheets (flattest opposite-direction pairs first), edges whose two faces disagree about
   orientation are cut (no flattening can keep them), and faces degenerate in 3D are attached
   to one neighbouring island so they never glue two flat pieces together;
2. **make disks**: an island that is closed (no boundary) or has handles (genus > 0) can't be
   flattened; it gets a minimal cut graph (dual spanning tree, pruned), or for a closed sphere
   the shortest path between two far-apart vertices. Islands with holes are left as they are;
3. **flatten** each island: LSCM (two pinned boundary vertices far apart), kept where it
   already holds areas, else ARAP from that start; if faces flip, fall back to LSCM alone, then
   to Tutte + SLIM (flip-free by construction on a disk). Mirrored results are mirrored back;
4. **repair**: islands that flip or overlap themselves are split and flattened again, round by
   round; then an island still stretched in area gets a few SLIM iterations (``_relax_area``);
5. **pack**: each island scaled so its UV area equals its 3D area (uniform texel density),
   rotated to its smallest bounding rectangle, packed, and the whole layout fitted to the unit
   square with a gap between islands.

The stages live in their own modules: :mod:`seamcrafter.cutting` (1-2), :mod:`seamcrafter.flatten`
and :mod:`seamcrafter.solvers` (3), :mod:`seamcrafter.repair` (4), :mod:`seamcrafter.pack` (5);
this module holds the options, the report, and :func:`flatten_islands` (1-3) and :func:`unwrap`
(1-5).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .cutting import _attach_degenerate_faces, _make_disks, snap_degenerate_islands
from .flatten import (
    _area_distortion_grouped,
    _flatten_piece,
    _flatten_pieces,
    _reusable,
    _solve_faces,
    _texel_off,
    _texel_off_grouped,
)
from .metrics import face_geometry
from .pack import pack_islands
from .raster import layout_transform
from .repair import _bad_pieces, _certainly_injective, _overlapping_pieces, _overlaps_alone, _repair_round, _split_seeds
from .solvers import _arap, _area_matched, _n_flipped, _orient, _slim
from .topology import (
    cut_wedges,
    edge_lookup,
    edge_topology,
    face_components,
    face_links,
)


@dataclass
class UnwrapOptions:
    arap_iterations: int = 20
    # ... but a piece whose LSCM map already keeps areas -- its area distortion (PartUV's form,
    # metrics.texel_stretch: the area-weighted mean of max(r, 1/r), r each face's UV/3D area
    # ratio relative to the piece's) at most this -- keeps that map, conformal and so lower in
    # the paper's distortion; ARAP's free boundary is also what lays a piece over itself, for
    # the repair to split (None: ARAP for every piece). On the corpus against ARAP everywhere
    # (one run each, 2026-12-25), 1.05 / 1.1: distortion lower on 158 / 160 of 222 meshes (median
    # per-mesh ratio 0.977 / 0.961), islands the same, worst island's area distortion <= 1.25 on
    # 198 / 197 meshes (199 before), meshes > 5% off 2x 9 / 10 (9); the time ratio to xatlas
    # the same (6.93x with the relax below, bench-out/stretch-v5; 6.9x before)
    conformal_max_area_distortion: float | None = 1.05
    # once no island flips or overlaps, an island whose area distortion is still over this
    # (PartUV's bar for a chart: 1.25) gets relax_iterations of SLIM from its layout (symmetric
    # Dirichlet: areas and angles together), kept where that leaves it flip-free, not
    # overlapping itself and less distorted in area; islands of more than relax_max_faces are
    # left as they are (None: none relaxed; the "lscm" method never relaxes: angles alone)
    relax_above_area_distortion: float | None = 1.25
    relax_iterations: int = 8
    relax_max_faces: int = 5000
    # ... by "slim" (the arap method only: the lscm method keeps angles alone), or by "arap"
    # (arap_iterations of ARAP from the layout, islands of any size, either method: predict's
    # angle-only path for big meshes, whose LSCM islands can smear a texture), or "none"
    relax_with: str = "slim"
    # ... ARAP only for islands with more than this share of their surface off 2x in texel
    # density (the scorer's bar for a mesh: texel_off_2x 5%)
    relax_above_texel_off: float = 0.05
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


def _relax_area(V, flat, wedge_of_corner, wedge_vertex, degenerate, area, m, opt: UnwrapOptions, centroids, tried: set):
    """``flat`` with each flip-free island whose area distortion is over
    ``relax_above_area_distortion`` (with SLIM at most ``relax_max_faces`` faces; with ARAP more
    than ``relax_above_texel_off`` of it off 2x; none degenerate, not looked at before:
    ``tried``, updated) relaxed from its layout by SLIM's symmetric Dirichlet iterations or
    ARAP's (``relax_with``; all the islands in one block-diagonal solve), where that keeps it
    flip-free, not overlapping itself, and lowers its area distortion (and, with ARAP, its
    share off 2x)."""
    if not (opt.relax_with == "arap" or (opt.relax_with == "slim" and opt.method == "arap")):
        return flat  # (SLIM trades angles for areas: not with the lscm method, angles alone)
    looked = []  # (index in flat, Vl) of the pieces to measure
    for i, (faces, _Fl, uv_l, _fb, n_flipped, _level) in enumerate(flat):
        key = (len(faces), int(faces[0]), int(faces[-1]), id(uv_l))
        too_big = opt.relax_with == "slim" and len(faces) > opt.relax_max_faces
        if key in tried or n_flipped or len(faces) < 2 or too_big or degenerate[faces].any():
            continue
        tried.add(key)
        Vl = V[wedge_vertex[np.unique(wedge_of_corner[faces])]]
        if len(Vl) == len(uv_l):
            looked.append((i, Vl))
    if not looked:
        return flat
    # measured all at once: the pieces share no vertex
    before, off = _piece_stretch([flat[i][2] for i, _ in looked], [Vl for _, Vl in looked], [flat[i][1] for i, _ in looked])
    want = before > opt.relax_above_area_distortion
    if opt.relax_with == "arap":
        want &= off > opt.relax_above_texel_off
    cands = [(i, Vl, before[k], off[k]) for k, (i, Vl) in enumerate(looked) if want[k]]
    if not cands:
        return flat
    starts = [_area_matched(flat[i][2], Vl, flat[i][1]) for i, Vl, _, _ in cands]
    if opt.relax_with == "arap":
        # one solve for all: the pieces share no vertex, each at its own scale (_arap)
        nv = np.cumsum([0] + [len(Vl) for _, Vl, _, _ in cands])
        Vs = np.concatenate([Vl for _, Vl, _, _ in cands])
        Fs = np.concatenate([flat[i][1] + nv[k] for k, (i, _, _, _) in enumerate(cands)])
        scale = np.concatenate([np.full(len(Vl), _mean_edge(Vl, flat[i][1])) for i, Vl, _, _ in cands])
        uv_all = _arap(Vs, Fs, np.concatenate(starts), opt.arap_iterations, scale=scale)
        solved = [None] * len(cands) if uv_all is None else [uv_all[nv[k]:nv[k + 1]] for k in range(len(cands))]
    else:
        solved = [_slim(Vl, flat[i][1], st, opt.relax_iterations) for (i, Vl, _, _), st in zip(cands, starts)]
    todo = []
    for (i, Vl, before, off), uv in zip(cands, solved):
        if uv is None:
            continue
        Fl = flat[i][1]
        uv = _orient(uv, Fl)
        if _n_flipped(uv, Fl) or not _area_distortion_grouped(uv, Vl, Fl, np.zeros(len(Fl), dtype=np.int64), 1)[0] < before:
            continue
        if opt.relax_with == "arap" and not _texel_off(uv, Vl, Fl) < off:
            continue
        todo.append((i, (flat[i][0], Fl, uv, *flat[i][3:])))
    if not todo:
        return flat
    bad = _bad_pieces([x for _, x in todo], area, m, opt, centroids)
    flat = list(flat)
    for k, (i, x) in enumerate(todo):
        if k not in bad:
            flat[i] = x
    return flat


def _piece_stretch(uvs, Vls, Fls):
    """(area distortion (P,), share off 2x (P,)) of pieces given as lists of uv (n, 2), Vl (n, 3)
    and Fl (f, 3), in one pass (``_area_distortion_grouped``, ``_texel_off_grouped``)."""
    nv = np.cumsum([0] + [len(v) for v in Vls])
    F = np.concatenate([f + nv[k] for k, f in enumerate(Fls)])
    piece = np.repeat(np.arange(len(Fls)), [len(f) for f in Fls])
    uv, V = np.concatenate(uvs), np.concatenate(Vls)
    return _area_distortion_grouped(uv, V, F, piece, len(Fls)), _texel_off_grouped(uv, V, F, piece, len(Fls))


def _mean_edge(Vl, Fl) -> float:
    """The mean edge length of a piece (Vl (n, 3), Fl (f, 3)), each edge once."""
    E = edge_topology(Fl).E
    return float(np.linalg.norm(Vl[E[:, 0]] - Vl[E[:, 1]], axis=1).mean()) if len(E) else 1.0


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
    relaxed: set = set()  # pieces _relax_area has looked at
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
        if opt.relax_above_area_distortion is not None:
            t_relax = time.perf_counter()
            flat = _relax_area(V, flat, wedge_of_corner, wedge_vertex, degenerate, area, m, opt, centroids, relaxed)
            rep.seconds["relax"] = rep.seconds.get("relax", 0.0) + time.perf_counter() - t_relax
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
    rep.seconds["repair"] = time.perf_counter() - t - t_pack - rep.seconds.get("relax", 0.0)
    rep.seconds["pack"] = t_pack
    n_isl = len(flat)
    rep.islands = int(n_isl) - snap_degenerate_islands(V, F, corner_uv)
    rep.seconds["total"] = time.perf_counter() - t0
    if return_islands:
        final = FlatIslands(flat, links, joined, wedge_of_corner, wedge_vertex, degenerate, area, extra, rep,
                            checked=True)
        return corner_uv, rep, extra, final
    return corner_uv, rep, extra


# ----------------------------------------------------------------------------------------------
# cutting helpers
# ----------------------------------------------------------------------------------------------


# ----------------------------------------------------------------------------------------------
# flattening
# ----------------------------------------------------------------------------------------------


