"""``seamcraft curate``: artist-UV meshes -> repaired, validated, normalised Parquet shards."""

from __future__ import annotations

import json

import click

from seamcrafter.curate import (
    REASONS,
    CurateOptions,
    Reporter,
    curate,
    rebuild_manifest,
)

from .common import EXIT_USAGE, ProgressBar, fail, handle_errors

_D = CurateOptions()


@click.command("curate")
@click.argument("inputs", nargs=-1, type=click.Path(path_type=str), metavar="INPUTS...")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False), metavar="CURATED",
              help="Curated folder (created; a rerun with the same folder resumes).")
@click.option("--workers", default=1, show_default=True, type=click.IntRange(1, 256), help="Meshes curated at once, each in its own process.")
@click.option("--shard-index", default=0, show_default=True, type=click.IntRange(min=0), help="This job's shard (array jobs: the task id).")
@click.option("--num-shards", default=1, show_default=True, type=click.IntRange(min=1), help="How many jobs split the inputs.")
@click.option("--chunk-size", default=_D.chunk_size, show_default=True, type=click.IntRange(min=1), help="Meshes per Parquet file (the unit of resumption).")
@click.option("--timeout", "timeout_s", default=_D.timeout_s, show_default=True, type=click.FloatRange(min=0.1), help="Seconds per mesh; past it the mesh is rejected (timeout).")
@click.option("--min-faces", default=_D.min_faces, show_default=True, type=click.IntRange(min=1), help="Reject meshes with fewer faces (after repair).")
@click.option("--max-faces", default=_D.max_faces, show_default=True, type=click.IntRange(min=1), help="Reject meshes with more faces (checked before parsing where possible).")
@click.option("--min-uv-coverage", default=_D.min_uv_coverage, show_default=True, type=click.FloatRange(0, 1), help="Least share of faces with UVs.")
@click.option("--max-overlap", default=_D.max_overlap, show_default=True, type=click.FloatRange(0, 1), help="Most UV overlap fraction (share of the layout covered twice).")
@click.option("--max-zero-area-uv", default=_D.max_zero_area_uv, show_default=True, type=click.FloatRange(0, 1), help="Most share of UV faces with zero UV area.")
@click.option("--max-islands-per-face", default=_D.max_islands_per_face, show_default=True, type=click.FloatRange(min=0), help="Most UV islands per face (over-fragmented layouts).")
@click.option("--max-nonmanifold-edges", default=_D.max_nonmanifold_edges, show_default=True, type=click.FloatRange(0, 1), help="Most share of edges with 3+ faces.")
@click.option("--json", "as_json", is_flag=True, help="Print the run's summary as JSON on stdout.")
@click.option("--rebuild-manifest", is_flag=True, help="Only rewrite CURATED/manifest.json and rejected.csv from the shard files present (after a sharded run).")
@handle_errors
def curate_cmd(inputs, out_dir, workers, shard_index, num_shards, chunk_size, timeout_s, min_faces, max_faces,
               min_uv_coverage, max_overlap, max_zero_area_uv, max_islands_per_face, max_nonmanifold_edges, as_json,
               rebuild_manifest):
    """Curate artist-UV meshes into training shards (docs/curated-format.md).

    INPUTS are mesh files, folders (searched recursively) and .txt lists of paths (one per line,
    relative to the list's folder). Each mesh is loaded, repaired (duplicate vertices, duplicate,
    degenerate and unreferenced elements; the per-corner UVs are kept exactly), validated against
    the thresholds below, its artist seams extracted and it is normalised into [-1, 1]^3. Each
    runs in its own process with a time limit: a bad, huge or crashing file is rejected with a
    reason and the run goes on.

    CURATED gets Parquet shards (one row per accepted mesh), manifest.json and rejected.csv
    (file, reason, detail). Rerunning the same command skips what is done; a killed run rerun
    gives the same rows. --shard-index/--num-shards split the inputs by a hash of their paths,
    so an array job of N tasks fans out with no coordinator.

    \b
    Examples:
      seamcraft curate ../shared/corpus -o data/curated --workers 2
      seamcraft curate meshes.txt -o curated/ --shard-index $SLURM_ARRAY_TASK_ID --num-shards 64
      seamcraft curate -o curated/ --rebuild-manifest
    """
    if rebuild_manifest:
        if inputs:
            fail("--rebuild-manifest takes no INPUTS", EXIT_USAGE)
        summary = _summary(rebuild_manifest_of(out_dir), None, out_dir)
        _print(summary, as_json)
        return
    if not inputs:
        fail("give INPUTS (mesh files, folders or .txt lists)", EXIT_USAGE)
    if shard_index >= num_shards:
        fail(f"--shard-index {shard_index} must be below --num-shards {num_shards}", EXIT_USAGE)
    if min_faces > max_faces:
        fail(f"--min-faces {min_faces} is above --max-faces {max_faces}", EXIT_USAGE)
    options = CurateOptions(min_faces=min_faces, max_faces=max_faces, min_uv_coverage=min_uv_coverage,
                            max_overlap=max_overlap, max_zero_area_uv=max_zero_area_uv,
                            max_islands_per_face=max_islands_per_face, max_nonmanifold_edges=max_nonmanifold_edges,
                            timeout_s=timeout_s, chunk_size=chunk_size)
    with _ProgressReporter() as rep:
        result = curate(inputs, out_dir, options, shard_index=shard_index, num_shards=num_shards,
                        workers=workers, reporter=rep)
    _print(_summary(result.manifest, result, out_dir), as_json)


