"""A mesh of many parts predicted chunk by chunk: ``predict``'s path for meshes over
``GeometricOptions.parts_above`` faces made of several connected parts.

Its stages, each a function of its own:

1. :func:`part_chunks` -- whole parts lumped into chunks (face index arrays);
2. :func:`proxy_halves` / :func:`half_proxy` -- the search proxy, decimated in two halves at once;
3. copies (:func:`seamcrafter.copies.find_copies`) -- parts that copy earlier ones, left out of the
   chunks; the mesh's creases (:func:`seamcrafter.geometric.mesh_creases`), judged per half
   (:func:`seamcrafter.geometric.search_creases`);
4. :func:`chunk_layout` -- per chunk: search (on its share of the proxy), trace back, unwrap,
   final merge (:func:`seamcrafter.layout.unwrap_merged`): its islands, each with its packing
   rotation and texel mask;
5. :func:`pack_chunks` -- every chunk's islands, and the copies' (:func:`copied_pieces`), packed
   together;
6. :func:`summed_reports`, :func:`copied_seams` -- the chunks' reports and seams, as one mesh's.

:func:`run_chunks` runs stages 2-4 in one :class:`seamcrafter.isolate.TaskPool`, so a chunk's
search starts as soon as what it waits for is known; :func:`predict_in_parts` chains them all.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from .copies import copy_pieces, find_copies, mesh_parts
from .cutting import snap_degenerate_islands
from .geometric import (
    GeometricOptions,
    decimate_to,
    geometric_seams,
    lscm_first,
    mesh_creases,
    search_creases,
    search_flattening,
    wants_proxy,
)
from .layout import unwrap_merged
from .metrics import face_geometry
from .pack import NEST_MAX_ISLANDS, island_masks, nest_texel, pack_islands
from .unwrap import UnwrapReport

if TYPE_CHECKING:
    from .prediction import PredictOptions


def part_chunks(F: np.ndarray, opt: GeometricOptions, leave_out: np.ndarray | None = None,
                parts: tuple[int, np.ndarray] | None = None) -> list[np.ndarray] | None:
    """The chunks a mesh is predicted in (``GeometricOptions.parts_above``): face index arrays,
    each a run of whole parts (faces joined through shared vertices), parts in the order of
    their first face, a chunk closed once it has ``parts_faces`` faces -- half as many on a mesh
    of at most twice that, which would otherwise make one chunk -- (a last, smaller run joins
    the chunk before it); where that makes more than ``parts_max_chunks`` chunks, chunks of that
    many-th of the faces instead. None when the mesh is predicted whole: at most
    ``parts_above`` faces, one chunk, or ``max_islands`` set (a limit on the whole mesh).

    leave_out (m,) bool: faces of whole parts left out of every chunk (copies, laid out from
    their originals); the chunks of the rest are then returned even if there is one. parts:
    ``mesh_parts(F)``, when the caller has it."""

    F = np.asarray(F, dtype=np.int64)
    m = len(F)
    if not opt.parts_above or m <= opt.parts_above or opt.max_islands is not None:
        return None
    k, part = mesh_parts(F) if parts is None else parts  # numbered in the order of their first face
    if k < 2:
        return None
    size = np.bincount(part, minlength=k)
    if leave_out is not None:
        size[np.unique(part[leave_out])] = 0
    chunk_faces = opt.parts_faces if m > 2 * opt.parts_faces else max(1, opt.parts_faces // 2)
    groups = _runs_of_parts(size, chunk_faces)
    if opt.parts_max_chunks and len(groups) > opt.parts_max_chunks:
        # too many: chunks of a parts_max_chunks-th of the faces to predict (at most that many)
        groups = _runs_of_parts(size, -(-int(size.sum()) // opt.parts_max_chunks))
    if len(groups) < (1 if leave_out is not None else 2):
        return None
    chunk_of = np.full(k, len(groups), dtype=np.int64)  # parts left out: past the last chunk
    for i, g in enumerate(groups):
        chunk_of[g] = i
    c = chunk_of[part]
    order = np.argsort(c, kind="stable")
    return np.split(order, np.cumsum(np.bincount(c, minlength=len(groups) + 1))[:-1])[:len(groups)]


def _runs_of_parts(size: np.ndarray, chunk_faces: int) -> list[list[int]]:
    """part_chunks' grouping: runs of the parts with faces (``size`` (k,), 0 for a part left
    out), in order, a run closed once it has ``chunk_faces`` faces; a last, smaller run joins
    the one before it."""
    groups, current, faces = [], [], 0
    for c in np.flatnonzero(size).tolist():
        current.append(c)
        faces += int(size[c])
        if faces >= chunk_faces:
            groups.append(current)
            current, faces = [], 0
    if current:
        if groups:
            groups[-1] += current
        else:
            groups.append(current)
    return groups


def chunk_options(g: GeometricOptions, share: float, whole_faces: int | None = None) -> GeometricOptions:
    """The generator's options for a chunk holding ``share`` of a mesh's faces: its budgets
    (work_faces, which also bounds the final merge) ``parts_budget`` x its share of the whole
    mesh's, at most the whole (a whole mesh's budget is spent where it's needed: parts that get
    under the target early leave theirs to the rest); not split into chunks again; searched
    with the flattening the whole mesh of ``whole_faces`` would be (``search_arap_below`` and
    ``search_lscm_first_above`` weigh the cost of the whole). (Its creases come judged on the
    whole mesh: ``geometric_seams(creases=)``.)"""
    c = replace(g, parts_above=0, work_faces=int(round(g.work_faces * min(1.0, g.parts_budget * share))))
    if whole_faces is not None:
        # (search_lscm_first_above 1: every chunk of more than one face, 0: none)
        c = replace(c, search_method=search_flattening(g, whole_faces), search_arap_below=0,
                    search_lscm_first_above=int(lscm_first(g, whole_faces)))
    return c


def _chunk_proxy(proxy, verts):
    """The part of a mesh's proxy (keep, Fp) on a chunk's vertices ``verts`` (sorted global
    ids): (keep, Fp) in the chunk's own vertex ids, or None (no proxy). Decimation keeps parts
    apart, so each proxy face lies on one chunk."""
    if proxy is None:
        return None
    keep, Fp = proxy
    g = keep[Fp]  # global vertex ids of the proxy's faces
    pos = np.minimum(np.searchsorted(verts, g), len(verts) - 1)
    mine = (verts[pos] == g).all(axis=1)
    if not mine.any():
        return None
    used, Fc = np.unique(pos[mine], return_inverse=True)
    return used, Fc.reshape(-1, 3)


def proxy_halves(F: np.ndarray, chunks, opt: GeometricOptions) -> list[np.ndarray]:
    """The face sets a mesh predicted in ``chunks`` is decimated in for its search proxy, each
    on its own: two runs of whole chunks holding about half the faces each (the first ends with
    the chunk that reaches half), so both CPUs decimate at once and a chunk's search can start
    once its half is done; all the faces, where one chunk holds more than half; none for a mesh
    searched as it is (:func:`wants_proxy`). Always the same halves, so the proxy doesn't
    depend on the workers. Decimation is serial, and on the big scenes and props it was a sixth
    of predict's time with one CPU idle."""
    F = np.asarray(F)
    if not wants_proxy(F, opt):
        return []
    m = len(F)
    cum = np.cumsum([len(c) for c in chunks])
    cut = int(np.searchsorted(cum, m / 2)) + 1
    if cut >= len(chunks):
        return [np.arange(m)]
    return [np.concatenate(chunks[:cut]), np.concatenate(chunks[cut:])]


