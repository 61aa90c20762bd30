"""The geometric seam generator and `seamcraft predict`.

Hand-checkable cases: a cube's faces meet at 90-degree creases, are cut there and glued back
into one net that flattens with no distortion at all; a flat sheet needs no seam; a smooth
closed sphere is opened and relieved but stays one island.
"""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from seamcrafter.geometric import (
    GeometricOptions,
    _straightness,
    design_creases,
    geometric_seams,
    split_giant_islands,
    surface_normals,
)
from seamcrafter.jobs import PREDICT_MANIFEST, predict_file, predict_many
from seamcrafter.mesh import Mesh, load_mesh
from seamcrafter.metrics import evaluate
from seamcrafter.prediction import PredictOptions, predict_uv
from seamcrafter.topology import edge_topology, face_components, face_links, uv_seam_edges

_REAL_PREDICT_FILE = predict_file


@pytest.fixture
def cube_obj(tmp_path, shapes):
    """The unit cube with a 6-square UV layout, as an OBJ file."""
    (tmp_path / "in").mkdir()
    V, F, names = shapes.cube()
    return shapes.write_obj(tmp_path / "in" / "cube.obj", V, F, shapes.cube_six_layout(V, F, names))


def _scores(V, F, **kw):
    uv, info = predict_uv(Mesh(V, F), **kw)
    return evaluate(V, F, uv).scores, info, uv


def test_cube_is_cut_at_its_creases_and_glued_back_into_one_flat_net(shapes):
    V, F, _ = shapes.cube()
    s, info, uv = _scores(V, F)
    assert info["generator"]["crease_edges"] == 12  # every cube edge is a 90-degree crease
    # a net of six unit squares: one island, isometric, nothing flipped or overlapping
    assert s.islands == 1
    assert s.distortion < 1e-9
    assert abs(s.symmetric_dirichlet - 4.0) < 1e-9
    assert s.flipped_fraction == 0 and s.overlap_fraction == 0
    assert (uv >= 0).all() and (uv <= 1).all()
    # a cube net cuts exactly 7 of the 12 edges (a spanning tree of the 8 corners)
    assert len(info["seam_edges"]) == 7


def test_flat_sheet_needs_no_seam(shapes):
    V, F = shapes.grid(6, 4)
    edges, info = geometric_seams(V, F)
    assert len(edges) == 0 and info["relief_cuts"] == 0
    s, _, _ = _scores(V, F)
    assert s.islands == 1 and s.distortion < 1e-9


@pytest.mark.parametrize("nu, nv, height", [(8, 1, 1.0), (32, 1, 0.3), (32, 8, 2.0), (16, 20, 6.0), (64, 2, 0.2)])
def test_an_open_tube_is_cut_once_from_rim_to_rim_into_a_flat_strip(shapes, nu, nv, height):
    # a cylinder is developable: cut along one line from rim to rim it unrolls isometrically.
    # Uncut, it flattens as a ring (an annulus), stretched the more the shorter it is; slits
    # from inside it to a rim don't undo that (and a one-ring tube has no inside vertex at all)
    V, F, _ = shapes.cylinder(nu, nv, height=height)
    s, info, _ = _scores(V, F)
    assert info["generator"]["relief_cuts"] == 1
    edges = info["seam_edges"]
    assert len(edges) == nv  # one edge per ring of cells: a rim-to-rim path, no detour
    z = V[:, 2]
    assert np.isclose(z[edges].min(), 0.0, atol=1e-12) and np.isclose(z[edges].max(), height)
    assert s.islands == 1 and s.distortion < 1e-6
    assert s.flipped_fraction == 0 and s.overlap_fraction == 0


def test_open_rings_cuts_a_ring_island_rim_to_rim_and_leaves_a_washer(shapes):
    # what the scale splits can leave (a limb segment cut off on both sides) is a ring: given
    # the seams as they are, open_rings cuts each ring over the target once, rim to rim
    from seamcrafter.geometric import edge_costs, open_rings

    nu, nv = 24, 6
    V, F, _ = shapes.cylinder(nu, nv, height=1.5)
    topo = edge_topology(F)
    seam = np.zeros(topo.n_edges, dtype=bool)
    cuts, st = open_rings(V, F, topo, seam, edge_costs(V, F, topo), None, GeometricOptions())
    assert cuts == 1 and seam.sum() == nv and len(st.pieces) == 1
    z = V[topo.E[seam]][..., 2]
    assert np.isclose(z.min(), 0.0, atol=1e-12) and np.isclose(z.max(), 1.5)
    th = 2 * np.pi * np.arange(nu) / nu
    r = 0.5 + 0.5 * np.arange(4) / 3
    c, s = shapes.settled(np.cos(th)), shapes.settled(np.sin(th))  # the same bits on every machine
    Vw = np.array([[q * c[i], q * s[i], 0.0] for q in r for i in range(nu)])
    Fw = shapes.grid_faces(nu, 3, wrap_u=True)
    tw = edge_topology(Fw)
    seam_w = np.zeros(tw.n_edges, dtype=bool)
    assert open_rings(Vw, Fw, tw, seam_w, edge_costs(Vw, Fw, tw), None, GeometricOptions())[0] == 0
    assert not seam_w.any()


def test_a_flat_washer_is_left_whole(shapes):
    # an annulus in the plane flattens isometrically as it is: holes are no reason to cut
    nu, nv = 32, 4
    th = 2 * np.pi * np.arange(nu) / nu
    r = 0.5 + 0.5 * np.arange(nv + 1) / nv
    V = np.array([[q * np.cos(t), q * np.sin(t), 0.0] for q in r for t in th])
    F = shapes.grid_faces(nu, nv, wrap_u=True)
    s, info, _ = _scores(V, F)
    assert len(info["seam_edges"]) == 0 and info["generator"]["relief_cuts"] == 0
    assert s.islands == 1 and s.distortion < 1e-9


def _uv_boundary_loops(F, uv):
    """Boundary loops of a per-corner UV layout (its wedges: a vertex with one UV)."""
    from seamcrafter.topology import _components

    key = np.round(uv.reshape(-1, 2), 12)
    _, w = np.unique(np.column_stack([F.reshape(-1), key]), axis=0, return_inverse=True)
    Fw = w.reshape(-1, 3)
    t = edge_topology(Fw)
    b = t.E[t.face_count == 1]
    _, lab = _components(int(Fw.max()) + 1, b[:, 0], b[:, 1])
    return len(np.unique(lab[np.unique(b)]))


def test_a_dome_with_holes_is_cut_from_hole_to_rim(shapes):
    # a sphere's upper part with three round holes: curved, so each hole gets a cut joining it
    # to another loop -- every island ends a disk, one boundary loop each (without the loop
    # joins a hole stays: 3 loops on 2 islands, at distortion 0.023 against 0.018)
    V, F = shapes.icosphere(4)
    c = V[F].mean(axis=1)
    keep = c[:, 2] > -0.3
    for p in ([0.6, 0, 0.8], [-0.6, 0, 0.8], [0, 0.7, 0.7]):
        keep &= np.linalg.norm(c - np.array(p) / np.linalg.norm(p), axis=1) > 0.15
    used, F = np.unique(F[keep], return_inverse=True)
    V, F = V[used], F.reshape(-1, 3)
    s, info, uv = _scores(V, F)
    assert _uv_boundary_loops(F, uv) == s.islands
    assert s.distortion < GeometricOptions().target_distortion
    assert s.flipped_fraction == 0 and s.overlap_fraction == 0


def _rotation(angle, axis):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


SPLIT = GeometricOptions(split_overlapping_after=16)
CUT_ON = GeometricOptions(split_overlapping_after=None)


@pytest.mark.parametrize("variant", ["level3", "level2", "rotated", "ellipsoid"])
def test_smooth_closed_sphere_comes_out_in_a_few_flat_islands_without_flips_or_overlap(shapes, variant):
    # a sphere can't flatten under the target in one piece: opened once, cut, and split where
    # its layout overlaps, it ends in a handful of islands near the target. How many, and how
    # near, is not stable: 3-5 islands at 0.03-0.07 across these shapes and settings
    V, F = shapes.icosphere(2 if variant == "level2" else 3)
    if variant == "rotated":
        V = V @ _rotation(0.7, [1, 2, 3]).T
    if variant == "ellipsoid":
        V = V * np.array([1.5, 1.0, 0.7])
    s, info, _ = _scores(V, F)
    assert info["generator"]["opening_cuts"] == 1 and info["generator"]["crease_edges"] == 0
    assert 1 <= s.islands <= 6
    assert s.flipped_fraction == 0 and s.overlap_fraction == 0
    assert s.distortion < 2 * GeometricOptions().target_distortion


def test_an_island_that_overlaps_itself_after_many_cuts_is_split_not_cut_further(shapes):
    # a closed sphere cut open: slit after slit, its search layout overlaps itself. Cut on
    # regardless, it cuts far past the 16 cuts where it would have split and stays over the
    # target (0.088 after 92 cuts); split instead (after 16 cuts here), each part flattens
    # under it (0.032). A sphere with 1% radial noise: the smooth icosphere's cut count moves
    # between 60 and 100 with one ULP of noise, this one's not at all
    V, F = shapes.noisy_icosphere(3)
    _, info_kept = geometric_seams(V, F, CUT_ON)
    s_kept, _, _ = _scores(V, F, options=PredictOptions(geometric=CUT_ON))
    s_split, info, _ = _scores(V, F, options=PredictOptions(geometric=SPLIT))
    assert info_kept["relief_cuts"] >= 4 * SPLIT.split_overlapping_after and info_kept["relief_splits"] == 0
    assert s_kept.distortion > GeometricOptions().target_distortion
    assert info["generator"]["relief_splits"] >= 1
    assert s_split.distortion < GeometricOptions().target_distortion


def test_lower_target_distortion_cuts_more_and_distorts_less(shapes):
    V, F = shapes.icosphere(3)
    loose, _ = geometric_seams(V, F, GeometricOptions(target_distortion=1.0))
    tight, _ = geometric_seams(V, F, GeometricOptions(target_distortion=0.02))
    assert len(tight) > len(loose)
    d_loose = evaluate(V, F, predict_uv(Mesh(V, F))[0]).scores.distortion  # default 0.1
    assert d_loose < 1.0


def test_an_island_far_over_the_target_takes_more_cuts_per_flattening(shapes, monkeypatch):
    # an open hemisphere flattened whole by ARAP is ~20x over the target: with extra cuts per
    # decade over it, the relief makes about as many cuts in fewer flattenings (the default
    # search ranks by LSCM, which reads it nearer the target: the rule then adds no cut)
    import seamcrafter.relief as relief

    V, F = shapes.icosphere(3)
    keep = V[F].mean(axis=1)[:, 2] > 0.0
    used, F = np.unique(F[keep], return_inverse=True)
    V, F = V[used], F.reshape(-1, 3)
    calls = []
    flatten = relief._Sub.flatten
    monkeypatch.setattr(relief._Sub, "flatten", lambda self, *a: calls.append(1) or flatten(self, *a))
    runs = {}
    for per_decade in (0.0, 2.0):
        calls.clear()
        _, info = geometric_seams(V, F, GeometricOptions(cuts_per_decade=per_decade, search_method="arap",
                                                         split_overlapping_after=None, search_lscm_first_above=0))
        runs[per_decade] = (len(calls), info["relief_cuts"])
    assert runs[2.0][0] < runs[0.0][0]
    assert runs[2.0][1] >= 0.8 * runs[0.0][1]


