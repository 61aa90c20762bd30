"""``seamcraft sample``: candidate seams for meshes from a trained checkpoint."""

from __future__ import annotations

import json

import click

from .common import EXIT_USAGE, fail, handle_errors


@click.command("sample")
@click.option("--checkpoint", required=True, type=click.Path(),
              help="A checkpoint folder (RUN/ckpt-<step>) or a run folder (its latest checkpoint).")
@click.option("--data", "inputs", required=True, multiple=True, type=click.Path(),
              help="A TOKENS folder, a curated folder, or mesh files / folders of meshes (repeatable).")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False),
              help="CANDIDATES folder: <name>.c<j>.seams.json per mesh and candidate, index.jsonl.")
@click.option("-k", "k", default=5, show_default=True, type=click.IntRange(1, 1000), help="Candidates per mesh.")
@click.option("--seed", default=0, show_default=True, type=int, help="Seeds the point clouds and the token sampling.")
@click.option("--temperature", default=1.0, show_default=True, type=click.FloatRange(0, None),
              help="Sampling temperature (0: greedy).")
@click.option("--top-p", default=0.95, show_default=True, type=click.FloatRange(0, 1, min_open=True),
              help="Nucleus sampling: draw from the smallest token set with this much probability.")
@click.option("--max-tokens", default=None, type=click.IntRange(8, None), help="Longest sequence (default: the model's max_len).")
@click.option("--split", type=click.Choice(["train", "val"]), default=None,
              help="Only the meshes of this split (of a TOKENS --data, or of --tokens for a curated --data).")
@click.option("--tokens", "tokens_dir", type=click.Path(), default=None, help="The TOKENS folder that defines --split for a curated --data.")
@click.option("--limit", default=0, type=click.IntRange(0, None), help="At most this many meshes (0: all).")
@click.option("--device", type=click.Choice(["auto", "cpu", "cuda"]), default="auto", show_default=True)
@click.option("--vertex-constrained/--unconstrained", default=True, show_default=True,
              help="Mask each coordinate to the values a mesh vertex allows (every endpoint a vertex), or sample the model's raw softmax.")
@click.option("--score", is_flag=True, help="Also unwrap each candidate and record its scores (islands, distortion, ...).")
@click.option("--json", "as_json", is_flag=True, help="Print each index record as JSON.")
@handle_errors
def sample_cmd(checkpoint, inputs, out_dir, k, seed, temperature, top_p, max_tokens, split, tokens_dir, limit, device,
               vertex_constrained, score, as_json):
    """Sample K candidate seam sets per mesh from a checkpoint and write them as seams files.

    Each candidate is decoded, mapped back to the mesh's own coordinates and projected onto its
    edges, so OUT/<name>.c<j>.seams.json works with `seamcraft unwrap MESH --seams` and
    `seamcraft score MESH --seams`. OUT/index.jsonl lists mesh, candidate, seed, n_segments,
    n_edges, path, on_vertex (the share of its endpoints on a mesh vertex; every one by default,
    where each coordinate is masked to the values a vertex allows) (and recall/precision against the artist seams where the mesh has UVs; with
    --score, the islands and distortion of the UV map unwrap makes from the candidate).

    \b
    Examples:
      seamcraft sample --checkpoint runs/small --data data/tokens --split val -o cands/
      seamcraft sample --checkpoint runs/small/ckpt-2000 --data chair.obj -k 8 --temperature 0.8 -o cands/
    """
    from seamcrafter.sample import SampleOptions, is_tokens_folder, sample_to_folder

    if split is not None and tokens_dir is None and not (len(inputs) == 1 and is_tokens_folder(inputs[0])):
        fail("--split needs a TOKENS folder as --data, or --tokens TOKENS for a curated --data", EXIT_USAGE)
    opts = SampleOptions(k=k, seed=seed, temperature=temperature, top_p=top_p, max_tokens=max_tokens, device=device,
                         vertex_constrained=vertex_constrained)

    def report(rec):
        if as_json:
            click.echo(json.dumps(rec))
        else:
            extra = f", recall {rec['recall']:.2f}" if "recall" in rec else ""
            if "islands" in rec:
                d = "n/a" if rec["distortion"] is None else f"{rec['distortion']:.3f}"
                extra += f", {rec['islands']} islands, distortion {d}"
            click.echo(f"{rec['path']}: {rec['n_segments']} segments -> {rec['n_edges']} seam edges{extra}")

    data = inputs[0] if len(inputs) == 1 else list(inputs)
    s = sample_to_folder(checkpoint, data, out_dir, opts, tokens_dir=tokens_dir, split=split, limit=limit, reporter=report,
                         score=score)
    if not as_json:
        click.echo(f"{s['index']}: {s['candidates']} candidates for {s['meshes']} meshes, "
                   f"{s['tokens_per_s']:.0f} tokens/s sampling ({s['seconds']:.1f} s)")
