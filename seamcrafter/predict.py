"""``predict``: seams for a mesh, and the UV map they give.

The seams come from the geometric generator (:mod:`seamcrafter.geometric`). Given a trained
checkpoint, the model adds k sampled candidates, every candidate is unwrapped the same way and
scored by the evaluation system (:func:`seamcrafter.metrics.evaluate`), and
:func:`choose_candidate` keeps the best (best-of-K; the paper uses the evaluation system only to
build preference pairs for training).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from .copies import copy_pieces, find_copies, mesh_parts
from .geometric import (
    GeometricOptions,
    decimate_to,
    geometric_seams,
    lscm_first,
    merge_islands,
    mesh_creases,
    random_seams,
    search_creases,
    search_flattening,
    wants_proxy,
)
from .metrics import Scores, dominates, evaluate, face_geometry
from .pack import NEST_MAX_ISLANDS, island_masks, nest_texel, pack_islands
from .topology import edge_topology
from .unwrap import UnwrapOptions, UnwrapReport, snap_degenerate_islands, unwrap


@dataclass
class PredictOptions:
    geometric: GeometricOptions = field(default_factory=GeometricOptions)
    # The final map is ARAP (LSCM, then as-rigid-as-possible iterations): it keeps areas as
    # well as angles, so a texture's texel density holds across each island. LSCM alone is
    # conformal -- the paper's |s1^2 - s2^2| is what it minimises -- and shrinks the ends of
    # long islands: on the corpus 22.5% of meshes had over 5% of their surface off 2x in texel
    # density with it, 10.4% with ARAP, and with ARAP and the search charging area stretch
    # (GeometricOptions.area_weight) 1.7% on 60 of them (docs/predict.md, 2026-12-25).
    # ``UnwrapOptions(method="lscm")`` (predict --flatten lscm) for the paper's number alone.
    unwrap: UnwrapOptions = field(default_factory=lambda: UnwrapOptions(method="arap"))
    # ... but meshes of more than this many faces keep the angle-only path (LSCM final map, no
    # area charge in the search): on the 10 corpus meshes over 20k faces the texture path took
    # predict from 1.99x xatlas's time to 2.75x, and its distortion from 1.17x to 1.57x
    # (docs/predict.md, 2026-12-25). None: the texture path whatever the size
    texture_max_faces: int | None = 20000
    # best-of-K: a checkpoint's model adds k sampled candidates (seeded, temperature, top-p)
    checkpoint: str | None = None
    k: int = 5
    seed: int = 0
    temperature: float = 1.0
    top_p: float = 0.95
    # each model sample is also refined by the geometric search (relief cuts where it stretches,
    # islands glued back across its seams where that stays flat, collapsed islands split): both
    # the raw sample and the refined one are candidates
    refine: bool = True
    # random restarts (no model needed): the search started again from random seams the size of
    # the geometric ones, this many times; a restart replaces the default by the same rule
    restarts: int = 0
    # processes one mesh's parts are predicted in at once (GeometricOptions.parts_above); None:
    # every CPU this process may use. Never changes the result, only how long it takes
    workers: int | None = None
    # copies (GeometricOptions.copies) laid on their originals' islands in UV, sharing their
    # texture (a mirrored copy mirrors it, as artists share a texture between mirrored halves):
    # less texture for the same texel density, and a layout that overlaps by design
    stack_copies: bool = False


def choose_candidate(scores: list[Scores], names: list[str] | None = None) -> tuple[int, str]:
    """Index of the candidate to keep, and why. ``scores[0]`` is the geometric generator's.

    The rule (the paper's preference, applied to choosing): a candidate can replace the
    geometric one only if it wins on both metrics -- strictly lower distortion and strictly
    fewer islands (:func:`seamcrafter.metrics.dominates`) -- with no flipped face and no
    overlap. Among several such winners the one with the smallest product of its two ratios
    to the geometric candidate (islands ratio x distortion ratio) is kept; ties go to the
    lower index (earlier sample). With no winner, the geometric candidate stays.
    """
    base = scores[0]
    best, best_key = 0, None
    for i, s in enumerate(scores[1:], start=1):
        if s.flipped_fraction > 0 or s.overlap_fraction > 0 or not dominates(s, base):
            continue
        key = (s.islands / max(base.islands, 1)) * (s.distortion / base.distortion if base.distortion > 0 else 0.0)
        if best_key is None or key < best_key:
            best, best_key = i, key
    if best == 0:
        beaten = [i for i, s in enumerate(scores[1:], start=1) if dominates(base, s)]
        return 0, (f"no other candidate has both fewer islands and lower distortion than the geometric one"
                   f" ({len(beaten)} of {len(scores) - 1} lose on both)")
    s = scores[best]
    if names is not None:
        return best, (f"{names[best]} has fewer islands ({s.islands} vs {base.islands}) and lower "
                      f"distortion ({s.distortion:.4f} vs {base.distortion:.4f}) than the geometric one")
    return best, (f"model candidate {best - 1} has fewer islands ({s.islands} vs {base.islands}) and lower "
                  f"distortion ({s.distortion:.4f} vs {base.distortion:.4f}) than the geometric one")


def _sized(opt: PredictOptions, faces: int) -> PredictOptions:
    """``opt`` for a mesh of ``faces`` faces: past texture_max_faces, the angle-only path."""
    if opt.texture_max_faces is not None and faces > opt.texture_max_faces:
        return replace(opt, unwrap=replace(opt.unwrap, method="lscm"), geometric=replace(opt.geometric, area_weight=0.0))
    return opt


def predict_seams(V: np.ndarray, F: np.ndarray, options: PredictOptions | None = None):
    """Seam edges (k, 2) for the welded mesh V (n, 3), F (m, 3), and what was done (dict)."""
    opt = options or PredictOptions()
    return geometric_seams(V, F, opt.geometric)


def _reusable_flat(flat, opt: PredictOptions):
    """The generator's conformal flattening, when the final unwrap's method is LSCM too."""
    return flat if opt.unwrap.method == "lscm" else None


def predict_uv(mesh, options: PredictOptions | None = None):
    """Seams and UV map for a :class:`seamcrafter.mesh.Mesh`.

    Returns (uv (m, 3, 2) per-corner UVs in [0, 1]^2, info dict with the seam edges under
    ``"seam_edges"``, the generator's and unwrap's reports and seconds). With a checkpoint,
    ``info["candidates"]`` lists every candidate's scores and ``info["winner"]``/``["why"]``
    say which was kept (:func:`choose_candidate`).
    """
    opt = _sized(options or PredictOptions(), len(mesh.F))
    t = time.perf_counter()
    g = opt.geometric
    parts = mesh_parts(mesh.F) if g.parts_above and len(mesh.F) > g.parts_above and g.max_islands is None else None
    chunks = part_chunks(mesh.F, g, parts=parts)
    if chunks is not None:
        uv, info = _predict_parts(mesh, chunks, opt, parts)
    else:
        edges, gen, flat = geometric_seams(mesh.V, mesh.F, opt.geometric, return_flat=True)
        t_gen = time.perf_counter() - t
        uv, rep, all_edges, merges, _ = _unwrap_merged(mesh, edges, flat, opt)
        if opt.geometric.final_merge:
            gen["final_merges"] = merges
        info = {
            "method": "geometric",
            "seam_edges": all_edges,
            "generator": gen,
            "unwrap": rep.as_dict(),
            "seconds": {"seams": t_gen, "unwrap": rep.seconds.get("total", 0.0)},
        }
    if opt.checkpoint or opt.restarts:
        uv, info = _best_of_k(mesh, opt, uv, info)
    info["seconds"]["total"] = time.perf_counter() - t
    return uv, info


def _merge_final(mesh, uv, rep, islands, opt: PredictOptions, rotations: dict | None = None):
    """unwrap's islands glued back where the union lies flat (:func:`merge_islands`), and the
    layout packed again: (uv, report, seam edges, merges, the final FlatIslands). With ``max_islands``, merging goes
    on with ever more slack until there are no more islands than that, or nothing more glues."""
    g = opt.geometric
    t = time.perf_counter()
    slacks = [g.final_merge_slack]
    if g.max_islands is not None:
        slacks += [2.0 * (1 + g.final_merge_slack) - 1, 5.0 * (1 + g.final_merge_slack) - 1, float("inf")]
    total, first, repack = 0, rep, 0.0
    for k, slack in enumerate(slacks):
        if k and len(islands.pieces) <= g.max_islands:
            break
        edges, merges, reuse = merge_islands(mesh.V, mesh.F, uv, islands, g, opt.unwrap, slack=slack,
                                             stop_at=g.max_islands if k else 0)
        if merges == 0:
            continue
        total += merges
        uv, rep, extra, islands = unwrap(mesh.V, mesh.F, edges, opt.unwrap, reuse=reuse, return_islands=True,
                                         rotations=rotations)
        repack += rep.seconds.get("total", 0.0)
        edges = np.concatenate([edges, extra]) if len(extra) else edges
    seconds = time.perf_counter() - t
    if g.max_islands is not None and len(islands.pieces) > g.max_islands:
        rep.notes.append(f"{len(islands.pieces)} islands: no more neighbours glue flat, above max_islands {g.max_islands}")
    if total == 0:
        rep.seconds["merge"] = seconds
        return uv, rep, edges, 0, islands
    # the report of the whole job: the first unwrap's repairs, then the merges
    rep.split_islands += first.split_islands
    rep.flip_fallbacks += first.flip_fallbacks
    rep.seconds = {**{k: v for k, v in first.seconds.items() if k != "total"}, "merge": seconds - repack,
                   "repack": repack, "total": first.seconds.get("total", 0.0) + seconds}
    return uv, rep, edges, total, islands


def candidate_layout(mesh, edges, opt: PredictOptions, refine: bool = True):
    """A candidate's seams (k, 2) unwrapped: (uv (m, 3, 2), seam edges, UnwrapReport). With
    ``refine``, the seams first go through the geometric search (``initial_seams``) and the
    layout through the final merge, as the geometric candidate's do; without, they are
    unwrapped as given."""
    flat = None
    if refine:
        edges, _, flat = geometric_seams(mesh.V, mesh.F, opt.geometric, return_flat=True, initial_seams=edges)
    uv, rep, edges, _, _ = _unwrap_merged(mesh, edges, flat, opt, merge=refine)
    return uv, edges, rep


def _unwrap_merged(mesh, edges, flat, opt: PredictOptions, merge: bool = True, rotations: dict | None = None):
    """Seams unwrapped (reusing the generator's flattening ``flat`` where it fits), then, with
    ``merge`` and ``final_merge``, the islands glued back: (uv, report, seam edges, merges, the
    final FlatIslands, unpacked). ``rotations``: see :func:`unwrap` (the islands a merge leaves
    as they were keep their rotation when packed again, whether or not one is given)."""
    rotations = {} if rotations is None else rotations
    merging = merge and opt.geometric.final_merge
    # a layout the merge packs again is packed the quick way (the final packing comes after it)
    first = replace(opt.unwrap, packing="shelf") if merging else opt.unwrap
    uv, rep, extra, islands = unwrap(mesh.V, mesh.F, edges, first, reuse=_reusable_flat(flat, opt),
                                     return_islands=True, rotations=rotations)
    edges = np.concatenate([edges, extra]) if len(extra) else edges
    if merging:
        uv, rep, edges, merges, islands = _merge_final(mesh, uv, rep, islands, opt, rotations)
        if merges == 0 and first.packing != opt.unwrap.packing:
            # nothing glued: the first layout is the last, packed as asked (nothing is flattened
            # again: the islands are checked ones)
            t = time.perf_counter()
            n = len(islands.pieces)
            uv, again, _, islands = unwrap(mesh.V, mesh.F, edges, opt.unwrap, reuse=islands, return_islands=True,
                                           rotations=rotations)
            if len(islands.pieces) != n:  # its last check split an island: its cut is a seam too
                topo = edge_topology(mesh.F)
                edges = topo.E[~islands.joined & (topo.face_count >= 2)]
                rep.split_islands += again.split_islands
            rep.seconds["repack"] = rep.seconds.get("repack", 0.0) + time.perf_counter() - t
        return uv, rep, edges, merges, islands
    return uv, rep, edges, 0, islands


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


def _predict_parts(mesh, chunks, opt: PredictOptions, parts=None):
    """predict_uv's geometric candidate, chunk by chunk (``part_chunks``), the chunks spread over
    ``opt.workers`` processes, their islands packed together: (uv, info) as predict_uv's.
    parts: ``mesh_parts(mesh.F)``, when the caller has it.

    A big mesh's tasks go in one :class:`TaskPool`: the two halves' proxies
    (:func:`proxy_halves`), the copies (parts that copy earlier ones are left out of the
    chunks: they get their originals' islands), the mesh's own creases; then each chunk once
    the copies, the creases and the proxy of every half it lies in are known -- on the sci-fi
    helmet, whose first half takes MeshLab's collapse (parts with handles), the other CPU
    starts on the second half's chunks instead of waiting. A mesh with no proxy finds its
    copies and creases here, then its chunks go in one ``fork_map``."""
    from .isolate import TaskPool, cpu_count, fork_map
    from .mesh import Mesh

    V, F = mesh.V, mesh.F
    m = len(F)
    g = opt.geometric
    t0 = time.perf_counter()
    workers = opt.workers if opt.workers is not None else cpu_count()
    # a big mesh is decimated in two halves at once, not chunk by chunk: within each half the
    # collapse spends its faces where the surface needs them (proxy_halves) ... copies
    # included: the proxy of the parts searched is then the one they would have had alone
    # (decimated without the copies, the helmet's seams went 0.100 -> 0.116, the tea set's
    # 0.050 -> 0.058; with them 0.101 and 0.054, in the same time: docs/predict.md)
    halves = proxy_halves(F, chunks, g)
    half_of = np.full(m, -1, dtype=np.int64)
    for h, faces in enumerate(halves):
        half_of[faces] = h

    geo = face_geometry(V, F)
    area = geo.area
    parts = mesh_parts(F) if parts is None else parts  # (part_chunks had them)
    n_parts = parts[0]
    # the nest grid's texel, from the whole mesh's area (every face is in an island), so the
    # chunks can raster their islands on it; not where the layout will be shelf-packed anyway
    texel = None
    if opt.unwrap.packing == "nest" and not opt.stack_copies and n_parts <= NEST_MAX_ISLANDS:
        texel = nest_texel(float(np.sum(area)))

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
        return chunk(*payload[1:])

    def chunk(faces, proxy, creases):
        verts, Fl = np.unique(F[faces], return_inverse=True)
        sub = Mesh(V=V[verts], F=Fl.reshape(-1, 3))
        # (its layout is packed again with every chunk's: the quick way here)
        sopt = replace(opt, geometric=chunk_options(g, len(faces) / m, m),
                       unwrap=replace(opt.unwrap, packing="shelf"))
        t = time.perf_counter()
        # proxy "decimate": its half's decimation failed, the chunk is searched on its own
        edges, gen, flat = geometric_seams(sub.V, sub.F, sopt.geometric, return_flat=True, proxy=proxy,
                                           creases=creases)
        t_gen = time.perf_counter() - t
        rotations = {}
        _, rep, edges, merges, islands = _unwrap_merged(sub, edges, flat, sopt, rotations=rotations)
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
            masks = island_masks([(uv_l, Fl, area[fc]) for fc, Fl, uv_l, _ in pieces], texel,
                                 rotations={id(uv_l): (uv_l, R) for _, _, uv_l, R in pieces if R is not None})
        return {"edges": verts[edges], "pieces": pieces, "masks": masks, "generator": gen, "unwrap": rep,
                "seams": t_gen}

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
        t_chunks = time.perf_counter()
        results = fork_map(lambda k: chunk(*payloads[k]), len(chunks), workers, cost=[len(c) for c in chunks])
    else:
        found = on_mesh = None
        todo: list = []  # the chunks not yet given out (indices into chunks)
        done: dict = {}
        t_proxy = t_copies = 0.0
        t_chunks = None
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
                        t_chunks = t_chunks or time.perf_counter()
        results = [done[k] for k in range(len(chunks))]
    originals, copies = found
    noise = sum(n for _, n in half_creases.values())
    t_parts = time.perf_counter() - (t_chunks or t0)
    t = time.perf_counter()
    pieces = [p for r in results for p in r["pieces"]]
    masks = [x for r in results for x in (r["masks"] or [None] * len(r["pieces"]))]
    copied = _copied_pieces(pieces, originals, copies, m)
    if not opt.stack_copies:
        pieces += copied
        masks += [None] * len(copied)  # (rastered when packed: a mirrored copy's texels are its own)
    rotations = {id(uv_l): (uv_l, R) for _, _, uv_l, R in pieces if R is not None}
    placed = pack_islands([(uv_l, Fl, area[faces]) for faces, Fl, uv_l, _ in pieces], gap=opt.unwrap.gap,
                          rotations=rotations, method=opt.unwrap.packing, texel=texel,
                          masks=masks if texel is not None else None)
    uv = np.full((m, 3, 2), np.nan)
    for (faces, Fl, _, _), uv_p in zip(pieces, placed):
        uv[faces] = uv_p[Fl]
    if opt.stack_copies:  # each copy's corners take its original's corners' UVs
        for c in copies:
            uv[c.faces] = np.take_along_axis(uv[originals[c.original]], c.corners[:, :, None], axis=1)
    snapped = snap_degenerate_islands(V, F, uv, degenerate=geo.degenerate)
    t_pack = time.perf_counter() - t
    gen: dict = {"parts_chunks": len(chunks)}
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
    rep = UnwrapReport()
    for r in results:
        q = r["unwrap"]
        for key, v in q.as_dict().items():
            if key == "notes":
                rep.notes += list(v)
            elif key == "seconds":
                for name, sec in v.items():  # summed over the chunks: process time, not wall time
                    rep.seconds[name] = rep.seconds.get(name, 0.0) + sec
            else:
                setattr(rep, key, getattr(rep, key) + v)
    rep.islands = len(pieces) + (len(copied) if opt.stack_copies else 0) - snapped
    if opt.stack_copies and copies:
        rep.notes.append(f"{len(copies)} copied parts lie on their originals' islands in UV (overlapping by design)")
    rep.seconds["pack"] = rep.seconds.get("pack", 0.0) + t_pack
    edges = np.concatenate([r["edges"] for r in results]) if results else np.zeros((0, 2), dtype=np.int64)
    if copies:  # a copy's seams are its original's, edge for edge
        owner = np.full(len(V), -1, dtype=np.int64)
        for i, faces in enumerate(originals):
            owner[F[faces].reshape(-1)] = i
        of = owner[edges[:, 0]]
        edges = np.concatenate([edges] + [c.vertex(edges[of == c.original]) for c in copies])
    info = {
        "method": "geometric",
        "seam_edges": edges,
        "generator": gen,
        "unwrap": rep.as_dict(),
        "seconds": {"proxy": t_proxy, "copies": t_copies, "parts": t_parts, "pack": t_pack},
    }
    return uv, info


def _copied_pieces(pieces, originals, copies, m: int) -> list:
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


def _best_of_k(mesh, opt: PredictOptions, uv_geo, info):
    """Add the model's k candidates (raw and refined) and the random restarts to the geometric
    one, score all, keep the best."""
    t = time.perf_counter()
    layouts = [(uv_geo, info["seam_edges"], info["unwrap"])]
    names = ["geometric"]

    def add(name, edges, refine):
        uv, edges, rep = candidate_layout(mesh, edges, opt, refine)
        layouts.append((uv, edges, rep.as_dict()))
        names.append(name)

    if opt.checkpoint:
        from .sample import sample_seams

        sampled = sample_seams(mesh, opt.checkpoint, k=opt.k, seed=opt.seed, temperature=opt.temperature,
                               top_p=opt.top_p)
        info["seconds"]["sample"] = time.perf_counter() - t
        t = time.perf_counter()
        for i, edges in enumerate(sampled):
            add(f"model:{i}", edges, False)
            if opt.refine:
                add(f"model+refined:{i}", edges, True)
    size = max(1, len(info["seam_edges"]))
    for i in range(opt.restarts):
        add(f"restart:{i}", random_seams(mesh.V, mesh.F, size, seed=opt.seed * 1000 + i, options=opt.geometric), True)
    scores = [evaluate(mesh.V, mesh.F, uv).scores for uv, _, _ in layouts]
    info["seconds"]["candidates"] = time.perf_counter() - t
    win, why = choose_candidate(scores, names)
    info["candidates"] = [
        {"candidate": names[i], "islands": s.islands, "distortion": s.distortion,
         "seam_edges": int(len(layouts[i][1]))}
        for i, s in enumerate(scores)
    ]
    info["winner"] = info["candidates"][win]["candidate"]
    info["why"] = why
    if win:
        info["method"] = "model" if names[win].startswith("model") else "geometric"
        info["seam_edges"] = layouts[win][1]
        info["unwrap"] = layouts[win][2]
    return layouts[win][0], info