def half_proxy(V: np.ndarray, F: np.ndarray, faces: np.ndarray, opt: GeometricOptions):
    """The search proxy of the faces ``faces`` of F (a :func:`proxy_halves` set), decimated to
    their share of ``proxy_faces``: (keep (p,) indices into V, Fp (q, 3) faces over them), or
    None where decimation failed. Within the set the collapse spends its faces where the surface
    needs them, not in proportion to the parts' sizes."""
    verts, Fl = np.unique(F[faces], return_inverse=True)
    target = max(1, int(round(opt.proxy_faces * len(faces) / len(F))))
    p = decimate_to(V[verts], Fl.reshape(-1, 3), target)
    return None if p is None else (verts[p[0]], p[1])


def _joined_proxies(proxies):
    """One proxy (keep, Fp) of several on distinct vertices, or None for none."""
    proxies = [p for p in proxies if p is not None]
    if not proxies:
        return None
    keep = np.concatenate([k for k, _ in proxies])
    shift = np.cumsum([0] + [len(k) for k, _ in proxies])[:-1]
    return keep, np.concatenate([Fp + s for (_, Fp), s in zip(proxies, shift)])


def predict_in_parts(mesh, chunks, opt: PredictOptions, parts=None):
    """predict_uv's geometric candidate, chunk by chunk (``part_chunks``), the chunks spread over
    ``opt.workers`` processes, their islands packed together: (uv, info) as predict_uv's.
    parts: ``mesh_parts(mesh.F)``, when the caller has it."""
    V, F = mesh.V, mesh.F
    geo = face_geometry(V, F)
    parts = mesh_parts(F) if parts is None else parts  # (part_chunks had them)
    # the nest grid's texel, from the whole mesh's area (every face is in an island), so the
    # chunks can raster their islands on it; not where the layout will be shelf-packed anyway
    texel = None
    if opt.unwrap.packing == "nest" and not opt.stack_copies and parts[0] <= NEST_MAX_ISLANDS:
        texel = nest_texel(float(np.sum(geo.area)))
    run = run_chunks(mesh, chunks, opt, parts, texel, geo.area)
    t = time.perf_counter()
    uv, islands = pack_chunks(mesh, run["results"], run["originals"], run["copies"], opt, texel, geo)
    t_pack = time.perf_counter() - t
    gen = summed_generator(run["results"], len(run["chunks"]), run["copies"], run["noise"])
    rep = summed_reports(run["results"])
    rep.islands = islands
    if opt.stack_copies and run["copies"]:
        rep.notes.append(f"{len(run['copies'])} copied parts lie on their originals' islands in UV (overlapping by design)")
    rep.seconds["pack"] = rep.seconds.get("pack", 0.0) + t_pack
    edges = np.concatenate([r["edges"] for r in run["results"]]) if run["results"] else np.zeros((0, 2), dtype=np.int64)
    edges = copied_seams(len(V), F, edges, run["originals"], run["copies"])
    info = {
        "method": "geometric",
        "seam_edges": edges,
        "generator": gen,
        "unwrap": rep.as_dict(),
        "seconds": {"proxy": run["t_proxy"], "copies": run["t_copies"], "parts": run["t_parts"], "pack": t_pack},
    }
    return uv, info


