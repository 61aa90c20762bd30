"""Best-of-K on held-out meshes: how often does a model candidate beat the geometric seams?

For every mesh of a TOKENS folder's split (default: val, the meshes training never saw), run
``predict`` with the checkpoint (the geometric candidate + K model samples, all unwrapped and
scored alike, chosen by seamcrafter.prediction.choose_candidate) and count the winners.

    python benchmarks/best_of_k.py --checkpoint runs/small --tokens data/tokens -k 5 --out bench-out/best_of_k.json

Each sample is a candidate as it is and refined by the geometric search (--no-refine: as it is
only). --control adds, per sample, random seams of about the same size (random vertex pairs
joined by their cheapest edge paths) refined the same way: if those win as often, the wins come
from the refinement, not from the model.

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
from seamcrafter.prediction import PredictOptions, predict_uv
from seamcrafter.tokenizer import iter_tokens


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default=None, help="without one: the geometric seams and --restarts only")
    ap.add_argument("--restarts", type=int, default=0, help="also restart the search from random seams")
    ap.add_argument("--tokens", default="data/tokens")
    ap.add_argument("--split", default="val", choices=["val", "train"])
    ap.add_argument("-k", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--temperature", type=float, default=1.0)
    ap.add_argument("--top-p", type=float, default=0.95)
    ap.add_argument("--limit", type=int, default=0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--no-refine", action="store_true")
    ap.add_argument("--control", action="store_true")
    a = ap.parse_args()

    rows = [r for r in iter_tokens(a.tokens, split=a.split, with_mesh=False)]
    if a.limit:
        rows = rows[: a.limit]
    opt = PredictOptions(checkpoint=a.checkpoint, k=a.k, seed=a.seed, temperature=a.temperature, top_p=a.top_p,
                         refine=not a.no_refine, restarts=a.restarts)
    records = []
    with Progress() as prog:
        task = prog.add_task("best-of-K", total=len(rows))
        for r in rows:
            mesh = load_mesh(r.source)
            t = time.perf_counter()
            _, info = predict_uv(mesh, opt)
            rec = {"mesh": Path(r.source).name, "faces": mesh.n_faces, "winner": info["winner"],
                   "why": info["why"], "candidates": info["candidates"], "seconds": round(time.perf_counter() - t, 3)}
            if a.control:
                rec["control"] = _control(mesh, info, opt)
            records.append(rec)
            prog.advance(task)
    wins = sum(rec["winner"] != "geometric" for rec in records)
    geo = [rec["candidates"][0] for rec in records]
    model = [c for rec in records for c in rec["candidates"] if c["candidate"].startswith("model:")]
    refined = [c for rec in records for c in rec["candidates"] if c["candidate"].startswith("model+refined:")]
    restarts = [c for rec in records for c in rec["candidates"] if c["candidate"].startswith("restart:")]
    kept = [next(c for c in rec["candidates"] if c["candidate"] == rec["winner"]) for rec in records]

    def med(xs, key):
        vals = [x[key] for x in xs if x[key] == x[key]]
        return statistics.median(vals) if vals else float("nan")

    print(f"## Best-of-K on {len(records)} {a.split} meshes (checkpoint {a.checkpoint}, k={a.k}, seed {a.seed})\n")
    by_kind = {}
    for rec in records:
        if rec["winner"] != "geometric":
            kind = rec["winner"].split(":")[0]
            by_kind[kind] = by_kind.get(kind, 0) + 1
    kinds = ", ".join(f"{k} {v}" for k, v in sorted(by_kind.items())) or "none"
    print(f"A candidate other than the default geometric seams won (fewer islands and lower distortion) on "
          f"**{wins} of {len(records)}** meshes (by kind: {kinds}).\n")
    print("| candidates | n | median islands | median distortion |")
    print("|---|---:|---:|---:|")
    print(f"| geometric | {len(geo)} | {med(geo, 'islands')} | {med(geo, 'distortion'):.4f} |")
    if model:
        print(f"| model samples | {len(model)} | {med(model, 'islands')} | {med(model, 'distortion'):.4f} |")
    if restarts:
        print(f"| random restarts, refined | {len(restarts)} | {med(restarts, 'islands')} | {med(restarts, 'distortion'):.4f} |")
    if refined:
        print(f"| model samples, refined | {len(refined)} | {med(refined, 'islands')} | {med(refined, 'distortion'):.4f} |")
    if a.control:
        ctrl = [c for rec in records for c in rec["control"]["candidates"]]
        cwins = sum(rec["control"]["wins"] for rec in records)
        print(f"| control: random seams, refined | {len(ctrl)} | {med(ctrl, 'islands')} | {med(ctrl, 'distortion'):.4f} |")
    print(f"| kept (best of K+1) | {len(kept)} | {med(kept, 'islands')} | {med(kept, 'distortion'):.4f} |")
    if a.control:
        print(f"\nControl: random seams of the samples' size, refined, beat the geometric seams on "
              f"**{sum(rec['control']['wins'] > 0 for rec in records)} of {len(records)}** meshes "
              f"({cwins} candidates).")
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps({"checkpoint": a.checkpoint, "k": a.k, "seed": a.seed, "split": a.split,
                                           "wins": wins, "meshes": records}, indent=1))


def _control(mesh, info, opt):
    """Per model sample: random seams of about its size (seamcrafter.geometric.random_seams),
    refined and scored like a model candidate."""
    from seamcrafter.geometric import random_seams
    from seamcrafter.metrics import evaluate
    from seamcrafter.prediction import candidate_layout

    base = info["candidates"][0]
    out = []
    for j, c in enumerate(x for x in info["candidates"] if x["candidate"].startswith("model:")):
        edges = random_seams(mesh.V, mesh.F, max(1, c["seam_edges"]), seed=10_000 + opt.seed * 100 + j,
                             options=opt.geometric)
        uv, _, _ = candidate_layout(mesh, edges, opt, refine=True)  # exactly as a model sample is
        s = evaluate(mesh.V, mesh.F, uv).scores
        # predict.choose_candidate's rule: fewer islands, lower distortion, no flip, no overlap
        win = (s.flipped_fraction == 0 and s.overlap_fraction == 0 and s.islands < base["islands"]
               and s.distortion < base["distortion"])
        out.append({"islands": s.islands, "distortion": s.distortion, "seam_edges": int(len(edges)), "wins": bool(win)})
    return {"candidates": out, "wins": sum(x["wins"] for x in out)}


if __name__ == "__main__":
    main()
