"""``seamcraft dpo``: post-train a pretrained checkpoint on preference pairs (paper section 3.4).

The policy starts as the pretrained model; the reference is that model frozen. Their summed
sequence log-probs of each pair's chosen and rejected seams (:func:`seamcrafter.model.sequence_logprobs`),
under the point clouds the candidates were sampled with (the pair's mesh and cloud seed:
:func:`seamcrafter.sample.condition_clouds`), go into :class:`seamcrafter.dpo_loss.DPOLoss`.
The reference's log-probs are computed once, before the first step, and kept in
RUN/reference_logps.json (a rerun that resumes reads them back). The model runs without dropout
in both roles, so at step 0 the policy's log-probs equal the reference's.

Everything else is pretrain's machinery (seamcrafter.train): the run folder, safetensors
checkpoints that hold their config (an ordinary checkpoint: ``sample``, ``predict --checkpoint``
and ``bench model:RUN`` take it), exact ``--resume``, DDP under torchrun, bf16 autocast on CUDA,
metrics.jsonl. Logged every ``dpo.log_interval`` steps: loss, rewards of the chosen and the
rejected (beta * log-ratio to the reference), reward accuracy (the share of pairs whose chosen
reward is higher), margin (their mean difference), and kl_ref, the mean of log ref(S) - log
pi(S) over the pairs' sequences -- sampled from the reference, so an estimate of KL(ref || pi)
per sequence.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import time
from pathlib import Path

import numpy as np
import torch

from .config import RunConfig
from .errors import SeamcraftError
from .io_util import atomic_write_text


class DPOError(SeamcraftError):
    """The pairs or the checkpoint can't be used for DPO."""


class PairData:
    """The pairs of a pairs file with their conditions: item i is {geometry (N_g, 6), topology
    (N_t, 6), chosen (T1,), rejected (T2,)} -- both sequences under the same point clouds, those
    the candidates were sampled with (rebuilt from PAIRS/meshes.parquet and the cloud seed)."""

    def __init__(self, pairs_path, data_cfg, max_len: int):
        from .preferences import read_pairs
        from .sample import read_sample_meshes

        self.path = Path(pairs_path)
        self.rows = read_pairs(self.path)
        if not self.rows:
            raise DPOError(self.path, "holds no pairs (no candidate won under its rule: sample more, or another rule)")
        meshes_path = self.path.parent / "meshes.parquet"
        if not meshes_path.is_file():
            raise DPOError(meshes_path, "no such file (the pairs folder of seamcraft prefpairs holds it)")
        self.meshes = read_sample_meshes(meshes_path)
        missing = sorted({r["mesh_id"] for r in self.rows} - set(self.meshes))
        if missing:
            raise DPOError(meshes_path, f"has no mesh {missing[0]!r} that the pairs name")
        longest = max(max(len(r["chosen_tokens"]), len(r["rejected_tokens"])) for r in self.rows)
        if longest > max_len:
            raise DPOError(self.path, f"a pair holds a sequence of {longest} tokens, longer than the model's {max_len}")
        self.data_cfg = data_cfg
        self._clouds: dict = {}

    def __len__(self) -> int:
        return len(self.rows)

    def fingerprint(self) -> str:
        """SHA-256 (16 hex digits) of the pairs' token sequences, meshes and seeds."""
        h = hashlib.sha256()
        for r in self.rows:
            h.update(json.dumps([r["mesh_id"], r["cloud_seed"], r["chosen_tokens"], r["rejected_tokens"]]).encode())
        return h.hexdigest()[:16]

    def clouds(self, mesh_id: str, seed: int):
        from .sample import condition_clouds

        key = (mesh_id, int(seed))
        if key not in self._clouds:
            Vn, F = self.meshes[mesh_id]
            self._clouds[key] = condition_clouds(Vn, F, self.data_cfg, seed)
        return self._clouds[key]

    def item(self, i: int) -> dict:
        r = self.rows[i]
        geo, topo = self.clouds(r["mesh_id"], r["cloud_seed"])
        return {"geometry": geo, "topology": topo, "chosen": torch.as_tensor(r["chosen_tokens"], dtype=torch.long),
                "rejected": torch.as_tensor(r["rejected_tokens"], dtype=torch.long)}


def collate_pairs(items: list[dict], pad: int) -> dict:
    """A batch of B pairs as 2B sequences: tokens (2B, T) the chosen ones first, then the
    rejected, PAD on the right; geometry/topology (2B, N, 6), each pair's twice."""
    seqs = [it["chosen"] for it in items] + [it["rejected"] for it in items]
    T = max(len(s) for s in seqs)
    tokens = torch.full((len(seqs), T), pad, dtype=torch.long)
    for b, s in enumerate(seqs):
        tokens[b, : len(s)] = s
    geo = torch.stack([it["geometry"] for it in items])
    topo = torch.stack([it["topology"] for it in items])
    return {"tokens": tokens, "geometry": torch.cat([geo, geo]), "topology": torch.cat([topo, topo])}