def chunk_layout(mesh, faces, proxy, creases, opt: PredictOptions, texel=None, area=None) -> dict:
    """One chunk (``faces`` of ``mesh``, whole parts) searched, traced back from its ``proxy``
    (``geometric_seams(proxy=)``: (keep, Fp) in the chunk's vertex ids, "decimate" for one of
    its own, None), unwrapped and merged (:func:`seamcrafter.layout.unwrap_merged`), with its
    share of the budgets and the ``creases`` (n_chunk,) bool judged on the whole mesh.

    Returns {"edges": (k, 2) seam edges in the mesh's vertex ids, "pieces": [(faces (f,) of the
    mesh, Fl, uv_l, rotation or None)], "masks": each piece's texels on the grid of ``texel``
    (or None), "generator": the search's report, "unwrap": UnwrapReport, "seams": seconds
    searching}. ``area`` (m,): the mesh's face areas (for the masks)."""
    from .mesh import Mesh

    V, F = mesh.V, mesh.F
    verts, Fl = np.unique(F[faces], return_inverse=True)
    sub = Mesh(V=V[verts], F=Fl.reshape(-1, 3))
    # (its layout is packed again with every chunk's: the quick way here)
    sopt = replace(opt, geometric=chunk_options(opt.geometric, len(faces) / len(F), len(F)),
                   unwrap=replace(opt.unwrap, packing="shelf"))
    t = time.perf_counter()
    # proxy "decimate": its half's decimation failed, the chunk is searched on its own
    edges, gen, flat = geometric_seams(sub.V, sub.F, sopt.geometric, return_flat=True, proxy=proxy,
                                       creases=creases)
    t_gen = time.perf_counter() - t
    rotations = {}
    _, rep, edges, merges, islands = unwrap_merged(sub, edges, flat, sopt, rotations=rotations)
    if sopt.geometric.final_merge:
        gen["final_merges"] = merges
    # each island with the rotation its chunk's packing gave it: packed again with all the
    # chunks' islands, it turns the same way (pack_islands' rotation depends on the island
    # alone), and the minimum-area rectangle of every island isn't searched for twice
    turned = {id(uv): R for uv, R in rotations.values()}
    pieces = [(faces[x[0]], x[1], x[2], turned.get(id(x[2]))) for x in islands.pieces]
    # each island's texels on the final packing's grid, made here, in parallel, not by the
    # one process that packs them all (where it was 40% of the packing on the helmet)
    masks = None
    if texel is not None:
        area = face_geometry(V, F).area if area is None else area
        masks = island_masks([(uv_l, Fl, area[fc]) for fc, Fl, uv_l, _ in pieces], texel,
                             rotations={id(uv_l): (uv_l, R) for _, _, uv_l, R in pieces if R is not None})
    return {"edges": verts[edges], "pieces": pieces, "masks": masks, "generator": gen, "unwrap": rep,
            "seams": t_gen}


