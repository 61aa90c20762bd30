"""``seamcraft predict``: good seams and an unwrapped mesh for each input mesh."""

from __future__ import annotations

import json
from pathlib import Path

import click

from seamcrafter.geometric import GeometricOptions
from seamcrafter.jobs import find_meshes, predict_many
from seamcrafter.prediction import PredictOptions
from seamcrafter.unwrap import UnwrapOptions

from .common import EXIT_INPUT, ProgressBar, fail, handle_errors, weld_option

_G = GeometricOptions()  # the CLI's defaults are the library's


@click.command("predict")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=str))
@click.option("-o", "--output", "out_dir", default=None, type=click.Path(file_okay=False),
              help="Folder for the results (default: beside each input mesh, as NAME.seams.json, NAME.uv.obj, NAME.uv.png).")
@click.option("--format", "fmt", type=click.Choice(["obj", "glb"]), default="obj", show_default=True, help="Unwrapped mesh format.")
@click.option("--target-distortion", default=_G.target_distortion, show_default=True, type=click.FloatRange(0.0, None, min_open=True),
              help="Cut each island until its distortion is below this (lower: more seams, same islands).")
@click.option("--crease-angle", default=_G.crease_angle, show_default=True, type=click.FloatRange(0, 180),
              help="Edges bent more than this many degrees start as seams (then merged back where flat enough).")
@click.option("--max-cuts", default=_G.max_cuts, show_default=True, type=click.IntRange(0, 10000), help="Relief cuts per island at most.")
@click.option("--split-after", type=click.IntRange(0, None), default=_G.split_overlapping_after, show_default=True,
              help="Split an island whose layout overlaps itself after this many relief cuts, instead of cutting on "
                   "(0: never).")
@click.option("--search-flatten", type=click.Choice(["lscm", "arap"]), default=_G.search_method, show_default=True,
              help="Flattening the search ranks cuts by: lscm (faster), or arap (sees area stretch: lower distortion "
                   "on some organic meshes, about 15% more time).")
@click.option("--search-arap-below", type=click.IntRange(0, None), default=_G.search_arap_below, show_default=True,
              help="Meshes of at most this many faces are searched with arap whatever --search-flatten says (0: never).")
@click.option("--proxy-faces", type=click.IntRange(0, None), default=_G.proxy_faces, show_default=True,
              help=f"Meshes of more than {_G.proxy_above:,} faces are searched on a copy decimated to this many faces "
                   "(fewer: faster, coarser seams; 0: on the mesh itself, slow on big meshes).")
@click.option("--copies/--no-copies", default=True, show_default=True,
              help="Give parts that are copies of others (moved, turned, mirrored or scaled) the same seams and "
                   "islands, searched once.")
@click.option("--stack-copies", is_flag=True,
              help="Lay the copies' islands on their originals' in UV, sharing their texture (mirrored copies "
                   "mirror it): less texture for the same detail; the layout then overlaps by design.")
@click.option("--merge/--no-merge", default=True, show_default=True,
              help="After unwrapping, glue neighbouring islands back where the union lies flat (docs/predict.md).")
@click.option("--max-islands", type=click.IntRange(1, None), default=None,
              help="Keep gluing islands, past the distortion slack, until there are at most this many (or none glues flat).")
@click.option("--flatten", type=click.Choice(["auto", "arap", "lscm"]), default="auto", show_default=True,
              help="Final map: arap (keeps areas and angles: even texel density), lscm (conformal: the paper's "
                   "|s1^2-s2^2| alone, more area stretch), or auto: arap up to 20,000 faces, lscm (and no area "
                   "charge in the search) above, where arap costs the most time -- islands there that smear a "
                   "texture still relaxed by ARAP where that stays flip-free and overlap-free.")
@click.option("--area-weight", default=_G.area_weight, show_default=True, type=click.FloatRange(0.0, None),
              help="How much the search charges area stretch beside angle distortion (0: angles alone, as the paper).")
@click.option("--packing", type=click.Choice(["nest", "shelf"]), default="nest", show_default=True,
              help="How islands are packed: nest (into each other's gaps: more of the texture used) or shelf "
                   "(bounding rectangles in rows: quicker).")
