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

from .copies import mesh_parts
from .geometric import GeometricOptions, geometric_seams, random_seams
from .layout import unwrap_merged
from .metrics import Scores, dominates, evaluate
from .parts import part_chunks, predict_in_parts
from .unwrap import UnwrapOptions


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
    # every sampled endpoint a mesh vertex (seamcrafter.vertex_constraint); False: the raw softmax
    vertex_constrained: bool = True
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
        # ... its islands that smear a texture still relaxed by ARAP, once the final merge is done
        relax = "arap" if opt.unwrap.relax_with != "none" and opt.unwrap.relax_above_area_distortion is not None else "none"
        return replace(opt, unwrap=replace(opt.unwrap, method="lscm", relax_with=relax),
                       geometric=replace(opt.geometric, area_weight=0.0))
    return opt


def predict_seams(V: np.ndarray, F: np.ndarray, options: PredictOptions | None = None):
    """Seam edges (k, 2) for the welded mesh V (n, 3), F (m, 3), and what was done (dict)."""
    opt = options or PredictOptions()
    return geometric_seams(V, F, opt.geometric)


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
    # parts: a mesh of several parts goes chunk by chunk (seamcrafter.parts: proxy, copies,
    # creases, then per chunk search, trace back, unwrap, merge; all packed together) ...
    parts = mesh_parts(mesh.F) if g.parts_above and len(mesh.F) > g.parts_above and g.max_islands is None else None
    chunks = part_chunks(mesh.F, g, parts=parts)
    if chunks is not None:
        uv, info = predict_in_parts(mesh, chunks, opt, parts)
    else:  # ... a mesh of one part (or a small one) whole
        uv, info = _predict_whole(mesh, opt)
    # best-of-K: the model's candidates and random restarts against the geometric one
    if opt.checkpoint or opt.restarts:
        uv, info = _best_of_k(mesh, opt, uv, info)
    info["seconds"]["total"] = time.perf_counter() - t
    return uv, info


def _predict_whole(mesh, opt: PredictOptions):
    """predict_uv's geometric candidate for a mesh searched whole: the search (on a proxy for a
    big mesh, its seams traced back: :func:`seamcrafter.geometric.geometric_seams`), then unwrap
    and final merge (:func:`seamcrafter.layout.unwrap_merged`). Returns (uv, info)."""
    t = time.perf_counter()
    edges, gen, flat = geometric_seams(mesh.V, mesh.F, opt.geometric, return_flat=True)
    t_gen = time.perf_counter() - t
    uv, rep, all_edges, merges, _ = unwrap_merged(mesh, edges, flat, opt)
    if opt.geometric.final_merge:
        gen["final_merges"] = merges
    info = {
        "method": "geometric",
        "seam_edges": all_edges,
        "generator": gen,
        "unwrap": rep.as_dict(),
        "seconds": {"seams": t_gen, "unwrap": rep.seconds.get("total", 0.0)},
    }
    return uv, info


def candidate_layout(mesh, edges, opt: PredictOptions, refine: bool = True):
    """A candidate's seams (k, 2) unwrapped: (uv (m, 3, 2), seam edges, UnwrapReport). With
    ``refine``, the seams first go through the geometric search (``initial_seams``) and the
    layout through the final merge, as the geometric candidate's do; without, they are
    unwrapped as given."""
    flat = None
    if refine:
        edges, _, flat = geometric_seams(mesh.V, mesh.F, opt.geometric, return_flat=True, initial_seams=edges)
    uv, rep, edges, _, _ = unwrap_merged(mesh, edges, flat, opt, merge=refine)
    return uv, edges, rep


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
                               top_p=opt.top_p, vertex_constrained=opt.vertex_constrained)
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
