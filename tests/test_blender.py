"""The Blender add-on (integrations/blender): its mapping between Blender's mesh and seamcraft's
(plain numpy, always run), and the add-on itself run headless in Blender's Python (the ``bpy``
module, in a venv of its own: ``make blender-venv``; skipped where it is absent)."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from seamcrafter.mesh import weld

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "integrations" / "blender"))
import seamcraft_blender as addon  # noqa: E402

CORPUS = ROOT / ".." / "shared" / "corpus"


def test_the_add_ons_weld_is_seamcrafts():
    rng = np.random.default_rng(5)
    pos = rng.integers(0, 4, size=(60, 3)).astype(np.float64)  # many repeats
    pos[::7] *= -0.0  # -0.0 welds with 0.0
    faces = np.arange(60).reshape(-1, 3)
    V, F = weld(pos, faces)
    w = addon.weld_map(pos)
    np.testing.assert_array_equal(w[faces], F)
    np.testing.assert_array_equal(V[w], pos + 0.0)


def test_triangles_whose_corners_weld_together_are_dropped_as_seamcraft_drops_them():
    pos = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0]])  # vertex 3 sits on vertex 1
    tris = np.array([[0, 1, 2], [0, 1, 3], [2, 3, 0]])
    np.testing.assert_array_equal(addon.kept_triangles(tris, addon.weld_map(pos)), [True, False, True])


def test_seams_are_marked_on_the_edges_whose_welded_ends_they_join():
    welded = np.array([0, 1, 2, 3, 1])  # vertex 4 is a second copy of 1
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 2], [0, 2]])
    flags = addon.seam_edge_flags(edges, welded, np.array([[2, 1], [0, 3]]))
    np.testing.assert_array_equal(flags, [False, True, False, True, True, False])


def test_a_seam_through_a_quad_goes_round_its_shorter_side():
    # a kite: 0 (0,0), 1 (1,0.1) near, 2 (2,0), 3 (1,3) far; the diagonal 0-2 inside it
    pos = np.array([[0.0, 0, 0], [1, 0.1, 0], [2, 0, 0], [1, 3, 0], [3, 3, 0]])
    welded = np.arange(5)
    quads = [[0, 1, 2, 3], [2, 4, 3]]
    seams, moved = addon.seams_onto_polygon_edges(np.array([[2, 0], [3, 4]]), welded, quads, pos)
    assert moved == 1
    assert seams.tolist() == [[0, 1], [1, 2], [3, 4]]  # 0-1-2 (2.01) rather than 0-3-2 (6.3)
    # a polygon edge stays as it is; a pair of no polygon (no such edge) is left for seamcraft to refuse
    same, none = addon.seams_onto_polygon_edges(np.array([[0, 1], [0, 4]]), welded, quads, pos)
    assert none == 0 and same.tolist() == [[0, 1], [0, 4]]


def test_loop_uvs_come_from_the_triangles_and_a_polygon_split_inside_is_counted():
    # one quad, loops 0..3, Blender's triangulation (0, 1, 2), (0, 2, 3)
    tri_loops = np.array([[0, 1, 2], [0, 2, 3]])
    same = np.array([[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]]], dtype=float)
    uv, torn = addon.loop_uvs(4, tri_loops, np.array([True, True]), same)
    np.testing.assert_array_equal(uv, [[0, 0], [1, 0], [1, 1], [0, 1]])
    assert len(torn) == 0
    split = same.copy()
    split[1, 1] = [5, 5]  # the second triangle's copy of loop 2 lies elsewhere: a cut inside the quad
    _, torn = addon.loop_uvs(4, tri_loops, np.array([True, True]), split)
    assert len(torn) == 1


def test_the_add_on_reads_seamcrafts_unwrapped_obj(cli, shapes, tmp_path):
    V, F = shapes.icosphere(1)
    path = shapes.write_obj(tmp_path / "ball.obj", V, F)
    out = tmp_path / "out"
    result = cli("predict", path, "-o", out, "--no-preview")
    assert result.exit_code == 0, result.output
    from seamcrafter.mesh import load_mesh

    corner = addon.read_obj_corner_uvs(out / "ball.obj")
    np.testing.assert_array_equal(corner, load_mesh(out / "ball.obj").uv)


def _bpy_python():
    exe = os.environ.get("SEAMCRAFT_BPY_PYTHON") or str(ROOT / ".blender-venv" / "bin" / "python")
    if not Path(exe).exists():
        return None
    ok = subprocess.run([exe, "-c", "import bpy"], capture_output=True).returncode == 0
    return exe if ok else None


BPY = _bpy_python()
needs_bpy = pytest.mark.skipif(BPY is None, reason="no bpy (make blender-venv, or SEAMCRAFT_BPY_PYTHON)")


def _seamcraft() -> str:
    exe = Path(sys.executable).with_name("seamcraft")
    return str(exe) if exe.exists() else shutil.which("seamcraft")


def _check(mesh: str, *extra) -> dict:
    done = subprocess.run([BPY, str(ROOT / "integrations" / "blender" / "check_addon.py"), mesh, _seamcraft(), *extra],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads([x for x in done.stdout.splitlines() if x.startswith("{")][-1])


@needs_bpy
def test_blender_predict_seams_on_a_corpus_mesh_marks_the_seams_file_and_predicts_islands(tmp_path):
    mesh = CORPUS / "quaternius_showcase__rock.obj"
    if not mesh.exists():
        mesh = ROOT / "examples" / "spot.obj"
    r = _check(str(mesh))
    assert r["operator"] == ["FINISHED"]
    assert r["uv_maps_after"] == r["uv_maps_before"] + ["seamcraft"] and r["active_uv_map"] == "seamcraft"
    assert r["marked_seams"] > 0 and r["marked_equal_seams_file"]
    assert r["islands_blender"] == r["islands_predict"]
    assert r["torn_polygons"] == 0


@needs_bpy
def test_blender_predict_seams_on_quads_installed_from_the_zip(tmp_path):
    # Blender's own monkey (quads): seams through a quad are moved onto its edges and the UVs
    # made again along them, so the marked seams and the UV map still agree
    zip_path = ROOT / "dist" / "seamcraft_blender.zip"
    extra = ("--zip", str(zip_path)) if zip_path.exists() else ()
    r = _check("primitive:monkey", *extra)
    assert r["operator"] == ["FINISHED"]
    assert r["marked_equal_seams_file"] and r["islands_blender"] == r["islands_predict"]
    assert r["torn_polygons"] == 0