@click.option("--checkpoint", type=click.Path(path_type=str), default=None,
              help="A trained checkpoint (seamcraft pretrain): its model adds -k candidates; the best is kept.")
@click.option("-k", "k", default=5, show_default=True, type=click.IntRange(1, 64), help="Model candidates per mesh (with --checkpoint).")
@click.option("--seed", default=0, show_default=True, type=int, help="Sampling seed (with --checkpoint).")
@click.option("--temperature", default=1.0, show_default=True, type=click.FloatRange(0.0, None), help="Sampling temperature (0: greedy).")
@click.option("--top-p", default=0.95, show_default=True, type=click.FloatRange(0.0, 1.0, min_open=True), help="Nucleus sampling.")
@click.option("--vertex-constrained/--unconstrained", default=True, show_default=True,
              help="With --checkpoint: every sampled endpoint a mesh vertex (each coordinate masked to the values a vertex allows), or the model's raw softmax.")
@click.option("--refine/--no-refine", default=True, show_default=True,
              help="With --checkpoint: also refine each model sample by the geometric search (both are candidates).")
@click.option("--restarts", default=0, show_default=True, type=click.IntRange(0, 64),
              help="Also restart the search from this many random seams; one replaces the default only if it wins on both metrics.")
@click.option("--no-preview", is_flag=True, help="Don't write the PNG previews.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON record per mesh instead of a line.")
@click.option("--workers", default=1, show_default=True, type=click.IntRange(1, 256),
              help="Meshes predicted at once, each in its own process (with one at a time, a big mesh of many parts spreads them over every CPU).")
@click.option("--limit-s", default=0.0, show_default=True, type=click.FloatRange(min=0.0),
              help="Time limit per mesh (seconds; 0: none); past it the mesh counts as failed.")
