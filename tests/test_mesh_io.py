"""Meshes on disk: write_mesh -> load_mesh round trips (OBJ, GLB), welding, load errors."""

import numpy as np
import pytest

from seamcrafter.errors import MeshError, OutputError
from seamcrafter.mesh import (
    Mesh,
    _glb_uv_read,
    _glb_uv_stored,
    _uv_area_sign,
    close_vertices,
    float32_safe_uv,
    load_mesh,
    weld,
    write_mesh,
)
from seamcrafter.metrics import evaluate
from seamcrafter.topology import uv_islands, uv_seam_edges


def layouts(shapes):
    """(name, V, F, uv) meshes with seams: both cube layouts and a grid with a slit."""
    V, F, names = shapes.cube()
    out = [("cube-six", V, F, shapes.cube_six_layout(V, F, names)),
           ("cube-net", V, F, shapes.cube_cross_net(V, F, names))]
    # 3 x 3 grid, non-round coordinates, with its UV split along the middle column (x < 1.5 vs > 1.5)
    Vg, Fg = shapes.grid(3, spacing=0.37)
    uv = shapes.xy_uv(Vg, Fg) * 1.3
    right = Vg[Fg].mean(axis=1)[:, 0] > 1.5 * 0.37
    uv[right] += [0.25, 0.0]
    out.append(("grid-slit", Vg, Fg, uv))
    return out


def position_keyed_seams(V, F, uv):
    """Seam edges as sets of their two endpoint positions (float32, as GLB stores them)."""
    P = np.asarray(V, dtype=np.float32)
    return {frozenset((tuple(P[a].tolist()), tuple(P[b].tolist()))) for a, b in uv_seam_edges(F, uv).tolist()}


@pytest.mark.parametrize("i", range(3), ids=["cube-six", "cube-net", "grid-slit"])
def test_obj_round_trip_keeps_mesh_uvs_seams_and_islands_exactly(tmp_path, shapes, i):
    name, V, F, uv = layouts(shapes)[i]
    p = tmp_path / f"{name}.obj"
    write_mesh(Mesh(V=V, F=F, uv=uv), p)
    back = load_mesh(p)
    # the OBJ writer uses repr floats: everything comes back bit-identical, in the same order
    assert np.array_equal(back.V, V)
    assert np.array_equal(back.F, F)
    assert np.array_equal(back.uv, uv)
    assert shapes.edge_set(uv_seam_edges(back.F, back.uv)) == shapes.edge_set(uv_seam_edges(F, uv))
    n0, lab0 = uv_islands(F, uv)
    n1, lab1 = uv_islands(back.F, back.uv)
    assert n0 == n1
    assert np.array_equal(lab0, lab1)
    assert back.fingerprint() == Mesh(V=V, F=F).fingerprint()
    assert not list(tmp_path.glob("*.part"))


@pytest.mark.parametrize("i", range(3), ids=["cube-six", "cube-net", "grid-slit"])
def test_glb_round_trip_keeps_seams_and_islands(tmp_path, shapes, i):
    name, V, F, uv = layouts(shapes)[i]
    p = tmp_path / f"{name}.glb"
    write_mesh(Mesh(V=V, F=F, uv=uv), p)
    back = load_mesh(p)
    assert back.n_vertices == len(V) and back.n_faces == len(F)
    # GLB stores float32; compare seams by their endpoint positions
    assert position_keyed_seams(back.V, back.F, back.uv) == position_keyed_seams(V, F, uv)
    n0, lab0 = uv_islands(F, uv)
    n1, lab1 = uv_islands(back.F, back.uv)
    assert n0 == n1
    assert shapes.partition(lab0) == shapes.partition(lab1)  # face order is kept
    assert np.allclose(back.uv, uv, atol=1e-6)


def test_glb_round_trip_keeps_vertex_order_and_fingerprint(tmp_path):
    # two triangles of a unit square: F = [[0, 1, 3], [0, 3, 2]] meets vertex 3 before vertex 2
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float)
    F = np.array([[0, 1, 3], [0, 3, 2]])
    mesh = Mesh(V=V, F=F, uv=V[:, :2][F])
    write_mesh(mesh, tmp_path / "sq.glb")
    back = load_mesh(tmp_path / "sq.glb")
    assert np.array_equal(back.V, V)
    assert np.array_equal(back.F, F)
    assert back.fingerprint() == mesh.fingerprint()


