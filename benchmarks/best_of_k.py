"""Best-of-K on held-out meshes: how often does a model candidate beat the geometric seams?

For every mesh of a TOKENS folder's split (default: val, the meshes training never saw), run
``predict`` with the checkpoint (the geometric candidate + K model samples, all unwrapped and
scored alike, chosen by seamcrafter.predict.choose_candidate) and count the winners.

    python benchmarks/best_of_k.py --checkpoint runs/small --tokens data/tokens -k 5 --out bench-out/best_of_k.json

Prints a Markdown summary; --out gets every mesh's candidates as JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from rich.progress import Progress

from seamcrafter.mesh import load_mesh
from seamcrafter.predict import PredictOptions, predict_uv
from seamcrafter.tokenizer import iter_tokens


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--tokens", default="data/tokens")
    ap.add_argument("--split", default="val", choices=["val", "train"])
    ap.add_argument("-k", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--temperature", type=float, default=1.0)
    ap.add_argument("--top-p", type=float, default=0.95)
    ap.add_argument("--limit", type=int, default=0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()

    rows = [r for r in iter_tokens(a.tokens, split=a.split, with_mesh=False)]
    if a.limit:
        rows = rows[: a.limit]
    opt = PredictOptions(checkpoint=a.checkpoint, k=a.k, seed=a.seed, temperature=a.temperature, top_p=a.top_p)
    records = []
    with Progress() as prog:
        task = prog.add_task("best-of-K", total=len(rows))
        for r in rows:
            mesh = load_mesh(r.source)
            t = time.perf_counter()
            _, info = predict_uv(mesh, opt)
            records.append({"mesh": Path(r.source).name, "faces": mesh.n_faces, "winner": info["winner"],
                            "why": info["why"], "candidates": info["candidates"],
                            "seconds": round(time.perf_counter() - t, 3)})
            prog.advance(task)
    wins = sum(rec["winner"] != "geometric" for rec in records)
    geo = [rec["candidates"][0] for rec in records]
    model = [c for rec in records for c in rec["candidates"][1:]]
    kept = [next(c for c in rec["candidates"] if c["candidate"] == rec["winner"]) for rec in records]

    def med(xs, key):
        vals = [x[key] for x in xs if x[key] == x[key]]
        return statistics.median(vals) if vals else float("nan")

    print(f"## Best-of-K on {len(records)} {a.split} meshes (checkpoint {a.checkpoint}, k={a.k}, seed {a.seed})\n")
    print(f"A model candidate won (fewer islands and lower distortion than the geometric seams) on "
          f"**{wins} of {len(records)}** meshes.\n")
    print("| candidates | n | median islands | median distortion |")
    print("|---|---:|---:|---:|")
    print(f"| geometric | {len(geo)} | {med(geo, 'islands')} | {med(geo, 'distortion'):.4f} |")
    print(f"| model samples | {len(model)} | {med(model, 'islands')} | {med(model, 'distortion'):.4f} |")
    print(f"| kept (best of K+1) | {len(kept)} | {med(kept, 'islands')} | {med(kept, 'distortion'):.4f} |")
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps({"checkpoint": a.checkpoint, "k": a.k, "seed": a.seed, "split": a.split,
                                           "wins": wins, "meshes": records}, indent=1))


if __name__ == "__main__":
    main()
