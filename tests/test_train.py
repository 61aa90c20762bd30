"""Training: config, data loader, schedule, checkpoints, exact resume, DDP, and overfitting one mesh.

The TOKENS folders are built from a few small corpus meshes through the real curate and tokenize
code, so the loader reads exactly what ``seamcraft tokenize`` writes.
"""

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from seamcrafter.config import ConfigError, RunConfig, load_config, parse_override
from seamcrafter.data import EpochBatches, SeamDataset, collate, crop_tokens, load_split, shard_batches
from seamcrafter.train import checkpoints_in, load_model, lr_at, read_metrics, resolve_checkpoint, train

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("SEAMCRAFT_CORPUS", ROOT.parent / "shared" / "corpus"))
TINY = ROOT / "configs" / "tiny.toml"
# three small meshes (116-224 faces); with val_fraction 0.35 the id hashes put crystal2 in val
MESHES = ["quaternius_showcase__crystal2", "quaternius_showcase__rock", "godot_4_3d_third_person_controller__grenade"]
# a fast tiny run: few points, short batches; every step logged so trajectories can be compared
FAST = ["data.geometry_points=128", "data.topology_points=128", "train.batch_size=2", "train.log_interval=1",
        "train.warmup_steps=2", "train.eval_batches=1"]

pytestmark = pytest.mark.skipif(not CORPUS.is_dir(), reason="corpus not available")


def make_tokens(tmp: Path, names, val_fraction: float) -> Path:
    from seamcrafter.curate import curate
    from seamcrafter.tokenizer import tokenize_curated

    curate([CORPUS / f"{n}.obj" for n in names], tmp / "curated")
    tokenize_curated(tmp / "curated", tmp / "tokens", val_fraction=val_fraction)
    return tmp / "tokens"


@pytest.fixture(scope="module")
def tokens_dir(tmp_path_factory):
    return make_tokens(tmp_path_factory.mktemp("tok"), MESHES, 0.35)


def tiny(*overrides):
    return load_config(TINY, [*FAST, *overrides])


# ----------------------------------------------------------------------------------------------
# config
# ----------------------------------------------------------------------------------------------


def test_overrides_are_toml_values_on_dotted_keys():
    assert parse_override("train.lr=1e-3") == (["train", "lr"], 1e-3)
    assert parse_override("data.augment=false") == (["data", "augment"], False)
    assert parse_override("model.decoder.depths=[1,2,1,1,1]") == (["model", "decoder", "depths"], [1, 2, 1, 1, 1])
    assert parse_override("train.device=cpu") == (["train", "device"], "cpu")  # not TOML: a string
    cfg = load_config(TINY, ["train.lr=2e-3", "model.decoder.dropout=0.1", "train.max_steps=7"])
    assert cfg.train.lr == 2e-3 and cfg.model.decoder.dropout == 0.1 and cfg.train.max_steps == 7
    assert cfg.model.decoder.d_model == 64  # the file's value where nothing overrides it


@pytest.mark.parametrize("override, words", [
    ("train.lrr=1", "unknown key train.lrr"),
    ("train.lr=fast", "train.lr must be a number"),
    ("train.batch_size=2.5", "train.batch_size must be an integer"),
    ("data.augment=1", "data.augment must be true or false"),
    ("model.decoder.nope=1", "model.decoder.nope"),
    ("optim.lr=1", "unknown section [optim]"),
    ("train.lr", "is not key=value"),
    ("train.crop=x", "unknown key train.crop"),
    ("data.crop=middle", "data.crop must be"),
])
def test_bad_overrides_say_what_is_wrong(override, words):
    with pytest.raises(ConfigError) as err:
        load_config(TINY, [override])
    assert words in str(err.value)
    assert err.value.path is None  # blamed on the command line, not the file


def test_a_bad_key_in_the_file_names_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.read_text() + "\n[extra]\nx = 1\n")
    with pytest.raises(ConfigError) as err:
        load_config(bad)
    assert err.value.path == str(bad) and "unknown section [extra]" in err.value.problem


def test_resolved_config_round_trips():
    cfg = tiny("train.lr=5e-4")
    again = RunConfig.from_dict(json.loads(cfg.to_json()))
    assert again.to_dict() == cfg.to_dict()


