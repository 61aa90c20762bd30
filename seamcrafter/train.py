"""Supervised pretraining of SeamCrafter (paper section 3.1): next-token cross-entropy on seam tokens.

nanoGPT-shaped: one loop, AdamW (weight decay on matrices only), linear warmup then cosine decay
to ``min_lr``, gradient clipping, gradient accumulation, bf16 autocast on CUDA (fp32 on CPU).
Under ``torchrun`` it runs DistributedDataParallel (gloo on CPU, nccl on CUDA; rank, world size and
rendezvous come from the environment torchrun sets); only rank 0 writes files.

A run folder holds::

    RUN/config.json            the fully resolved config (also in every checkpoint)
    RUN/metrics.jsonl          one line per log step: step, loss, lr, tokens_per_s, and at each
                               validation val_loss, val_loss_shuffled, val_slot_loss, val_loss_vertex,
                               baseline_loss, baseline_slot_loss, baseline_loss_vertex
                               (seamcrafter.diagnostics)
    RUN/ckpt-<step>/           model.safetensors, config.json, state.json, optimizer.pt
    RUN/latest                 the name of the newest checkpoint folder

A checkpoint is written into a temporary folder beside its final name and renamed into place,
so a crash never leaves a half checkpoint under a ``ckpt-*`` name; ``latest`` is rewritten
atomically after the rename. ``state.json`` holds the step, the data position (a global batch
counter, see :class:`seamcrafter.data.EpochBatches`) and every rank's torch RNG state: resuming
reproduces the loss trajectory of an uninterrupted run exactly.
"""

from __future__ import annotations

import base64
import contextlib
import json
import math
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .config import CheckpointError, ConfigError, RunConfig
from .io_util import atomic_write_text, ensure_writable

# ----------------------------------------------------------------------------------------------
# devices, processes
# ----------------------------------------------------------------------------------------------


@dataclass
class Dist:
    """This process's place in the job: rank, world size and device."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")

    @property
    def main(self) -> bool:
        return self.rank == 0

    @property
    def active(self) -> bool:
        return self.world > 1


def resolve_device(pref: str = "auto", local_rank: int = 0) -> torch.device:
    if pref == "cpu" or (pref == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise ConfigError(None, "train.device=cuda but no CUDA device is available")
    return torch.device("cuda", local_rank)


def setup_distributed(device_pref: str = "auto") -> Dist:
    """Join the torchrun job if there is one (WORLD_SIZE > 1 in the environment), else run alone."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    device = resolve_device(device_pref, local_rank)
    if world > 1 and not torch.distributed.is_initialized():
        backend = "nccl" if device.type == "cuda" else "gloo"
        if device.type == "cuda":
            torch.cuda.set_device(device)
        torch.distributed.init_process_group(backend=backend)  # env:// rendezvous from torchrun
    return Dist(rank, world, local_rank, device)


@contextlib.contextmanager
def torch_threads(n: int):
    """Run with ``n`` torch CPU threads (0: leave as is), restoring the previous count after."""
    before = torch.get_num_threads()
    if n > 0:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if n > 0:
            torch.set_num_threads(before)


def autocast_for(device: torch.device, dtype: str):
    """bf16 autocast on CUDA ("auto" or "bf16"), on CPU only when asked ("bf16"); else fp32."""
    if dtype == "bf16" or (dtype == "auto" and device.type == "cuda"):
        return torch.autocast(device_type=device.type, dtype=torch.bfloat16)
    return contextlib.nullcontext()


# ----------------------------------------------------------------------------------------------
# optimisation
# ----------------------------------------------------------------------------------------------


def lr_at(step: int, t) -> float:
    """Learning rate for optimiser step ``step`` (0-based): linear warmup over ``warmup_steps``,
    then cosine from ``lr`` down to ``min_lr`` at ``max_steps``."""
    if t.warmup_steps > 0 and step < t.warmup_steps:
        return t.lr * (step + 1) / t.warmup_steps
    span = max(t.max_steps - t.warmup_steps, 1)
    progress = min(max(step - t.warmup_steps, 0) / span, 1.0)
    return t.min_lr + 0.5 * (1.0 + math.cos(math.pi * progress)) * (t.lr - t.min_lr)


def model_max_len(model_cfg) -> int:
    """The longest token sequence the model takes (its decoder's max_len)."""
    dec = getattr(model_cfg, "decoder", None)
    for obj in (dec, model_cfg):
        v = getattr(obj, "max_len", None) if obj is not None else None
        if v:
            return int(v)
    raise ConfigError(None, "the model config has no decoder.max_len")


