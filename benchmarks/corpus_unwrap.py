"""Corpus check for the foundation: artist UVs vs `unwrap --seams-from-uv`, mesh by mesh.

For every mesh in a folder: score the artist's UV map, re-flatten it along the artist's own
seams with `unwrap`, score that, and record both. Each mesh runs in a child process with a time
limit, so a crash or stall is recorded and never stops the run.

    python benchmarks/corpus_unwrap.py ../shared/corpus --out bench-out/corpus [--limit-s 120]

Writes per-mesh results (results.csv, results.json) and summary.md with the medians.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

from seamcrafter import __version__
from seamcrafter.isolate import run_isolated
from seamcrafter.jobs import find_meshes
from seamcrafter.mesh import load_mesh
from seamcrafter.metrics import evaluate
from seamcrafter.topology import uv_seam_edges
from seamcrafter.unwrap import unwrap


def check_one(path: str) -> dict:
    mesh = load_mesh(path)
    row = {"mesh": Path(path).name, "faces": mesh.n_faces}
    if not mesh.has_uv():
        row["skipped"] = "no UVs"
        return row
    art = evaluate(mesh.V, mesh.F, mesh.uv).scores
    t = time.perf_counter()
    uv, rep, _ = unwrap(mesh.V, mesh.F, uv_seam_edges(mesh.F, mesh.uv))
    t_unwrap = time.perf_counter() - t
    t = time.perf_counter()
    ours = evaluate(mesh.V, mesh.F, uv).scores
    t_score = time.perf_counter() - t
    row.update({
        "artist_islands": art.islands, "artist_distortion": art.distortion,
        "artist_flipped": art.flipped_fraction, "artist_overlap": art.overlap_fraction,
        "islands": ours.islands, "distortion": ours.distortion, "flipped": ours.flipped_fraction,
        "overlap": ours.overlap_fraction, "symmetric_dirichlet": ours.symmetric_dirichlet,
        "extra_cut_edges": rep.extra_cut_edges, "split_islands": rep.split_islands,
        "nonmanifold_edges": rep.nonmanifold_edges, "orientation_edges_cut": rep.orientation_edges_cut, "seconds_unwrap": t_unwrap, "seconds_score": t_score,
    })
    return row


def _med(xs):
    xs = [x for x in xs if x is not None and x == x]
    return statistics.median(xs) if xs else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder")
    ap.add_argument("--out", default="bench-out/corpus")
    ap.add_argument("--limit-s", type=float, default=300.0, help="time limit per mesh")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = find_meshes([args.folder])
    rows = []
    try:
        from rich.progress import track
    except ImportError:  # pragma: no cover
        track = lambda xs, **_: xs  # noqa: E731
    for p in track(paths, description="unwrap --seams-from-uv"):
        o = run_isolated(check_one, str(p), timeout=args.limit_s)
        if o.status == "ok":
            rows.append(o.value)
        else:
            rows.append({"mesh": p.name, "failure": o.status, "error": (o.error or "").splitlines()[0]})
    done = [r for r in rows if "distortion" in r]
    fails = [r for r in rows if "failure" in r]
    skipped = [r for r in rows if "skipped" in r]
    both = [r for r in done if r["artist_distortion"] == r["artist_distortion"]]
    summary = {
        "meshes": len(rows), "unwrapped": len(done), "failures": len(fails), "skipped_no_uv": len(skipped),
        "meshes_with_overlap": sum(r["overlap"] > 0 for r in done),
        "max_flipped_fraction": max((r["flipped"] for r in done), default=0.0),
        "total_flipped_fraction": (sum(r["flipped"] * r["faces"] for r in done) / max(1, sum(r["faces"] for r in done))),
        "median_distortion_artist": _med([r["artist_distortion"] for r in both]),
        "median_distortion_unwrap": _med([r["distortion"] for r in both]),
        "median_distortion_ratio": _med([r["distortion"] / r["artist_distortion"] for r in both if r["artist_distortion"] > 0]),
        "meshes_unwrap_lower_distortion": sum(r["distortion"] <= r["artist_distortion"] for r in both),
        "median_islands_artist": _med([r["artist_islands"] for r in done]),
        "median_islands_unwrap": _med([r["islands"] for r in done]),
        "meshes_same_islands": sum(r["islands"] == r["artist_islands"] for r in done),
        "median_seconds_unwrap": _med([r["seconds_unwrap"] for r in done]),
        "max_seconds_unwrap": max((r["seconds_unwrap"] for r in done), default=0.0),
        "seamcraft": __version__, "python": platform.python_version(), "machine": f"{platform.machine()}, {os.cpu_count()} cpus",
    }
    keys = sorted({k for r in rows for k in r})
    keys.remove("mesh")
    keys = ["mesh"] + keys
    with open(out / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    (out / "results.json").write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    lines = ["# unwrap --seams-from-uv on the corpus", "", "| figure | value |", "|---|---|"]
    lines += [f"| {k} | {v:.4g} |" if isinstance(v, float) else f"| {k} | {v} |" for k, v in summary.items()]
    if fails:
        lines += ["", "## failures", ""] + [f"- {r['mesh']}: {r['failure']} {r['error']}" for r in fails]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