def test_every_component_gets_at_least_its_own_island(shapes):
    V, F, _ = shapes.cube()
    V2 = np.concatenate([V, V + [3.0, 0, 0]])
    F2 = np.concatenate([F, F + len(V)])
    s, _, _ = _scores(V2, F2)
    assert s.islands == 2 and s.distortion < 1e-9


def test_jittered_sphere_creases_are_treated_as_noise(shapes):
    V, F = shapes.icosphere(4)  # 5,120 faces
    rng = np.random.default_rng(7)
    Vn = V * (1 + 0.05 * rng.standard_normal((len(V), 1)))
    _, info = geometric_seams(Vn, F)
    assert info.get("creases_ignored_as_noise", 0) > 0 and info["crease_edges"] == 0


def _subdivided_cube(shapes, times=2):
    import trimesh

    V, F, _ = shapes.cube()
    for _ in range(times):
        V, F = trimesh.remesh.subdivide(V, F)
    return np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)


@pytest.mark.parametrize("theta_deg, bend_deg", [(30.0, 120.0), (-120.0, 30.0)])
def test_a_sheet_bent_sharply_at_a_non_manifold_edge_makes_it_a_crease(theta_deg, bend_deg):
    # four faces on the edge (0,0,0)-(0,0,1): a flat wall (its faces' third corners at 0 and
    # 180 degrees around the edge) and a fin, corners at 90 degrees and theta. The flattest
    # pair is the wall's; the fin pairs with itself, its normals (-1, 0, 0) and
    # (sin theta, -cos theta, 0) apart by bend_deg
    t = np.radians(theta_deg)
    V = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0.5], [-1, 0, 0.5], [0, 1, 0.5], [np.cos(t), np.sin(t), 0.5]])
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4], [1, 0, 5]])
    topo = edge_topology(F)
    links = face_links(V, F, topo)
    crease, noise = design_creases(V, F, topo, links, GeometricOptions(), 1)
    shared = int(np.flatnonzero((topo.E == [0, 1]).all(axis=1))[0])
    assert topo.face_count[shared] == 4 and noise == 0
    assert bool(crease[shared]) == (bend_deg > GeometricOptions().crease_angle)
    assert crease.sum() == crease[shared]  # nothing else bends


def test_straight_creases_that_fade_out_are_design_not_noise(shapes):
    # a sheet with three V-ridges along y, each sharp (> 89 degrees) only in its middle: the
    # creases end in mid-surface (slits, as on a rounded box's edges), 400+ of them -- what
    # jitter looks like by count, but they run dead straight, and noise zigzags
    nu, nv = 60, 200
    V, F = shapes.grid(nu, nv)
    x, y = V[:, 0] / nu, V[:, 1] / nv
    depth = 2.0 * np.sin(np.pi * y)  # the ridges' slope: above tan(44.5 deg) in the middle only
    ridge = np.abs(((x * 3) % 1.0) - 0.5) / 3  # distance to the nearest of three ridge lines
    V = np.column_stack([x, y, -depth * ridge])
    topo = edge_topology(F)
    links = face_links(V, F, topo)
    crease, noise = design_creases(V, F, topo, links, GeometricOptions(), 1)
    assert noise == 0 and crease.sum() > 300
    # the same count of creases, scattered (jitter), is still noise
    Vj = np.column_stack([x, y, 0.02 * np.random.default_rng(1).standard_normal(len(x))])
    crease_j, noise_j = design_creases(Vj, F, topo, face_links(Vj, F, topo), GeometricOptions(), 1)
    assert noise_j > 200 and crease_j.sum() == 0


def test_straightness_of_hand_made_polylines():
    V = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [3, 1, 0], [4, 1, 0]], dtype=float)
    assert _straightness(V, np.array([[0, 1], [1, 2], [2, 3]])) == 1.0  # straight on
    # straight at 1 and 2, right angles at 3 and 4: the median of (1, 1, 0, 0)
    assert _straightness(V, np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5]])) == 0.5
    assert _straightness(V, np.array([[0, 1], [2, 3]])) == 0.0  # no vertex where a line goes on


def test_creases_closing_into_loops_are_design_not_noise(shapes):
    # a cube split 16 ways per face: its 12 edges are 48 crease edges bounding 6 regions, no
    # crease ends mid-surface; more creases than noise_islands must not make them noise
    V, F = _subdivided_cube(shapes)
    topo = edge_topology(F)
    opt = GeometricOptions(noise_islands=10)
    crease, ignored = design_creases(V, F, topo, face_links(V, F, topo), opt, 1)
    assert crease.sum() == 48 and ignored == 0
    # only the allowed edges may be creases (a proxy's: those on the original mesh's creases)
    allowed = np.zeros(topo.n_edges, dtype=bool)
    allowed[np.flatnonzero(crease)[:4]] = True
    crease2, _ = design_creases(V, F, topo, face_links(V, F, topo), opt, 1, allowed)
    assert crease2.sum() == 4
    _, info = geometric_seams(V, F, opt)
    assert info["crease_edges"] == 48 and "creases_ignored_as_noise" not in info


def test_a_scale_split_that_does_not_help_is_undone_once(shapes, monkeypatch):
    # a trumpet (radius e^-z over 8 units, cut open along one line): its conformal map's area
    # scale spans 3.6 decades, so it is split at mid-scale. Told that no split lowers the
    # distortion, the split is undone -- and then not tried again
    import seamcrafter.geometric as geo
    from seamcrafter.topology import edge_lookup

    nu, nv = 24, 40
    F = shapes.grid_faces(nu, nv, wrap_u=True)
    j, i = np.divmod(np.arange(nu * (nv + 1)), nu)
    z = 8.0 * j / nv
    r = np.exp(-z)
    V = np.stack([r * np.cos(2 * np.pi * i / nu), r * np.sin(2 * np.pi * i / nu), z], axis=1)
    topo = edge_topology(F)
    seam = np.zeros(topo.n_edges, dtype=bool)
    line = np.array([[k * nu, (k + 1) * nu] for k in range(nv)])
    seam[edge_lookup(topo.E, len(V))(line)] = True
    calls = []
    real = geo.flatten_islands
    monkeypatch.setattr(geo, "flatten_islands", lambda *a, **k: calls.append(1) or real(*a, **k))
    monkeypatch.setattr(geo, "_weighted", lambda *a: 1.0)  # every island's distortion: 1
    before = seam.copy()
    splits, st = geo.split_collapsed(V, F, topo, seam, GeometricOptions())
    assert splits == 0 and (seam == before).all() and st is not None
    assert len(calls) == 3  # split, undo, done (it was 9: split and undo every round)


def test_seams_are_mesh_edges(shapes):
    V, F = shapes.icosphere(2)
    edges, _ = geometric_seams(V, F)
    E = {tuple(e) for e in edge_topology(F).E.tolist()}
    assert all(tuple(sorted(e)) in E for e in edges.tolist())


# ---------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------


def test_predict_writes_seams_mesh_and_preview(cli, cube_obj, tmp_path):
    out = tmp_path / "pred"
    result = cli("predict", cube_obj, "-o", out, "--json")
    assert result.exit_code == 0, result.output
    rec = json.loads(result.output.strip().splitlines()[-1])
    stem = cube_obj.stem
    for name in (f"{stem}.seams.json", f"{stem}.obj", f"{stem}.png"):
        assert (out / name).is_file()
    assert rec["islands"] == 1 and rec["distortion"] < 1e-9
    # the cube's one island in its square: which of the 11 cube nets the symmetric cube glues
    # into is a tie the last bit breaks; the least compact (3 + 3 squares, 5 x 2) fills 6/25
    assert 0.2 < rec["packing_fill"] <= 1.0
    # the written mesh re-scores the same, and its seams file drives unwrap to the same islands
    again = cli("score", out / f"{stem}.obj", "--json")
    assert json.loads(again.output)[0]["islands"] == 1
    redo = cli("unwrap", cube_obj, "--seams", out / f"{stem}.seams.json", "-o", tmp_path / "u.obj", "--json")
    assert redo.exit_code == 0, redo.output
    assert json.loads(redo.output)["islands"] == 1
    assert load_mesh(tmp_path / "u.obj").has_uv()


def test_a_big_meshs_outputs_are_made_side_by_side_and_are_the_same(shapes, tmp_path, monkeypatch):
    # over OUTPUTS_APART_ABOVE faces the OBJ is written by another process while this one
    # scores and draws the preview: byte for byte what one process writes
    import seamcrafter.jobs as jobs

    V, F = shapes.icosphere(3)
    ball = shapes.write_obj(tmp_path / "ball.obj", V, F)
    monkeypatch.setattr(jobs, "OUTPUTS_APART_ABOVE", 0)
    recs = [predict_file(ball, tmp_path / f"w{w}", options=PredictOptions(workers=w)) for w in (1, 2)]
    for name in ("ball.obj", "ball.png", "ball.seams.json"):
        assert (tmp_path / "w1" / name).read_bytes() == (tmp_path / "w2" / name).read_bytes()
    assert recs[0]["islands"] == recs[1]["islands"] >= 1
    header = (tmp_path / "w2" / "ball.obj").read_text().splitlines()[0]
    assert header == f"# written by seamcraft predict from ball.obj: {recs[1]['islands']} UV islands"
    # an error in the other process is raised here as it was raised there, and nothing is written
    import pytest

    from seamcrafter.errors import MeshError

    def refuse(*a, **k):
        raise MeshError(tmp_path / "w3" / "ball.obj", "cannot write this")

    monkeypatch.setattr(jobs, "mesh_bytes", refuse)
    with pytest.raises(MeshError, match="cannot write this"):
        predict_file(ball, tmp_path / "w3", options=PredictOptions(workers=2))
    assert not (tmp_path / "w3").exists() or not any((tmp_path / "w3").iterdir())


def test_predict_split_after_16_splits_a_sphere_that_split_after_0_cuts_to_the_cap(cli, shapes, tmp_path):
    V, F = shapes.noisy_icosphere(3)  # as in the test above: no symmetry for the last bit to break
    ball = shapes.write_obj(tmp_path / "ball.obj", V, F)
    recs = {}
    for name, extra in (("cut", ["--split-after", "0"]), ("split", ["--split-after", "16"]),
                        ("arap", ["--split-after", "0", "--search-flatten", "arap"])):
        result = cli("predict", ball, "-o", tmp_path / name, "--json", "--no-preview", *extra)
        assert result.exit_code == 0, result.output
        recs[name] = json.loads(result.output.strip().splitlines()[-1])
    assert recs["cut"]["generator"]["relief_splits"] == 0
    assert recs["split"]["generator"]["relief_splits"] >= 1
    assert recs["split"]["distortion"] < GeometricOptions().target_distortion < recs["cut"]["distortion"]
    assert recs["arap"]["distortion"] != recs["cut"]["distortion"]  # the search ranked cuts otherwise
    bad = cli("predict", ball, "-o", tmp_path / "bad", "--split-after", "-1")
    assert bad.exit_code == 2 and "--split-after" in bad.output


