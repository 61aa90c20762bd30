"""``seamcraft bench``: every method on every mesh in a child process, failures recorded, resumable.

Tiny meshes built here (a cube with its six-square layout, an open grid with its own-xy layout,
a grid without UVs) keep each bench run to a fraction of a second.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import stat
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from seamcrafter import bench
from seamcrafter.bench import BenchConfig, map_back_corners, parse_methods, run_bench

TABLE1_HEADER = "| method | meshes ok | failures | median distortion | mean distortion | median fragments |"


@pytest.fixture
def meshes(tmp_path, shapes):
    d = tmp_path / "meshes"
    V, F, names = shapes.cube()
    shapes.write_obj(d / "cube.obj", V, F, shapes.cube_six_layout(V, F, names))
    V, F = shapes.grid(3)
    shapes.write_obj(d / "grid.obj", V, F, shapes.xy_uv(V, F))
    V, F = shapes.grid(2)
    shapes.write_obj(d / "sub" / "bare.obj", V + [0, 0, 1], F)  # no UVs
    return d


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def lines(path):
    return Path(path).read_text().splitlines()


def by_pair(rows):
    return {(r["mesh"], r["method"]): r for r in rows}


def test_bench_writes_every_file_with_one_row_per_mesh_and_method(cli, meshes, tmp_path):
    out = tmp_path / "report"
    result = cli("bench", meshes, "--methods", "artist,xatlas", "-o", out, "--limit-s", "60")
    assert result.exit_code == 0, result.output
    for name in ("results.csv", "results.json", "report.md", "scatter.png", "runtime.png", "partial.jsonl"):
        assert (out / name).is_file(), name
    assert "runtime.png: each method's runtime" in (out / "report.md").read_text()
    rows = read_csv(out / "results.csv")
    assert len(rows) == 3 * 2
    got = by_pair(rows)
    assert set(got) == {(m, k) for m in ("cube.obj", "grid.obj", "sub/bare.obj") for k in ("artist", "xatlas")}
    # the hand-known numbers of the artist layouts
    assert got["cube.obj", "artist"]["status"] == "ok" and int(got["cube.obj", "artist"]["islands"]) == 6
    assert float(got["cube.obj", "artist"]["distortion"]) == pytest.approx(0, abs=1e-9)
    assert int(got["grid.obj", "artist"]["islands"]) == 1
    # a mesh without UVs is the artist method's failure, and the other methods still run on it
    assert got["sub/bare.obj", "artist"]["status"] == "error"
    assert got["sub/bare.obj", "artist"]["error"] == "no UVs"
    assert all(got[m, "xatlas"]["status"] == "ok" for m in ("cube.obj", "grid.obj", "sub/bare.obj"))
    assert float(got["grid.obj", "xatlas"]["runtime_s"]) > 0 and got["grid.obj", "artist"]["runtime_s"] == ""
    assert float(got["grid.obj", "xatlas"]["uv_coverage"]) == 1.0

    report = (out / "report.md").read_text()
    assert TABLE1_HEADER in report
    assert "Per-mesh ratios to xatlas" in report
    assert "sub/bare.obj / artist: error: no UVs" in report
    assert TABLE1_HEADER in result.stdout  # Table 1 is printed too

    doc = json.loads((out / "results.json").read_text())
    md = doc["metadata"]
    for key in ("seamcraft", "python", "numpy", "xatlas", "machine", "cpu_count", "date", "seed", "arguments"):
        assert key in md, key
    assert md["xatlas"] and md["arguments"]["methods"] == "artist,xatlas"
    assert len(doc["rows"]) == 6
    s = doc["summary"]
    assert s["methods"]["artist"]["ok"] == 2 and s["methods"]["artist"]["failures"] == 1
    assert s["methods"]["xatlas"]["ok"] == 3
    assert s["common"]["meshes"] == 2
    assert s["ratios"]["artist"]["all"]["meshes"] == 2


def test_rerun_resumes_without_recomputing(cli, meshes, tmp_path):
    out = tmp_path / "report"
    assert cli("bench", meshes, "--methods", "artist", "-o", out).exit_code == 0
    assert len(lines(out / "partial.jsonl")) == 3
    again = cli("bench", meshes, "--methods", "artist", "-o", out)
    assert again.exit_code == 0, again.output
    assert len(lines(out / "partial.jsonl")) == 3  # nothing recomputed
    assert "0 run now, 3 resumed" in again.output
    # adding a method runs only the new pairs; the final files cover both
    more = cli("bench", meshes, "--methods", "artist,xatlas", "-o", out)
    assert more.exit_code == 0, more.output
    assert len(lines(out / "partial.jsonl")) == 6
    assert "3 run now, 3 resumed" in more.output
    assert len(read_csv(out / "results.csv")) == 6
    # --retry-failed runs the failed pair again (the artist on the mesh without UVs)
    retry = cli("bench", meshes, "--methods", "artist,xatlas", "-o", out, "--retry-failed")
    assert retry.exit_code == 0 and "1 run now, 5 resumed" in retry.output
    assert len(read_csv(out / "results.csv")) == 6


def test_a_torn_partial_line_is_ignored_and_rerun(cli, meshes, tmp_path):
    out = tmp_path / "report"
    assert cli("bench", meshes / "cube.obj", "--methods", "artist,xatlas", "-o", out).exit_code == 0
    text = lines(out / "partial.jsonl")
    (out / "partial.jsonl").write_text(text[0] + "\n" + text[1][:20])  # killed mid-write
    again = cli("bench", meshes / "cube.obj", "--methods", "artist,xatlas", "-o", out)
    assert again.exit_code == 0, again.output
    assert "1 run now, 1 resumed" in again.output
    assert len(read_csv(out / "results.csv")) == 2


@pytest.fixture
def test_methods():
    """Methods that crash, stall or raise inside the child process."""

    def segv(mesh, ctx):
        import faulthandler

        faulthandler.disable()  # pytest's, inherited by the child: it would print a dump
        os.kill(os.getpid(), signal.SIGSEGV)

    def hard_exit(mesh, ctx):
        os._exit(7)

    def stall(mesh, ctx):
        time.sleep(60)

    def boom(mesh, ctx):
        raise RuntimeError("kaboom")

    def wrong_shape(mesh, ctx):
        return np.zeros((1, 3, 2)), {}

    def own_xy(mesh, ctx):
        return mesh.V[:, :2][mesh.F], {"note": np.float64(1.5), "arr": np.arange(3)}

    added = {"t-segv": segv, "t-exit": hard_exit, "t-stall": stall, "t-boom": boom, "t-shape": wrong_shape,
             "t-xy": own_xy}
    for name, fn in added.items():
        bench.register_method(name, fn)
    yield ",".join(added)
    for name in added:
        bench.unregister_method(name)


def test_crashes_stalls_and_errors_are_recorded_and_the_bench_goes_on(cli, meshes, tmp_path, test_methods):
    out = tmp_path / "report"
    result = cli("bench", meshes / "grid.obj", "--methods", "artist," + test_methods, "-o", out, "--limit-s", "1.5")
    assert result.exit_code == 0, result.output
    got = {r["method"]: r for r in read_csv(out / "results.csv")}
    assert got["artist"]["status"] == "ok"
    assert got["t-segv"]["status"] == "crashed" and "SIGSEGV" in got["t-segv"]["error"]
    assert got["t-exit"]["status"] == "crashed" and "7" in got["t-exit"]["error"]
    assert got["t-stall"]["status"] == "timeout"
    assert got["t-boom"]["status"] == "error" and got["t-boom"]["error"] == "RuntimeError: kaboom"
    assert got["t-shape"]["status"] == "error" and "shape" in got["t-shape"]["error"]
    assert got["t-xy"]["status"] == "ok" and int(got["t-xy"]["islands"]) == 1
    rows = json.loads((out / "results.json").read_text())["rows"]
    xy = next(r for r in rows if r["method"] == "t-xy")
    assert xy["info"] == {"note": 1.5, "arr": [0, 1, 2]}
    boom = next(r for r in rows if r["method"] == "t-boom")
    assert "Traceback" in boom["error_detail"]
    report = (out / "report.md").read_text()
    assert "| t-segv | 0 | 1 | 0 |" in report and "| t-stall | 0 | 0 | 1 |" in report  # failures by kind


@pytest.mark.skipif(sys.platform == "win32", reason="no resource module")
def test_peak_memory_is_the_methods_own_and_its_largest_workers(cli, meshes, tmp_path):
    # three methods with the same layout: one that holds 300 MB while it works, one whose
    # worker process holds 300 MB, one that holds nothing extra
    mb = 300

    def hold():
        block = np.ones(mb * 2**20 // 8)  # written, so resident
        return float(block[::4096].sum())

    def plain(mesh, ctx):
        return mesh.V[:, :2][mesh.F], {}

    def big(mesh, ctx):
        hold()
        return plain(mesh, ctx)

    def big_worker(mesh, ctx):
        pid = os.fork()  # as predict's workers are started (the bench's child may not use multiprocessing)
        if pid == 0:
            hold()
            os._exit(0)
        assert os.waitpid(pid, 0)[1] == 0
        return plain(mesh, ctx)

    added = {"t-plain": plain, "t-big": big, "t-bigworker": big_worker}
    for name, fn in added.items():
        bench.register_method(name, fn)
    try:
        out = tmp_path / "report"
        result = cli("bench", meshes / "grid.obj", "--methods", "artist," + ",".join(added), "-o", out)
        assert result.exit_code == 0, result.output
    finally:
        for name in added:
            bench.unregister_method(name)
    got = {r["method"]: r for r in read_csv(out / "results.csv")}
    base = float(got["t-plain"]["peak_rss_mb"])
    assert base > 0 and got["t-plain"]["worker_peak_rss_mb"] == ""
    assert float(got["t-big"]["peak_rss_mb"]) - base > 0.8 * mb
    assert float(got["t-bigworker"]["peak_rss_mb"]) - base < 0.2 * mb  # the worker held it, not the method
    assert float(got["t-bigworker"]["worker_peak_rss_mb"]) > 0.8 * mb
    assert got["artist"]["peak_rss_mb"] == ""  # computes nothing, measures nothing
    report = (out / "report.md").read_text()
    assert "## Memory" in report and "| t-big |" in report.split("## Memory")[1]


def test_usage_errors_are_one_line_and_exit_2(cli, meshes, tmp_path):
    out = tmp_path / "report"
    cases = [
        (["--methods", "artist,nope"], "unknown method 'nope'"),
        (["--methods", "blender"], "--blender-python"),
        (["--methods", "artist", "--reference", "xatlas"], "--reference xatlas is not among"),
        (["--methods", ","], "no methods given"),
        (["--methods", "artist", "--min-faces", "20", "--max-faces", "10"], "--min-faces 20 is more than --max-faces 10"),
    ]
    for args, message in cases:
        r = cli("bench", meshes, "-o", out, *args)
        assert r.exit_code == 2, (args, r.output)
        assert r.output.count("\n") == 1 and r.output.startswith("error: ") and message in r.output, r.output
    assert not out.exists()


def test_bad_inputs_are_one_line_and_exit_1(cli, meshes, tmp_path):
    out = tmp_path / "report"
    for inputs, name in [([tmp_path / "missing"], "missing"), ([tmp_path / "empty"], "empty")]:
        (tmp_path / "empty").mkdir(exist_ok=True)
        r = cli("bench", *inputs, "--methods", "artist", "-o", out)
        assert r.exit_code == 1, r.output
        assert r.output.count("\n") == 1 and r.output.startswith("error: ") and name in r.output
    notes = tmp_path / "notes.txt"
    notes.write_text("hi")
    r = cli("bench", notes, "--methods", "artist", "-o", out)
    assert r.exit_code == 1 and "unsupported mesh format" in r.output
    r = cli("bench", meshes, "--methods", "artist", "--blender-python", notes, "--methods", "blender", "-o", out)
    assert r.exit_code == 1 and "not an executable" in r.output


def test_an_unreadable_mesh_is_every_methods_failure(cli, meshes, tmp_path):
    (meshes / "junk.obj").write_text("this is not a mesh\n")
    out = tmp_path / "report"
    r = cli("bench", meshes, "--methods", "artist,xatlas", "-o", out)
    assert r.exit_code == 0, r.output
    junk = [row for row in read_csv(out / "results.csv") if row["mesh"] == "junk.obj"]
    assert len(junk) == 2 and all(x["status"] == "error" and x["error"].startswith("load: ") for x in junk)


def test_max_faces_leaves_big_meshes_out(cli, meshes, tmp_path):
    out = tmp_path / "report"
    r = cli("bench", meshes, "--methods", "artist", "-o", out, "--max-faces", "12")  # grid(3) has 18 faces
    assert r.exit_code == 0, r.output
    assert {row["mesh"] for row in read_csv(out / "results.csv")} == {"cube.obj", "sub/bare.obj"}
    assert "1 meshes over --max-faces 12 left out" in (out / "report.md").read_text()


def test_min_faces_leaves_small_meshes_out_also_from_a_resumed_folder(cli, meshes, tmp_path):
    out = tmp_path / "report"
    assert cli("bench", meshes, "--methods", "artist", "-o", out).exit_code == 0  # cube 12, grid(3) 18, grid(2) 8
    r = cli("bench", meshes, "--methods", "artist", "-o", out, "--min-faces", "12")
    assert r.exit_code == 0, r.output
    assert {row["mesh"] for row in read_csv(out / "results.csv")} == {"cube.obj", "grid.obj"}
    assert "1 meshes under --min-faces 12 left out" in (out / "report.md").read_text()
    assert "0 run now, 2 resumed" in r.output


@pytest.fixture
def timed_methods(tmp_path):
    """Two methods that log each call to a file, and one whose second run fails; the first
    sleeps longer on each run (0.05 s, 0.25 s, 0.15 s, ...), so its runs' times are known apart."""
    log = tmp_path / "calls.log"
    pauses = [0.05, 0.25, 0.15]

    def called(name):
        with open(log, "a") as fh:
            fh.write(name + "\n")
        return sum(1 for line in log.read_text().splitlines() if line == name)

    def slow(mesh, ctx):
        time.sleep(pauses[(called("t-slow") - 1) % len(pauses)])
        return mesh.V[:, :2][mesh.F], {}

    def quick(mesh, ctx):
        called("t-quick")
        return mesh.V[:, :2][mesh.F], {}

    def flaky(mesh, ctx):
        if called("t-flaky") == 2:
            raise RuntimeError("second time unlucky")
        return mesh.V[:, :2][mesh.F], {}

    added = {"t-slow": slow, "t-quick": quick, "t-flaky": flaky}
    for name, fn in added.items():
        bench.register_method(name, fn)
    yield log
    for name in added:
        bench.unregister_method(name)


