"""How the search's area charge and the final map trade islands, distortion and texel stretch.

    python benchmarks/stretch_sweep.py [corpus] [--meshes 60] [--max-faces 8000]
        [--weights 0,0.1,0.2] [--flatten arap] --xatlas bench-out/stretch-v1/partial.jsonl

Predicts ``--meshes`` corpus meshes (at most ``--max-faces`` faces, picked at evenly spaced ranks
of size: ``ulp_spread.pick_meshes``, a fixed rule) once per area weight
(``GeometricOptions.area_weight``) with the ``--flatten`` final map, two at a time in child
processes, scores each with ``metrics.evaluate``, and prints per setting the medians of per-mesh
ratios to xatlas (read from a ``seamcraft bench`` partial.jsonl that has an xatlas row for each
mesh), the share of meshes with more than 5% of their surface off 2x in texel density, the share
whose worst island's area distortion is within 1.25, the median symmetric Dirichlet energy, and
the meshes with a flip or an overlap. This is how the defaults were chosen (docs/predict.md).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import replace
from multiprocessing import Pool
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ulp_spread import DEFAULT_CORPUS, pick_meshes  # noqa: E402


def _run(args):
    path, weight, flatten = args
    from seamcrafter.mesh import load_mesh
    from seamcrafter.metrics import evaluate
    from seamcrafter.prediction import PredictOptions, predict_uv

    mesh = load_mesh(path)
    opt = PredictOptions(texture_max_faces=None)
    opt = replace(opt, geometric=replace(opt.geometric, area_weight=weight), unwrap=replace(opt.unwrap, method=flatten))
    t = time.perf_counter()
    uv, _ = predict_uv(mesh, opt)
    seconds = time.perf_counter() - t
    s = evaluate(mesh.V, mesh.F, uv).scores
    return {"mesh": Path(path).name, "islands": s.islands, "distortion": s.distortion, "off": s.texel_off_2x,
            "worst": s.area_distortion_worst, "sd": s.symmetric_dirichlet,
            "bad": s.flipped_fraction > 0 or s.overlap_fraction > 0, "seconds": seconds}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("corpus", nargs="?", default=str(DEFAULT_CORPUS))
    ap.add_argument("--meshes", type=int, default=60)
    ap.add_argument("--max-faces", type=int, default=8000)
    ap.add_argument("--weights", default="0,0.1,0.2")
    ap.add_argument("--flatten", choices=["arap", "lscm"], default="arap")
    ap.add_argument("--xatlas", required=True, help="a seamcraft bench partial.jsonl with xatlas rows")
    args = ap.parse_args(argv)
    meshes = pick_meshes(Path(args.corpus), args.meshes, args.max_faces)
    xatlas = {}
    for line in open(args.xatlas):
        r = json.loads(line)
        if r["method"] == "xatlas" and r["status"] == "ok":
            xatlas[r["mesh"]] = r
    missing = [p.name for p in meshes if p.name not in xatlas]
    if missing:
        print(f"error: {args.xatlas}: no xatlas row for {missing[0]}", file=sys.stderr)
        return 1
    with Pool(2, maxtasksperchild=4) as pool:
        for w in [float(x) for x in args.weights.split(",")]:
            rows = pool.map(_run, [(str(p), w, args.flatten) for p in meshes], chunksize=1)
            isl = statistics.median(r["islands"] / max(1, xatlas[r["mesh"]]["islands"]) for r in rows)
            dis = statistics.median(r["distortion"] / xatlas[r["mesh"]]["distortion"] for r in rows
                                    if xatlas[r["mesh"]]["distortion"] > 0)
            print(f"{args.flatten} weight {w:g}: islands x{isl:.3f}, distortion x{dis:.3f}, "
                  f"> 5% off 2x {sum(r['off'] > 0.05 for r in rows) / len(rows):.1%}, "
                  f"worst island <= 1.25 {sum(r['worst'] <= 1.25 for r in rows) / len(rows):.1%}, "
                  f"sym. Dirichlet {statistics.median(r['sd'] for r in rows):.4f}, "
                  f"flips/overlaps {sum(r['bad'] for r in rows)}, {sum(r['seconds'] for r in rows):.1f} s", flush=True)
    xs = [xatlas[p.name] for p in meshes]
    print(f"xatlas: > 5% off 2x {sum(r['texel_off_2x'] > 0.05 for r in xs) / len(xs):.1%}, "
          f"worst island <= 1.25 {sum(r['area_distortion_worst'] <= 1.25 for r in xs) / len(xs):.1%}, "
          f"sym. Dirichlet {statistics.median(r['symmetric_dirichlet'] for r in xs):.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
