"""``seamcraft curate``: repair that keeps artist seams, validation reasons, normalisation,
Parquet shards that split, resume and survive kill -9 (seamcrafter/curate.py, cli/curate.py)."""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from seamcrafter import curate as cur
from seamcrafter.curate import CurateOptions, curate, iter_curated, normalise, repair
from seamcrafter.topology import uv_islands, uv_seam_edges

CORPUS = Path(os.environ.get("SEAMCRAFT_CORPUS", Path(__file__).resolve().parents[2] / "shared" / "corpus"))
# small corpus meshes: two the default thresholds accept, one they reject as fragmented
CORPUS_FILES = {"bevy__fox.obj": "accepted", "gltf_sample_models__avocado.obj": "accepted",
                "bevy__alien.obj": "fragmented_uv"}


def rejected_rows(folder):
    with open(Path(folder) / "rejected.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def reasons(folder):
    return {Path(r["file"]).name: r["reason"] for r in rejected_rows(folder)}


def table(folder):
    """Every row of a curated folder as comparable plain data, keyed by id."""
    out = {}
    for m in iter_curated(folder):
        assert m.id not in out
        out[m.id] = (m.source, m.V.tobytes(), m.F.tobytes(), m.seam_edges.tobytes(), m.boundary_edges.tobytes(),
                     m.uv.tobytes(), m.centre.tobytes(), m.scale, json.dumps(m.stats, sort_keys=True))
    return out


@pytest.fixture
def meshes(tmp_path, shapes):
    """A folder of hand-built meshes the default thresholds accept: cube cross net (1 island,
    7 seams, closed), a 4x4 grid with its xy layout (1 island, open), a cylinder cut along x=0."""
    d = tmp_path / "meshes"
    V, F, names = shapes.cube()
    shapes.write_obj(d / "cube.obj", V * 2.0 + 5.0, F, shapes.cube_cross_net(V, F, names))
    V, F = shapes.grid(4)
    shapes.write_obj(d / "grid.obj", V, F, shapes.xy_uv(V, F))
    V, F, _ = shapes.cylinder(16, 4)
    ang = np.arctan2(V[:, 1], V[:, 0]) % (2 * np.pi)
    uv = np.stack([ang[F], V[F][:, :, 2]], axis=2)
    wrap = uv[:, :, 0].max(axis=1) - uv[:, :, 0].min(axis=1) > np.pi  # faces across the cut
    uv[wrap, :, 0] = np.where(uv[wrap, :, 0] < np.pi, uv[wrap, :, 0] + 2 * np.pi, uv[wrap, :, 0])
    shapes.write_obj(d / "sub" / "tube.obj", V, F, uv)
    return d


def many_meshes(folder: Path, shapes, n: int) -> Path:
    """n distinct small meshes (grids of different sizes and offsets)."""
    for i in range(n):
        V, F = shapes.grid(3 + i % 4, 3 + i // 4 % 3)
        shapes.write_obj(folder / f"m{i:03d}.obj", V + i, F, shapes.xy_uv(V, F))
    return folder


# ----------------------------------------------------------------------------------------------
# one mesh: repair, seams, normalisation
# ----------------------------------------------------------------------------------------------


def test_cube_row_has_the_hand_known_seams_islands_and_transform(meshes, tmp_path, shapes):
    r = curate([meshes / "cube.obj"], tmp_path / "c")
    assert r.accepted == 1 and r.processed == 1
    (m,) = list(iter_curated(tmp_path / "c"))
    assert m.V.dtype == np.float32 and m.F.dtype == np.int32 and m.uv.dtype == np.float32
    assert m.seam_edges.dtype == np.int32 and m.boundary_edges.dtype == np.int32
    assert m.V.shape == (8, 3) and m.F.shape == (12, 3) and m.uv.shape == (12, 3, 2)
    # the cross net keeps 5 of the 12 cube edges: 7 seams, no open boundary
    assert m.seam_edges.shape == (7, 2) and m.boundary_edges.shape == (0, 2)
    assert (m.seam_edges[:, 0] < m.seam_edges[:, 1]).all()
    assert m.stats["islands"] == 1 and m.stats["components"] == 1 and m.stats["faces"] == 12
    assert m.stats["artist_distortion"] == pytest.approx(0.0, abs=1e-9)  # the net is isometric
    # written as cube * 2 + 5: centre (6, 6, 6), half side 1
    np.testing.assert_allclose(m.centre, [6, 6, 6])
    assert m.scale == pytest.approx(1.0)
    V, F, names = shapes.cube()
    assert shapes.edge_set(m.seam_edges) == shapes.edge_set(uv_seam_edges(F, shapes.cube_cross_net(V, F, names)))
    assert len(m.id) == 16 and m.sha256.startswith(m.id) and m.source == str(meshes / "cube.obj")


def test_open_grid_lists_its_boundary_apart_from_seams(meshes, tmp_path):
    curate([meshes / "grid.obj"], tmp_path / "c")
    (m,) = list(iter_curated(tmp_path / "c"))
    assert len(m.seam_edges) == 0  # one island, continuous everywhere
    assert len(m.boundary_edges) == 16  # the 4x4 grid's rim
    assert m.stats["boundary_edges"] == 16 and m.stats["seam_edges"] == 0


def test_normalise_fits_the_box_and_round_trips():
    rng = np.random.default_rng(0)
    V = rng.normal(size=(200, 3)) * [3.0, 0.5, 1.0] + [10.0, -4.0, 2.0]
    Vn, centre, scale = normalise(V)
    assert Vn.min() >= -1 and Vn.max() <= 1
    ext = V.max(0) - V.min(0)
    k = int(np.argmax(ext))
    assert Vn[:, k].min() == -1.0 and Vn[:, k].max() == 1.0  # the longest side spans [-1, 1] exactly
    np.testing.assert_allclose(Vn.min(0) + Vn.max(0), 0, atol=1e-12)  # the box is centred
    np.testing.assert_allclose(Vn * scale + centre, V, rtol=0, atol=1e-12)
    assert scale == pytest.approx(ext.max() / 2)
    with pytest.raises(cur.Rejected) as exc:
        normalise(np.ones((4, 3)))
    assert exc.value.reason == "degenerate"


def test_stored_rows_are_normalised_float32_and_round_trip(meshes, tmp_path, shapes):
    curate([meshes], tmp_path / "c")
    for m in iter_curated(tmp_path / "c"):
        assert m.V.min() >= -1 and m.V.max() <= 1
        ext = m.V.max(0) - m.V.min(0)
        assert ext.max() == 2.0  # longest side exactly [-1, 1]
        from seamcrafter.mesh import load_mesh

        orig = load_mesh(m.source)
        np.testing.assert_allclose(m.V.astype(np.float64) * m.scale + m.centre, orig.V, atol=1e-6 * m.scale)
        np.testing.assert_array_equal(m.F, orig.F)
        np.testing.assert_array_equal(m.uv, orig.uv.astype(np.float32))


def defective_cube(shapes):
    """The cross-net cube with every defect repair removes: a duplicated vertex (faces use both
    copies), two duplicate faces (one re-wound), a zero-area face, an unreferenced vertex."""
    V, F, names = shapes.cube()
    uv = shapes.cube_cross_net(V, F, names)
    V2 = np.vstack([V, V[3], [[9.0, 9.0, 9.0]]])  # vertex 8 copies vertex 3; vertex 9 unused
    F2 = F.copy()
    F2[F2 == 3] = np.where(np.arange((F2 == 3).sum()) % 2 == 0, 3, 8)  # half the corners use the copy
    V2 = np.vstack([V2, [[0.5, 0.0, 0.0]]])  # vertex 10: on the edge 0-1, for a zero-area face
    extra_F = np.array([F[0], F[5][[1, 0, 2]], [0, 1, 10]])
    extra_uv = np.array([uv[0], uv[5][[1, 0, 2]], [[0, 0], [1, 0], [0.5, 0]]])
    return V2, np.vstack([F2, extra_F]), np.concatenate([uv, extra_uv]), (V, F, uv)


def test_repair_drops_defects_and_keeps_every_uv_corner(shapes):
    V2, F2, uv2, (V, F, uv) = defective_cube(shapes)
    Vr, Fr, uvr, rep = repair(V2, F2, uv2)
    assert (rep.merged_vertices, rep.duplicate_faces, rep.degenerate_faces) == (1, 2, 1)
    assert rep.unreferenced_vertices == 2  # the unused vertex and the zero-area face's apex
    assert len(Vr) == 8 and len(Fr) == 12
    np.testing.assert_array_equal(uvr, uv)  # the surviving faces' corners, bit for bit
    # same faces (as position triples) and the same islands and seams as the clean cube
    np.testing.assert_array_equal(Vr[Fr], V[F])
    assert uv_islands(Fr, uvr)[0] == uv_islands(F, uv)[0] == 1
    seams_pos = {tuple(sorted(map(tuple, Vr[e].tolist()))) for e in uv_seam_edges(Fr, uvr)}
    assert seams_pos == {tuple(sorted(map(tuple, V[e].tolist()))) for e in uv_seam_edges(F, uv)}


def test_repair_matches_pymeshlab_filters(shapes):
    """The numpy repair removes what pymeshlab's filters remove (same faces, same vertices)."""
    pymeshlab = pytest.importorskip("pymeshlab")
    V2, F2, uv2, _ = defective_cube(shapes)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V2, face_matrix=F2.astype(np.int32)))
    for f in ("meshing_remove_duplicate_vertices", "meshing_remove_duplicate_faces", "meshing_remove_null_faces",
              "meshing_remove_unreferenced_vertices"):
        ms.apply_filter(f)
    pm = ms.current_mesh()
    Vr, Fr, _, _ = repair(V2, F2, uv2)
    assert pm.vertex_number() == len(Vr) and pm.face_number() == len(Fr)
    ours = {tuple(sorted(map(tuple, t))) for t in Vr[Fr].tolist()}
    theirs = {tuple(sorted(map(tuple, t))) for t in pm.vertex_matrix()[pm.face_matrix()].tolist()}
    assert ours == theirs


