"""``seamcraft unwrap``: cut a mesh along seams, flatten and pack its UV islands."""

from __future__ import annotations

import json

import click

from seamcrafter.jobs import unwrap_file
from seamcrafter.unwrap import UnwrapOptions

from .common import fail, handle_errors, weld_option


@click.command("unwrap")
@click.argument("mesh", type=click.Path(dir_okay=False, path_type=str))
@click.option("--seams", "seams_path", type=click.Path(dir_okay=False), help="Seams file (.seams.json) to cut along.")
@click.option("--seams-from-uv", is_flag=True, help="Cut along the mesh's own UV seams (re-flatten its artist layout).")
@click.option("-o", "--output", default=None, type=click.Path(dir_okay=False),
              help="Unwrapped mesh to write (.obj or .glb; default: NAME.uv.obj beside MESH).")
@click.option("--preview", type=click.Path(dir_okay=False),
              help="Also write a PNG of the UV layout coloured by distortion, beside checker renders of the mesh.")
@click.option("--seams-out", type=click.Path(dir_okay=False), help="Also write the seams actually cut (given + extra cuts).")
@click.option("--method", type=click.Choice(["arap", "lscm"]), default="arap", show_default=True,
              help="arap keeps angles and areas; lscm is conformal (angles only: lowest |s1^2-s2^2|, more area stretch).")
@click.option("--arap-iterations", default=20, show_default=True, type=click.IntRange(0, 1000), help="ARAP iterations after LSCM.")
@click.option("--gap", default=0.004, show_default=True, type=click.FloatRange(0, 0.1), help="Space between packed islands (fraction of the square).")
@click.option("--packing", type=click.Choice(["nest", "shelf"]), default="nest", show_default=True,
              help="How islands are packed: nest (into each other's gaps) or shelf (bounding rectangles in rows: quicker).")
@click.option("--merge", is_flag=True,
              help="Then glue neighbouring islands back where the union lies flat (predict's final merge): seams "
                   "are only taken away; --seams-out writes the ones left.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@weld_option
@handle_errors
def unwrap_cmd(mesh, seams_path, seams_from_uv, output, preview, seams_out, method, arap_iterations, gap, packing, merge,
               as_json, weld):
    """Cut MESH along seams, flatten every island (LSCM, then ARAP) and pack them into [0,1]^2.

    Islands that are still closed or have handles get the fewest extra cuts that make them disks;
    islands that would flip or overlap themselves are split. The result is written with UVs
    whose splits are exactly the seams: to -o, or beside MESH as NAME.uv.obj (MESH itself is
    never written).

    \b
    Examples:
      seamcraft unwrap chair.obj --seams chair.seams.json
      seamcraft unwrap chair.obj --seams chair.seams.json -o chair_uv.obj --preview chair.png
      seamcraft unwrap chair.obj --seams-from-uv -o chair_reflattened.glb
    """
    if bool(seams_path) == bool(seams_from_uv):
        fail("give exactly one of --seams FILE or --seams-from-uv", 2)
    if output is None:
        from pathlib import Path

        output = str(Path(mesh).with_name(Path(mesh).stem + ".uv.obj"))
    opts = UnwrapOptions(method=method, arap_iterations=arap_iterations, gap=gap, packing=packing)
    s = unwrap_file(mesh, output, seams_path=seams_path, from_uv=seams_from_uv, preview_path=preview,
                    seams_out=seams_out, options=opts, weld=weld, merge=merge)
    if as_json:
        click.echo(json.dumps(s, indent=2))
        return
    sc = s["scores"]
    extra = ""
    if s["extra_cut_edges"]:
        extra = (f"; {s['extra_cut_edges']} extra cut edges made {s['closed_islands_cut'] + s['handle_islands_cut']} "
                 f"closed/handled islands into disks")
    if s["split_islands"]:
        extra += f"; split {s['split_islands']} islands that would flip or overlap"
    if s["merges"]:
        extra += f"; glued {s['merges']} islands back where flat"
    dist = "n/a" if sc["distortion"] is None else f"{sc['distortion']:.4f}"
    if sc.get("texel_off_2x") is not None and sc["texel_off_2x"] == sc["texel_off_2x"]:
        dist += f", {sc['texel_off_2x']:.0%} off 2x in texel density"
    click.echo(f"{output}: {s['islands']} islands, distortion {dist}, flipped {sc['flipped_fraction']:.2%}, "
               f"overlap {sc['overlap_fraction']:.2%} ({s['seconds']['total']:.2f} s){extra}")
    for note in s["notes"]:
        click.echo(f"note: {note}", err=True)