# ----------------------------------------------------------------------------------------------
# schedule, optimiser groups
# ----------------------------------------------------------------------------------------------


def test_warmup_then_cosine_to_min_lr():
    t = tiny("train.lr=1.0", "train.min_lr=0.1", "train.warmup_steps=10", "train.max_steps=110").train
    assert lr_at(0, t) == pytest.approx(0.1)  # (0 + 1) / 10 of the peak
    assert lr_at(9, t) == pytest.approx(1.0)  # warmup ends at the peak
    assert lr_at(10, t) == pytest.approx(1.0)  # cosine starts at the peak
    assert lr_at(60, t) == pytest.approx(0.55)  # halfway: (lr + min_lr) / 2
    assert lr_at(110, t) == pytest.approx(0.1) and lr_at(500, t) == pytest.approx(0.1)
    lrs = [lr_at(s, t) for s in range(10, 111)]
    assert all(a >= b for a, b in zip(lrs, lrs[1:]))  # monotone decay


def test_no_weight_decay_on_norms_biases_and_embeddings():
    from seamcrafter.model import SeamCrafter

    model = SeamCrafter(tiny().model)
    decay, no_decay = model.param_groups(0.1)  # what train() gives AdamW
    assert decay["weight_decay"] == 0.1 and no_decay["weight_decay"] == 0.0
    ids_decay = {id(p) for p in decay["params"]}
    ids_none = {id(p) for p in no_decay["params"]}
    assert not ids_decay & ids_none
    assert len(ids_decay) + len(ids_none) == sum(1 for p in model.parameters() if p.requires_grad)
    for m in model.modules():
        for name, p in m.named_parameters(recurse=False):
            if isinstance(m, torch.nn.Embedding) or isinstance(m, torch.nn.LayerNorm) or name == "bias":
                assert id(p) in ids_none, (type(m).__name__, name)
            elif isinstance(m, torch.nn.Linear) and name == "weight":
                assert id(p) in ids_decay
            else:  # a bare parameter: the branch embedding (2, d), which a rank rule would decay
                assert id(p) in ids_none, (type(m).__name__, name)
    assert id(model.branch_emb) in ids_none and model.branch_emb.ndim == 2


# ----------------------------------------------------------------------------------------------
# data
# ----------------------------------------------------------------------------------------------


class V:  # a vocabulary with B = 10 bins: BOS 10, EOS 11, PAD 12
    bos, eos, pad = 10, 11, 12


def seq(n):
    """BOS, n segments whose six tokens are all the segment's number, EOS."""
    return np.array([V.bos] + [i for i in range(n) for _ in range(6)] + [V.eos])


def test_short_sequences_are_not_cropped():
    tok, tgt = crop_tokens(seq(2), 14, V, "random", np.random.default_rng(0))
    assert np.array_equal(tok, seq(2)) and np.array_equal(tgt, seq(2))


def test_prefix_crop_keeps_whole_leading_segments_without_eos():
    tok, tgt = crop_tokens(seq(5), 15, V, "prefix", np.random.default_rng(0))
    # K = (15 - 2) // 6 = 2 segments after BOS; the sequence goes on, so no EOS
    assert tok.tolist() == [V.bos] + [0] * 6 + [1] * 6
    assert np.array_equal(tgt, tok)


def test_random_crop_is_a_window_of_whole_segments():
    starts = set()
    for s in range(200):
        tok, tgt = crop_tokens(seq(5), 14, V, "random", np.random.default_rng(s))
        assert tok[0] == V.bos
        body = tok[1:13]
        s0 = int(body[0])
        starts.add(s0)
        assert body.tolist() == [s0] * 6 + [s0 + 1] * 6  # two consecutive whole segments
        assert (tok[-1] == V.eos) == (s0 == 3)  # EOS only when the window reaches the end
        if s0 == 0:
            assert np.array_equal(tgt, tok)
        else:  # the first segment after a mid-sequence BOS is context, not a target
            assert (tgt[1:7] == V.pad).all() and np.array_equal(tgt[7:], tok[7:])
    assert starts == {0, 1, 2, 3}