def test_curate_of_a_defective_file_keeps_the_artist_islands(tmp_path, shapes):
    V2, F2, uv2, _ = defective_cube(shapes)
    shapes.write_obj(tmp_path / "in" / "bad_cube.obj", V2, F2, uv2)
    r = curate([tmp_path / "in"], tmp_path / "c")
    assert r.accepted == 1, reasons(tmp_path / "c")
    (m,) = list(iter_curated(tmp_path / "c"))
    s = m.stats
    assert (s["islands"], s["faces"], s["vertices"], s["seam_edges"]) == (1, 12, 8, 7)
    assert (s["duplicate_faces"], s["degenerate_faces"], s["faces_in"]) == (2, 1, 15)


REPAIRED = ["bevy__alien.obj", "homedecor_modpack__homedecor_wine_rack.obj", "kaykitadventure__knight.obj",
            "kaykitadventure__rogue.obj", "quaternius_showcase__2story_mat.obj"]


@pytest.mark.skipif(not CORPUS.is_dir(), reason="corpus not found")
@pytest.mark.parametrize("name", sorted(set(CORPUS_FILES) | set(REPAIRED)))
def test_repair_never_splits_or_merges_corpus_islands(name, shapes):
    """Real meshes with degenerate and duplicate faces (dropping them all would split islands:
    alien 85 -> 90, wine rack 509 -> 569, knight 432 -> 441): the surviving faces keep exactly
    their islands, and the seams between surviving faces are the file's."""
    from seamcrafter.mesh import load_mesh

    mesh = load_mesh(CORPUS / name)
    Vr, Fr, uvr, rep = repair(mesh.V, mesh.F, mesh.uv)
    _, before = uv_islands(mesh.F, mesh.uv)
    _, after = uv_islands(Fr, uvr)
    assert shapes.partition(before[rep.face_index]) == shapes.partition(after)
    np.testing.assert_array_equal(uvr, mesh.uv[rep.face_index])
    # an edge no dropped face touched is a seam in the repaired mesh iff it was one in the file
    s0, s1 = _seam_map(mesh.V, mesh.F, mesh.uv), _seam_map(Vr, Fr, uvr)
    dropped = np.setdiff1d(np.arange(len(mesh.F)), rep.face_index)
    touched = {_pos_edge(mesh.V, f[i], f[(i + 1) % 3]) for f in mesh.F[dropped] for i in range(3)}
    assert {e: v for e, v in s1.items() if e not in touched} == {e: v for e, v in s0.items() if e not in touched}
    if name in ("bevy__fox.obj", "gltf_sample_models__avocado.obj"):  # clean files: nothing to repair
        assert len(Fr) == len(mesh.F) and len(rep.face_index) == len(mesh.F)