def run_chunks(mesh, chunks, opt: PredictOptions, parts, texel=None, area=None) -> dict:
    """Stages 2-4 of :func:`predict_in_parts`: the proxy halves, the copies, the creases, then
    :func:`chunk_layout` of every chunk (the copies' parts left out), over ``opt.workers``
    processes. Returns {"results": chunk_layout's dict per chunk, "chunks": the chunks searched,
    "originals", "copies": find_copies', "noise": creases ignored as noise, "t_proxy",
    "t_copies": seconds, "t_parts": seconds from the first chunk given out to the last one done}.
    parts: ``mesh_parts(mesh.F)``; texel: the final packing's grid (``chunk_layout``); area (m,):
    the face areas, when the caller has them.

    A big mesh's tasks go in one :class:`TaskPool`: the two halves' proxies
    (:func:`proxy_halves`), the copies, the mesh's own creases; then each chunk once the
    copies, the creases and the proxy of every half it lies in are known -- on the sci-fi
    helmet, whose first half takes MeshLab's collapse (parts with handles), the other CPU
    starts on the second half's chunks instead of waiting. A mesh with no proxy finds its
    copies and creases here, then its chunks go in one ``fork_map``."""
    from .isolate import TaskPool, cpu_count, fork_map

    V, F = mesh.V, mesh.F
    m = len(F)
    g = opt.geometric
    t0 = time.perf_counter()
    workers = opt.workers if opt.workers is not None else cpu_count()
    area = face_geometry(V, F).area if area is None else area
    # a big mesh is decimated in two halves at once, not chunk by chunk: within each half the
    # collapse spends its faces where the surface needs them (proxy_halves) ... copies
    # included: the proxy of the parts searched is then the one they would have had alone
    # (decimated without the copies, the helmet's seams went 0.100 -> 0.116, the tea set's
    # 0.050 -> 0.058; with them 0.101 and 0.054, in the same time: docs/predict.md)
    halves = proxy_halves(F, chunks, g)
    half_of = np.full(m, -1, dtype=np.int64)
    for h, faces in enumerate(halves):
        half_of[faces] = h

    def task(payload):
        kind = payload[0]
        if kind == "half":
            return half_proxy(V, F, halves[payload[1]], g)
        if kind == "copies":
            t = time.perf_counter()
            found = find_copies(V, F, min_faces=g.copies_min_faces) if g.copies else ([], [])
            return found, time.perf_counter() - t
        if kind == "creases":
            return mesh_creases(V, F, g)
        return chunk_layout(mesh, *payload[1:], opt, texel, area)

    proxies: dict = {}  # half -> its proxy (None: its decimation failed)
    half_creases: dict = {}  # half (-1: the mesh, with no proxy) -> (creases (n,) bool, noise)

    def copies_left_out(found):
        # the copies' parts are left out of the chunks
        if not found[1]:
            return chunks
        leave = np.zeros(m, dtype=bool)
        for c in found[1]:
            leave[c.faces] = True
        return part_chunks(F, g, leave_out=leave, parts=parts)

    def payload(faces):
        """A chunk's task, or None until the proxy and the creases of each half it lies in are
        known: (faces, its proxy (or "decimate": its half's decimation failed), its creases)."""
        mine = np.unique(half_of[faces]).tolist()
        if not all(h in half_creases for h in mine):
            return None
        verts = np.unique(F[faces])
        creases = np.zeros(len(V), dtype=bool)
        for h in mine:
            creases |= half_creases[h][0]
        if any(h >= 0 and proxies[h] is None for h in mine):
            proxy = "decimate"  # searched on a proxy of its own, if it is big enough
        else:
            proxy = _chunk_proxy(_joined_proxies([proxies[h] for h in mine if h >= 0]), verts)
        return faces, proxy, creases[verts]

    if not halves:
        # nothing to wait for but the copies and the creases, a few ms here: the chunks then
        # in one fork_map (this process takes its share; one child less to fork)
        found, t_copies = task(("copies",))
        half_creases[-1] = task(("creases",))
        chunks = copies_left_out(found)
        payloads = [payload(faces) for faces in chunks]
        t_proxy = 0.0
        started = time.perf_counter()
        results = fork_map(lambda k: chunk_layout(mesh, *payloads[k], opt, texel, area), len(chunks), workers,
                           cost=[len(c) for c in chunks])
    else:
        found = on_mesh = None
        todo: list = []  # the chunks not yet given out (indices into chunks)
        done: dict = {}
        t_proxy = t_copies = 0.0
        started = None
        with TaskPool(task, workers) as pool:
            # the halves first (the longest first), then what every chunk waits for
            for h, faces in enumerate(halves):
                pool.submit(("half", h), ("half", h), cost=len(faces))
            pool.submit(("copies",), ("copies",), cost=0.5)
            pool.submit(("creases",), ("creases",), cost=0.25)
            while (got := pool.next()) is not None:
                key, value = got
                if key[0] == "half":
                    proxies[key[1]] = value
                    if len(proxies) == len(halves):
                        t_proxy = time.perf_counter() - t0
                elif key[0] == "copies":
                    found, t_copies = value
                    chunks = copies_left_out(found)
                    todo = list(range(len(chunks)))
                elif key[0] == "creases":
                    on_mesh = value
                else:
                    done[key[1]] = value
                if on_mesh is None:
                    continue
                for h in proxies:
                    if h not in half_creases:
                        # judged on each half: the noise rule was tuned on whole surfaces
                        # (judged chunk by chunk, scifihelmet lost 90 of its 139 creases and
                        # went 0.104 -> 0.121); on the 13 corpus meshes over 12k faces a half
                        # judges as the whole proxy did, but for 12 vertices of makehuman's
                        # base (docs/predict.md)
                        half_creases[h] = (search_creases(V, F, g, proxies[h], on_mesh=on_mesh)
                                           if proxies[h] is not None else (on_mesh[0], 0))
                if found is None:
                    continue
                for k in list(todo):
                    task_k = payload(chunks[k])
                    if task_k is not None:
                        todo.remove(k)
                        pool.submit(("chunk", k), ("chunk", *task_k), cost=len(chunks[k]))
                        started = started or time.perf_counter()
        results = [done[k] for k in range(len(chunks))]
    originals, copies = found
    return {"results": results, "chunks": chunks, "originals": originals, "copies": copies,
            "noise": sum(n for _, n in half_creases.values()), "t_proxy": t_proxy, "t_copies": t_copies,
            "t_parts": time.perf_counter() - (started or t0)}