def test_predict_proxy_faces_sets_the_size_of_the_copy_a_big_mesh_is_searched_on(cli, shapes, tmp_path):
    V, F = shapes.grid(78, 78)  # 12,168 faces: over proxy_above
    V[:, 2] = 0.02 * np.sin(V[:, 0] / 7) * np.cos(V[:, 1] / 9)
    sheet = shapes.write_obj(tmp_path / "sheet.obj", V, F)
    recs = {}
    for name, n in (("default", None), ("coarse", "1500"), ("whole", "0")):
        extra = [] if n is None else ["--proxy-faces", n]
        result = cli("predict", sheet, "-o", tmp_path / name, "--json", "--no-preview", *extra)
        assert result.exit_code == 0, result.output
        recs[name] = json.loads(result.output.strip().splitlines()[-1])["generator"]
    assert abs(recs["default"]["proxy_faces"] - GeometricOptions().proxy_faces) < 0.1 * GeometricOptions().proxy_faces
    assert abs(recs["coarse"]["proxy_faces"] - 1500) < 150
    assert "proxy_faces" not in recs["whole"]
    bad = cli("predict", sheet, "-o", tmp_path / "bad", "--proxy-faces", "-5")
    assert bad.exit_code == 2 and "--proxy-faces" in bad.output


def test_predict_glb_without_preview(cli, cube_obj, tmp_path):
    out = tmp_path / "pred"
    result = cli("predict", cube_obj, "-o", out, "--format", "glb", "--no-preview")
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == [PREDICT_MANIFEST, f"{cube_obj.stem}.glb",
                                                     f"{cube_obj.stem}.seams.json"]


def test_predict_bad_input_is_one_line_and_goes_on(cli, cube_obj, tmp_path):
    bad = tmp_path / "broken.obj"
    bad.write_text("this is not a mesh\n")
    out = tmp_path / "pred"
    result = cli("predict", bad, cube_obj, "-o", out)
    assert result.exit_code == 1
    assert "broken.obj" in result.output and "Traceback" not in result.output
    assert (out / f"{cube_obj.stem}.obj").is_file()
    assert not (out / "broken.obj").exists() and not list(out.glob("*.part"))


def test_predict_without_o_writes_beside_the_input_and_leaves_it_byte_for_byte(cli, cube_obj, shapes, tmp_path):
    V, F = shapes.icosphere(1)
    sub = tmp_path / "elsewhere"
    sub.mkdir()
    ball = shapes.write_obj(sub / "ball.obj", V, F)
    before = {p: p.read_bytes() for p in (cube_obj, ball)}
    result = cli("predict", cube_obj, ball, "--json")
    assert result.exit_code == 0, result.output
    recs = [json.loads(x) for x in result.stdout.strip().splitlines()]
    for mesh in (cube_obj, ball):
        names = sorted(p.name for p in mesh.parent.iterdir() if not p.name.startswith("."))
        assert {f"{mesh.stem}.seams.json", f"{mesh.stem}.uv.obj", f"{mesh.stem}.uv.png", mesh.name} <= set(names)
        assert mesh.read_bytes() == before[mesh]
        assert load_mesh(mesh.parent / f"{mesh.stem}.uv.obj").has_uv()
    assert {Path(r["outputs"]["mesh"]).name for r in recs} == {"cube.uv.obj", "ball.uv.obj"}
    # a rerun beside the inputs resumes, as one into a folder does
    again = cli("predict", cube_obj, ball, "--json")
    assert all(json.loads(x)["resumed"] for x in again.stdout.strip().splitlines())
    # and unwrap without -o writes NAME.uv.obj beside its mesh too
    (cube_obj.parent / "cube.uv.obj").unlink()
    u = cli("unwrap", cube_obj, "--seams", cube_obj.parent / "cube.seams.json")
    assert u.exit_code == 0, u.output
    assert load_mesh(cube_obj.parent / "cube.uv.obj").has_uv() and cube_obj.read_bytes() == before[cube_obj]


def test_no_command_writes_over_its_input_mesh(cli, cube_obj, tmp_path):
    before = cube_obj.read_bytes()
    pred = cli("predict", cube_obj, "-o", cube_obj.parent)  # would write cube.obj into its own folder
    assert pred.exit_code == 1 and "overwrite the input" in pred.output, pred.output
    unw = cli("unwrap", cube_obj, "--seams-from-uv", "-o", cube_obj)
    assert_one_line = [x for x in unw.output.strip().splitlines()]
    assert unw.exit_code == 1 and len(assert_one_line) == 1 and "overwrite the input" in unw.output
    assert cube_obj.read_bytes() == before
    # a folder's meshes need a folder for their results: beside them, a rerun would find its own outputs
    folder = cli("predict", cube_obj.parent)
    assert folder.exit_code == 2 and "-o" in folder.output


def test_predict_refuses_inputs_whose_outputs_would_collide(cli, cube_obj, tmp_path):
    other = tmp_path / "sub"
    other.mkdir()
    twin = other / cube_obj.name
    twin.write_bytes(cube_obj.read_bytes())
    result = cli("predict", cube_obj, twin, "-o", tmp_path / "pred")
    assert result.exit_code == 2
    assert "overwrite" in result.output


def test_predict_rerun_resumes_and_redoes_what_changed(cli, cube_obj, shapes, tmp_path):
    out = tmp_path / "pred"
    V, F = shapes.icosphere(1)
    ball = shapes.write_obj(cube_obj.parent / "ball.obj", V, F)
    first = cli("predict", cube_obj, ball, "-o", out, "--json", "--no-preview")
    assert first.exit_code == 0, first.output
    recs = [json.loads(x) for x in first.stdout.strip().splitlines()]
    assert len(recs) == 2 and not any(r.get("resumed") for r in recs)
    stamp = (out / "cube.obj").stat().st_mtime_ns
    # same files, same options: nothing is predicted again, the records come back
    again = cli("predict", cube_obj, ball, "-o", out, "--json", "--no-preview")
    assert again.exit_code == 0, again.output
    back = {r["mesh"]: r for r in map(json.loads, again.stdout.strip().splitlines())}
    assert all(r["resumed"] for r in back.values())
    assert back[str(cube_obj)]["islands"] == 1 and (out / "cube.obj").stat().st_mtime_ns == stamp
    line = cli("predict", cube_obj, "-o", out, "--no-preview")
    assert "resumed" in line.output
    # how many processes run never changes a result: another --workers resumes too
    more = cli("predict", cube_obj, ball, "-o", out, "--json", "--no-preview", "--workers", "2")
    assert all(json.loads(x)["resumed"] for x in more.stdout.strip().splitlines())
    # other options, a changed file, a missing output, --force: predicted again
    other = cli("predict", cube_obj, "-o", out, "--json", "--no-preview", "--target-distortion", "0.02")
    assert not json.loads(other.stdout.strip().splitlines()[-1]).get("resumed")
    shapes.write_obj(ball, V * 2.0, F)
    (out / "cube.seams.json").unlink()
    redo = cli("predict", cube_obj, ball, "-o", out, "--json", "--no-preview", "--target-distortion", "0.02")
    assert not any(json.loads(x).get("resumed") for x in redo.stdout.strip().splitlines())
    forced = cli("predict", cube_obj, "-o", out, "--json", "--no-preview", "--target-distortion", "0.02", "--force")
    assert not json.loads(forced.stdout.strip().splitlines()[-1]).get("resumed")


def test_predict_manifest_torn_line_is_ignored(cube_obj, tmp_path):
    out = tmp_path / "pred"
    first = predict_many([cube_obj], out, preview=False)
    assert first[0]["ok"] and not first[0].get("resumed")
    with open(out / PREDICT_MANIFEST, "a") as fh:
        fh.write('{"stem": "cube", "key": "x')  # a run killed mid-line
    again = predict_many([cube_obj], out, preview=False)
    assert again[0]["resumed"] and again[0]["islands"] == first[0]["islands"]


def _segfault_on_cube(mesh_path, *args, **kwargs):
    import os
    import signal

    if Path(mesh_path).stem == "cube":
        import faulthandler

        faulthandler.disable()  # pytest's would print the child's stack: noise, not a failure
        os.kill(os.getpid(), signal.SIGSEGV)
    return _REAL_PREDICT_FILE(mesh_path, *args, **kwargs)


def _stall_on_cube(mesh_path, *args, **kwargs):
    import time

    if Path(mesh_path).stem == "cube":
        time.sleep(30)
    return _REAL_PREDICT_FILE(mesh_path, *args, **kwargs)


@pytest.mark.parametrize("fake, limit, why", [(_segfault_on_cube, 0.0, "the process died (SIGSEGV)"),
                                              (_stall_on_cube, 1.0, "no result within 1 s")])
def test_predict_a_crash_or_stall_fails_that_mesh_only(monkeypatch, cube_obj, shapes, tmp_path, fake, limit, why):
    import seamcrafter.jobs as jobs

    V, F = shapes.icosphere(1)
    ball = shapes.write_obj(cube_obj.parent / "ball.obj", V, F)
    monkeypatch.setattr(jobs, "predict_file", fake)  # the forked child runs it
    seen = []
    recs = predict_many([cube_obj, ball], tmp_path / "pred", preview=False, workers=2, limit_s=limit,
                        on_record=seen.append)
    assert [r["mesh"] for r in recs] == [str(cube_obj), str(ball)]  # in the order given
    assert recs[0]["ok"] is False and recs[0]["error"] == why or recs[0]["error"].startswith(why)
    assert recs[1]["ok"] is True and (tmp_path / "pred" / "ball.obj").is_file()
    assert len(seen) == 2
    assert not (tmp_path / "pred" / "cube.obj").exists() and not list((tmp_path / "pred").glob("*.part"))
    # the failure isn't recorded as done: a rerun tries the mesh again, the finished one resumes
    monkeypatch.setattr(jobs, "predict_file", _REAL_PREDICT_FILE)
    again = predict_many([cube_obj, ball], tmp_path / "pred", preview=False)
    assert again[0]["ok"] and not again[0].get("resumed") and again[1]["resumed"]


def test_preview_names_stay_distinct_for_same_stem_in_two_formats(tmp_path):
    from seamcrafter.jobs import preview_names

    paths = [tmp_path / "a" / "m.obj", tmp_path / "a" / "m.glb", tmp_path / "b" / "m.obj", tmp_path / "c.obj"]
    names = preview_names(paths)
    assert len(set(names)) == len(names) == 4
    assert names[0] == "a__m.obj.png" and names[3] == "c.obj.png"
    assert preview_names([tmp_path / "x.obj", tmp_path / "y.glb"]) == ["x.png", "y.png"]


