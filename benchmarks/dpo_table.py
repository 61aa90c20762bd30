"""The paper's Table 3 from a DPO ablation folder (``make dpo-ablation``): one column per model
(no DPO, then one DPO run per pair rule), one row per measure, over the held-out meshes' raw
samples, each unwrapped and scored by the evaluation system (``seamcraft sample --score``).

    python benchmarks/dpo_table.py runs/dpo-ablation [--rules joint,distortion,fragments,joint+stretch]

Reads DIR/eval-none/index.jsonl and DIR/eval-<rule>/index.jsonl, DIR/pairs/summary.json and each
DIR/dpo-<rule>/metrics.jsonl; prints Markdown and writes DIR/table3.md, DIR/table3.json and
DIR/table3.png (islands against distortion per sample, one colour per model).
Medians are over the samples that unwrapped and scored; "valid" is the share of samples that
did, without flipped faces or overlap.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

RULES = ("distortion", "fragments", "joint", "joint+stretch")
LABELS = {"none": "no DPO", "distortion": "distortion only", "fragments": "fragments only", "joint": "joint (paper)",
          "joint+stretch": "joint + stretch"}


def _records(folder: Path) -> list[dict]:
    p = folder / "index.jsonl"
    return [json.loads(x) for x in p.read_text(encoding="utf-8").splitlines() if x.strip()] if p.is_file() else []


def _median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def _per_mesh(recs: list[dict]) -> dict:
    """{mesh: (median distortion, median islands)} over its scored samples."""
    by: dict = {}
    for r in recs:
        if r.get("islands") is not None and r.get("distortion") is not None:
            by.setdefault(r["mesh"], []).append(r)
    return {m: (statistics.median(x["distortion"] for x in v), statistics.median(x["islands"] for x in v))
            for m, v in by.items()}


def column(recs: list[dict]) -> dict:
    scored = [r for r in recs if r.get("islands") is not None and r.get("distortion") is not None]
    valid = [r for r in scored if not r.get("flipped_fraction") and not r.get("overlap_fraction")]
    return {
        "samples": len(recs),
        "median_distortion": _median([r["distortion"] for r in scored]),
        "median_fragments": _median([r["islands"] for r in scored]),
        "median_symmetric_dirichlet": _median([r.get("symmetric_dirichlet") for r in scored]),
        "median_texel_off_2x": _median([r.get("texel_off_2x") for r in scored]),
        "valid": len(valid) / len(recs) if recs else None,
        "median_segments": _median([r.get("n_segments") for r in recs]),
        "median_recall": _median([r.get("recall") for r in recs]),
    }


def _scatter(d: Path, names: list[str]) -> None:
    """DIR/table3.png: islands against distortion per sample, one colour per model, log axes,
    each model's medians as a star."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5), dpi=120)
    for k, n in enumerate(names):
        recs = [r for r in _records(d / f"eval-{n}") if r.get("islands") and r.get("distortion")]
        if not recs:
            continue
        x, y = [r["islands"] for r in recs], [r["distortion"] for r in recs]
        colour = f"C{k}"
        ax.scatter(x, y, s=10, alpha=0.45, color=colour, label=f"{LABELS.get(n, n)} ({len(recs)})")
        ax.scatter([statistics.median(x)], [statistics.median(y)], s=160, marker="*", color=colour, edgecolor="k")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("UV islands (fragments)")
    ax.set_ylabel("distortion |s1^2 - s2^2|")
    ax.set_title("held-out raw samples per model (stars: medians)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(d / "table3.png")
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder")
    ap.add_argument("--rules", default=",".join(RULES))
    args = ap.parse_args()
    d = Path(args.folder)
    rules = [r for r in args.rules.split(",") if r]
    pairs = json.loads((d / "pairs" / "summary.json").read_text()) if (d / "pairs" / "summary.json").is_file() else {}
    cols = {"none": column(_records(d / "eval-none"))}
    for r in rules:
        cols[r] = column(_records(d / f"eval-{r}"))
        cols[r]["pairs"] = (pairs.get("rules", {}).get(r) or {}).get("pairs")
        m = d / f"dpo-{r}" / "metrics.jsonl"
        last = [json.loads(x) for x in m.read_text().splitlines()][-1] if m.is_file() else {}
        cols[r]["steps"] = last.get("step")
        cols[r]["reward_accuracy"] = last.get("reward_accuracy")
        cols[r]["kl_ref"] = last.get("kl_ref")
    names = ["none", *rules]
    base = _per_mesh(_records(d / "eval-none"))
    for r in rules:  # paired, mesh by mesh: the same held-out meshes and seeds in every column
        mine = _per_mesh(_records(d / f"eval-{r}"))
        both = sorted(set(base) & set(mine))
        cols[r]["meshes_lower_distortion"] = sum(mine[m][0] < base[m][0] for m in both) if both else None
        cols[r]["meshes_fewer_fragments"] = sum(mine[m][1] < base[m][1] for m in both) if both else None
        cols[r]["meshes_compared"] = len(both)

    def fmt(v, spec):
        return "n/a" if v is None else format(v, spec)

    rows = [("median distortion", "median_distortion", ".4f"), ("median fragments (islands)", "median_fragments", "g"),
            ("median symmetric Dirichlet", "median_symmetric_dirichlet", ".3f"),
            ("median share off 2x in texel density", "median_texel_off_2x", ".3f"),
            ("valid samples (scored, no flip or overlap)", "valid", ".0%"),
            ("median segments per sample", "median_segments", "g"), ("median edge recall vs artist", "median_recall", ".3f"),
            ("meshes whose median distortion fell (of those compared)", "meshes_lower_distortion", "d"),
            ("meshes whose median fragments fell", "meshes_fewer_fragments", "d"),
            ("preference pairs trained on", "pairs", "d"), ("DPO steps", "steps", "d"),
            ("reward accuracy at the last step", "reward_accuracy", ".2f"), ("KL estimate to the reference", "kl_ref", ".3f")]
    out = ["| | " + " | ".join(LABELS.get(n, n) for n in names) + " |", "|---|" + "---:|" * len(names)]
    for label, key, spec in rows:
        out.append(f"| {label} | " + " | ".join(fmt(cols[n].get(key), spec) for n in names) + " |")
    n = cols[rules[0]].get("meshes_compared") if rules else None
    text = "\n".join(out) + f"\n\n{cols['none']['samples']} samples per model; {n} held-out meshes compared mesh by mesh.\n"
    print(text)
    (d / "table3.md").write_text(text, encoding="utf-8")
    _scatter(d, names)
    (d / "table3.json").write_text(json.dumps(cols, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