def test_collate_pads_with_pad_and_counts_targets():
    items = [{"tokens": torch.tensor([1, 2, 3]), "targets": torch.tensor([1, 2, 3]), "geometry": torch.zeros(4, 6),
              "topology": torch.zeros(5, 6)},
             {"tokens": torch.tensor([1, 2, 3, 4, 5]), "targets": torch.tensor([1, 9, 9, 4, 5]),
              "geometry": torch.ones(4, 6), "topology": torch.ones(5, 6)}]
    b = collate(items, pad=9)
    assert b["tokens"].tolist() == [[1, 2, 3, 9, 9], [1, 2, 3, 4, 5]]
    assert b["geometry"].shape == (2, 4, 6) and b["topology"].shape == (2, 5, 6)
    assert b["n_tokens"] == 2 + 2  # non-PAD targets after position 0


def test_epoch_batches_shard_each_epoch_and_resume_anywhere():
    n, bs = 7, 2
    a = EpochBatches(n, bs, seed=3, rank=0, world=2)
    b = EpochBatches(n, bs, seed=3, rank=1, world=2)
    assert a.batches_per_epoch == 2  # 4 items per rank (7 padded to 8), 2 per batch
    for epoch in range(3):
        got = [i for k in range(epoch * 2, epoch * 2 + 2) for s in (a, b) for e, i in s.batch(k)]
        assert len(got) == 8 and set(got) == set(range(n))  # all items, one repeated by the padding
        assert all(e == epoch for k in range(epoch * 2, epoch * 2 + 2) for e, _ in a.batch(k))
    assert a.batch(0) != a.batch(2)  # a fresh permutation each epoch
    it = iter(EpochBatches(n, bs, seed=3, start=5))
    assert next(it) == EpochBatches(n, bs, seed=3).batch(5)


def test_validation_batches_cover_the_split_once():
    got = [i for r in range(3) for batch in shard_batches(10, 2, r, 3) for _, i in batch]
    assert sorted(got) == list(range(10))
    assert sum(len(b) for b in shard_batches(10, 2, 0, 1, limit=2)) == 4


def test_items_are_fresh_per_epoch_and_augmented_consistently(tokens_dir):
    from seamcrafter.tokenizer import Vocab, decode_tokens

    vocab = Vocab()
    cfg = tiny().data
    train_rows = load_split(tokens_dir, "train")
    assert len(train_rows) == 2 and len(load_split(tokens_dir, "val")) == 1
    ds = SeamDataset(train_rows, vocab, cfg, max_len=1024, seed=0)
    a, b, c = ds[(0, 0)], ds[(0, 0)], ds[(1, 0)]
    assert torch.equal(a["tokens"], b["tokens"]) and torch.equal(a["geometry"], b["geometry"])  # deterministic
    assert not torch.equal(a["geometry"], c["geometry"])  # a new epoch: new points, new augmentation
    ex = train_rows[0]
    for epoch in range(6):
        rng = np.random.default_rng([0, epoch, 0])
        V2, tok2, homes = ds.augmented(ex, rng)
        assert np.abs(V2).max() <= 1.0 + 1e-9  # refitted into the cube
        # every moved endpoint is written at a vertex's home bin: a token the vertex mask allows
        keys = {tuple(r) for r in homes.tolist()}
        assert all(tuple(r) in keys for r in tok2[1:-1].reshape(-1, 3).tolist())
        seg = decode_tokens(ex.tokens, vocab)
        seg2 = decode_tokens(tok2, vocab)
        # the same transform moved mesh and seams: each moved endpoint lies within about a bin of
        # the transformed mesh vertex it came from (nearest-vertex distances before and after)
        from scipy.spatial import cKDTree

        d_before = cKDTree(ex.V).query(seg.reshape(-1, 3))[0].max()
        d_after = cKDTree(V2).query(seg2.reshape(-1, 3))[0].max()
        assert d_after <= 1.1 * d_before + 2 * 2 / vocab.bins
        assert abs(len(seg2) - len(seg)) <= 0.1 * len(seg) + 1  # re-quantising drops few if any
    item = ds[(2, 1)]
    assert item["geometry"].shape == (cfg.geometry_points, 6) and item["topology"].shape == (cfg.topology_points, 6)
    assert item["geometry"][:, :3].abs().max() <= 1.0 + 1e-6


