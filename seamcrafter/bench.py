"""Benchmark seam methods over a corpus: the paper's Table 1 (distortion, fragments, runtime).

Every method runs on every mesh in a child process with a time limit
(:func:`seamcrafter.isolate.run_isolated`), so a native crash (xatlas' SIGSEGV), a stall or an
exception becomes that method's failure on that mesh and the bench goes on. Every UV map is
scored by the same scorer (:func:`seamcrafter.metrics.evaluate`) on the same welded mesh
(:func:`seamcrafter.mesh.load_mesh`).

Methods (``docs/bench.md`` says exactly what each one runs):

- ``artist``     the mesh's own UVs (no runtime: nothing is computed);
- ``xatlas``     xatlas' chart generation + packing on the welded mesh;
- ``geometric``  :func:`seamcrafter.prediction.predict_uv`; ``geometric:restarts=N`` adds N random
  restarts (``predict --restarts N``), ``geometric:flatten=arap`` flattens the final map with
  ARAP (``predict --flatten arap``);
- ``model:CKPT`` one sample of the learned model (:func:`seamcrafter.sample.sample_uv`), unwrapped;
- ``blender``    Blender's Smart UV Project in an interpreter with ``bpy``;
- ``partuv``     PartUV's CPU core (a part tree from face normals) in an interpreter with
  ``partuv``, its charts packed by ours.

Results are appended to ``partial.jsonl`` in the report folder one line per (mesh, method) as
they finish, so a rerun with the same folder resumes; the final files (results.csv,
results.json, report.md, scatter.png, runtime.png) are rewritten atomically at the end.

Library code: functions raise, nothing prints; progress goes to an optional reporter object.
"""

from __future__ import annotations

import csv
import datetime as _dt
import functools
import importlib.metadata
import importlib.util
import io
import json
import math
import os
import platform
import random
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .errors import MeshError, SeamcraftError
from .io_util import atomic_write_all, ensure_writable
from .isolate import Outcome, run_isolated
from .jobs import meshes_in_folder
from .mesh import MESH_EXTENSIONS, Mesh, load_mesh
from .metrics import evaluate

BIG_FACES = 20_000  # the report's "large meshes" restriction: meshes with more faces than this
PARTIAL = "partial.jsonl"
SCORE_FIELDS = ("distortion", "islands", "texel_off_2x", "area_distortion_worst", "area_distortion_mean",
                "flipped_fraction", "overlap_fraction", "packing_fill", "symmetric_dirichlet",
                "uv_coverage", "seam_length", "seam_edges", "degenerate_faces", "degenerate_islands",
                "zero_area_uv_faces")
# peak resident memory (MB) of the method's process, and of the largest process it started
# (predict's workers, Blender's interpreter): peaks, not a sum -- workers run side by side
MEMORY_FIELDS = ("peak_rss_mb", "worker_peak_rss_mb")
CSV_COLUMNS = (("mesh", "method", "status", "error", "faces", "vertices", "runtime_s", "runtime_runs", "score_s") + SCORE_FIELDS
               + MEMORY_FIELDS)


class BenchUsageError(ValueError):
    """The command line asks for something the bench can't run (unknown method, a method whose
    code or tool isn't available, a reference not among the methods). The CLI exits 2."""


class MethodFailure(Exception):
    """A method declines a mesh for a stated reason (e.g. 'no UVs'); recorded as given."""


# ----------------------------------------------------------------------------------------------
# methods
# ----------------------------------------------------------------------------------------------


@dataclass
class MethodContext:
    """What a method gets besides the mesh."""

    seed: int = 0
    limit_s: float = 120.0
    checkpoint: str | None = None  # model:CKPT
    blender_python: str | None = None
    options: dict = field(default_factory=dict)
    partuv_python: str | None = None


# A method: (mesh, ctx) -> (uv (m, 3, 2) per-corner UVs for mesh.F, info dict)
MethodFn = Callable[[Mesh, MethodContext], "tuple[np.ndarray, dict]"]


@dataclass
class Method:
    name: str
    fn: MethodFn
    timed: bool = True  # False: the method computes nothing (artist), its runtime is not reported
    available: Callable[[], str | None] | None = None  # None if runnable, else why not
    # imports the method's modules: called once in the parent (children inherit them) and in the
    # child before the clock starts, so no import is ever timed as the method's runtime
    prepare: Callable[[], None] | None = None


def _artist(mesh: Mesh, ctx: MethodContext):
    if not mesh.has_uv():
        raise MethodFailure("no UVs")
    return mesh.uv, {}


def _xatlas(mesh: Mesh, ctx: MethodContext):
    """xatlas 0.0.x defaults (what ``xatlas.parametrize`` runs), on the welded mesh.

    ``parametrize`` divides u by the atlas width and v by its height; atlases are rarely square,
    so that stretches every chart by the aspect ratio and inflates xatlas' distortion. We read the
    texel coordinates back (u * width, v * height) and divide both by the larger side.
    """
    import xatlas

    atlas = xatlas.Atlas()
    atlas.add_mesh(np.ascontiguousarray(mesh.V, dtype=np.float32), np.ascontiguousarray(mesh.F, dtype=np.uint32))
    atlas.generate()
    vmapping, indices, uvs = atlas[0]
    w, h = int(atlas.width), int(atlas.height)
    texel = uvs.astype(np.float64) * np.array([w, h], dtype=np.float64)
    uv_out = texel / max(w, h, 1)
    uv, how = map_back_corners(mesh.F, np.asarray(vmapping, dtype=np.int64), np.asarray(indices, dtype=np.int64), uv_out)
    ignored = int((np.ptp(uv, axis=1).max(axis=1) == 0).sum()) if len(uv) else 0
    return uv, {"charts": int(atlas.chart_count), "atlas_width": w, "atlas_height": h,
                "face_mapping": how, "faces_collapsed_by_xatlas": ignored}


def map_back_corners(F: np.ndarray, vmapping: np.ndarray, indices: np.ndarray, uvs: np.ndarray):
    """Per-corner UVs (m, 3, 2) for our faces F from an atlas' output mesh.

    ``vmapping[k]`` is the input vertex of output vertex k, ``indices`` (m', 3) the output faces,
    ``uvs`` (k, 2). xatlas keeps the input faces in order (checked: ``vmapping[indices] == F``);
    if it ever does not, faces are matched by their corner vertices (a cyclic rotation, or the
    same vertex set elsewhere); corners of faces that can't be matched get NaN (no UV).
    Returns (uv, how) with how one of 'in order', 'matched'.
    """
    F = np.asarray(F, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64).reshape(-1, 3)
    if len(indices) == len(F) and np.array_equal(vmapping[indices], F):
        return uvs[indices].astype(np.float64), "in order"
    out = np.full((len(F), 3, 2), np.nan)
    orig = vmapping[indices]  # (m', 3) input vertices of each output face
    by_key: dict = {}
    for j, tri in enumerate(orig.tolist()):
        by_key.setdefault(tuple(sorted(tri)), []).append(j)
    for i, tri in enumerate(F.tolist()):
        cands = by_key.get(tuple(sorted(tri)))
        if not cands:
            continue
        j = cands.pop(0)
        for k in range(3):  # corner k of our face is the output corner with the same vertex
            out[i, k] = uvs[indices[j, list(orig[j]).index(tri[k])]]
    return out, "matched"


