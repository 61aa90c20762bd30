"""``seamcraft prefpairs``: preference pairs from a model's own scored candidates."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import click

from .common import ProgressBar, fail, handle_errors


@click.command("prefpairs")
@click.argument("samples", type=click.Path(file_okay=False, path_type=str))
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Pairs folder: <rule>.parquet per rule, scores.jsonl, meshes.parquet, summary.json.")
@click.option("--rule", "rules", default="joint", show_default=True,
              help="Comma-separated: joint (strictly lower distortion and fewer islands: the paper's), distortion, "
                   "fragments, joint+stretch (joint, and texel stretch no worse).")
@click.option("--max-pairs-per-mesh", default=0, show_default=True, type=click.IntRange(0, None),
              help="At most this many pairs per mesh (0: all).")
@click.option("--workers", default=1, show_default=True, type=click.IntRange(1, 256),
              help="Candidates unwrapped and scored at once, each in its own process.")
@click.option("--limit-s", default=300.0, show_default=True, type=click.FloatRange(min=0.0),
              help="Time limit per candidate's unwrap + score (0: none); past it the candidate counts as failed.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@handle_errors
def prefpairs_cmd(samples, out_dir, rules, max_pairs_per_mesh, workers, limit_s, as_json):
    """Score every candidate of SAMPLES (a seamcraft sample folder) with the evaluation system and
    write the preference pairs each rule makes of them.

    Each candidate is unwrapped along its seams and scored (islands, distortion, texel stretch,
    flips, overlap) in a child process; the scores go to OUT/scores.jsonl as they come, so a
    rerun resumes. Candidate a is chosen over candidate b of the same mesh when the rule says a
    wins; a candidate that failed, flips or overlaps is never chosen. OUT/<rule>.parquet holds
    one row per pair: mesh id, the cloud seed, chosen and rejected tokens, both candidates'
    scores, the rule (docs/preferences.md).

    \b
    Examples:
      seamcraft sample --checkpoint runs/small --data data/tokens --split train -k 5 -o cands/
      seamcraft prefpairs cands/ -o pairs/ --rule joint,distortion,fragments,joint+stretch --workers 2
      seamcraft dpo --checkpoint runs/small --pairs pairs/joint.parquet -o runs/dpo
    """
    from seamcrafter.io_util import atomic_write_text, ensure_writable
    from seamcrafter.preferences import RULES, build_pairs, read_samples, score_candidates, summary_of, write_pairs

    names = [r.strip() for r in rules.split(",") if r.strip()]
    bad = [r for r in names if r not in RULES]
    if bad or not names:
        fail(f"unknown rule {bad[0] if bad else rules!r} (one of {', '.join(RULES)})", 2)
    cands, meshes = read_samples(samples)
    out = Path(out_dir)
    for p in [out / "scores.jsonl", out / "meshes.parquet", out / "summary.json"] + [out / f"{r}.parquet" for r in names]:
        ensure_writable(p)
    bar = ProgressBar()
    bar.label = "scoring"
    with bar:
        bar._start(len(cands))
        before = (out / "scores.jsonl").read_text(encoding="utf-8").count("\n") if (out / "scores.jsonl").is_file() else 0
        if before:
            bar._advance("resumed", min(before, len(cands)))
        scores = score_candidates(cands, out / "scores.jsonl", workers=workers, limit_s=limit_s,
                                  on_done=lambda key, s: bar._advance(key))
    made = {}
    for rule in names:
        made[rule] = build_pairs(cands, scores, rule, max_pairs_per_mesh)
        write_pairs(out / f"{rule}.parquet", made[rule])
    tmp = out / ".meshes.parquet.part"
    shutil.copyfile(meshes, tmp)
    tmp.replace(out / "meshes.parquet")
    summary = summary_of(cands, scores, made)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    if as_json:
        click.echo(json.dumps(summary))
        return
    click.echo(f"{summary['candidates']} candidates of {summary['meshes']} meshes: {summary['scored_ok']} scored, "
               f"{summary['can_be_chosen']} without flips or overlap (may be chosen)")
    for rule, r in summary["rules"].items():
        click.echo(f"  {rule}: {r['pairs']} pairs -> {out / (rule + '.parquet')} (per mesh: median "
                   f"{r['pairs_per_mesh_median']:g}, max {r['pairs_per_mesh_max']}; {r['meshes_without_pairs']:.0%} "
                   f"of meshes have none)")
