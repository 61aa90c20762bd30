"""``seamcraft pretrain`` and ``seamcraft sample`` on the command line, and the sampling library.

A tiny checkpoint trained for two steps is enough here: these tests check the plumbing (files,
formats, seeds, projection onto the mesh, exit codes), not seam quality -- test_train's overfit
test checks that a trained model samples its mesh's seams back.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from seamcrafter.mesh import load_mesh
from seamcrafter.seams import project_segments, read_seams

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("SEAMCRAFT_CORPUS", ROOT.parent / "shared" / "corpus"))
TINY = ROOT / "configs" / "tiny.toml"
MESHES = ["quaternius_showcase__crystal2", "quaternius_showcase__rock", "godot_4_3d_third_person_controller__grenade"]
FAST = ["data.geometry_points=128", "data.topology_points=128", "train.batch_size=2", "train.log_interval=1",
        "train.warmup_steps=1", "train.eval_batches=1"]

pytestmark = pytest.mark.skipif(not CORPUS.is_dir(), reason="corpus not available")


@pytest.fixture(scope="module")
def tokens_dir(tmp_path_factory):
    from seamcrafter.curate import curate
    from seamcrafter.tokenizer import tokenize_curated

    tmp = tmp_path_factory.mktemp("tok")
    curate([CORPUS / f"{n}.obj" for n in MESHES], tmp / "curated")
    tokenize_curated(tmp / "curated", tmp / "tokens", val_fraction=0.35)  # crystal2 -> val
    return tmp / "tokens"


@pytest.fixture(scope="module")
def run_dir(tokens_dir, tmp_path_factory):
    from click.testing import CliRunner

    from seamcrafter.cli.main import main

    run = tmp_path_factory.mktemp("run") / "tiny"
    result = CliRunner().invoke(main, ["pretrain", "--config", str(TINY), "--data", str(tokens_dir), "-o", str(run),
                                       *FAST, "train.max_steps=2"])
    assert result.exit_code == 0, result.output
    assert f"{run / 'ckpt-2'}: step 2/2" in result.output
    return run


def one_line_error(result, code, *words):
    assert result.exit_code == code, result.output
    assert "Traceback" not in result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    for w in words:
        assert w in lines[0], result.output


def index_of(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "index.jsonl").read_text().splitlines()]


# ----------------------------------------------------------------------------------------------
# sample: success
# ----------------------------------------------------------------------------------------------


def test_sample_writes_a_seams_file_per_mesh_and_candidate(cli, run_dir, tokens_dir, tmp_path):
    out = tmp_path / "cands"
    result = cli("sample", "--checkpoint", run_dir, "--data", tokens_dir, "-k", 2, "--max-tokens", 26, "-o", out)
    assert result.exit_code == 0, result.output
    recs = index_of(out)
    assert len(recs) == 3 * 2
    assert sorted({Path(r["mesh"]).stem for r in recs}) == sorted(MESHES)
    assert [r["candidate"] for r in recs] == [0, 1] * 3
    for r in recs:
        assert set(r) >= {"mesh", "candidate", "seed", "n_segments", "n_edges", "path", "recall", "precision"}
        mesh = load_mesh(r["mesh"])  # the source mesh file: what score / unwrap --seams load
        seams = read_seams(r["path"])
        assert seams.mesh_fingerprint == mesh.fingerprint()
        assert len(seams.segments) == r["n_segments"] and len(seams.edges) == r["n_edges"]
        assert r["n_segments"] <= (26 - 2) // 6
        # the edges are the segments (in the mesh's own coordinates) projected onto the mesh
        assert np.array_equal(project_segments(mesh.V, mesh.F, seams.segments), seams.edges)
        # ... and lie in the mesh's normalisation cube mapped back (centre +- half the longest side)
        lo, hi = mesh.V.min(0), mesh.V.max(0)
        centre, half = (lo + hi) / 2, (hi - lo).max() / 2
        assert (np.abs(seams.segments - centre) <= half * (1 + 1e-6)).all()


def test_the_same_seed_gives_the_same_candidates(cli, run_dir, tokens_dir, tmp_path):
    def run(name, seed):
        out = tmp_path / name
        result = cli("sample", "--checkpoint", run_dir / "ckpt-2", "--data", tokens_dir, "--split", "val", "-k", 2,
                     "--max-tokens", 26, "--seed", seed, "-o", out)
        assert result.exit_code == 0, result.output
        return [read_seams(r["path"]).segments for r in index_of(out)]

    a, b, c = run("a", 0), run("b", 0), run("c", 1)
    assert len(a) == 2  # --split val: crystal2 only
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(len(x) == len(y) and np.array_equal(x, y) for x, y in zip(a, c))


def test_candidates_feed_score_and_unwrap(cli, run_dir, tmp_path):
    mesh = CORPUS / f"{MESHES[0]}.obj"
    out = tmp_path / "cands"
    result = cli("sample", "--checkpoint", run_dir, "--data", mesh, "-k", 1, "--max-tokens", 26, "-o", out)
    assert result.exit_code == 0, result.output
    again = cli("sample", "--checkpoint", run_dir, "--data", mesh, "-k", 1, "--max-tokens", 26, "--score",
                "-o", tmp_path / "scored")
    assert again.exit_code == 0, again.output
    (rec,) = index_of(out)
    (rec_scored,) = index_of(tmp_path / "scored")
    assert rec["mesh"] == str(mesh) and rec["id"] is None
    scored = cli("score", mesh, "--seams", rec["path"], "--json")
    assert scored.exit_code == 0, scored.output
    s = json.loads(scored.stdout)[0]
    assert s["ok"] is True
    # --score records what `seamcraft score --seams` says about the same candidate
    assert rec_scored["islands"] == s["islands"]
    assert rec_scored["distortion"] == pytest.approx(s["distortion"], rel=1e-9, abs=1e-12)
    unwrapped = cli("unwrap", mesh, "--seams", rec["path"], "-o", tmp_path / "u.obj")
    assert unwrapped.exit_code == 0, unwrapped.output


def test_sample_uv_is_what_bench_calls(run_dir):
    from seamcrafter.sample import sample_seams, sample_uv

    mesh = load_mesh(CORPUS / f"{MESHES[1]}.obj")
    uv, info = sample_uv(mesh, run_dir, seed=3, max_tokens=26)
    assert uv.shape == (mesh.n_faces, 3, 2) and np.isfinite(uv).all()
    assert info["islands"] >= 1 and info["tokens"] <= 26
    edges = sample_seams(mesh, run_dir, k=3, seed=3, max_tokens=26)
    assert len(edges) == 3 and all(e.ndim == 2 and e.shape[1] == 2 for e in edges)
    assert all(e.max(initial=-1) < mesh.n_vertices for e in edges)


def test_recall_and_precision_on_hand_sets():
    from seamcrafter.sample import edge_recall_precision

    assert edge_recall_precision(np.array([[1, 0], [2, 3]]), np.array([[0, 1], [4, 5]])) == (0.5, 0.5)
    assert edge_recall_precision(np.zeros((0, 2)), np.array([[0, 1]])) == (0.0, 1.0)


# ----------------------------------------------------------------------------------------------
# sample / pretrain: failures
# ----------------------------------------------------------------------------------------------


def test_sample_missing_checkpoint(cli, tokens_dir, tmp_path):
    result = cli("sample", "--checkpoint", tmp_path / "nope", "--data", tokens_dir, "-o", tmp_path / "out")
    one_line_error(result, 1, "nope", "no such checkpoint")
    assert not (tmp_path / "out").exists()


def test_sample_folder_without_a_checkpoint(cli, tokens_dir, tmp_path):
    (tmp_path / "empty").mkdir()
    result = cli("sample", "--checkpoint", tmp_path / "empty", "--data", tokens_dir, "-o", tmp_path / "out")
    one_line_error(result, 1, "empty", "holds no checkpoint")


def test_sample_incomplete_checkpoint(cli, run_dir, tokens_dir, tmp_path):
    import shutil

    broken = tmp_path / "ckpt-9"
    shutil.copytree(run_dir / "ckpt-2", broken)
    (broken / "model.safetensors").unlink()
    result = cli("sample", "--checkpoint", broken, "--data", tokens_dir, "-o", tmp_path / "out")
    one_line_error(result, 1, "ckpt-9", "incomplete checkpoint: no model.safetensors")


def test_sample_missing_data(cli, run_dir, tmp_path):
    result = cli("sample", "--checkpoint", run_dir, "--data", tmp_path / "no-meshes", "-o", tmp_path / "out")
    one_line_error(result, 1, "no-meshes")


def test_sample_split_needs_a_folder_that_defines_it(cli, run_dir, tmp_path):
    result = cli("sample", "--checkpoint", run_dir, "--data", CORPUS / f"{MESHES[0]}.obj", "--split", "val",
                 "-o", tmp_path / "out")
    one_line_error(result, 2, "--split")


def test_pretrain_bad_override_is_a_usage_error(cli, tokens_dir, tmp_path):
    result = cli("pretrain", "--config", TINY, "--data", tokens_dir, "-o", tmp_path / "run", "train.lrr=1")
    one_line_error(result, 2, "unknown key train.lrr")
    result = cli("pretrain", "--config", TINY, "--data", tokens_dir, "-o", tmp_path / "run", "train.lr=fast")
    one_line_error(result, 2, "train.lr must be a number")
    assert not (tmp_path / "run").exists()


def test_pretrain_missing_data_dir(cli, tmp_path):
    result = cli("pretrain", "--config", TINY, "--data", tmp_path / "no-tokens", "-o", tmp_path / "run")
    one_line_error(result, 1, "no-tokens", "no such TOKENS folder")


def test_pretrain_missing_or_bad_config(cli, tokens_dir, tmp_path):
    result = cli("pretrain", "--config", tmp_path / "none.toml", "--data", tokens_dir, "-o", tmp_path / "run")
    one_line_error(result, 1, "none.toml", "no such config file")
    bad = tmp_path / "bad.toml"
    bad.write_text("[train]\nlr = \n")
    result = cli("pretrain", "--config", bad, "--data", tokens_dir, "-o", tmp_path / "run")
    one_line_error(result, 1, "bad.toml", "not valid TOML")


def test_pretrain_will_not_overwrite_a_run_and_resume_needs_one(cli, run_dir, tokens_dir, tmp_path):
    result = cli("pretrain", "--config", TINY, "--data", tokens_dir, "-o", run_dir, *FAST)
    one_line_error(result, 1, "already holds a run")
    result = cli("pretrain", "--config", TINY, "--data", tokens_dir, "-o", tmp_path / "fresh", "--resume")
    one_line_error(result, 1, "fresh", "no checkpoint to resume from")


def test_resume_refuses_another_model(cli, run_dir, tokens_dir):
    result = cli("pretrain", "--config", TINY, "--data", tokens_dir, "-o", run_dir, "--resume", *FAST,
                 "model.decoder.d_model=32")
    one_line_error(result, 1, "model.decoder")