def test_decimated_proxy_keeps_vertices_topology_and_size(shapes):
    from seamcrafter.decimate import decimate_in_place
    from seamcrafter.topology import edge_topology

    V, F = shapes.icosphere(4)  # 5,120 faces, closed, genus 0
    keep, Fp = decimate_in_place(V, F, 800)
    assert abs(len(Fp) - 800) <= 4
    assert len(np.unique(keep)) == len(keep) and keep.max() < len(V)
    # Euler characteristic of a sphere, and still closed: V - E + F = 2, no boundary
    topo = edge_topology(Fp)
    assert len(np.unique(Fp)) - topo.n_edges + len(Fp) == 2
    assert (topo.face_count == 2).all()


def test_traced_edges_follow_the_cheapest_path(shapes):
    from seamcrafter.geometric import trace_edges
    from seamcrafter.topology import edge_topology

    V, F = shapes.grid(4, 4)  # 5 x 5 vertices, id = row * 5 + col
    topo = edge_topology(F)
    cost = np.linalg.norm(V[topo.E[:, 0]] - V[topo.E[:, 1]], axis=1)
    # corner to corner along the bottom row: the four edges of that row
    edges = trace_edges(V, F, topo, np.array([[0, 4]]), cost)
    assert sorted(map(tuple, edges)) == [(0, 1), (1, 2), (2, 3), (3, 4)]
    # the diagonal (0,0) -> (4,4) runs along the rising diagonals: 4 edges, not 8
    edges = trace_edges(V, F, topo, np.array([[24, 0]]), cost)
    assert sorted(map(tuple, edges)) == [(0, 6), (6, 12), (12, 18), (18, 24)]


def test_big_meshes_are_searched_on_a_proxy_and_unwrap_cleanly(shapes):
    V, F = shapes.icosphere(4)
    opt = PredictOptions(geometric=GeometricOptions(proxy_above=2000, proxy_faces=600))
    uv, info = predict_uv(Mesh(V, F), opt)
    assert info["generator"]["proxy_faces"] <= 610
    s = evaluate(V, F, uv).scores
    assert s.flipped_fraction == 0 and s.overlap_fraction == 0
    assert s.islands <= 4 and s.distortion < 0.5
    # every seam is an edge of the full mesh
    from seamcrafter.topology import edge_lookup, edge_topology

    assert (edge_lookup(edge_topology(F).E, len(V))(info["seam_edges"]) >= 0).all()


def test_small_parts_the_proxy_misjudged_get_relief_cuts_on_the_mesh(shapes):
    # a sphere and five small ones, searched on a 600-face proxy: the small spheres are judged
    # there at a fraction of their faces, and come back over the target; being small (320 faces
    # each, under proxy_relief_faces), they are relieved again on the mesh itself
    from seamcrafter.metrics import face_geometry

    Vb, Fb = shapes.noisy_icosphere(4)  # noise: no symmetry for the last bit to break
    V = np.concatenate([Vb] + [shapes.noisy_icosphere(2, seed=1 + k)[0] * 0.2 + [3.0 + k, 0, 0] for k in range(5)])
    Fs = shapes.icosphere(2)[1]
    n_small = Fs.max() + 1  # vertices of each small sphere
    F = np.concatenate([Fb] + [Fs + len(Vb) + k * n_small for k in range(5)])
    small = np.arange(len(Fb), len(F))
    area = face_geometry(V, F).area[small]
    out = {}
    for faces in (0, 500):
        g = GeometricOptions(proxy_above=2000, proxy_faces=600, proxy_relief_faces=faces)
        uv, info = predict_uv(Mesh(V, F), PredictOptions(geometric=g))
        ev = evaluate(V, F, uv)
        assert ev.scores.flipped_fraction == 0 and ev.scores.overlap_fraction == 0
        out[faces] = ((ev.face_distortion[small] * area).sum() / area.sum(), info["generator"].get("mesh_relief_cuts", 0))
    assert out[0][1] == 0 and out[500][1] > 0
    assert out[500][0] < 0.9 * out[0][0]


def test_refining_a_candidate_glues_flat_halves_back_and_relieves_a_closed_sphere(shapes):
    # a flat 8 x 8 sheet cut in two by a straight candidate seam: the union of the halves is
    # flat (distortion 0), so refinement glues them back across the candidate's seam
    from seamcrafter.unwrap import unwrap

    V, F = shapes.grid(8)
    line = np.array([[j * 9 + 4, (j + 1) * 9 + 4] for j in range(8)])  # the column x = 4
    edges, info = geometric_seams(V, F, initial_seams=line)
    assert info["initial_seam_edges"] == 8 and info["merges"] == 1
    assert len(edges) == 0
    # a closed sphere given a short candidate cut: opened by it (no other opening cut) and
    # relieved where it stretches; the candidate's own seam is kept
    Vs, Fs = shapes.noisy_icosphere(3)
    topo = edge_topology(Fs)
    cut = topo.E[:1]
    edges, info = geometric_seams(Vs, Fs, initial_seams=cut)
    assert info["opening_cuts"] == 0 and info["relief_cuts"] > 0
    assert {tuple(e) for e in cut.tolist()} <= {tuple(e) for e in np.sort(edges, axis=1).tolist()}
    uv, rep, _ = unwrap(Vs, Fs, edges)
    s = evaluate(Vs, Fs, uv).scores
    assert s.flipped_fraction == 0.0 and s.overlap_fraction == 0.0
    with pytest.raises(ValueError, match="not edges of the mesh"):
        geometric_seams(V, F, initial_seams=np.array([[0, 80]]))


def test_random_restarts_are_candidates_chosen_by_the_rule(cli, tmp_path, shapes):
    # a bumpy closed sphere: the default seams and 3 searches restarted from random seams; the
    # kept one is what the rule picks among the scored candidates, and reruns agree
    from seamcrafter.geometric import random_seams
    from seamcrafter.metrics import Scores
    from seamcrafter.prediction import choose_candidate

    V, F = shapes.icosphere(3)
    V = V * (1 + 0.15 * np.sin(4 * V[:, :1]) * np.cos(3 * V[:, 1:2]))
    seams = random_seams(V, F, 30, seed=1)
    E = {tuple(e) for e in edge_topology(F).E.tolist()}
    assert len(seams) >= 30 and all(tuple(e) in E for e in seams.tolist())
    np.testing.assert_array_equal(seams, random_seams(V, F, 30, seed=1))
    path = shapes.write_obj(tmp_path / "bumpy.obj", V, F)
    runs = []
    for out in ("a", "b"):
        result = cli("predict", path, "-o", tmp_path / out, "--restarts", 3, "--json", "--no-preview")
        assert result.exit_code == 0, result.output
        runs.append(json.loads([line for line in result.output.splitlines() if line.startswith("{")][0]))
    rec = runs[0]
    names = [c["candidate"] for c in rec["candidates"]]
    assert names == ["geometric", "restart:0", "restart:1", "restart:2"]
    got = choose_candidate([Scores(faces=len(F), uv_coverage=1.0, islands=c["islands"], distortion=c["distortion"],
                                   symmetric_dirichlet=4.0, texel_off_2x=0.0, area_distortion_worst=1.0, area_distortion_mean=1.0, flipped_fraction=0.0, overlap_fraction=0.0, packing_fill=0.5, seam_length=1.0,
                                   seam_edges=c["seam_edges"], degenerate_faces=0, degenerate_islands=0,
                                   zero_area_uv_faces=0) for c in rec["candidates"]])[0]
    assert rec["winner"] == names[got] and rec["islands"] == rec["candidates"][got]["islands"]
    assert runs[1]["candidates"] == rec["candidates"]


def test_closed_components_sharing_vertices_are_opened_each(shapes):
    # two closed spheres on the same vertices (one the other's faces, offset by a rotation of
    # each face's corners so they're distinct faces): every edge is non-manifold, sheets are
    # paired, and the components share every vertex -- the opening sweeps must not meet
    from seamcrafter.geometric import _far_paths
    from seamcrafter.topology import weighted_graph

    V, F = shapes.icosphere(1)
    comp = np.repeat([0, 1], len(F))
    F2 = np.concatenate([F, F[:, [1, 2, 0]]])
    E = edge_topology(F2).E
    graph = weighted_graph(len(V), E[:, 0], E[:, 1], np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1))
    paths = _far_paths(graph, F2, comp, np.array([0, 1]))
    assert len(paths) == 2 and all(len(p) >= 2 for p in paths)
    # far apart: each path joins two vertices about a diameter apart (unit sphere, geodesic ~ pi)
    for p in paths:
        assert np.linalg.norm(V[p[0]] - V[p[-1]]) > 1.9


# ----------------------------------------------------------------------------------------------
# merging a finished layout's islands back (merge_islands)
# ----------------------------------------------------------------------------------------------


def _cube_six(shapes):
    from seamcrafter.unwrap import unwrap

    V, F, names = shapes.cube()
    seams = uv_seam_edges(F, shapes.cube_six_layout(V, F, names))  # the 12 cube edges
    opt = PredictOptions().unwrap
    uv, rep, _, islands = unwrap(V, F, seams, opt, return_islands=True)
    assert rep.islands == 6
    return V, F, uv, islands, opt


@pytest.mark.parametrize("attach", [True, False])
def test_six_cube_faces_merge_into_fewer_islands_that_stay_undistorted(shapes, attach):
    from seamcrafter.merge import merge_islands
    from seamcrafter.unwrap import unwrap

    V, F, uv, islands, opt = _cube_six(shapes)
    edges, merges, reuse = merge_islands(V, F, uv, islands, GeometricOptions(merge_attach=attach), opt)
    assert merges >= 1
    assert len(reuse.pieces) == 6 - merges
    # two cube faces sharing an edge unfold flat: no union may add distortion (parts have 0)
    uv2, rep, _ = unwrap(V, F, edges, opt, reuse=reuse)
    s = evaluate(V, F, uv2).scores
    assert s.islands == rep.islands == 6 - merges
    assert s.distortion == pytest.approx(0.0, abs=1e-9)
    assert s.flipped_fraction == 0.0 and s.overlap_fraction == 0.0
    # the glued edges are no seams any more; every edge left is one of the cube's edges
    before = set(map(tuple, np.sort(uv_seam_edges(F, uv), axis=1)))
    after = set(map(tuple, np.sort(edges, axis=1)))
    assert after < before and len(before) - len(after) >= merges


@pytest.mark.parametrize("attach", [True, False])
def test_a_merged_layout_is_reused_as_it_is(shapes, attach):
    from seamcrafter.merge import merge_islands
    from seamcrafter.unwrap import unwrap

    V, F, uv, islands, opt = _cube_six(shapes)
    edges, merges, reuse = merge_islands(V, F, uv, islands, GeometricOptions(merge_attach=attach), opt)
    uv2, _, _, again = unwrap(V, F, edges, opt, reuse=reuse, return_islands=True)
    # every island came from the merge, none was flattened again: same layouts up to packing
    layouts = {tuple(x[0]): x[2][x[1]] for x in reuse.pieces}
    for faces, Fl, uv_l, *_ in again.pieces:
        assert np.array_equal(uv_l[Fl], layouts[tuple(faces)])


