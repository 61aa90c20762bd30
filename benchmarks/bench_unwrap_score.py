"""Speed of unwrap + score on synthetic meshes of 5k / 50k / 200k faces with 36 islands.

The mesh is a bumpy latitude-longitude sphere; its seams cut it into a 6 x 6 grid of patches
(6 meridians, 5 parallels), so unwrap has a few dozen islands to flatten and pack.

    python benchmarks/bench_unwrap_score.py [--faces 5000 50000 200000] [--repeats 3] [--out bench-out]

Prints and writes (bench.json, bench.md, bench.png) the median seconds over the repeats, per
stage. Target (issue 2): unwrap + score of the 50k mesh <= 5 s on a 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from seamcrafter import __version__
from seamcrafter.metrics import evaluate
from seamcrafter.unwrap import unwrap


def bumpy_sphere(target_faces: int, patches: int = 6):
    """Lat-long sphere with smooth bumps; returns V, F and seam edges making patches x patches islands."""
    # faces = 2 * n_lon * (n_lat - 1); take n_lat = n_lon / 2, both multiples of `patches`
    n_lon = max(patches * 2, int(round(np.sqrt(target_faces) / patches)) * patches)
    n_lat = max(patches, (n_lon // 2) // patches * patches)
    theta = np.linspace(0, np.pi, n_lat + 1)[1:-1]  # rings, poles excluded
    phi = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    T, P = np.meshgrid(theta, phi, indexing="ij")
    r = 1.0 + 0.08 * np.sin(3 * T) * np.cos(4 * P) + 0.05 * np.cos(5 * P + 2 * T)
    ring = np.stack([r * np.sin(T) * np.cos(P), r * np.cos(T), r * np.sin(T) * np.sin(P)], axis=-1).reshape(-1, 3)
    V = np.concatenate([[[0, 1.0, 0]], ring, [[0, -1.0, 0]]])
    north, south = 0, len(V) - 1

    def vid(i, j):
        return 1 + i * n_lon + (j % n_lon)

    F = []
    for j in range(n_lon):
        F.append([north, vid(0, j + 1), vid(0, j)])
        F.append([south, vid(n_lat - 2, j), vid(n_lat - 2, j + 1)])
    i, j = np.meshgrid(np.arange(n_lat - 2), np.arange(n_lon), indexing="ij")
    i, j = i.ravel(), j.ravel()
    a, b, c, d = vid(i, j), vid(i, j + 1), vid(i + 1, j), vid(i + 1, j + 1)
    F = np.concatenate([np.array(F), np.stack([a, b, c], 1), np.stack([b, d, c], 1)])
    seams = []
    step_lon, step_lat = n_lon // patches, n_lat // patches
    for j in range(0, n_lon, step_lon):  # meridians, pole to pole
        col = [north] + [vid(i, j) for i in range(n_lat - 1)] + [south]
        seams += list(zip(col[:-1], col[1:]))
    for i in range(step_lat - 1, n_lat - 1 - 1, step_lat):  # parallels (ring index i)
        seams += [(vid(i, j), vid(i, j + 1)) for j in range(n_lon)]
    return V, F.astype(np.int64), np.array(seams, dtype=np.int64)


def bench(target: int, repeats: int) -> dict:
    V, F, seams = bumpy_sphere(target)
    runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        uv, rep, _ = unwrap(V, F, seams)
        t_unwrap = time.perf_counter() - t
        t = time.perf_counter()
        ev = evaluate(V, F, uv)
        t_score = time.perf_counter() - t
        runs.append({"unwrap": t_unwrap, "score": t_score, "total": t_unwrap + t_score,
                     **{f"unwrap.{k}": v for k, v in rep.seconds.items() if k != "total"},
                     **{f"score.{k}": v for k, v in ev.scores.seconds.items()}})
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    s = ev.scores
    return {"target_faces": target, "faces": int(len(F)), "islands": s.islands, "distortion": s.distortion,
            "flipped_fraction": s.flipped_fraction, "overlap_fraction": s.overlap_fraction,
            "repeats": repeats, "median_seconds": med, "all_totals": [r["total"] for r in runs]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--faces", type=int, nargs="+", default=[5000, 50000, 200000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="bench-out")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = [bench(n, args.repeats) for n in args.faces]
    meta = {"seamcraft": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "machine": f"{platform.machine()} {platform.processor() or ''}".strip(), "cpus": os.cpu_count()}
    (out / "bench.json").write_text(json.dumps({"meta": meta, "results": results}, indent=1))
    lines = ["| faces | islands | unwrap s | score s | unwrap + score s (median of %d) | distortion | flipped | overlap |" % args.repeats,
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        m = r["median_seconds"]
        lines.append(f"| {r['faces']:,} | {r['islands']} | {m['unwrap']:.2f} | {m['score']:.2f} | **{m['total']:.2f}** | "
                     f"{r['distortion']:.4f} | {r['flipped_fraction']:.4f} | {r['overlap_fraction']:.4f} |")
    stage_keys = [k for k in results[0]["median_seconds"] if "." in k]
    lines += ["", "stage medians (s): " + ", ".join(stage_keys)]
    for r in results:
        lines.append(f"- {r['faces']:,} faces: " + ", ".join(f"{k}={r['median_seconds'][k]:.3f}" for k in stage_keys))
    lines.append(f"\n{meta}")
    (out / "bench.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4))
        bottom = np.zeros(len(results))
        labels = [f"{r['faces'] // 1000}k" for r in results]
        for k in stage_keys:
            vals = np.array([r["median_seconds"][k] for r in results])
            ax.bar(labels, vals, bottom=bottom, label=k)
            bottom += vals
        ax.axhline(5.0, color="k", ls="--", lw=0.8)
        ax.text(-0.4, 5.1, "5 s target at 50k", fontsize=8)
        ax.set_ylabel("seconds (median)")
        ax.set_title("seamcraft unwrap + score, 36 islands")
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        fig.savefig(out / "bench.png", dpi=110)
    except ImportError:
        pass


if __name__ == "__main__":
    main()