def rebuild_manifest_of(out_dir):
    from pathlib import Path

    from seamcrafter.errors import SeamcraftError

    if not Path(out_dir).is_dir():
        raise SeamcraftError(out_dir, "no such curated folder")
    return rebuild_manifest(out_dir)


def _summary(manifest: dict, result, out_dir) -> dict:
    s = {"output": str(out_dir), "counts": manifest["counts"], "complete": manifest["complete"],
         "shards": manifest["num_shards"]}
    if result is not None:
        s["this_run"] = {"shard_inputs": result.shard_inputs, "chunks": result.chunks,
                         "chunks_resumed": result.chunks_resumed, "processed": result.processed,
                         "accepted": result.accepted, "rejected_by_reason": dict(sorted(result.rejected_by_reason.items())),
                         "seconds": round(result.seconds, 3), "meshes_per_s": round(result.meshes_per_s, 3)}
    return s


def _print(summary: dict, as_json: bool):
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    _table(summary)


def _table(summary: dict):
    """Accepted / rejected by reason, on stderr (stdout stays for --json)."""
    from rich.console import Console
    from rich.table import Table

    c = summary["counts"]
    t = Table(show_edge=False, header_style="bold", pad_edge=False, title=None)
    t.add_column("outcome", no_wrap=True)
    t.add_column("meshes", justify="right")
    t.add_column("what it means")
    t.add_row("[green]accepted[/green]", str(c["accepted"]), "")
    for reason, n in sorted(c["rejected_by_reason"].items(), key=lambda kv: (-kv[1], kv[0])):
        t.add_row(f"[red]{reason}[/red]", str(n), REASONS.get(reason, ""))
    console = Console(stderr=True)
    if not console.is_terminal:
        console = Console(stderr=True, width=max(120, console.width))
    console.print(t)
    line = f"{c['accepted']} accepted, {c['rejected']} rejected of {c['inputs']}"
    run = summary.get("this_run")
    if run and run["processed"]:
        line += (f"; this run: {run['processed']} curated in {run['seconds']:.1f} s ({run['meshes_per_s']:.2f} meshes/s), "
                 f"{run['chunks_resumed']} of {run['chunks']} chunks resumed")
    elif run:
        line += f"; nothing left to do ({run['chunks']} chunks already complete)"
    if not summary["complete"]:
        line += " (folder not complete: other shards pending)"
    console.print(line)


class _ProgressReporter(ProgressBar, Reporter):
    """curate's progress: one step per mesh, from the first mesh on."""

    label = "curate"

    def start(self, total, done):
        if total:
            self._start(total, done)

    def advance(self, source, status):
        from pathlib import Path

        self._advance(f"{Path(source).name}: {status}")

