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

With --ab-out BASE.csv, every mesh is also run with the defaults (or --base-set NAME=VALUE),
right before or after the --set run (the order alternates from mesh to mesh), and those rows
go to BASE.csv: the two are then timed on the same machine state. Two sweeps run one after the
other are not: here, the meshes whose results didn't change ran 24% faster in the second.
    python benchmarks/corpus_sweep.py DIR --set split_overlapping_after=null \
        --out bench-out/no-split.csv --ab-out bench-out/default.csv
"""

from __future__ import annotations

import argparse
import csv
import json
import resource
import statistics
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import seamcrafter.geometric  # noqa: F401  (loaded before the children fork)
import seamcrafter.metrics  # noqa: F401
import seamcrafter.prediction  # noqa: F401
from seamcrafter.isolate import run_isolated
from seamcrafter.jobs import find_meshes

COLUMNS = ["mesh", "faces", "runtime_s", "cpu_s", "distortion", "islands", "flipped", "overlap", "error"]


def _one(path, overrides, workers=None):
    from seamcrafter.mesh import load_mesh
    from seamcrafter.metrics import evaluate
    from seamcrafter.prediction import PredictOptions, predict_uv

    mesh = load_mesh(path)
    opt = PredictOptions(workers=workers)  # a mesh's parts: the CPUs the meshes at once leave it
    opt = replace(opt, geometric=replace(opt.geometric, **overrides))
    def cpu_now():  # this process and the children it has waited for (a mesh's parts run in some)
        r = resource.getrusage(resource.RUSAGE_CHILDREN)
        return time.process_time() + r.ru_utime + r.ru_stime

    t, c = time.perf_counter(), cpu_now()
    uv, _info = predict_uv(mesh, opt)
    seconds, cpu = time.perf_counter() - t, cpu_now() - c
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
    ratio = [float(b[k]["runtime_s"]) / float(a[k]["runtime_s"]) for k in common if float(a[k]["runtime_s"]) > 0]
    cpu = [float(b[k]["cpu_s"]) / float(a[k]["cpu_s"]) for k in common if a[k].get("cpu_s") and float(a[k]["cpu_s"]) > 0]
    lines.append(f"per-mesh ratios to the baseline (medians): time {statistics.median(ratio):.3f}"
                 + (f", CPU {statistics.median(cpu):.3f}" if cpu else "")
                 + f"; median time {statistics.median(float(a[k]['runtime_s']) for k in common):.3f} -> "
                 f"{statistics.median(float(b[k]['runtime_s']) for k in common):.3f} s")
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
    ap.add_argument("--ab-out", help="also run a baseline, interleaved mesh by mesh, into this CSV")
    ap.add_argument("--base-set", dest="base_sets", action="append", default=[], metavar="NAME=VALUE",
                    help="the baseline's settings (with --ab-out; default: the defaults)")
    args = ap.parse_args(argv)
    overrides = _parse_sets(args.sets)
    base_overrides = _parse_sets(args.base_sets)
    paths = find_meshes(args.inputs)

    from seamcrafter.isolate import cpu_count

    per_mesh = max(1, cpu_count() // max(1, args.workers))

    def run(p, sets):
        o = run_isolated(_one, str(p), sets, per_mesh, timeout=args.limit_s)
        if o.status == "ok":
            return o.value
        return {"mesh": p.name, "error": f"{o.status}: {(o.error or '').splitlines()[0] if o.error else ''}"}

    def job(k):
        p = paths[k]
        if not args.ab_out:
            return run(p, overrides), None
        if k % 2:
            base = run(p, base_overrides)
            return run(p, overrides), base
        new = run(p, overrides)
        return new, run(p, base_overrides)

    with ThreadPoolExecutor(max(1, args.workers)) as pool:
        both = list(pool.map(job, range(len(paths))))
    rows = [r for r, _ in both]
    _write(args.out, rows)
    failed = [r for r in rows if r.get("error")]
    print(f"{len(rows)} meshes, {len(failed)} failed; {args.out}")
    against = args.against
    if args.ab_out:
        _write(args.ab_out, [b for _, b in both])
        against = args.ab_out
    if against:
        print("\n".join(compare(args.out, against)))
    return 1 if failed else 0


def _write(path, rows):
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    sys.exit(main())