# ----------------------------------------------------------------------------------------------
# checkpoints
# ----------------------------------------------------------------------------------------------

CKPT_PREFIX = "ckpt-"


def checkpoints_in(run_dir) -> list[Path]:
    """Checkpoint folders of a run, oldest first (by step)."""
    p = Path(run_dir)
    if not p.is_dir():
        return []
    found = []
    for q in p.iterdir():
        if q.is_dir() and q.name.startswith(CKPT_PREFIX) and q.name[len(CKPT_PREFIX):].isdigit():
            found.append((int(q.name[len(CKPT_PREFIX):]), q))
    return [q for _, q in sorted(found)]


def resolve_checkpoint(path) -> Path:
    """A checkpoint folder from a checkpoint folder or a run folder (its ``latest``, else its
    newest ``ckpt-*``), or from a file in one (``RUN/latest``, ``RUN/ckpt-N/model.safetensors``).
    Raises CheckpointError naming what is missing."""
    p = Path(path)
    if not p.exists():
        raise CheckpointError(path, "no such checkpoint or run folder")
    if p.is_file() and p.name in ("model.safetensors", "config.json", "state.json", "optimizer.pt", "latest"):
        p = p.parent  # a file of a checkpoint (or RUN/latest) names its folder (bench takes files)
    if not p.is_dir():
        raise CheckpointError(path, "is a file; give a checkpoint folder (RUN/ckpt-<step>) or a run folder")
    if (p / "model.safetensors").exists() or (p / "config.json").exists() and not (p / "latest").exists() and not checkpoints_in(p):
        ckpt = p
    else:
        ckpt = None
        latest = p / "latest"
        if latest.exists():
            name = latest.read_text(encoding="utf-8").strip()
            if name and (p / name).is_dir():
                ckpt = p / name
        if ckpt is None:
            found = checkpoints_in(p)
            if not found:
                raise CheckpointError(path, "holds no checkpoint (no model.safetensors, no ckpt-* folder)")
            ckpt = found[-1]
    for name in ("config.json", "model.safetensors"):
        if not (ckpt / name).is_file():
            raise CheckpointError(ckpt, f"incomplete checkpoint: no {name}")
    return ckpt


