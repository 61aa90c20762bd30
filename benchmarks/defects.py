"""Meshes with the defects real files have, through `seamcraft predict`: does each come back,
and does the defect cost islands the clean mesh doesn't need?

    python benchmarks/defects.py [--out bench-out/defects] [--limit-s 300]

Made here, seeded, most from one 5,120-face icosphere (clean: the reference), each with one
defect: T-junctions closed by zero-area slivers, zero-area faces hanging off non-manifold
edges, duplicated faces, a double-sided copy, half the faces wound backwards, a polygon soup
(every face its own vertices, jittered 1e-7), a tiny hole, stray vertices, sizes of 1e-12 and
1e12 and an offset of 1e7; plus a Moebius strip, fins on one edge, a bowtie, quads and an
n-gon, needle slivers, a zigzag strip, three overlapping tori, random non-manifold triangles,
a flat 96k-face grid (the soup a second time with --weld); and files that must fail with a one-line error (empty, binary junk, NaN
coordinates, an index out of range, no faces). Writes the meshes, predict's outputs,
results.json and results.md into --out.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np


def _obj(path: Path, V, F) -> None:
    with open(path, "w") as fh:
        fh.writelines("v %.17g %.17g %.17g\n" % tuple(v) for v in np.asarray(V, float))
        fh.writelines("f " + " ".join(str(i + 1) for i in f) + "\n" for f in np.asarray(F))


def split_with_slivers(V, F, count, rng):
    """T-junctions: for ``count`` edges a-b, the face (a, b, x) is split at the midpoint m into
    (a, m, x) and (m, b, x), and the zero-area sliver (a, b, m) closes the junction."""
    V, F = [list(v) for v in V], [list(f) for f in F]
    half = {(f[k], f[(k + 1) % 3]): i for i, f in enumerate(F) for k in range(3)}
    used = set()
    for i in rng.permutation(len(F)).tolist():
        if len(used) >= 2 * count:
            break
        a, b, x = F[i]
        j = half.get((b, a))
        if i in used or j is None or j in used:
            continue
        used |= {i, j}
        m = len(V)
        V.append(list((np.array(V[a]) + np.array(V[b])) / 2))
        F[i] = [a, m, x]
        F += [[m, b, x], [a, b, m]]
    return np.array(V), np.array(F)


def make(out: Path) -> list[tuple[str, str]]:
    """Write the meshes into ``out``: [(file name, what it is)]."""
    import trimesh

    rng = np.random.default_rng(0)
    out.mkdir(parents=True, exist_ok=True)
    made = []

    def put(name, what, V, F):
        _obj(out / f"{name}.obj", V, F)
        made.append((f"{name}.obj", what))

    s = trimesh.creation.icosphere(subdivisions=4)
    V, F = np.asarray(s.vertices), np.asarray(s.faces)
    put("sphere", "the clean icosphere (reference)", V, F)
    put("sphere_slivers", "100 T-junctions closed by zero-area slivers", *split_with_slivers(V, F, 100, rng))
    mid = np.concatenate([V, (V[F[:100, 0]] + V[F[:100, 1]]) / 2])
    put("sphere_hanging_zero_area", "100 zero-area faces hanging off edges (non-manifold)", mid,
        np.concatenate([F, np.stack([F[:100, 0], F[:100, 1], len(V) + np.arange(100)], 1)]))
    put("sphere_duplicate_faces", "300 faces given twice", V, np.concatenate([F, F[:300]]))
    put("sphere_double_sided", "every face also wound backwards (double-sided)", V, np.concatenate([F, F[:, ::-1]]))
    Fm = F.copy()
    flip = rng.random(len(F)) < 0.5
    Fm[flip] = Fm[flip][:, ::-1]
    put("sphere_mixed_winding", "half the faces wound backwards", V, Fm)
    soup = V[F].reshape(-1, 3) + rng.normal(scale=1e-7, size=(3 * len(F), 3))
    put("sphere_soup", "polygon soup: every face its own 3 vertices, jittered 1e-7", soup, np.arange(3 * len(F)).reshape(-1, 3))
    put("sphere_tiny_hole", "one face missing", V, F[1:])
    put("sphere_stray_vertices", "50 vertices no face uses", np.concatenate([V, rng.random((50, 3)) + 5]), F)
    put("sphere_1e-12", "the sphere at 1e-12 its size", V * 1e-12, F)
    put("sphere_1e12", "the sphere at 1e12 its size", V * 1e12, F)
    put("sphere_offset_1e7", "the sphere moved 1e7 away from the origin", V + 1e7, F)

    n = 80
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    P = [[(1 + w * np.cos(a / 2)) * np.cos(a), (1 + w * np.cos(a / 2)) * np.sin(a), w * np.sin(a / 2)]
         for a in t for w in (-0.3, 0.3)]
    Fq = []
    for i in range(n):
        a, b = 2 * i, 2 * i + 1
        c, d = (2 * (i + 1), 2 * (i + 1) + 1) if i + 1 < n else (1, 0)  # the half twist
        Fq += [[a, b, d], [a, d, c]]
    put("moebius", "a Moebius strip (non-orientable)", P, Fq)
    put("fins", "6 triangles on one edge", [[0, 0, 0], [0, 0, 1]] + [[np.cos(a), np.sin(a), 0.5] for a in np.linspace(0, 2 * np.pi, 6, endpoint=False)],
        [[0, 1, 2 + i] for i in range(6)])
    put("bowtie", "two triangles sharing one vertex", [[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], [[0, 1, 2], [0, 3, 4]])
    m = 400
    Vn = np.concatenate([np.stack([np.arange(m), np.zeros(m), np.zeros(m)], 1), np.stack([np.arange(m), np.full(m, 1e-6), np.zeros(m)], 1)])
    Fn = [[i, i + 1, m + i] for i in range(m - 1)] + [[i + 1, m + i + 1, m + i] for i in range(m - 1)]
    put("needle_strip", "a strip of needles 400 long and 1e-6 wide", Vn, Fn)
    Vz = Vn.copy()
    Vz[:, 2] = np.where((np.arange(2 * m) % m) % 2 == 0, 0, 0.7)
    put("zigzag_strip", "the strip folded at every vertex", Vz, Fn)
    tor = trimesh.creation.torus(1.0, 0.3, major_sections=64, minor_sections=24)
    put("three_tori", "three tori passing through each other",
        np.concatenate([tor.vertices + [dx, 0, 0] for dx in (0, 1.5, 3)]),
        np.concatenate([tor.faces + k * len(tor.vertices) for k in range(3)]))
    put("random_nonmanifold", "1,500 random triangles over 300 vertices",
        rng.random((300, 3)), np.array([rng.choice(300, 3, replace=False) for _ in range(1500)]))
    k = 220
    x, y = np.meshgrid(np.linspace(0, 1, k), np.linspace(0, 1, k))
    idx = np.arange(k * k).reshape(k, k)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    put("flat_grid_96k", "a flat grid of 95,922 faces",
        np.stack([x.ravel(), y.ravel(), 0 * x.ravel()], 1), np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]))
    (out / "quads_ngon.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\nv 3 0.5 0\n"
                                        "f 1 2 3 4\nf 2 5 7 6 3\n")
    made.append(("quads_ngon.obj", "a quad and a pentagon"))
    for name, text, what in (("empty", b"", "an empty file"), ("junk", os.urandom(5000), "binary junk"),
                             ("nan", b"v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", "a NaN coordinate"),
                             ("bad_index", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "a face index out of range"),
                             ("no_faces", b"v 0 0 0\nv 1 0 0\n", "vertices, no faces")):
        (out / f"bad_{name}.obj").write_bytes(text)
        made.append((f"bad_{name}.obj", what + " (must fail cleanly)"))
    return made


WELDED = {"sphere_soup": 1e-6}  # meshes predicted a second time with --weld (this share)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="bench-out/defects")
    ap.add_argument("--limit-s", type=float, default=300.0)
    args = ap.parse_args()
    from seamcrafter.jobs import predict_many

    out = Path(args.out)
    made = make(out / "meshes")

    def show(r):
        name = Path(r["mesh"]).name
        line = (f"{name}: {r['islands']} islands, distortion {r['distortion']:.4f}, {r['seconds']['all']:.1f} s"
                if r.get("ok", True) else f"{name}: error: {r['error']}")
        print(line, flush=True)

    records = predict_many([out / "meshes" / n for n, _ in made], out / "predict", preview=False,
                           limit_s=args.limit_s, resume=False, on_record=show)
    # the soup once more, welded within a share of the diagonal (seamcraft predict --weld)
    for name, share in WELDED.items():
        i = next(k for k, (n, _) in enumerate(made) if n.startswith(name + "."))
        made.append((made[i][0], f"{made[i][1]}, predicted with --weld {share:g}"))
        records += predict_many([out / "meshes" / made[i][0]], out / "predict-weld", preview=False,
                                limit_s=args.limit_s, resume=False, on_record=show, weld=share)
    rows = []
    for (name, desc), r in zip(made, records):
        ok = r.get("ok", True)
        rows.append({"mesh": name, "what": desc, "ok": ok, "error": r.get("error"), "faces": r.get("faces"),
                     "islands": r.get("islands"), "distortion": r.get("distortion"),
                     "flipped": r.get("flipped_fraction"), "overlap": r.get("overlap_fraction"),
                     "seconds": (r.get("seconds") or {}).get("all"), "notes": r.get("notes", [])})
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    lines = ["| mesh | what | faces | islands | distortion | flipped | overlap | s | notes / error |",
             "|---|---|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        if r["ok"]:
            notes = "; ".join(n[:70] for n in r["notes"])
            lines.append(f"| {r['mesh']} | {r['what']} | {r['faces']:,} | {r['islands']:,} | {r['distortion']:.4f} | "
                         f"{r['flipped']:.3g} | {r['overlap']:.3g} | {r['seconds']:.1f} | {notes} |")
        else:
            lines.append(f"| {r['mesh']} | {r['what']} | | | | | | | error: {r['error']} |")
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