def pair_logps(model, batch: dict, pad: int, device, dtype: str) -> tuple[torch.Tensor, torch.Tensor]:
    """(chosen (B,), rejected (B,)) summed sequence log-probs of a :func:`collate_pairs` batch."""
    from .model import sequence_logprobs
    from .train import _to, autocast_for

    b = _to(batch, device)
    with autocast_for(device, dtype):
        logits = model(b["tokens"], b["geometry"], b["topology"])
    logp = sequence_logprobs(logits.float(), b["tokens"], pad)
    n = logp.size(0) // 2
    return logp[:n], logp[n:]


@torch.no_grad()
def reference_logps(model, data: PairData, pad: int, device, dtype: str, batch_pairs: int) -> dict:
    """{"chosen": [...], "rejected": [...]} the reference's summed log-probs of every pair."""
    model.eval()
    chosen, rejected = [], []
    for start in range(0, len(data), batch_pairs):
        batch = collate_pairs([data.item(i) for i in range(start, min(start + batch_pairs, len(data)))], pad)
        c, r = pair_logps(model, batch, pad, device, dtype)
        chosen += c.double().cpu().tolist()
        rejected += r.double().cpu().tolist()
    return {"chosen": chosen, "rejected": rejected}


def dpo_train(checkpoint, pairs_path, run_dir, cfg: RunConfig | None = None, resume: bool = False,
              until_step: int | None = None, reporter=None) -> dict:
    """DPO from ``checkpoint`` (a pretrain run or checkpoint folder) on ``pairs_path`` into
    ``run_dir``; returns a summary. ``cfg``: its [dpo] and [train] sections set the run (the
    model and data sections always come from the checkpoint); None: the checkpoint's train
    section and DPO's defaults. ``until_step`` / ``reporter`` as :func:`seamcrafter.train.train`."""
    from .train import setup_distributed, torch_threads

    owns_group = not torch.distributed.is_initialized()
    saved = _base_config(checkpoint)
    device_pref = (cfg.train if cfg is not None else saved.train).device
    dist = setup_distributed(device_pref)
    try:
        threads = (cfg or saved).train.threads
        with torch_threads(threads if dist.device.type == "cpu" else 0):
            return _dpo(checkpoint, pairs_path, Path(run_dir), cfg, saved, dist, resume, until_step, reporter)
    finally:
        if dist.active and owns_group and torch.distributed.is_initialized():
            torch.distributed.destroy_process_group()


def _base_config(checkpoint) -> RunConfig:
    from .train import read_checkpoint_config, resolve_checkpoint

    return read_checkpoint_config(resolve_checkpoint(checkpoint))