def _pos_edge(V, a, b):
    return tuple(sorted((tuple(V[a].tolist()), tuple(V[b].tolist()))))


def _seam_map(V, F, uv):
    """{edge as a pair of positions: is it a seam}, for every edge of the mesh."""
    from seamcrafter.topology import edge_topology, uv_seam_mask

    topo = edge_topology(F)
    return {_pos_edge(V, a, b): bool(s) for (a, b), s in zip(topo.E, uv_seam_mask(F, uv, topo))}


# ----------------------------------------------------------------------------------------------
# a folder of good and bad inputs
# ----------------------------------------------------------------------------------------------


def test_bad_inputs_are_rejected_with_reasons_and_the_run_goes_on(cli, meshes, tmp_path, shapes):
    d = meshes
    (d / "junk.obj").write_bytes(np.random.default_rng(0).bytes(3000))
    (d / "empty.obj").write_text("")
    V, F = shapes.grid(3)
    shapes.write_obj(d / "no_uv.obj", V, F)
    # a soup of triangles around one edge: every triangle on edge 0-1 (non-manifold), own UVs
    k = 12
    Vs = np.vstack([[0, 0, 0], [1, 0, 0]] + [[0.5, np.cos(t), np.sin(t)] for t in np.linspace(0, 6, k)])
    Fs = np.array([[0, 1, 2 + i] for i in range(k)])
    shapes.write_obj(d / "soup.obj", Vs, Fs, np.tile([[0, 0], [1, 0], [0.5, 1]], (k, 1, 1)) + 0.0)
    V, F = shapes.grid(10)  # 200 faces
    shapes.write_obj(d / "big.obj", V, F, shapes.xy_uv(V, F))
    from seamcrafter.mesh import Mesh, write_mesh

    write_mesh(Mesh(V, F, shapes.xy_uv(V, F)), d / "big.glb")
    V, F = shapes.grid(1)  # 2 faces
    shapes.write_obj(d / "tiny.obj", V, F, shapes.xy_uv(V, F))
    V, F = shapes.grid(4)
    shapes.write_obj(d / "flat_uv.obj", V, F, np.zeros((len(F), 3, 2)))  # every UV the same point
    uv = shapes.xy_uv(V, F)
    uv[:4] = 0.0  # 4 of 32 faces collapsed to a point in UV (12.5% > 5%)
    shapes.write_obj(d / "zero_uv.obj", V, F, uv)
    out = tmp_path / "c"
    result = cli("curate", d, "-o", out, "--max-faces", "150", "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert reasons(out) == {"junk.obj": "unreadable", "empty.obj": "unreadable", "no_uv.obj": "no_uv",
                            "soup.obj": "non_manifold", "big.obj": "too_many_faces", "big.glb": "too_many_faces",
                            "tiny.obj": "too_few_faces",
                            "flat_uv.obj": "no_uv", "zero_uv.obj": "zero_area_uv"}
    for big in [r for r in rejected_rows(out) if "big." in r["file"]]:
        assert big["detail"] == "at least 200 faces > max_faces 150 (not parsed)"  # prescan, before loading
    assert summary["counts"]["accepted"] == 3 and summary["counts"]["rejected"] == 9
    assert summary["counts"]["rejected_by_reason"] == {"no_uv": 2, "non_manifold": 1, "too_few_faces": 1,
                                                       "too_many_faces": 2, "unreadable": 2, "zero_area_uv": 1}
    assert {Path(m.source).name for m in iter_curated(out)} == {"cube.obj", "grid.obj", "tube.obj"}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["schema_version"] == cur.SCHEMA_VERSION and manifest["complete"]
    assert manifest["counts"] == summary["counts"]
    assert "accepted" in result.stderr and "too_many_faces" in result.stderr


