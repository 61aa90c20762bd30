"""Iterative DPO (beyond the paper): sample from the current policy, build pairs, post-train on,
R rounds; a table row per round on the held-out meshes.

    python benchmarks/dpo_rounds.py --checkpoint runs/small --tokens data/tokens --rounds 3 \\
        --rule joint --config configs/small.toml --out runs/dpo-rounds [--k 5 --eval-k 8 --limit 0]

Round r (1..R) starts from round r-1's model (round 0: --checkpoint), which is both its policy's
start and its frozen reference, as in iterative / online DPO:

    OUT/round-r/cands   seamcraft sample --split train -k K        (the current model's candidates)
    OUT/round-r/pairs   seamcraft prefpairs --rule RULE
    OUT/round-r/dpo     seamcraft dpo --config CONFIG               (the next model)
    OUT/round-r/eval    seamcraft sample --split val -k EVAL_K --score   (seed 0 every round)

and OUT/round-0/eval for the starting model. Each stage is a seamcraft command reading and
writing files; a stage whose output is there already is skipped, so a rerun resumes. Writes
OUT/rounds.md and OUT/rounds.json: per round median distortion, fragments, symmetric Dirichlet,
texel stretch, valid share, pairs trained on, reward accuracy.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dpo_table import _records, column  # noqa: E402


def _run(cmd: list[str], log: Path) -> None:
    print("+", " ".join(cmd), flush=True)
    with open(log, "a", encoding="utf-8") as fh:
        done = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT)
    if done.returncode != 0:
        raise SystemExit(f"error: {cmd[1]} failed (exit {done.returncode}); its output: {log}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--tokens", required=True)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--rule", default="joint")
    ap.add_argument("--config", default=None, help="its [dpo] section sets each round's DPO run")
    ap.add_argument("--out", required=True)
    ap.add_argument("--k", type=int, default=5)
    ap.add_argument("--eval-k", type=int, default=8)
    ap.add_argument("--limit", type=int, default=0, help="at most this many meshes per split (0: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("overrides", nargs="*", help="dpo overrides, e.g. dpo.max_steps=100")
    args = ap.parse_args()
    exe = str(Path(sys.executable).with_name("seamcraft"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "rounds.log"
    limit = ["--limit", str(args.limit)] if args.limit else []
    current = args.checkpoint
    rows = []
    for r in range(args.rounds + 1):
        d = out / f"round-{r}"
        d.mkdir(exist_ok=True)
        pairs_n, acc = None, None
        if r > 0:
            if not (d / "cands" / "index.jsonl").is_file():
                _run([exe, "sample", "--checkpoint", current, "--data", args.tokens, "--split", "train", "-k", str(args.k),
                      "--seed", str(r), "-o", str(d / "cands"), *limit], log)
            pairs = d / "pairs" / f"{args.rule}.parquet"
            if not pairs.is_file():
                _run([exe, "prefpairs", str(d / "cands"), "-o", str(d / "pairs"), "--rule", args.rule,
                      "--workers", str(args.workers)], log)
            summary = json.loads((d / "pairs" / "summary.json").read_text())
            pairs_n = summary["rules"][args.rule]["pairs"]
            if pairs_n == 0:
                print(f"round {r}: no pairs under {args.rule}: stopping", flush=True)
                break
            if not (d / "dpo" / "latest").is_file():
                cfg = ["--config", args.config] if args.config else []
                _run([exe, "dpo", "--checkpoint", current, "--pairs", str(pairs), "-o", str(d / "dpo"), "--quiet", *cfg,
                      *args.overrides], log)
            metrics = [json.loads(x) for x in (d / "dpo" / "metrics.jsonl").read_text().splitlines()]
            acc = metrics[-1]["reward_accuracy"] if metrics else None
            current = str(d / "dpo")
        if not (d / "eval" / "index.jsonl").is_file():
            _run([exe, "sample", "--checkpoint", current, "--data", args.tokens, "--split", "val", "-k", str(args.eval_k),
                  "--seed", "0", "--score", "-o", str(d / "eval"), *limit], log)
        col = column(_records(d / "eval"))
        rows.append({"round": r, "model": current, "pairs": pairs_n, "reward_accuracy": acc, **col})

    def f(v, spec):
        return "n/a" if v is None else format(v, spec)

    lines = ["| round | median distortion | median fragments | median sym. Dirichlet | median off 2x | valid | pairs | reward accuracy |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for x in rows:
        lines.append(f"| {x['round']} | {f(x['median_distortion'], '.4f')} | {f(x['median_fragments'], 'g')} | "
                     f"{f(x['median_symmetric_dirichlet'], '.3f')} | {f(x['median_texel_off_2x'], '.3f')} | "
                     f"{f(x['valid'], '.0%')} | {f(x['pairs'], 'd')} | {f(x['reward_accuracy'], '.2f')} |")
    text = "\n".join(lines) + f"\n\nrule {args.rule}; {rows[0]['samples']} held-out samples per round (seed 0).\n"
    print(text)
    (out / "rounds.md").write_text(text, encoding="utf-8")
    (out / "rounds.json").write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
