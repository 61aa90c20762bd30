"""Sweep a `predict` setting over a corpus: predict + score every mesh, against a baseline.

How the search's knobs were chosen: run once with the defaults, once with a change, compare.
Each mesh runs in a child process with a time limit (a crash or stall is a row with an error);
the code is imported before the children fork, so editing the checkout mid-run can't mix
versions. Quality figures are deterministic; times depend on --workers and the machine (cpu_s,
the child's CPU seconds, is steadier than runtime_s on a machine shared with others).

    python benchmarks/corpus_sweep.py ../shared/corpus --out bench-out/sweep-default.csv
    python benchmarks/corpus_sweep.py ../shared/corpus --set max_cuts=200 \
        --out bench-out/sweep-cuts200.csv --against bench-out/sweep-default.csv

--set NAME=VALUE sets a GeometricOptions field (VALUE parsed as JSON, else kept as text).
With --against, prints the medians of both runs, the per-mesh ratios to the baseline, how many
meshes changed and which changed most.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import seamcrafter.geometric  # noqa: F401  (loaded before the children fork)
import seamcrafter.metrics  # noqa: F401
import seamcrafter.predict  # noqa: F401
from seamcrafter.isolate import run_isolated
from seamcrafter.jobs import find_meshes

COLUMNS = ["mesh", "faces", "runtime_s", "cpu_s", "distortion", "islands", "flipped", "overlap", "error"]


def _one(path, overrides, workers=None):
    from seamcrafter.mesh import load_mesh
    from seamcrafter.metrics import evaluate
    from seamcrafter.predict import PredictOptions, predict_uv

    mesh = load_mesh(path)
    opt = PredictOptions(workers=workers)  # a mesh's parts: the CPUs the meshes at once leave it
    opt = replace(opt, geometric=replace(opt.geometric, **overrides))
    t, c = time.perf_counter(), time.process_time()
    uv, _info = predict_uv(mesh, opt)
    seconds, cpu = time.perf_counter() - t, time.process_time() - c
    s = evaluate(mesh.V, mesh.F, uv).scores
    return {"mesh": Path(path).name, "faces": len(mesh.F), "runtime_s": seconds, "cpu_s": cpu, "distortion": s.distortion,
            "islands": s.islands, "flipped": s.flipped_fraction, "overlap": s.overlap_fraction, "error": ""}


def _parse_sets(items):
    out = {}
    for item in items:
        name, _, value = item.partition("=")
        try:
            out[name] = json.loads(value)
        except ValueError:
            out[name] = value
    return out


def _read(path):
    with open(path, newline="") as fh:
        return {r["mesh"]: r for r in csv.DictReader(fh) if not r.get("error")}


def compare(new_csv, base_csv):
    """Lines comparing two sweep CSVs (meshes both ran)."""
    a, b = _read(base_csv), _read(new_csv)
    common = sorted(set(a) & set(b))
    if not common:
        return ["no mesh in common"]
    lines = []
    for name, d in (("baseline", a), ("new", b)):
        lines.append(f"{name}: median distortion {statistics.median(float(d[k]['distortion']) for k in common):.4f}, "
                     f"mean {statistics.mean(float(d[k]['distortion']) for k in common):.4f}, "
                     f"median islands {statistics.median(int(d[k]['islands']) for k in common)}, "
                     f"total islands {sum(int(d[k]['islands']) for k in common)}, "
                     f"total time {sum(float(d[k]['runtime_s']) for k in common):.0f} s"
                     + (f", CPU {sum(float(d[k]['cpu_s']) for k in common):.0f} s" if all(d[k].get("cpu_s") for k in common) else ""))
    diff = [(float(b[k]["distortion"]) - float(a[k]["distortion"]), k) for k in common
            if abs(float(b[k]["distortion"]) - float(a[k]["distortion"])) > 1e-9 or a[k]["islands"] != b[k]["islands"]]
    lines.append(f"{len(diff)} of {len(common)} meshes changed: {sum(d < 0 for d, _ in diff)} lower distortion, "
                 f"{sum(d > 0 for d, _ in diff)} higher")
    ranked = sorted(diff)
    for _d, k in ranked[:8] + (ranked[8:][-8:] if len(ranked) > 8 else []):
        lines.append(f"  {k}: distortion {float(a[k]['distortion']):.4f} -> {float(b[k]['distortion']):.4f}, "
                     f"islands {a[k]['islands']} -> {b[k]['islands']}")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("inputs", nargs="+", help="mesh files or folders")
    ap.add_argument("--out", required=True, help="CSV to write")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--limit-s", type=float, default=200.0)
    ap.add_argument("--against", help="a baseline CSV from an earlier sweep")
    args = ap.parse_args(argv)
    overrides = _parse_sets(args.sets)
    paths = find_meshes(args.inputs)

    from seamcrafter.isolate import cpu_count

    per_mesh = max(1, cpu_count() // max(1, args.workers))

    def job(p):
        o = run_isolated(_one, str(p), overrides, per_mesh, timeout=args.limit_s)
        if o.status == "ok":
            return o.value
        return {"mesh": p.name, "error": f"{o.status}: {(o.error or '').splitlines()[0] if o.error else ''}"}

    with ThreadPoolExecutor(max(1, args.workers)) as pool:
        rows = list(pool.map(job, paths))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    failed = [r for r in rows if r.get("error")]
    print(f"{len(rows)} meshes, {len(failed)} failed; {args.out}")
    if args.against:
        print("\n".join(compare(args.out, args.against)))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
