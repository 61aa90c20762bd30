"""seamcraft for Blender: "Predict Seams" on the active mesh object.

The add-on writes the object's mesh (its own data, without modifiers, in object space) to a
temporary OBJ, runs the installed ``seamcraft predict`` on it (a subprocess: Blender's Python
needs neither torch nor the rest of seamcraft), then marks the predicted seams on the object's
edges (``edge.use_seam``), writes the unwrapped UVs to a new UV map (the old ones are kept) and
reports islands and distortion in the status bar.

Where to find it: View3D > Sidebar (N) > seamcraft, or F3 "Predict Seams". The path of the
``seamcraft`` command is set in the add-on's preferences (default: ``seamcraft`` on PATH, or the
SEAMCRAFT environment variable).

How the mesh maps across: the OBJ holds Blender's vertices in order and its loop triangles
(Blender's own triangulation of each polygon) in order; seamcraft welds vertices at one position
into one, in order of first appearance, and drops triangles whose corners weld together -- this
add-on does the same to map the seams and UVs back. A seam seamcraft cuts through a polygon (along
one of its triangulation's diagonals) has no Blender edge to mark: it is moved onto the polygon's
edges (the shorter way round) and the mesh unwrapped again along the moved seams (``seamcraft
unwrap --merge``: islands the moved seams cut off are glued back where flat), so the UV map
splits exactly where the marked seams are. A polygon the unwrap still
splits inside (a cut of its own) is counted and reported. Works with Blender 4.2 LTS and 5.x.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import time

bl_info = {  # legacy add-on metadata (Blender 4.2+ also reads blender_manifest.toml)
    "name": "seamcraft: Predict Seams",
    "author": "seamcraft developers",
    "version": (0, 1, 0),
    "blender": (4, 2, 0),
    "location": "View3D > Sidebar > seamcraft",
    "description": "Artist-quality UV seams and an unwrapped UV map from the seamcraft command",
    "category": "UV",
}

try:  # the add-on inside Blender; the mapping helpers below also import without it (tests)
    import bpy
    from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty
except ImportError:  # pragma: no cover - outside Blender
    bpy = None


# ---------------------------------------------------------------------------------------------
# the mesh <-> seamcraft mapping (plain Python + numpy, no bpy)
# ---------------------------------------------------------------------------------------------


def weld_map(positions):
    """(n,) for each vertex the index of its position among the distinct positions, numbered
    in order of first appearance -- seamcraft's weld (seamcrafter.mesh.weld) of the OBJ's
    vertices. positions (n, 3) float."""
    import numpy as np

    pos = np.asarray(positions, dtype=np.float64) + 0.0  # -0.0 and 0.0 weld
    _, first, inverse = np.unique(pos, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return rank[inverse.reshape(-1)]


def kept_triangles(tri_vertices, welded):
    """(t,) bool: the triangles (t, 3) of Blender vertex indices seamcraft keeps -- those whose
    three corners are three welded vertices."""
    import numpy as np

    w = np.asarray(welded)[np.asarray(tri_vertices, dtype=np.int64)]
    return (w[:, 0] != w[:, 1]) & (w[:, 1] != w[:, 2]) & (w[:, 2] != w[:, 0])


def obj_text(positions, triangles) -> str:
    """An OBJ of vertices (n, 3) and triangles (t, 3) (0-based), coordinates written exactly
    (repr of each float: seamcraft reads back the very values)."""
    lines = ["# written by the seamcraft Blender add-on"]
    lines += ["v %r %r %r" % (float(x), float(y), float(z)) for x, y, z in positions]
    lines += ["f %d %d %d" % (a + 1, b + 1, c + 1) for a, b, c in triangles]
    return "\n".join(lines) + "\n"


def read_obj_corner_uvs(path):
    """Per-corner UVs (f, 3, 2) of a triangle OBJ with ``f v/vt`` faces, as seamcraft writes."""
    import numpy as np

    vts, faces = [], []
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("vt "):
                parts = line.split()
                vts.append((float(parts[1]), float(parts[2])))
            elif line.startswith("f "):
                corners = line.split()[1:]
                if len(corners) != 3:
                    raise ValueError(f"{path}: a face with {len(corners)} corners, not a triangle")
                faces.append([int(c.split("/")[1]) - 1 for c in corners])
    vt = np.asarray(vts, dtype=np.float64).reshape(-1, 2)
    return vt[np.asarray(faces, dtype=np.int64).reshape(-1, 3)]


def seam_edge_flags(edge_vertices, welded, seam_pairs):
    """(e,) bool: which Blender edges (e, 2) are seams, given the seams file's welded vertex
    pairs (k, 2)."""
    import numpy as np

    w = np.sort(np.asarray(welded)[np.asarray(edge_vertices, dtype=np.int64).reshape(-1, 2)], axis=1)
    pairs = np.sort(np.asarray(seam_pairs, dtype=np.int64).reshape(-1, 2), axis=1)
    n = int(max(w.max(initial=0), pairs.max(initial=0))) + 1
    return np.isin(w[:, 0] * n + w[:, 1], pairs[:, 0] * n + pairs[:, 1])


def loop_uvs(n_loops, tri_loops, kept, corner_uv):
    """(n_loops, 2) UVs for Blender's loops from seamcraft's per-corner UVs (kept triangles
    only, in order), and how many polygons' loops got two different UVs (a seam inside a
    polygon). tri_loops (t, 3) loop indices of each loop triangle, kept (t,) bool, corner_uv
    (kept.sum(), 3, 2). A loop of no kept triangle gets (0, 0)."""
    import numpy as np

    tri_loops = np.asarray(tri_loops, dtype=np.int64).reshape(-1, 3)[np.asarray(kept, dtype=bool)]
    out = np.zeros((n_loops, 2))
    flat_loops, flat_uv = tri_loops.reshape(-1), np.asarray(corner_uv, dtype=np.float64).reshape(-1, 2)
    out[flat_loops] = flat_uv
    torn = np.flatnonzero((np.abs(out[flat_loops] - flat_uv) > 1e-7).any(axis=1))
    return out, torn


def seams_onto_polygon_edges(seam_pairs, welded, polygons, positions):
    """Seams (k, 2) of welded vertex pairs with every pair that is not an edge of a polygon --
    a diagonal of Blender's triangulation, inside a polygon -- replaced by the polygon's
    boundary between its two ends, the shorter way round (3D length). polygons: lists of
    Blender vertex indices, in order; positions (n, 3) of Blender's vertices. Returns (seams
    (k', 2) sorted pairs, how many were moved)."""
    import numpy as np

    welded = np.asarray(welded)
    pos = np.asarray(positions, dtype=np.float64)
    edge_set, where = set(), {}
    for p, ring in enumerate(polygons):
        w = [int(welded[v]) for v in ring]
        n = len(w)
        for k in range(n):
            edge_set.add((min(w[k], w[(k + 1) % n]), max(w[k], w[(k + 1) % n])))
        for i in range(n):
            for j in range(i + 2, n):
                if not (i == 0 and j == n - 1):
                    where.setdefault((min(w[i], w[j]), max(w[i], w[j])), (p, i, j))
    out, moved = set(), 0
    for a, b in np.sort(np.asarray(seam_pairs, dtype=np.int64).reshape(-1, 2), axis=1).tolist():
        if (a, b) in edge_set or (a, b) not in where:
            out.add((a, b))
            continue
        p, i, j = where[(a, b)]
        ring = list(polygons[p])
        ways = [ring[i:j + 1], ring[j:] + ring[:i + 1]]  # i -> j one way round, j -> i the other
        path = min(ways, key=lambda r: float(np.linalg.norm(np.diff(pos[r], axis=0), axis=1).sum()))
        out.update((min(int(welded[x]), int(welded[y])), max(int(welded[x]), int(welded[y])))
                   for x, y in zip(path[:-1], path[1:]))
        moved += 1
    return np.array(sorted(out), dtype=np.int64).reshape(-1, 2), moved


# ---------------------------------------------------------------------------------------------
# running seamcraft
# ---------------------------------------------------------------------------------------------


def run_unwrap(exe: str, obj_path: str, seams_path: str, out_path: str, seams_out: str, timeout=None) -> dict:
    """``seamcraft unwrap OBJ --seams SEAMS -o OUT --seams-out SEAMS_OUT --merge --json``: its summary
    (raises RuntimeError with seamcraft's one-line error when it fails)."""
    cmd = [exe, "unwrap", obj_path, "--seams", seams_path, "-o", out_path, "--seams-out", seams_out, "--merge", "--json"]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except (FileNotFoundError, subprocess.TimeoutExpired) as exc:
        raise RuntimeError(f"can't run {exe} unwrap ({exc})") from None
    if done.returncode != 0:
        raise RuntimeError(f"seamcraft unwrap failed: {(done.stderr.strip().splitlines() or ['no output'])[-1]}")
    return json.loads(done.stdout)


def seamcraft_command(preferred: str = "") -> str:
    """The seamcraft executable: the preference, else $SEAMCRAFT, else ``seamcraft`` on PATH."""
    exe = preferred or os.environ.get("SEAMCRAFT") or shutil.which("seamcraft") or ""
    if not exe:
        raise RuntimeError("seamcraft not found: set its path in the add-on preferences (Edit > Preferences > "
                           "Add-ons > seamcraft) or on PATH")
    return exe


def run_predict(exe: str, obj_path: str, out_dir: str, target_distortion=None, max_islands=0,
                stack_copies=False, timeout=None) -> dict:
    """``seamcraft predict OBJ -o OUT --json --no-preview [...]``: its JSON record (raises
    RuntimeError with seamcraft's one-line error when it fails)."""
    cmd = [exe, "predict", obj_path, "-o", out_dir, "--json", "--no-preview"]
    if target_distortion:
        cmd += ["--target-distortion", repr(float(target_distortion))]
    if max_islands:
        cmd += ["--max-islands", str(int(max_islands))]
    if stack_copies:
        cmd += ["--stack-copies"]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except FileNotFoundError:
        raise RuntimeError(f"can't run {exe}: no such program (set seamcraft's path in the add-on preferences)") from None
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"seamcraft took longer than {timeout} s") from None
    lines = [x for x in done.stdout.splitlines() if x.startswith("{")]
    rec = json.loads(lines[-1]) if lines else None
    if done.returncode != 0 or rec is None or not rec.get("ok", True):
        err = (rec or {}).get("error") or (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"seamcraft failed: {err}")
    return rec