def _geometric(mesh: Mesh, ctx: MethodContext, restarts: int = 0, flatten: str | None = None):
    from dataclasses import replace

    from .prediction import PredictOptions, predict_uv  # lazy: may pull in heavy modules

    _seed(ctx.seed)
    opt = ctx.options.get("geometric")
    if restarts:
        opt = replace(opt or PredictOptions(), restarts=restarts, seed=ctx.seed)
    if flatten:  # that final map whatever the mesh's size (predict --flatten arap|lscm)
        opt = opt or PredictOptions()
        opt = replace(opt, unwrap=replace(opt.unwrap, method=flatten), texture_max_faces=None)
    uv, info = predict_uv(mesh, opt)
    return uv, info


def _model(mesh: Mesh, ctx: MethodContext):
    from . import sample  # lazy: the learned model path

    fn = getattr(sample, "sample_uv", None)
    if fn is None:
        raise MethodFailure("seamcrafter.sample has no sample_uv(mesh, checkpoint, seed=...)")
    _seed(ctx.seed)
    return fn(mesh, ctx.checkpoint, seed=ctx.seed)


# Runs inside the interpreter given by --blender-python (or a blender binary, with -b --python).
# Builds the mesh with from_pydata so vertex, face and corner order are exactly ours, runs Smart UV
# Project, and writes an OBJ: our v lines, one vt per face corner, f v/vt in our face order.
BLENDER_SCRIPT = r'''
import math, sys, time
import bpy

args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
src, dst, angle_deg, margin = args[0], args[1], float(args[2]), float(args[3])
V, F = [], []
with open(src) as fh:
    for line in fh:
        if line.startswith("v "):
            V.append(tuple(float(x) for x in line.split()[1:4]))
        elif line.startswith("f "):
            F.append(tuple(int(t.split("/")[0]) - 1 for t in line.split()[1:4]))
bpy.ops.wm.read_factory_settings(use_empty=True)
me = bpy.data.meshes.new("bench")
me.from_pydata(V, [], F)
me.update()
ob = bpy.data.objects.new("bench", me)
bpy.context.scene.collection.objects.link(ob)
bpy.context.view_layer.objects.active = ob
ob.select_set(True)
bpy.ops.object.mode_set(mode="EDIT")
bpy.ops.mesh.select_all(action="SELECT")
t = time.perf_counter()
bpy.ops.uv.smart_project(angle_limit=math.radians(angle_deg), island_margin=margin)
seconds = time.perf_counter() - t
bpy.ops.object.mode_set(mode="OBJECT")
uvs = me.uv_layers.active.data
out = ["# smart_project_seconds %r" % seconds, "# blender %s" % bpy.app.version_string]
faces = []
n = 0
for p in me.polygons:
    refs = []
    for li in p.loop_indices:
        u, v = uvs[li].uv
        out.append("vt %r %r" % (float(u), float(v)))
        n += 1
        refs.append("%d/%d" % (me.loops[li].vertex_index + 1, n))
    faces.append("f " + " ".join(refs))
with open(dst, "w") as fh:
    fh.write("\n".join(out + faces) + "\n")
'''


# Runs inside the interpreter given by --partuv-python (a venv with `pip install partuv
# scikit-learn`: PartUV pins trimesh 4.9.0, so it can't share ours). PartUV's compiled core alone
# (its package __init__ imports the learned PartField model: torch, a GPU), on a part tree built
# from face normals (Ward agglomeration over face adjacency, components bridged); its charts are
# accepted within the 1.25 distortion threshold. Writes per-corner UVs in our face order (NaN as
# -1e300: JSON has none), unpacked.
PARTUV_SCRIPT = r'''
import json, os, sys, time, types

import numpy as np

src, dst, threshold = sys.argv[1], sys.argv[2], float(sys.argv[3])
site = [p for p in sys.path if p.endswith("site-packages") and os.path.isdir(os.path.join(p, "partuv"))][0]
pkg = types.ModuleType("partuv")  # the compiled core alone: the package __init__ pulls in torch
pkg.__path__ = [os.path.join(site, "partuv")]
sys.modules["partuv"] = pkg
from partuv import _core  # noqa: E402
from scipy.sparse import coo_matrix  # noqa: E402
from scipy.sparse.csgraph import connected_components  # noqa: E402
from sklearn.cluster import AgglomerativeClustering  # noqa: E402

V, F = [], []
with open(src) as fh:
    for line in fh:
        if line.startswith("v "):
            V.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            F.append([int(t) - 1 for t in line.split()[1:4]])
V, F = np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)
m = len(F)
n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
# face adjacency across shared edges, components bridged so one tree covers every face
E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
fid = np.tile(np.arange(m), 3)
o = np.lexsort((E[:, 1], E[:, 0]))
E, fid = E[o], fid[o]
same = np.flatnonzero((E[1:] == E[:-1]).all(axis=1))
a, b = fid[same], fid[same + 1]
k, lab = connected_components(coo_matrix((np.ones(len(a)), (a, b)), shape=(m, m)), directed=False)
if k > 1:
    reps = np.array([np.flatnonzero(lab == c)[0] for c in range(k)])
    a, b = np.concatenate([a, reps[:-1]]), np.concatenate([b, reps[1:]])
conn = coo_matrix((np.ones(len(a)), (a, b)), shape=(m, m))
conn = conn + conn.T
t = time.perf_counter()
tree = {}
if m > 1:
    ac = AgglomerativeClustering(n_clusters=1, connectivity=conn, linkage="ward").fit(n)
    tree = {m + i: {"left": int(l), "right": int(r)} for i, (l, r) in enumerate(ac.children_)}
cfg = os.path.join(os.path.dirname(dst), "partuv.yaml")
with open(cfg, "w") as fh:
    fh.write("unwrap:\n  method: abf\n  pamo: false\n  abf_iters: 5\npipeline:\n  threshold: %r\n  num_omp_threads: 2\n  checkNon2Manifold: true\n" % threshold)
t_tree = time.perf_counter() - t
t = time.perf_counter()
final, parts = _core.pipeline_numpy(np.asfortranarray(V), np.asfortranarray(F.astype(np.int32)), tree, cfg, threshold, False)
seconds = time.perf_counter() - t
# each chart's corners are our vertices cut apart (positions copied exactly), its faces ours in
# an order of its own: corners are matched to our vertices by position, faces by vertex set
uv = np.full((m, 3, 2), np.nan)
at = {p.tobytes(): i for i, p in enumerate(V)}
face_of = {}
for i, f in enumerate(F.tolist()):
    face_of.setdefault(tuple(sorted(f)), i)
comps = final.components if isinstance(final.components, list) and final.components else [final.to_components()]
for c in comps:
    cV, cF, cUV = np.asarray(c.V, dtype=np.float64), np.asarray(c.F, dtype=np.int64), np.asarray(c.UV, dtype=np.float64)
    ours = np.array([at.get(p.tobytes(), -1) for p in cV], dtype=np.int64)
    for row, tri in zip(cF.tolist(), ours[cF].tolist()):
        f = face_of.get(tuple(sorted(tri)))
        if f is None or -1 in tri:
            continue
        for k, v in enumerate(F[f].tolist()):
            uv[f, k] = cUV[row[tri.index(v)]]
with open(dst, "w") as fh:
    json.dump({"seconds": seconds, "tree_seconds": t_tree, "charts": int(final.num_components),
               "uv": np.where(np.isfinite(uv), uv, -1e300).tolist()}, fh)
'''


