"""Seams to a checked layout: the unwrap stage and the final merge of ``predict``.

:func:`unwrap_merged` takes a mesh's seam edges to a flip-free, overlap-free layout
(:func:`seamcrafter.unwrap.unwrap`), then glues neighbouring islands back where the union lies
flat (:func:`seamcrafter.merge.merge_islands`, :func:`merge_final`) and packs again. Both the
whole-mesh path (:func:`seamcrafter.prediction.predict_uv`) and each chunk of a mesh predicted in
parts (:mod:`seamcrafter.parts`) end here.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from .merge import merge_islands
from .topology import edge_topology
from .unwrap import unwrap

if TYPE_CHECKING:
    from .prediction import PredictOptions


def reusable_flat(flat, opt: PredictOptions):
    """The generator's conformal flattening, when the final unwrap's method is LSCM too."""
    return flat if opt.unwrap.method == "lscm" else None


def unwrap_merged(mesh, edges, flat, opt: PredictOptions, merge: bool = True, rotations: dict | None = None):
    """Seams unwrapped (reusing the generator's flattening ``flat`` where it fits), then, with
    ``merge`` and ``final_merge``, the islands glued back: (uv, report, seam edges, merges, the
    final FlatIslands, unpacked). ``rotations``: see :func:`unwrap` (the islands a merge leaves
    as they were keep their rotation when packed again, whether or not one is given)."""
    rotations = {} if rotations is None else rotations
    merging = merge and opt.geometric.final_merge
    # a layout the merge packs again is packed the quick way (the final packing comes after it)
    first = replace(opt.unwrap, packing="shelf") if merging else opt.unwrap
    if merging and first.relax_with == "arap":
        # relaxed only once the merge is done: a union glued from relaxed islands smeared again
        # (a makehuman body: 26% -> 61% of its surface off 2x)
        first = replace(first, relax_with="none")
    uv, rep, extra, islands = unwrap(mesh.V, mesh.F, edges, first, reuse=reusable_flat(flat, opt),
                                     return_islands=True, rotations=rotations)
    edges = np.concatenate([edges, extra]) if len(extra) else edges
    if merging:
        uv, rep, edges, merges, islands = merge_final(mesh, uv, rep, islands, opt, rotations)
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


def merge_final(mesh, uv, rep, islands, opt: PredictOptions, rotations: dict | None = None):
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