def predict_on_mesh(me, exe: str, target_distortion=None, max_islands=0, stack_copies=False, uv_name="seamcraft",
                    keep_dir: str = ""):
    """Predict seams for the Blender mesh datablock ``me`` (object mode): marks its seams, adds
    a UV map named ``uv_name`` (made active) and returns a summary dict (seamcraft's record
    plus marked_seams, unmarked_seams, torn_polygons, seconds). keep_dir: also copy seamcraft's
    files there (mesh.obj as sent, out/mesh.seams.json, out/mesh.obj unwrapped)."""
    import numpy as np

    t0 = time.perf_counter()
    me.calc_loop_triangles()
    n_v, n_l = len(me.vertices), len(me.loops)
    if not len(me.loop_triangles):
        raise RuntimeError("the mesh has no faces")
    pos = np.empty(n_v * 3)
    me.vertices.foreach_get("co", pos)
    pos = pos.reshape(-1, 3)
    tv = np.empty(len(me.loop_triangles) * 3, dtype=np.int64)
    me.loop_triangles.foreach_get("vertices", tv)
    tl = np.empty(len(me.loop_triangles) * 3, dtype=np.int64)
    me.loop_triangles.foreach_get("loops", tl)
    tp = np.empty(len(me.loop_triangles), dtype=np.int64)
    me.loop_triangles.foreach_get("polygon_index", tp)
    tv, tl = tv.reshape(-1, 3), tl.reshape(-1, 3)
    ev = np.empty(len(me.edges) * 2, dtype=np.int64)
    me.edges.foreach_get("vertices", ev)
    # the positions seamcraft will read: Blender's float32 coordinates, written exactly
    pos32 = pos.astype(np.float32).astype(np.float64)
    welded = weld_map(pos32)
    kept = kept_triangles(tv, welded)
    with tempfile.TemporaryDirectory(prefix="seamcraft-blender-") as tmp:
        src = os.path.join(tmp, "mesh.obj")
        with open(src, "w", encoding="utf-8") as fh:
            fh.write(obj_text(pos32, tv))
        out = os.path.join(tmp, "out")
        rec = run_predict(exe, src, out, target_distortion, max_islands, stack_copies)
        with open(rec["outputs"]["seams"], encoding="utf-8") as fh:
            seams = json.load(fh)
        corner_uv = read_obj_corner_uvs(rec["outputs"]["mesh"])
        # seams through a polygon (along its triangulation's diagonals) have no Blender edge:
        # moved onto the polygon's edges, and the mesh unwrapped again along them
        polygons = [list(p.vertices) for p in me.polygons]
        pairs = np.asarray(seams.get("edges", []), dtype=np.int64).reshape(-1, 2)
        on_edges, moved = seams_onto_polygon_edges(pairs, welded, polygons, pos32)
        if moved:
            seams = {**{k: v for k, v in seams.items() if k != "segments"}, "edges": on_edges.tolist(),
                     "source": f"{seams.get('source', 'seamcraft')}, onto polygon edges"}
            moved_path, final_path = os.path.join(out, "moved.seams.json"), os.path.join(out, "final.seams.json")
            with open(moved_path, "w", encoding="utf-8") as fh:
                json.dump(seams, fh)
            unwrapped = os.path.join(out, "mesh.polygons.obj")
            u = run_unwrap(exe, src, moved_path, unwrapped, final_path)
            with open(final_path, encoding="utf-8") as fh:
                seams = json.load(fh)
            corner_uv = read_obj_corner_uvs(unwrapped)
            sc = u["scores"]
            rec = {**rec, "islands": u["islands"], "seam_edges": len(seams.get("edges", [])),
                   **{k: sc.get(k) for k in ("distortion", "texel_off_2x", "symmetric_dirichlet")}}
        rec["seams_moved_onto_polygon_edges"] = moved
        if keep_dir:
            shutil.copytree(tmp, keep_dir, dirs_exist_ok=True)
    if len(corner_uv) != int(kept.sum()):
        raise RuntimeError(f"seamcraft returned {len(corner_uv)} faces for {int(kept.sum())}")
    pairs = np.asarray(seams.get("edges", []), dtype=np.int64).reshape(-1, 2)
    flags = seam_edge_flags(ev, welded, pairs)
    uv, torn_loops = loop_uvs(n_l, tl, kept, corner_uv)
    loop_poly = np.repeat(np.arange(len(me.polygons)), [p.loop_total for p in me.polygons])
    torn_polygons = int(len(np.unique(loop_poly[tl[kept].reshape(-1)[torn_loops]]))) if len(torn_loops) else 0
    me.edges.foreach_set("use_seam", flags.tolist())
    if len(me.uv_layers) >= 8:
        raise RuntimeError("the mesh has 8 UV maps already (Blender's limit): remove one first")
    layer = me.uv_layers.new(name=uv_name)
    layer.data.foreach_set("uv", uv.reshape(-1).tolist())
    me.uv_layers.active = layer
    me.update()
    marked = {tuple(sorted(x)) for x in np.sort(welded[ev.reshape(-1, 2)][flags], axis=1).tolist()}
    return {**rec, "uv_map": layer.name, "marked_seams": int(flags.sum()),
            "unmarked_seams": int(len({tuple(x) for x in np.sort(pairs, axis=1).tolist()} - marked)),
            "torn_polygons": torn_polygons, "seconds_blender": time.perf_counter() - t0}


