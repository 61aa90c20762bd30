"""Run the add-on headless in Blender's Python (the ``bpy`` module) and say what it did, as JSON.

    .blender-venv/bin/python integrations/blender/check_addon.py MESH SEAMCRAFT [--triangulate] [--zip ZIP]

Imports MESH with Blender's own importer (or, for MESH ``primitive:uv_sphere``, adds that
primitive), runs "Predict Seams" on it with SEAMCRAFT as the
command, then reads back from Blender's data what the add-on wrote and prints one JSON object:
the seams marked on Blender's edges (as welded vertex pairs) against the seams file seamcraft
wrote, and the UV islands of the new UV map (counted from Blender's loops: two faces are one
island where they share an edge whose UVs agree at both ends) against the islands seamcraft
reported. With --zip, the add-on is installed from that zip (``make blender-addon``) and enabled
as a user would, the command set in its preferences; without, imported from this folder, the
command given as $SEAMCRAFT. tests/test_blender.py runs it.
"""

import json
import os
import sys
import tempfile

import bpy
import numpy as np


def blender_uv_islands(me, layer) -> int:
    """UV islands of ``layer`` on mesh ``me``: faces joined across edges whose two sides have
    the same UVs at both ends (union-find over the polygons)."""
    n_l = len(me.loops)
    uv = np.empty(n_l * 2)
    layer.data.foreach_get("uv", uv)
    uv = uv.reshape(-1, 2)
    lv = np.empty(n_l, dtype=np.int64)
    me.loops.foreach_get("vertex_index", lv)
    parent = list(range(len(me.polygons)))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    sides = {}
    for p in me.polygons:
        loops = list(range(p.loop_start, p.loop_start + p.loop_total))
        for k, la in enumerate(loops):
            lb = loops[(k + 1) % len(loops)]
            a, b = int(lv[la]), int(lv[lb])
            key = (min(a, b), max(a, b))
            ends = {a: tuple(uv[la]), b: tuple(uv[lb])}
            sides.setdefault(key, []).append((p.index, ends))
    for key, faces in sides.items():
        if len(faces) != 2:
            continue
        (p, e1), (q, e2) = faces
        if all(np.allclose(e1[v], e2[v], atol=1e-6) for v in key):
            parent[find(p)] = find(q)
    return len({find(i) for i in range(len(me.polygons))})


def main():
    mesh_path, exe = sys.argv[1], sys.argv[2]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if "--zip" in sys.argv:  # installed and enabled as a user would, the command in its preferences
        import addon_utils

        os.environ["BLENDER_USER_SCRIPTS"] = tempfile.mkdtemp(prefix="seamcraft-scripts-")
        bpy.ops.preferences.addon_install(filepath=sys.argv[sys.argv.index("--zip") + 1], overwrite=True)
        seamcraft_blender = addon_utils.enable("seamcraft_blender", default_set=True)
        bpy.context.preferences.addons["seamcraft_blender"].preferences.executable = exe
    else:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        import seamcraft_blender

        seamcraft_blender.register()
        os.environ["SEAMCRAFT"] = exe
    if mesh_path.startswith("primitive:"):  # a mesh of Blender's own: quads (and tris at the poles)
        getattr(bpy.ops.mesh, f"primitive_{mesh_path.split(':', 1)[1]}_add")()
    else:
        bpy.ops.wm.obj_import(filepath=mesh_path)
    ob = next(o for o in bpy.context.scene.objects if o.type == "MESH")
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    if "--triangulate" in sys.argv:
        import bmesh

        bm = bmesh.new()
        bm.from_mesh(ob.data)
        bmesh.ops.triangulate(bm, faces=bm.faces[:])
        bm.to_mesh(ob.data)
        bm.free()
    me = ob.data
    layers_before = [layer.name for layer in me.uv_layers]
    keep = tempfile.mkdtemp(prefix="seamcraft-check-")
    result = bpy.ops.object.seamcraft_predict_seams(output_dir=keep)
    said = json.loads(ob["seamcraft"])
    final = os.path.join(keep, "out", "final.seams.json")  # seams moved onto polygon edges, re-unwrapped
    with open(final if os.path.exists(final) else os.path.join(keep, "out", "mesh.seams.json"), encoding="utf-8") as fh:
        seams = json.load(fh)
    pos = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", pos)
    welded = seamcraft_blender.weld_map(pos.reshape(-1, 3).astype(np.float32).astype(np.float64))
    ev = np.empty(len(me.edges) * 2, dtype=np.int64)
    me.edges.foreach_get("vertices", ev)
    flags = [e.use_seam for e in me.edges]
    marked = sorted({tuple(sorted(int(welded[v]) for v in ev.reshape(-1, 2)[i])) for i, f in enumerate(flags) if f})
    in_file = sorted({tuple(sorted(e)) for e in seams["edges"]})
    print(json.dumps({
        "blender": bpy.app.version_string,
        "operator": sorted(result),
        "faces": len(me.polygons),
        "uv_maps_before": layers_before,
        "uv_maps_after": [layer.name for layer in me.uv_layers],
        "active_uv_map": me.uv_layers.active.name,
        "marked_seams": len(marked),
        "seams_file_edges": len(in_file),
        "marked_equal_seams_file": marked == in_file,
        "marked_within_seams_file": set(marked) <= set(in_file),
        "islands_blender": blender_uv_islands(me, me.uv_layers.active),
        "islands_predict": said["islands"],
        "torn_polygons": said["torn_polygons"],
        "said": said,
    }), flush=True)
    if "--zip" not in sys.argv:  # (bpy 4.2 as a module crashes at exit with a class still registered)
        seamcraft_blender.unregister()


if __name__ == "__main__":
    main()