def test_a_crash_or_a_stall_is_a_rejection(meshes, tmp_path, monkeypatch):
    """Two at once: the crash must be seen as a crash even while its sibling stalls (a child
    forked while the other's pipe is open would hold its write end: the crash read as a
    timeout 6 times in 15 before seamcrafter.isolate serialised its forks)."""
    real = cur.curate_mesh

    def flaky(path, options):
        if path.endswith("cube.obj"):
            os._exit(7)  # a native crash, as far as the parent can tell
        if path.endswith("grid.obj"):
            time.sleep(30)
        return real(path, options)

    monkeypatch.setattr(cur, "curate_mesh", flaky)  # forked children see it
    for attempt in range(2):
        r = curate([meshes], tmp_path / f"c{attempt}", CurateOptions(timeout_s=1.5), workers=2)
        assert r.rejected_by_reason == {"crashed": 1, "timeout": 1} and r.accepted == 1
        assert reasons(tmp_path / f"c{attempt}") == {"cube.obj": "crashed", "grid.obj": "timeout"}


def test_thresholds_are_options(meshes, tmp_path):
    # the tube: 128 faces, 1 island (1/128 = 0.0078 islands per face)
    r = curate([meshes / "sub" / "tube.obj"], tmp_path / "a", CurateOptions(max_islands_per_face=0.005))
    assert r.rejected_by_reason == {"fragmented_uv": 1}
    r = curate([meshes / "sub" / "tube.obj"], tmp_path / "b", CurateOptions(max_islands_per_face=0.008))
    assert r.accepted == 1
    r = curate([meshes / "sub" / "tube.obj"], tmp_path / "c", CurateOptions(min_faces=129))
    assert r.rejected_by_reason == {"too_few_faces": 1}


