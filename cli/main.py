"""Entry point: ``seamcraft [--version] COMMAND ...``.

Each subcommand lives in its own module, imported only when that command runs: ``seamcraft
--help`` and a command's own ``--help`` don't pay for the libraries the others load.
"""

import importlib
import os
import warnings

import click

from seamcrafter import __version__

# name -> (module, click command in it), in the order the help lists them
COMMANDS = {
    "predict": ("seamcrafter.cli.predict", "predict_cmd"),
    "unwrap": ("seamcrafter.cli.unwrap", "unwrap_cmd"),
    "score": ("seamcrafter.cli.score", "score_cmd"),
    "bench": ("seamcrafter.cli.bench", "bench_cmd"),
    "curate": ("seamcrafter.cli.curate", "curate_cmd"),
    "tokenize": ("seamcrafter.cli.tokenize", "tokenize_cmd"),
    "pretrain": ("seamcrafter.cli.pretrain", "pretrain_cmd"),
    "sample": ("seamcrafter.cli.sample", "sample_cmd"),
    "prefpairs": ("seamcrafter.cli.prefpairs", "prefpairs_cmd"),
    "dpo": ("seamcrafter.cli.dpo", "dpo_cmd"),
}


class _LazyGroup(click.Group):
    """A group whose commands are imported when asked for by name."""

    def list_commands(self, ctx):
        return list(COMMANDS)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        module, attr = COMMANDS[name]
        return getattr(importlib.import_module(module), attr)

    def invoke(self, ctx):
        # Ctrl-C while a command is looked up or its options parsed (a command's body has
        # handle_errors): one line and 130, not click's "Aborted!" and 1
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            from .common import interrupted

            interrupted()

    def format_commands(self, ctx, formatter):
        # the group's docstring lists every command with a line each: listing them again from
        # their own help would import all of them
        return


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="seamcraft")
def main():
    """seamcraft: artist-quality UV seams, automatically.

    \b
    predict  seams + unwrapped mesh + preview for each mesh (geometric generator)
    unwrap   cut a mesh along seams, flatten and pack its UV islands
    score    the seam evaluation system: distortion, islands, overlap, ...
    bench    every method on every mesh, the paper's Table 1
    curate   artist-UV meshes -> repaired, validated, normalised Parquet shards
    tokenize curated seams -> token shards for training (--decode: tokens -> seams files)
    pretrain train the seam model on tokenised seams (also under torchrun)
    sample   candidate seams for meshes from a trained checkpoint
    prefpairs preference pairs from scored candidates (the evaluation system)
    dpo      post-train a checkpoint on preference pairs (also under torchrun)
    """
    # numeric warnings from numpy/scipy on degenerate input are handled by the library; a user
    # should see results and one-line errors, not library chatter (SEAMCRAFT_DEBUG shows it)
    if not os.environ.get("SEAMCRAFT_DEBUG"):
        warnings.simplefilter("ignore")
