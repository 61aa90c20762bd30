"""Hard inputs for `predict`: the cases that crash or stall xatlas, and a 200k-face mesh.

    python benchmarks/robustness.py [--out bench-out/robustness] [--xatlas-limit-s 60] [--huge]

Meshes (made here, seeded): a smooth icosphere of 81,920 faces (xatlas SIGSEGVs in its packer),
the same sphere with 2% radial noise (xatlas took 394 s and made 14,300 charts), and a bumpy
lat-long sphere of ~200k faces. Each goes through `predict_uv` in a child process with a time
limit; xatlas runs on the same meshes in a child process for comparison (crash/stall recorded).
--huge adds icospheres of 327,680 and 1,310,720 faces with radial noise of 0.3 of an edge
(minutes each: set --limit-s to 900 or more).
Writes results.json and results.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_unwrap_score import bumpy_sphere  # noqa: E402

from seamcrafter.isolate import run_isolated  # noqa: E402
from seamcrafter.mesh import Mesh  # noqa: E402
from seamcrafter.metrics import evaluate  # noqa: E402


def noisy_icosphere(subdivisions: int, share_of_edge: float = 0.3, seed: int = 0):
    """An icosphere whose vertices move radially by N(0, share_of_edge x its mean edge)."""
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=subdivisions)
    V = np.asarray(ico.vertices, dtype=np.float64)
    F = np.asarray(ico.faces, dtype=np.int64)
    edge = float(np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1).mean())
    rng = np.random.default_rng(seed)
    return V * (1 + share_of_edge * edge * rng.standard_normal((len(V), 1))), F


def huge_meshes():
    return [(f"icosphere {n}, noise 0.3 edge", *noisy_icosphere(s)) for s, n in ((7, "327k"), (8, "1.3M"))]


def meshes():
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=6)
    V = np.asarray(ico.vertices, dtype=np.float64)
    F = np.asarray(ico.faces, dtype=np.int64)
    rng = np.random.default_rng(0)
    noisy = V * (1 + 0.02 * rng.standard_normal((len(V), 1)))
    Vb, Fb, _ = bumpy_sphere(200_000)
    return [("smooth icosphere", V, F), ("icosphere, 2% radial noise", noisy, F), ("bumpy sphere 200k", Vb, Fb)]


def run_predict(V, F):
    from seamcrafter.prediction import predict_uv

    t = time.perf_counter()
    uv, info = predict_uv(Mesh(V, F))
    seconds = time.perf_counter() - t
    s = evaluate(V, F, uv).scores
    return {"seconds": seconds, "islands": s.islands, "distortion": s.distortion, "flipped": s.flipped_fraction,
            "overlap": s.overlap_fraction, "seam_edges": int(len(info["seam_edges"]))}


def run_xatlas(V, F):
    import xatlas

    t = time.perf_counter()
    atlas = xatlas.Atlas()
    atlas.add_mesh(V.astype(np.float32), F.astype(np.uint32))
    atlas.generate()
    return {"seconds": time.perf_counter() - t, "charts": int(atlas.chart_count)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench-out/robustness")
    ap.add_argument("--limit-s", type=float, default=300.0)
    ap.add_argument("--xatlas-limit-s", type=float, default=60.0)
    ap.add_argument("--huge", action="store_true", help="also the 327k- and 1.3M-face noisy spheres")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, V, F in meshes() + (huge_meshes() if args.huge else []):
        p = run_isolated(run_predict, V, F, timeout=args.limit_s)
        x = run_isolated(run_xatlas, V, F, timeout=args.xatlas_limit_s) if args.xatlas_limit_s > 0 else None
        rows.append({"mesh": name, "faces": int(len(F)), "predict": p.value if p.status == "ok" else p.status,
                     "xatlas": (x.value if x.status == "ok" else f"{x.status} ({x.error})") if x else "not run"})
        print(json.dumps(rows[-1]), flush=True)
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    lines = ["| mesh | faces | predict s | islands | distortion | flipped | overlap | xatlas |", "|---|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        p = r["predict"]
        if isinstance(p, dict):
            lines.append(f"| {r['mesh']} | {r['faces']:,} | {p['seconds']:.1f} | {p['islands']} | {p['distortion']:.3f} | "
                         f"{p['flipped']:.4f} | {p['overlap']:.4f} | {r['xatlas'] if isinstance(r['xatlas'], str) else '%.1f s, %d charts' % (r['xatlas']['seconds'], r['xatlas']['charts'])} |")
        else:
            lines.append(f"| {r['mesh']} | {r['faces']:,} | {p} | | | | | {r['xatlas']} |")
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
