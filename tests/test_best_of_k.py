"""``predict --checkpoint -k``: the model's candidates beside the geometric one, the best kept.

The choosing rule is checked on hand-made scores; the plumbing with a tiny checkpoint trained for
two steps (its seams are noise: what matters is that every candidate is scored and the rule is
applied to what was scored).
"""

import json
import os
from pathlib import Path

import pytest

from seamcrafter.metrics import Scores
from seamcrafter.prediction import choose_candidate

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("SEAMCRAFT_CORPUS", ROOT.parent / "shared" / "corpus"))
MESHES = ["quaternius_showcase__crystal2", "quaternius_showcase__rock"]


def S(islands, distortion, flipped=0.0, overlap=0.0):
    return Scores(faces=100, uv_coverage=1.0, islands=islands, distortion=distortion, symmetric_dirichlet=4.0, texel_off_2x=0.0, area_distortion_worst=1.0, area_distortion_mean=1.0,
                  flipped_fraction=flipped, overlap_fraction=overlap, packing_fill=0.5, seam_length=1.0, seam_edges=10,
                  degenerate_faces=0, degenerate_islands=0, zero_area_uv_faces=0)


def test_geometric_stays_unless_a_candidate_wins_on_both_metrics():
    geo = S(10, 0.05)
    # fewer islands but more distortion, or less distortion but as many islands: no win
    assert choose_candidate([geo, S(5, 0.06), S(10, 0.01)])[0] == 0
    idx, why = choose_candidate([geo, S(8, 0.04)])
    assert idx == 1 and "fewer islands (8 vs 10)" in why and "lower distortion" in why


def test_among_winners_the_smallest_product_of_ratios_is_kept():
    geo = S(10, 0.04)
    # ratios: 0.9 x 0.5 = 0.45; 0.5 x 0.75 = 0.375 (kept); 0.5 x 0.75 again (later: not kept)
    assert choose_candidate([geo, S(9, 0.02), S(5, 0.03), S(5, 0.03)])[0] == 2


def test_a_candidate_that_flips_or_overlaps_never_wins():
    geo = S(10, 0.04)
    assert choose_candidate([geo, S(2, 0.01, flipped=0.01), S(2, 0.01, overlap=0.02)])[0] == 0


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    if not CORPUS.is_dir():
        pytest.skip("corpus not available")
    from click.testing import CliRunner

    from seamcrafter.cli.main import main
    from seamcrafter.curate import curate
    from seamcrafter.tokenizer import tokenize_curated

    tmp = tmp_path_factory.mktemp("bok")
    curate([CORPUS / f"{n}.obj" for n in MESHES], tmp / "curated")
    tokenize_curated(tmp / "curated", tmp / "tokens", val_fraction=0.0)
    run = tmp / "run"
    fast = ["data.geometry_points=128", "data.topology_points=128", "train.batch_size=2", "train.warmup_steps=1",
            "train.eval_batches=1", "train.max_steps=2"]
    result = CliRunner().invoke(main, ["pretrain", "--config", str(ROOT / "configs" / "tiny.toml"), "--data",
                                       str(tmp / "tokens"), "-o", str(run), *fast])
    assert result.exit_code == 0, result.output
    return run


def test_predict_scores_every_candidate_and_applies_the_rule(cli, tiny_run, tmp_path):
    mesh = CORPUS / f"{MESHES[1]}.obj"
    out = tmp_path / "out"
    result = cli("predict", mesh, "-o", out, "--checkpoint", tiny_run, "-k", 3, "--json", "--no-preview")
    assert result.exit_code == 0, result.output
    rec = json.loads([line for line in result.output.splitlines() if line.startswith("{")][0])
    cands = rec["candidates"]
    # each sample raw, then refined by the geometric search
    assert [c["candidate"] for c in cands] == ["geometric", "model:0", "model+refined:0", "model:1",
                                               "model+refined:1", "model:2", "model+refined:2"]
    got = choose_candidate([S(c["islands"], c["distortion"]) for c in cands])[0]
    assert rec["winner"] == cands[got]["candidate"] and rec["why"]
    # what was written is the winner's layout
    assert rec["islands"] == cands[got]["islands"]
    # --no-refine: the samples as they are
    result = cli("predict", mesh, "-o", tmp_path / "raw", "--checkpoint", tiny_run, "-k", 2, "--no-refine", "--json",
                 "--no-preview")
    assert result.exit_code == 0, result.output
    rec = json.loads([line for line in result.output.splitlines() if line.startswith("{")][0])
    assert [c["candidate"] for c in rec["candidates"]] == ["geometric", "model:0", "model:1"]
    seams = json.loads((out / f"{MESHES[1]}.seams.json").read_text())
    assert seams["source"] == ("geometric" if got == 0 else "model")
    # the same seed gives the same candidates
    again = cli("predict", mesh, "-o", tmp_path / "again", "--checkpoint", tiny_run, "-k", 3, "--json", "--no-preview")
    rec2 = json.loads([line for line in again.output.splitlines() if line.startswith("{")][0])
    assert rec2["candidates"] == cands


def test_predict_line_says_which_candidate_was_kept(cli, tiny_run, tmp_path):
    result = cli("predict", CORPUS / f"{MESHES[0]}.obj", "-o", tmp_path, "--checkpoint", tiny_run, "-k", 1, "--no-preview")
    assert result.exit_code == 0, result.output
    assert "  kept " in result.output


def test_predict_with_a_missing_checkpoint_is_a_one_line_error(cli, shapes, tmp_path):
    V, F, names = shapes.cube()
    mesh = shapes.write_obj(tmp_path / "cube.obj", V, F, shapes.cube_six_layout(V, F, names))
    result = cli("predict", mesh, "-o", tmp_path / "out", "--checkpoint", tmp_path / "nope")
    assert result.exit_code == 1
    assert result.output.strip().count("\n") == 0 and "nope" in result.output and "no such checkpoint" in result.output
    assert not (tmp_path / "out").exists()


def test_bench_runs_the_model_method_from_a_run_folder(cli, tiny_run, tmp_path):
    out = tmp_path / "report"
    r = cli("bench", CORPUS / f"{MESHES[1]}.obj", "--methods", f"model:{tiny_run},artist", "-o", out, "--limit-s", 120)
    assert r.exit_code == 0, r.output
    rows = json.loads((out / "results.json").read_text())["rows"]
    model = [x for x in rows if x["method"] == f"model:{tiny_run}"]
    assert len(model) == 1 and model[0]["status"] == "ok" and model[0]["islands"] >= 1


def test_bench_with_a_missing_checkpoint_is_a_one_line_error(cli, tmp_path):
    r = cli("bench", CORPUS / f"{MESHES[1]}.obj", "--methods", f"model:{tmp_path / 'nope'}", "-o", tmp_path / "r")
    assert r.exit_code == 1 and r.output.count("\n") == 1 and "no such checkpoint" in r.output
