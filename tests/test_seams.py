"""Seams: projecting 3D segments onto mesh edges, and the seams file (write, read, validate)."""

import json

import numpy as np
import pytest

from seamcrafter.errors import SeamsFileError
from seamcrafter.mesh import Mesh
from seamcrafter.seams import SeamSet, project_segments, read_seams, seam_edges_for_mesh, write_seams

# The 4 x 4 grid of the tests: vertex (i, j) at (i, j, 0) has id 5 j + i, and every cell is
# split along its rising diagonal (i, j)-(i+1, j+1).


def v(i, j):
    return 5 * j + i


def path(*points):
    """Edges (as sorted pairs) of the polyline through grid points."""
    return {tuple(sorted((v(*a), v(*b)))) for a, b in zip(points, points[1:])}


@pytest.fixture
def grid4(shapes):
    return shapes.grid(4)


def projected(V, F, *segments):
    return {tuple(e) for e in project_segments(V, F, np.asarray(segments, dtype=float)).tolist()}


def test_horizontal_segment_follows_the_row_of_edges(grid4):
    V, F = grid4
    # (0,1) -> (3,1): edges 5-6, 6-7, 7-8
    assert projected(V, F, [[0, 1, 0], [3, 1, 0]]) == path((0, 1), (1, 1), (2, 1), (3, 1)) == {(5, 6), (6, 7), (7, 8)}


def test_vertical_segment_follows_the_column_of_edges(grid4):
    V, F = grid4
    assert projected(V, F, [[2, 0, 0], [2, 4, 0]]) == {(2, 7), (7, 12), (12, 17), (17, 22)}


def test_diagonal_segment_follows_the_diagonal_edges(grid4):
    V, F = grid4
    # the rising diagonals are edges: length 3 sqrt 2 beats any staircase (length 6)
    assert projected(V, F, [[0, 0, 0], [3, 3, 0]]) == {(0, 6), (6, 12), (12, 18)}


def test_endpoints_slightly_off_vertices_snap_to_the_nearest_vertices(grid4):
    V, F = grid4
    # (0.1, 0.95, 0.05) is nearest to (0, 1); (2.9, 1.1, -0.1) nearest to (3, 1)
    assert projected(V, F, [[0.1, 0.95, 0.05], [2.9, 1.1, -0.1]]) == {(5, 6), (6, 7), (7, 8)}


def test_segment_whose_ends_snap_to_one_vertex_contributes_nothing(grid4):
    V, F = grid4
    assert projected(V, F, [[0.1, 0.1, 0], [0.2, -0.1, 0]]) == set()


def test_several_segments_give_the_union_of_their_paths(grid4):
    V, F = grid4
    got = projected(V, F, [[2, 0, 0], [2, 4, 0]], [[0, 4, 0], [4, 4, 0]])
    assert got == path((2, 0), (2, 1), (2, 2), (2, 3), (2, 4)) | path((0, 4), (1, 4), (2, 4), (3, 4), (4, 4))


def test_path_around_a_gap_much_longer_than_the_segment_is_still_found(shapes):
    # U-shaped strip: cells (0, 0..4), (1, 0), (2, 0..4) of a 3 x 5 grid. (1,5) and (2,5) are 1 apart
    # in 3D but the shortest edge path runs down the gap and back up: 4 + 1 + 4 = 9 edges.
    V, _ = shapes.grid(3, 5)
    cols = 4

    def w(i, j):
        return j * cols + i

    F = []
    for i, j in [(0, j) for j in range(5)] + [(1, 0)] + [(2, j) for j in range(5)]:
        a, b, c, d = w(i, j), w(i + 1, j), w(i, j + 1), w(i + 1, j + 1)
        F += [[a, b, d], [a, d, c]]
    F = np.array(F)
    got = projected(V, F, [[1, 5, 0], [2, 5, 0]])
    want = {tuple(sorted((w(*a), w(*b)))) for a, b in
            zip([(1, 5), (1, 4), (1, 3), (1, 2), (1, 1), (2, 1), (2, 2), (2, 3), (2, 4)],
                [(1, 4), (1, 3), (1, 2), (1, 1), (2, 1), (2, 2), (2, 3), (2, 4), (2, 5)])}
    assert got == want


def test_segment_between_disconnected_pieces_contributes_nothing(shapes):
    V, F = shapes.grid(1)
    V = np.concatenate([V, V + [10, 0, 0]])
    F = np.concatenate([F, F + 4])
    assert projected(V, F, [[0, 0, 0], [10, 0, 0]]) == set()


# ----------------------------------------------------------------------------------------------
# the seams file
# ----------------------------------------------------------------------------------------------


@pytest.fixture
def grid_mesh(grid4):
    V, F = grid4
    return Mesh(V=V, F=F, source="grid.obj")


