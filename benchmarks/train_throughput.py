"""Training and sampling throughput through the real pipeline, per config.

    .venv/bin/python benchmarks/train_throughput.py --data data/tokens-overlap
    .venv/bin/python benchmarks/train_throughput.py --data data/tokens-overlap --configs tiny small \\
        --steps 12 --sample-tokens 602 --json bench-out/throughput.json

Training: ``seamcrafter.train.train`` itself (data loader with augmentation and fresh point
clouds, forward, loss, backward, clipping, AdamW) for ``--steps`` steps on the TOKENS train split,
with the config's own batch size, points and threads. Reported: median seconds per step and
median real (non-PAD) target tokens per second over the steps after the first (warm-up), plus
the padded tokens per step (what the model actually computes).

Sampling: ``seamcrafter.sample.Sampler`` on the checkpoint that run wrote (or ``--checkpoint
NAME=PATH``, e.g. a trained run), KV-cached generation of up to ``--sample-tokens`` tokens
(min_segments forbids an early EOS; the grammar still ends a sequence whose sorted segments
run out of room, so the mean generated length is reported too),
for k = 1 and k = 5 candidates at once, on the first val meshes. Reported: generated tokens per
second (all candidates together) and seconds per mesh.

Numbers depend on the machine and on what else runs on it: state the load when quoting them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402

from seamcrafter.config import load_config  # noqa: E402
from seamcrafter.data import load_split  # noqa: E402
from seamcrafter.sample import Sampler  # noqa: E402
from seamcrafter.train import read_metrics, train  # noqa: E402


def bench_training(name: str, data: Path, steps: int, run_dir: Path) -> dict:
    cfg = load_config(ROOT / "configs" / f"{name}.toml", [f"train.max_steps={steps}", "train.log_interval=1",
                                                         "train.eval_interval=0", f"train.ckpt_interval={steps}",
                                                         "train.warmup_steps=1"])
    t0 = time.perf_counter()
    train(cfg, data, run_dir)
    wall = time.perf_counter() - t0
    recs = read_metrics(run_dir)[1:]  # the first step pays for warm-up
    times = [b["time"] - a["time"] for a, b in zip(read_metrics(run_dir), read_metrics(run_dir)[1:])]
    return {"config": name, "steps": steps, "batch_size": cfg.train.batch_size,
            "threads": cfg.train.threads or torch.get_num_threads(),  # what train() runs with
            "points_per_branch": cfg.data.geometry_points, "max_len": cfg.model.decoder.max_len,
            "seconds_per_step": statistics.median(times) if times else None,
            "tokens_per_s": statistics.median(r["tokens_per_s"] for r in recs) if recs else None,
            "wall_s": wall}


def bench_sampling(name: str, checkpoint, data: Path, tokens: int, meshes: int) -> list[dict]:
    sampler = Sampler(checkpoint, device="cpu")
    from seamcrafter.train import torch_threads
    rows = load_split(data, "val")[:meshes]
    out = []
    for k in (1, 5):
        total, secs = 0, 0.0
        for i, ex in enumerate(rows):
            geo, topo = sampler.point_clouds(ex.V, ex.F, seed=i)
            gen = torch.Generator().manual_seed(i)
            t0 = time.perf_counter()
            with torch_threads(sampler.threads):
                seqs = sampler.model.generate(geo[None], topo[None], max_tokens=tokens, temperature=1.0, top_p=0.95,
                                              generator=gen, num_samples=k, min_segments=(tokens - 2) // 6)
            secs += time.perf_counter() - t0
            total += sum(len(s) for s in seqs)
        out.append({"config": name, "k": k, "max_tokens": tokens, "tokens_per_sequence": total / (k * len(rows)),
                    "meshes": len(rows),
                    "tokens_per_s": total / secs, "seconds_per_mesh": secs / len(rows)})
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, type=Path, help="TOKENS folder (train split trains, val split samples)")
    ap.add_argument("--configs", nargs="+", default=["tiny", "small"])
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--sample-tokens", type=int, default=302, help="tokens generated per sequence (2 + 6 s)")
    ap.add_argument("--sample-meshes", type=int, default=2)
    ap.add_argument("--checkpoint", action="append", default=[], help="NAME=PATH: sample from this checkpoint")
    ap.add_argument("--skip-training", action="store_true")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    given = dict(c.split("=", 1) for c in args.checkpoint)
    report = {"machine": {"cpus": os.cpu_count(), "load_1min": os.getloadavg()[0], "torch": torch.__version__},
              "training": [], "sampling": []}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.configs:
            run = Path(tmp) / name
            if not args.skip_training:
                r = bench_training(name, args.data, args.steps, run)
                report["training"].append(r)
                print(f"train  {name:6s} batch {r['batch_size']} x <= {r['max_len']} tokens, {r['points_per_branch']} pts, "
                      f"{r['threads']} thread(s): {r['seconds_per_step']:.2f} s/step, {r['tokens_per_s']:.0f} tokens/s",
                      flush=True)
            ckpt = given.get(name) or (run if not args.skip_training else None)
            if ckpt is None:
                continue
            for r in bench_sampling(name, ckpt, args.data, args.sample_tokens, args.sample_meshes):
                report["sampling"].append(r)
                print(f"sample {name:6s} k={r['k']} {r['tokens_per_sequence']:.0f} tokens/seq (max {r['max_tokens']}): "
                      f"{r['tokens_per_s']:.0f} tokens/s, "
                      f"{r['seconds_per_mesh']:.1f} s/mesh", flush=True)
    report["machine"]["load_1min_end"] = os.getloadavg()[0]
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
