"""``seamcraft dpo``: preference post-training of a pretrained checkpoint (also under torchrun)."""

from __future__ import annotations

import os
import sys

import click

from seamcrafter.config import ConfigError

from .common import EXIT_USAGE, fail, handle_errors


@click.command("dpo")
@click.option("--checkpoint", required=True, type=click.Path(path_type=str),
              help="The pretrained run or checkpoint folder: the policy starts from it, the reference stays it.")
@click.option("--pairs", "pairs_path", required=True, type=click.Path(dir_okay=False),
              help="A pairs file of seamcraft prefpairs (PAIRS/<rule>.parquet; its folder's meshes.parquet is read too).")
@click.option("-o", "--output", "run_dir", required=True, type=click.Path(file_okay=False),
              help="Run folder: checkpoints, metrics.jsonl, config.json, reference_logps.json.")
@click.option("--config", "config_path", default=None, type=click.Path(dir_okay=False),
              help="A run config whose [dpo] and [train] sections set the run (default: the checkpoint's train "
                   "settings and DPO's defaults: beta 0.1, lr 1e-6, 2,500 steps). Its model and data sections are ignored.")
@click.option("--resume", is_flag=True, help="Continue the run in the output folder from its latest checkpoint.")
@click.option("--until-step", type=click.IntRange(1, None), default=None,
              help="Stop (with a checkpoint) after this step; --resume continues later, exactly.")
@click.option("--quiet", is_flag=True, help="No progress display.")
@click.argument("overrides", nargs=-1)
@handle_errors
def dpo_cmd(checkpoint, pairs_path, run_dir, config_path, resume, until_step, quiet, overrides):
    """Post-train CHECKPOINT on preference PAIRS with the paper's DPO loss into RUN.

    The policy is initialised from CHECKPOINT and the reference is CHECKPOINT frozen; a
    sequence's log-probability is the sum of its tokens' log-probs under the point clouds it
    was sampled with. OVERRIDES are key=value settings (dpo.beta=0.2 dpo.lr=1e-5
    dpo.max_steps=200 train.device=cpu). The output is an ordinary checkpoint: sample, predict
    --checkpoint and bench model:RUN take it. Logs loss, rewards, reward accuracy, margin and a
    KL estimate to the reference in RUN/metrics.jsonl.

    \b
    Examples:
      seamcraft dpo --checkpoint runs/small --pairs pairs/joint.parquet -o runs/dpo-joint
      seamcraft dpo --checkpoint runs/small --pairs pairs/joint.parquet -o runs/dpo-joint dpo.max_steps=300 dpo.lr=1e-5
      torchrun --nproc_per_node 8 $(which seamcraft) dpo --config configs/paper.toml --checkpoint runs/paper --pairs pairs/joint.parquet -o runs/dpo
    """
    from seamcrafter.config import RunConfig, apply_overrides, read_toml
    from seamcrafter.dpo import _base_config, dpo_train

    base = _base_config(checkpoint).to_dict()  # a missing or broken checkpoint: its own error
    if config_path is not None:
        given = read_toml(config_path)
        RunConfig.from_dict(given, source=config_path)  # a bad key in the file is the file's fault
        for section in ("train", "dpo"):
            if section in given:
                base[section] = {**base.get(section, {}), **given[section]}
    try:
        cfg = RunConfig.from_dict(apply_overrides(base, overrides), source=None)
    except ConfigError as err:
        fail(err.problem, EXIT_USAGE)
    reporter, done = _reporter(quiet)
    try:
        summary = dpo_train(checkpoint, pairs_path, run_dir, cfg, resume=resume, until_step=until_step, reporter=reporter)
    finally:
        done()
    if int(os.environ.get("RANK", "0")) == 0:
        click.echo(f"{summary['checkpoint']}: step {summary['step']}/{summary['max_steps']} on {summary['pairs']} pairs")


def _reporter(quiet: bool):
    """Progress on stderr: a rich bar on a terminal, plain lines otherwise."""
    if quiet:
        return None, lambda: None
    from rich.console import Console

    console = Console(stderr=True)

    def line(rec) -> str:
        return (f"loss {rec['loss']:.4f} reward acc {rec['reward_accuracy']:.2f} margin {rec['margin']:+.4f} "
                f"kl {rec['kl_ref']:+.4f}")

    if not sys.stderr.isatty():
        def plain(rec):
            if "event" in rec:
                if rec["event"] == "start":
                    console.print(f"DPO from step {rec['step']} to {rec['stop']} on {rec['pairs']} pairs (beta {rec['beta']}), "
                                  f"reference {rec['reference']}, {rec['world']} process(es) on {rec['device']}",
                                  highlight=False)
                elif rec["event"] == "checkpoint":
                    console.print(f"checkpoint {rec['path']}", highlight=False)
                else:
                    console.print(rec["event"], highlight=False)
                return
            console.print(f"step {rec['step']} {line(rec)} lr {rec['lr']:.2e}", highlight=False)

        return plain, lambda: None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    prog = Progress(TextColumn("DPO"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                    TextColumn("{task.description}"), console=console, transient=True)
    task = {"id": None}

    def rich_rec(rec):
        if "event" in rec:
            if rec["event"] == "start":
                prog.start()
                task["id"] = prog.add_task("", total=rec["stop"], completed=rec["step"])
            elif rec["event"] != "checkpoint":
                prog.console.print(rec["event"])
            return
        prog.update(task["id"], completed=rec["step"], description=line(rec))

    return rich_rec, prog.stop