def read_checkpoint_config(ckpt) -> RunConfig:
    ckpt = Path(ckpt)
    try:
        d = json.loads((ckpt / "config.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise CheckpointError(ckpt / "config.json", f"can't read the checkpoint's config ({exc})") from None
    try:
        return RunConfig.from_dict(d, source=ckpt / "config.json")
    except ConfigError as err:
        raise CheckpointError(ckpt / "config.json", err.problem) from None


def load_model(path, device="cpu"):
    """Rebuild a model from a checkpoint alone (config.json + model.safetensors).

    ``path``: a checkpoint folder or a run folder. Returns (model in eval mode, RunConfig, ckpt folder).
    """
    from safetensors.torch import load_model as st_load

    from .model import SeamCrafter

    ckpt = resolve_checkpoint(path)
    cfg = read_checkpoint_config(ckpt)
    model = SeamCrafter(cfg.model)
    try:
        missing, unexpected = st_load(model, str(ckpt / "model.safetensors"), strict=False, device=str(device))
    except Exception as exc:  # safetensors raises its own error types for damaged files
        raise CheckpointError(ckpt / "model.safetensors", f"can't load the weights ({type(exc).__name__}: {exc})") from None
    if missing or unexpected:
        what = f"missing {sorted(missing)[:3]}" if missing else f"unexpected {sorted(unexpected)[:3]}"
        raise CheckpointError(ckpt / "model.safetensors", f"weights don't fit the config's model ({what})")
    model.to(device).eval()
    return model, cfg, ckpt


def load_geometry_encoder(model, path) -> Path:
    """Copy the geometry encoder (E_g) of the checkpoint at ``path`` (a run or checkpoint folder)
    into ``model``; its [model.encoder] must be the model's. Returns the checkpoint folder.
    Raises CheckpointError / ConfigError naming the checkpoint."""
    from safetensors.torch import load_file

    ckpt = resolve_checkpoint(path)
    src = read_checkpoint_config(ckpt)
    if src.model.encoder.to_dict() != model.cfg.encoder.to_dict():
        key = next(k for k, v in model.cfg.encoder.to_dict().items() if src.model.encoder.to_dict().get(k) != v)
        raise ConfigError(ckpt, f"its geometry encoder has another model.encoder.{key} "
                                f"({src.model.encoder.to_dict().get(key)!r}, the config says {model.cfg.encoder.to_dict()[key]!r})")
    try:
        weights = load_file(str(ckpt / "model.safetensors"))
    except Exception as exc:
        raise CheckpointError(ckpt / "model.safetensors", f"can't load the weights ({type(exc).__name__}: {exc})") from None
    prefix = "geometry_encoder."
    mine = {k[len(prefix):]: v for k, v in weights.items() if k.startswith(prefix)}
    missing, unexpected = model.geometry_encoder.load_state_dict(mine, strict=False)
    if missing or unexpected:
        raise CheckpointError(ckpt / "model.safetensors", f"holds no geometry encoder of this shape ({sorted(missing or unexpected)[:2]})")
    return ckpt


def _b64(t: torch.Tensor) -> str:
    return base64.b64encode(t.cpu().numpy().tobytes()).decode("ascii")


def _unb64(s: str) -> torch.Tensor:
    return torch.from_numpy(np.frombuffer(base64.b64decode(s), dtype=np.uint8).copy())


def rng_state(device: torch.device) -> dict:
    st = {"torch": _b64(torch.get_rng_state())}
    if device.type == "cuda":
        st["cuda"] = _b64(torch.cuda.get_rng_state(device))
    return st


def set_rng_state(st: dict, device: torch.device) -> None:
    torch.set_rng_state(_unb64(st["torch"]))
    if device.type == "cuda" and "cuda" in st:
        torch.cuda.set_rng_state(_unb64(st["cuda"]), device)


def save_checkpoint(run_dir, step: int, model, optimizer, cfg: RunConfig, state: dict, keep: int = 0) -> Path:
    """Write RUN/ckpt-<step>/ atomically (temp folder, then rename), then RUN/latest; prune to
    the ``keep`` newest checkpoints (0: keep all). Returns the checkpoint folder."""
    from safetensors.torch import save_model

    run = Path(run_dir)
    final = run / f"{CKPT_PREFIX}{step}"
    tmp = run / f".{final.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        save_model(model, str(tmp / "model.safetensors"))  # handles tied weights
        (tmp / "config.json").write_text(cfg.to_json(), encoding="utf-8")
        (tmp / "state.json").write_text(json.dumps(state, indent=1) + "\n", encoding="utf-8")
        torch.save(optimizer.state_dict(), tmp / "optimizer.pt")
        for f in tmp.iterdir():
            with open(f, "rb") as fh:
                os.fsync(fh.fileno())
        if final.exists():  # the same step written again (a rerun from an older checkpoint)
            old = run / f".{final.name}.old-{os.getpid()}"
            os.replace(final, old)
            os.replace(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    atomic_write_text(run / "latest", final.name + "\n")
    if keep > 0:
        for old in checkpoints_in(run)[:-keep]:
            if old != final:
                shutil.rmtree(old, ignore_errors=True)
    return final


# ----------------------------------------------------------------------------------------------
# the loop
# ----------------------------------------------------------------------------------------------


def resume_point(run: Path, resume: bool, dist: Dist) -> Path | None:
    """The checkpoint a run resumes from (None: a fresh run), decided on rank 0
    (:func:`prepare_run_dir`) and the same on every rank. Raises CheckpointError when
    ``resume`` finds none."""
    resume_from = prepare_run_dir(run, resume) if dist.main else None
    if dist.active:  # every rank needs the same answer
        box = [str(resume_from) if resume_from else None]
        torch.distributed.broadcast_object_list(box, src=0)
        resume_from = Path(box[0]) if box[0] else None
    if resume and resume_from is None:
        raise CheckpointError(run, "has no checkpoint to resume from")
    return resume_from


def all_rng_states(dist: Dist) -> list:
    """Every rank's RNG state (rank order), for a checkpoint's state.json."""
    rngs = [rng_state(dist.device)]
    if dist.active:
        rngs = [None] * dist.world
        torch.distributed.all_gather_object(rngs, rng_state(dist.device))
    return rngs


def _reduce_sum(dist: Dist, values: list[float]) -> list[float]:
    if not dist.active:
        return values
    t = torch.tensor(values, dtype=torch.float64, device=dist.device)
    torch.distributed.all_reduce(t)
    return t.tolist()


def _to(batch: dict, device) -> dict:
    return {k: (v.to(device, non_blocking=True) if torch.is_tensor(v) else v) for k, v in batch.items()}


@torch.no_grad()
def evaluate_loss(model, dataset, cfg: RunConfig, dist: Dist, pad: int) -> float:
    """Token-weighted mean loss over (up to eval_batches per rank of) the val split, all ranks."""
    return evaluate_diagnostics(model, dataset, cfg, dist, pad, shuffled=False)["val_loss"]


@torch.no_grad()
def evaluate_diagnostics(model, dataset, cfg: RunConfig, dist: Dist, pad: int, shuffled: bool = True) -> dict:
    """The validation numbers over (up to eval_batches per rank of) the val split, all ranks:
    {"val_loss": token-weighted mean loss, "val_slot_loss": {slot: mean loss}
    (seamcrafter.diagnostics.SLOTS), and with ``shuffled`` "val_loss_shuffled": the same
    sequences scored against another mesh's point clouds (each item's clouds taken from the
    next item evaluated on this rank; None with fewer than two), and when the dataset gives
    vertex masks "val_loss_vertex": the vertex-constrained softmax's loss on the same targets}."""
    from .data import collate, shard_batches
    from .diagnostics import SLOTS, target_slots

    was = model.training
    model.eval()
    bins = pad - 2
    keys = [k for batch in shard_batches(len(dataset), cfg.train.batch_size, dist.rank, dist.world,
                                         cfg.train.eval_batches) for k in batch]
    items = [dataset[k] for k in keys]
    passes = [("val", items)]
    if shuffled and len(items) >= 2:
        others = items[1:] + items[:1]
        passes.append(("shuffled", [{**it, "geometry": o["geometry"], "topology": o["topology"]}
                                    for it, o in zip(items, others)]))
    sums = {name: [0.0, 0.0] for name, _ in passes}
    vertex = [0.0, 0.0]  # the vertex-constrained softmax's loss, from the val pass's logits
    slot_sum, slot_n = np.zeros(len(SLOTS)), np.zeros(len(SLOTS))
    B = cfg.train.batch_size
    for name, its in passes:
        for s in range(0, len(its), B):
            b = _to(collate(its[s:s + B], pad), dist.device)
            with autocast_for(dist.device, cfg.train.dtype):
                logits = model(b["tokens"], b["geometry"], b["topology"])
            tgt = b["targets"][:, 1:]
            ce = torch.nn.functional.cross_entropy(logits[:, :-1].float().reshape(-1, logits.size(-1)), tgt.reshape(-1),
                                                   ignore_index=pad, reduction="none").view(tgt.shape)
            counted = tgt != pad
            sums[name][0] += float(ce[counted].sum())
            sums[name][1] += float(counted.sum())
            if name == "val" and "allowed" in b:
                masked = logits[:, :-1].float().masked_fill(~b["allowed"][:, :-1], float("-inf"))
                ce_v = torch.nn.functional.cross_entropy(masked.reshape(-1, logits.size(-1)), tgt.reshape(-1),
                                                         ignore_index=pad, reduction="none").view(tgt.shape)
                vertex[0] += float(ce_v[counted].sum())
                vertex[1] += float(counted.sum())
            if name == "val":
                ce_np = ce.cpu().numpy()
                for r in range(len(ce_np)):
                    sl = target_slots(b["tokens"][r].cpu().numpy(), b["targets"][r].cpu().numpy(), bins)
                    ok = sl >= 0
                    np.add.at(slot_sum, sl[ok], ce_np[r][ok])
                    np.add.at(slot_n, sl[ok], 1.0)
    model.train(was)
    flat = [v for name, _ in passes for v in sums[name]] + slot_sum.tolist() + slot_n.tolist() + vertex
    flat = _reduce_sum(dist, flat)
    at = {name: 2 * j for j, (name, _) in enumerate(passes)}
    out = {"val_loss": flat[0] / max(flat[1], 1.0)}
    k = 2 * len(passes)
    if "shuffled" in at:
        out["val_loss_shuffled"] = flat[at["shuffled"]] / max(flat[at["shuffled"] + 1], 1.0)
    elif shuffled:
        out["val_loss_shuffled"] = None
    if flat[-1] > 0:
        out["val_loss_vertex"] = flat[-2] / flat[-1]
    ss, sn = np.asarray(flat[k:k + len(SLOTS)]), np.asarray(flat[k + len(SLOTS):k + 2 * len(SLOTS)])
    out["val_slot_loss"] = {SLOTS[i]: float(ss[i] / sn[i]) for i in range(len(SLOTS)) if sn[i] > 0}
    return out


def baseline_losses(train_rows, val_ds, cfg: RunConfig, dist: Dist, bins: int) -> dict:
    """The geometry-free baseline (seamcrafter.diagnostics.CopyBaseline) fitted on the train
    split's sequences, scored on the validation targets ``evaluate_diagnostics`` scores (this
    rank's items; all ranks summed): {"baseline_loss", "baseline_slot_loss"}."""
    from .data import shard_batches
    from .diagnostics import SLOTS, CopyBaseline

    base = CopyBaseline(bins=bins).fit([r.tokens for r in train_rows])
    keys = [k for batch in shard_batches(len(val_ds), cfg.train.batch_size, dist.rank, dist.world,
                                         cfg.train.eval_batches) for k in batch]
    nll_sum, n, slot_sum, slot_n = 0.0, 0.0, np.zeros(len(SLOTS)), np.zeros(len(SLOTS))
    vertex_sum = 0.0
    for k in keys:
        it = val_ds[k]
        nll, slot = base.target_nll(it["tokens"].numpy(), it["targets"].numpy())
        nll_sum += float(nll.sum())
        n += len(nll)
        np.add.at(slot_sum, slot, nll)
        np.add.at(slot_n, slot, 1.0)
        if "allowed" in it:
            vertex_sum += float(base.target_nll(it["tokens"].numpy(), it["targets"].numpy(), it["allowed"].numpy())[0].sum())
    flat = _reduce_sum(dist, [nll_sum, n, vertex_sum] + slot_sum.tolist() + slot_n.tolist())
    ss, sn = np.asarray(flat[3:3 + len(SLOTS)]), np.asarray(flat[3 + len(SLOTS):])
    out = {"baseline_loss": flat[0] / max(flat[1], 1.0),
           "baseline_slot_loss": {SLOTS[i]: float(ss[i] / sn[i]) for i in range(len(SLOTS)) if sn[i] > 0}}
    if getattr(val_ds, "vertex_masks", False):
        out["baseline_loss_vertex"] = flat[2] / max(flat[1], 1.0)
    return out


def prepare_run_dir(run_dir, resume: bool) -> Path | None:
    """Check the run folder fits the request; returns the checkpoint to resume from (or None)."""
    run = Path(run_dir)
    if run.exists() and not run.is_dir():
        raise CheckpointError(run_dir, "is a file, not a run folder")
    existing = checkpoints_in(run)
    if resume:
        if not existing:
            raise CheckpointError(run_dir, "has no checkpoint to resume from")
        return resolve_checkpoint(run)
    if existing or (run / "metrics.jsonl").exists():
        raise CheckpointError(run_dir, "already holds a run; use --resume to continue it, or another -o folder")
    ensure_writable(run / "config.json")
    return None


def _check_resumable(given: RunConfig, saved: RunConfig, ckpt) -> RunConfig:
    """Resuming keeps the checkpoint's model and data config (the weights and the data stream
    depend on them); the [train] section may change (e.g. a longer max_steps)."""
    g, s = given.to_dict(), saved.to_dict()
    for section in ("model", "data"):
        if g[section] != s[section]:
            key = next(k for k in sorted(set(g[section]) | set(s[section])) if g[section].get(k) != s[section].get(k))
            raise ConfigError(ckpt, f"was trained with another {section}.{key} ({s[section].get(key)!r}, "
                                    f"the config says {g[section].get(key)!r}); resume with the same [{section}]")
    return RunConfig(model=saved.model, data=saved.data, train=given.train)


def train(cfg: RunConfig, tokens_dir, run_dir, resume: bool = False, until_step: int | None = None,
          reporter=None, more_train=()) -> dict:
    """Train (or, with ``resume``, continue training) into ``run_dir``; returns a summary.

    ``more_train``: further TOKENS folders whose every row (both splits) only trains -- e.g. a
    teacher's seams on meshes without artist UVs (self-distillation); validation, the baseline's
    validation and the shuffled loss stay on ``tokens_dir``'s val split. Their rows come after
    ``tokens_dir``'s, in the folders' order.

    ``until_step``: stop after that many optimiser steps (checkpointing there) even if
    ``train.max_steps`` is further; the schedule still runs to max_steps, so a later ``resume``
    continues exactly. ``reporter(record)`` is called on rank 0 with every metrics record (and
    ``{"event": ...}`` notes) so a CLI can show progress; the library itself prints nothing.
    """
    owns_group = not torch.distributed.is_initialized()
    dist = setup_distributed(cfg.train.device)
    try:
        with torch_threads(cfg.train.threads if dist.device.type == "cpu" else 0):
            return _train(cfg, dist, tokens_dir, Path(run_dir), resume, until_step, reporter, tuple(more_train))
    finally:
        if dist.active and owns_group and torch.distributed.is_initialized():
            torch.distributed.destroy_process_group()


def _train(cfg: RunConfig, dist: Dist, tokens_dir, run: Path, resume: bool, until_step, reporter,
           more_train: tuple = ()) -> dict:
    from torch.nn.parallel import DistributedDataParallel as DDP

    from .data import DataError, EpochBatches, SeamDataset, collate, load_split
    from .model import SeamCrafter
    from .model import loss as loss_fn
    from .tokenizer import Vocab

    report = reporter if (reporter is not None and dist.main) else (lambda rec: None)
    resume_from = resume_point(run, resume, dist)
    state = None
    if resume_from is not None:
        cfg = _check_resumable(cfg, read_checkpoint_config(resume_from), resume_from)
        state = json.loads((resume_from / "state.json").read_text(encoding="utf-8"))
    t = cfg.train
    stop = t.max_steps if until_step is None else min(until_step, t.max_steps)

    vocab = Vocab(bins=_vocab_bins(cfg))
    max_len = model_max_len(cfg.model)
    train_rows = load_split(tokens_dir, "train")
    val_ids = {r.id for r in load_split(tokens_dir, "val", required=False)}
    for extra in more_train:
        rows = load_split(extra, "train", required=False) + load_split(extra, "val", required=False)
        if not rows:
            raise DataError(extra, "holds no rows to train on (--more-train)")
        train_rows += [r for r in rows if r.id not in val_ids]  # a val mesh never trains
    train_ds = SeamDataset(train_rows, vocab, cfg.data, max_len, seed=t.seed, train=True, vertex_masks=t.vertex_softmax)
    # (validation scores the vertex-constrained softmax too, whichever one trains)
    val_ds = SeamDataset(load_split(tokens_dir, "val", required=False), vocab, cfg.data, max_len, seed=t.seed,
                         train=False, vertex_masks=True)

    torch.manual_seed(t.seed)  # identical initial weights on every rank
    model = SeamCrafter(cfg.model).to(dist.device)
    # (the model's own groups: Linear weights decay; biases, norms and every embedding -- token,
    # slot, position, the branch embedding -- do not; a frozen encoder has no group at all)
    optimizer = torch.optim.AdamW(model.param_groups(t.weight_decay), lr=t.lr, betas=(t.beta1, t.beta2),
                                  **({"fused": True} if dist.device.type == "cuda" else {}))
    step, batches = 0, 0
    if state is not None:
        from safetensors.torch import load_model as st_load

        st_load(model, str(resume_from / "model.safetensors"), device=str(dist.device))
        optimizer.load_state_dict(torch.load(resume_from / "optimizer.pt", map_location=dist.device, weights_only=True))
        step, batches = int(state["step"]), int(state["batches"])
        rngs = state["rng"]
        set_rng_state(rngs[dist.rank] if dist.rank < len(rngs) else rngs[0], dist.device)
        if int(state.get("world", 1)) != dist.world:
            report({"event": f"resuming a {state.get('world')}-process run on {dist.world}: the data order differs from an uninterrupted run"})
    else:
        if cfg.model.geometry_encoder_from:
            load_geometry_encoder(model, cfg.model.geometry_encoder_from)
        elif cfg.model.freeze_geometry_encoder:
            report({"event": "model.freeze_geometry_encoder without model.geometry_encoder_from: E_g stays random"})
        torch.manual_seed(t.seed + dist.rank)  # dropout etc. differ per rank
    raw_model = model
    if dist.active:
        model = DDP(model, device_ids=[dist.device.index] if dist.device.type == "cuda" else None)

    if dist.main:
        run.mkdir(parents=True, exist_ok=True)
        atomic_write_text(run / "config.json", cfg.to_json())
        _truncate_metrics(run / "metrics.jsonl", step)
    sampler = EpochBatches(len(train_ds), t.batch_size, seed=t.seed, rank=dist.rank, world=dist.world, start=batches)
    loader = torch.utils.data.DataLoader(train_ds, batch_sampler=sampler, collate_fn=lambda it: collate(it, vocab.pad),
                                         num_workers=cfg.data.num_workers, pin_memory=dist.device.type == "cuda",
                                         # its own generator: making an iterator would otherwise draw
                                         # from the global RNG and shift dropout after a resume
                                         generator=torch.Generator().manual_seed(t.seed))
    stream = iter(loader)
    n_params = sum(p.numel() for p in raw_model.parameters())
    baseline = {}
    if not len(val_ds):
        report({"event": f"{tokens_dir} has no val split: no validation loss"})
    else:  # what a model that never looks at the mesh reaches (seamcrafter.diagnostics)
        baseline = baseline_losses(train_rows, val_ds, cfg, dist, vocab.bins)
    report({"event": "start", "step": step, "stop": stop, "max_steps": t.max_steps, "params": n_params,
            "train_meshes": len(train_ds), "val_meshes": len(val_ds), "world": dist.world, "device": str(dist.device)})

    last_ckpt = None
    val_loss = None
    window_tokens, window_t0, window_losses = 0, time.perf_counter(), []
    model.train()
    while step < stop:
        lr = lr_at(step, t)
        for g in optimizer.param_groups:
            g["lr"] = lr
        step_loss, step_tokens = 0.0, 0
        for micro in range(t.grad_accum):
            b = _to(next(stream), dist.device)
            batches += 1
            sync = micro == t.grad_accum - 1
            ctx = model.no_sync() if (dist.active and not sync) else contextlib.nullcontext()
            with ctx:
                with autocast_for(dist.device, t.dtype):
                    logits = model(b["tokens"], b["geometry"], b["topology"])
                loss = loss_fn(logits.float(), b["targets"], vocab.pad, b.get("allowed") if t.vertex_softmax else None)
                (loss / t.grad_accum).backward()
            step_loss += float(loss.detach()) / t.grad_accum
            step_tokens += b["n_tokens"]
        if t.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(model.parameters(), t.grad_clip)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        step += 1
        window_losses.append(step_loss)
        window_tokens += step_tokens

        do_eval = (t.eval_interval > 0 and step % t.eval_interval == 0) or step == stop
        do_log = step % t.log_interval == 0 or do_eval or step == stop
        if do_eval and len(val_ds):
            # (no DDP collectives in eval)
            diag = evaluate_diagnostics(raw_model, val_ds, cfg, dist, vocab.pad)
            val_loss = diag["val_loss"]
        if do_log:
            elapsed = time.perf_counter() - window_t0
            loss_sum, tok_sum = _reduce_sum(dist, [sum(window_losses), float(window_tokens)])
            rec = {"step": step, "loss": loss_sum / (len(window_losses) * dist.world), "lr": lr,
                   "tokens_per_s": tok_sum / max(elapsed, 1e-9), "time": time.time()}
            if do_eval and len(val_ds):
                rec.update(diag)
                rec.update(baseline)
            if dist.main:
                with open(run / "metrics.jsonl", "a", encoding="utf-8") as fh:
                    fh.write(json.dumps(rec) + "\n")
            report(rec)
            window_tokens, window_t0, window_losses = 0, time.perf_counter(), []
        if step % t.ckpt_interval == 0 or step == stop:
            rngs = all_rng_states(dist)
            if dist.main:
                st = {"step": step, "batches": batches, "world": dist.world, "rng": rngs, "val_loss": val_loss,
                      "tokens_dir": str(tokens_dir), "more_train": [str(x) for x in more_train], "time": time.time()}
                last_ckpt = save_checkpoint(run, step, raw_model, optimizer, cfg, st, keep=t.keep_checkpoints)
                report({"event": "checkpoint", "step": step, "path": str(last_ckpt)})
            if dist.active:
                torch.distributed.barrier()
    summary = {"step": step, "max_steps": t.max_steps, "val_loss": val_loss,
               "checkpoint": str(last_ckpt) if last_ckpt else None, "params": n_params, "world": dist.world}
    if dist.active:
        torch.distributed.barrier()
    return summary


def _vocab_bins(cfg: RunConfig) -> int:
    """The coordinate bins the model's vocabulary was built for (vocab_size = bins + 3)."""
    for obj in (cfg.model, getattr(cfg.model, "decoder", None)):
        for name in ("bins", "n_bins"):
            v = getattr(obj, name, None) if obj is not None else None
            if v:
                return int(v)
        v = getattr(obj, "vocab_size", None) if obj is not None else None
        if v:
            return int(v) - 3
    return 1024


def _truncate_metrics(path: Path, step: int) -> None:
    """Drop metrics lines after ``step`` (a resumed run rewrites them from there)."""
    if not path.exists():
        return
    keep = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            if json.loads(line).get("step", 0) <= step:
                keep.append(line)
        except json.JSONDecodeError:
            continue  # a line cut short by a crash
    atomic_write_text(path, "".join(k + "\n" for k in keep))


def read_metrics(run_dir) -> list[dict]:
    """The records of RUN/metrics.jsonl."""
    p = Path(run_dir) / "metrics.jsonl"
    out = []
    if p.exists():
        for line in p.read_text(encoding="utf-8").splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return out


def plot_metrics(run_dir, out_png=None) -> Path:
    """Training and validation loss against step, from RUN/metrics.jsonl, as a PNG (needs
    matplotlib). Returns the PNG's path (default RUN/loss.png)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .io_util import atomic_write_bytes

    recs = read_metrics(run_dir)
    if not recs:
        raise CheckpointError(Path(run_dir) / "metrics.jsonl", "no metrics to plot")
    out = Path(out_png) if out_png else Path(run_dir) / "loss.png"
    val = [r for r in recs if r.get("val_loss") is not None]
    slots = next((r for r in reversed(val) if r.get("val_slot_loss")), None)
    fig, axes = plt.subplots(1, 2 if slots else 1, figsize=(11.0 if slots else 6.4, 4.0), dpi=100, squeeze=False)
    ax = axes[0, 0]
    ax.plot([r["step"] for r in recs], [r["loss"] for r in recs], lw=1, alpha=0.7, label="train loss")
    if val:
        ax.plot([r["step"] for r in val], [r["val_loss"] for r in val], "o-", ms=3, label="val loss")
    shuf = [r for r in val if r.get("val_loss_shuffled") is not None]
    if shuf:
        ax.plot([r["step"] for r in shuf], [r["val_loss_shuffled"] for r in shuf], "s--", ms=3, color="tab:purple",
                label="val loss, another mesh's condition")
    base = next((r["baseline_loss"] for r in val if r.get("baseline_loss") is not None), None)
    if base is not None:
        ax.axhline(base, color="tab:red", lw=1, ls="--", label="geometry-free baseline")
    vert = [r for r in val if r.get("val_loss_vertex") is not None]
    if vert:  # the same two, each softmax renormalised over the mesh's vertex coordinates
        ax.plot([r["step"] for r in vert], [r["val_loss_vertex"] for r in vert], "^-", ms=3, color="tab:green",
                label="val loss, vertex-constrained")
        vbase = next((r["baseline_loss_vertex"] for r in vert if r.get("baseline_loss_vertex") is not None), None)
        if vbase is not None:
            ax.axhline(vbase, color="tab:green", lw=1, ls="--", label="baseline, vertex-constrained")
    try:  # the chance level: a uniform guess over the run's vocabulary
        vocab = json.loads((Path(run_dir) / "config.json").read_text())["model"]["bins"] + 3
        ax.axhline(math.log(vocab), color="grey", lw=0.8, ls=":", label=f"uniform over {vocab} tokens")
    except (OSError, KeyError, ValueError):
        pass
    ax.set_xlabel("step")
    ax.set_ylabel("next-token cross-entropy (nats)")
    ax.set_title(f"{Path(run_dir).name}: pretraining loss")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if slots:  # per slot at the last validation, the model beside the baseline
        ax2 = axes[0, 1]
        names = list(slots["val_slot_loss"])
        x = np.arange(len(names))
        ax2.bar(x - 0.2, [slots["val_slot_loss"][n] for n in names], 0.4, label=f"model, step {slots['step']}")
        bl = slots.get("baseline_slot_loss") or {}
        ax2.bar(x + 0.2, [bl.get(n, np.nan) for n in names], 0.4, label="geometry-free baseline", color="tab:red")
        ax2.set_xticks(x, names)
        ax2.set_ylabel("val loss per slot (nats)")
        ax2.set_title("per slot: the segment's yzx coordinates, then EOS")
        ax2.grid(alpha=0.3, axis="y")
        ax2.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(out, buf.getvalue())
    return out
