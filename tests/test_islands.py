"""UV islands and UV seams (topology.uv_islands / uv_seam_edges), on hand-made layouts."""

import numpy as np
import pytest

from seamcrafter.metrics import evaluate
from seamcrafter.topology import edge_topology, uv_islands, uv_seam_edges


def cube_edge(a, b):
    return tuple(sorted((a, b)))


def vid(x, y, z):
    return x + 2 * y + 4 * z  # the cube builder's vertex numbering


def test_cube_has_8_vertices_12_faces_18_edges(shapes):
    V, F, _ = shapes.cube()
    assert V.shape == (8, 3) and F.shape == (12, 3)
    topo = edge_topology(F)
    # 12 cube edges + 6 face diagonals, each shared by exactly two triangles (closed surface)
    assert topo.n_edges == 18
    assert (topo.face_count == 2).all()


def test_cube_with_each_face_its_own_uv_square_has_6_islands(shapes):
    V, F, names = shapes.cube()
    uv = shapes.cube_six_layout(V, F, names)
    n, labels = uv_islands(F, uv)
    assert n == 6
    # the two triangles of one cube face form one island
    by_face = {}
    for name, lab in zip(names, labels.tolist()):
        by_face.setdefault(name, set()).add(lab)
    assert all(len(s) == 1 for s in by_face.values())
    assert len({next(iter(s)) for s in by_face.values()}) == 6
    # every one of the 12 cube edges is a seam; the 6 diagonals are not
    seams = shapes.edge_set(uv_seam_edges(F, uv))
    assert len(seams) == 12
    diagonals = {cube_edge(F[2 * k, 0], F[2 * k, 2]) for k in range(6)}
    assert not seams & diagonals


def test_cube_cross_net_is_one_island_with_seven_seam_edges(shapes):
    V, F, names = shapes.cube()
    uv = shapes.cube_cross_net(V, F, names)
    n, labels = uv_islands(F, uv)
    assert n == 1
    assert (labels == 0).all()
    # 12 cube edges, of which the 5 net hinges stay joined -> 7 seams
    hinges = {
        cube_edge(vid(0, 0, 0), vid(1, 0, 0)),  # down-front
        cube_edge(vid(0, 1, 0), vid(1, 1, 0)),  # down-back
        cube_edge(vid(0, 0, 0), vid(0, 1, 0)),  # down-left
        cube_edge(vid(1, 0, 0), vid(1, 1, 0)),  # down-right
        cube_edge(vid(0, 1, 1), vid(1, 1, 1)),  # back-top
    }
    seams = shapes.edge_set(uv_seam_edges(F, uv))
    assert len(seams) == 7
    assert not seams & hinges
    s = evaluate(V, F, uv).scores
    assert s.islands == 1
    assert s.seam_edges == 7
    assert s.seam_length == pytest.approx(7 / np.sqrt(6))  # 7 unit edges over sqrt(area 6)
    assert s.distortion == pytest.approx(0.0, abs=1e-12)  # the net is an unfolding: isometric
    assert s.flipped_fraction == 0.0
    assert s.overlap_fraction == 0.0


def test_faces_touching_only_at_a_vertex_are_separate_islands():
    # bow tie: two triangles share vertex 0 (same UV there) but no edge
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [0, 3, 4]])
    uv = V[:, :2][F]
    n, labels = uv_islands(F, uv)
    assert n == 2
    assert labels.tolist() == [0, 1]


def test_cube_faces_touching_at_uv_corners_only_stay_separate(shapes):
    # six-square layout moved so that neighbouring squares touch at UV corners (u in [k, k+1],
    # v alternating [0,1] / [1,2]): still no shared UV edge, so still 6 islands
    V, F, names = shapes.cube()
    uv = shapes.cube_six_layout(V, F, names)
    for k in range(6):
        rows = slice(2 * k, 2 * k + 2)
        uv[rows, :, 0] -= k
        uv[rows, :, 1] += k % 2
    assert uv_islands(F, uv)[0] == 6