def test_validation_items_are_not_augmented(tokens_dir):
    from seamcrafter.tokenizer import Vocab

    rows = load_split(tokens_dir, "val")
    ds = SeamDataset(rows, Vocab(), tiny().data, max_len=1024, seed=0, train=False)
    assert np.array_equal(ds[(0, 0)]["tokens"].numpy(), rows[0].tokens)


# ----------------------------------------------------------------------------------------------
# training, checkpoints, resume
# ----------------------------------------------------------------------------------------------


def test_more_train_folders_add_their_rows_to_training_but_never_a_val_mesh(tokens_dir, tmp_path):
    from seamcrafter.data import DataError

    # a second TOKENS folder of the same three meshes, all of them in its train split: the
    # two that train here are added again; crystal2 -- the val mesh of tokens_dir -- is not
    extra = make_tokens(tmp_path / "extra", MESHES, 0.0)
    seen = []
    train(tiny("train.max_steps=1"), tokens_dir, tmp_path / "run", reporter=seen.append, more_train=[extra])
    start = next(r for r in seen if r.get("event") == "start")
    base = len(load_split(tokens_dir, "train"))
    assert base == 2 and start["train_meshes"] == base + 2 and start["val_meshes"] == 1
    state = json.loads((resolve_checkpoint(tmp_path / "run") / "state.json").read_text())
    assert state["more_train"] == [str(extra)]
    empty = make_tokens(tmp_path / "only-val", MESHES[:1], 0.0)  # crystal2 alone: nothing new to train on
    with pytest.raises(DataError):
        train(tiny("train.max_steps=1"), tokens_dir, tmp_path / "run2", more_train=[tmp_path / "no-such"])
    seen2 = []
    train(tiny("train.max_steps=1"), tokens_dir, tmp_path / "run3", reporter=seen2.append, more_train=[empty])
    assert next(r for r in seen2 if r.get("event") == "start")["train_meshes"] == base


def test_resume_continues_exactly(tokens_dir, tmp_path):
    # dropout on, so the restored RNG state matters as much as the weights, optimiser and data
    over = ["train.max_steps=4", "train.ckpt_interval=2", "train.eval_interval=2", "model.decoder.dropout=0.1"]
    full = train(tiny(*over), tokens_dir, tmp_path / "full")
    train(tiny(*over), tokens_dir, tmp_path / "split", until_step=2)
    assert [p.name for p in checkpoints_in(tmp_path / "split")] == ["ckpt-2"]
    resumed = train(tiny(*over), tokens_dir, tmp_path / "split", resume=True)
    a, b = read_metrics(tmp_path / "full"), read_metrics(tmp_path / "split")
    assert [r["step"] for r in a] == [r["step"] for r in b] == [1, 2, 3, 4]
    for ra, rb in zip(a, b):
        assert rb["loss"] == pytest.approx(ra["loss"], abs=1e-6)
        assert rb["lr"] == ra["lr"]
    assert resumed["val_loss"] == pytest.approx(full["val_loss"], abs=1e-6)
    assert b[1]["val_loss"] == pytest.approx(a[1]["val_loss"], abs=1e-6)
    # the two runs end with the same weights
    wa = load_model(tmp_path / "full")[0].state_dict()
    wb = load_model(tmp_path / "split")[0].state_dict()
    assert all(torch.allclose(wa[k], wb[k], atol=1e-6) for k in wa)