def test_text_lists_duplicates_and_missing_entries(meshes, tmp_path):
    shutil.copy(meshes / "cube.obj", meshes / "cube_copy.obj")
    lst = tmp_path / "list.txt"
    lst.write_text(f"# meshes\nmeshes/cube.obj\n\nmeshes/cube_copy.obj\n{meshes / 'grid.obj'}\nmeshes/gone.obj\n"
                   "meshes/./cube.obj\n")
    r = curate([lst, meshes / "grid.obj"], tmp_path / "c")
    assert r.shard_inputs == 4  # cube, cube_copy, grid, gone: the respelled cube and grid given twice count once
    assert reasons(tmp_path / "c") == {"cube_copy.obj": "duplicate", "gone.obj": "missing"}
    dup = next(r for r in rejected_rows(tmp_path / "c") if r["reason"] == "duplicate")
    assert dup["detail"] == f"same content as {tmp_path / 'meshes' / 'cube.obj'}"


@pytest.mark.skipif(not CORPUS.is_dir(), reason="corpus not found")
def test_corpus_files(cli, tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    for name in CORPUS_FILES:
        shutil.copy(CORPUS / name, d / name)
    result = cli("curate", d, "-o", tmp_path / "c", "--workers", "2")
    assert result.exit_code == 0, result.output
    got = {Path(m.source).name: m for m in iter_curated(tmp_path / "c")}
    assert set(got) == {n for n, v in CORPUS_FILES.items() if v == "accepted"}
    assert reasons(tmp_path / "c") == {n: v for n, v in CORPUS_FILES.items() if v != "accepted"}
    from seamcrafter.mesh import load_mesh

    for name, m in got.items():
        mesh = load_mesh(CORPUS / name)  # these need no repair: the stored mesh is the file's
        assert m.stats["islands"] == uv_islands(mesh.F, mesh.uv)[0]
        assert len(m.seam_edges) + len(m.boundary_edges) == len(uv_seam_edges(mesh.F, mesh.uv))


# ----------------------------------------------------------------------------------------------
# shards, resume, kill -9
# ----------------------------------------------------------------------------------------------


def test_shards_split_the_inputs_disjointly_and_cover_the_run(tmp_path, shapes, monkeypatch):
    monkeypatch.chdir(tmp_path)  # relative source paths: the same shard assignment every run
    many_meshes(tmp_path / "in", shapes, 14)
    curate(["in"], "whole", CurateOptions(chunk_size=3))
    ids = []
    for i in range(3):
        curate(["in"], "split", CurateOptions(chunk_size=3), shard_index=i, num_shards=3)
        assert json.loads(Path("split/manifest.json").read_text())["complete"] == (i == 2)
        files = list(Path("split").glob(f"part-{i:04d}-of-0003-*.parquet"))
        rows = [r for f in files for r in pq.read_table(f, columns=["id", "source"]).to_pylist()]
        assert rows and all(cur.shard_of(r["source"], 3) == i for r in rows)  # only its own inputs
        ids.append({r["id"] for r in rows})
    assert sum(len(x) for x in ids) == len(set().union(*ids)) == 14  # disjoint, and all of them
    assert table("split") == table("whole")
    assert cur.read_manifest("split")["counts"] == cur.read_manifest("whole")["counts"]


def test_resume_skips_done_chunks_and_cleans_leftovers(tmp_path, shapes):
    src = many_meshes(tmp_path / "in", shapes, 10)
    ref = tmp_path / "ref"
    curate([src], ref, CurateOptions(chunk_size=3))
    out = tmp_path / "out"
    first = curate([src], out, CurateOptions(chunk_size=3))
    assert first.chunks == 4 and first.chunks_resumed == 0
    chunks = cur.chunk_files(out)
    chunks[1].unlink()  # a chunk the killed run never finished
    (out / f".{chunks[1].name}.x1y2.part").write_bytes(b"PAR1 half a file")  # its temp file
    (out / "part-0000-of-0001-00009-deadbeef.parquet").write_bytes(b"from an older input list")
    again = curate([src], out, CurateOptions(chunk_size=3))
    assert again.chunks_resumed == 3 and again.processed == 3
    assert table(out) == table(ref)
    assert sorted(p.name for p in out.iterdir() if p.name.startswith((".", "part-"))) == sorted(p.name for p in cur.chunk_files(ref))
    assert curate([src], out, CurateOptions(chunk_size=3)).processed == 0  # idempotent


def test_a_changed_input_list_recomputes_only_the_chunks_it_touches(tmp_path, shapes):
    src = many_meshes(tmp_path / "in", shapes, 9)
    out = tmp_path / "out"
    curate([src], out, CurateOptions(chunk_size=3))
    V, F = shapes.grid(5)
    shapes.write_obj(src / "m999.obj", V, F, shapes.xy_uv(V, F))  # sorts last: a new 4th chunk
    r = curate([src], out, CurateOptions(chunk_size=3))
    assert (r.chunks, r.chunks_resumed, r.processed) == (4, 3, 1)
    (src / "m000.obj").write_text((src / "m001.obj").read_text() + "\n")  # changed content
    r = curate([src], out, CurateOptions(chunk_size=3))
    assert (r.chunks_resumed, r.processed) == (3, 3)
    ref = tmp_path / "ref"
    curate([src], ref, CurateOptions(chunk_size=3))
    assert table(out) == table(ref)


def _curate_proc(args):
    return subprocess.Popen([sys.executable, "-c", "from seamcrafter.cli.main import main; main()", "curate", *map(str, args)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def test_kill_9_mid_run_then_rerun_gives_the_uninterrupted_rows(tmp_path, shapes):
    src = many_meshes(tmp_path / "in", shapes, 16)
    ref = tmp_path / "ref"
    curate([src], ref, CurateOptions(chunk_size=2))
    total = len(cur.chunk_files(ref))
    out = tmp_path / "out"
    proc = _curate_proc([src, "-o", out, "--chunk-size", "2"])
    deadline = time.time() + 60
    while time.time() < deadline and len(cur.chunk_files(out) if out.exists() else []) < 2:
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(cur.chunk_files(out))
    assert 2 <= done < total, "the run must be killed mid-way"
    for p in cur.chunk_files(out):  # whatever is there is a complete, valid chunk
        pq.read_table(p)
    rerun = _curate_proc([src, "-o", out, "--chunk-size", "2"])
    assert rerun.wait(timeout=120) == 0
    assert table(out) == table(ref)
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    assert json.loads((out / "manifest.json").read_text())["counts"]["accepted"] == 16


def test_parquet_files_carry_the_schema_version(meshes, tmp_path):
    curate([meshes], tmp_path / "c")
    for p in cur.chunk_files(tmp_path / "c"):
        md = pq.read_metadata(p).metadata
        assert md[b"schema_version"] == str(cur.SCHEMA_VERSION).encode()
        assert json.loads(md[cur.META_KEY])["schema_version"] == cur.SCHEMA_VERSION
        assert pq.read_schema(p).remove_metadata() == cur.arrow_schema()
    assert cur.read_manifest(tmp_path / "c") == json.loads((tmp_path / "c" / "manifest.json").read_text())


# ----------------------------------------------------------------------------------------------
# the command line
# ----------------------------------------------------------------------------------------------


def assert_one_line(result, code, *words):
    assert result.exit_code == code, result.output
    assert "Traceback" not in result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    for w in words:
        assert w in lines[0]


def test_bad_command_lines(cli, meshes, tmp_path):
    out = tmp_path / "c"
    assert_one_line(cli("curate", tmp_path / "nope.obj", "-o", out), 1, "nope.obj", "no such file")
    (tmp_path / "notes.md").write_text("hi")
    assert_one_line(cli("curate", tmp_path / "notes.md", "-o", out), 1, "notes.md")
    (tmp_path / "empty").mkdir()
    assert_one_line(cli("curate", tmp_path / "empty", "-o", out), 1, "no mesh files")
    assert_one_line(cli("curate", meshes, "-o", out, "--shard-index", "3", "--num-shards", "3"), 2, "--shard-index")
    assert_one_line(cli("curate", meshes, "-o", out, "--min-faces", "50", "--max-faces", "20"), 2, "--min-faces")
    assert_one_line(cli("curate", "-o", out), 2, "INPUTS")
    (tmp_path / "file").write_text("x")
    result = cli("curate", meshes, "-o", tmp_path / "file")  # click's own check: a usage error
    assert result.exit_code == 2 and "is a file" in result.output and "Traceback" not in result.output
    assert not out.exists()
    assert cli("curate", meshes, "-o", out).exit_code == 0
    assert_one_line(cli("curate", meshes, "-o", out, "--max-overlap", "0.5"), 1, "other options", "max_overlap")
    assert_one_line(cli("curate", meshes, "-o", out, "--num-shards", "2"), 1, "--num-shards 1")
    result = cli("curate", "-o", out, "--rebuild-manifest", "--json")
    assert result.exit_code == 0 and '"accepted": 3' in result.stdout
    assert_one_line(cli("curate", "-o", tmp_path / "nothing", "--rebuild-manifest"), 1, "no such curated folder")


@pytest.mark.parametrize("ext", [".obj", ".ply", ".stl", ".glb", ".gltf", ".off"])
def test_prescan_counts_faces_without_parsing(tmp_path, shapes, ext):
    import trimesh

    V, F = shapes.grid(10)  # 200 triangles
    tm = trimesh.Trimesh(V, F, process=False)
    p = tmp_path / f"m{ext}"
    if ext == ".obj":
        shapes.write_obj(p, V, F)
    else:
        tm.export(str(p))
    expected = None if ext == ".off" else 200  # OFF: unknown until parsed (the loader's check)
    assert cur.prescan_faces(p) == expected
    assert cur.prescan_faces(tmp_path / "absent.obj") is None


def test_a_degenerate_face_bridging_an_island_stays_and_a_loose_one_goes(shapes):
    """Squares A = [0,1]^2 and B = [1,2]x[1,2] meet at one vertex; the zero-area face D along
    x = 1 glues them into one UV island through its edges. A second zero-area face E along y = 0
    hangs off A alone. Dropping D would split the island: D stays; E goes."""
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 1, 0], [2, 2, 0], [1, 2, 0], [2, 0, 0]], float)
    F = np.array([[0, 1, 2], [0, 2, 3], [2, 4, 5], [2, 5, 6],  # A, B
                  [1, 6, 2],  # D: (1,0) (1,2) (1,1), collinear
                  [1, 0, 7]])  # E: (1,0) (0,0) (2,0), collinear
    uv = V[:, :2][F]
    assert uv_islands(F, uv)[0] == 1
    _, Fr, uvr, rep = repair(V, F, uv)
    assert (rep.degenerate_faces, rep.kept_faces, rep.unreferenced_vertices) == (1, 1, 1)
    assert rep.face_index.tolist() == [0, 1, 2, 3, 4]
    assert uv_islands(Fr, uvr)[0] == 1
    # without the bridge the squares are two islands: what repair must not do
    assert uv_islands(F[:4], uv[:4])[0] == 2