def test_edge_joins_faces_only_when_both_endpoint_uvs_agree():
    # two triangles on edge 1-2. Same UV at vertex 1, different at vertex 2 -> 2 islands, edge is a seam
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [1, 3, 2]])
    uv = V[:, :2][F].copy()
    uv[1, 2] = [0.0, 1.5]  # face 1's corner at vertex 2
    n, _ = uv_islands(F, uv)
    assert n == 2
    assert (1, 2) in {tuple(e) for e in uv_seam_edges(F, uv).tolist()}


def test_minus_zero_and_zero_uv_are_the_same_uv():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [1, 3, 2]])
    uv = V[:, :2][F].copy()
    uv[1, 2] = [-0.0, 1.0]  # vertex 2 at u = -0.0 in face 1, u = 0.0 in face 0
    assert uv_islands(F, uv)[0] == 1


def test_non_manifold_edge_joins_only_the_faces_that_agree():
    # three triangles on edge 0-1: faces 0 and 1 agree on its UVs, face 2 does not
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])  # vertices 0, 1 and one more per face
    uv = np.array([
        [[0, 0], [1, 0], [0, 1]],
        [[1, 0], [0, 0], [0, -1]],
        [[5, 0], [6, 0], [5, 1]],
    ], dtype=float)
    n, labels = uv_islands(F, uv)
    assert n == 2
    assert labels[0] == labels[1] != labels[2]
    # the edge's faces don't all agree: it is a seam
    assert (0, 1) in {tuple(e) for e in uv_seam_edges(F, uv).tolist()}


def test_open_boundary_edges_are_seams_and_faces_without_uv_take_no_part(shapes):
    V, F = shapes.grid(2)  # 2 x 2 cells: 8 faces, 4 sides x 2 = 8 boundary edges
    uv = shapes.xy_uv(V, F)
    assert len(uv_seam_edges(F, uv)) == 8
    uv[:] = np.nan
    n, labels = uv_islands(F, uv)
    assert n == 0 and (labels == -1).all()
    assert len(uv_seam_edges(F, uv)) == 0


def test_island_labels_are_numbered_in_order_of_first_face():
    # three separate triangles, listed so that their islands are met in order 0, 1, 2
    V = np.array([[i, 0, 0] for i in range(3)] + [[i, 1, 0] for i in range(3)], dtype=float)
    V = np.concatenate([V, V + [10, 0, 0], V + [20, 0, 0]])
    F = np.array([[0, 1, 3], [6, 7, 9], [12, 13, 15], [1, 4, 3]])
    uv = V[:, :2][F]
    n, labels = uv_islands(F, uv)
    assert n == 3
    assert labels.tolist() == [0, 1, 2, 0]


def test_components_of_a_hand_made_graph():
    from seamcrafter.topology import _components

    # 0-1-2 a path, 3 alone, 4-5 a pair given backwards, 6-6 a self loop
    n, lab = _components(7, np.array([2, 1, 5, 6]), np.array([1, 0, 4, 6]))
    assert n == 4
    assert lab.tolist() == [0, 0, 0, 1, 2, 2, 3]
    assert lab.dtype == np.int32


