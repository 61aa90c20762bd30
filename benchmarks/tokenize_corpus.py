"""Tokenisation fidelity and sequence lengths over a corpus: decode(tokenize(seams)) vs the artist's.

For every mesh: the artist's interior seam edges (UV discontinuities; the open boundary is a cut
already) are tokenised with the default :class:`TokenizerConfig`, the tokens decoded and projected
back onto the mesh (nearest vertex + shortest edge path, as for generated sequences), and compared:

- edge recall / precision of the recovered seam edges against the artist's;
- UV islands: the mesh cut along the recovered seams (faces joined across every two-face edge
  that is not a seam; open boundary edges join nothing) has as many islands as cut along the
  artist seams (``islands_match``), and as the artist UV map's own island count (``uv_islands_match``);
- sequence length in tokens; meshes rejected because they don't fit ``max_tokens``;
- throughput: meshes tokenised per second with ``--workers`` processes (meshes loaded first, so
  file parsing is not counted; each tokenisation includes the verifying projection the CLI does).

    python benchmarks/tokenize_corpus.py                      # ../shared/corpus OBJs, 2 workers
    python benchmarks/tokenize_corpus.py --curated data/curated
    python benchmarks/tokenize_corpus.py --out bench-out/tokenize.json

Prints a summary (and writes per-mesh rows + summary as JSON with --out).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from seamcrafter import __version__
from seamcrafter.tokenizer import (
    SequenceTooLong,
    TokenizerConfig,
    edge_recall_precision,
    normalise_vertices,
    tokenize_mesh,
    tokens_to_seam_edges,
)
from seamcrafter.topology import (
    edge_lookup,
    edge_topology,
    face_components,
    uv_islands,
    uv_seam_edges,
)

CORPUS = Path(__file__).resolve().parents[2] / "shared" / "corpus"


def load_corpus_mesh(path: str):
    """(name, V normalised, F, interior artist seams, artist UV island count) or None without UV."""
    from seamcrafter.mesh import load_mesh

    m = load_mesh(path)
    if not m.has_uv():
        return None
    V, _, _ = normalise_vertices(m.V)
    topo = edge_topology(m.F)
    seams = uv_seam_edges(m.F, m.uv, topo)
    seams = seams[topo.face_count[edge_lookup(topo.E, len(m.V))(seams)] != 1]
    return Path(path).name, V, m.F, seams, uv_islands(m.F, m.uv, topo)[0]


def islands_cut_along(F: np.ndarray, topo, seams: np.ndarray) -> int:
    """Face components when the mesh is cut along ``seams`` (and its open boundary)."""
    joined = np.ones(topo.n_edges, dtype=bool)
    if len(seams):
        ids = edge_lookup(topo.E, int(F.max()) + 1)(seams)
        joined[ids[ids >= 0]] = False
    return int(face_components(len(F), topo, joined)[0])


def measure(item, cfg: TokenizerConfig) -> dict:
    name, V, F, seams, uv_isl = item
    F = np.asarray(F, dtype=np.int64)
    topo = edge_topology(F)
    row = {"mesh": name, "faces": len(F), "seam_edges": len(seams), "uv_islands": int(uv_isl)}
    t = time.perf_counter()
    try:
        tokens, info = tokenize_mesh(V, F, seams, cfg, topo=topo)
    except SequenceTooLong as err:
        row.update(rejected=err.problem, seconds=time.perf_counter() - t)
        return row
    row["seconds"] = time.perf_counter() - t
    got = tokens_to_seam_edges(V, F, tokens, cfg.vocab, topo=topo)
    recall, precision = edge_recall_precision(got, seams)
    art = islands_cut_along(F, topo, seams)
    rec = islands_cut_along(F, topo, got)
    row.update(tokens=len(tokens), segments=info.n_segments, chains=info.n_chains, tolerance=info.tolerance,
               lost_vertices=info.lost_vertices,
               moved_vertices=info.moved_vertices, inexact_segments=info.inexact_segments, recall=recall,
               precision=precision, islands_artist_cut=art, islands_recovered=rec, islands_match=art == rec,
               uv_islands_match=rec == uv_isl)
    return row


def _measure_star(args):
    return measure(*args)


def tokenize_only(item, cfg):
    _, V, F, seams, _ = item
    try:
        tokenize_mesh(V, F, seams, cfg)
    except SequenceTooLong:
        pass


def _tok_star(args):
    return tokenize_only(*args)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("corpus", nargs="?", default=str(CORPUS), help="folder of OBJ meshes (default ../shared/corpus)")
    ap.add_argument("--curated", help="use a curated folder (seamcraft curate output) instead of OBJ files")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--max-tokens", type=int, default=TokenizerConfig().max_tokens)
    ap.add_argument("--out", help="write per-mesh rows and the summary as JSON here")
    args = ap.parse_args(argv)
    cfg = TokenizerConfig(max_tokens=args.max_tokens)

    t0 = time.perf_counter()
    if args.curated:
        from seamcrafter.curate import iter_curated

        items = [(Path(m.source).name, m.V.astype(np.float64), m.F.astype(np.int64), m.seam_edges.astype(np.int64),
                  int(m.stats["islands"])) for m in iter_curated(args.curated)]
        source = args.curated
    else:
        files = sorted(str(p) for p in Path(args.corpus).glob("*.obj"))
        with ProcessPoolExecutor(args.workers) as pool:
            items = [x for x in pool.map(load_corpus_mesh, files) if x is not None]
        source = args.corpus
    load_s = time.perf_counter() - t0

    # throughput: tokenisation alone, meshes already in memory, on --workers processes
    t = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        list(pool.map(_tok_star, [(it, cfg) for it in items], chunksize=1))
    wall = time.perf_counter() - t

    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(_measure_star, [(it, cfg) for it in items], chunksize=1))

    ok = [r for r in rows if "rejected" not in r]
    toks = np.array([r["tokens"] for r in ok])
    summary = {
        "source": source, "meshes": len(rows), "tokenised": len(ok), "rejected_too_long": len(rows) - len(ok),
        "max_tokens": cfg.max_tokens, "cfg": cfg.to_dict(),
        "recall_median": float(np.median([r["recall"] for r in ok])),
        "precision_median": float(np.median([r["precision"] for r in ok])),
        "recall_mean": float(np.mean([r["recall"] for r in ok])),
        "precision_mean": float(np.mean([r["precision"] for r in ok])),
        "recall_ge_0.9": float(np.mean([r["recall"] >= 0.9 for r in ok])),
        "precision_ge_0.9": float(np.mean([r["precision"] >= 0.9 for r in ok])),
        "islands_match_share": float(np.mean([r["islands_match"] for r in ok])),
        "uv_islands_match_share": float(np.mean([r["uv_islands_match"] for r in ok])),
        "exact_share": float(np.mean([r["recall"] == 1.0 and r["precision"] == 1.0 for r in ok])),
        "meshes_with_moved_vertices": int(sum(r["moved_vertices"] > 0 for r in ok)),
        "meshes_with_lost_vertices": int(sum(r["lost_vertices"] > 0 for r in ok)),
        "tokens": {"median": float(np.median(toks)), "p90": float(np.percentile(toks, 90)),
                   "p95": float(np.percentile(toks, 95)), "max": int(toks.max())},
        "segments_per_seam_edge": float(sum(r["segments"] for r in ok) / max(sum(r["seam_edges"] for r in ok), 1)),
        "throughput_meshes_per_s": len(items) / wall, "workers": args.workers, "tokenize_wall_s": wall,
        "load_s": load_s, "cpu_count": os.cpu_count(), "python": platform.python_version(),
        "seamcraft_version": __version__,
        "rejected": [{"mesh": r["mesh"], "why": r["rejected"]} for r in rows if "rejected" in r],
        "below_bar": [{k: r[k] for k in ("mesh", "faces", "recall", "precision", "moved_vertices", "lost_vertices", "islands_artist_cut",
                                         "islands_recovered")}
                      for r in ok if r["recall"] < 0.9 or r["precision"] < 0.9 or not r["islands_match"]],
    }
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"summary": summary, "rows": rows}, indent=1) + "\n")
    s = summary
    print(f"{s['source']}: {s['tokenised']} of {s['meshes']} meshes tokenised, {s['rejected_too_long']} over "
          f"{s['max_tokens']} tokens")
    print(f"edge recall median {s['recall_median']:.4f} (mean {s['recall_mean']:.4f}), precision median "
          f"{s['precision_median']:.4f} (mean {s['precision_mean']:.4f}); exact on {100 * s['exact_share']:.1f}%")
    print(f"islands match the artist-seam cut on {100 * s['islands_match_share']:.1f}%, the artist UV island count "
          f"on {100 * s['uv_islands_match_share']:.1f}%")
    print(f"tokens median {s['tokens']['median']:.0f}, p90 {s['tokens']['p90']:.0f}, p95 {s['tokens']['p95']:.0f}, "
          f"max {s['tokens']['max']}; {s['segments_per_seam_edge']:.3f} segments per seam edge")
    print(f"throughput {s['throughput_meshes_per_s']:.2f} meshes/s on {s['workers']} workers "
          f"({s['tokenize_wall_s']:.1f} s for {len(items)} meshes)")
    for r in s["below_bar"]:
        print(f"  below bar: {r}")
    for r in s["rejected"]:
        print(f"  rejected: {r}")


if __name__ == "__main__":
    main()
