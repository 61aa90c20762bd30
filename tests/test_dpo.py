"""Preference learning: the DPO loss on hand-computed numbers, the pair rules on hand-made
scores, ``seamcraft prefpairs`` and ``seamcraft dpo`` end to end on a tiny checkpoint, and a
learning test that DPO moves the policy towards the chosen seams *of each mesh* (impossible for
a model that ignores its condition)."""

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from seamcrafter.dpo_loss import DPOLoss
from seamcrafter.preferences import can_be_chosen, pairs_for_mesh, wins

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("SEAMCRAFT_CORPUS", ROOT.parent / "shared" / "corpus"))
TINY = ROOT / "configs" / "tiny.toml"
MESHES = ["quaternius_showcase__crystal2", "quaternius_showcase__rock", "godot_4_3d_third_person_controller__grenade"]
FAST = ["data.geometry_points=128", "data.topology_points=128", "train.batch_size=2", "train.log_interval=1",
        "train.warmup_steps=1", "train.eval_batches=1"]
needs_corpus = pytest.mark.skipif(not CORPUS.is_dir(), reason="corpus not available")


# ----------------------------------------------------------------------------------------------
# the loss
# ----------------------------------------------------------------------------------------------


def test_dpo_loss_on_hand_computed_log_probs():
    loss = DPOLoss(beta=0.5)
    pc, pr = torch.tensor([-1.0, -3.0]), torch.tensor([-2.0, -3.0])
    rc, rr = torch.tensor([-1.5, -3.0]), torch.tensor([-1.5, -3.0])
    losses, chosen, rejected = loss(pc, pr, rc, rr)
    # pair 0: log-ratios +0.5 (chosen) and -0.5 (rejected): -log sigmoid(0.5 * 1.0) = log(1 + e^-0.5)
    assert float(losses[0]) == pytest.approx(math.log1p(math.exp(-0.5)), rel=1e-6)
    assert float(chosen[0]) == pytest.approx(0.25) and float(rejected[0]) == pytest.approx(-0.25)
    # pair 1: the policy is the reference: log 2, no reward either way
    assert float(losses[1]) == pytest.approx(math.log(2.0), rel=1e-6)
    assert float(chosen[1]) == 0 and float(rejected[1]) == 0


def test_dpo_loss_pulls_the_chosen_up_and_the_rejected_down():
    pc, pr = torch.tensor([-2.0], requires_grad=True), torch.tensor([-2.0], requires_grad=True)
    losses, _, _ = DPOLoss(beta=0.1)(pc, pr, torch.tensor([-2.0]), torch.tensor([-2.0]))
    losses.sum().backward()
    # d/dpc = -beta * sigmoid(-0) = -0.05; d/dpr = +0.05
    assert float(pc.grad) == pytest.approx(-0.05) and float(pr.grad) == pytest.approx(0.05)
    with pytest.raises(ValueError):
        DPOLoss(beta=0.0)


# ----------------------------------------------------------------------------------------------
# the rules
# ----------------------------------------------------------------------------------------------


def _s(d, n, texel=0.0, flips=0.0, overlap=0.0, ok=True):
    return {"ok": ok, "distortion": d, "islands": n, "texel_off_2x": texel, "flipped_fraction": flips,
            "overlap_fraction": overlap}


def test_the_joint_rule_wants_both_strictly_better_and_the_stretch_rule_no_more_stretch():
    a, b, c = _s(0.1, 3), _s(0.2, 4), _s(0.05, 5)
    assert wins(a, b, "joint") and not wins(b, a, "joint")
    assert not wins(a, c, "joint") and not wins(c, a, "joint")  # each better on one metric
    assert wins(c, a, "distortion") and wins(a, c, "fragments")
    assert not wins(a, _s(0.2, 3), "joint")  # equal islands: not strictly fewer
    stretchy = _s(0.1, 3, texel=0.3)
    assert wins(stretchy, _s(0.2, 4, texel=0.1), "joint")
    assert not wins(stretchy, _s(0.2, 4, texel=0.1), "joint+stretch")
    assert wins(stretchy, _s(0.2, 4, texel=0.3), "joint+stretch")  # no worse is enough
    with pytest.raises(ValueError):
        wins(a, b, "prettiness")