def test_checkpoints_are_complete_atomic_and_pruned(tokens_dir, tmp_path):
    run = tmp_path / "run"
    cfg = tiny("train.max_steps=4", "train.ckpt_interval=1", "train.keep_checkpoints=2", "train.eval_interval=0")
    threads = torch.get_num_threads()
    summary = train(cfg, tokens_dir, run)
    assert torch.get_num_threads() == threads  # train.threads applies only while training
    assert [p.name for p in checkpoints_in(run)] == ["ckpt-3", "ckpt-4"]
    assert (run / "latest").read_text().strip() == "ckpt-4" and summary["checkpoint"] == str(run / "ckpt-4")
    assert sorted(p.name for p in (run / "ckpt-4").iterdir()) == ["config.json", "model.safetensors", "optimizer.pt",
                                                                   "state.json"]
    assert not [p for p in run.iterdir() if p.name.startswith(".")]  # no temp folders left
    state = json.loads((run / "ckpt-4" / "state.json").read_text())
    assert state["step"] == 4 and state["batches"] == 4 and len(state["rng"]) == 1
    assert json.loads((run / "ckpt-4" / "config.json").read_text()) == cfg.to_dict()
    rec = read_metrics(run)[-1]
    assert set(rec) >= {"step", "loss", "lr", "tokens_per_s", "val_loss"} and rec["tokens_per_s"] > 0
    with pytest.raises(Exception, match="already holds a run"):
        train(cfg, tokens_dir, run)
    pytest.importorskip("matplotlib")
    from seamcrafter.train import plot_metrics

    png = plot_metrics(run)
    assert png == run / "loss.png" and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_checkpoint_alone_rebuilds_the_model(tokens_dir, tmp_path):
    from seamcrafter.model import loss

    run = tmp_path / "run"
    cfg = tiny("train.max_steps=2", "model.decoder.d_model=32", "model.encoder.d_model=32")  # not the file's sizes
    train(cfg, tokens_dir, run)
    alone = tmp_path / "elsewhere" / "ckpt"
    shutil.copytree(resolve_checkpoint(run), alone)
    shutil.rmtree(run)
    assert resolve_checkpoint(alone / "model.safetensors") == alone  # bench's model:CKPT passes a file
    model, got_cfg, where = load_model(alone)
    assert where == alone and got_cfg.model.decoder.d_model == 32 and got_cfg.to_dict() == cfg.to_dict()
    assert not model.training
    from seamcrafter.tokenizer import Vocab

    ds = SeamDataset(load_split(tokens_dir, "val"), Vocab(), got_cfg.data, 1024, train=False)
    b = collate([ds[0]], Vocab().pad)
    with torch.no_grad():
        assert torch.isfinite(loss(model(b["tokens"], b["geometry"], b["topology"]), b["targets"], Vocab().pad))


@pytest.mark.slow
def test_torchrun_two_processes_train_checkpoint_and_resume_exactly(tokens_dir, tmp_path):
    torchrun = Path(sys.executable).parent / "torchrun"
    seamcraft = Path(sys.executable).parent / "seamcraft"

    def launch(run, *extra):
        cmd = [str(torchrun), "--nproc_per_node", "2", str(seamcraft), "pretrain", "--config", str(TINY), "--data",
               str(tokens_dir), "-o", str(run), "--quiet", *FAST, "train.max_steps=4", "train.ckpt_interval=2",
               "model.decoder.dropout=0.1", *extra]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300,
                              env={**os.environ, "OMP_NUM_THREADS": "1"})
        assert proc.returncode == 0, proc.stdout + proc.stderr
        return proc

    proc = launch(tmp_path / "ddp")
    state = json.loads((tmp_path / "ddp" / "ckpt-4" / "state.json").read_text())
    assert state["world"] == 2 and len(state["rng"]) == 2 and state["batches"] == 4
    full = read_metrics(tmp_path / "ddp")
    assert [r["step"] for r in full] == [1, 2, 3, 4] and "val_loss" in full[-1]
    assert proc.stdout.count("ckpt-4") == 1  # only rank 0 reports
    launch(tmp_path / "split", "--until-step", "2")
    launch(tmp_path / "split", "--resume")
    for a, b in zip(full, read_metrics(tmp_path / "split")):
        assert b["loss"] == pytest.approx(a["loss"], abs=1e-6)


def test_a_tiny_model_overfits_one_mesh_and_samples_its_seams_back(tmp_path):
    from seamcrafter.mesh import load_mesh
    from seamcrafter.sample import artist_seams, edge_recall_precision, sample_seams

    name = "quaternius_showcase__crystal2"  # 116 faces, 31 seam edges -> 31 segments, 188 tokens
    tok = make_tokens(tmp_path, [name], 0.0)
    cfg = load_config(TINY, ["train.max_steps=150", "train.batch_size=1", "data.augment=false", "train.lr=3e-3",
                             "train.min_lr=3e-4", "train.warmup_steps=10", "train.weight_decay=0.0",
                             "train.ckpt_interval=1000", "train.log_interval=50"])
    train(cfg, tok, tmp_path / "run")
    assert read_metrics(tmp_path / "run")[-1]["loss"] < 0.1
    mesh = load_mesh(CORPUS / f"{name}.obj")
    edges = sample_seams(mesh, tmp_path / "run", k=1, seed=0, temperature=0.0)[0]
    recall, precision = edge_recall_precision(edges, artist_seams(mesh))
    assert recall >= 0.9 and precision >= 0.8


