"""``seamcraft pretrain``: supervised pretraining on a TOKENS folder (also under torchrun)."""

from __future__ import annotations

import sys

import click

from seamcrafter.config import ConfigError

from .common import EXIT_USAGE, fail, handle_errors


@click.command("pretrain", context_settings={"ignore_unknown_options": False})
@click.option("--config", "config_path", required=True, type=click.Path(dir_okay=False),
              help="Run config (TOML): [model], [model.encoder], [model.decoder], [data], [train].")
@click.option("--data", "tokens_dir", required=True, type=click.Path(),
              help="TOKENS folder from seamcraft tokenize (its train and val splits are used).")
@click.option("--more-train", "more_train", multiple=True, type=click.Path(),
              help="Another TOKENS folder whose every row only trains (repeatable): e.g. a teacher's seams on meshes "
                   "without artist UVs. Validation stays on --data's val split; a val mesh is never trained on.")
@click.option("-o", "--output", "run_dir", required=True, type=click.Path(file_okay=False),
              help="Run folder: checkpoints, metrics.jsonl, config.json.")
@click.option("--resume", is_flag=True, help="Continue the run in the output folder from its latest checkpoint.")
@click.option("--until-step", type=click.IntRange(1, None), default=None,
              help="Stop (with a checkpoint) after this step; --resume continues later, exactly.")
@click.option("--quiet", is_flag=True, help="No progress display.")
@click.argument("overrides", nargs=-1)
@handle_errors
def pretrain_cmd(config_path, tokens_dir, more_train, run_dir, resume, until_step, quiet, overrides):
    """Pretrain SeamCrafter on TOKENS into RUN: next-token cross-entropy, AdamW, warmup + cosine.

    OVERRIDES are key=value settings on top of the config file, TOML values with dotted keys
    (train.lr=1e-3 data.augment=false model.decoder.dropout=0.1). Every --config key must exist.

    Writes RUN/ckpt-<step>/ (model.safetensors, config.json, state.json, optimizer.pt) every
    train.ckpt_interval steps and at the end, RUN/latest, and RUN/metrics.jsonl (step, loss, lr,
    tokens_per_s, val_loss). Run it under torchrun for data-parallel training.

    \b
    Examples:
      seamcraft pretrain --config configs/tiny.toml --data data/tokens -o runs/tiny
      seamcraft pretrain --config configs/small.toml --data data/tokens -o runs/small train.lr=1e-3
      seamcraft pretrain --config configs/small.toml --data data/tokens -o runs/small --resume
      torchrun --nproc_per_node 2 $(which seamcraft) pretrain --config configs/tiny.toml --data data/tokens -o runs/ddp
    """
    from seamcrafter.config import load_config, read_toml
    from seamcrafter.train import train

    read_toml(config_path)  # an unreadable file is the file's fault (exit 1), before overrides
    load_config(config_path)  # so is a bad key in it
    try:
        cfg = load_config(config_path, overrides)
    except ConfigError as err:
        if err.path is None:  # an override: the command line is wrong
            fail(err.problem, EXIT_USAGE)
        raise
    reporter, done = _reporter(quiet)
    try:
        summary = train(cfg, tokens_dir, run_dir, resume=resume, until_step=until_step, reporter=reporter,
                        more_train=more_train)
    finally:
        done()
    import os

    if int(os.environ.get("RANK", "0")) == 0:
        v = summary["val_loss"]
        click.echo(f"{summary['checkpoint']}: step {summary['step']}/{summary['max_steps']}, "
                   f"val loss {'n/a' if v is None else f'{v:.4f}'}, {summary['params']:,} parameters")


def _reporter(quiet: bool):
    """A progress display on stderr: a rich bar on a terminal, plain lines otherwise (nohup logs)."""
    if quiet:
        return None, lambda: None
    from rich.console import Console

    console = Console(stderr=True)
    if not sys.stderr.isatty():
        def plain(rec):
            if "event" in rec:
                if rec["event"] == "start":
                    console.print(f"training from step {rec['step']} to {rec['stop']} (schedule {rec['max_steps']}): "
                                  f"{rec['params']:,} parameters, {rec['train_meshes']} train / {rec['val_meshes']} val "
                                  f"meshes, {rec['world']} process(es) on {rec['device']}", highlight=False)
                elif rec["event"] == "checkpoint":
                    console.print(f"checkpoint {rec['path']}", highlight=False)
                else:
                    console.print(rec["event"], highlight=False)
                return
            val = f" val {_val_text(rec)}" if "val_loss" in rec else ""
            console.print(f"step {rec['step']} loss {rec['loss']:.4f}{val} lr {rec['lr']:.2e} "
                          f"{rec['tokens_per_s']:.0f} tok/s", highlight=False)

        return plain, lambda: None

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    prog = Progress(TextColumn("training"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                    TextColumn("{task.description}"), console=console, transient=True)
    task = {"id": None}
    last = {"val": "n/a"}

    def rich_rec(rec):
        if "event" in rec:
            if rec["event"] == "start":
                prog.start()
                task["id"] = prog.add_task("", total=rec["stop"], completed=rec["step"])
            elif rec["event"] not in ("checkpoint",):
                prog.console.print(rec["event"])
            return
        if "val_loss" in rec:
            last["val"] = _val_text(rec)
        prog.update(task["id"], completed=rec["step"],
                    description=f"loss {rec['loss']:.4f} val {last['val']} {rec['tokens_per_s']:.0f} tok/s")

    return rich_rec, prog.stop


def _val_text(rec: dict) -> str:
    """The validation loss, and beside it the loss with another mesh's condition, the
    geometry-free baseline's and the vertex-constrained losses of both (seamcrafter.diagnostics),
    where logged."""
    parts = [f"{rec['val_loss']:.4f}"]
    if rec.get("val_loss_shuffled") is not None:
        parts.append(f"shuffled {rec['val_loss_shuffled']:.4f}")
    if rec.get("baseline_loss") is not None:
        parts.append(f"baseline {rec['baseline_loss']:.4f}")
    if rec.get("val_loss_vertex") is not None:  # the vertex-constrained softmax's, and the baseline's
        vertex = f"vertex-constrained {rec['val_loss_vertex']:.4f}"
        if rec.get("baseline_loss_vertex") is not None:
            vertex += f" vs {rec['baseline_loss_vertex']:.4f}"
        parts.append(vertex)
    return parts[0] + (f" ({', '.join(parts[1:])})" if len(parts) > 1 else "")
