"""``seamcraft score``: the seam evaluation system over one mesh, many, or a folder."""

from __future__ import annotations

import csv
import io
import json
from functools import partial
from pathlib import Path

import click

from seamcrafter.errors import SeamcraftError
from seamcrafter.io_util import atomic_write_text, ensure_writable, remove_stale_temps
from seamcrafter.isolate import can_fork, failure_reason
from seamcrafter.jobs import failed_record, find_meshes, preview_names, score_file, warm_up

from .common import EXIT_INPUT, ProgressBar, fail, handle_errors, weld_option

COLUMNS = ["mesh", "ok", "faces", "uv_coverage", "islands", "distortion", "texel_off_2x", "area_distortion_worst",
           "area_distortion_mean", "symmetric_dirichlet", "flipped_fraction",
           "overlap_fraction", "packing_fill", "seam_length", "seam_edges", "degenerate_faces", "degenerate_islands",
           "zero_area_uv_faces", "seconds_total", "error"]


@click.command("score")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=str))
@click.option("--seams", "seams_path", type=click.Path(dir_okay=False), help="Score the UV map unwrap makes from this seams file (one MESH).")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON list of records instead of a table.")
@click.option("--csv", "as_csv", is_flag=True, help="Print CSV instead of a table.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write the JSON/CSV there instead of stdout (format from --json/--csv or the extension; - is stdout).")
@click.option("--preview", type=click.Path(), help="PNG of the UV layout coloured by distortion beside checker renders of the mesh through those UVs; a folder when scoring several meshes.")
@click.option("--overlap-resolution", default=1024, show_default=True, type=click.IntRange(64, 8192), help="Grid used to measure UV overlap.")
@click.option("--workers", default=1, show_default=True, type=click.IntRange(1, 256),
              help="Meshes scored at once, each in its own process.")
@click.option("--limit-s", default=0.0, show_default=True, type=click.FloatRange(min=0.0),
              help="Time limit per mesh (seconds; 0: none), each mesh then in its own process.")
@weld_option
@handle_errors
def score_cmd(inputs, seams_path, as_json, as_csv, output, preview, overlap_resolution, workers, limit_s, weld):
    """Score UV maps: distortion, islands, and more (docs/metrics.md defines each number).

    INPUTS are meshes with UVs, or folders of them (searched recursively). With --seams FILE,
    the single MESH is unwrapped along those seams first and the result is scored.
    A mesh that can't be scored is reported and the others go on; the exit code is 1 if any failed.
    With --workers N or --limit-s S each mesh runs in a process of its own: a crash or a run past
    S seconds fails that mesh only. Records keep the order of the inputs.

    \b
    Examples:
      seamcraft score chair.obj
      seamcraft score corpus/ --json -o scores.json
      seamcraft score corpus/ --csv -o scores.csv --workers 4 --limit-s 120
      seamcraft score chair.obj --seams chair.seams.json --preview chair.png
    """
    if as_json and as_csv:
        fail("give at most one of --json and --csv", 2)
    fmt = "json" if as_json else "csv" if as_csv else None
    if output and fmt is None:
        fmt = "csv" if output.lower().endswith(".csv") else "json"
    if output:
        ensure_writable(output)
    paths = find_meshes(inputs)
    if seams_path and len(paths) != 1:
        fail("--seams scores exactly one MESH", 2)
    many = len(paths) > 1
    if preview and many:
        Path(preview).mkdir(parents=True, exist_ok=True)

    names = dict(zip(paths, preview_names(paths)))

    def preview_for(p: Path):
        if not preview:
            return None
        return str(Path(preview) / names[p]) if many else preview

    isolate = (workers > 1 or limit_s > 0) and can_fork()
    job = partial(_score_one, seams_path=seams_path, res=overlap_resolution, weld=weld)
    if isolate:
        warm_up(predict=seams_path is not None)
    items = [(p, preview_for(p)) for p in paths]
    # a killed earlier run's temp files beside these outputs (another live run's stay)
    remove_stale_temps([q for _, q in items if q] + ([output] if output else []))
    bar = ProgressBar()
    bar.label = "scoring"
    with bar:
        if many:
            bar._start(len(paths))
        if isolate:
            from seamcrafter.workers import map_isolated_interruptibly

            outcomes = map_isolated_interruptibly(job, items, workers=workers, timeout=limit_s or float("inf"),
                                                  on_done=lambda i, o: bar._advance(paths[i].name))
            records = [o.value if o.status == "ok" else
                       {"mesh": str(p), "ok": False, "error": failure_reason(o, limit_s)}
                       for p, o in zip(paths, outcomes)]
        else:
            records = []
            for item in items:
                records.append(job(item))
                bar._advance(item[0].name)

    failed = [r for r in records if not r["ok"]]
    if not many and failed:
        fail(f"{failed[0]['mesh']}: {failed[0]['error']}")
    for r in failed:
        click.echo(f"error: {r['mesh']}: {r['error']}", err=True)
    if fmt == "json":
        text = json.dumps(records, indent=2) + "\n"
    elif fmt == "csv":
        text = _csv(records)
    else:
        text = None
    if text is not None:
        if output:
            atomic_write_text(output, text)
        else:
            click.echo(text, nl=False)
    else:
        _table(records)
    if failed:
        raise SystemExit(EXIT_INPUT)


def _score_one(item, seams_path, res, weld=0.0):
    p, preview_path = item
    try:
        return score_file(p, seams_path=seams_path, preview_path=preview_path, overlap_resolution=res, weld=weld)
    except SeamcraftError as err:
        return failed_record(p, err)


def _csv(records) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore")
    w.writeheader()
    for r in records:
        row = dict(r)
        row["seconds_total"] = r.get("seconds", {}).get("total")
        w.writerow(row)
    return buf.getvalue()


def _fmt(v, spec):
    return "n/a" if v is None else format(v, spec)


def _table(records):
    from rich.console import Console
    from rich.table import Table

    t = Table(show_edge=False, header_style="bold", pad_edge=False)
    t.add_column("mesh", justify="left", no_wrap=True)
    for col, just in [("faces", "right"), ("islands", "right"), ("distortion", "right"),
                      ("off 2x", "right"), ("area dist. worst", "right"), ("sym. Dirichlet", "right"), ("flipped", "right"), ("overlap", "right"), ("fill", "right"),
                      ("seam len", "right"), ("s", "right")]:
        t.add_column(col, justify=just, no_wrap=True)
    names = [Path(r["mesh"]).name for r in records]
    if len(set(names)) != len(names):  # same file name in two folders: show the paths
        names = [r["mesh"] for r in records]
    for r, name in zip(records, names):
        if not r["ok"]:
            t.add_row(name, "", "", f"[red]{r['error']}[/red]", "", "", "", "", "", "", "", "")
            continue
        t.add_row(name, str(r["faces"]), str(r["islands"]), _fmt(r["distortion"], ".4f"),
                  _fmt(r["texel_off_2x"], ".1%"), _fmt(r["area_distortion_worst"], ".3f"),
                  _fmt(r["symmetric_dirichlet"], ".3f"), _fmt(r["flipped_fraction"], ".2%"),
                  _fmt(r["overlap_fraction"], ".2%"), _fmt(r["packing_fill"], ".0%"), _fmt(r["seam_length"], ".2f"), f"{r['seconds']['total']:.2f}")
    console = Console()
    if not console.is_terminal:  # piped or captured: don't squeeze the table into 80 columns
        console = Console(width=max(200, console.width))
    console.print(t)