def _needle_square(t, e):
    """A unit square's two triangles (0, 1, 2), (0, 2, 3); in UV, the second is a needle: its
    apex sits e off the diagonal at t along it, on the side that keeps it positive."""
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    a, c = np.array([0.1, 0.1]), np.array([0.9, 0.9])
    apex = a + t * (c - a) + e * np.array([-1.0, 1.0])
    W = np.array([a, [0.9, 0.1], c, apex])  # one wedge per vertex: one island
    return V, F, W


def _flips_in_float32(F, W):
    return _uv_area_sign(_glb_uv_read(_glb_uv_stored(W)), F) != _uv_area_sign(W, F)


def test_glb_keeps_a_needle_uv_triangle_unflipped(tmp_path):
    # the apex is 2e-8 off the diagonal (altitude/length 7e-8: not degenerate at 1e-8), under
    # float32's step at 0.5 (6e-8): rounding puts it on or across the diagonal. Pick a spot
    # where it lands across, so the test shows the nudge doing its job
    rng = np.random.default_rng(0)
    for t in rng.uniform(0.2, 0.8, 200):
        V, F, W = _needle_square(t, 2e-8)
        if _flips_in_float32(F, W)[1] and _uv_area_sign(_glb_uv_read(_glb_uv_stored(W)), F)[1] < 0:
            break
    else:
        pytest.fail("no float32 flip found to test with")
    assert evaluate(V, F, W[F]).scores.flipped_fraction == 0.0
    safe = float32_safe_uv(F, W)
    assert not _flips_in_float32(F, safe).any()
    assert np.abs(safe - W).max() < 1e-6  # a few float32 steps, at the apex only
    assert np.array_equal(safe[:3], W[:3])
    write_mesh(Mesh(V=V, F=F, uv=W[F]), tmp_path / "needle.glb")
    back = load_mesh(tmp_path / "needle.glb")
    s = evaluate(back.V, back.F, back.uv).scores
    assert s.flipped_fraction == 0.0 and s.zero_area_uv_faces == 0
    assert np.allclose(back.uv, W[F], atol=1e-6)


def test_float32_safe_uv_leaves_well_shaped_and_zero_area_triangles_alone(shapes):
    V, F = shapes.grid(4, spacing=0.2)
    W = V[:, :2] * 0.9 + 0.05
    assert np.array_equal(float32_safe_uv(F, W), W)
    W[F[0, 2]] = (W[F[0, 0]] + W[F[0, 1]]) / 2  # face 0 now has zero area: nothing to keep
    assert _uv_area_sign(W, F)[0] == 0
    assert np.array_equal(float32_safe_uv(F, W), W)


def test_weld_within_a_distance_joins_round_off_copies_only():
    # a unit square's two triangles as a soup: the diagonal's ends copied, 1e-9 apart
    P = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [1e-9, 0, 0], [1, 1 + 1e-9, 0], [0, 1, 0]], float)
    faces = np.array([[0, 1, 2], [3, 4, 5]])
    V, F = weld(P, faces)
    assert len(V) == 6  # by value, nothing is shared
    V, F = weld(P, faces, distance=1e-6)
    assert len(V) == 4
    assert np.array_equal(V, P[[0, 1, 2, 5]])  # each cluster at its first vertex
    assert np.array_equal(F, [[0, 1, 2], [0, 2, 3]])
    # clusters join transitively: 0 - 1e-7 - 2e-7 is one vertex at distance 1.5e-7, 1.0 stays
    assert close_vertices(np.array([[0, 0, 0], [1e-7, 0, 0], [2e-7, 0, 0], [1, 0, 0]], float), 1.5e-7).tolist() == [0, 0, 0, 3]
    assert close_vertices(P, 0.0).tolist() == list(range(6))


def test_load_mesh_welds_a_soup_within_a_share_of_the_diagonal_and_says_so(tmp_path, shapes):
    V, F = shapes.grid(3)
    rng = np.random.default_rng(1)
    soup = V[F].reshape(-1, 3) + rng.normal(scale=1e-9, size=(3 * len(F), 3))
    p = shapes.write_obj(tmp_path / "soup.obj", soup, np.arange(3 * len(F)).reshape(-1, 3))
    assert load_mesh(p).n_vertices == 3 * len(F)
    m = load_mesh(p, weld_distance=1e-6)
    assert m.n_vertices == len(V) and m.n_faces == len(F)
    assert m.notes == [f"welded {3 * len(F) - len(V)} vertices into others closer than 1e-06 of the diagonal"]
    assert np.abs(np.sort(m.V, axis=0) - np.sort(V, axis=0)).max() < 1e-8  # moved by round-off only


