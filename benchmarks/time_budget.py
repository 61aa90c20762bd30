"""Where `predict`'s time goes on a mesh, stage by stage, against xatlas on the same mesh.

    python benchmarks/time_budget.py MESH... [--out bench-out/time-budget] [--xatlas-limit-s 60]

Per mesh, in a child process each: `predict_uv` with its stages timed (MeshLab's decimation,
the proxy search, the full-mesh collapse splits, unwrap and its repair, the final merge) and
every LSCM solve counted by the stage that asked for it (faces flattened, as a multiple of the
mesh: what the repair's halving and the merge's regluing cost), plus one LSCM solve of the
whole mesh cut to disks, the floor of any full-mesh pass; then xatlas with default options.
Stages nest (the proxy search contains its own collapse splits; unwrap contains the repair),
so they don't add up to the total. predict runs in one process here (its chunks one after the
other): the total is then more than `seamcraft predict` takes with every CPU. Writes results.json and results.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import traceback
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from robustness import run_xatlas  # noqa: E402

from seamcrafter.isolate import run_isolated  # noqa: E402
from seamcrafter.mesh import load_mesh  # noqa: E402

STAGES = {  # (module, function) -> stage name
    ("decimate", "meshlab_collapse"): "decimate",
    ("decimate", "fast_collapse"): "decimate",
    ("geometric", "_search"): "search",
    ("geometric", "split_collapsed"): "collapse",
    ("predict", "unwrap"): "unwrap",
    ("unwrap", "_repair_round"): "repair",
    ("predict", "merge_islands"): "merge",
}
# which stage an LSCM solve belongs to: the innermost of these on the call stack
LSCM_STAGES = ("merge_islands", "_repair_round", "split_collapsed", "_relieve", "_merge_across_creases")


def budget(path: str) -> dict:
    import functools

    import igl

    from seamcrafter import decimate, geometric, predict, unwrap
    from seamcrafter.metrics import evaluate

    mesh = load_mesh(path)
    seconds: dict[str, float] = {}
    modules = {"decimate": decimate, "geometric": geometric, "predict": predict, "unwrap": unwrap}
    def timing(f, stage):
        @functools.wraps(f)
        def timed(*a, **k):
            t = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                seconds[stage] = seconds.get(stage, 0.0) + time.perf_counter() - t
        return timed

    for (mod, name), stage in STAGES.items():
        setattr(modules[mod], name, timing(getattr(modules[mod], name), stage))
    lscm = igl.lscm
    solves: dict[str, list[float]] = {}

    def counted(V, F, b, bc):
        t = time.perf_counter()
        out = lscm(V, F, b, bc)
        names = [f.name for f in traceback.extract_stack()]
        stage = next((s for s in LSCM_STAGES if s in names), "other")
        if "_search" in names:
            stage = "search " + stage  # (on the proxy, for a big mesh)
        x = solves.setdefault(stage, [0, 0.0])
        x[0] += len(F)
        x[1] += time.perf_counter() - t
        return out

    igl.lscm = counted
    t = time.perf_counter()
    # one process: the stages are timed here (a mesh of several parts spreads its chunks over
    # forked workers by default, whose clocks wouldn't come back); the stage times are then
    # process time summed over the chunks, not wall time
    uv, info = predict.predict_uv(mesh, predict.PredictOptions(workers=1))
    total = time.perf_counter() - t
    igl.lscm = lscm
    s = evaluate(mesh.V, mesh.F, uv).scores
    # the floor of a full-mesh pass: one LSCM solve of every island of the final seams at once
    flat = unwrap.flatten_islands(mesh.V, mesh.F, info["seam_edges"], unwrap.UnwrapOptions(method="lscm",
                                                                                         fallbacks=False))
    Fw = flat.wedge_of_corner
    sv, Fl = np.unique(Fw, return_inverse=True)
    pins = np.array([w for faces, *_ in flat.pieces for w in np.unique(Fw[faces])[[0, -1]]])
    t = time.perf_counter()
    lscm(mesh.V[flat.wedge_vertex[sv]], Fl.reshape(-1, 3), np.searchsorted(sv, pins),
         np.random.default_rng(0).random((len(pins), 2)))
    one_solve = time.perf_counter() - t
    m = len(mesh.F)
    return {"faces": m, "total_s": total, "stages_s": seconds, "one_lscm_of_the_mesh_s": one_solve,
            "lscm": {k: {"faces_x_mesh": v[0] / m, "seconds": v[1]} for k, v in solves.items()},
            "islands": s.islands, "distortion": s.distortion}


def xatlas_seconds(path: str) -> float:
    mesh = load_mesh(path)
    return run_xatlas(mesh.V, mesh.F)["seconds"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("meshes", nargs="+")
    ap.add_argument("--out", default="bench-out/time-budget")
    ap.add_argument("--limit-s", type=float, default=300.0)
    ap.add_argument("--xatlas-limit-s", type=float, default=60.0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for path in args.meshes:
        p = run_isolated(budget, path, timeout=args.limit_s)
        x = run_isolated(xatlas_seconds, path, timeout=args.xatlas_limit_s)
        row = {"mesh": Path(path).stem, **(p.value if p.status == "ok" else {"error": f"{p.status} {p.error}"}),
               "xatlas_s": x.value if x.status == "ok" else None}
        rows.append(row)
        print(json.dumps(row), flush=True)
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    names = list(dict.fromkeys(STAGES.values()))
    lines = ["| mesh | faces | xatlas s | predict s | " + " | ".join(f"{n} s" for n in names)
             + " | one LSCM of the mesh s | LSCM faces flattened (x mesh) by stage |",
             "|---|---:|---:|---:|" + "---:|" * len(names) + "---:|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['mesh']} | | | {r['error']} |")
            continue
        lscm = ", ".join(f"{k} {v['faces_x_mesh']:.1f}" for k, v in sorted(r["lscm"].items(), key=lambda kv: -kv[1]["faces_x_mesh"]))
        xs = "failed" if r["xatlas_s"] is None else f"{r['xatlas_s']:.2f}"
        lines.append(f"| {r['mesh']} | {r['faces']:,} | {xs} | {r['total_s']:.2f} | "
                     + " | ".join(f"{r['stages_s'].get(n, 0.0):.2f}" for n in names)
                     + f" | {r['one_lscm_of_the_mesh_s']:.3f} | {lscm} |")
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