@click.option("--force", is_flag=True, help="Predict again meshes an earlier run into the same folder finished.")
@weld_option
@handle_errors
def predict_cmd(inputs, out_dir, fmt, target_distortion, crease_angle, max_cuts, split_after, search_flatten,
                search_arap_below, proxy_faces, copies, stack_copies, merge, max_islands, flatten, area_weight, packing, checkpoint, k, seed, temperature, top_p, vertex_constrained, refine,
                restarts, no_preview, as_json, workers, limit_s, force, weld):
    """Predict seams for each mesh and unwrap it: writes OUT/<name>.seams.json, OUT/<name>.obj
    (or .glb) and OUT/<name>.png; without -o, beside each mesh: <name>.seams.json,
    <name>.uv.obj (or .uv.glb) and <name>.uv.png (the input itself is never written). The PNG
    is the UV layout coloured by distortion beside two views of the mesh with a checker
    texture through the new UVs, the seams in red.

    INPUTS are mesh files or folders (searched recursively). The seams come from the geometric
    generator: hard creases, then cuts where the flattening stretches, then islands glued back
    along creases where the union stays flat; after unwrapping, neighbouring islands are glued
    back where the union lies flat (--no-merge: not; --max-islands N: more, until at most N).

    With --checkpoint, the model samples -k more candidates, each also refined by the geometric
    search (relief cuts, islands glued back across its seams, collapsed islands split;
    --no-refine skips that); every candidate is unwrapped and scored alike, and a model
    candidate replaces the geometric one only if it has both fewer islands and lower distortion
    (the smallest product of the two ratios among several; docs/predict.md). --restarts N, with
    or without a model, adds N searches started from random seams, chosen by the same rule.
    Each line says which won and why.

    Each mesh runs in a process of its own (--workers at once): a mesh that fails -- a bad
    file, a crash, a run past --limit-s -- is reported and the others go on; the exit code is 1
    if any failed. A rerun into the same folder skips the meshes it finished before (same
    file, same options, outputs still there); --force predicts them again. Runs into the same
    folder at the same time share its meshes: each predicts the ones no other has claimed.
    Ctrl-C stops the meshes in progress (exit code 130); a rerun resumes.

    \b
    Examples:
      seamcraft predict chair.obj
      seamcraft predict chair.obj -o out/
      seamcraft predict meshes/ -o out/ --format glb --json > predictions.jsonl
      seamcraft predict chair.obj -o out/ --checkpoint runs/small -k 8
      seamcraft predict library/ -o out/ --workers 4 --limit-s 300
    """
    if stack_copies and not copies:
        fail("--stack-copies lays copies on their originals: it needs --copies (the default)", 2)
    if out_dir is None:
        folder = next((i for i in inputs if Path(i).is_dir()), None)
        if folder is not None:
            fail(f"{folder} is a folder: give -o DIR for its results (without -o they go beside each mesh file)", 2)
    paths = find_meshes(inputs)
    # (folder, stem): outputs of one folder share it (every input's, without -o)
    places = [(None if out_dir is not None else p.resolve().parent, p.stem) for p in paths]
    if len(set(places)) != len(places):
        dup = sorted({s for (f, s) in places if places.count((f, s)) > 1})[0]
        fail(f"two inputs are named '{dup}': their outputs would overwrite each other", 2)
    opts = PredictOptions(geometric=GeometricOptions(target_distortion=target_distortion, crease_angle=crease_angle,
                                                      max_cuts=max_cuts, final_merge=merge, max_islands=max_islands,
                                                      split_overlapping_after=split_after or None,
                                                      search_method=search_flatten, area_weight=area_weight,
                                                      search_arap_below=search_arap_below,
                                                      proxy_faces=proxy_faces or _G.proxy_faces,
                                                      proxy_above=_G.proxy_above if proxy_faces else 0,
                                                      copies=copies),
                          unwrap=UnwrapOptions(method="arap" if flatten == "auto" else flatten, packing=packing),
                          texture_max_faces=PredictOptions().texture_max_faces if flatten == "auto" else None,
                          checkpoint=checkpoint, k=k, seed=seed,
                          temperature=temperature, top_p=top_p, vertex_constrained=vertex_constrained,
                          refine=refine, restarts=restarts,
                          stack_copies=stack_copies)
    if checkpoint:
        from seamcrafter.train import resolve_checkpoint

        resolve_checkpoint(checkpoint)  # a folder without a checkpoint fails here, once, not per mesh
    failed = 0

    def show(r):
        nonlocal failed
        if as_json:
            click.echo(json.dumps(r))
        if not r.get("ok", True):
            failed += 1
            click.echo(f"error: {r['mesh']}: {r['error']}", err=True)
            return
        if as_json:
            return
        d = "n/a" if r["distortion"] is None else f"{r['distortion']:.4f}"
        again = " (done before: resumed)" if r.get("resumed") else ""
        gen = r.get("generator") or {}
        chunks, copied = gen.get("parts_chunks"), gen.get("parts_copied")
        parts = f", its parts in {chunks} {'chunk' if chunks == 1 else 'chunks'}" if chunks else ""
        if copied:
            parts += f" and {copied} {'copy' if copied == 1 else 'copies'} of them"
        fill = f", filling {r['packing_fill']:.0%} of its square" if r.get("packing_fill") is not None else ""
        if r.get("texel_off_2x") is not None:  # (records from before it was scored have none)
            d += f", {r['texel_off_2x']:.0%} of the surface off 2x in texel density"
        click.echo(f"{Path(r['outputs']['mesh'])}: {r['islands']} islands, distortion {d}{fill}, "
                   f"{r['seam_edges']} seam edges{parts} ({r['seconds']['all']:.2f} s){again}")
        if "winner" in r:
            click.echo(f"  kept {r['winner']}: {r['why']}")
        for note in r.get("notes", []):
            click.echo(f"  note: {note}")

    run = dict(fmt=fmt, preview=not no_preview, options=opts, workers=workers, limit_s=limit_s, resume=not force, weld=weld)
    bar = ProgressBar()
    bar.label = "predicting"
    with bar:
        if not as_json:  # a bar even for one mesh: a big one takes a while, and the clock shows it's alive
            bar._start(len(paths))

        def step(r):
            show(r)
            bar._advance(Path(r["mesh"]).name)

        predict_many(paths, out_dir, on_record=step, **run)
    if failed:
        raise SystemExit(EXIT_INPUT)