@pytest.mark.parametrize("attach", [True, False])
def test_two_halves_of_a_folded_sheet_are_glued_back_flat(shapes, attach):
    """A grid folded 179 degrees about x = 4, its halves apart: glued, the sheet is developable
    and unfolds without distortion or overlap, so the merge is made."""
    from seamcrafter.merge import merge_islands
    from seamcrafter.unwrap import unwrap

    V, F = shapes.grid(8, 8)
    right = V[:, 0] > 4 + 1e-9
    dx, phi = V[right, 0] - 4, np.radians(179.0)
    V[right, 0], V[right, 2] = 4 + dx * np.cos(phi), dx * np.sin(phi)
    topo = edge_topology(F)
    mid = topo.E[(np.abs(V[topo.E, 0] - 4) < 1e-9).all(axis=1)]
    opt = PredictOptions().unwrap
    uv, rep, _, islands = unwrap(V, F, mid, opt, return_islands=True)
    assert rep.islands == 2
    edges, merges, reuse = merge_islands(V, F, uv, islands, GeometricOptions(merge_attach=attach), opt)
    assert merges == 1 and len(edges) == 0
    uv2, _, _ = unwrap(V, F, edges, opt, reuse=reuse)
    s = evaluate(V, F, uv2).scores
    assert s.islands == 1
    assert s.distortion < 1e-9 and s.overlap_fraction == 0.0


def test_an_island_attached_to_a_flat_neighbour_keeps_its_layout_and_lies_flat(shapes):
    """A planar 4 x 2 grid cut at x = 2 into two islands, each flattened isometrically: the
    right one attached to the left along the cut lies exactly where the plane has it (the left
    island's layout is kept as it was), one UV per vertex, distortion 0. With a slit into the
    left island ending on the cut's middle vertex, it is glued along one edge of the cut only
    (past that vertex the left island meets the cut in two corners)."""
    from seamcrafter.merge import attach_island
    from seamcrafter.metrics import face_geometry
    from seamcrafter.unwrap import flatten_islands

    V, F = shapes.grid(4, 2)
    topo = edge_topology(F)
    on_cut = (np.abs(V[topo.E, 0] - 2) < 1e-9).all(axis=1)
    run = topo.E[on_cut]  # (2, 0)-(2, 1)-(2, 2)
    at = np.round(V[topo.E]).astype(int)  # the vertices' grid positions
    slit = topo.E[(at[..., 1] == 1).all(axis=1) & np.isin(at[..., 0], [1, 2]).all(axis=1)]  # (1, 1)-(2, 1)
    degenerate = face_geometry(V, F).degenerate
    for seams, glued in ((run, 2), (np.concatenate([run, slit]), 1)):
        st = flatten_islands(V, F, seams, PredictOptions().unwrap)
        left, right = sorted(st.pieces, key=lambda x: V[F[x[0]]].mean(axis=(0, 1))[0])
        union, keep = attach_island(V, F, left, right, run, degenerate)
        assert len(keep) == glued
        faces, Fl, uv = union[0], union[1], union[2]
        assert np.array_equal(faces, np.sort(np.concatenate([left[0], right[0]])))
        assert np.array_equal(uv[: len(left[2])], left[2])  # the left island's layout, untouched
        corner = uv[Fl]  # (f, 3, 2)
        # one rigid motion takes the plane onto the layout: edge lengths as in 3D, none flipped
        P = V[F[faces]][:, :, :2]
        for k in range(3):
            d3 = np.linalg.norm(P[:, (k + 1) % 3] - P[:, k], axis=1)
            d2 = np.linalg.norm(corner[:, (k + 1) % 3] - corner[:, k], axis=1)
            np.testing.assert_allclose(d2, d3, atol=1e-9)
        assert union[4] == 0
        n_vertices = len(np.unique(F[faces]))
        # one UV per vertex when glued whole; with the slit, two at its mouth and two at the
        # far end of the edge left cut
        assert len(uv) == n_vertices + (0 if glued == 2 else 2)
    # no edge to glue along: no union
    assert attach_island(V, F, left, right, np.zeros((0, 2), dtype=np.int64), degenerate) is None


