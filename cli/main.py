"""Entry point: ``seamcraft [--version] COMMAND ...``.

Each subcommand lives in its own module and is registered here once it works.
"""

import os
import warnings

import click

from seamcrafter import __version__

from .bench import bench_cmd
from .curate import curate_cmd
from .predict import predict_cmd
from .pretrain import pretrain_cmd
from .sample import sample_cmd
from .score import score_cmd
from .tokenize import tokenize_cmd
from .unwrap import unwrap_cmd


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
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
    """
    # numeric warnings from numpy/scipy on degenerate input are handled by the library; a user
    # should see results and one-line errors, not library chatter (SEAMCRAFT_DEBUG shows it)
    if not os.environ.get("SEAMCRAFT_DEBUG"):
        warnings.simplefilter("ignore")


main.add_command(unwrap_cmd)
main.add_command(predict_cmd)
main.add_command(score_cmd)
main.add_command(bench_cmd)
main.add_command(curate_cmd)
main.add_command(tokenize_cmd)
main.add_command(pretrain_cmd)
main.add_command(sample_cmd)
