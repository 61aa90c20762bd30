"""What SeamCrafter costs: parameters, FLOPs per token, activation memory, CPU throughput.

    .venv/bin/python benchmarks/model_cost.py                      # everything, prints a report
    .venv/bin/python benchmarks/model_cost.py --skip-timing        # analytic part only (seconds)
    .venv/bin/python benchmarks/model_cost.py --timing tiny small --repeats 5 --json out.json

Analytic part (paper config, and the others for comparison), checked against measurements:

* parameters: the model built on the meta device (no memory) and counted.
* forward FLOPs per sequence of T tokens (2 FLOPs per multiply-add; T_l = ceil(T / prod k) is
  the length at hourglass level l, S = 2 l condition tokens, d = width, N = points per branch):
      decoder block at level l:   2 T_l 12 d^2  +  2 T_l^2 d          (causal attention: half of 4 T_l^2 d)
      + cross-attention:          2 T_l 2 d^2  +  2 S 2 d^2 (condition K/V)  +  4 T_l S d
      shortening / linear upsampling by k:  2 T_{l+1} k d^2 each;  head: 2 T V d
      encoder branch:  2 N (3 + 6 F + 3) d (point embedding)  +  2 N 2 d^2 (K/V of all points)
                       + 2 l 10 d^2 + 4 l N d (cross block)  +  n_layers (2 l 12 d^2 + 4 l^2 d)
  training = 3 x forward for the trained parts (backward ~ 2 x forward) + 1 x forward for a frozen
  geometry encoder (it runs under no_grad). Cross-checked against torch's FlopCounterMode on the
  meta device, which counts causal attention at the full 4 T^2 d: adding the masked half back must
  reproduce its number.
* activations kept for backward, bf16, fused (flash) attention, no dropout, no recomputation,
  per token per decoder block: LN input 2d + qkv input 2d + q,k,v 6d + attention output 2d +
  out-proj input 2d + LN input 2d + fc input 2d + GELU input 8d + proj input 8d = 34 d bytes
  (Korthikanti et al. 2022 without dropout masks); a cross-attention adds 10 d bytes per token and
  6 S d bytes per sequence (LN'd condition, K, V); shortening keeps its input (2 d per token);
  the loss keeps only its fp32 log-softmax (4 V bytes per token; the head saves its input). Encoder: 34 d per latent
  per block plus 10 N d bytes (embedding, LN'd points, K, V, and the 2 (6F+6) bytes Fourier input).
  Cross-checked on CPU in fp32 (4 bytes per element instead of 2) by counting the unique tensors
  autograd actually saves (torch.autograd.graph.saved_tensors_hooks).

Timing part (this machine's CPU): median over --repeats runs of a full training step (forward,
loss, backward, AdamW step) and of KV-cached generation of full-length sequences (302 tokens for
tiny, 602 for small; k = 1 and k = 5 candidates at once), for tiny and small.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
import tomllib
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from seamcrafter.model import ModelConfig, SeamCrafter, loss

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def load(name: str) -> tuple[ModelConfig, dict]:
    with open(CONFIGS / f"{name}.toml", "rb") as fh:
        d = tomllib.load(fh)
    return ModelConfig.from_dict(d["model"]), d.get("data", {})


def level_lengths(T: int, shorten: list[int]) -> list[int]:
    out = [T]
    for k in shorten:
        out.append(-(-out[-1] // k))
    return out


def stacks(cfg: ModelConfig):
    """(level, depth) of every decoder stack, pre stacks, middle, post stacks."""
    L = len(cfg.decoder.shorten)
    levels = list(range(L)) + [L] + list(reversed(range(L)))
    return list(zip(levels, cfg.decoder.depths))


def n_cross(depth: int, every: int) -> int:
    return -(-depth // every)


def forward_flops(cfg: ModelConfig, T: int, n_points: int) -> dict:
    """Forward FLOPs for one sequence of T tokens (formula in the module docstring)."""
    dec, enc = cfg.decoder, cfg.encoder
    d, V, S = dec.d_model, cfg.vocab_size, 2 * enc.n_latents
    Ts = level_lengths(T, dec.shorten)
    f_dec = 0
    for lvl, depth in stacks(cfg):
        t = Ts[lvl]
        f_dec += depth * (2 * t * 12 * d * d + 2 * t * t * d)
        f_dec += n_cross(depth, dec.cross_every) * (2 * t * 2 * d * d + 2 * S * 2 * d * d + 4 * t * S * d)
    for i, k in enumerate(dec.shorten):
        f_dec += 2 * Ts[i + 1] * k * d * d * (2 if dec.upsample == "linear" else 1)
    f_dec += 2 * T * V * d
    de, l, N = enc.d_model, enc.n_latents, n_points
    f_enc = 2 * N * (3 * (1 + 2 * enc.n_freqs) + enc.in_features - 3) * de
    f_enc += 2 * N * 2 * de * de + 2 * l * 10 * de * de + 4 * l * N * de
    f_enc += enc.n_layers * (2 * l * 12 * de * de + 4 * l * l * de)
    return {"decoder": f_dec, "encoder_per_branch": f_enc}


def train_flops(cfg: ModelConfig, T: int, n_points: int) -> float:
    f = forward_flops(cfg, T, n_points)
    geo = 1 if cfg.freeze_geometry_encoder else 3
    return 3 * f["decoder"] + 3 * f["encoder_per_branch"] + geo * f["encoder_per_branch"]


def activation_bytes(cfg: ModelConfig, T: int, n_points: int, bytes_per: int = 2) -> dict:
    """Activations saved for backward, one sequence (formula in the module docstring).

    bytes_per = 2 for bf16; 4 gives the fp32 figure the CPU cross-check measures."""
    dec, enc = cfg.decoder, cfg.encoder
    d, V, S = dec.d_model, cfg.vocab_size, 2 * enc.n_latents
    Ts = level_lengths(T, dec.shorten)
    u = bytes_per / 2  # the per-element counts below are for 2-byte elements
    a_dec = 0.0
    for lvl, depth in stacks(cfg):
        t = Ts[lvl]
        a_dec += depth * 34 * d * t * u
        a_dec += n_cross(depth, dec.cross_every) * (10 * d * t + 6 * S * d) * u
    for i in range(len(dec.shorten)):
        a_dec += 2 * d * Ts[i] * u + 2 * d * Ts[i + 1] * u  # shortening input, upsampling input
    a_dec += T * V * 4  # the loss's fp32 log-softmax (cross_entropy saves nothing else)
    de, l, N = enc.d_model, enc.n_latents, n_points
    fourier = 3 * (1 + 2 * enc.n_freqs) + enc.in_features - 3
    a_enc = (enc.n_layers + 1) * 34 * de * l * u + (8 * de + 2 * fourier) * N * u
    trained_encoders = 1 if cfg.freeze_geometry_encoder else 2
    return {"decoder": a_dec, "encoder_per_branch": a_enc, "total": a_dec + trained_encoders * a_enc}


def measured_saved_bytes(cfg: ModelConfig, T: int, n_points: int) -> int:
    """Unique bytes autograd saves in one fp32 forward on CPU (batch 1)."""
    torch.manual_seed(0)
    m = SeamCrafter(cfg).train()
    tokens = torch.randint(0, cfg.bins, (1, T))
    tokens[:, 0] = cfg.bos
    g = torch.rand(1, n_points, 6) * 2 - 1
    t = torch.rand(1, n_points, 6) * 2 - 1
    params = {p.untyped_storage().data_ptr() for p in m.parameters()}
    seen: dict[int, int] = {}

    def pack(x):
        if isinstance(x, torch.Tensor) and x.device.type != "meta":
            ptr = x.untyped_storage().data_ptr()
            if ptr not in params:
                seen[ptr] = max(seen.get(ptr, 0), x.untyped_storage().nbytes())
        return x

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda x: x):
        loss(m(tokens, g, t), tokens, cfg.pad)
    return sum(seen.values())


def flop_counter_check(cfg: ModelConfig, T: int, n_points: int) -> int:
    """torch's own count of one forward, on the meta device."""
    from torch.utils.flop_counter import FlopCounterMode

    with torch.device("meta"):
        m = SeamCrafter(cfg)
        tokens = torch.zeros(1, T, dtype=torch.long)
        g = torch.zeros(1, n_points, 6)
        t = torch.zeros(1, n_points, 6)
    with FlopCounterMode(display=False) as fc, torch.no_grad():
        m(tokens, g, t)
    return fc.get_total_flops()