@pytest.mark.parametrize("seed", range(6))
def test_small_graph_labelling_equals_scipys(seed):
    """The numpy pointer-jumping path (small graphs) labels exactly as csgraph does: same count,
    components numbered by their lowest node -- on sparse random graphs (many components,
    long paths) and on shuffled long chains (many jumping rounds)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    from seamcrafter.topology import SMALL_GRAPH_NODES, _jump_components

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, SMALL_GRAPH_NODES))
    if seed % 2:
        perm = rng.permutation(n)
        i, j = perm[:-1], perm[1:]  # one chain through every node, in random order
    else:
        k = int(rng.integers(0, 2 * n))
        i, j = rng.integers(0, n, k), rng.integers(0, n, k)
    want_n, want = connected_components(sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)), directed=False)
    got_n, got = _jump_components(n, i, j)
    assert got_n == want_n
    assert np.array_equal(got, want)


def _sheets_one_edge_at_a_time(V, F, topo, e):
    """face_links' pairing on one non-manifold edge e, written out edge by edge (the oracle):
    the angle of each face's third corner about the edge, then greedily the opposite-direction
    pair closest to flat first, ties in corner order."""
    cs = topo.order[topo.start[e]:topo.start[e + 1]]
    lo, hi = topo.E[e]
    d = (V[hi] - V[lo]) / np.linalg.norm(V[hi] - V[lo])
    x = np.cross(d, np.eye(3)[int(np.argmin(np.abs(d)))])
    x /= np.linalg.norm(x)
    y = np.cross(d, x)
    w = V[F[cs // 3, (cs % 3 + 2) % 3]] - V[lo]
    theta = np.arctan2(w @ y, w @ x)
    forward = F.reshape(-1)[cs] == lo
    i, j = np.nonzero(forward[:, None] & ~forward[None, :])
    gap = np.abs((theta[i] - theta[j] + np.pi) % (2 * np.pi) - np.pi)
    used, pairs = set(), set()
    for k in np.argsort(np.pi - gap, kind="stable").tolist():
        if i[k] not in used and j[k] not in used:
            used |= {i[k], j[k]}
            pairs.add((int(cs[i[k]]), int(cs[j[k]])))
    return pairs


@pytest.mark.parametrize("seed", range(5))
def test_sheets_on_non_manifold_edges_pair_as_one_edge_at_a_time_would(seed):
    # fans of 3-7 faces on each of a few edges, both windings, random angles (none degenerate):
    # face_links' all-edges-at-once pairing equals the edge-by-edge greedy one
    from seamcrafter.topology import face_links

    rng = np.random.default_rng(seed)
    V, F = [], []
    for _ in range(6):
        base = len(V)
        a, b = rng.normal(size=3), rng.normal(size=3)
        V += [a, b]
        for _ in range(int(rng.integers(3, 8))):
            V.append((a + b) / 2 + rng.normal(size=3))
            F.append([base, base + 1, len(V) - 1] if rng.random() < 0.5 else [base + 1, base, len(V) - 1])
    V, F = np.array(V), np.array(F)
    topo = edge_topology(F)
    links = face_links(V, F, topo)
    nm = np.flatnonzero(topo.face_count > 2)
    for e in nm.tolist():
        got = {(int(a), int(b)) for a, b, ee in zip(links.a, links.b, links.edge) if ee == e}
        assert got == _sheets_one_edge_at_a_time(V, F, topo, e)


def _fan(V, F, rng, n_faces, copies=1, polygon=False):
    """Append to V, F a fan of ``n_faces`` faces on one new edge (each wound either way at
    random), every face ``copies`` times over, all in a shuffled order; polygon: their third
    corners at the angles of a regular polygon about the edge (exact ties between pairs)."""
    base = len(V)
    V += [[0.0, 0.0, 10.0 * base], [0.0, 0.0, 10.0 * base + 1.0]]
    fan = []
    for q in range(n_faces):
        if polygon:
            t = 2 * np.pi * q / n_faces
            V.append([np.cos(t), np.sin(t), 10.0 * base + 0.5])
        else:
            V.append(list(rng.normal(size=3) + [0.0, 0.0, 10.0 * base + 0.5]))
        fan.append([base, base + 1, len(V) - 1] if rng.random() < 0.5 else [base + 1, base, len(V) - 1])
    F += [fan[k] for k in rng.permutation(np.repeat(np.arange(n_faces), copies)).tolist()]


@pytest.mark.parametrize("seed", range(4))
def test_sheets_on_edges_of_many_faces_pair_as_the_table_of_all_pairs_would(seed, monkeypatch):
    # edges of more faces than SHEET_TABLE_FACES are paired group by group (faces of one
    # direction and angle, a stacked face's copies among them), from the table of the groups'
    # pairs or around their ring: exactly the pairs, in the order, that the table of every pair
    # of the edge's faces gives -- on distinct angles, stacked copies and exact ties alike
    from seamcrafter import topology as T

    rng = np.random.default_rng(seed)
    V, F = [], []
    _fan(V, F, rng, 40, copies=3)  # 120 faces, 40 groups: the groups' table
    _fan(V, F, rng, 150)  # 150 groups: the ring
    _fan(V, F, rng, 12, copies=7, polygon=True)  # ties, stacked
    _fan(V, F, rng, 80, copies=2, polygon=True)  # ties around the ring
    _fan(V, F, rng, 5, copies=1)  # a few faces: the table, as always
    V, F = np.array(V), np.array(F)
    topo = edge_topology(F)

    def links(**setting):
        for name, value in setting.items():
            monkeypatch.setattr(T, name, value)
        L = T.face_links(V, F, topo)
        return L.edge.tolist(), L.a.tolist(), L.b.tolist()

    grouped = links()
    assert len(grouped[0]) > 150
    assert links(SHEET_GROUP_TABLE=0) == grouped  # every edge of many faces around the ring
    assert links(SHEET_GROUP_TABLE=10**9) == grouped  # ... from its groups' table
    assert links(SHEET_TABLE_FACES=10**9) == grouped  # the table of every pair of faces


def test_sheet_pairing_memory_grows_with_the_faces_not_their_square(shapes):
    # a face given k more times over puts k + 2 faces on each of its edges; pairing them from
    # the table of every pair of an edge's faces took memory (and time) in k^2 (10,000 copies:
    # 7.1 GB). Four times the copies now take at most about four times the memory (the table:
    # sixteen), and the copies pair as sheets: each of the face's edges one link, to the face
    # across it, the other copies none
    import tracemalloc

    from seamcrafter.topology import face_links

    V, F = shapes.grid(12, 24)
    base = edge_topology(F)
    f = int(np.flatnonzero((base.face_count[base.EMAP] == 2).all(axis=1))[0])  # a face inside
    peaks = []
    for k in (250, 1000):
        Fk = np.concatenate([F, np.repeat(F[f:f + 1], k, axis=0)])
        topo = edge_topology(Fk)
        tracemalloc.start()
        try:
            links = face_links(V, Fk, topo)
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
        assert (topo.face_count[topo.EMAP[f]] == k + 2).all()
        on = np.isin(links.edge, topo.EMAP[f])
        assert on.sum() == 3  # one sheet across each edge of the stacked face
        assert ((links.a[on] // 3 == f) | (links.b[on] // 3 == f)).all()  # the face itself, not a copy
        corners = np.concatenate([links.a, links.b])
        assert len(np.unique(corners)) == len(corners)  # each corner in one link at most
    assert peaks[1] < 6 * peaks[0]
    assert peaks[1] < 2000 * 3 * (len(F) + 1000)  # bytes a corner (the table: 30 kB)


@pytest.mark.parametrize("noise", [(0.0, 0.0, 0.0, 0.0), (1e-17, 0.0, -1e-17, 0.0), (-1e-17, 2e-17, 0.0, -3e-17),
                                   (0.0, -1e-17, 1e-17, 1e-17)])
def test_faces_degenerate_on_a_non_manifold_edge_pair_after_the_others_whatever_their_noise(noise):
    # edge 0-1 carries A (forward) and B (backward) folded 60 degrees apart, and C (forward),
    # D (backward) whose third corners lie on the edge's line, off it by rounding noise only.
    # An angle of noise for C is 0 or pi as the noise falls; at pi, C would look flatter
    # against B (120 degrees) than A is, and take B from it. Degenerate faces get no angle:
    # A-B pair first, C-D after, for every noise
    from seamcrafter.topology import face_links

    V = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0.5], [np.cos(np.pi / 3), np.sin(np.pi / 3), 0.5],
                  [noise[0], noise[1], 0.5], [noise[2], noise[3], 0.5]], float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4], [1, 0, 5]])
    topo = edge_topology(F)
    links = face_links(V, F, topo)
    e = int(np.flatnonzero(topo.face_count == 4)[0])
    on = links.edge == e
    got = {tuple(sorted((int(a) // 3, int(b) // 3))) for a, b in zip(links.a[on], links.b[on])}
    assert got == {(0, 1), (2, 3)}