def test_a_duplicate_sheet_with_its_own_uvs_goes_whole(shapes):
    """A copy of a cube face mapped to its own UV square (a second island on the same
    triangle): dropped, and with it that island; the cube's island is untouched."""
    V, F, names = shapes.cube()
    uv = shapes.cube_cross_net(V, F, names)
    F2 = np.vstack([F, F[0][[0, 2, 1]]])  # the copy, wound the other way (a back face)
    uv2 = np.concatenate([uv, [[[10, 10], [11, 11], [11, 10]]]])
    assert uv_islands(F2, uv2)[0] == 2
    _, Fr, uvr, rep = repair(V, F2, uv2)
    assert (rep.duplicate_faces, rep.kept_faces, len(Fr)) == (1, 0, 12)
    np.testing.assert_array_equal(uvr, uv)
    assert uv_islands(Fr, uvr)[0] == 1


@pytest.mark.slow
@pytest.mark.skipif(not CORPUS.is_dir(), reason="corpus not found")
def test_repair_keeps_every_corpus_mesh_islands(shapes):
    """Corpus-wide: on every mesh with UVs, the surviving faces keep exactly their islands."""
    from seamcrafter.mesh import load_mesh

    for path in sorted(CORPUS.glob("*.obj")):
        mesh = load_mesh(path)
        if not mesh.has_uv():
            continue
        _, Fr, uvr, rep = repair(mesh.V, mesh.F, mesh.uv)
        _, before = uv_islands(mesh.F, mesh.uv)
        _, after = uv_islands(Fr, uvr)
        assert shapes.partition(before[rep.face_index]) == shapes.partition(after), path.name


def test_the_same_file_in_two_shards_is_yielded_once(tmp_path, shapes, monkeypatch):
    monkeypatch.chdir(tmp_path)
    V, F = shapes.grid(4)
    text = shapes.obj_text(V, F, shapes.xy_uv(V, F))
    names = [f"in/copy{k}.obj" for k in range(40)]
    a = names[0]
    b = next(n for n in names if cur.shard_of(n, 2) != cur.shard_of(a, 2))  # a pure function: found every run
    for n in (a, b):
        Path(n).parent.mkdir(exist_ok=True)
        Path(n).write_text(text)
    for i in range(2):
        curate(["in"], "out", shard_index=i, num_shards=2)
    rows = list(iter_curated("out"))
    assert len(rows) == 1 and rows[0].source in (a, b)
    counts = cur.read_manifest("out")["counts"]
    assert counts == {"inputs": 2, "accepted": 1, "rejected": 1, "rejected_by_reason": {"duplicate": 1}}
    (dup,) = rejected_rows("out")
    assert dup["reason"] == "duplicate" and dup["file"] != rows[0].source
    assert dup["detail"] == f"same content as {rows[0].source} (another shard)"