def test_mesh_without_uv_round_trips_through_obj_without_uv(tmp_path, shapes):
    V, F = shapes.grid(2)
    write_mesh(Mesh(V=V, F=F), tmp_path / "plain.obj")
    back = load_mesh(tmp_path / "plain.obj")
    assert np.array_equal(back.V, V) and np.array_equal(back.F, F)
    assert not back.has_uv()


def test_obj_with_uvs_on_some_faces_keeps_them(tmp_path):
    # faces 0 and 1 (a unit square) have vt, face 2 has none
    text = ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nv 2 0 0\n"
            "vt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\n"
            "f 1/1 2/2 4/4\nf 1/1 4/4 3/3\nf 2 5 4\n")
    p = tmp_path / "partial.obj"
    p.write_text(text)
    mesh = load_mesh(p)
    assert mesh.uv is not None
    assert mesh.uv[:2].tolist() == [[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]]]
    assert np.isnan(mesh.uv[2]).all()
    s = evaluate(mesh.V, mesh.F, mesh.uv).scores
    assert s.uv_coverage == pytest.approx(2 / 3)
    assert s.islands == 1


def test_duplicate_positions_are_welded_into_one_vertex(tmp_path):
    # vertex lines 1 and 4 are the same point (one written as -0): the two triangles share edge 1-2
    text = ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv -0 0 -0\nv 0 1 0\n"
            "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
            "f 1/1 2/2 3/3\nf 4/1 3/3 5/4\n")
    p = tmp_path / "dup.obj"
    p.write_text(text)
    mesh = load_mesh(p)
    assert mesh.n_vertices == 4
    assert mesh.F.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert uv_islands(mesh.F, mesh.uv)[0] == 1


def test_face_collapsed_by_welding_is_dropped_and_counted(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 0 0\nf 1 2 3\nf 1 2 4\n"  # face 2 uses the point (1,0,0) twice
    p = tmp_path / "collapsed.obj"
    p.write_text(text)
    mesh = load_mesh(p)
    assert mesh.n_faces == 1 and mesh.dropped_faces == 1


def test_quads_arrive_triangulated(tmp_path):
    p = tmp_path / "quad.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3 4/4\n")
    mesh = load_mesh(p)
    assert mesh.n_faces == 2
    s = evaluate(mesh.V, mesh.F, mesh.uv).scores
    assert s.islands == 1 and s.distortion == pytest.approx(0.0, abs=1e-12)


# one unit square, two triangles, its own UVs: what every encoding case below must read back
SQUARE = b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
SQUARE_FACES = b"f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n"


def assert_is_the_square(mesh):
    assert mesh.V.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    assert mesh.F.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert mesh.uv.tolist() == [[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]]]


@pytest.mark.parametrize("content", [
    b"# export\xe9 par Mod\xe8leur 3.1, \xa9 2004\n" + SQUARE + SQUARE_FACES,  # Latin-1 comment
    b"mtllib mat\xe9riaux.mtl\n" + SQUARE + b"usemtl m\xe9tal\n" + SQUARE_FACES,  # names of files, materials
    b"o pi\xe8ce\ng gr\xfcn t\xeate\n" + SQUARE + SQUARE_FACES,  # object and group names
    SQUARE + b"f 1/1 2/2 3/3 # tri\xe1ngulo\nf 1/1 3/3 4/4\n",  # a comment after a face
    b"# \x93cp1252 quotes\x94\r\n" + SQUARE.replace(b"\n", b"\r\n") + SQUARE_FACES.replace(b"\n", b"\r\n") + b"\x1a",
], ids=["comment", "mtllib-usemtl", "o-g", "face-comment", "cp1252-dos"])
def test_obj_with_non_utf8_bytes_in_comments_and_names_loads(tmp_path, content):
    # names and comments are no part of the geometry: a byte that isn't UTF-8 there is no reason
    # to refuse the file (it was: "binary data or unknown text encoding")
    p = tmp_path / "latin1.obj"
    p.write_bytes(content)
    assert_is_the_square(load_mesh(p))


