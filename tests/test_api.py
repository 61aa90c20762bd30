"""``seamcrafter.predict`` for pipelines: a trimesh in, seams, an unwrapped trimesh and scores out."""

import numpy as np
import pytest
import trimesh

import seamcrafter
from seamcrafter.api import as_mesh
from seamcrafter.errors import MeshError
from seamcrafter.jobs import predict_file
from seamcrafter.mesh import load_mesh
from seamcrafter.seams import read_seams
from seamcrafter.topology import uv_islands


def test_predict_on_a_trimesh_cube_gives_one_flat_island_and_a_textured_trimesh(shapes):
    V, F, _ = shapes.cube()
    # a trimesh as a pipeline holds it: the cube's faces with their corners unshared, as an
    # OBJ without indices would load -- predict welds them back
    tm = trimesh.Trimesh(vertices=V[F].reshape(-1, 3), faces=np.arange(3 * len(F)).reshape(-1, 3), process=False)
    r = seamcrafter.predict(tm)
    assert len(r.V) == 8 and len(r.F) == 12
    assert r.scores.islands == 1 and r.scores.distortion < 1e-9 and r.scores.flipped_fraction == 0
    # a net of the cube keeps 5 of its 12 edges joining its 6 squares (a tree): the other 7 are seams
    assert r.seam_edges.shape == (7, 2)
    assert r.seam_segments.shape == (7, 2, 3)
    out = r.unwrapped
    assert isinstance(out, trimesh.Trimesh) and isinstance(out.visual, trimesh.visual.TextureVisuals)
    assert out.visual.uv.shape == (len(out.vertices), 2) and len(out.faces) == 12
    # the 7 seams form a tree over the 8 vertices; cut open, a vertex on d seams becomes d
    # corners of the net: 2 * 7 = 14 in all
    assert len(out.vertices) == 14
    assert np.all((out.visual.uv >= 0) & (out.visual.uv <= 1))
    # each UV corner matches the per-corner UVs it came from
    np.testing.assert_array_equal(out.visual.uv[out.faces], r.uv)
    np.testing.assert_allclose(out.vertices[out.faces], r.V[r.F])


def test_predict_takes_arrays_and_options_by_name_and_refuses_unknown_ones(shapes):
    V, F = shapes.icosphere(2)
    loose = seamcrafter.predict(V, F, workers=1)
    tight = seamcrafter.predict(V, F, target_distortion=0.01, workers=1)
    assert tight.scores.distortion < loose.scores.distortion
    assert uv_islands(loose.F, loose.uv)[0] == loose.scores.islands
    with pytest.raises(TypeError, match="target_distorsion"):
        seamcrafter.predict(V, F, target_distorsion=0.01)
    with pytest.raises(TypeError):
        seamcrafter.predict("not a mesh".split())


@pytest.mark.parametrize("bad, why", [
    (lambda V, F: (V, F[:0]), "no faces"),
    (lambda V, F: (np.where(np.arange(len(V))[:, None] == 0, np.nan, V), F), "NaN"),
    (lambda V, F: (V, F + len(V)), "don't exist"),
    (lambda V, F: (V[:, :2], F), "(n, 3)"),
])
def test_unusable_arrays_raise_mesh_errors(shapes, bad, why):
    V, F = shapes.icosphere(1)
    with pytest.raises(MeshError, match=why if why != "(n, 3)" else r"\(n, 3\)"):
        as_mesh(*bad(V, F))


def test_the_cli_writes_what_the_api_returns(shapes, tmp_path):
    V, F = shapes.icosphere(2)
    path = shapes.write_obj(tmp_path / "ball.obj", V, F)
    r = seamcrafter.predict(path, workers=1)
    rec = predict_file(path, tmp_path / "out", preview=False)
    written = load_mesh(rec["outputs"]["mesh"])
    np.testing.assert_array_equal(written.uv.astype(np.float32), r.uv.astype(np.float32))
    assert rec["islands"] == r.scores.islands
    seams = read_seams(rec["outputs"]["seams"])
    assert len(seams.edges) == len(r.seam_edges)