def pack_chunks(mesh, results, originals, copies, opt: PredictOptions, texel=None, geo=None):
    """Stage 5: every chunk's islands (``chunk_layout`` results) and the copies' (their
    originals' islands moved onto them, :func:`copied_pieces`; with ``stack_copies`` the copies'
    corners take their originals' UVs instead) packed together. Returns (uv (m, 3, 2) in
    [0, 1]^2, the number of islands). geo: ``face_geometry(mesh.V, mesh.F)``, when the caller
    has it."""
    V, F = mesh.V, mesh.F
    m = len(F)
    geo = face_geometry(V, F) if geo is None else geo
    pieces = [p for r in results for p in r["pieces"]]
    masks = [x for r in results for x in (r["masks"] or [None] * len(r["pieces"]))]
    copied = copied_pieces(pieces, originals, copies, m)
    if not opt.stack_copies:
        pieces += copied
        masks += [None] * len(copied)  # (rastered when packed: a mirrored copy's texels are its own)
    rotations = {id(uv_l): (uv_l, R) for _, _, uv_l, R in pieces if R is not None}
    placed = pack_islands([(uv_l, Fl, geo.area[faces]) for faces, Fl, uv_l, _ in pieces], gap=opt.unwrap.gap,
                          rotations=rotations, method=opt.unwrap.packing, texel=texel,
                          masks=masks if texel is not None else None)
    uv = np.full((m, 3, 2), np.nan)
    for (faces, Fl, _, _), uv_p in zip(pieces, placed):
        uv[faces] = uv_p[Fl]
    if opt.stack_copies:  # each copy's corners take its original's corners' UVs
        for c in copies:
            uv[c.faces] = np.take_along_axis(uv[originals[c.original]], c.corners[:, :, None], axis=1)
    snapped = snap_degenerate_islands(V, F, uv, degenerate=geo.degenerate)
    return uv, len(pieces) + (len(copied) if opt.stack_copies else 0) - snapped


