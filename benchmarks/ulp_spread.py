"""How far `predict`'s result moves when a mesh's coordinates move by one ULP.

    python benchmarks/ulp_spread.py [CORPUS] [--meshes 8] [--variants 8] [--max-faces 5000]
                                    [--out bench-out/ulp-spread]

Another machine's BLAS kernel, CPU or compiler changes the last bit of a few floating-point
results; a user's seams should not swing on that. Each mesh is predicted as it is and with every
coordinate moved by -1, 0 or +1 ULP at random (seeds 1..VARIANTS); the table gives, per mesh,
the range of islands and of distortion over those runs and their max/min ratios.

The meshes are picked by a fixed rule, not by hand: the corpus files of at most --max-faces
faces, sorted by face count, taken at --meshes evenly spaced ranks. Writes results.json and
results.md under --out; prints the table.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np

from seamcrafter.isolate import run_isolated
from seamcrafter.mesh import Mesh, load_mesh
from seamcrafter.metrics import evaluate
from seamcrafter.prediction import predict_uv

DEFAULT_CORPUS = Path(__file__).resolve().parents[2] / "shared" / "corpus"


def ulp_jitter(V: np.ndarray, seed: int) -> np.ndarray:
    """``V`` with each coordinate moved by -1, 0 or +1 ULP, at random from ``seed``."""
    step = np.random.default_rng(seed).integers(-1, 2, size=V.shape)
    return np.where(step > 0, np.nextafter(V, np.inf), np.where(step < 0, np.nextafter(V, -np.inf), V))


def pick_meshes(corpus: Path, count: int, max_faces: int) -> list[Path]:
    """``count`` corpus files of at most ``max_faces`` faces at evenly spaced ranks of size."""
    sized = []
    for path in sorted(corpus.glob("*.obj")):
        with open(path, "rb") as fh:
            faces = sum(1 for line in fh if line.startswith(b"f "))
        if faces <= max_faces:
            sized.append((faces, path.name, path))
    sized.sort()
    if len(sized) <= count:
        return [p for _, _, p in sized]
    ranks = np.linspace(0, len(sized) - 1, count).round().astype(int)
    return [sized[r][2] for r in ranks]


def _predict_scores(V, F):
    mesh = Mesh(V, F)
    uv, _ = predict_uv(mesh)
    s = evaluate(V, F, uv).scores
    return {"islands": int(s.islands), "distortion": float(s.distortion),
            "symmetric_dirichlet": float(s.symmetric_dirichlet), "flipped": float(s.flipped_fraction),
            "overlap": float(s.overlap_fraction)}


def spread(path: Path, variants: int, limit_s: float = 300.0) -> dict:
    """Scores of ``path`` as it is and under ``variants`` ULP jitters, and their ranges."""
    mesh = load_mesh(path)
    V, F = np.asarray(mesh.V, dtype=np.float64), np.asarray(mesh.F)
    runs = []
    for seed in range(variants + 1):
        Vs = V if seed == 0 else ulp_jitter(V, seed)
        out = run_isolated(_predict_scores, Vs, F, timeout=limit_s)
        if out.status != "ok":
            raise RuntimeError(f"{path.name}: seed {seed}: {out.status} {out.error or ''}".strip())
        runs.append(out.value)
    isl = [r["islands"] for r in runs]
    dis = [r["distortion"] for r in runs]
    return {
        "mesh": path.stem, "faces": int(len(F)), "runs": runs,
        "islands_min": min(isl), "islands_median": statistics.median(isl), "islands_max": max(isl),
        "islands_ratio": max(isl) / max(1, min(isl)),
        "distortion_min": min(dis), "distortion_median": statistics.median(dis), "distortion_max": max(dis),
        # a distortion of 1e-17 against 4e-18 is the same flat layout: ratios count from 1e-6
        "distortion_ratio": (max(dis) + 1e-6) / (min(dis) + 1e-6),
        "same_as_unjittered": sum(_same(r, runs[0]) for r in runs[1:]),
        "flipped_or_overlapping": sum(r["flipped"] > 0 or r["overlap"] > 0 for r in runs),
    }


def _same(a: dict, b: dict) -> bool:
    """The same result up to rounding: islands equal, distortion within 1e-6 relative."""
    return a["islands"] == b["islands"] and abs(a["distortion"] - b["distortion"]) <= 1e-9 + 1e-6 * b["distortion"]


def table(rows: list[dict], variants: int) -> str:
    head = (f"| mesh | faces | islands min / median / max | ratio | distortion min / median / max | ratio "
            f"| runs with the unjittered result (of {variants}) |\n|---|---:|---|---:|---|---:|---:|")
    lines = [head]
    for r in rows:
        lines.append(
            f"| {r['mesh']} | {r['faces']} | {r['islands_min']} / {r['islands_median']:g} / {r['islands_max']} "
            f"| {r['islands_ratio']:.2f} | {r['distortion_min']:.4f} / {r['distortion_median']:.4f} / "
            f"{r['distortion_max']:.4f} | {r['distortion_ratio']:.2f} | {r['same_as_unjittered']} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("corpus", nargs="?", type=Path, default=DEFAULT_CORPUS)
    ap.add_argument("--meshes", type=int, default=8)
    ap.add_argument("--variants", type=int, default=8)
    ap.add_argument("--max-faces", type=int, default=5000)
    ap.add_argument("--out", type=Path, default=Path("bench-out/ulp-spread"))
    args = ap.parse_args(argv)
    rows = []
    for path in pick_meshes(args.corpus, args.meshes, args.max_faces):
        rows.append(spread(path, args.variants))
        print(f"{path.stem}: islands {rows[-1]['islands_min']}-{rows[-1]['islands_max']}, "
              f"distortion {rows[-1]['distortion_min']:.4f}-{rows[-1]['distortion_max']:.4f}", file=sys.stderr)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(rows, indent=1))
    md = table(rows, args.variants)
    (args.out / "results.md").write_text(md + "\n")
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
