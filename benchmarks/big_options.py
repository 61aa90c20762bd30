"""predict on the corpus meshes over 20k faces with options overridden, each mesh in a fresh process.

    python benchmarks/big_options.py NAME [corpus] [p.texture_max_faces=None] [g.area_weight=0.0]
        [u.conformal_max_area_distortion=1.05] ... [--only helmet,tea_set] [--out DIR]

``p.X=V`` sets ``PredictOptions.X``, ``g.X=V`` ``GeometricOptions.X``, ``u.X=V`` ``UnwrapOptions.X``
(V: an int, a float, None or a string). The meshes run one after another (their times compare
within a run only), each in a child process with every CPU for its parts; prints per mesh the
seconds of ``predict_uv`` and its scores (``metrics.evaluate``), then the sum of seconds, the
meshes with more than 5% of their surface off 2x in texel density, the median distortion and the
islands in all; writes them to DIR/NAME.json (default bench-out/big-options). How the texture
path's variants on big meshes were compared (docs/predict.md, 2026-12-25).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

DEFAULT_CORPUS = Path(__file__).resolve().parents[1] / ".." / "shared" / "corpus"
MIN_FACES = 20001


def _value(v: str):
    if v == "None":
        return None
    for cast in (int, float):
        try:
            return cast(v)
        except ValueError:
            pass
    return v


def _one(path: str, overrides: list[str]) -> dict:
    """Run in the child: predict one mesh with the overrides, return its record."""
    from dataclasses import replace

    from seamcrafter.mesh import load_mesh
    from seamcrafter.metrics import evaluate
    from seamcrafter.prediction import PredictOptions, predict_uv

    kw = dict(a.split("=", 1) for a in overrides)
    pick = {k[0]: {n[2:]: _value(v) for n, v in kw.items() if n.startswith(k[0] + ".")} for k in ("p", "g", "u")}
    opt = PredictOptions()
    opt = replace(opt, geometric=replace(opt.geometric, **pick["g"]), unwrap=replace(opt.unwrap, **pick["u"]), **pick["p"])
    mesh = load_mesh(path)
    t = time.perf_counter()
    uv, _ = predict_uv(mesh, opt)
    seconds = time.perf_counter() - t
    s = evaluate(mesh.V, mesh.F, uv).scores
    out = {k: getattr(s, k) for k in ("islands", "distortion", "texel_off_2x", "area_distortion_worst",
                                       "symmetric_dirichlet", "flipped_fraction", "overlap_fraction")}
    return {"mesh": Path(path).name, "faces": int(len(mesh.F)), "seconds": seconds, **out}


def main() -> None:
    if len(sys.argv) > 2 and sys.argv[1] == "--child":
        print(json.dumps(_one(sys.argv[2], sys.argv[3:])))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("name")
    ap.add_argument("rest", nargs="*", help="[corpus] then X.option=value overrides")
    ap.add_argument("--out", default="bench-out/big-options")
    ap.add_argument("--only", default="", help="comma-separated substrings: only the meshes whose names hold one")
    a = ap.parse_intermixed_args()
    corpus = Path(a.rest[0]) if a.rest and "=" not in a.rest[0] else DEFAULT_CORPUS
    overrides = [x for x in a.rest if "=" in x]
    from seamcrafter.mesh import load_mesh

    only = [x for x in a.only.split(",") if x]
    meshes = [p for p in sorted(corpus.glob("*.obj")) if (not only or any(x in p.name for x in only))
              and len(load_mesh(p).F) >= MIN_FACES]
    rows = []
    for p in meshes:
        r = subprocess.run([sys.executable, __file__, "--child", str(p), *overrides], capture_output=True, text=True,
                           check=True)
        rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
        x = rows[-1]
        print(f"{x['mesh'][:34]:34s} {x['seconds']:6.2f} s  islands {x['islands']:5d}  distortion {x['distortion']:.4f}"
              f"  off 2x {x['texel_off_2x']:.3f}  worst {x['area_distortion_worst']:.2f}", flush=True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{a.name}.json").write_text(json.dumps({"overrides": overrides, "rows": rows}, indent=1))
    print(f"{a.name}: {sum(x['seconds'] for x in rows):.1f} s, {sum(x['texel_off_2x'] > 0.05 for x in rows)} meshes > 5% "
          f"off 2x, median distortion {statistics.median(x['distortion'] for x in rows):.4f}, "
          f"{sum(x['islands'] for x in rows)} islands")


if __name__ == "__main__":
    main()