@pytest.mark.parametrize("attach", [True, False])
def test_an_island_filling_a_hole_of_another_is_glued_in_all_round(shapes, attach):
    """A flat 6 x 6 grid cut around its middle 2 x 2 cells: a square island in a hole of the
    other. Their shared seam is a closed loop; glued (attached along all of it but one edge,
    whose two sides then meet in the same corners), the layout is one flat island again."""
    from seamcrafter.merge import merge_islands
    from seamcrafter.unwrap import unwrap

    V, F = shapes.grid(6, 6)
    topo = edge_topology(F)
    inner = (V[F][:, :, :2].mean(axis=1) > 2).all(axis=1) & (V[F][:, :, :2].mean(axis=1) < 4).all(axis=1)
    two, c1, c2 = topo.manifold_pairs()
    loop = topo.E[two[inner[c1 // 3] != inner[c2 // 3]]]
    assert len(loop) == 8
    opt = PredictOptions().unwrap
    uv, rep, _, islands = unwrap(V, F, loop, opt, return_islands=True)
    assert rep.islands == 2
    edges, merges, reuse = merge_islands(V, F, uv, islands, GeometricOptions(merge_attach=attach), opt)
    assert merges == 1
    uv2, rep2, _ = unwrap(V, F, edges, opt, reuse=reuse)
    s = evaluate(V, F, uv2).scores
    assert s.islands == 1 and rep2.islands == 1
    assert s.distortion < 1e-9 and s.overlap_fraction == 0.0 and s.flipped_fraction == 0.0


@pytest.mark.parametrize("attach", [True, False])
def test_halves_that_would_close_up_are_not_glued(shapes, attach):
    """An icosphere cut at its equator: its two hemispheres glued make a closed surface, which
    would have to be cut open again -- no merge."""
    from seamcrafter.merge import merge_islands
    from seamcrafter.unwrap import unwrap

    V, F = shapes.icosphere(2)
    topo = edge_topology(F)
    up = V[:, 2] > 1e-9
    # faces above / below the equator: cut the edges between a face with a vertex above and
    # one with a vertex below (a closed loop of edges)
    face_up = up[F].sum(axis=1) >= 2
    two, c1, c2 = topo.manifold_pairs()
    equator = topo.E[two[face_up[c1 // 3] != face_up[c2 // 3]]]
    opt = PredictOptions().unwrap
    uv, rep, _, islands = unwrap(V, F, equator, opt, return_islands=True)
    assert rep.islands == 2
    _, merges, reuse = merge_islands(V, F, uv, islands, GeometricOptions(merge_attach=attach), opt)
    assert merges == 0 and len(reuse.pieces) == 2


def test_max_islands_keeps_gluing_past_the_slack(shapes):
    """The cube's six faces: with the default slack the glued strips stay undistorted (3 or
    more islands); asked for at most 2, merging goes on past the slack and gets there (every
    union lies flat without a fold, at the price of distortion)."""
    from seamcrafter.layout import merge_final
    from seamcrafter.unwrap import unwrap

    V, F, names = shapes.cube()
    seams = uv_seam_edges(F, shapes.cube_six_layout(V, F, names))
    counts = {}
    for cap in (None, 2):
        opt = PredictOptions(geometric=GeometricOptions(max_islands=cap))
        uv, rep, _, islands = unwrap(V, F, seams, opt.unwrap, return_islands=True)
        uv, rep, edges, merges, _ = merge_final(Mesh(V, F), uv, rep, islands, opt)
        s = evaluate(V, F, uv).scores
        assert s.flipped_fraction == 0.0 and s.overlap_fraction == 0.0
        assert s.islands == rep.islands == 6 - merges
        counts[cap] = (s.islands, s.distortion)
    assert counts[None][0] >= 3 and counts[None][1] < 1e-9
    assert counts[2][0] <= 2


def test_predict_merge_options(cli, cube_obj, tmp_path):
    ok = cli("predict", cube_obj, "-o", tmp_path / "a", "--no-merge", "--no-preview", "--json")
    assert ok.exit_code == 0, ok.output
    capped = cli("predict", cube_obj, "-o", tmp_path / "b", "--max-islands", "1", "--no-preview", "--json")
    assert capped.exit_code == 0, capped.output
    assert json.loads(capped.output.strip().splitlines()[-1])["islands"] == 1
    bad = cli("predict", cube_obj, "-o", tmp_path / "c", "--max-islands", "0")
    assert bad.exit_code == 2 and "max-islands" in bad.output


def test_a_max_islands_that_cannot_be_met_is_said(cli, shapes, tmp_path):
    """Two separate cubes can't be one island: asked for 1, predict gives 2 and says why."""
    V, F, _ = shapes.cube()
    path = shapes.write_obj(tmp_path / "two_cubes.obj", np.concatenate([V, V + 3.0]), np.concatenate([F, F + len(V)]))
    line = cli("predict", path, "-o", tmp_path / "out", "--max-islands", "1", "--no-preview")
    assert line.exit_code == 0, line.output
    assert "2 islands" in line.output and "note: 2 islands: no more neighbours glue flat" in line.output
    rec = cli("predict", path, "-o", tmp_path / "out2", "--max-islands", "1", "--no-preview", "--json")
    r = json.loads(rec.output.strip().splitlines()[-1])
    assert r["islands"] == 2 and any("max_islands 1" in n for n in r["notes"])


def test_the_same_mesh_in_other_units_gets_the_same_seams_and_layout(shapes):
    # scaling by a power of two is exact in floating point, so any difference would come from
    # a length compared with a constant somewhere (libigl's ARAP dynamics did: the icosphere
    # got 1 to 3 islands depending on its units)
    V, F = shapes.icosphere(3)
    uv0, info0 = predict_uv(Mesh(V, F))
    for k in (-12, 12):
        uv, info = predict_uv(Mesh(V * 2.0**k, F))
        assert np.array_equal(np.sort(info["seam_edges"], axis=0), np.sort(info0["seam_edges"], axis=0)), k
        assert np.array_equal(uv, uv0), k  # packed into [0, 1]^2: the very same numbers


def test_arap_unwrap_is_unit_free(shapes):
    from seamcrafter.unwrap import UnwrapOptions, unwrap

    V, F = shapes.icosphere(2)
    keep = V[F].mean(axis=1)[:, 2] > -0.3  # a cap: open, curved, ARAP has work to do
    F = F[keep]
    opt = UnwrapOptions(method="arap")
    uv0, rep0, _ = unwrap(V, F, np.zeros((0, 2), dtype=np.int64), opt)
    for k in (-12, 12):
        uv, rep, _ = unwrap(V * 2.0**k, F, np.zeros((0, 2), dtype=np.int64), opt)
        assert np.array_equal(uv, uv0), k


@pytest.mark.parametrize("fast", [False, True])
def test_a_proxy_out_of_reach_leaves_the_decimatable_parts_their_share(shapes, monkeypatch, fast):
    # 300 tetrahedra (4 faces each: closed, they can't lose a face with the topology kept) and
    # a sphere of 1280 faces, searched on a proxy of 200 faces. MeshLab's first decimation can
    # only take faces from the sphere, and would leave it a handful; its second keeps it ~200.
    # meshoptimizer (fast) collapses the tetrahedra away, which MeshLab then keeps whole, and
    # leaves the sphere ~200 in one pass; the second pass then gives it ~400
    from seamcrafter import decimate

    if fast:
        pytest.importorskip("meshoptimizer")
    else:
        monkeypatch.setattr(decimate, "meshopt_simplify", lambda *a: None)
    Vs, Fs = shapes.icosphere(3)
    tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64) * 0.05
    tF = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    Vs_all, Fs_all = [Vs], [Fs]
    n = len(Vs)
    for k in range(300):
        Vs_all.append(tet + [3.0 + (k % 20) * 0.2, (k // 20) * 0.2, 0.0])
        Fs_all.append(tF + n)
        n += 4
    V, F = np.concatenate(Vs_all), np.concatenate(Fs_all)
    keep, Fp = decimate.decimate_in_place(V, F, 200)
    on_sphere = (keep[Fp] < len(Vs)).all(axis=1).sum()
    assert len(Fp) - on_sphere == 1200  # the tetrahedra whole
    assert (150 <= on_sphere <= 250) if fast else (on_sphere <= 20)  # the sphere its share, or crushed
    edges, info = geometric_seams(V, F, GeometricOptions(proxy_above=1000, proxy_faces=200))
    lo, hi = (1200 + 350, 1200 + 450) if fast else (1200 + 150, 1200 + 250)
    assert lo <= info["proxy_faces"] <= hi, info["proxy_faces"]


# -- big meshes of many parts: predicted chunk by chunk ---------------------------------------


def _parts(shapes, levels, spacing=3.0):
    """Icospheres of the given subdivision levels side by side, one part each, each stretched
    along z a little more than the one before (so none is a copy of another): (V, F)."""
    Vs, Fs, n = [], [], 0
    for k, level in enumerate(levels):
        V, F = shapes.icosphere(level)
        Vs.append(V * [1.0, 1.0, 1.0 + 0.1 * k] + [spacing * k, 0.0, 0.0])
        Fs.append(F + n)
        n += len(V)
    return np.concatenate(Vs), np.concatenate(Fs)


def test_part_chunks_are_runs_of_whole_parts_in_face_order(shapes):
    from dataclasses import replace

    from seamcrafter.parts import part_chunks

    # parts of 80, 1280, 80, 80, 1280, 80 faces, chunks closed at 1000 faces: [80, 1280] and
    # [80, 80, 1280]; the last 80 is too few for a chunk of its own and joins the one before
    V, F = _parts(shapes, [1, 3, 1, 1, 3, 1])
    g = GeometricOptions(parts_above=2000, parts_faces=1000)
    chunks = part_chunks(F, g)
    assert [len(c) for c in chunks] == [1360, 1520]
    assert np.array_equal(chunks[0], np.arange(1360)) and np.array_equal(chunks[1], np.arange(1360, 2880))
    # predicted whole: not over parts_above, one part, all in one chunk, or an island limit
    assert part_chunks(F, replace(g, parts_above=len(F))) is None
    assert part_chunks(shapes.icosphere(4)[1], replace(g, parts_above=100)) is None
    assert part_chunks(F, replace(g, parts_faces=10_000)) is None
    assert part_chunks(F, replace(g, max_islands=12)) is None
    # a mesh of at most twice parts_faces would be one chunk: it is cut in chunks of half as many
    # (six parts of 80 faces: three chunks of 160; eight: two of 320, at parts_faces itself)
    small = GeometricOptions(parts_above=300, parts_faces=300)
    assert [len(c) for c in part_chunks(_parts(shapes, [1] * 6)[1], small)] == [160, 160, 160]
    assert [len(c) for c in part_chunks(_parts(shapes, [1] * 8)[1], small)] == [320, 320]
    assert part_chunks(_parts(shapes, [1] * 3)[1], small) is None  # 240 faces: not over parts_above
    # parts are vertex-connected: two spheres sharing one vertex are one part
    V2, F2 = _parts(shapes, [3, 3], spacing=0.0)
    F2 = F2.copy()
    F2[F2 == len(V2) // 2] = 0  # the second sphere's first vertex welded onto the first's
    assert part_chunks(F2, GeometricOptions(parts_above=100, parts_faces=100)) is None
    # at most parts_max_chunks chunks: twelve parts of 80 faces at parts_faces 80 would be
    # twelve chunks; capped at 5, chunks close at ceil(960 / 5) = 192 faces: three parts each
    many = GeometricOptions(parts_above=100, parts_faces=80, parts_max_chunks=5)
    F12 = _parts(shapes, [1] * 12)[1]
    assert [len(c) for c in part_chunks(F12, replace(many, parts_max_chunks=0))] == [80] * 12
    capped = part_chunks(F12, many)
    assert [len(c) for c in capped] == [240] * 4
    assert np.array_equal(np.concatenate(capped), np.arange(960))
    # ... the faces counted those predicted: two parts left out, ten would be ten chunks; capped,
    # chunks of ceil(800 / 5) = 160 faces (counting all 960 would give runs of three: 3 chunks)
    leave = np.zeros(960, dtype=bool)
    leave[:160] = True
    assert [len(c) for c in part_chunks(F12, many, leave_out=leave)] == [160] * 5


def test_a_mesh_of_many_parts_gets_the_same_result_with_any_number_of_workers(shapes):
    from seamcrafter.geometric import mesh_creases, search_creases
    from seamcrafter.parts import _chunk_proxy, chunk_options, half_proxy, part_chunks, proxy_halves
    from seamcrafter.topology import edge_lookup

    V, F = _parts(shapes, [3, 2, 3, 2, 3])
    g = GeometricOptions(parts_above=2000, parts_faces=1000, proxy_above=3000, proxy_faces=1500)
    out = [predict_uv(Mesh(V, F), PredictOptions(geometric=g, workers=w)) for w in (1, 2, 3)]
    uv, info = out[0]
    for uv_w, info_w in out[1:]:
        assert np.array_equal(uv, uv_w) and np.array_equal(info["seam_edges"], info_w["seam_edges"])
    assert info["generator"]["parts_chunks"] == 3
    s = evaluate(V, F, uv).scores
    assert s.flipped_fraction == 0 and s.overlap_fraction == 0
    assert np.isfinite(uv).all() and (uv >= 0).all() and (uv <= 1).all()
    assert s.islands >= 5 and s.distortion < 0.1
    assert (edge_lookup(edge_topology(F).E, len(V))(info["seam_edges"]) >= 0).all()
    # each chunk got exactly the seams the generator and the merge give it alone, with its
    # share of the budget, its part of its half's proxy and of the creases judged on that half
    from seamcrafter.layout import unwrap_merged

    chunks = part_chunks(F, g)
    halves = proxy_halves(F, chunks, g)
    assert len(halves) == 2
    seams = {tuple(e) for e in np.sort(info["seam_edges"], axis=1).tolist()}
    total = 0
    for faces in chunks:
        half = [h for h in halves if np.isin(faces, h).all()]
        assert len(half) == 1  # the halves are runs of whole chunks
        proxy = half_proxy(V, F, half[0], g)
        creases, _ = search_creases(V, F, g, proxy, on_mesh=mesh_creases(V, F, g))
        verts, Fl = np.unique(F[faces], return_inverse=True)
        sub = Mesh(V[verts], Fl.reshape(-1, 3))
        opt = PredictOptions(geometric=chunk_options(g, len(faces) / len(F), len(F)))
        edges, _, flat = geometric_seams(sub.V, sub.F, opt.geometric, return_flat=True, proxy=_chunk_proxy(proxy, verts),
                                         creases=creases[verts])
        _, _, edges, _, islands = unwrap_merged(sub, edges, flat, opt)
        mine = {e for e in seams if e[0] in set(verts.tolist())}
        assert {tuple(e) for e in np.sort(verts[edges], axis=1).tolist()} == mine
        total += len(islands.pieces)
    assert total == info["unwrap"]["islands"]


def _pack_marked(monkeypatch, in_parent):
    """predict's packing of all the chunks' islands, marking ``in_parent`` (a list) while it runs."""
    import seamcrafter.pack as pack
    import seamcrafter.parts as parts_mod

    real_pack = pack.pack_islands

    def parent_pack(islands, **kw):
        in_parent.append(1)
        try:
            return real_pack(islands, **kw)
        finally:
            in_parent.pop()

    monkeypatch.setattr(parts_mod, "pack_islands", parent_pack)


def test_the_chunks_islands_are_packed_together_turned_as_their_chunks_turned_them(shapes, monkeypatch):
    import seamcrafter.pack as pack
    import seamcrafter.parts as parts_mod

    V, F = _parts(shapes, [2, 2, 2, 2])
    opt = PredictOptions(geometric=GeometricOptions(parts_above=500, parts_faces=300), workers=1)
    searched, in_parent = [], []
    real_rotation, real_pack = pack.min_area_rotation, pack.pack_islands
    monkeypatch.setattr(pack, "min_area_rotation", lambda p: searched.append(bool(in_parent)) or real_rotation(p))

    _pack_marked(monkeypatch, in_parent)
    uv, info = predict_uv(Mesh(V, F), opt)
    assert info["generator"]["parts_chunks"] == 4
    # every island's rotation was found once, in its chunk; none again when all are packed
    assert searched and not any(searched)
    # ... and the layout is the one a fresh search of every rotation gives
    monkeypatch.setattr(parts_mod, "pack_islands", lambda islands, rotations=None, **kw: real_pack(islands, **kw))
    uv_fresh, _ = predict_uv(Mesh(V, F), opt)
    assert np.array_equal(uv, uv_fresh)


def test_the_chunks_raster_their_islands_for_the_final_packing(shapes, monkeypatch):
    import seamcrafter.pack as pack
    import seamcrafter.parts as parts_mod

    V, F = _parts(shapes, [2, 2, 2, 2])
    opt = PredictOptions(geometric=GeometricOptions(parts_above=500, parts_faces=300), workers=1)
    rastered, in_parent = [], []
    real_masks, real_pack = pack._texel_masks, pack.pack_islands
    monkeypatch.setattr(pack, "_texel_masks", lambda pts, *a: rastered.append((bool(in_parent), len(pts))) or real_masks(pts, *a))

    _pack_marked(monkeypatch, in_parent)
    uv, info = predict_uv(Mesh(V, F), opt)
    # every island rastered in its chunk (4 chunks), none when all are packed
    assert [p for p, _ in rastered] == [False] * 4
    assert sum(n for _, n in rastered) == info["unwrap"]["islands"]
    # ... and the layout is the one the packing makes rastering them itself, on that texel
    monkeypatch.setattr(parts_mod, "pack_islands", lambda islands, masks=None, **kw: real_pack(islands, **kw))
    uv_here, _ = predict_uv(Mesh(V, F), opt)
    assert np.array_equal(uv, uv_here)


def test_small_meshes_are_searched_with_arap_whatever_the_search_method(shapes):
    from seamcrafter.geometric import search_flattening
    from seamcrafter.parts import chunk_options

    g = GeometricOptions(search_method="lscm", search_arap_below=1000)
    assert [search_flattening(g, n) for n in (1, 1000, 1001)] == ["arap", "arap", "lscm"]
    assert search_flattening(replace(g, search_arap_below=0), 1) == "lscm"
    # a chunk is searched as its whole mesh would be, however small the chunk
    assert chunk_options(g, 0.1, whole_faces=5000).search_method == "lscm"
    assert chunk_options(g, 0.1, whole_faces=5000).search_arap_below == 0
    assert chunk_options(g, 0.5, whole_faces=800).search_method == "arap"
    # ... and the seams follow: a 320-face sphere gets the ARAP search's seams by default,
    # the LSCM search's with the threshold off
    V, F = shapes.icosphere(2)
    seams = {name: np.sort(geometric_seams(V, F, o)[0], axis=1).tolist() for name, o in (
        ("default", GeometricOptions()), ("arap", GeometricOptions(search_method="arap")),
        ("off", GeometricOptions(search_arap_below=0)), ("lscm", GeometricOptions(search_arap_below=0, search_method="lscm")))}
    assert sorted(seams["default"]) == sorted(seams["arap"])
    assert sorted(seams["off"]) == sorted(seams["lscm"]) != sorted(seams["arap"])


def test_mid_sized_meshes_are_relieved_by_the_lscm_ranking_first_then_by_arap(shapes, monkeypatch):
    import seamcrafter.geometric as geometric
    from seamcrafter.geometric import lscm_first
    from seamcrafter.parts import chunk_options

    g = GeometricOptions()  # ARAP at most 1,000 faces; LSCM first above 500
    assert [lscm_first(g, n) for n in (1, 500, 501, 1000, 1001)] == [False, False, True, True, False]
    assert not lscm_first(replace(g, search_lscm_first_above=0), 800)
    # a chunk follows its whole mesh, however small the chunk
    assert chunk_options(g, 0.4, whole_faces=800).search_lscm_first_above == 1
    assert chunk_options(g, 0.4, whole_faces=400).search_lscm_first_above == 0
    assert chunk_options(g, 0.4, whole_faces=5000).search_lscm_first_above == 0
    # an open hemisphere of 640 faces, far over the target: cut by the LSCM ranking first,
    # then ARAP's relieves what it still finds over the target; ARAP throughout when off
    V, F = shapes.icosphere(3)
    keep = V[F].mean(axis=1)[:, 2] > 0.0
    used, F = np.unique(F[keep], return_inverse=True)
    V, F = V[used], F.reshape(-1, 3)
    assert 500 < len(F) <= 1000
    methods = []
    relieve = geometric._relieve
    monkeypatch.setattr(geometric, "_relieve", lambda *a: methods.append(a[7].method) or relieve(*a))
    runs = {}
    for first in (500, 0):
        methods.clear()
        edges, info = geometric_seams(V, F, replace(g, search_lscm_first_above=first))
        runs[first] = (list(methods), info)
    assert runs[500][0] == ["lscm", "arap"] and runs[0][0] == ["arap"]
    assert runs[500][1]["relief_cuts"] > 0
    for first in (500, 0):
        s, _, _ = _scores(V, F, options=PredictOptions(geometric=replace(g, search_lscm_first_above=first)))
        assert s.flipped_fraction == 0 and s.overlap_fraction == 0 and s.distortion < g.target_distortion


def test_a_mesh_in_parts_is_decimated_in_two_halves_each_to_its_share(shapes):
    from seamcrafter.geometric import decimate_to
    from seamcrafter.parts import half_proxy, part_chunks, proxy_halves

    # parts of 1280, 320, 1280, 320, 1280 faces in chunks [1280], [1600], [1600]: the first half
    # ends with the chunk that reaches half the faces (2,240): chunks 0-1 (2,880), then chunk 2
    V, F = _parts(shapes, [3, 2, 3, 2, 3])
    g = GeometricOptions(parts_above=2000, parts_faces=1000, proxy_above=3000, proxy_faces=1500)
    chunks = part_chunks(F, g)
    halves = proxy_halves(F, chunks, g)
    assert [len(h) for h in halves] == [2880, 1600]
    assert np.array_equal(np.concatenate(halves), np.concatenate(chunks))
    keep, Fp = half_proxy(V, F, halves[0], g)
    assert len(np.unique(keep)) == len(keep) and Fp.max() < len(keep)  # a subset of the vertices
    assert np.isin(keep, F[halves[0]]).all()  # of its half's own
    # decimated on its own, to its share of proxy_faces
    first = np.unique(F[halves[0]])
    k0, F0 = decimate_to(V[first], np.searchsorted(first, F[halves[0]]), round(1500 * 2880 / 4480))
    assert np.array_equal(first[k0], keep) and np.array_equal(F0, Fp)
    # one chunk holding more than half: the whole mesh, decimated to proxy_faces; small: none
    assert [len(h) for h in proxy_halves(F, [np.arange(len(F))], g)] == [len(F)]
    assert proxy_halves(F, chunks, replace(g, proxy_above=len(F))) == []


def test_a_chunk_starts_once_its_own_half_is_decimated(shapes, monkeypatch, tmp_path):
    # the first half (chunks 0-1) decimates slowly, the second (chunk 2) in a moment: chunk 2
    # is searched meanwhile, by the other process; and the result is one process's
    import time

    import seamcrafter.parts as parts_mod

    V, F = _parts(shapes, [3, 2, 3, 2, 3])
    g = GeometricOptions(parts_above=2000, parts_faces=1000, proxy_above=3000, proxy_faces=1500)
    real_proxy, real_seams = parts_mod.half_proxy, parts_mod.geometric_seams
    log = tmp_path / "starts"

    def slow_first(V_, F_, faces, opt):
        if len(faces) == 2880:
            time.sleep(2.0)
        return real_proxy(V_, F_, faces, opt)

    def logged(*a, **k):
        with open(log, "a") as fh:  # one short line from whichever process runs the chunk
            fh.write(f"{time.perf_counter()}\n")
        return real_seams(*a, **k)

    monkeypatch.setattr(parts_mod, "half_proxy", slow_first)
    monkeypatch.setattr(parts_mod, "geometric_seams", logged)
    t0 = time.perf_counter()
    uv2, info2 = predict_uv(Mesh(V, F), PredictOptions(geometric=g, workers=2))
    started = sorted(float(t) - t0 for t in log.read_text().split())
    assert len(started) == 3 and started[0] < 1.5 and started[1] > 2.0
    uv1, info1 = predict_uv(Mesh(V, F), PredictOptions(geometric=g, workers=1))
    assert np.array_equal(uv1, uv2) and np.array_equal(info1["seam_edges"], info2["seam_edges"])


def test_a_half_whose_decimation_fails_leaves_its_chunks_to_decimate_themselves(shapes, monkeypatch):
    # MeshLab failing on the first half: its chunks are searched as a mesh that size is (here:
    # whole, under proxy_above), the second half's on its proxy; a valid layout either way,
    # the same with any number of workers
    import seamcrafter.parts as parts_mod

    V, F = _parts(shapes, [3, 2, 3, 2, 3])
    g = GeometricOptions(parts_above=2000, parts_faces=1000, proxy_above=3000, proxy_faces=1500)
    real = parts_mod.half_proxy
    monkeypatch.setattr(parts_mod, "half_proxy", lambda V_, F_, faces, opt: None if len(faces) == 2880 else real(V_, F_, faces, opt))
    runs = [predict_uv(Mesh(V, F), PredictOptions(geometric=g, workers=w)) for w in (1, 2)]
    (uv, info), (uv2, info2) = runs
    assert np.array_equal(uv, uv2) and np.array_equal(info["seam_edges"], info2["seam_edges"])
    s = evaluate(V, F, uv).scores
    assert np.isfinite(uv).all() and s.flipped_fraction == 0 and s.overlap_fraction == 0
    # only chunk 2 (1,600 faces, the second half) was searched on a proxy: that half's
    assert info["generator"]["proxy_faces"] == len(real(V, F, np.arange(2880, 4480), g)[1])


def test_chunk_options_share_the_budget_but_not_the_noise_rule():
    from seamcrafter.parts import chunk_options

    g = GeometricOptions(work_faces=100_000, noise_islands=200, parts_budget=2.0)
    c = chunk_options(g, 0.1)
    assert c.work_faces == 20_000 and c.noise_islands == 200 and c.parts_above == 0
    assert chunk_options(g, 0.7).work_faces == 100_000  # never more than the whole mesh's


@pytest.mark.parametrize("noise, whole_creases", [(0.03, 227), (0.05, 0)])
def test_creases_of_a_mesh_in_parts_are_judged_on_the_whole_surface(shapes, noise, whole_creases):
    # two subdivided cubes (48 crease edges each) beside a jittered sphere. At 3% noise the
    # whole mesh keeps its creases; at 5% the sphere shatters and the noise rule drops every
    # crease of the mesh, the cubes' too. Predicted in parts, the creases are the whole mesh's
    # either way -- though each cube judged alone would keep its 48
    from seamcrafter.geometric import _search

    Vc, Fc = _subdivided_cube(shapes, 2)
    Vs, Fs = shapes.icosphere(4)
    rng = np.random.default_rng(0)
    Vs = Vs * (1 + noise * rng.standard_normal((len(Vs), 1))) + [4.0, 0, 0]
    V = np.concatenate([Vc, Vc + [2.0, 0, 0], Vs])
    F = np.concatenate([Fc, Fc + len(Vc), Fs + 2 * len(Vc)])
    # (copies off: the second cube would be given the first's seams, not searched)
    g = GeometricOptions(parts_above=1000, parts_faces=300, copies=False)
    whole = _search(V, F, g, None)[1]
    assert whole["crease_edges"] == whole_creases
    uv, info = predict_uv(Mesh(V, F), PredictOptions(geometric=g, workers=1))
    assert info["generator"]["parts_chunks"] == 2
    assert info["generator"]["crease_edges"] == whole_creases
    assert info["generator"].get("creases_ignored_as_noise", 0) == whole.get("creases_ignored_as_noise", 0)
    assert _search(Vc, Fc, g, None)[1]["crease_edges"] == 48


def test_predict_cli_says_when_a_mesh_went_in_chunks(cli, shapes, tmp_path):
    # four spheres of 1,280 faces: over parts_above (600), four chunks of at least 300 (each
    # sphere one part); one sphere alone is predicted whole
    (tmp_path / "in").mkdir()
    V, F = _parts(shapes, [3, 3, 3, 3])
    balls = shapes.write_obj(tmp_path / "in" / "balls.obj", V, F)
    ball = shapes.write_obj(tmp_path / "in" / "ball.obj", *shapes.icosphere(3))
    out = cli("predict", balls, ball, "-o", tmp_path / "out", "--no-preview")
    assert out.exit_code == 0, out.output
    lines = {line.split(":")[0]: line for line in out.output.splitlines() if ": " in line}
    assert "its parts in 4 chunks" in lines[str(tmp_path / "out" / "balls.obj")]
    assert "chunks" not in lines[str(tmp_path / "out" / "ball.obj")]


def test_faces_wound_against_their_neighbour_are_cut_apart_and_the_user_is_told(cli, tmp_path):
    # a flat square of two triangles, the second wound backwards: one island would have to
    # flip one of them, so the shared edge is cut -- 2 islands, each flat -- and a note says why
    mesh = tmp_path / "square.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 4 3\n")
    result = cli("predict", mesh, "-o", tmp_path / "out", "--json", "--no-preview")
    assert result.exit_code == 0, result.output
    rec = json.loads(result.output.strip().splitlines()[-1])
    assert rec["islands"] == 2 and rec["flipped_fraction"] == 0.0
    assert any("1 edges join faces wound in opposite directions" in n for n in rec["notes"]), rec["notes"]
    # wound the same way: one island, no note
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n")
    rec = json.loads(cli("predict", mesh, "-o", tmp_path / "out2", "--json", "--no-preview").output.strip().splitlines()[-1])
    assert rec["islands"] == 1 and not any("wound" in n for n in rec["notes"])


def _t_junction_sliver(bent: bool):
    """Two sides of the edge a-b: f2 = (b, a, y) on one, (a, m, x) and (m, b, x) on the other,
    m the midpoint of a-b, and the zero-area sliver (a, b, m) joining them (a T-junction
    closed by a degenerate face). bent: the second side stands up at 90 degrees."""
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0, 0], [0.5, -1, 0], [0.5, 0, 1] if bent else [0.5, 1, 0]], float)
    a, b, m, y, x = range(5)
    F = np.array([[b, a, y], [a, m, x], [m, b, x], [a, b, m]])
    return V, F


@pytest.mark.parametrize("bent", [False, True])
def test_a_zero_area_sliver_reads_the_bend_between_the_faces_beside_it(bent):
    V, F = _t_junction_sliver(bent)
    topo = edge_topology(F)
    n = surface_normals(V, F, topo)
    # the sliver (face 3) takes the normal of f2 (face 0), across its longest edge a-b
    assert np.allclose(n[3], n[0]) and np.allclose(n[0], [0, 0, 1])
    crease, noise = design_creases(V, F, topo, face_links(V, F, topo), GeometricOptions(), 1)
    got = {tuple(e) for e in topo.E[crease].tolist()}
    # flat: no crease (its own normal, zero, read as 90 degrees against every neighbour);
    # bent: the fold runs a-m-b, and a-b (sliver to f2) is flat
    assert got == ({(0, 2), (1, 2)} if bent else set())


def test_faces_wound_alike_are_told_from_faces_wound_against_each_other():
    from seamcrafter.merge import _wound_alike

    for F, alike in (([[0, 1, 2], [0, 2, 3]], True), ([[0, 1, 2], [0, 3, 2]], False)):
        topo = edge_topology(np.array(F))
        two, c1, c2 = topo.manifold_pairs()
        assert _wound_alike(np.array(F), c1, c2).tolist() == [alike]  # the diagonal 0-2


def test_weld_option_makes_a_polygon_soup_one_surface_again(cli, shapes, tmp_path):
    # a 4x4 sheet as a soup (each face its own corners, jittered by 1e-9): by value it is 32
    # islands, one per face; welded within 1e-6 of the diagonal it is one flat sheet again
    V, F = shapes.grid(4)
    rng = np.random.default_rng(2)
    soup = V[F].reshape(-1, 3) + rng.normal(scale=1e-9, size=(3 * len(F), 3))
    p = shapes.write_obj(tmp_path / "soup.obj", soup, np.arange(3 * len(F)).reshape(-1, 3))
    rec = json.loads(cli("predict", p, "-o", tmp_path / "raw", "--json", "--no-preview").output.strip().splitlines()[-1])
    assert rec["islands"] == len(F)
    result = cli("predict", p, "-o", tmp_path / "welded", "--json", "--no-preview", "--weld", "1e-6")
    assert result.exit_code == 0, result.output
    rec = json.loads(result.output.strip().splitlines()[-1])
    assert rec["islands"] == 1 and rec["distortion"] < 1e-6
    assert any(n.startswith(f"welded {3 * len(F) - len(V)} vertices") for n in rec["notes"]), rec["notes"]
    assert load_mesh(tmp_path / "welded" / "soup.obj").n_vertices == len(V)
    # scoring the soup's welded output, or the output welded again, agrees
    out = tmp_path / "welded" / "soup.obj"
    for args in ([], ["--weld", "1e-6"]):
        rows = json.loads(cli("score", out, "--json", *args).output)
        assert rows[0]["islands"] == 1
    # the seams are of the welded mesh: unwrap cuts the soup along them once it welds it alike
    seams = tmp_path / "welded" / "soup.seams.json"
    result = cli("unwrap", p, "--seams", seams, "-o", tmp_path / "u.obj", "--weld", "1e-6", "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["islands"] == 1
    result = cli("unwrap", p, "--seams", seams, "-o", tmp_path / "u2.obj")
    assert result.exit_code == 1 and "error:" in result.output and len(result.output.strip().splitlines()) == 1
    assert cli("predict", p, "-o", tmp_path / "x", "--weld", "0.5").exit_code == 2  # a share above 1%: usage error


def test_giant_islands_are_halved_until_none_is_over_the_cap(shapes):
    # a 20 x 20 grid (800 faces), cap 300: halved twice, into four islands of 200 faces
    V, F = shapes.grid(20)
    topo = edge_topology(F)
    seam = np.zeros(topo.n_edges, dtype=bool)
    assert split_giant_islands(V, F, topo, seam, 300) == 3
    n, lab = face_components(len(F), face_links(V, F, topo), ~seam)
    assert n == 4 and np.bincount(lab).tolist() == [200] * 4
    # under the cap, or with none: nothing is cut
    seam2 = np.zeros(topo.n_edges, dtype=bool)
    assert split_giant_islands(V, F, topo, seam2, 800) == 0 and split_giant_islands(V, F, topo, seam2, 0) == 0
    assert not seam2.any()


def test_a_big_mesh_searched_on_a_proxy_has_no_island_over_the_cap(shapes):
    V, F = shapes.icosphere(4)  # 5,120 faces: the proxy's seams give 2-4 islands
    # (merges stop at merge_max_faces: with the cap under it, they could glue halves back)
    g = GeometricOptions(proxy_above=2000, proxy_faces=600, max_island_faces=1000, merge_max_faces=1000)
    uv, info = predict_uv(Mesh(V, F), PredictOptions(geometric=g))
    assert info["generator"]["giant_splits"] >= 2
    ev = evaluate(V, F, uv)
    assert ev.scores.flipped_fraction == 0 and ev.scores.overlap_fraction == 0
    assert np.bincount(ev.island_of_face).max() <= 1000 and ev.scores.islands >= 6


def test_crease_merges_glue_a_cube_cut_along_its_edges_into_one_flat_net(shapes):
    # a cube cut along its 12 edges is 6 flat squares; every pair of neighbours glues flat, and
    # greedy gluing (a round of disjoint pairs at a time) ends in a spanning tree of the faces:
    # one of the cube's nets, which all unfold without overlap -- 5 merges, distortion 0
    from seamcrafter.geometric import edge_costs
    from seamcrafter.merge import _merge_across_creases
    from seamcrafter.relief import _Budget
    from seamcrafter.unwrap import UnwrapOptions, flatten_islands

    V, F, _ = shapes.cube()
    topo = edge_topology(F)
    opt = GeometricOptions()
    crease = topo.face_count == 2
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    two, c1, c2 = topo.manifold_pairs()
    crease[:] = False
    crease[two] = np.abs((n[c1 // 3] * n[c2 // 3]).sum(axis=1)) < 1e-9  # 90-degree edges only
    assert crease.sum() == 12
    seam = crease.copy()
    uopt = UnwrapOptions(method="arap", fallbacks=False)
    merges = _merge_across_creases(V, F, topo, seam, crease, edge_costs(V, F, topo, opt), opt, uopt, _Budget(1e9))
    assert merges == 5 and seam.sum() == 7
    st = flatten_islands(V, F, topo.E[seam], uopt, topo=topo)
    assert len(st.pieces) == 1
    uv = st.corner_uv(len(F))
    sc = evaluate(V, F, uv).scores
    assert sc.distortion < 1e-9 and sc.islands == 1 and sc.overlap_fraction == 0 and sc.flipped_fraction == 0
    # with no budget left, nothing is tried
    seam = crease.copy()
    assert _merge_across_creases(V, F, topo, seam, crease, edge_costs(V, F, topo, opt), opt, uopt, _Budget(0)) == 0
    assert seam.sum() == 12


def test_the_timeline_benchmark_logs_every_task_of_a_chunked_prediction(shapes, tmp_path):
    # benchmarks/timeline.py: where predict's wall time goes with every CPU
    import importlib.util

    from seamcrafter.mesh import write_mesh

    spec = importlib.util.spec_from_file_location("timeline", Path(__file__).resolve().parents[1] / "benchmarks" / "timeline.py")
    timeline = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(timeline)
    V, F = _parts(shapes, [3, 3, 2])
    path = tmp_path / "three.obj"
    write_mesh(Mesh(V, F), path)
    r = timeline.timeline(str(path), 2)
    chunks = [t for t in r["tasks"] if t["phase"] == "chunks"]
    assert len(chunks) == 3  # one chunk per part (each over 300 faces)
    assert {t["kind"] for t in r["tasks"]} == {"chunk"}  # no proxy (3,200 faces): the chunks alone
    assert all(0 <= t["start"] < t["end"] <= r["wall_s"] for t in r["tasks"])
    assert {t["cost"] for t in chunks} == {float(len(f)) for f in np.split(F, [1280, 2560])}
    assert len({t["pid"] for t in r["tasks"]}) <= 2
    assert "| chunks | 3 |" in timeline.report({"three": r})


def test_big_meshes_keep_the_angle_only_path_and_small_ones_get_the_texture_one(shapes):
    # past texture_max_faces predict lays out with LSCM and no area charge (the texture path
    # costs big meshes the most time); below it, ARAP and the charge: the same mesh, two sizes
    # of threshold, the two paths' layouts -- and the texture one keeps texel density closer
    from dataclasses import replace

    V, F = shapes.noisy_icosphere(3)
    F = F[V[F].mean(axis=1)[:, 2] > -0.2]  # a cap: open, curved
    small = PredictOptions()
    big = replace(small, texture_max_faces=len(F) - 1)
    angle = replace(small, texture_max_faces=None, unwrap=replace(small.unwrap, method="lscm"),
                    geometric=replace(small.geometric, area_weight=0.0))
    uv_t, _ = predict_uv(Mesh(V, F), small)
    uv_b, _ = predict_uv(Mesh(V, F), big)
    uv_a, _ = predict_uv(Mesh(V, F), angle)
    assert np.array_equal(uv_b, uv_a)  # past the threshold: the angle-only path, exactly
    t, a = evaluate(V, F, uv_t).scores, evaluate(V, F, uv_a).scores
    assert t.area_distortion_mean < a.area_distortion_mean
