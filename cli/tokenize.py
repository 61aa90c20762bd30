"""``seamcraft tokenize``: curated meshes -> seam token shards, and token sequences -> seams files."""

from __future__ import annotations

import json
from pathlib import Path

import click

from seamcrafter.tokenizer import REJECT_REASONS, TokenizerConfig, TokenizeReporter

from .common import EXIT_USAGE, ProgressBar, fail, handle_errors

_D = TokenizerConfig()


@click.command("tokenize")
@click.argument("input_path", metavar="INPUT", type=click.Path(path_type=str))
@click.option("-o", "--output", "out", required=True, type=click.Path(), metavar="OUT",
              help="Tokens folder (tokenising), seams folder (--decode TOKENS) or seams file (--decode SEQ --mesh).")
@click.option("--decode", is_flag=True, help="INPUT is a tokens folder or one token sequence file: write seams files.")
@click.option("--mesh", "mesh_path", type=click.Path(dir_okay=False), help="With --decode SEQ: the mesh the sequence is for.")
@click.option("--split", type=click.Choice(["train", "val"]), help="With --decode TOKENS: only this split.")
@click.option("--onto", type=click.Choice(["source", "curated"]), default="source", show_default=True,
              help="With --decode TOKENS: project onto the source mesh file (else the curated copy).")
@click.option("--bins", default=_D.bins, show_default=True, type=click.IntRange(2, 65536),
              help="Quantisation bins per axis over [-1, 1] (--decode SEQ: the sequence's; a tokens folder records its own).")
@click.option("--tolerance", default=_D.tolerance, show_default=True, type=click.FloatRange(min=0, min_open=True),
              help="Simplification tolerance, normalised units (one bin = 2/bins).")
@click.option("--max-tolerance", default=_D.max_tolerance, show_default=True, type=click.FloatRange(min=0, min_open=True),
              help="Too-long sequences retry with the tolerance doubled up to this, then are rejected.")
@click.option("--max-tokens", default=_D.max_tokens, show_default=True, type=click.IntRange(min=2), help="Longest sequence kept (BOS and EOS included).")
@click.option("--val-fraction", default=0.05, show_default=True, type=click.FloatRange(0, 1, max_open=True),
              help="Share of source meshes in the validation split (by a hash of the mesh id).")
@click.option("--workers", default=1, show_default=True, type=click.IntRange(1, 256), help="Meshes tokenised at once (processes).")
@click.option("--chunk-size", default=32, show_default=True, type=click.IntRange(min=1), help="Meshes per Parquet file (the unit of resumption).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON on stdout.")
@handle_errors
def tokenize_cmd(input_path, out, decode, mesh_path, split, onto, bins, tolerance, max_tolerance, max_tokens,
                 val_fraction, workers, chunk_size, as_json):
    """Turn curated artist seams into token sequences, or token sequences back into seams (docs/tokens.md).

    Tokenising: INPUT is a folder written by `seamcraft curate`. Each mesh's seam edges become
    chains, straight segments that project back onto exactly those edges, quantised yzx tokens:
    [BOS, y z x, y z x, ..., EOS]. OUT gets Parquet shards (id, source, split, tokens, the
    normalised mesh V/F, ...), manifest.json (vocabulary, settings, counts, length statistics)
    and rejected.csv. A sequence over --max-tokens is retried with the tolerance doubled up to
    --max-tolerance, then rejected (too_long). A rerun resumes.

    Decoding (--decode): INPUT is a tokens folder (one seams file per row into the folder OUT,
    plus index.jsonl), or one sequence file (.npy, .json list, or whitespace-separated text)
    with --mesh MESH, written to the seams file OUT.

    \b
    Examples:
      seamcraft tokenize data/curated -o data/tokens --workers 2
      seamcraft tokenize --decode data/tokens -o seams/ --split val
      seamcraft tokenize --decode sample.json --mesh chair.obj -o chair.seams.json
    """
    if decode:
        _decode(input_path, out, mesh_path, split, onto, bins, as_json)
        return
    if mesh_path or split:
        fail("--mesh and --split go with --decode", EXIT_USAGE)
    if tolerance > max_tolerance:
        fail(f"--tolerance {tolerance:g} is above --max-tolerance {max_tolerance:g}", EXIT_USAGE)
    from seamcrafter.tokenizer import tokenize_curated

    _check_curated(input_path)
    cfg = TokenizerConfig(bins=bins, tolerance=tolerance, max_tolerance=max_tolerance, max_tokens=max_tokens)
    with _ProgressReporter("tokenize") as rep:
        manifest = tokenize_curated(input_path, out, cfg, val_fraction=val_fraction, workers=workers,
                                    chunk_size=chunk_size, reporter=rep)
    summary = {k: manifest[k] for k in ("counts", "tokens", "segments", "recall", "precision", "run")}
    summary["output"] = str(out)
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    _report(summary)