def test_a_flipping_overlapping_or_failed_candidate_is_never_chosen_and_loses_to_a_good_one():
    good, failed = _s(0.5, 9), {"ok": False, "error": "crashed"}
    for bad in (_s(0.01, 1, flips=0.01), _s(0.01, 1, overlap=0.02), failed, _s(float("nan"), 1)):
        assert not can_be_chosen(bad)
        assert not wins(bad, good, "joint")
    assert wins(good, failed, "joint") and wins(good, failed, "distortion")
    # the pairs of one mesh: every ordered (chosen, rejected) the rule allows
    assert pairs_for_mesh([_s(0.1, 3), _s(0.2, 4), _s(0.3, 5), failed], "joint") == [
        (0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]


# ----------------------------------------------------------------------------------------------
# the commands, end to end on a tiny checkpoint
# ----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tokens_dir(tmp_path_factory):
    from seamcrafter.curate import curate
    from seamcrafter.tokenizer import tokenize_curated

    tmp = tmp_path_factory.mktemp("dpo-tok")
    curate([CORPUS / f"{n}.obj" for n in MESHES], tmp / "curated")
    tokenize_curated(tmp / "curated", tmp / "tokens", val_fraction=0.35)
    return tmp / "tokens"


@pytest.fixture(scope="module")
def run_dir(tokens_dir, tmp_path_factory):
    from click.testing import CliRunner

    from seamcrafter.cli.main import main

    run = tmp_path_factory.mktemp("dpo-run") / "tiny"
    r = CliRunner().invoke(main, ["pretrain", "--config", str(TINY), "--data", str(tokens_dir), "-o", str(run),
                                  *FAST, "train.max_steps=20", "train.lr=3e-3", "--quiet"])
    assert r.exit_code == 0, r.output
    return run


@needs_corpus
def test_sample_prefpairs_dpo_chain_writes_pairs_that_obey_their_rule_and_an_ordinary_checkpoint(
        cli, run_dir, tokens_dir, tmp_path):
    from seamcrafter.preferences import RULES, read_pairs, wins

    cands = tmp_path / "cands"
    r = cli("sample", "--checkpoint", run_dir, "--data", tokens_dir, "--split", "train", "-k", "4", "-o", cands)
    assert r.exit_code == 0, r.output
    rec = json.loads((cands / "index.jsonl").read_text().splitlines()[0])
    assert rec["token_ids"][0] == 1024 and rec["token_ids"][-1] == 1025 and len(rec["token_ids"]) == rec["tokens"]
    assert rec["cloud_seed"] == 0 and (cands / "meshes.parquet").is_file()
    pairs = tmp_path / "pairs"
    r = cli("prefpairs", cands, "-o", pairs, "--rule", ",".join(RULES), "--json")
    assert r.exit_code == 0, r.output
    summary = json.loads(r.output.strip().splitlines()[-1])
    assert summary["candidates"] == 8 and summary["meshes"] == 2
    scores = {json.loads(x)["key"]: json.loads(x)["score"] for x in (pairs / "scores.jsonl").read_text().splitlines()}
    assert len(scores) == 8
    for rule in RULES:
        rows = read_pairs(pairs / f"{rule}.parquet")
        assert summary["rules"][rule]["pairs"] == len(rows)
        for row in rows:  # every pair is one its rule makes, from the scores on disk
            assert row["rule"] == rule and row["chosen"] != row["rejected"]
            assert wins(scores[row["chosen"]], scores[row["rejected"]], rule)
    # a rerun scores nothing again
    stamp = (pairs / "scores.jsonl").stat().st_mtime_ns
    again = cli("prefpairs", cands, "-o", pairs, "--rule", "distortion")
    assert again.exit_code == 0 and (pairs / "scores.jsonl").stat().st_mtime_ns == stamp
    rows = read_pairs(pairs / "distortion.parquet")
    if not rows:
        pytest.skip("no candidate of the tiny model beat another on distortion")
    run = tmp_path / "dpo"
    r = cli("dpo", "--checkpoint", run_dir, "--pairs", pairs / "distortion.parquet", "-o", run,
            "dpo.max_steps=3", "dpo.log_interval=1", "dpo.batch_pairs=2", "dpo.lr=1e-4", "--quiet")
    assert r.exit_code == 0, r.output
    assert f"{run / 'ckpt-3'}: step 3/3" in r.output
    metrics = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert [m["step"] for m in metrics] == [1, 2, 3]
    for key in ("loss", "rewards_chosen", "rewards_rejected", "reward_accuracy", "margin", "kl_ref"):
        assert all(math.isfinite(m[key]) for m in metrics)
    # at step 1 the policy is the reference: loss log 2, no rewards
    assert metrics[0]["loss"] == pytest.approx(math.log(2), abs=1e-4) and abs(metrics[0]["margin"]) < 1e-4
    # an ordinary checkpoint: sample takes it, and bench's model method beside the geometric one
    r = cli("sample", "--checkpoint", run, "--data", tokens_dir, "--split", "val", "-k", "1", "-o", tmp_path / "after")
    assert r.exit_code == 0, r.output
    meshes = [str(CORPUS / f"{n}.obj") for n in MESHES[1:]]
    r = cli("bench", *meshes, "--methods", f"geometric,model:{run}", "-o", tmp_path / "bench", "--limit-s", "120")
    assert r.exit_code == 0, r.output
    rows = json.loads((tmp_path / "bench" / "results.json").read_text())["rows"]
    assert {(x["method"], x["status"]) for x in rows} == {("geometric", "ok"), (f"model:{run}", "ok")}
    assert len(rows) == 4
    # resuming past the end is refused as pretrain refuses it; a wrong pairs file too
    r = cli("dpo", "--checkpoint", run_dir, "--pairs", pairs / "distortion.parquet", "-o", run, "dpo.max_steps=5",
            "dpo.batch_pairs=2", "--resume", "--quiet")
    assert r.exit_code == 0, r.output
    assert f"{run / 'ckpt-5'}: step 5/5" in r.output


@needs_corpus
def test_prefpairs_and_dpo_fail_in_one_line(cli, run_dir, tmp_path):
    r = cli("prefpairs", tmp_path / "nothing", "-o", tmp_path / "p")
    assert r.exit_code == 1 and r.output.startswith("error: ") and "index.jsonl" in r.output
    r = cli("prefpairs", tmp_path, "-o", tmp_path / "p", "--rule", "prettiness")
    assert r.exit_code == 2 and "prettiness" in r.output
    r = cli("dpo", "--checkpoint", run_dir, "--pairs", tmp_path / "none.parquet", "-o", tmp_path / "d")
    assert r.exit_code == 1 and "none.parquet" in r.output and "Traceback" not in r.output
    r = cli("dpo", "--checkpoint", run_dir, "--pairs", tmp_path / "none.parquet", "-o", tmp_path / "d", "dpo.bta=1")
    assert r.exit_code == 2 and "dpo.bta" in r.output


# ----------------------------------------------------------------------------------------------
# learning: DPO follows each mesh's preference
# ----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def hand_pairs(tokens_dir, tmp_path_factory):
    """Pairs made by hand on two training meshes X and Y: on X sequence A (X's artist tokens) is
    chosen over B (Y's), on Y B over A. Returns the pairs file."""
    from seamcrafter.preferences import write_pairs
    from seamcrafter.sample import write_sample_meshes
    from seamcrafter.tokenizer import iter_tokens

    rows = {r.id: r for r in iter_tokens(tokens_dir, split="train")}
    (x, rx), (y, ry) = sorted(rows.items())[:2]
    A, B = [int(t) for t in rx.tokens], [int(t) for t in ry.tokens]
    pairs_dir = tmp_path_factory.mktemp("hand-pairs")
    write_sample_meshes(pairs_dir / "meshes.parquet", [
        {"mesh_key": k, "id": k, "mesh": r.source, "vertices": np.asarray(r.V).reshape(-1).tolist(),
         "faces": np.asarray(r.F).reshape(-1).tolist()} for k, r in ((x, rx), (y, ry))])
    blank = {k: None for k in ("islands", "distortion", "texel_off_2x", "area_distortion_worst",
                               "symmetric_dirichlet", "flipped_fraction", "overlap_fraction", "seam_edges")}

    def row(mesh, chosen, rejected, names):
        return {"mesh_id": mesh, "mesh": mesh, "cloud_seed": 0, "rule": "hand", "chosen": names[0], "rejected": names[1],
                "chosen_tokens": chosen, "rejected_tokens": rejected, "chosen_scores": blank, "rejected_scores": blank}

    write_pairs(pairs_dir / "hand.parquet", [row(x, A, B, ("A", "B")), row(y, B, A, ("B", "A"))])
    return pairs_dir / "hand.parquet"


@needs_corpus
def test_dpo_learns_opposite_preferences_on_two_meshes_so_it_reads_the_condition(run_dir, hand_pairs, tmp_path):
    """On mesh X sequence A is chosen over B, on mesh Y B over A. A policy that ignored its
    point clouds has log pi(A) - log pi(B) the same on both meshes, so it could raise one
    preference's margin only by lowering the other's: both must rise."""
    from seamcrafter.config import load_config
    from seamcrafter.dpo import PairData, dpo_train, reference_logps
    from seamcrafter.train import load_model

    cfg = load_config(TINY, [*FAST, "dpo.max_steps=25", "dpo.lr=3e-3", "dpo.batch_pairs=2", "dpo.beta=0.1",
                             "dpo.log_interval=5"])
    dpo_train(run_dir, hand_pairs, tmp_path / "dpo", cfg)

    def margins(ckpt):
        model, mcfg, _ = load_model(ckpt)
        data = PairData(hand_pairs, mcfg.data, 10**9)
        lp = reference_logps(model, data, mcfg.model.pad, torch.device("cpu"), "fp32", 2)
        return np.asarray(lp["chosen"]) - np.asarray(lp["rejected"])  # per pair: its chosen over its rejected

    before, after = margins(run_dir), margins(tmp_path / "dpo")
    gained = after - before
    assert (gained > 1.0).all(), (before, after)


@needs_corpus
def test_dpo_stopped_and_resumed_logs_the_same_steps_as_one_run(run_dir, hand_pairs, tmp_path):
    from seamcrafter.config import load_config
    from seamcrafter.dpo import dpo_train
    from seamcrafter.train import read_metrics

    cfg = load_config(TINY, [*FAST, "dpo.max_steps=4", "dpo.lr=1e-3", "dpo.batch_pairs=1", "dpo.log_interval=1",
                             "dpo.ckpt_interval=2"])
    dpo_train(run_dir, hand_pairs, tmp_path / "full", cfg)
    dpo_train(run_dir, hand_pairs, tmp_path / "split", cfg, until_step=2)
    dpo_train(run_dir, hand_pairs, tmp_path / "split", cfg, resume=True)
    full, split = read_metrics(tmp_path / "full"), read_metrics(tmp_path / "split")
    assert [r["step"] for r in split] == [1, 2, 3, 4]
    for a, b in zip(full, split):
        assert b["loss"] == pytest.approx(a["loss"], abs=1e-6) and b["margin"] == pytest.approx(a["margin"], abs=1e-6)
    # another pairs file or another reference is not this run's to resume
    from seamcrafter.dpo import DPOError

    with pytest.raises(DPOError):
        dpo_train(tmp_path / "full", hand_pairs, tmp_path / "split", cfg, resume=True)


@pytest.mark.slow
@needs_corpus
def test_torchrun_two_processes_post_train_and_report_once(run_dir, hand_pairs, tmp_path):
    import subprocess
    import sys

    torchrun = Path(sys.executable).parent / "torchrun"
    seamcraft = Path(sys.executable).parent / "seamcraft"
    cmd = [str(torchrun), "--nproc_per_node", "2", str(seamcraft), "dpo", "--checkpoint", str(run_dir), "--pairs",
           str(hand_pairs), "-o", str(tmp_path / "ddp"), "--quiet", "dpo.max_steps=2", "dpo.batch_pairs=1",
           "dpo.log_interval=1", "dpo.lr=1e-3"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stdout + proc.stderr
    state = json.loads((tmp_path / "ddp" / "ckpt-2" / "state.json").read_text())
    assert state["world"] == 2 and len(state["rng"]) == 2
    assert proc.stdout.count("ckpt-2") == 1  # only rank 0 reports


@needs_corpus
def test_every_policy_parameter_gets_a_gradient_and_the_reference_never_changes(run_dir, hand_pairs, tmp_path):
    from seamcrafter.dpo import PairData, collate_pairs, pair_logps
    from seamcrafter.train import load_model, resolve_checkpoint

    model, cfg, _ = load_model(run_dir)
    data = PairData(hand_pairs, cfg.data, 10**9)
    batch = collate_pairs([data.item(0), data.item(1)], cfg.model.pad)
    c, r = pair_logps(model, batch, cfg.model.pad, torch.device("cpu"), "fp32")
    losses, _, _ = DPOLoss(0.1)(c, r, c.detach(), r.detach())
    assert float(losses.mean()) == pytest.approx(math.log(2), abs=1e-6)  # policy = reference
    losses.mean().backward()
    trainable = [(n, p) for n, p in model.named_parameters() if p.requires_grad]
    without = [n for n, p in trainable if p.grad is None]
    assert trainable and not without, without
    # the reference is the checkpoint on disk: DPO neither writes it nor moves its log-probs
    from seamcrafter.config import load_config
    from seamcrafter.dpo import dpo_train, reference_logps

    ref_file = resolve_checkpoint(run_dir) / "model.safetensors"
    before = ref_file.read_bytes()
    cfg2 = load_config(TINY, [*FAST, "dpo.max_steps=6", "dpo.lr=3e-3", "dpo.batch_pairs=2", "dpo.log_interval=1"])
    dpo_train(run_dir, hand_pairs, tmp_path / "dpo", cfg2)
    assert ref_file.read_bytes() == before
    stored = json.loads((tmp_path / "dpo" / "reference_logps.json").read_text())
    again = reference_logps(load_model(run_dir)[0], data, cfg.model.pad, torch.device("cpu"), "fp32", 2)
    np.testing.assert_allclose(stored["chosen"], again["chosen"], rtol=1e-6)
    # and on this toy pair set the loss falls
    from seamcrafter.train import read_metrics

    losses = [m["loss"] for m in read_metrics(tmp_path / "dpo")]
    assert losses[0] == pytest.approx(math.log(2), abs=1e-5) and losses[-1] < losses[0] - 0.05