def _write_plain_obj(path: Path, mesh: Mesh) -> None:
    """The welded mesh as an OBJ of v and f lines only (what a peer's script reads back)."""
    lines = ["v %r %r %r" % tuple(p) for p in mesh.V.tolist()]
    lines += ["f %d %d %d" % (a + 1, b + 1, c + 1) for a, b, c in mesh.F.tolist()]
    path.write_text("\n".join(lines) + "\n")


def _run_peer(name: str, cmd: list, dst: Path, limit_s: float) -> float:
    """Run a peer's interpreter (``cmd``) that must write ``dst``: its wall seconds; a timeout, a
    failure to start, a non-zero exit or no ``dst`` is a MethodFailure naming ``name``. The peer
    dies with the bench's child (PR_SET_PDEATHSIG)."""
    t = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=limit_s,
                              preexec_fn=_die_with_parent, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        raise MethodFailure(f"{name} gave no result within {limit_s:g} s") from None
    except OSError as exc:
        raise MethodFailure(f"can't run {cmd[0]} ({exc.strerror or exc})") from None
    wall = time.perf_counter() - t
    if proc.returncode != 0 or not dst.exists():
        last = (proc.stderr or proc.stdout or "").strip().splitlines()[-1:] or [f"exit code {proc.returncode}"]
        raise MethodFailure(f"{name} failed: {last[0][:200]}")
    return wall


def _partuv(mesh: Mesh, ctx: MethodContext):
    """PartUV's CPU core (normals part tree, threshold 1.25) in --partuv-python, its charts packed
    by our packer (its output is unpacked: charts overlap at the origin) before scoring."""
    import json

    from .metrics import face_geometry
    from .pack import pack_islands
    from .topology import uv_islands

    exe = ctx.partuv_python
    if not exe:
        raise MethodFailure("no --partuv-python given")
    with tempfile.TemporaryDirectory(prefix="seamcraft-partuv-") as tmp:
        src, dst, script = Path(tmp) / "in.obj", Path(tmp) / "out.json", Path(tmp) / "partuv_run.py"
        _write_plain_obj(src, mesh)
        script.write_text(PARTUV_SCRIPT)
        wall = _run_peer("partuv", [exe, str(script), str(src), str(dst), "1.25"], dst, ctx.limit_s)
        out = json.loads(dst.read_text())
    uv = np.asarray(out["uv"], dtype=np.float64).reshape(len(mesh.F), 3, 2)
    uv[uv < -1e299] = np.nan
    uv[~np.isfinite(uv).all(axis=(1, 2))] = np.nan
    t = time.perf_counter()
    n, lab = uv_islands(mesh.F, uv)
    area = face_geometry(mesh.V, mesh.F).area
    islands = []
    for i in range(n):
        faces = np.flatnonzero(lab == i)
        corner = uv[faces].reshape(-1, 2)
        keys, Fl = np.unique(corner, axis=0, return_inverse=True)
        islands.append((faces, keys, Fl.reshape(-1, 3)))
    placed = pack_islands([(k, Fl, area[f]) for f, k, Fl in islands], method="nest")
    packed = np.full_like(uv, np.nan)
    for (faces, _, Fl), p in zip(islands, placed):
        packed[faces] = p[Fl]
    pack_s = time.perf_counter() - t
    return packed, {"charts": out["charts"], "partuv_seconds": out["seconds"], "tree_seconds": out["tree_seconds"],
                    "pack_seconds": pack_s, "partuv_wall_seconds": wall,
                    "faces_without_uv": int((~np.isfinite(uv).all(axis=(1, 2))).sum()),
                    "_runtime_s": out["seconds"] + out["tree_seconds"] + pack_s}


def _blender(mesh: Mesh, ctx: MethodContext):
    exe = ctx.blender_python
    if not exe:
        raise MethodFailure("no --blender-python given")
    opts = ctx.options.get("blender") or {}
    angle, margin = float(opts.get("angle_limit_deg", 66.0)), float(opts.get("island_margin", 0.0))
    with tempfile.TemporaryDirectory(prefix="seamcraft-blender-") as tmp:
        src, dst, script = Path(tmp) / "in.obj", Path(tmp) / "out.obj", Path(tmp) / "smart_project.py"
        _write_plain_obj(src, mesh)
        script.write_text(BLENDER_SCRIPT)
        tail = [str(src), str(dst), repr(angle), repr(margin)]
        if Path(exe).name.lower().startswith("blender"):
            cmd = [exe, "-b", "--factory-startup", "--python", str(script), "--"] + tail
        else:
            cmd = [exe, str(script)] + tail
        wall = _run_peer("blender", cmd, dst, ctx.limit_s)
        uv, seconds, version = _read_corner_obj(dst, mesh.F)
    return uv, {"smart_project_seconds": seconds, "blender_wall_seconds": wall, "blender": version,
                "angle_limit_deg": angle, "island_margin": margin, "_runtime_s": seconds}


def _read_corner_obj(path: Path, F: np.ndarray):
    """Parse the OBJ the Blender script writes (one vt per corner, our face order)."""
    tex, faces, seconds, version = [], [], None, None
    for line in path.read_text().splitlines():
        if line.startswith("vt "):
            tex.append([float(x) for x in line.split()[1:3]])
        elif line.startswith("f "):
            faces.append([[int(x) for x in r.split("/")[:2]] for r in line.split()[1:]])
        elif line.startswith("# smart_project_seconds "):
            seconds = float(line.split()[-1])
        elif line.startswith("# blender "):
            version = line[len("# blender "):].strip()
    if len(faces) != len(F) or any(len(f) != 3 for f in faces):
        raise MethodFailure(f"blender returned {len(faces)} faces for {len(F)}")
    ref = np.asarray(faces, dtype=np.int64)  # (m, 3, 2): vertex, vt (1-based)
    if not np.array_equal(ref[:, :, 0] - 1, F):
        raise MethodFailure("blender changed the faces' vertices or order")
    T = np.asarray(tex, dtype=np.float64).reshape(-1, 2)
    return T[ref[:, :, 1] - 1], seconds, version


def _die_with_parent():  # pragma: no cover - runs in the forked grandchild
    """Linux: have the kernel kill Blender if the bench's child is killed (timeout)."""
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except Exception:
        pass


def _xatlas_available():
    return None if importlib.util.find_spec("xatlas") else "xatlas is not installed (pip install 'seamcrafter[baseline]')"


def _module_available(name, what):
    def check():
        try:
            found = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            found = None
        return None if found else f"{what}: {name} is not available yet"

    return check


def _importer(*names, optional=()):
    def prepare():
        for name in names:
            importlib.import_module(name)
        for name in optional:
            try:
                importlib.import_module(name)
            except Exception:  # missing, or its native library won't load: the method does without
                pass

    return prepare


_METHODS: dict[str, Method] = {
    "artist": Method("artist", _artist, timed=False),
    "xatlas": Method("xatlas", _xatlas, available=_xatlas_available, prepare=_importer("xatlas")),
    "geometric": Method("geometric", _geometric, available=_module_available("seamcrafter.prediction", "the geometric method"),
                        # ... and the native libraries it loads on first use (MeshLab's plugins
                        # take 0.08 s to load: xatlas's import is not timed either)
                        prepare=_importer("seamcrafter.prediction", "pymeshlab", "igl",
                                          optional=("meshoptimizer._loader",))),
    "blender": Method("blender", _blender),
    "partuv": Method("partuv", _partuv),
}
_BUILTIN = frozenset(_METHODS)