# ----------------------------------------------------------------------------------------------
# timing on this CPU
# ----------------------------------------------------------------------------------------------


def time_train_step(cfg, batch, T, n_points, repeats) -> list[float]:
    torch.manual_seed(0)
    m = SeamCrafter(cfg).train()
    opt = torch.optim.AdamW(m.param_groups(0.1), lr=1e-4)
    tokens = torch.randint(0, cfg.bins, (batch, T))
    tokens[:, 0] = cfg.bos
    g = torch.rand(batch, n_points, 6) * 2 - 1
    t = torch.rand(batch, n_points, 6) * 2 - 1
    times = []
    for i in range(repeats + 1):  # the first run warms up allocators and kernels
        t0 = time.perf_counter()
        out = loss(m(tokens, g, t), tokens, cfg.pad)
        opt.zero_grad(set_to_none=True)
        out.backward()
        opt.step()
        if i:
            times.append(time.perf_counter() - t0)
    return times


def time_generation(cfg, n_samples, max_tokens, n_points, repeats) -> list[tuple[float, int, float]]:
    """(seconds, tokens generated, seconds spent encoding) per run."""
    torch.manual_seed(0)
    m = SeamCrafter(cfg).eval()
    g = torch.rand(1, n_points, 6) * 2 - 1
    t = torch.rand(1, n_points, 6) * 2 - 1
    out = []
    for i in range(repeats + 1):
        t0 = time.perf_counter()
        with torch.no_grad():
            m.encode(g, t)
        t_enc = time.perf_counter() - t0
        t0 = time.perf_counter()
        # min_segments = the cap: no early EOS. An untrained model still stops after ~25-30
        # segments, where its uniformly drawn first endpoints reach the top of the (y, z, x)
        # range and the grammar forces EOS; time_cached_decode covers the full length.
        seqs = m.generate(g, t, max_tokens=max_tokens, num_samples=n_samples,
                          min_segments=(max_tokens - 2) // 6, generator=torch.Generator().manual_seed(i))
        if i:
            out.append((time.perf_counter() - t0, sum(len(s) - 1 for s in seqs), t_enc))
    return out


def time_cached_decode(cfg, n_samples, max_tokens, repeats) -> list[float]:
    """Seconds to feed a full max_tokens-long sequence through the KV-cached step() (teacher
    forcing, n_samples rows): the per-token cost of generation at full length, minus sampling."""
    torch.manual_seed(0)
    m = SeamCrafter(cfg).eval()
    cond = torch.randn(n_samples, 2 * cfg.encoder.n_latents, cfg.decoder.d_model)
    tokens = torch.randint(0, cfg.bins, (n_samples, max_tokens))
    tokens[:, 0] = cfg.bos
    out = []
    for i in range(repeats + 1):
        t0 = time.perf_counter()
        with torch.no_grad():
            state = m.decoder.init_state(cond, max_tokens)
            for t in range(max_tokens - 1):
                m.decoder.step(tokens[:, t], state)
        if i:
            out.append(time.perf_counter() - t0)
    return out


def fmt_bytes(b: float) -> str:
    return f"{b / 2**30:.2f} GiB" if b >= 2**30 else f"{b / 2**20:.1f} MiB"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--timing", nargs="*", default=["tiny", "small"], help="configs to time on this CPU")
    ap.add_argument("--skip-timing", action="store_true")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--paper-T", type=int, nargs="*", default=[1024, 4096, 8192],
                    help="sequence lengths for the paper-config figures")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    report: dict = {"threads": torch.get_num_threads(), "load_avg": os.getloadavg()}

    # --- analytic: paper config --------------------------------------------------------------------
    paper, _ = load("paper")
    n_pts = 30720
    with torch.device("meta"):
        pm = SeamCrafter(paper)
    n_params = pm.num_params()
    n_train = pm.num_params(trainable_only=True)
    enc_params = sum(p.numel() for p in pm.geometry_encoder.parameters())
    print(f"paper config: {n_params:,} parameters ({n_params / 1e6:.1f} M); trainable {n_train:,} "
          f"(geometry encoder frozen: {enc_params / 1e6:.1f} M per branch); decoder "
          f"{sum(p.numel() for p in pm.decoder.parameters()) / 1e6:.1f} M")
    report["paper"] = {"params": n_params, "trainable": n_train, "encoder_per_branch": enc_params,
                       "decoder": sum(p.numel() for p in pm.decoder.parameters()), "per_T": {}}
    fc = flop_counter_check(paper, 4096, n_pts)
    ana = forward_flops(paper, 4096, n_pts)
    ana_total = ana["decoder"] + 2 * ana["encoder_per_branch"]
    masked = sum(depth * 2 * t * t * paper.decoder.d_model for (lvl, depth), t in
                 ((s, level_lengths(4096, paper.decoder.shorten)[s[0]]) for s in stacks(paper)))
    print(f"  forward FLOPs at T=4096: analytic {ana_total / 1e12:.3f} T; torch FlopCounterMode "
          f"{fc / 1e12:.3f} T = analytic + masked causal half {(ana_total + masked) / 1e12:.3f} T")
    report["paper"]["flop_counter_T4096"] = fc
    report["paper"]["analytic_forward_T4096"] = ana_total
    print(f"  {'T':>6} {'dec fwd GFLOP/tok':>18} {'enc fwd GFLOP/seq':>18} {'train GFLOP/tok':>16} "
          f"{'activations/seq (bf16)':>24}")
    for T in args.paper_T:
        f = forward_flops(paper, T, n_pts)
        a = activation_bytes(paper, T, n_pts)
        tr = train_flops(paper, T, n_pts)
        print(f"  {T:>6} {f['decoder'] / T / 1e9:>18.2f} {f['encoder_per_branch'] / 1e9:>18.0f} "
              f"{tr / T / 1e9:>16.2f} {fmt_bytes(a['total']):>24}  (decoder {fmt_bytes(a['decoder'])}, "
              f"encoder {fmt_bytes(a['encoder_per_branch'])} per trained branch)")
        report["paper"]["per_T"][T] = {"decoder_fwd_flops_per_token": f["decoder"] / T,
                                       "encoder_fwd_flops_per_branch": f["encoder_per_branch"],
                                       "train_flops_per_token": tr / T, "activation_bytes": a}

    # --- formula vs measurement on CPU (fp32) ---------------------------------------------------
    tiny, tiny_data = load("tiny")
    for T in (256, 1000):
        npts = tiny_data.get("geometry_points", 512)
        want = activation_bytes(tiny, T, npts, bytes_per=4)["decoder"] + 2 * activation_bytes(
            tiny, T, npts, bytes_per=4)["encoder_per_branch"]
        got = measured_saved_bytes(tiny, T, npts)
        print(f"  activation formula check (tiny, fp32, T={T}): formula {fmt_bytes(want)}, "
              f"autograd saved {fmt_bytes(got)} ({got / want:.2f}x)")
        report.setdefault("activation_check", []).append({"T": T, "formula": want, "measured": got})

    # --- timing -------------------------------------------------------------------------------------
    if not args.skip_timing:
        report["timing"] = {}
        for name in args.timing:
            cfg, data = load(name)
            npts = data.get("geometry_points", 512 if name == "tiny" else 2048)
            B, T = (4, 256) if name == "tiny" else (8, 1024)
            with torch.device("meta"):
                n = SeamCrafter(cfg).num_params()
            ts = time_train_step(cfg, B, T, npts, args.repeats)
            med = statistics.median(ts)
            gens = {}
            for k in (1, 5):
                runs = time_generation(cfg, k, 302 if name == "tiny" else 602, npts, args.repeats)
                secs = statistics.median(r[0] for r in runs)
                toks = statistics.median(r[1] for r in runs)
                full = 302 if name == "tiny" else 602
                dec = statistics.median(time_cached_decode(cfg, k, full, args.repeats))
                gens[k] = {"seconds": secs, "tokens": toks, "tokens_per_s": toks / secs,
                           "encode_s": statistics.median(r[2] for r in runs),
                           "full_length": full, "full_length_decode_s": dec,
                           "full_length_tokens_per_s": k * (full - 1) / dec}
            print(f"{name}: {n / 1e6:.2f} M params, {npts} points/branch; train step batch {B} x {T} "
                  f"tokens: {med:.3f} s median ({B * T / med:,.0f} tokens/s; runs "
                  f"{', '.join(f'{x:.3f}' for x in ts)}); generation "
                  + "; ".join(f"k={k}: {g['tokens_per_s']:.0f} tokens/s ({g['tokens']:.0f} tokens in "
                              f"{g['seconds']:.2f} s, encode {g['encode_s'] * 1e3:.0f} ms; cached decode of "
                              f"{k} x {g['full_length']} tokens {g['full_length_tokens_per_s']:.0f} tokens/s)"
                              for k, g in gens.items()))
            report["timing"][name] = {"params": n, "points": npts, "batch": B, "T": T,
                                      "train_step_s": med, "train_runs_s": ts,
                                      "train_tokens_per_s": B * T / med, "generation": gens}
    print(f"(torch threads {report['threads']}, load average {report['load_avg'][0]:.1f})")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2, default=str))


if __name__ == "__main__":
    main()
