"""``seamcraft bench``: every method on every mesh, scored alike; the paper's Table 1."""

from __future__ import annotations

import sys

import click

from seamcrafter.bench import BenchConfig, BenchUsageError, Reporter, parse_methods, resolve_reference, run_bench

from .common import EXIT_USAGE, ProgressBar, fail, handle_errors


@click.command("bench")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=str), metavar="DIR_OR_FILES...")
@click.option("--methods", "methods_spec", default="geometric,xatlas,artist", show_default=True,
              help="Comma-separated: geometric, xatlas, artist, model:CKPT, blender, partuv.")
@click.option("-o", "--output", "report_dir", required=True, type=click.Path(file_okay=False), metavar="REPORT_DIR",
              help="Report folder (created; a rerun with the same folder resumes).")
@click.option("--limit-s", default=120.0, show_default=True, type=click.FloatRange(min=0.1),
              help="Time limit per method and mesh (seconds); past it the method counts as failed (timeout).")
@click.option("--reference", default=None, help="Method the per-mesh ratios are taken against [default: xatlas if run, else the first].")
@click.option("--workers", default=1, show_default=True, type=click.IntRange(1, 256),
              help="(mesh, method) pairs run at once, each in its own process. Keep 1 for runtimes you will report.")
@click.option("--max-faces", default=None, type=click.IntRange(min=1), help="Leave out meshes with more faces than this.")
@click.option("--min-faces", default=None, type=click.IntRange(min=1), help="Leave out meshes with fewer faces than this.")
@click.option("--repeat", default=1, show_default=True, type=click.IntRange(1, 100),
              help="Time each method this many times per mesh (each run a fresh process, the methods in turn): "
                   "runtime_s is the median, the scores the first run's.")
@click.option("--seed", default=0, show_default=True, type=int, help="Seeds random, numpy and torch in each method's process.")
@click.option("--blender-python", type=click.Path(dir_okay=False), default=None,
              help="A Python with bpy (or a blender binary): enables the blender method (Smart UV Project).")
@click.option("--partuv-python", type=click.Path(dir_okay=False), default=None,
              help="A Python with partuv and scikit-learn (make partuv): enables the partuv method.")
@click.option("--retry-failed", is_flag=True, help="On resume, run again the pairs that failed before (e.g. with a longer --limit-s).")
@handle_errors
def bench_cmd(inputs, methods_spec, report_dir, limit_s, reference, workers, max_faces, min_faces, repeat, seed,
              blender_python, partuv_python, retry_failed):
    """Benchmark seam methods over meshes: distortion, fragments (UV islands), runtime.

    Every method runs on every mesh in its own process with a time limit: a crash, a stall or
    an error is recorded as that method's failure on that mesh and the bench goes on. Every
    UV map is scored by the same scorer (docs/metrics.md) on the same welded mesh.

    \b
    Methods:
      geometric   seamcraft's geometric seams (seamcrafter.prediction)
      xatlas      the xatlas baseline (default options)
      artist      the mesh's own UVs (meshes without UVs fail with 'no UVs')
      model:CKPT  the learned model: a run folder or RUN/ckpt-<step> (one sample, unwrapped)
      blender     Blender's Smart UV Project (needs --blender-python)
      partuv      PartUV's CPU core, a part tree from face normals, charts packed by ours
                  (needs --partuv-python)

    REPORT_DIR gets results.csv and results.json (one row per mesh and method, plus the run's
    versions, machine and arguments), report.md (Table 1 per method, ratios to the reference
    method) and scatter.png. Results are appended to REPORT_DIR/partial.jsonl as they finish:
    rerunning with the same REPORT_DIR skips the pairs already there. See docs/bench.md.

    \b
    Examples:
      seamcraft bench ../shared/corpus --methods geometric,xatlas,artist -o bench-out/table1
      seamcraft bench meshes/ --methods xatlas,artist -o out/ --limit-s 60 --max-faces 50000
      seamcraft bench ../shared/corpus --methods geometric,xatlas --min-faces 20001 --repeat 3 -o out/big
      seamcraft bench a.obj b.glb --methods artist,blender --blender-python ~/bpy/bin/python -o out/
    """
    try:
        methods = parse_methods(methods_spec, blender_python, partuv_python)
        ref = resolve_reference(methods, reference)
    except BenchUsageError as err:
        fail(str(err), EXIT_USAGE)
    if min_faces is not None and max_faces is not None and min_faces > max_faces:
        fail(f"--min-faces {min_faces} is more than --max-faces {max_faces}: no mesh would be benched", EXIT_USAGE)
    config = BenchConfig(methods=methods, reference=ref, limit_s=limit_s, workers=workers, max_faces=max_faces,
                         min_faces=min_faces, repeat=repeat, seed=seed, blender_python=blender_python, partuv_python=partuv_python, retry_failed=retry_failed,
                         arguments={"inputs": list(inputs), "methods": methods_spec, "output": report_dir,
                                    "limit_s": limit_s, "reference": reference, "workers": workers,
                                    "max_faces": max_faces, "min_faces": min_faces, "repeat": repeat, "seed": seed, "blender_python": blender_python, "partuv_python": partuv_python,
                                    "retry_failed": retry_failed, "argv": sys.argv[1:]})
    with _ProgressReporter() as rep:
        result = run_bench(inputs, report_dir, config, rep)
    click.echo(_table1(result.report_md))
    n_fail = sum(r["status"] != "ok" for r in result.rows)
    click.echo(f"{len(result.rows)} results ({result.ran} run now, {result.resumed} resumed), {n_fail} failed; "
               f"report in {report_dir}/report.md", err=True)


def _table1(md: str) -> str:
    """The first table of report.md (Table 1), for the terminal."""
    lines = md.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("## Table 1"))
    end = next((i for i in range(start + 2, len(lines)) if not lines[i].startswith("|")), len(lines))
    return "\n".join(lines[start:end])


class _ProgressReporter(ProgressBar, Reporter):
    """bench's progress: one step per (mesh, method) result."""

    label = "bench"

    def start(self, total, done):
        self._start(total, done)

    def advance(self, row, n=1):
        self._advance("" if row is None else f"{row['mesh']} {row['method']}: {row['status']}", n)