def test_seams_file_round_trip_keeps_edges_segments_mesh_record_and_extras(tmp_path, grid_mesh):
    seams = SeamSet.for_mesh(grid_mesh, edges=[[6, 5], [7, 6]], segments=[[[0, 0, 0], [3, 3, 0]]],
                             source="artist-uv", model="test-model")
    p = tmp_path / "grid.seams.json"
    write_seams(p, seams)
    doc = json.loads(p.read_text())
    assert doc["format"] == "seamcraft.seams" and doc["version"] == 1
    assert doc["edges"] == [[5, 6], [6, 7]]  # stored as sorted pairs
    back = read_seams(p)
    assert back.edges.tolist() == [[5, 6], [6, 7]]
    assert back.segments.tolist() == [[[0, 0, 0], [3, 3, 0]]]
    assert back.mesh_fingerprint == grid_mesh.fingerprint()
    assert (back.mesh_vertices, back.mesh_faces, back.mesh_path) == (25, 32, "grid.obj")
    assert back.source == "artist-uv"
    assert back.extra == {"model": "test-model"}
    assert not list(tmp_path.glob("*.part"))


def test_seam_edges_for_mesh_joins_listed_edges_and_projected_segments(tmp_path, grid_mesh):
    p = tmp_path / "s.seams.json"
    write_seams(p, SeamSet.for_mesh(grid_mesh, edges=[[5, 6]], segments=[[[0, 0, 0], [3, 3, 0]]]))
    got = {tuple(e) for e in seam_edges_for_mesh(read_seams(p), grid_mesh, p).tolist()}
    assert got == {(5, 6), (0, 6), (6, 12), (12, 18)}


def test_seams_file_made_for_another_mesh_is_rejected(tmp_path, grid_mesh):
    other = Mesh(V=grid_mesh.V + [0, 0, 0.5], F=grid_mesh.F, source="other.obj")  # same size, moved
    p = tmp_path / "other.seams.json"
    write_seams(p, SeamSet.for_mesh(other, edges=[[5, 6]]))
    with pytest.raises(SeamsFileError, match="fingerprint") as err:
        seam_edges_for_mesh(read_seams(p), grid_mesh, p)
    assert err.value.path == str(p)
    assert "other.obj" in str(err.value)


def test_seams_file_naming_edges_the_mesh_lacks_is_rejected(tmp_path, grid_mesh):
    p = tmp_path / "bad.seams.json"
    # 0-24 joins opposite corners; 5-6 is a real edge
    write_seams(p, SeamSet.for_mesh(grid_mesh, edges=[[5, 6], [0, 24]]))
    with pytest.raises(SeamsFileError, match=r"names 1 edges the mesh doesn't have \(first: 0-24\)"):
        seam_edges_for_mesh(read_seams(p), grid_mesh, p)


def test_seams_file_naming_vertices_beyond_the_mesh_is_rejected(tmp_path, grid_mesh):
    p = tmp_path / "bad.seams.json"
    write_seams(p, SeamSet.for_mesh(grid_mesh, edges=[[24, 25]]))
    with pytest.raises(SeamsFileError, match="doesn't have"):
        seam_edges_for_mesh(read_seams(p), grid_mesh, p)


@pytest.mark.parametrize("text, problem", [
    ("", "empty file"),
    ("{not json", "not JSON"),
    ('{"format": "something else", "version": 1}', "not a seams file"),
    ('{"format": "seamcraft.seams", "version": 2}', "unsupported seams file version 2"),
    ('{"format": "seamcraft.seams", "version": 1, "edges": [[0, 1.5]]}', "non-negative integer"),
    ('{"format": "seamcraft.seams", "version": 1, "edges": [[-1, 2]]}', "non-negative integer"),
    ('{"format": "seamcraft.seams", "version": 1, "edges": [[0, 1, 2]]}', '"edges" must be'),
    ('{"format": "seamcraft.seams", "version": 1, "segments": [[[0, 0, NaN], [1, 1, 1]]]}', "NaN"),
])
def test_malformed_seams_files_are_rejected_naming_the_problem(tmp_path, text, problem):
    p = tmp_path / "x.seams.json"
    p.write_text(text)
    with pytest.raises(SeamsFileError) as err:
        read_seams(p)
    assert problem in err.value.problem
    assert str(err.value).startswith(str(p))


def test_missing_seams_file_is_rejected(tmp_path):
    with pytest.raises(SeamsFileError, match="no such file"):
        read_seams(tmp_path / "nope.seams.json")


def test_seams_file_without_fingerprint_cannot_be_checked(tmp_path, grid_mesh):
    p = tmp_path / "s.seams.json"
    p.write_text('{"format": "seamcraft.seams", "version": 1, "mesh": {}, "edges": [[5, 6]]}')
    with pytest.raises(SeamsFileError, match="fingerprint"):
        seam_edges_for_mesh(read_seams(p), grid_mesh, p)