def test_a_reloaded_checkpoint_scores_the_validation_loss_its_run_logged(tokens_dir, tmp_path):
    # the weights a checkpoint holds are the ones that made the logged val_loss: reloaded alone
    # and evaluated the same way, the same number
    from seamcrafter.tokenizer import Vocab
    from seamcrafter.train import Dist, _vocab_bins, evaluate_loss, model_max_len

    run = tmp_path / "run"
    cfg = tiny("train.max_steps=3", "train.eval_interval=3", "train.ckpt_interval=3")
    train(cfg, tokens_dir, run)
    logged = read_metrics(run)[-1]
    model, got_cfg, _ = load_model(run)
    vocab = Vocab(bins=_vocab_bins(got_cfg))
    ds = SeamDataset(load_split(tokens_dir, "val"), vocab, got_cfg.data, model_max_len(got_cfg.model),
                     seed=got_cfg.train.seed, train=False)
    again = evaluate_loss(model, ds, got_cfg, Dist(), vocab.pad)
    assert logged["step"] == 3 and again == pytest.approx(logged["val_loss"], rel=1e-6)


def test_train_gives_adamw_the_models_own_groups(tokens_dir, tmp_path, monkeypatch):
    # one rule for what decays (SeamCrafter.param_groups), not a second one in train(): the
    # second decayed the branch embedding, a bare (2, d) parameter
    from seamcrafter.model import SeamCrafter

    calls = []
    real = SeamCrafter.param_groups
    monkeypatch.setattr(SeamCrafter, "param_groups", lambda self, wd: calls.append(wd) or real(self, wd))
    cfg = tiny("train.max_steps=1", "train.eval_interval=0")
    train(cfg, tokens_dir, tmp_path / "run")
    assert calls == [cfg.train.weight_decay]


def test_two_micro_batches_of_one_step_as_one_batch_of_two(tmp_path):
    # gradient accumulation: a step over two micro-batches of one item each moves the weights as
    # one batch of both items does -- when the items hold as many tokens (a mesh and its copy,
    # no augmentation, no dropout), each micro-batch's mean loss halved sums to the batch's mean.
    # (Adam's first step does not see a gradient's scale, only its direction: the weights check
    # that both micro-batches' gradients count, the logged loss that they are averaged)
    from seamcrafter.curate import curate
    from seamcrafter.tokenizer import tokenize_curated

    src = (CORPUS / f"{MESHES[0]}.obj").read_text(encoding="utf-8", errors="replace")
    (tmp_path / "a.obj").write_text(src, encoding="utf-8")
    (tmp_path / "b.obj").write_text(src + "\n# a copy\n", encoding="utf-8")  # another file, the same mesh
    curate([tmp_path / "a.obj", tmp_path / "b.obj"], tmp_path / "curated")
    tokenize_curated(tmp_path / "curated", tmp_path / "tokens", val_fraction=0.0)
    common = ["train.max_steps=1", "train.eval_interval=0", "data.augment=false", "model.decoder.dropout=0.0",
              "train.warmup_steps=0"]
    train(tiny(*common, "train.batch_size=2", "train.grad_accum=1"), tmp_path / "tokens", tmp_path / "one")
    train(tiny(*common, "train.batch_size=1", "train.grad_accum=2"), tmp_path / "tokens", tmp_path / "two")
    wa = load_model(tmp_path / "one")[0].state_dict()
    wb = load_model(tmp_path / "two")[0].state_dict()
    torch.manual_seed(tiny(*common).train.seed)  # the initial weights, as train() makes them
    from seamcrafter.model import SeamCrafter

    w0 = SeamCrafter(tiny(*common).model).state_dict()
    moved = max(float((wa[k] - w0[k]).abs().max()) for k in wa)
    assert moved > 1e-4  # the step did something
    # (Adam's first step is lr * g / (|g| + eps): where g nearly cancels, its last bits move the
    # weight by up to lr * error / eps, so the weights agree to a hundredth of a step, not 1e-6;
    # a micro-batch left out would move most of them by a whole step)
    tol = 1e-6 + 0.01 * tiny(*common).train.lr
    assert all(torch.allclose(wa[k], wb[k], atol=tol) for k in wa), [k for k in wa if not torch.allclose(wa[k], wb[k], atol=tol)]
    ra, rb = read_metrics(tmp_path / "one")[-1], read_metrics(tmp_path / "two")[-1]
    assert rb["loss"] == pytest.approx(ra["loss"], rel=1e-5)