def _dpo(checkpoint, pairs_path, run: Path, cfg, saved: RunConfig, dist, resume, until_step, reporter) -> dict:
    from safetensors.torch import load_model as st_load
    from torch.nn.parallel import DistributedDataParallel as DDP

    from .data import EpochBatches
    from .dpo_loss import DPOLoss
    from .model import SeamCrafter
    from .tokenizer import Vocab
    from .train import (
        _reduce_sum,
        _vocab_bins,
        all_rng_states,
        model_max_len,
        resolve_checkpoint,
        resume_point,
        save_checkpoint,
        set_rng_state,
    )

    report = reporter if (reporter is not None and dist.main) else (lambda rec: None)
    ckpt = resolve_checkpoint(checkpoint)
    # the model and data are the checkpoint's; the run's [train] (device, dtype, threads, seed)
    # and [dpo] from the config given
    cfg = RunConfig(model=saved.model, data=saved.data, train=(cfg or saved).train, dpo=(cfg or saved).dpo)
    d, t = cfg.dpo, cfg.train
    resume_from = resume_point(run, resume, dist)
    state = None
    if resume_from is not None:
        state = json.loads((resume_from / "state.json").read_text(encoding="utf-8"))
        info = state.get("dpo") or {}
        if info.get("reference") != str(ckpt.resolve()):
            raise DPOError(run, f"was post-trained from {info.get('reference')}, not {ckpt.resolve()}: resume with the same --checkpoint")
    stop = d.max_steps if until_step is None else min(until_step, d.max_steps)

    vocab = Vocab(bins=_vocab_bins(cfg))
    data = PairData(pairs_path, cfg.data, model_max_len(cfg.model))
    pairs_sha = data.fingerprint()
    if state is not None and (state.get("dpo") or {}).get("pairs_sha") != pairs_sha:
        raise DPOError(pairs_path, "is not the pairs file this run was post-trained on: resume with the same --pairs")

    model = SeamCrafter(cfg.model).to(dist.device)
    st_load(model, str(ckpt / "model.safetensors"), device=str(dist.device))
    ref_path = run / "reference_logps.json"
    ref = None
    if ref_path.is_file():
        got = json.loads(ref_path.read_text(encoding="utf-8"))
        if got.get("pairs_sha") == pairs_sha and got.get("reference") == str(ckpt.resolve()):
            ref = got
    if ref is None:  # the frozen reference: the pretrained weights, once, before any step
        report({"event": f"reference log-probs of {len(data)} pairs"})
        ref = {"pairs_sha": pairs_sha, "reference": str(ckpt.resolve()),
               **reference_logps(model, data, vocab.pad, dist.device, t.dtype, d.batch_pairs)}
        if dist.main:
            run.mkdir(parents=True, exist_ok=True)
            atomic_write_text(ref_path, json.dumps(ref) + "\n")
    ref_chosen = torch.tensor(ref["chosen"], dtype=torch.float64)
    ref_rejected = torch.tensor(ref["rejected"], dtype=torch.float64)

    optimizer = torch.optim.AdamW(model.param_groups(d.weight_decay), lr=d.lr, betas=(t.beta1, t.beta2))
    step, batches = 0, 0
    if state is not None:
        st_load(model, str(resume_from / "model.safetensors"), device=str(dist.device))
        optimizer.load_state_dict(torch.load(resume_from / "optimizer.pt", map_location=dist.device, weights_only=True))
        step, batches = int(state["step"]), int(state["batches"])
        rngs = state["rng"]
        set_rng_state(rngs[dist.rank] if dist.rank < len(rngs) else rngs[0], dist.device)
    else:
        torch.manual_seed(t.seed + dist.rank)
    raw_model = model
    raw_model.eval()  # no dropout: the policy starts exactly at the reference
    if dist.active:
        model = DDP(model, device_ids=[dist.device.index] if dist.device.type == "cuda" else None)
    if dist.main:
        run.mkdir(parents=True, exist_ok=True)
        atomic_write_text(run / "config.json", cfg.to_json())
        _truncate(run / "metrics.jsonl", step)
    order = EpochBatches(len(data), d.batch_pairs, seed=t.seed, rank=dist.rank, world=dist.world, start=batches)
    stream = iter(order)
    loss_fn = DPOLoss(d.beta)
    report({"event": "start", "step": step, "stop": stop, "max_steps": d.max_steps, "pairs": len(data),
            "reference": str(ckpt), "world": dist.world, "device": str(dist.device), "beta": d.beta})
    window, window_t0 = [], time.perf_counter()
    last = resume_from  # (a finished run resumed: nothing to do, its last checkpoint stands)
    while step < stop:
        lr = d.lr * min(1.0, (step + 1) / d.warmup_steps) if d.warmup_steps else d.lr
        for g in optimizer.param_groups:
            g["lr"] = lr
        stats = np.zeros(6)  # loss, reward chosen, reward rejected, accuracy, margin, kl
        for micro in range(d.grad_accum):
            keys = next(stream)
            idx = [int(i) for _, i in keys]
            batches += 1
            sync = micro == d.grad_accum - 1
            ctx = model.no_sync() if (dist.active and not sync) else contextlib.nullcontext()
            with ctx:
                c, r = pair_logps(model, collate_pairs([data.item(i) for i in idx], vocab.pad), vocab.pad,
                                  dist.device, t.dtype)
                rc, rr = ref_chosen[idx].to(c), ref_rejected[idx].to(r)
                losses, cr, rj = loss_fn(c, r, rc, rr)
                (losses.mean() / d.grad_accum).backward()
            kl = 0.5 * float(((rc - c.detach()) + (rr - r.detach())).mean())
            stats += np.array([float(losses.detach().mean()), float(cr.mean()), float(rj.mean()),
                               float((cr > rj).float().mean()), float((cr - rj).mean()), kl]) / d.grad_accum
        if d.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(model.parameters(), d.grad_clip)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        step += 1
        window.append(stats)
        if step % d.log_interval == 0 or step == stop:
            elapsed = time.perf_counter() - window_t0
            mean = np.asarray(_reduce_sum(dist, list(np.mean(window, axis=0)))) / dist.world
            rec = {"step": step, "lr": lr, "loss": mean[0], "rewards_chosen": mean[1], "rewards_rejected": mean[2],
                   "reward_accuracy": mean[3], "margin": mean[4], "kl_ref": mean[5],
                   "pairs_per_s": len(window) * d.batch_pairs * d.grad_accum * dist.world / max(elapsed, 1e-9),
                   "time": time.time()}
            if dist.main:
                with open(run / "metrics.jsonl", "a", encoding="utf-8") as fh:
                    fh.write(json.dumps(rec) + "\n")
            report(rec)
            window, window_t0 = [], time.perf_counter()
        if step % d.ckpt_interval == 0 or step == stop:
            rngs = all_rng_states(dist)
            if dist.main:
                st = {"step": step, "batches": batches, "world": dist.world, "rng": rngs, "time": time.time(),
                      "dpo": {"reference": str(ckpt.resolve()), "pairs": str(Path(pairs_path).resolve()),
                              "pairs_sha": pairs_sha}}
                last = save_checkpoint(run, step, raw_model, optimizer, cfg, st, keep=d.keep_checkpoints)
                report({"event": "checkpoint", "step": step, "path": str(last)})
            if dist.active:
                torch.distributed.barrier()
    return {"step": step, "max_steps": d.max_steps, "checkpoint": str(last) if last else None, "pairs": len(data),
            "world": dist.world}


def _truncate(path: Path, step: int) -> None:
    """Drop metrics lines past ``step`` (a resumed run logs them again)."""
    from .train import _truncate_metrics

    _truncate_metrics(path, step)