def _check_curated(path):
    from seamcrafter.curate import chunk_files
    from seamcrafter.tokenizer import TokenError

    p = Path(path)
    if not p.exists():
        raise TokenError(path, "no such curated folder")
    if not p.is_dir():
        raise TokenError(path, "is a file, not a curated folder (the output of `seamcraft curate`)")
    if not chunk_files(p):
        raise TokenError(path, "no curated shards (part-*.parquet) in it: not a `seamcraft curate` output")


def _decode(input_path, out, mesh_path, split, onto, bins, as_json):
    from seamcrafter.io_util import ensure_writable
    from seamcrafter.mesh import load_mesh
    from seamcrafter.seams import write_seams
    from seamcrafter.tokenizer import (
        TokenError,
        Vocab,
        check_tokens,
        decode_tokens_folder,
        read_token_file,
        seams_from_tokens,
    )

    if Path(input_path).is_dir():
        if mesh_path:
            fail("--mesh goes with one sequence file; a tokens folder carries its meshes", EXIT_USAGE)
        with _ProgressReporter("decode") as rep:
            records = decode_tokens_folder(input_path, out, split=split, onto=onto, reporter=rep)
        summary = {"output": str(out), "seams_files": len(records),
                   "onto_source": sum(r["onto"] == "source" for r in records)}
        if as_json:
            click.echo(json.dumps(summary, indent=2))
        click.echo(f"{len(records)} seams files in {out} ({summary['onto_source']} projected onto their source mesh)", err=True)
        return
    if not mesh_path:
        fail("--decode of a sequence file needs --mesh MESH (the mesh it is for)", EXIT_USAGE)
    if split:
        fail("--split goes with a tokens folder", EXIT_USAGE)
    tokens = read_token_file(input_path)
    try:
        check_tokens(tokens, Vocab(bins))
    except TokenError as err:  # name the file: the library's message has no path
        raise TokenError(input_path, err.problem) from None
    ensure_writable(out)
    mesh = load_mesh(mesh_path)
    seams = seams_from_tokens(mesh, tokens, Vocab(bins), tokens_file=str(input_path))
    write_seams(out, seams)
    summary = {"output": str(out), "segments": len(seams.segments), "edges": len(seams.edges)}
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    click.echo(f"{summary['segments']} segments -> {summary['edges']} seam edges: {out}", err=True)


def _report(summary: dict):
    from rich.console import Console

    c, t = summary["counts"], summary["tokens"]
    console = Console(stderr=True)
    line = f"{c['rows']} meshes tokenised ({c['train']} train, {c['val']} val), {c['rejected']} rejected"
    if c["rejected_by_reason"]:
        line += " (" + ", ".join(f"{k}: {v} -- {REJECT_REASONS.get(k, '')}" for k, v in c["rejected_by_reason"].items()) + ")"
    console.print(line)
    if t:
        console.print(f"tokens per mesh: median {t['median']:.0f}, p90 {t['p90']:.0f}, max {t['max']:.0f}; "
                      f"edge recall median {summary['recall']['median']:.3f}, precision {summary['precision']['median']:.3f}")


class _ProgressReporter(ProgressBar, TokenizeReporter):
    """tokenize's (and --decode's) progress: one step per row."""

    def __init__(self, label: str):
        self.label = label

    def start(self, total):
        self._start(total)

    def advance(self, name, status):
        self._advance(f"{Path(name).name}: {status}")