def test_each_validation_logs_the_shuffled_loss_the_baseline_and_the_slots(tokens_dir, tmp_path, monkeypatch):
    from seamcrafter.diagnostics import SLOTS
    from seamcrafter.model import SeamCrafter
    from seamcrafter.tokenizer import Vocab
    from seamcrafter.train import Dist, _vocab_bins, evaluate_diagnostics, model_max_len

    big_val = make_tokens(tmp_path / "tok", MESHES, 0.7)  # two val meshes: one's condition for the other's
    run = tmp_path / "run"
    cfg = tiny("train.max_steps=2", "train.eval_interval=2")
    train(cfg, big_val, run)
    rec = read_metrics(run)[-1]
    assert rec["val_loss_shuffled"] is not None and rec["val_loss_shuffled"] != rec["val_loss"]
    assert set(rec["val_slot_loss"]) == set(SLOTS) and set(rec["baseline_slot_loss"]) == set(SLOTS)
    assert np.isfinite(rec["baseline_loss"]) and 0 < rec["baseline_loss"] < math.log(1027)
    # the slots' means, weighted by their targets, make the loss: a check on the bookkeeping
    assert min(rec["val_slot_loss"].values()) <= rec["val_loss"] <= max(rec["val_slot_loss"].values())
    pytest.importorskip("matplotlib")
    from seamcrafter.train import plot_metrics

    assert plot_metrics(run).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a model that ignores its condition scores the swapped pairs exactly as the true ones
    model, got, _ = load_model(run)
    vocab = Vocab(bins=_vocab_bins(got))
    ds = SeamDataset(load_split(big_val, "val"), vocab, got.data, model_max_len(got.model), seed=got.train.seed, train=False)
    real, real_points = SeamCrafter.encode, SeamCrafter.lookup_points
    monkeypatch.setattr(SeamCrafter, "encode", lambda self, g, t: real(self, g * 0, t * 0))
    monkeypatch.setattr(SeamCrafter, "lookup_points", lambda self, t: real_points(self, t * 0))
    d = evaluate_diagnostics(model, ds, got, Dist(), vocab.pad)
    assert d["val_loss_shuffled"] == pytest.approx(d["val_loss"], rel=1e-6)


def test_vertex_masks_allow_every_real_target_and_the_losses_are_logged(tokens_dir, tmp_path):
    # augmented or not, a real sequence's every target is allowed by its own mesh's vertex mask,
    # and the mask is tight: far fewer tokens than the vocabulary at coordinate positions
    from seamcrafter.tokenizer import Vocab

    vocab = Vocab()
    for split, train_mode in (("train", True), ("val", False)):
        ds = SeamDataset(load_split(tokens_dir, split), vocab, tiny().data, max_len=1024, seed=0, train=train_mode,
                         vertex_masks=True)
        for epoch in range(3):
            it = ds[(epoch, 0)]
            allowed, tok, tgt = it["allowed"].numpy(), it["tokens"].numpy(), it["targets"].numpy()
            rows = np.flatnonzero(tgt[1:] != vocab.pad)
            assert allowed[rows, tok[rows + 1]].all()
            coord_rows = rows[tok[rows + 1] < vocab.bins]
            assert allowed[coord_rows].sum(axis=1).mean() < 0.25 * vocab.size
    run = tmp_path / "run"
    train(tiny("train.max_steps=2", "train.eval_interval=2", "train.vertex_softmax=true"), tokens_dir, run)
    rec = read_metrics(run)[-1]
    # renormalising over a set holding the target can only raise its probability
    assert 0 < rec["val_loss_vertex"] < rec["val_loss"]
    assert 0 < rec["baseline_loss_vertex"] < rec["baseline_loss"]


