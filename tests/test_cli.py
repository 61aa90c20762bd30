"""The ``seamcraft`` command line, through click's CliRunner (and, for signals and runs side
by side, as real processes).

Exit codes (cli/common.py): 0 ok, 1 input/output problem, 2 usage error, 3 internal error,
130 interrupted. Every failure must be one line ``error: <file>: <problem>`` -- no traceback --
and must leave no output file (final or ``*.part`` temp file) behind.
"""

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

import seamcrafter
from seamcrafter.mesh import Mesh, load_mesh
from seamcrafter.seams import SeamSet, read_seams, write_seams
from seamcrafter.topology import edge_topology, uv_seam_edges

SCORE_COLUMNS = ["mesh", "ok", "faces", "uv_coverage", "islands", "distortion", "texel_off_2x",
                 "area_distortion_worst", "area_distortion_mean", "symmetric_dirichlet",
                 "flipped_fraction", "overlap_fraction", "packing_fill", "seam_length", "seam_edges", "degenerate_faces",
                 "degenerate_islands", "zero_area_uv_faces", "seconds_total", "error"]


@pytest.fixture
def inputs(tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    return d


@pytest.fixture
def out_dir(tmp_path):
    return tmp_path / "out"


@pytest.fixture
def cube_obj(inputs, shapes):
    """The unit cube, each face its own UV square: 12 faces, 6 islands, 12 seam edges, isometric."""
    V, F, names = shapes.cube()
    return shapes.write_obj(inputs / "cube.obj", V, F, shapes.cube_six_layout(V, F, names))


def files_under(path: Path):
    return sorted(p for p in Path(path).rglob("*") if p.is_file()) if Path(path).exists() else []


def assert_one_line_failure(result, name, code=1):
    assert result.exit_code == code, result.output
    assert "Traceback" not in result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1, result.output
    assert lines[0].startswith("error: ")
    assert name in lines[0]


def assert_nothing_written(tmp_path, out_dir):
    assert files_under(out_dir) == []
    assert list(tmp_path.rglob("*.part")) == []


# ----------------------------------------------------------------------------------------------
# success
# ----------------------------------------------------------------------------------------------


def test_version(cli):
    result = cli("--version")
    assert result.exit_code == 0
    assert result.output.strip() == f"seamcraft, version {seamcrafter.__version__}"


def test_score_json_reports_the_hand_known_numbers(cli, cube_obj):
    result = cli("score", cube_obj, "--json")
    assert result.exit_code == 0, result.output
    records = json.loads(result.stdout)
    assert len(records) == 1
    r = records[0]
    assert r["mesh"] == str(cube_obj) and r["ok"] is True
    assert r["faces"] == 12
    assert r["islands"] == 6
    assert r["seam_edges"] == 12
    assert r["distortion"] == pytest.approx(0.0, abs=1e-12)
    assert r["symmetric_dirichlet"] == pytest.approx(4.0, abs=1e-12)
    assert r["flipped_fraction"] == 0.0
    assert r["overlap_fraction"] == 0.0  # the six squares lie side by side
    assert r["seam_length"] == pytest.approx(12 / np.sqrt(6))


def test_score_csv_has_the_documented_header_and_one_row(cli, cube_obj):
    result = cli("score", cube_obj, "--csv")
    assert result.exit_code == 0, result.output
    rows = list(csv.reader(io.StringIO(result.stdout)))
    assert rows[0] == SCORE_COLUMNS
    assert len(rows) == 2
    row = dict(zip(rows[0], rows[1]))
    assert row["islands"] == "6" and row["faces"] == "12" and row["ok"] == "True" and row["error"] == ""


def test_score_table_names_the_mesh(cli, cube_obj):
    result = cli("score", cube_obj)
    assert result.exit_code == 0, result.output
    assert "cube.obj" in result.output


@pytest.mark.parametrize("name, fmt", [("scores.json", "json"), ("scores.csv", "csv")])
def test_score_output_file_format_follows_its_extension(cli, cube_obj, out_dir, name, fmt):
    result = cli("score", cube_obj, "-o", out_dir / name)
    assert result.exit_code == 0, result.output
    text = (out_dir / name).read_text()
    if fmt == "json":
        assert json.loads(text)[0]["islands"] == 6
    else:
        assert text.splitlines()[0] == ",".join(SCORE_COLUMNS)
    assert files_under(out_dir) == [out_dir / name]


def _score_crashes_on_broken(mesh_path, *args, **kwargs):
    import faulthandler
    import os
    import signal

    from seamcrafter.jobs import score_file

    if "broken" in str(mesh_path):
        faulthandler.disable()  # pytest's would print the child's stack
        os.kill(os.getpid(), signal.SIGSEGV)
    return score_file(mesh_path, *args, **kwargs)


def test_score_workers_keep_the_order_and_a_crash_fails_that_mesh_only(cli, cube_obj, inputs, shapes, monkeypatch):
    V, F = shapes.icosphere(1)
    shapes.write_obj(inputs / "ball.obj", V, F, np.zeros((len(F), 3, 2)))
    serial = cli("score", inputs, "--json")
    assert serial.exit_code == 0, serial.output
    parallel = cli("score", inputs, "--json", "--workers", "2", "--limit-s", "60")
    assert parallel.exit_code == 0, parallel.output
    strip = [{k: v for k, v in r.items() if k != "seconds"} for r in json.loads(serial.stdout)]
    assert [{k: v for k, v in r.items() if k != "seconds"} for r in json.loads(parallel.stdout)] == strip
    assert [r["mesh"] for r in strip] == [str(inputs / "ball.obj"), str(cube_obj)]
    shapes.write_obj(inputs / "broken.obj", V, F, np.zeros((len(F), 3, 2)))
    monkeypatch.setattr("seamcrafter.cli.score.score_file", _score_crashes_on_broken)
    res = cli("score", inputs, "--json", "--workers", "2")
    assert res.exit_code == 1
    recs = {Path(r["mesh"]).name: r for r in json.loads(res.stdout)}
    assert recs["broken.obj"] == {"mesh": str(inputs / "broken.obj"), "ok": False,
                                  "error": "the process died (SIGSEGV)"}
    assert recs["cube.obj"]["ok"] and recs["cube.obj"]["islands"] == 6
    assert "error: " in res.stderr and "broken.obj: the process died (SIGSEGV)" in res.stderr


def test_unwrap_seams_from_uv_writes_mesh_and_preview_that_rescore_the_same(cli, cube_obj, out_dir, tmp_path):
    out, png = out_dir / "cube_uv.obj", out_dir / "cube_uv.png"
    result = cli("unwrap", cube_obj, "--seams-from-uv", "-o", out, "--preview", png)
    assert result.exit_code == 0, result.output
    assert f"{out}: 6 islands" in result.output
    assert files_under(out_dir) == [out, png]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from PIL import Image

    with Image.open(png) as im:
        # the layout square plus a legend strip, and a column of checker views as tall as both
        w, h = im.size
        assert h > 1024 and w == 1024 + h // 2
    rescored = cli("score", out, "--json")
    assert rescored.exit_code == 0, rescored.output
    r = json.loads(rescored.stdout)[0]
    assert r["islands"] == 6
    assert r["distortion"] == pytest.approx(0.0, abs=1e-9)
    assert r["flipped_fraction"] == 0.0 and r["overlap_fraction"] == 0.0
    # the new layout splits at exactly the same edges (compare by position: files may renumber)
    a, b = load_mesh(cube_obj), load_mesh(out)

    def seams_by_position(m):
        return {frozenset((tuple(m.V[i]), tuple(m.V[j]))) for i, j in uv_seam_edges(m.F, m.uv).tolist()}

    assert seams_by_position(a) == seams_by_position(b)
    assert b.uv.min() >= -1e-12 and b.uv.max() <= 1 + 1e-12  # (packing can overshoot 1 by an ulp)
    assert list(tmp_path.rglob("*.part")) == []


def test_unwrap_merge_glues_the_cubes_six_squares_back_and_only_takes_seams_away(cli, cube_obj, out_dir):
    out, seams_out = out_dir / "cube_merged.obj", out_dir / "left.seams.json"
    result = cli("unwrap", cube_obj, "--seams-from-uv", "--merge", "-o", out, "--seams-out", seams_out, "--json")
    assert result.exit_code == 0, result.output
    s = json.loads(result.output)
    # six flat squares glue into a net of fewer islands, still undistorted
    assert s["merges"] >= 1 and s["scores"]["islands"] < 6
    assert s["scores"]["distortion"] == pytest.approx(0.0, abs=1e-9)
    m = load_mesh(cube_obj)
    given = {tuple(e) for e in np.sort(uv_seam_edges(m.F, m.uv), axis=1).tolist()}
    left = {tuple(e) for e in np.sort(read_seams(seams_out).edges, axis=1).tolist()}
    assert left < given  # fewer seams, none new
    assert s["seam_edges_in"] == len(given) == 12


def test_unwrap_json_summary(cli, cube_obj, out_dir):
    result = cli("unwrap", cube_obj, "--seams-from-uv", "-o", out_dir / "c.glb", "--json")
    assert result.exit_code == 0, result.output
    s = json.loads(result.stdout)
    assert s["islands"] == 6 and s["faces"] == 12 and s["vertices"] == 8
    assert s["seam_edges_in"] == 12 and s["extra_cut_edges"] == 0
    assert s["scores"]["islands"] == 6
    assert load_mesh(out_dir / "c.glb").n_faces == 12


def test_unwrap_with_a_seams_file_cuts_there_and_records_the_cut(cli, inputs, out_dir, shapes):
    V, F, seam = shapes.cylinder(16, 4)
    mesh_path = shapes.write_obj(inputs / "tube.obj", V, F)
    mesh = load_mesh(mesh_path)
    # the seam given as one 3D segment along the vertical line at angle 0: x = 1, y = 0
    seams_path = inputs / "tube.seams.json"
    write_seams(seams_path, SeamSet.for_mesh(mesh, segments=[[[1, 0, 0], [1, 0, 2]]]))
    out, seams_out = out_dir / "tube_uv.obj", out_dir / "tube_cut.seams.json"
    result = cli("unwrap", mesh_path, "--seams", seams_path, "-o", out, "--seams-out", seams_out, "--json")
    assert result.exit_code == 0, result.output
    s = json.loads(result.stdout)
    assert s["islands"] == 1 and s["seam_edges_in"] == 4 and s["extra_cut_edges"] == 0
    cut = read_seams(seams_out)
    assert cut.mesh_fingerprint == mesh.fingerprint()
    line = {frozenset(map(tuple, mesh.V[e].round(9).tolist())) for e in cut.edges}
    assert line == {frozenset([(1.0, 0.0, z0), (1.0, 0.0, z1)]) for z0, z1 in [(0, .5), (.5, 1), (1, 1.5), (1.5, 2)]}


def test_unwrap_nests_two_l_shaped_islands_where_shelves_leave_them_apart(cli, inputs, out_dir, shapes):
    # a flat 3 x 2 grid cut into two L trominoes: each in a 2 x 2 box, the boxes side by side
    # fill 6 of a 4 x 4 square; nested (one turned half a turn) they make a 3 x 2 rectangle
    V, F = shapes.grid(3, 2)
    mesh_path = shapes.write_obj(inputs / "ells.obj", V, F)
    seams_path = inputs / "ells.seams.json"
    cuts = [[[2, 0, 0], [2, 1, 0]], [[1, 1, 0], [1, 2, 0]], [[1, 1, 0], [2, 1, 0]]]
    write_seams(seams_path, SeamSet.for_mesh(load_mesh(mesh_path), segments=cuts))
    scores = {}
    for packing in ("shelf", "nest"):
        out = out_dir / f"{packing}.obj"
        result = cli("unwrap", mesh_path, "--seams", seams_path, "-o", out, "--packing", packing, "--json")
        assert result.exit_code == 0, result.output
        scores[packing] = json.loads(result.stdout)["scores"]
    for s in scores.values():
        assert s["islands"] == 2 and s["distortion"] == pytest.approx(0.0, abs=1e-9) and s["overlap_fraction"] == 0.0
    assert scores["shelf"]["packing_fill"] < 0.4 < 0.6 < scores["nest"]["packing_fill"]


# ----------------------------------------------------------------------------------------------
# usage errors: exit 2
# ----------------------------------------------------------------------------------------------


def test_unwrap_needs_seams_or_seams_from_uv(cli, cube_obj, inputs, out_dir, tmp_path):
    result = cli("unwrap", cube_obj, "-o", out_dir / "x.obj")
    assert result.exit_code == 2
    assert "--seams" in result.output and "Traceback" not in result.output
    seams = inputs / "s.seams.json"
    write_seams(seams, SeamSet.for_mesh(load_mesh(cube_obj)))
    both = cli("unwrap", cube_obj, "--seams", seams, "--seams-from-uv", "-o", out_dir / "x.obj")
    assert both.exit_code == 2
    assert_nothing_written(tmp_path, out_dir)


@pytest.mark.parametrize("args", [["score", "--json", "--csv"], ["score", "--no-such-option"], ["unwrap"],
                                  ["no-such-command"]])
def test_bad_command_lines_exit_2(cli, cube_obj, args):
    result = cli(*args, cube_obj)  # ["unwrap", MESH] lacks the required -o
    assert result.exit_code == 2
    assert "Traceback" not in result.output


# ----------------------------------------------------------------------------------------------
# bad input: exit 1, one line naming the file, nothing written
# ----------------------------------------------------------------------------------------------


def make_bad_mesh(kind: str, inputs: Path) -> Path:
    rng = np.random.default_rng(0)
    if kind == "empty":
        p = inputs / "empty.obj"
        p.write_bytes(b"")
    elif kind == "text":
        p = inputs / "x.obj"
        p.write_text("Dear diary,\ntoday I did not write a mesh.\n")
    elif kind == "junk-glb":
        p = inputs / "x.glb"
        p.write_bytes(rng.bytes(600))
    elif kind == "nan":
        p = inputs / "nan.obj"
        p.write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
    elif kind == "no-faces":
        p = inputs / "points.obj"
        p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\n")
    elif kind == "junk-obj":  # a '#' before its first high byte: not to be taken for a comment
        p = inputs / "x.obj"
        p.write_bytes(bytes(range(256)) * 3)
    elif kind == "vt-range":
        p = inputs / "vt_range.obj"
        p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/4\n")
    elif kind == "vt-before-start":
        p = inputs / "vt_before.obj"
        p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/-4 2/-2 3/-1\n")
    elif kind == "missing":
        p = inputs / "missing.obj"
    else:
        raise AssertionError(kind)
    return p


BAD_MESHES = ["empty", "text", "junk-glb", "junk-obj", "nan", "no-faces", "vt-range", "vt-before-start", "missing"]


@pytest.mark.parametrize("kind", BAD_MESHES)
def test_unwrap_of_a_bad_mesh_fails_cleanly(cli, inputs, out_dir, tmp_path, kind):
    mesh = make_bad_mesh(kind, inputs)
    result = cli("unwrap", mesh, "--seams-from-uv", "-o", out_dir / "u.obj", "--preview", out_dir / "u.png")
    assert_one_line_failure(result, mesh.name)
    assert_nothing_written(tmp_path, out_dir)


@pytest.mark.parametrize("kind", BAD_MESHES)
def test_score_of_a_bad_mesh_fails_cleanly(cli, inputs, out_dir, tmp_path, kind):
    mesh = make_bad_mesh(kind, inputs)
    result = cli("score", mesh, "--json", "-o", out_dir / "scores.json", "--preview", out_dir / "p.png")
    assert_one_line_failure(result, mesh.name)
    assert_nothing_written(tmp_path, out_dir)


@pytest.mark.parametrize("kind, problem", [
    ("vt-range", "vt index 4 out of range on line 7 (the file has 3 'vt' lines)"),
    ("vt-before-start", "vt index -4 out of range on line 7 (3 'vt' lines before it)"),
    ("junk-obj", "not a readable OBJ mesh (binary data or unknown text encoding)"),
])
def test_score_of_a_bad_obj_says_what_is_wrong_in_one_line_on_stderr(cli, inputs, kind, problem):
    mesh = make_bad_mesh(kind, inputs)
    result = cli("score", mesh)
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    assert result.stdout == ""
    assert result.stderr.strip() == f"error: {mesh}: {problem}"


def test_score_of_an_obj_with_latin1_comments_and_names_succeeds(cli, inputs):
    p = inputs / "latin1.obj"
    p.write_bytes(b"# export\xe9 par Mod\xe8leur\nmtllib mat\xe9riaux.mtl\no pi\xe8ce\n"
                  b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
                  b"usemtl m\xe9tal\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    result = cli("score", p, "--json")
    assert result.exit_code == 0, result.output
    [record] = json.loads(result.stdout)
    assert record["ok"] is True and record["faces"] == 2 and record["islands"] == 1


def test_mesh_without_uvs_cannot_be_scored_or_reflattened(cli, inputs, out_dir, tmp_path, shapes):
    V, F = shapes.grid(2)
    mesh = shapes.write_obj(inputs / "plain.obj", V, F)
    assert_one_line_failure(cli("score", mesh), "plain.obj")
    assert_one_line_failure(cli("unwrap", mesh, "--seams-from-uv", "-o", out_dir / "u.obj"), "plain.obj")
    assert_nothing_written(tmp_path, out_dir)


def make_bad_seams(kind: str, cube_obj: Path, inputs: Path) -> Path:
    mesh = load_mesh(cube_obj)
    p = inputs / f"{kind}.seams.json"
    if kind == "unknown-edges":
        known = {tuple(e) for e in edge_topology(mesh.F).E.tolist()}
        non_edge = next((a, b) for a in range(8) for b in range(a + 1, 8) if (a, b) not in known)
        write_seams(p, SeamSet.for_mesh(mesh, edges=[non_edge]))
    elif kind == "other-mesh":
        other = Mesh(V=mesh.V * 2.0, F=mesh.F, source="big_cube.obj")
        write_seams(p, SeamSet.for_mesh(other, edges=[mesh.F[0, :2]]))
    elif kind == "not-json":
        p.write_text("edges: 1-2, 2-3\n")
    elif kind == "missing":
        pass
    else:
        raise AssertionError(kind)
    return p


BAD_SEAMS = ["unknown-edges", "other-mesh", "not-json", "missing"]


@pytest.mark.parametrize("kind", BAD_SEAMS)
def test_unwrap_with_a_bad_seams_file_fails_cleanly_naming_the_seams_file(cli, cube_obj, inputs, out_dir, tmp_path, kind):
    seams = make_bad_seams(kind, cube_obj, inputs)
    result = cli("unwrap", cube_obj, "--seams", seams, "-o", out_dir / "u.obj", "--preview", out_dir / "u.png",
                 "--seams-out", out_dir / "u.seams.json")
    assert_one_line_failure(result, seams.name)
    if kind == "other-mesh":
        assert "fingerprint" in result.output
    assert_nothing_written(tmp_path, out_dir)


@pytest.mark.parametrize("kind", BAD_SEAMS)
def test_score_with_a_bad_seams_file_names_the_seams_file(cli, cube_obj, inputs, kind):
    seams = make_bad_seams(kind, cube_obj, inputs)
    result = cli("score", cube_obj, "--seams", seams)
    assert_one_line_failure(result, seams.name)


@pytest.mark.parametrize("which", ["-o", "--preview", "--seams-out"])
def test_unwrap_to_an_unwritable_path_fails_before_writing_anything(cli, cube_obj, tmp_path, out_dir, which):
    blocker = out_dir / "blocker"
    blocker.parent.mkdir(parents=True)
    blocker.write_text("a regular file, not a folder")
    paths = {"-o": out_dir / "u.obj", "--preview": out_dir / "u.png", "--seams-out": out_dir / "u.seams.json"}
    paths[which] = blocker / paths[which].name  # a path "inside" a regular file
    args = ["unwrap", cube_obj, "--seams-from-uv"]
    for opt, p in paths.items():
        args += [opt, p]
    result = cli(*args)
    assert_one_line_failure(result, str(paths[which]))
    assert files_under(out_dir) == [blocker]  # in particular: no u.obj though -o itself was fine
    assert list(tmp_path.rglob("*.part")) == []


@pytest.mark.parametrize("late", [2, 3], ids=["preview", "seams-out"])
def test_unwrap_whose_late_write_fails_leaves_no_output_at_all(cli, cube_obj, tmp_path, out_dir, monkeypatch, late):
    # The mesh is written first, then the preview, then the seams; the disk "fills up" while
    # writing output number `late`. All outputs are written all-or-nothing, so none may remain.
    import errno
    import os

    import seamcrafter.io_util

    real_fsync = os.fsync
    calls = {"n": 0}

    def fsync_until_full(fd):
        calls["n"] += 1
        if calls["n"] == late:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_fsync(fd)

    monkeypatch.setattr(seamcrafter.io_util.os, "fsync", fsync_until_full)
    result = cli("unwrap", cube_obj, "--seams-from-uv", "-o", out_dir / "u.obj", "--preview", out_dir / "u.png",
                 "--seams-out", out_dir / "u.seams.json")
    assert_one_line_failure(result, "No space left")
    assert_nothing_written(tmp_path, out_dir)


def test_unwrap_to_an_unsupported_format_fails_cleanly(cli, cube_obj, tmp_path, out_dir):
    result = cli("unwrap", cube_obj, "--seams-from-uv", "-o", out_dir / "u.ply")
    assert_one_line_failure(result, "u.ply")
    assert_nothing_written(tmp_path, out_dir)


def test_score_to_an_unwritable_path_fails_cleanly(cli, cube_obj, tmp_path, out_dir):
    out_dir.mkdir()
    (out_dir / "blocker").write_text("x")
    result = cli("score", cube_obj, "--json", "-o", out_dir / "blocker" / "scores.json")
    assert_one_line_failure(result, "scores.json")
    assert files_under(out_dir) == [out_dir / "blocker"]


def test_internal_error_exits_3_with_one_line(cli, cube_obj, monkeypatch):
    import seamcrafter.jobs

    def broken(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(seamcrafter.jobs, "evaluate", broken)
    monkeypatch.delenv("SEAMCRAFT_DEBUG", raising=False)
    result = cli("score", cube_obj)
    assert result.exit_code == 3
    assert result.output.strip() == "error: internal error (RuntimeError: boom); set SEAMCRAFT_DEBUG=1 for details"


# ----------------------------------------------------------------------------------------------
# many meshes at once
# ----------------------------------------------------------------------------------------------


def test_scoring_a_folder_with_one_bad_file_reports_the_good_ones_and_exits_1(cli, inputs, shapes):
    V, F, names = shapes.cube()
    shapes.write_obj(inputs / "a_cube.obj", V, F, shapes.cube_six_layout(V, F, names))
    shapes.write_obj(inputs / "sub" / "c_net.obj", V, F, shapes.cube_cross_net(V, F, names))
    (inputs / "b_broken.obj").write_text("this is not a mesh\n")
    result = cli("score", inputs, "--json")
    assert result.exit_code == 1
    assert "Traceback" not in result.output
    records = {Path(r["mesh"]).name: r for r in json.loads(result.stdout)}
    assert set(records) == {"a_cube.obj", "b_broken.obj", "c_net.obj"}
    assert records["a_cube.obj"]["ok"] and records["a_cube.obj"]["islands"] == 6
    assert records["c_net.obj"]["ok"] and records["c_net.obj"]["islands"] == 1
    bad = records["b_broken.obj"]
    assert bad["ok"] is False and bad["error"]
    assert f"error: {inputs / 'b_broken.obj'}: " in result.stderr


def test_scoring_an_empty_folder_fails_cleanly(cli, tmp_path):
    (tmp_path / "nothing").mkdir()
    assert_one_line_failure(cli("score", tmp_path / "nothing"), "nothing")


def test_scoring_a_folder_writes_one_preview_per_mesh(cli, inputs, out_dir, shapes):
    V, F, names = shapes.cube()
    uv = shapes.cube_six_layout(V, F, names)
    shapes.write_obj(inputs / "a" / "m.obj", V, F, uv)
    shapes.write_obj(inputs / "b" / "m.obj", V, F, uv)
    result = cli("score", inputs, "--json", "--preview", out_dir)
    assert result.exit_code == 0, result.output
    assert len(files_under(out_dir)) == 2


def test_every_command_is_listed_and_loads_by_its_name(cli):
    from seamcrafter.cli.main import COMMANDS, main

    help_text = cli("--help").output
    for name in COMMANDS:
        cmd = main.get_command(None, name)
        assert cmd is not None and cmd.name == name
        assert f"\n  {name} " in help_text  # the group's help lists it
    result = cli("no-such-command")
    assert result.exit_code == 2 and "No such command" in result.output


def test_top_level_help_loads_no_command_and_no_numeric_library():
    # `seamcraft --help` in a fresh interpreter: commands are imported when run, not to list them
    import subprocess
    import sys

    code = ("import sys\nfrom seamcrafter.cli.main import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'scipy', 'torch', 'trimesh', 'igl')"
            " or m.startswith('seamcrafter.cli.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "['seamcrafter.cli.main']"


# ----------------------------------------------------------------------------------------------
# outputs that are not regular files: written through, never replaced
# ----------------------------------------------------------------------------------------------


def char_device(path, minor):
    """A character device node like /dev/null (minor 3) or /dev/full (minor 7) in the test's
    folder: the real ones must not be put at risk by a test of code that could replace them."""
    import os
    import stat

    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, minor))
    except OSError as exc:
        pytest.skip(f"can't make a device node here ({exc})")
    return path


def test_score_output_to_a_full_device_exits_1_and_leaves_the_device(cli, cube_obj, tmp_path):
    import os
    import stat

    full = char_device(tmp_path / "full", 7)
    result = cli("score", cube_obj, "--json", "-o", full)
    assert_one_line_failure(result, "No space left")
    assert str(full) in result.output
    assert stat.S_ISCHR(os.stat(full).st_mode)
    assert list(tmp_path.rglob("*.part")) == []


@pytest.mark.parametrize("kind", ["device", "fifo", "symlink"])
def test_score_output_to_a_device_fifo_or_symlink_is_written_through(cli, cube_obj, tmp_path, kind):
    import os
    import stat
    import threading

    got = []
    if kind == "device":
        target = char_device(tmp_path / "null", 3)
    elif kind == "fifo":
        target = tmp_path / "pipe"
        os.mkfifo(target)
        reader = threading.Thread(target=lambda: got.append(open(target, "rb").read()))
        reader.start()
    else:
        real = tmp_path / "kept" / "scores.json"
        real.parent.mkdir()
        real.write_text("[]")
        target = tmp_path / "link.json"
        target.symlink_to(real)
    result = cli("score", cube_obj, "--json", "-o", target)
    assert result.exit_code == 0, result.output
    if kind == "device":
        assert stat.S_ISCHR(os.stat(target).st_mode)
    elif kind == "fifo":
        reader.join(10)
        assert stat.S_ISFIFO(os.stat(target).st_mode)
        assert json.loads(got[0])[0]["islands"] == 6
    else:
        assert target.is_symlink() and os.readlink(target) == str(real)
        assert json.loads(real.read_text())[0]["islands"] == 6
    assert list(tmp_path.rglob("*.part")) == []


def test_score_output_dash_and_dev_stdout_stream(cli, cube_obj, tmp_path, monkeypatch):
    import subprocess
    import sys

    monkeypatch.chdir(tmp_path)
    result = cli("score", cube_obj, "--json", "-o", "-")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)[0]["islands"] == 6
    assert not (tmp_path / "-").exists()
    seamcraft = Path(sys.executable).with_name("seamcraft")
    piped = subprocess.run([str(seamcraft), "score", str(cube_obj), "--csv", "-o", "/dev/stdout"],
                           capture_output=True, text=True, timeout=120)
    assert piped.returncode == 0, piped.stderr
    assert piped.stdout.splitlines()[0] == ",".join(SCORE_COLUMNS)


def test_unwrap_whose_preview_goes_to_a_full_device_writes_no_mesh(cli, cube_obj, tmp_path, out_dir):
    full = char_device(tmp_path / "full", 7)
    result = cli("unwrap", cube_obj, "--seams-from-uv", "-o", out_dir / "u.obj", "--preview", full)
    assert_one_line_failure(result, "No space left")
    assert_nothing_written(tmp_path, out_dir)


# ----------------------------------------------------------------------------------------------
# temp files a killed run left
# ----------------------------------------------------------------------------------------------


def test_a_rerun_removes_the_temp_files_of_a_killed_run_but_not_a_live_runs(cli, cube_obj, tmp_path, out_dir, shapes):
    import os
    import subprocess
    import sys

    from seamcrafter import io_util

    host = io_util._HOST
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        out_dir.mkdir()
        left = [f".cube.obj.{dead.pid}@{host}.a1b2c3d4.part", f".cube.seams.json.{dead.pid}@{host}.e5f6g7h8.part",
                f".cube.png.{dead.pid}@{host}.i9j0k1l2.part"]
        stays = [f".cube.obj.{live.pid}@{host}.m3n4o5p6.part"]
        for n in left + stays:
            (out_dir / n).write_bytes(b"half a file")
        result = cli("predict", cube_obj, "-o", out_dir)
        assert result.exit_code == 0, result.output
        assert sorted(p.name for p in out_dir.glob(".*.part")) == stays
        # unwrap and score do the same beside their outputs
        u = out_dir / "u.obj"
        (out_dir / f".u.obj.{dead.pid}@{host}.q7r8s9t0.part").write_bytes(b"x")
        (out_dir / f".s.json.{dead.pid}@{host}.u1v2w3x4.part").write_bytes(b"x")
        assert cli("unwrap", cube_obj, "--seams-from-uv", "-o", u).exit_code == 0
        assert cli("score", cube_obj, "--json", "-o", out_dir / "s.json").exit_code == 0
        assert sorted(p.name for p in out_dir.glob(".*.part")) == stays
        assert os.path.getsize(u) > 0
    finally:
        live.kill()
        live.wait()


# ----------------------------------------------------------------------------------------------
# Ctrl-C, and runs side by side (real processes)
# ----------------------------------------------------------------------------------------------


def _default_sigint():  # pragma: no cover - runs in the forked child
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _seamcraft(*args, **kwargs):
    """``seamcraft ARGS`` as a child process, with SIGINT at its default disposition: a suite
    run in the background by a shell without job control (``make test &``, CI) inherits SIGINT
    ignored, and a command started that way rightly ignores Ctrl-C -- the Ctrl-C tests saw exit
    0 there."""
    import subprocess
    import sys

    exe = Path(sys.executable).with_name("seamcraft")
    return subprocess.Popen([str(exe), *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint, **kwargs)


def _processes_of_group(pgid):
    """(pid, parent pid) of the live (not zombie) processes in process group ``pgid``."""
    import os

    found = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                text = fh.read()
        except OSError:
            continue
        state, ppid, pgrp = text[text.rindex(")") + 2:].split()[:3]
        if int(pgrp) == pgid and state != "Z":
            found.append((int(d), int(ppid)))
    return found


def _wait_until(check, timeout):
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return True
        time.sleep(0.02)
    return check()


def _balls(inputs, shapes, n, level=3):
    V, F = shapes.icosphere(level)
    return [shapes.write_obj(inputs / f"ball{k}.obj", V * (1 + k / 10), F) for k in range(n)]


def test_error_output_ends_with_its_line_and_no_blank_one(cli, cube_obj, inputs, out_dir):
    # predict and score of many show a progress bar while they work; off a terminal they show
    # none, and leave no empty line after the errors
    bad = make_bad_mesh("text", inputs)
    for args in (["predict", bad, cube_obj, "-o", out_dir], ["score", inputs]):
        result = cli(*args)
        assert result.exit_code == 1
        assert result.stderr.endswith("\n") and not result.stderr.endswith("\n\n"), repr(result.stderr)
        assert result.stderr.startswith("error: ") and len(result.stderr.splitlines()) == 1


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")
@pytest.mark.parametrize("to", ["parent", "group"])
def test_ctrl_c_exits_130_with_one_line_and_leaves_no_worker_and_nothing_half(inputs, out_dir, shapes, to):
    import os
    import signal
    import time

    from PIL import Image

    # work for several rounds of the two workers, so that the signal lands while meshes are in
    # progress even when this machine is slow to notice the first one (a run that has ended is a
    # zombie the signal does nothing to: exit 0)
    n = 6
    _balls(inputs, shapes, n, level=4)
    run = _seamcraft("predict", inputs, "-o", out_dir, "--workers", "2", start_new_session=True)
    try:
        # started: the parent has forked the meshes' workers, which are computing
        assert _wait_until(lambda: any(ppid == run.pid for _, ppid in _processes_of_group(run.pid)), 60)
        time.sleep(0.1)
        assert run.poll() is None, "the run ended before it could be interrupted: give it more work"
        if to == "parent":
            os.kill(run.pid, signal.SIGINT)
        else:  # as a terminal's Ctrl-C does: every process of the group
            os.killpg(run.pid, signal.SIGINT)
        out, err = run.communicate(timeout=60)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
    assert run.returncode == 130, err
    assert err.splitlines() == ["interrupted"], err
    assert _wait_until(lambda: not _processes_of_group(run.pid), 10), _processes_of_group(run.pid)
    # what was recorded is whole lines of meshes whose outputs are there; what was written is whole
    from seamcrafter.jobs import PREDICT_MANIFEST

    manifest = out_dir / PREDICT_MANIFEST
    text = manifest.read_text() if manifest.exists() else ""
    assert text == "" or text.endswith("\n")
    for line in text.splitlines():
        assert all(Path(p).is_file() for p in json.loads(line)["record"]["outputs"].values())
    for p in out_dir.glob("*.obj"):
        assert load_mesh(p).n_faces == 5120
    for p in out_dir.glob("*.seams.json"):
        read_seams(p)
    for p in out_dir.glob("*.png"):
        with Image.open(p) as im:
            im.load()
    again = _seamcraft("predict", inputs, "-o", out_dir)
    out, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    assert err == ""
    assert sorted(p.name for p in out_dir.iterdir()) == sorted(
        [PREDICT_MANIFEST] + [f"ball{k}.{ext}" for k in range(n) for ext in ("obj", "png", "seams.json")])


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")
def test_two_runs_into_one_folder_share_the_meshes(inputs, out_dir, shapes):
    from seamcrafter.jobs import PREDICT_MANIFEST

    _balls(inputs, shapes, 4)
    runs = [_seamcraft("predict", inputs, "-o", out_dir, "--json", "--no-preview", start_new_session=True)]
    try:
        # the second starts while the first is on its meshes (it has forked a mesh's worker)
        assert _wait_until(lambda: any(ppid == runs[0].pid for _, ppid in _processes_of_group(runs[0].pid)), 60)
        runs.append(_seamcraft("predict", inputs, "-o", out_dir, "--json", "--no-preview"))
        outs = [run.communicate(timeout=300) for run in runs]
    finally:
        for run in runs:
            if run.poll() is None:
                run.kill()
                run.wait()
    first, second = runs
    for run, (_, err) in zip((first, second), outs):
        assert run.returncode == 0, err
    # each mesh computed once: one line in the folder's record per mesh; each run reports all
    lines = (out_dir / PREDICT_MANIFEST).read_text().splitlines()
    assert sorted(json.loads(x)["stem"] for x in lines) == [f"ball{k}" for k in range(4)]
    for out, _ in outs:
        recs = [json.loads(x) for x in out.splitlines()]
        assert sorted(Path(r["mesh"]).name for r in recs) == [f"ball{k}.obj" for k in range(4)]
        assert all(r["ok"] for r in recs)
    computed = [not r.get("resumed") for out, _ in outs for r in map(json.loads, out.splitlines())]
    assert sum(computed) == 4
    assert sorted(p.name for p in out_dir.iterdir()) == sorted(
        [PREDICT_MANIFEST] + [f"ball{k}.{ext}" for k in range(4) for ext in ("obj", "seams.json")])