def test_obj_mtllib_named_in_latin1_still_opens_that_file(tmp_path):
    # the name keeps the file's own bytes, so the material file of that name is found and read
    (tmp_path / b"mat\xe9riaux.mtl".decode("utf-8", "surrogateescape")).write_bytes(b"newmtl red\nKd 1 0 0\n")
    p = tmp_path / "m.obj"
    p.write_bytes(b"mtllib mat\xe9riaux.mtl\n" + SQUARE + b"usemtl red\n" + SQUARE_FACES)
    assert_is_the_square(load_mesh(p))
    import trimesh

    from seamcrafter.mesh import _trimesh_input

    source, _ = _trimesh_input(p, ".obj")
    loaded = trimesh.load(source, file_type="obj", resolver=trimesh.resolvers.FilePathResolver(str(p)), process=False)
    assert loaded.visual.material.diffuse.tolist() == [255, 0, 0, 255]


PLY_TRIANGLE = (b"element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                b"element face 1\nproperty list uchar int vertex_indices\nend_header\n")
PLY_TRIANGLE_DATA = b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"


@pytest.mark.parametrize("name, content", [
    ("c.ply", b"ply\nformat ascii 1.0\ncomment cr\xe9\xe9 par moi\n" + PLY_TRIANGLE + PLY_TRIANGLE_DATA),
    ("i.ply", b"ply\nformat ascii 1.0\nobj_info mod\xe8le\n" + PLY_TRIANGLE + PLY_TRIANGLE_DATA),
    ("b.ply", b"ply\nformat binary_little_endian 1.0\ncomment cr\xe9\xe9\n" + PLY_TRIANGLE
     + np.array([0, 0, 0, 1, 0, 0, 0, 1, 0], "<f4").tobytes() + b"\x03" + np.array([0, 1, 2], "<i4").tobytes()),
    ("c.off", b"OFF\n# cr\xe9\xe9 par moi\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
    ("c.stl", b"solid pi\xe8ce\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n"
              b"endloop\nendfacet\nendsolid pi\xe8ce\n"),
], ids=["ply-comment", "ply-obj_info", "binary-ply-comment", "off-comment", "stl-solid-name"])
def test_ply_off_and_stl_with_non_utf8_bytes_in_comments_and_names_load(tmp_path, name, content):
    p = tmp_path / name
    p.write_bytes(content)
    mesh = load_mesh(p)
    assert mesh.V.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]] and mesh.F.tolist() == [[0, 1, 2]]


@pytest.mark.parametrize("name", ["junk.obj", "junk.off", "junk.stl"])
@pytest.mark.parametrize("content", [bytes(range(256)) * 3, np.random.default_rng(0).bytes(5000)],
                         ids=["every-byte", "random"])
def test_binary_junk_is_still_refused_whatever_its_hashes(tmp_path, name, content):
    # every-byte has a '#' before its first high byte: it must not pass for a comment
    p = tmp_path / name
    p.write_bytes(content)
    with pytest.raises(MeshError) as err:
        load_mesh(p)
    assert err.value.path == str(p)
    assert "binary data or unknown text encoding" in err.value.problem and "\n" not in str(err.value)