# ---------------------------------------------------------------------------------------------
# Blender UI
# ---------------------------------------------------------------------------------------------

if bpy is not None:

    class SeamcraftPreferences(bpy.types.AddonPreferences):
        bl_idname = __package__ or __name__

        executable: StringProperty(name="seamcraft command", subtype="FILE_PATH", default="",
                                   description="Path of the seamcraft program (empty: $SEAMCRAFT or seamcraft on PATH)")

        def draw(self, context):
            self.layout.prop(self, "executable")

    def _preferred_executable(context) -> str:
        addon = context.preferences.addons.get(__package__ or __name__)
        return getattr(addon.preferences, "executable", "") if addon is not None and addon.preferences else ""

    class SEAMCRAFT_OT_predict_seams(bpy.types.Operator):
        """Predict UV seams for the active mesh with seamcraft: marks the seams and adds a UV map"""

        bl_idname = "object.seamcraft_predict_seams"
        bl_label = "Predict Seams"
        bl_options = {"REGISTER", "UNDO"}

        target_distortion: FloatProperty(name="Target distortion", default=0.0, min=0.0, soft_max=0.5,
                                         description="Cut each island until its distortion is below this (0: seamcraft's default)")
        max_islands: IntProperty(name="Max islands", default=0, min=0,
                                 description="Glue islands back, past the distortion slack, down to this many (0: no limit)")
        stack_copies: BoolProperty(name="Stack copies", default=False,
                                   description="Lay copied parts on their originals' islands, sharing texture")
        uv_name: StringProperty(name="UV map", default="seamcraft", description="Name of the new UV map")
        output_dir: StringProperty(name="Keep files in", default="", subtype="DIR_PATH",
                                   description="Also keep seamcraft's files here: the mesh sent, its seams file and the "
                                               "unwrapped OBJ (empty: don't)")

        @classmethod
        def poll(cls, context):
            ob = context.active_object
            return ob is not None and ob.type == "MESH"

        def execute(self, context):
            ob = context.active_object
            mode = ob.mode
            if mode != "OBJECT":
                bpy.ops.object.mode_set(mode="OBJECT")
            try:
                r = predict_on_mesh(ob.data, seamcraft_command(_preferred_executable(context)), self.target_distortion,
                                    self.max_islands, self.stack_copies, self.uv_name, bpy.path.abspath(self.output_dir))
            except Exception as exc:  # seamcraft's one-line error, or the mesh's problem
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            finally:
                if mode != "OBJECT":
                    bpy.ops.object.mode_set(mode=mode)
            # what seamcraft said, kept on the object (Object Properties > Custom Properties)
            ob["seamcraft"] = json.dumps({k: r.get(k) for k in ("islands", "distortion", "texel_off_2x", "symmetric_dirichlet",
                                                               "seam_edges", "marked_seams", "unmarked_seams",
                                                               "torn_polygons", "uv_map",
                                                               "seams_moved_onto_polygon_edges")})
            d = "n/a" if r.get("distortion") is None else f"{r['distortion']:.3f}"
            msg = f"seamcraft: {r['islands']} islands, distortion {d}, {r['marked_seams']} seam edges -> UV map '{r['uv_map']}'"
            if r.get("texel_off_2x") is not None:
                msg += f", {r['texel_off_2x']:.0%} off 2x in texel density"
            if r.get("seams_moved_onto_polygon_edges"):
                msg += f"; {r['seams_moved_onto_polygon_edges']} seams through polygons moved onto their edges"
            if r["torn_polygons"]:
                msg += f"; {r['torn_polygons']} polygons have a seam through them (triangulate to keep it)"
            self.report({"INFO"}, msg)
            return {"FINISHED"}

    class SEAMCRAFT_PT_panel(bpy.types.Panel):
        bl_label = "seamcraft"
        bl_space_type = "VIEW_3D"
        bl_region_type = "UI"
        bl_category = "seamcraft"

        def draw(self, context):
            col = self.layout.column()
            col.operator(SEAMCRAFT_OT_predict_seams.bl_idname, icon="UV")

    _CLASSES = (SeamcraftPreferences, SEAMCRAFT_OT_predict_seams, SEAMCRAFT_PT_panel)

    def register():
        for c in _CLASSES:
            bpy.utils.register_class(c)

    def unregister():
        for c in reversed(_CLASSES):
            bpy.utils.unregister_class(c)