def _first_segment_losses(model, items, swap: bool) -> float:
    """Mean loss of the first segment's six coordinates over items, each scored against its own
    point clouds or (swap) the next item's."""
    from seamcrafter.data import collate

    pad = model.cfg.pad
    if swap:
        others = items[1:] + items[:1]
        items = [{**it, "geometry": o["geometry"], "topology": o["topology"]} for it, o in zip(items, others)]
    b = collate(items, pad)
    with torch.no_grad():
        logits = model(b["tokens"], b["geometry"], b["topology"])
    ce = torch.nn.functional.cross_entropy(logits[:, :6].reshape(-1, logits.size(-1)), b["tokens"][:, 1:7].reshape(-1),
                                           reduction="none")
    return float(ce.mean())


@pytest.mark.parametrize("ignore_condition", [False, True])
def test_the_model_reads_its_condition_to_tell_two_meshes_apart(tmp_path, monkeypatch, ignore_condition):
    # two meshes, two different seam sequences, a few dozen steps: the first segment follows BOS
    # with nothing but the point clouds to say which mesh it is, so a model that reads them
    # scores it far better with its own clouds than with the other mesh's. The same training with
    # the condition zeroed before the decoder (the control) must show no such gap: the test
    # fails when the model ignores its input.
    from seamcrafter.model import SeamCrafter
    from seamcrafter.tokenizer import Vocab

    if ignore_condition:  # the condition and the vertex lookup both see nothing of the mesh
        real, real_points = SeamCrafter.encode, SeamCrafter.lookup_points
        monkeypatch.setattr(SeamCrafter, "encode", lambda self, g, t: real(self, g, t) * 0)
        monkeypatch.setattr(SeamCrafter, "lookup_points", lambda self, t: real_points(self, t * 0))
    tok = make_tokens(tmp_path, MESHES[:2], 0.0)
    cfg = tiny("train.max_steps=60", "data.augment=false", "train.eval_interval=0", "train.ckpt_interval=1000",
               "train.weight_decay=0.0", "train.log_interval=60")
    train(cfg, tok, tmp_path / "run")
    model, got, _ = load_model(tmp_path / "run")
    ds = SeamDataset(load_split(tok, "train"), Vocab(), got.data, max_len=1024, seed=0, train=False)
    items = [ds[(e, i)] for e in range(3) for i in range(len(ds))]  # fresh clouds each epoch
    assert not torch.equal(items[0]["tokens"][1:7], items[1]["tokens"][1:7])
    own, swapped = _first_segment_losses(model, items, False), _first_segment_losses(model, items, True)
    if ignore_condition:
        assert swapped == pytest.approx(own, abs=1e-4), (own, swapped)
    else:
        assert swapped > own + 0.5, (own, swapped)  # 1.1 nats here at 60 steps


def test_a_frozen_geometry_encoder_comes_from_a_checkpoint_and_stays_as_it_was(tokens_dir, tmp_path):
    # the paper's E_g: pretrained, then frozen. Loaded from a run of ours, it is that run's E_g
    # exactly after training; the rest of the model trains; another encoder shape is refused
    from seamcrafter.config import ConfigError

    train(tiny("train.max_steps=2", "train.eval_interval=0"), tokens_dir, tmp_path / "a")
    a = load_model(tmp_path / "a")[0]
    cfg = tiny("train.max_steps=2", "train.eval_interval=0", f'model.geometry_encoder_from="{tmp_path / "a"}"',
               "model.freeze_geometry_encoder=true", "train.seed=1")
    train(cfg, tokens_dir, tmp_path / "b")
    b = load_model(tmp_path / "b")[0]
    ga, gb = a.geometry_encoder.state_dict(), b.geometry_encoder.state_dict()
    assert all(torch.equal(ga[k], gb[k]) for k in ga)
    ta, tb = a.topology_encoder.state_dict(), b.topology_encoder.state_dict()
    assert not all(torch.equal(ta[k], tb[k]) for k in ta)
    with pytest.raises(ConfigError, match="model.encoder.d_model"):
        train(tiny("train.max_steps=1", f'model.geometry_encoder_from="{tmp_path / "a"}"', "model.encoder.d_model=32"),
              tokens_dir, tmp_path / "c")