def test_obj_geometry_line_with_a_non_utf8_byte_is_refused(tmp_path):
    p = tmp_path / "bad.obj"
    p.write_bytes(b"v 0 0 0\nv 1 \xe9 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match="binary data or unknown text encoding"):
        load_mesh(p)


@pytest.mark.parametrize("faces, problem", [
    (b"f 1/1 2/2 3/5\nf 1/1 3/3 4/4\n", "vt index 5 out of range on line 9 (the file has 4 'vt' lines)"),
    (b"f 1/1 2/2 3/3\nf 1/-5 3/3 4/4\n", "vt index -5 out of range on line 10 (4 'vt' lines before it)"),
    (b"f 1/0 2/2 3/3\nf 1/1 3/3 4/4\n", "vt index 0 out of range on line 9 (OBJ indices start at 1)"),
    (b"vn 0 0 1\nf 1/1/1 2/2/1 3/3/2\nf 1/1/1 3/3/1 4/4/1\n",
     "vn index 2 out of range on line 10 (the file has 1 'vn' line)"),
    (b"vn 0 0 1\nf 1//1 2//1 3//-2\nf 1//1 3//1 4//1\n", "vn index -2 out of range on line 10 (1 'vn' line before it)"),
    (b"f 1/1 2/2 5/3\nf 1/1 3/3 4/4\n", "v index 5 out of range on line 9 (the file has 4 'v' lines)"),
    (b"f 1/1 2/2 3/3\nf -5/1 3/3 4/4\n", "v index -5 out of range on line 10 (4 'v' lines before it)"),
], ids=["vt-past-count", "vt-before-start", "vt-zero", "vn-past-count", "vn-before-start", "v-past-count",
        "v-before-start"])
def test_obj_face_index_out_of_range_is_a_mesh_error_naming_the_line(tmp_path, faces, problem):
    # a vt index past the file's vt used to be accepted: every face lost its UVs, silently
    p = tmp_path / "range.obj"
    p.write_bytes(SQUARE + faces)
    with pytest.raises(MeshError) as err:
        load_mesh(p)
    assert err.value.problem == problem
    assert err.value.path == str(p)


def test_obj_face_naming_vt_in_a_file_without_any_is_a_mesh_error(tmp_path):
    p = tmp_path / "novt.obj"
    p.write_bytes(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2/2 3/3\n")
    with pytest.raises(MeshError, match=r"vt index 1 out of range on line 4 \(the file has no 'vt' lines\)"):
        load_mesh(p)


def test_obj_relative_indices_count_back_from_their_own_line(tmp_path):
    # -1 is the last v (vt) before the face, not the file's last: two objects, each written with
    # relative indices, are two triangles (trimesh alone made both the second one)
    part = "v {0} 0 0\nv {1} 0 0\nv {0} 1 0\nvt {0} 0\nvt {1} 0\nvt {0} 1\nf -3/-3 -2/-2 -1/-1\n"
    p = tmp_path / "relative.obj"
    p.write_text("o a\n" + part.format(0, 1) + "o b\n" + part.format(5, 6))
    mesh = load_mesh(p)
    assert mesh.V.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 0, 0], [6, 0, 0], [5, 1, 0]]
    assert mesh.F.tolist() == [[0, 1, 2], [3, 4, 5]]
    assert mesh.uv.tolist() == [[[0, 0], [1, 0], [0, 1]], [[5, 0], [6, 0], [5, 1]]]


def test_obj_with_a_utf8_byte_order_mark_loads(tmp_path):
    p = tmp_path / "bom.obj"
    p.write_bytes(b"\xef\xbb\xbf" + SQUARE + SQUARE_FACES)
    assert_is_the_square(load_mesh(p))


def test_obj_relative_vt_in_range_keep_working(tmp_path):
    p = tmp_path / "relative_vt.obj"
    p.write_bytes(SQUARE + b"f 1/-4 2/-3 3/-2\nf -4/-4 -2/-2 -1/-1\n")
    assert_is_the_square(load_mesh(p))


@pytest.mark.parametrize("name, content, problem", [
    ("empty.obj", b"", "empty file"),
    ("words.obj", b"hello world\nthis is not a mesh\n", "no faces"),
    ("points.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces"),
    ("nan.obj", b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "NaN or infinite"),
    ("inf.obj", b"v inf 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "NaN or infinite"),
    ("junk.glb", bytes(range(256)) * 3, "not a readable GLB mesh"),
    ("mesh.xyz", b"v 0 0 0\n", "unsupported mesh format"),
])
def test_unusable_mesh_files_raise_mesh_error_naming_file_and_problem(tmp_path, name, content, problem):
    p = tmp_path / name
    p.write_bytes(content)
    with pytest.raises(MeshError) as err:
        load_mesh(p)
    assert problem in err.value.problem
    assert err.value.path == str(p)
    assert "\n" not in str(err.value)


def test_missing_file_and_folder_are_mesh_errors(tmp_path):
    with pytest.raises(MeshError, match="no such file"):
        load_mesh(tmp_path / "nope.obj")
    (tmp_path / "d.obj").mkdir()
    with pytest.raises(MeshError, match="is a folder"):
        load_mesh(tmp_path / "d.obj")


def test_writing_an_unsupported_format_is_an_output_error(tmp_path, shapes):
    V, F = shapes.grid(1)
    with pytest.raises(OutputError, match="can't write"):
        write_mesh(Mesh(V=V, F=F), tmp_path / "m.ply")
    assert list(tmp_path.iterdir()) == []


def test_writing_under_a_regular_file_is_an_output_error_and_leaves_nothing(tmp_path, shapes):
    V, F = shapes.grid(1)
    (tmp_path / "blocker").write_text("x")
    with pytest.raises(OutputError):
        write_mesh(Mesh(V=V, F=F), tmp_path / "blocker" / "m.obj")
    assert sorted(q.name for q in tmp_path.iterdir()) == ["blocker"]