def summed_generator(results, n_chunks: int, copies, noise: int) -> dict:
    """The chunks' search reports as one: counts summed, flags or-ed (seconds left out)."""
    gen: dict = {"parts_chunks": n_chunks}
    if copies:
        gen["parts_copied"] = len(copies)
        gen["faces_copied"] = int(sum(len(c.faces) for c in copies))
    if noise:
        gen["creases_ignored_as_noise"] = noise
    for r in results:
        for key, v in r["generator"].items():
            if key == "seconds":
                continue
            if isinstance(v, bool):
                gen[key] = gen.get(key, False) or v
            elif isinstance(v, (int, float)):
                gen[key] = gen.get(key, 0) + v
    return gen


def summed_reports(results) -> UnwrapReport:
    """The chunks' UnwrapReports as one: counts and seconds summed (process time, not wall
    time), notes joined; ``islands`` is left for the packing to say."""
    rep = UnwrapReport()
    for r in results:
        for key, v in r["unwrap"].as_dict().items():
            if key == "notes":
                rep.notes += list(v)
            elif key == "seconds":
                for name, sec in v.items():
                    rep.seconds[name] = rep.seconds.get(name, 0.0) + sec
            else:
                setattr(rep, key, getattr(rep, key) + v)
    return rep


def copied_seams(n_vertices: int, F: np.ndarray, edges: np.ndarray, originals, copies) -> np.ndarray:
    """The seam edges (k, 2) of a mesh of ``n_vertices`` vertices and faces F (m, 3) with each
    copy's seams added: its original's, edge for edge."""
    if not copies:
        return edges
    owner = np.full(n_vertices, -1, dtype=np.int64)
    for i, faces in enumerate(originals):
        owner[F[faces].reshape(-1)] = i
    of = owner[edges[:, 0]]
    return np.concatenate([edges] + [c.vertex(edges[of == c.original]) for c in copies])


def copied_pieces(pieces, originals, copies, m: int) -> list:
    """The islands of the parts that copy others (``find_copies``' originals and copies) from
    their originals' ``pieces`` (faces, Fl, uv, rotation): the same list form. A mirrored
    copy's islands are mirrored, and so is their packing rotation (M R M, M = diag(-1, 1))."""
    if not copies:
        return []
    owner = np.full(m, -1, dtype=np.int64)
    for i, faces in enumerate(originals):
        owner[faces] = i
    mine: dict[int, list] = {}
    for piece in pieces:
        o = int(owner[piece[0][0]])  # an island lies on one part
        if o >= 0:
            mine.setdefault(o, []).append(piece)
    M = np.diag([-1.0, 1.0])
    out = []
    for c in copies:
        src = mine.get(c.original, [])
        made = copy_pieces([(f, Fl, uv) for f, Fl, uv, _ in src], c, originals[c.original])
        for (_, _, _, R), (faces, Fl, uv) in zip(src, made):
            out.append((faces, Fl, uv, None if R is None else (M @ R @ M if c.mirrored else R)))
    return out