def test_repeat_times_each_method_again_in_turn_and_keeps_the_median(cli, meshes, tmp_path, timed_methods):
    out = tmp_path / "report"
    r = cli("bench", meshes / "grid.obj", "--methods", "t-slow,t-quick,artist", "-o", out, "--repeat", "3")
    assert r.exit_code == 0, r.output
    # run after run, the methods in turn (the artist's UVs compute nothing: not timed again)
    assert timed_methods.read_text().split() == ["t-slow", "t-quick"] * 3
    rows = {row["method"]: row for row in json.loads((out / "results.json").read_text())["rows"]}
    slow = rows["t-slow"]
    assert slow["runtime_runs"] == 3 and len(slow["runtimes_s"]) == 3
    assert slow["runtime_s"] == sorted(slow["runtimes_s"])[1]
    # the third run (0.15 s) is the median: not the first (0.05 s), not the mean
    assert slow["runtime_s"] == slow["runtimes_s"][2] >= 0.15
    assert slow["runtimes_s"][1] >= 0.25 and slow["runtimes_s"][0] >= 0.05
    assert rows["artist"]["runtime_s"] is None and rows["artist"].get("runtime_runs") is None
    csv_rows = {row["method"]: row for row in read_csv(out / "results.csv")}
    assert csv_rows["t-quick"]["runtime_runs"] == "3"
    assert "medians of 3 runs per mesh and method" in (out / "report.md").read_text()