def register_method(name: str, fn: MethodFn, timed: bool = True) -> None:
    """Add a method (e.g. a test's, or an experiment's) under ``name``; built-ins can't be replaced."""
    if not re.fullmatch(r"[a-z][a-z0-9_\-]*", name) or name in _BUILTIN or name == "model":
        raise ValueError(f"can't register a method named {name!r}")
    _METHODS[name] = Method(name, fn, timed=timed)


def unregister_method(name: str) -> None:
    if name not in _BUILTIN:
        _METHODS.pop(name, None)


def method_names() -> list[str]:
    return list(_METHODS) + ["geometric:restarts=N", "geometric:flatten=arap", "model:CKPT"]


@dataclass
class MethodSpec:
    name: str  # as given: 'xatlas', 'model:ckpts/dpo.pt'
    method: Method
    checkpoint: str | None = None


def parse_methods(spec: str, blender_python: str | None = None, partuv_python: str | None = None) -> list[MethodSpec]:
    """'geometric,xatlas,artist' -> method specs, in order, duplicates dropped.

    Raises BenchUsageError for unknown or unavailable methods, SeamcraftError for a missing
    checkpoint or Blender interpreter (an input problem, not a usage one).
    """
    out: list[MethodSpec] = []
    for raw in [s.strip() for s in (spec or "").split(",")]:
        if not raw or raw in [m.name for m in out]:
            continue
        if raw.startswith("model:") or raw == "model":
            ckpt = raw[len("model:"):] if raw.startswith("model:") else ""
            if not ckpt:
                raise BenchUsageError("model:CKPT needs a checkpoint path after 'model:'")
            from .train import resolve_checkpoint

            resolve_checkpoint(ckpt)  # a run folder or RUN/ckpt-<step>; raises naming what is missing
            out.append(MethodSpec(raw, Method(raw, _model, prepare=_importer("seamcrafter.sample")), checkpoint=ckpt))
            continue
        if raw.startswith("geometric:"):
            key, _, val = raw[len("geometric:"):].partition("=")
            if key == "restarts" and val.isdigit() and 1 <= int(val) <= 64:
                fn = functools.partial(_geometric, restarts=int(val))
            elif key == "flatten" and val in ("lscm", "arap"):
                fn = functools.partial(_geometric, flatten=val)
            else:
                raise BenchUsageError(f"'{raw}': the geometric method takes restarts=N (1-64) or flatten=lscm|arap, "
                                      "e.g. geometric:restarts=4")
            base = _METHODS["geometric"]
            out.append(MethodSpec(raw, Method(raw, fn, available=base.available, prepare=base.prepare)))
            continue
        m = _METHODS.get(raw)
        if m is None:
            raise BenchUsageError(f"unknown method '{raw}' (known: {', '.join(method_names())})")
        if raw == "blender":
            if not blender_python:
                raise BenchUsageError("the blender method needs --blender-python PATH (a Python with bpy, or a blender binary)")
            if not (Path(blender_python).is_file() and os.access(blender_python, os.X_OK)):
                raise SeamcraftError(blender_python, "not an executable file (--blender-python)")
        if raw == "partuv":
            if not partuv_python:
                raise BenchUsageError("the partuv method needs --partuv-python PATH (a Python with partuv and "
                                      "scikit-learn: make partuv)")
            if not (Path(partuv_python).is_file() and os.access(partuv_python, os.X_OK)):
                raise SeamcraftError(partuv_python, "not an executable file (--partuv-python)")
        why = m.available() if m.available else None
        if why:
            raise BenchUsageError(why)
        out.append(MethodSpec(raw, m))
    if not out:
        raise BenchUsageError("no methods given (e.g. --methods geometric,xatlas,artist)")
    return out


