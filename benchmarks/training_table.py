"""A Markdown table of training runs, read from their folders (config.json, metrics.jsonl).

    python benchmarks/training_table.py runs/a runs/b ... [--reference configs/tiny.toml] [--step N]

Per run: what its resolved config changes from the reference (the first run's config when none
is given), the steps and wall minutes, and the last validation (or the one at --step): the full
softmax's loss, the loss against another mesh's point clouds, the geometry-free baseline's, the
vertex-constrained losses of the model and the baseline, and the per-slot losses. Every figure
is read from the run's own files (docs/training.md's tables are made this way).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--reference", default=None, help="a config TOML to diff against (default: the first run's)")
    ap.add_argument("--step", type=int, default=None, help="the validation at this step (default: the last)")
    a = ap.parse_args()

    from seamcrafter.config import RunConfig, load_config

    # read through RunConfig, so a key a run's config lacks (written before it existed) reads as
    # its default, as the run had it
    resolved = lambda run: flat(RunConfig.from_dict(json.loads((Path(run) / "config.json").read_text())).to_dict())
    ref = flat(load_config(a.reference, []).to_dict()) if a.reference else resolved(a.runs[0])
    skip = {"train.log_interval", "train.eval_interval", "train.ckpt_interval", "train.keep_checkpoints"}
    print("| run | changes | steps | minutes | val loss | shuffled | baseline | vertex-constrained: model | baseline "
          "| y0 / z0 / x0 / y1 / z1 / x1 / EOS |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---|")
    for run in a.runs:
        p = Path(run)
        cfg = resolved(p)
        rows = [json.loads(line) for line in (p / "metrics.jsonl").read_text().splitlines() if line.strip()]
        vals = [r for r in rows if "val_loss" in r and (a.step is None or r["step"] == a.step)]
        if not vals:
            continue
        v = vals[-1]
        # (the clock starts at the first log line, log_interval steps in: scaled to the whole run)
        first = rows[0]["step"]
        minutes = (v["time"] - rows[0]["time"]) / 60 * v["step"] / max(v["step"] - first, 1)
        changes = [f"`{k}={cfg[k]}`" for k in sorted(cfg) if k not in skip and cfg.get(k) != ref.get(k)]
        slots = " / ".join(f"{v['val_slot_loss'].get(s, float('nan')):.2f}" for s in ("y0", "z0", "x0", "y1", "z1", "x1", "eos"))
        fmt = lambda x: "" if x is None else f"{x:.3f}"
        print(f"| {p.name} | {' '.join(changes) or 'the reference'} | {v['step']} | {minutes:.1f} | {v['val_loss']:.3f} "
              f"| {fmt(v.get('val_loss_shuffled'))} | {v['baseline_loss']:.3f} | {fmt(v.get('val_loss_vertex'))} "
              f"| {fmt(v.get('baseline_loss_vertex'))} | {slots} |")


if __name__ == "__main__":
    main()
