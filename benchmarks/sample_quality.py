"""Raw samples of a checkpoint on held-out meshes, against the artist seams and random seams.

    python benchmarks/sample_quality.py --checkpoint runs/small --tokens data/tokens-overlap -k 8 \
        --out bench-out/sample-quality.json

For every mesh of the TOKENS folder's split (default val: meshes training never saw), K samples
are drawn twice with the same seed -- vertex-constrained (every endpoint masked to the mesh's
vertices, ``seamcraft sample``'s default) and from the raw softmax -- and each is measured as it
is, no refinement: the share of its endpoints on a mesh vertex, its edges' recall and precision
against the artist seams, and the islands and distortion of the layout ``seamcraft unwrap``
makes from it. Each sample gets a control: random seams of the same number of edges (random
vertex pairs joined by their cheapest edge paths one at a time, up to the sample's size or one
path past it: seamcrafter.geometric.random_seams), measured the same way. "at equal islands": per sample, does it have lower distortion than its control
with no more islands (a win on both, not one bought with the other).

Prints a Markdown table; --out gets every sample's record and the run's settings as JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
from rich.progress import Progress

from seamcrafter.geometric import random_seams
from seamcrafter.sample import (
    SampleOptions,
    artist_seams,
    candidates_for_mesh,
    edge_recall_precision,
    get_sampler,
    iter_inputs,
    score_candidate,
)


def measure(mesh, edges, want) -> dict:
    r, p = edge_recall_precision(edges, want) if want is not None else (float("nan"), float("nan"))
    sc = score_candidate(mesh, edges)
    return {"edges": int(len(edges)), "recall": r, "precision": p, "islands": sc["islands"],
            "distortion": sc["distortion"], "texel_off_2x": sc["texel_off_2x"],
            "symmetric_dirichlet": sc["symmetric_dirichlet"], "unwrap_seconds": sc["score_seconds"]}


def summary(recs: list[dict], key: str) -> dict:
    m = [r[key] for r in recs]
    c = [r["control"] for r in recs]
    med = lambda xs, k: statistics.median([x[k] for x in xs if x[k] is not None]) if xs else float("nan")
    wins = [a["distortion"] < b["distortion"] and a["islands"] <= b["islands"] for a, b in zip(m, c)
            if a["distortion"] is not None and b["distortion"] is not None]
    return {"samples": len(m), "on_vertex": statistics.mean(r["on_vertex"] for r in recs) if recs else float("nan"),
            "edges": med(m, "edges"), "recall": statistics.mean(x["recall"] for x in m) if m else float("nan"),
            "precision": statistics.mean(x["precision"] for x in m) if m else float("nan"),
            "islands": med(m, "islands"), "distortion": med(m, "distortion"),
            "random_recall": statistics.mean(x["recall"] for x in c) if c else float("nan"),
            "random_precision": statistics.mean(x["precision"] for x in c) if c else float("nan"),
            "random_islands": med(c, "islands"), "random_distortion": med(c, "distortion"),
            "texel_off_2x": med(m, "texel_off_2x"), "random_texel_off_2x": med(c, "texel_off_2x"),
            "symmetric_dirichlet": med(m, "symmetric_dirichlet"), "random_symmetric_dirichlet": med(c, "symmetric_dirichlet"),
            "sample_seconds": statistics.median(r["seconds"] for r in recs) if recs else float("nan"),
            "wins_at_equal_islands": sum(wins) / max(len(wins), 1)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--tokens", default="data/tokens-overlap")
    ap.add_argument("--split", default="val", choices=["val", "train"])
    ap.add_argument("-k", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--temperature", type=float, default=1.0)
    ap.add_argument("--top-p", type=float, default=0.95)
    ap.add_argument("--limit", type=int, default=0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--modes", default="constrained,free", help="which samplings: constrained, free or both")
    a = ap.parse_args()

    sampler = get_sampler(a.checkpoint)
    items = list(iter_inputs(a.tokens, Path(a.out or "bench-out").parent / "sample-quality-meshes", a.split, limit=a.limit))
    records = {m: [] for m in a.modes.split(",")}
    t0 = time.perf_counter()
    with Progress() as prog:
        task = prog.add_task("samples", total=len(records) * len(items))
        for item in items:
            want = artist_seams(item.mesh)
            for mode in records:
                opts = SampleOptions(k=a.k, seed=a.seed, temperature=a.temperature, top_p=a.top_p,
                                     vertex_constrained=mode == "constrained")
                cands = candidates_for_mesh(sampler, item.mesh, opts, item.Vn, item.F, item.centre, item.scale)
                for j, c in enumerate(cands):
                    rec = {"mesh": Path(item.mesh_path).name, "candidate": j, "on_vertex": c["on_vertex"],
                           "seconds": c["seconds"],
                           "segments": int(len(c["segments"])), "tokens": int(len(c["tokens"]))}
                    rec[mode] = measure(item.mesh, c["edges"], want)
                    size = max(int(len(c["edges"])), 1)
                    control = random_seams(item.mesh.V, item.mesh.F, size, seed=a.seed * 1000 + j, pairs_per_round=1,
                                           max_pairs=max(256, 4 * size))
                    rec["control"] = measure(item.mesh, control, want)
                    records[mode].append(rec)
                prog.advance(task)
    out = {"checkpoint": str(sampler.checkpoint), "tokens": a.tokens, "split": a.split, "k": a.k, "seed": a.seed,
           "temperature": a.temperature, "top_p": a.top_p, "meshes": len(items),
           "seconds": time.perf_counter() - t0,
           "summary": {mode: summary(recs, mode) for mode, recs in records.items()}, "samples": records}
    print(f"{len(items)} meshes, k = {a.k}, T = {a.temperature}, top-p {a.top_p}, {sampler.checkpoint}\n")
    print("| seams | endpoints on a vertex | edges (median) | recall | precision | islands | distortion "
          "| surface >2x off its texel density | sym. Dirichlet | model s per sample |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for mode, s in out["summary"].items():
        print(f"| {mode} samples | {s['on_vertex']:.3f} | {s['edges']:.0f} | {s['recall']:.3f} | {s['precision']:.3f} "
              f"| {s['islands']:.0f} | {s['distortion']:.4f} | {s['texel_off_2x']:.3f} | {s['symmetric_dirichlet']:.3f} "
              f"| {s['sample_seconds']:.2f} |")
        print(f"| random, their sizes | | | {s['random_recall']:.3f} | {s['random_precision']:.3f} "
              f"| {s['random_islands']:.0f} | {s['random_distortion']:.4f} | {s['random_texel_off_2x']:.3f} "
              f"| {s['random_symmetric_dirichlet']:.3f} | |")
    for mode, s in out["summary"].items():
        print(f"\n{mode}: lower distortion with no more islands than its random control in "
              f"{100 * s['wins_at_equal_islands']:.0f}% of samples")
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(out, indent=1, default=float) + "\n", encoding="utf-8")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