def _seed(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.manual_seed(seed)


# ----------------------------------------------------------------------------------------------
# one (mesh, method) pair, in a child process
# ----------------------------------------------------------------------------------------------


def peak_rss_mb() -> tuple[float | None, float | None]:
    """(this process's peak resident memory, the largest peak of its finished children) in MB;
    None where the platform doesn't say (no ``resource`` module) or no child has ended. A forked
    process's peak starts at what it inherited: the interpreter and its libraries count."""
    try:
        import resource
    except ImportError:  # Windows
        return None, None
    unit = 1024.0 * 1024.0 if sys.platform == "darwin" else 1024.0  # ru_maxrss: bytes on macOS, KiB elsewhere
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / unit
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / unit
    return own, (kids or None)


def _timed_call(mesh: Mesh, spec: MethodSpec, ctx: MethodContext):
    """The method on the mesh, seeded, its imports done first: (uv, info, runtime seconds)."""
    if spec.method.prepare is not None:
        spec.method.prepare()  # normally inherited from the parent; never inside the clock
    _seed(ctx.seed)
    ctx = MethodContext(ctx.seed, ctx.limit_s, spec.checkpoint, ctx.blender_python, ctx.options, ctx.partuv_python)
    t = time.perf_counter()
    uv, info = spec.method.fn(mesh, ctx)
    runtime = time.perf_counter() - t
    info = dict(info or {})
    own = info.pop("_runtime_s", None)  # a method that times its own core (blender: smart_project)
    return uv, info, runtime if own is None else float(own)


def _run_pair(mesh: Mesh, spec: MethodSpec, ctx: MethodContext, overlap_resolution: int) -> dict:
    """Run one method on one mesh and score it; runs in the child process."""
    uv, info, runtime = _timed_call(mesh, spec, ctx)
    rss, worker_rss = peak_rss_mb()  # before scoring, which is not the method's
    uv = np.asarray(uv, dtype=np.float64)
    if uv.shape != (mesh.n_faces, 3, 2):
        raise MethodFailure(f"returned UVs of shape {uv.shape}, expected ({mesh.n_faces}, 3, 2)")
    t = time.perf_counter()
    sc = evaluate(mesh.V, mesh.F, uv, overlap_resolution=overlap_resolution).scores
    score_s = time.perf_counter() - t
    return {"runtime_s": runtime if spec.method.timed else None, "score_s": score_s,
            "peak_rss_mb": rss if spec.method.timed else None,
            "worker_peak_rss_mb": worker_rss if spec.method.timed else None,
            "scores": {k: getattr(sc, k) for k in SCORE_FIELDS}, "info": _jsonable(info)}


def _time_pair(mesh: Mesh, spec: MethodSpec, ctx: MethodContext) -> float:
    """Run one method on one mesh again, for its runtime alone; runs in the child process."""
    return _timed_call(mesh, spec, ctx)[2]


def _repeat_runtime(row: dict, mesh: Mesh, spec: MethodSpec, ctx: MethodContext, run: int, of: int) -> None:
    """Time ``row``'s method on ``mesh`` once more (run ``run`` of ``of``), in place: the runtimes
    so far in ``runtimes_s``, their median in ``runtime_s``; a run that fails makes the row
    that failure (a method that crashes one time in three is not reliable)."""
    if row["status"] != "ok" or row.get("runtime_s") is None:
        return
    o = run_isolated(_time_pair, mesh, spec, ctx, timeout=ctx.limit_s)
    if o.status != "ok":
        failed = _row(MeshEntry(row["mesh"], row["path"], Path(row["path"])), row["method"], o, mesh)
        row.update(status=failed["status"], error=f"run {run} of {of}: {failed['error']}",
                   runtime_s=None, runtime_runs=None, runtimes_s=None)
        return
    row["runtimes_s"] = list(row.get("runtimes_s") or [row["runtime_s"]]) + [float(o.value)]
    row["runtime_runs"] = len(row["runtimes_s"])
    row["runtime_s"] = statistics.median(row["runtimes_s"])


def _load(path: str) -> Mesh:
    try:
        return load_mesh(path)
    except SeamcraftError as err:
        raise MethodFailure(err.problem) from None


def _first_line(text: str | None) -> str:
    line = (text or "").strip().splitlines()[0] if (text or "").strip() else ""
    return line[len("MethodFailure: "):] if line.startswith("MethodFailure: ") else line


def _row(entry: MeshEntry, spec_name: str, o: Outcome, mesh: Mesh | None) -> dict:
    row = {"mesh": entry.name, "path": entry.key, "method": spec_name, "status": o.status,
           "error": None if o.status == "ok" else _first_line(o.error) or o.status,
           "faces": None if mesh is None else mesh.n_faces, "vertices": None if mesh is None else mesh.n_vertices,
           "runtime_s": None, "score_s": None, **{k: None for k in SCORE_FIELDS + MEMORY_FIELDS}, "info": {},
           "recorded_at": _now()}
    if o.status == "crashed" and o.exitcode is not None and o.exitcode < 0:
        try:
            prefix = "load: " if (o.error or "").startswith("load: ") else ""
            row["error"] = f"{prefix}child killed by {signal.Signals(-o.exitcode).name}"
        except ValueError:
            pass
    if o.status == "ok":
        v = o.value
        row.update(runtime_s=v["runtime_s"], runtime_runs=None if v["runtime_s"] is None else 1,
                   score_s=v["score_s"], info=v["info"], **{k: v.get(k) for k in MEMORY_FIELDS})
        row.update(_jsonable(v["scores"]))
    elif o.status == "error" and o.error and not o.error.startswith("MethodFailure: "):
        row["error_detail"] = o.error
    return row


# ----------------------------------------------------------------------------------------------
# the bench
# ----------------------------------------------------------------------------------------------


@dataclass
class MeshEntry:
    name: str  # shown in the report: path relative to the folder given, or the file's name
    key: str  # resolved path: what partial.jsonl is keyed on
    path: Path


def find_bench_meshes(inputs) -> list[MeshEntry]:
    """Mesh files named by ``inputs`` (files, or folders searched recursively). Raises MeshError."""
    if not inputs:
        raise MeshError(None, "no meshes given")
    out, seen = [], set()
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            pairs = [(str(q.relative_to(p)), q) for q in meshes_in_folder(p)]
        elif p.is_file():
            if p.suffix.lower() not in MESH_EXTENSIONS:
                raise MeshError(p, f"unsupported mesh format '{p.suffix or p.name}' (supported: {', '.join(MESH_EXTENSIONS)})")
            pairs = [(p.name, p)]
        else:
            raise MeshError(p, "no such file or folder")
        for name, q in pairs:
            key = str(q.resolve())
            if key not in seen:
                seen.add(key)
                out.append(MeshEntry(name, key, q))
    names = [e.name for e in out]
    if len(set(names)) != len(names):  # same relative name under two inputs: show full paths
        for e in out:
            e.name = str(e.path)
    return out


@dataclass
class BenchConfig:
    methods: list[MethodSpec]
    reference: str
    limit_s: float = 120.0
    workers: int = 1
    max_faces: int | None = None
    min_faces: int | None = None
    # each timed method run this many times per mesh (each run a fresh process, the methods
    # taken in turn): runtime_s is the median, the scores are the first run's
    repeat: int = 1
    seed: int = 0
    blender_python: str | None = None
    partuv_python: str | None = None
    overlap_resolution: int = 1024
    retry_failed: bool = False
    arguments: dict = field(default_factory=dict)  # recorded in the metadata as given


class Reporter:
    """Progress hooks; the CLI's draws a bar. The default does nothing."""

    def start(self, total: int, done: int) -> None: ...

    def advance(self, row: dict | None, n: int = 1) -> None: ...


@dataclass
class BenchResult:
    rows: list[dict]
    summary: dict
    metadata: dict
    files: list[Path]
    ran: int  # pairs computed in this run
    resumed: int  # pairs taken from partial.jsonl
    skipped_meshes: list[str]  # over --max-faces or under --min-faces
    report_md: str


def _warm_imports(methods: list[MethodSpec]) -> None:
    """Import in the parent what every child would otherwise import again (trimesh for loading,
    each method's modules), so children start warm. A module that fails to import here fails
    in each child instead, where it is recorded as that method's error."""
    try:
        import trimesh  # noqa: F401  (load_mesh imports it lazily)
    except ImportError:
        pass
    for m in methods:
        if m.method.prepare is not None:
            try:
                m.method.prepare()
            except Exception:
                pass


def resolve_reference(methods: list[MethodSpec], reference: str | None) -> str:
    names = [m.name for m in methods]
    if reference is None:
        return "xatlas" if "xatlas" in names else names[0]
    if reference not in names:
        raise BenchUsageError(f"--reference {reference} is not among --methods ({', '.join(names)})")
    return reference


def read_partial(path: Path) -> dict:
    """(mesh key, method) -> row from partial.jsonl; a torn last line is ignored."""
    done: dict = {}
    if not path.exists():
        return done
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            try:
                row = json.loads(line)
                done[(row["path"], row["method"])] = row
            except (ValueError, KeyError, TypeError):
                continue
    return done


def run_bench(inputs, report_dir, config: BenchConfig, reporter: Reporter | None = None) -> BenchResult:
    """Run every method on every mesh (resuming from REPORT_DIR/partial.jsonl) and write the report."""
    reporter = reporter or Reporter()
    entries = find_bench_meshes(inputs)
    report_dir = Path(report_dir)
    if report_dir.exists() and not report_dir.is_dir():
        raise SeamcraftError(report_dir, "is a file, not a folder (-o takes a report folder)")
    ensure_writable(report_dir / PARTIAL)
    started = _now()
    partial_path = report_dir / PARTIAL
    done = read_partial(partial_path)
    if config.retry_failed:
        done = {k: r for k, r in done.items() if r.get("status") == "ok"}
    names = [m.name for m in config.methods]
    ctx = MethodContext(seed=config.seed, limit_s=config.limit_s, blender_python=config.blender_python,
                        partuv_python=config.partuv_python)
    if config.workers > 1:  # meshes benched at once share the CPUs a mesh's parts would spread over
        from .isolate import cpu_count
        from .prediction import PredictOptions

        ctx.options["geometric"] = PredictOptions(workers=max(1, cpu_count() // config.workers))
    skipped: list[str] = []  # over --max-faces
    under: list[str] = []  # under --min-faces
    total = len(entries) * len(names)
    already = sum((e.key, n) in done for e in entries for n in names)
    _warm_imports(config.methods)
    commit = _git_commit()
    reporter.start(total - already, already)
    ran = 0
    computed: set = set()

    with open(partial_path, "a+", encoding="utf-8") as log:
        log.seek(0, os.SEEK_END)
        if log.tell() > 0:  # a torn last line (a killed run) must not swallow the next record
            log.seek(log.tell() - 1)
            if log.read(1) != "\n":
                log.write("\n")

        def record(row):
            nonlocal ran
            row["seamcraft_commit"] = commit
            done[(row["path"], row["method"])] = row
            computed.add((row["path"], row["method"]))
            log.write(json.dumps(row, allow_nan=False) + "\n")
            log.flush()
            ran += 1
            reporter.advance(row)

        def tasks():
            for e in entries:
                todo = [m for m in config.methods if (e.key, m.name) not in done]
                if not todo:
                    continue
                o = run_isolated(_load, str(e.path), timeout=config.limit_s)
                mesh = o.value if o.status == "ok" else None
                if mesh is not None and (why := _left_out(mesh.n_faces, config)):
                    (skipped if why == "over" else under).append(e.name)
                    reporter.advance(None, len(todo))
                    continue
                if mesh is None:  # unreadable, or the loader crashed or stalled: every method fails
                    lo = Outcome(o.status, error=f"load: {_first_line(o.error) or o.status}", exitcode=o.exitcode)
                    for m in todo:
                        record(_row(e, m.name, lo, None))
                    continue
                yield e, todo, mesh

        def one(e, m, mesh, repeat=1):
            o = run_isolated(_run_pair, mesh, m, ctx, config.overlap_resolution, timeout=config.limit_s)
            row = _row(e, m.name, o, mesh)
            for run in range(2, repeat + 1):
                _repeat_runtime(row, mesh, m, ctx, run, repeat)
            return row

        if config.workers <= 1:
            for e, todo, mesh in tasks():
                if config.repeat <= 1:
                    for m in todo:
                        record(one(e, m, mesh))
                    continue
                # the methods taken in turn, run after run: a machine that slows down for a
                # while slows every method alike, and the ratios between them hold
                mine = [one(e, m, mesh) for m in todo]
                for run in range(2, config.repeat + 1):
                    for m, row in zip(todo, mine):
                        _repeat_runtime(row, mesh, m, ctx, run, config.repeat)
                for row in mine:
                    record(row)
        else:
            with ThreadPoolExecutor(max_workers=config.workers) as pool:
                pending = set()
                for e, m, mesh in ((e, m, mesh) for e, todo, mesh in tasks() for m in todo):
                    while len(pending) >= config.workers:
                        finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                        for f in finished:
                            record(f.result())
                    pending.add(pool.submit(one, e, m, mesh, config.repeat))
                for f in pending:
                    record(f.result())

    # meshes already complete in partial.jsonl are filtered by --max-faces / --min-faces from
    # their rows (a row that failed to load has no faces: it is kept)
    rows = []
    for e in entries:
        mrows = [done[(e.key, n)] for n in names if (e.key, n) in done]
        faces = max((r.get("faces") or 0 for r in mrows), default=0)
        if faces and (why := _left_out(faces, config)):
            bucket = skipped if why == "over" else under
            if e.name not in bucket:
                bucket.append(e.name)
            continue
        if e.name in skipped or e.name in under:
            continue
        rows.extend(mrows)
    metadata = run_metadata(config, started)
    stamps = sorted(r["recorded_at"] for r in rows if r.get("recorded_at"))
    metadata["rows_recorded"] = {"first": stamps[0] if stamps else None, "last": stamps[-1] if stamps else None,
                                 "this_run": sum(1 for r in rows if (r["path"], r["method"]) in computed)}
    summary = summarize(rows, names, config.reference)
    summary["skipped_over_max_faces"] = len(skipped)
    summary["skipped_under_min_faces"] = len(under)
    png, plot_note = scatter_png(rows, names)
    times_png, times_note = runtime_png(rows, names)
    md = report_markdown(summary, metadata, rows, names, config, plot_note + ("\n- " + times_note if times_png else ""),
                         skipped, under)
    files = [(report_dir / "results.csv", results_csv(rows).encode("utf-8")),
             (report_dir / "results.json", (json.dumps({"metadata": metadata, "summary": summary, "rows": rows},
                                                       indent=1, allow_nan=False) + "\n").encode("utf-8")),
             (report_dir / "report.md", md.encode("utf-8"))]
    plots = {"scatter.png": png, "runtime.png": times_png}
    files += [(report_dir / name, data) for name, data in plots.items() if data is not None]
    atomic_write_all(files)
    for name, data in plots.items():
        if data is None:
            try:
                (report_dir / name).unlink()  # a stale plot would not match the report
            except FileNotFoundError:
                pass
    return BenchResult(rows=rows, summary=summary, metadata=metadata, files=[p for p, _ in files], ran=ran,
                       resumed=sum(1 for r in rows if (r["path"], r["method"]) not in computed),
                       skipped_meshes=skipped + under, report_md=md)


def _left_out(faces: int, config: BenchConfig) -> str | None:
    """Why a mesh of ``faces`` faces is left out: "over" --max-faces, "under" --min-faces, or
    None (it is benched)."""
    if config.max_faces and faces > config.max_faces:
        return "over"
    if config.min_faces and faces < config.min_faces:
        return "under"
    return None


# ----------------------------------------------------------------------------------------------
# summaries and report files
# ----------------------------------------------------------------------------------------------


def _finite(xs):
    return [float(x) for x in xs if x is not None and isinstance(x, (int, float)) and math.isfinite(x)]


def _med(xs):
    xs = _finite(xs)
    return statistics.median(xs) if xs else None


def _mean(xs):
    xs = _finite(xs)
    return statistics.fmean(xs) if xs else None


def _share(rows: list[dict], value, test) -> float | None:
    """Share of ``rows`` whose ``value(row)`` passes ``test``, over the rows that have a finite
    value (None when none has)."""
    vals = _finite([value(r) for r in rows])
    return sum(1 for v in vals if test(v)) / len(vals) if vals else None


def _stats(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["status"] == "ok"]
    return {
        "meshes": len(rows), "ok": len(ok), "failures": len(rows) - len(ok),
        "failures_by_status": {s: sum(r["status"] == s for r in rows) for s in ("error", "crashed", "timeout")
                               if any(r["status"] == s for r in rows)},
        "median_distortion": _med(r["distortion"] for r in ok), "mean_distortion": _mean(r["distortion"] for r in ok),
        "median_islands": _med(r["islands"] for r in ok), "mean_islands": _mean(r["islands"] for r in ok),
        "median_runtime_s": _med(r["runtime_s"] for r in ok), "mean_runtime_s": _mean(r["runtime_s"] for r in ok),
        "median_symmetric_dirichlet": _med(r["symmetric_dirichlet"] for r in ok),
        # texel stretch (rows from before it was scored have none, and count in no share)
        "median_texel_off_2x": _med(r.get("texel_off_2x") for r in ok),
        "meshes_off_2x_over_5pct": _share(ok, lambda r: r.get("texel_off_2x"), lambda v: v > 0.05),
        "meshes_off_2x_over_20pct": _share(ok, lambda r: r.get("texel_off_2x"), lambda v: v > 0.20),
        "median_area_distortion_worst": _med(r.get("area_distortion_worst") for r in ok),
        "meshes_area_distortion_worst_within_1_25": _share(ok, lambda r: r.get("area_distortion_worst"),
                                                            lambda v: v <= 1.25),
        "median_area_distortion_mean": _med(r.get("area_distortion_mean") for r in ok),
        # rows from before memory was recorded have none
        "median_peak_rss_mb": _med(r.get("peak_rss_mb") for r in ok),
        "max_peak_rss_mb": max(_finite([r.get("peak_rss_mb") for r in ok]), default=None),
        "max_worker_peak_rss_mb": max(_finite([r.get("worker_peak_rss_mb") for r in ok]), default=None),
        "mean_flipped_fraction": _mean(r["flipped_fraction"] for r in ok),
        "mean_overlap_fraction": _mean(r["overlap_fraction"] for r in ok),
        "meshes_with_overlap": sum(1 for r in ok if (r["overlap_fraction"] or 0) > 0),
        # rows from before the packing fill was scored have none
        "median_packing_fill": _med(r.get("packing_fill") for r in ok),
        "meshes_with_flips": sum(1 for r in ok if (r["flipped_fraction"] or 0) > 0),
        "meshes_without_distortion": sum(1 for r in ok if not _finite([r["distortion"]])),
    }


def _ratio(a, b):
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or b <= 0:
        return None
    return a / b


def _ratios(by: dict, method: str, reference: str, min_faces: int = 0) -> dict:
    d, i, t = [], [], []
    n = 0
    for _mesh, rows in by.items():
        a, b = rows.get(method), rows.get(reference)
        if not a or not b or a["status"] != "ok" or b["status"] != "ok" or (a["faces"] or 0) <= min_faces:
            continue
        n += 1
        d.append(_ratio(a["distortion"], b["distortion"]))
        i.append(_ratio(a["islands"], b["islands"]))
        t.append(_ratio(a["runtime_s"], b["runtime_s"]))
    return {"meshes": n, "median_distortion_ratio": _med(d), "median_islands_ratio": _med(i),
            "median_time_ratio": _med(t)}


def summarize(rows: list[dict], methods: list[str], reference: str) -> dict:
    """Per-method Table 1 figures, the same on the meshes every method did, and per-mesh ratios
    to the reference method (all meshes, and meshes over BIG_FACES faces)."""
    by: dict = {}
    for r in rows:
        by.setdefault(r["path"], {})[r["method"]] = r
    common = [k for k, rs in by.items() if all(rs.get(m, {}).get("status") == "ok" for m in methods)]
    out = {"reference": reference, "meshes": len(by), "big_faces": BIG_FACES,
           "meshes_over_big_faces": sum(1 for rs in by.values() if max((r["faces"] or 0) for r in rs.values()) > BIG_FACES),
           "methods": {}, "common": {"meshes": len(common), "methods": {}}, "ratios": {}}
    for m in methods:
        mine = [r for r in rows if r["method"] == m]
        out["methods"][m] = _stats(mine)
        out["common"]["methods"][m] = _stats([by[k][m] for k in common])
        if m != reference:
            out["ratios"][m] = {"all": _ratios(by, m, reference), f"over_{BIG_FACES}_faces": _ratios(by, m, reference, BIG_FACES)}
    return out


def results_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(CSV_COLUMNS), extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in CSV_COLUMNS})
    return buf.getvalue()


def _f(x, spec=".4g"):
    return "n/a" if x is None else format(x, spec)


def report_markdown(summary, metadata, rows, methods, config: BenchConfig, plot_note, skipped, under=()) -> str:
    ref = summary["reference"]
    L = [f"# seamcraft bench: {summary['meshes']} meshes x {len(methods)} methods", ""]
    L += [f"seamcraft {metadata['seamcraft']} ({metadata.get('seamcraft_commit') or 'no git'}), "
          f"python {metadata['python']}, numpy {metadata['numpy']}, xatlas {metadata['xatlas'] or 'n/a'}, "
          f"meshoptimizer {metadata.get('meshoptimizer') or 'n/a (MeshLab decimates alone)'}; "
          f"{metadata['machine']}, {metadata['cpu_count']} cpus; {metadata['date']}; "
          f"limit {config.limit_s:g} s per method and mesh, seed {config.seed}, workers {config.workers}.", ""]
    rec = metadata.get("rows_recorded") or {}
    if rec.get("this_run", len(rows)) < len(rows):
        L += [f"Resumed: {len(rows) - rec['this_run']} of {len(rows)} results come from earlier runs into this folder "
              f"(results recorded {rec['first']} to {rec['last']}; each row's `recorded_at` says when).", ""]
    if skipped:
        L += [f"{len(skipped)} meshes over --max-faces {config.max_faces} left out.", ""]
    if under:
        L += [f"{len(under)} meshes under --min-faces {config.min_faces} left out.", ""]
    runs = sorted({r["runtime_runs"] for r in rows if r.get("runtime_runs")})
    if runs and runs != [1]:
        L += [f"Runtimes are medians of {'/'.join(map(str, runs))} runs per mesh and method (--repeat), each run a "
              "fresh process, the methods taken in turn; the scores are the first run's.", ""]

    def table1(stats: dict, title: str):
        L.extend([title, "",
                  "| method | meshes ok | failures | median distortion | mean distortion | median fragments | "
                  "mean fragments | median runtime s | mean runtime s |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|"])
        for m in methods:
            s = stats[m]
            L.append(f"| {m} | {s['ok']} | {s['failures']} | {_f(s['median_distortion'])} | {_f(s['mean_distortion'])} | "
                     f"{_f(s['median_islands'], '.4g')} | {_f(s['mean_islands'], '.4g')} | "
                     f"{_f(s['median_runtime_s'], '.3g')} | {_f(s['mean_runtime_s'], '.3g')} |")
        L.append("")

    table1(summary["methods"], "## Table 1: each method over the meshes it succeeded on")
    table1(summary["common"]["methods"], f"## Table 1 on the {summary['common']['meshes']} meshes every method succeeded on")
    if summary["ratios"]:
        L += [f"## Per-mesh ratios to {ref} (median over meshes where both succeeded)", "",
              "| method | meshes | distortion ratio | fragments ratio | time ratio | "
              f"meshes > {BIG_FACES // 1000}k faces | distortion ratio | fragments ratio | time ratio |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for m, r in summary["ratios"].items():
            a, b = r["all"], r[f"over_{BIG_FACES}_faces"]
            L.append(f"| {m} | {a['meshes']} | {_f(a['median_distortion_ratio'], '.3g')} | {_f(a['median_islands_ratio'], '.3g')} | "
                     f"{_f(a['median_time_ratio'], '.3g')} | {b['meshes']} | {_f(b['median_distortion_ratio'], '.3g')} | "
                     f"{_f(b['median_islands_ratio'], '.3g')} | {_f(b['median_time_ratio'], '.3g')} |")
        L += ["", f"A ratio below 1 means less than {ref}. Ratios skip meshes where {ref}'s value is 0.", ""]
    L += ["## Texel stretch", "",
          "Within each island, how far each face's texel density strays from the island's (docs/metrics.md): "
          "`off 2x` is the share of surface off by more than 2x either way; area distortion is PartUV's "
          "per-island mean of max(r, 1/r), clipped at 10.", "",
          "| method | median off 2x | meshes > 5% off 2x | meshes > 20% off 2x | median worst-island area distortion | "
          "meshes with worst island <= 1.25 | median mean area distortion | median symmetric Dirichlet |",
          "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for m in methods:
        s = summary["methods"][m]
        L.append(f"| {m} | {_f(s['median_texel_off_2x'], '.2%')} | {_f(s['meshes_off_2x_over_5pct'], '.1%')} | "
                 f"{_f(s['meshes_off_2x_over_20pct'], '.1%')} | {_f(s['median_area_distortion_worst'], '.3f')} | "
                 f"{_f(s['meshes_area_distortion_worst_within_1_25'], '.1%')} | "
                 f"{_f(s['median_area_distortion_mean'], '.3f')} | {_f(s['median_symmetric_dirichlet'])} |")
    L.append("")
    L += ["## Other scores", "",
          "| method | median symmetric Dirichlet | mean flipped fraction | meshes with flips | mean overlap fraction | "
          "meshes with overlap | median packing fill | meshes with no measurable distortion |",
          "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for m in methods:
        s = summary["methods"][m]
        L.append(f"| {m} | {_f(s['median_symmetric_dirichlet'])} | {_f(s['mean_flipped_fraction'], '.3%')} | "
                 f"{s['meshes_with_flips']} | {_f(s['mean_overlap_fraction'], '.3%')} | "
                 f"{s['meshes_with_overlap']} | {_f(s['median_packing_fill'], '.2f')} | {s['meshes_without_distortion']} |")
    L.append("")
    measured = [m for m in methods if summary["methods"][m]["median_peak_rss_mb"] is not None]
    if measured:
        L += ["## Memory", "",
              "| method | median peak MB | largest peak MB | largest worker peak MB |", "|---|---:|---:|---:|"]
        for m in measured:
            s = summary["methods"][m]
            L.append(f"| {m} | {_f(s['median_peak_rss_mb'], '.0f')} | {_f(s['max_peak_rss_mb'], '.0f')} | "
                     f"{_f(s['max_worker_peak_rss_mb'], '.0f')} |")
        L += ["", "Peak resident memory of the process that ran the method (forked from the bench: the interpreter "
              "and its libraries count), and of the largest process it started, if any (predict's workers run "
              "side by side: peaks, not a sum).", ""]
    fails = [r for r in rows if r["status"] != "ok"]
    if fails:
        L += ["## Failures", "", "| method | error | crashed | timeout |", "|---|---:|---:|---:|"]
        for m in methods:
            fb = summary["methods"][m]["failures_by_status"]
            L.append(f"| {m} | {fb.get('error', 0)} | {fb.get('crashed', 0)} | {fb.get('timeout', 0)} |")
        L += ["", "<details><summary>each failure</summary>", ""]
        L += [f"- {r['mesh']} / {r['method']}: {r['status']}: {r['error']}" for r in fails]
        L += ["", "</details>", ""]
    L += ["## Notes", "",
          "- Distortion: area-weighted mean of |s1^2 - s2^2| per face after scaling each island to its 3D area; "
          "fragments: UV islands (docs/metrics.md). Every method is scored by `seamcrafter.metrics.evaluate` on the "
          "same welded mesh.",
          "- Runtime: seconds of the method alone (not loading, not scoring); the artist's UVs have none.",
          "- xatlas: default chart and pack options; its UVs are read back in texel units (the atlas is rarely "
          "square, and `parametrize` normalises u and v separately).",
          f"- {plot_note}", ""]
    return "\n".join(L)


def _pyplot():
    """matplotlib.pyplot on the Agg backend, or None when matplotlib isn't installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    return plt


def _png(fig, ax, plt) -> bytes:
    """A report plot finished (light grid, tight layout) as PNG bytes; the figure is closed."""
    ax.grid(True, which="both", alpha=0.2)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def scatter_png(rows: list[dict], methods: list[str]):
    """(PNG bytes or None, a sentence for the report)."""
    plt = _pyplot()
    if plt is None:
        return None, "scatter.png not drawn: matplotlib is not installed (pip install matplotlib)."
    floor = 1e-4
    fig, ax = plt.subplots(figsize=(7, 5), dpi=120)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    drawn = False
    for k, m in enumerate(methods):
        ok = [r for r in rows if r["method"] == m and r["status"] == "ok" and r["distortion"] is not None
              and math.isfinite(r["distortion"]) and r["islands"]]
        if not ok:
            continue
        drawn = True
        c = colours[k % len(colours)]
        x = [max(r["distortion"], floor) for r in ok]
        y = [r["islands"] for r in ok]
        ax.scatter(x, y, s=10, alpha=0.45, color=c, label=f"{m} ({len(ok)})", edgecolors="none")
        # the star is Table 1's medians (over every mesh the method succeeded on)
        st = _stats([r for r in rows if r["method"] == m])
        ax.scatter([max(st["median_distortion"], floor)], [st["median_islands"]], s=160, marker="*", color=c,
                   edgecolors="black", linewidths=1.0, zorder=5)
    if drawn:
        from matplotlib.ticker import ScalarFormatter

        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.legend(loc="best", fontsize=8)
    ax.set_xlabel(f"distortion (|s1^2 - s2^2|, area-weighted; below {floor:g} drawn at {floor:g})")
    ax.set_ylabel("UV islands (fragments)")
    ax.set_title("per mesh; star = the method's medians")
    return _png(fig, ax, plt), "scatter.png: distortion vs islands per mesh, log axes, stars at each method's medians."


def runtime_png(rows: list[dict], methods: list[str]):
    """(PNG bytes or None, a sentence for the report): each method's runtime against the mesh's
    faces, log axes -- where the time goes as meshes grow, against the reference's."""
    plt = _pyplot()
    if plt is None:
        return None, ""
    fig, ax = plt.subplots(figsize=(7, 5), dpi=120)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    drawn = False
    for k, m in enumerate(methods):
        ok = [r for r in rows if r["method"] == m and r["status"] == "ok" and r.get("runtime_s") and r.get("faces")]
        if not ok:
            continue
        drawn = True
        ax.scatter([r["faces"] for r in ok], [r["runtime_s"] for r in ok], s=10, alpha=0.5,
                   color=colours[k % len(colours)], label=f"{m} ({len(ok)})", edgecolors="none")
    if not drawn:
        plt.close(fig)
        return None, ""
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.axvline(BIG_FACES, color="grey", lw=0.8, ls="--")
    ax.legend(loc="best", fontsize=8)
    ax.set_xlabel(f"faces (dashed: {BIG_FACES:,}, where the report's big-mesh ratios start)")
    ax.set_ylabel("runtime s (the method alone)")
    ax.set_title("runtime per mesh")
    return _png(fig, ax, plt), "runtime.png: each method's runtime against the mesh's faces, log axes."


def run_metadata(config: BenchConfig, started: str) -> dict:
    from .decimate import meshopt_version

    def version(dist):
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            return None

    return {
        "seamcraft": __version__, "seamcraft_commit": _git_commit(),
        "python": platform.python_version(), "numpy": np.__version__, "xatlas": version("xatlas"),
        "trimesh": version("trimesh"), "libigl": version("libigl"), "torch": version("torch"),
        "pymeshlab": version("pymeshlab"), "meshoptimizer": meshopt_version(),  # None: not usable, MeshLab alone
        "matplotlib": version("matplotlib"),
        "machine": f"{platform.machine()} {platform.system()} {platform.release()}",
        "processor": platform.processor() or None, "cpu_count": os.cpu_count(),
        "date": started, "finished": _now(), "seed": config.seed,
        "methods": [m.name for m in config.methods], "reference": config.reference,
        "limit_s": config.limit_s, "workers": config.workers, "max_faces": config.max_faces,
        "min_faces": config.min_faces, "repeat": config.repeat, "blender_python": config.blender_python,
        "partuv_python": config.partuv_python, "arguments": config.arguments,
    }


def _git_commit():
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=5)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return head.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="microseconds")


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist()) if x.size <= 64 else f"array{tuple(x.shape)}"
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if x is None or isinstance(x, (str, int, bool)):
        return x
    return str(x)