def test_a_repeat_that_fails_makes_the_row_that_failure(cli, meshes, tmp_path, timed_methods):
    out = tmp_path / "report"
    r = cli("bench", meshes / "grid.obj", "--methods", "t-flaky,t-quick", "-o", out, "--repeat", "3")
    assert r.exit_code == 0, r.output
    got = {row["method"]: row for row in read_csv(out / "results.csv")}
    assert got["t-flaky"]["status"] == "error"
    assert got["t-flaky"]["error"] == "run 2 of 3: RuntimeError: second time unlucky"
    assert got["t-flaky"]["runtime_s"] == ""
    assert got["t-quick"]["status"] == "ok" and got["t-quick"]["runtime_runs"] == "3"


def test_workers_give_the_same_results(cli, meshes, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert cli("bench", meshes, "--methods", "artist,xatlas", "-o", a).exit_code == 0
    assert cli("bench", meshes, "--methods", "artist,xatlas", "-o", b, "--workers", "3").exit_code == 0
    key = lambda rows: {(r["mesh"], r["method"]): (r["status"], r["islands"], r["distortion"]) for r in rows}  # noqa: E731
    assert key(read_csv(a / "results.csv")) == key(read_csv(b / "results.csv"))


def test_without_matplotlib_the_plot_is_skipped_and_noted(meshes, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    out = tmp_path / "report"
    res = run_bench([meshes / "cube.obj"], out, BenchConfig(methods=parse_methods("artist"), reference="artist"))
    assert not (out / "scatter.png").exists() and not (out / "runtime.png").exists()
    assert "matplotlib is not installed" in (out / "report.md").read_text()
    assert res.ran == 1 and res.rows[0]["status"] == "ok"


def test_map_back_corners_handles_reordered_and_rotated_faces():
    F = np.array([[0, 1, 2], [2, 1, 3], [3, 1, 4]])
    # output vertices 0..6 duplicate input vertices; faces come back reordered and rotated
    vmapping = np.array([0, 1, 2, 3, 1, 4, 2])
    indices = np.array([[4, 5, 3], [0, 1, 2], [1, 3, 6]])  # (1,4,3) (0,1,2) (1,3,2)
    uvs = np.arange(14, dtype=float).reshape(7, 2)
    uv, how = map_back_corners(F, vmapping, indices, uvs)
    assert how == "matched"
    assert np.array_equal(uv[0], uvs[[0, 1, 2]])
    assert np.array_equal(uv[1], uvs[[6, 1, 3]])
    assert np.array_equal(uv[2], uvs[[3, 4, 5]])
    # in order: a plain gather
    uv2, how2 = map_back_corners(F, np.arange(5), F, uvs[:5])
    assert how2 == "in order" and np.array_equal(uv2, uvs[:5][F])
    # a face the atlas dropped has no UV
    uv3, _ = map_back_corners(F, vmapping, indices[:2], uvs)
    assert np.isnan(uv3[1]).all() and np.isfinite(uv3[[0, 2]]).all()


def test_xatlas_reads_uvs_back_in_texel_units(meshes):
    from seamcrafter.mesh import load_mesh

    mesh = load_mesh(meshes / "cube.obj")
    uv, info = bench._xatlas(mesh, bench.MethodContext())
    assert info["face_mapping"] == "in order" and info["charts"] >= 1
    assert uv.shape == (12, 3, 2) and np.isfinite(uv).all()
    w, h = info["atlas_width"], info["atlas_height"]
    assert uv[..., 0].max() <= w / max(w, h) + 1e-9 and uv[..., 1].max() <= h / max(w, h) + 1e-9


FAKE_BLENDER = """\
#!{python}
# stands in for a Python with bpy: writes what the bench's Blender script writes (own-xy UVs)
import sys
script, src, dst, angle, margin = sys.argv[1:6]
assert "smart_project" in open(script).read()
V, F = [], []
for line in open(src):
    if line.startswith("v "):
        V.append([float(x) for x in line.split()[1:4]])
    elif line.startswith("f "):
        F.append([int(x) for x in line.split()[1:4]])
out = ["# smart_project_seconds 0.25", "# blender fake 0.0"]
refs, n = [], 0
for f in F:
    r = []
    for v in f:
        n += 1
        out.append("vt %r %r" % (V[v - 1][0], V[v - 1][1]))
        r.append("%d/%d" % (v, n))
    refs.append("f " + " ".join(r))
open(dst, "w").write("\\n".join(out + refs) + "\\n")
"""


def test_blender_method_plumbing_with_a_stand_in_interpreter(cli, meshes, tmp_path):
    fake = tmp_path / "fake-python"
    fake.write_text(FAKE_BLENDER.format(python=sys.executable))
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    out = tmp_path / "report"
    r = cli("bench", meshes / "grid.obj", "--methods", "blender,artist", "--blender-python", fake, "-o", out)
    assert r.exit_code == 0, r.output
    got = {row["method"]: row for row in read_csv(out / "results.csv")}
    assert got["blender"]["status"] == "ok", got["blender"]
    assert float(got["blender"]["runtime_s"]) == 0.25  # smart_project's own time, not Python start-up
    assert int(got["blender"]["islands"]) == 1
    assert float(got["blender"]["distortion"]) == pytest.approx(0, abs=1e-9)


def test_blender_failure_is_recorded(cli, meshes, tmp_path):
    fake = tmp_path / "broken-python"
    fake.write_text(textwrap.dedent(f"""\
        #!{sys.executable}
        import sys
        sys.exit("ModuleNotFoundError: No module named 'bpy'")
        """))
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    out = tmp_path / "report"
    r = cli("bench", meshes / "grid.obj", "--methods", "blender", "--blender-python", fake, "-o", out)
    assert r.exit_code == 0, r.output
    row = read_csv(out / "results.csv")[0]
    assert row["status"] == "error" and "No module named 'bpy'" in row["error"]


@pytest.mark.skipif(not os.environ.get("SEAMCRAFT_BLENDER_PYTHON"),
                    reason="set SEAMCRAFT_BLENDER_PYTHON to a Python with bpy (or a blender binary)")
def test_blender_smart_project_for_real(cli, meshes, tmp_path):
    out = tmp_path / "report"
    r = cli("bench", meshes / "cube.obj", meshes / "grid.obj", "--methods", "blender",
            "--blender-python", os.environ["SEAMCRAFT_BLENDER_PYTHON"], "-o", out, "--limit-s", "120")
    assert r.exit_code == 0, r.output
    got = {row["mesh"]: row for row in read_csv(out / "results.csv")}
    assert all(row["status"] == "ok" for row in got.values()), got
    assert 1 <= int(got["cube.obj"]["islands"]) <= 6 and float(got["cube.obj"]["distortion"]) < 1e-6
    assert int(got["grid.obj"]["islands"]) == 1


def test_partuv_needs_its_interpreter(cli, meshes, tmp_path):
    from seamcrafter.bench import BenchUsageError, parse_methods

    with pytest.raises(BenchUsageError, match="--partuv-python"):
        parse_methods("partuv")
    r = cli("bench", meshes, "--methods", "partuv", "--partuv-python", tmp_path / "nope", "-o", tmp_path / "r")
    assert r.exit_code == 1 and "not an executable file" in r.output


def _partuv_python():
    exe = os.environ.get("SEAMCRAFT_PARTUV_PYTHON") or str(Path(__file__).resolve().parents[1] / ".partuv-venv" / "bin" / "python")
    return exe if Path(exe).is_file() else None


@pytest.mark.skipif(_partuv_python() is None, reason="no PartUV interpreter (make partuv, or SEAMCRAFT_PARTUV_PYTHON)")
def test_partuv_charts_for_real_are_packed_and_scored(cli, meshes, shapes, tmp_path):
    # a noisy sphere: PartUV's charts come back on our faces, every face with a UV, packed
    # (its own output overlaps at the origin) with no overlap left
    V, F = shapes.noisy_icosphere(3)
    ball = shapes.write_obj(tmp_path / "in" / "ball.obj", V, F)
    out = tmp_path / "report"
    r = cli("bench", ball, meshes / "grid.obj", "--methods", "partuv", "--partuv-python", _partuv_python(),
            "-o", out, "--limit-s", "120")
    assert r.exit_code == 0, r.output
    got = {row["mesh"]: row for row in read_csv(out / "results.csv")}
    assert all(row["status"] == "ok" for row in got.values()), got
    for row in got.values():
        assert float(row["uv_coverage"]) == 1.0 and float(row["overlap_fraction"]) == 0
        assert float(row["flipped_fraction"]) == 0 and float(row["area_distortion_worst"]) <= 1.3
    assert int(got["grid.obj"]["islands"]) == 1 and float(got["grid.obj"]["distortion"]) < 1e-6


def test_geometric_runs_through_the_bench(cli, meshes, tmp_path):
    out = tmp_path / "report"
    r = cli("bench", meshes / "cube.obj", meshes / "grid.obj", "--methods", "geometric,artist", "-o", out,
            "--reference", "artist")
    assert r.exit_code == 0, r.output
    rows = json.loads((out / "results.json").read_text())["rows"]
    geo = {row["mesh"]: row for row in rows if row["method"] == "geometric"}
    assert all(row["status"] == "ok" for row in geo.values()), geo
    assert all(row["runtime_s"] > 0 and row["uv_coverage"] == 1.0 and row["islands"] >= 1 for row in geo.values())
    assert geo["grid.obj"]["info"]["method"] == "geometric"
    assert "Per-mesh ratios to artist" in (out / "report.md").read_text()


def test_geometric_with_restarts_is_a_method_of_its_own(cli, meshes, tmp_path):
    from seamcrafter.bench import BenchUsageError, parse_methods

    assert [m.name for m in parse_methods("geometric,geometric:restarts=2")] == ["geometric", "geometric:restarts=2"]
    for bad in ("geometric:restarts=0", "geometric:restarts=x", "geometric:foo=2"):
        with pytest.raises(BenchUsageError, match="restarts=N"):
            parse_methods(bad)
    out = tmp_path / "report"
    result = cli("bench", meshes, "--methods", "geometric,geometric:restarts=2", "-o", out, "--limit-s", "60")
    assert result.exit_code == 0, result.output
    got = by_pair(read_csv(out / "results.csv"))
    for mesh in ("cube.obj", "grid.obj"):
        plain, restarted = got[mesh, "geometric"], got[mesh, "geometric:restarts=2"]
        assert plain["status"] == restarted["status"] == "ok"
        # a restart replaces the default only if it wins on both metrics: never worse on either
        assert int(restarted["islands"]) <= int(plain["islands"])
        assert float(restarted["distortion"]) <= float(plain["distortion"]) + 1e-12


def test_geometric_with_an_arap_final_map_is_a_method_of_its_own(cli, meshes, tmp_path):
    from seamcrafter.bench import BenchUsageError, parse_methods

    assert [m.name for m in parse_methods("geometric,geometric:flatten=arap")] == ["geometric", "geometric:flatten=arap"]
    for bad in ("geometric:flatten=slim", "geometric:flatten="):
        with pytest.raises(BenchUsageError, match="flatten=lscm"):
            parse_methods(bad)
    out = tmp_path / "report"
    result = cli("bench", meshes, "--methods", "geometric,geometric:flatten=arap", "-o", out, "--limit-s", "60")
    assert result.exit_code == 0, result.output
    got = by_pair(read_csv(out / "results.csv"))
    for mesh in ("cube.obj", "grid.obj"):
        row = got[mesh, "geometric:flatten=arap"]
        assert row["status"] == "ok" and float(row["flipped_fraction"]) == 0
        assert 0 <= float(row["texel_off_2x"]) <= 1 and float(row["area_distortion_worst"]) >= 1
    report = (out / "report.md").read_text()
    assert "## Texel stretch" in report and "geometric:flatten=arap" in report


def test_the_geometric_methods_native_libraries_are_loaded_before_the_clock():
    """The bench times a method alone: predict's lazily loaded native libraries (MeshLab's
    plugins take 0.08 s to load) are imported by its prepare step, as xatlas's import is, in a
    fresh interpreter where nothing has loaded them yet."""
    import subprocess

    code = ("import sys; from seamcrafter.bench import _METHODS; m = _METHODS['geometric']; "
            "before = {n for n in ('pymeshlab', 'igl') if n in sys.modules}; m.prepare(); "
            "print(sorted(before), all(n in sys.modules for n in ('pymeshlab', 'igl', 'seamcrafter.prediction')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["[]", "True"]
