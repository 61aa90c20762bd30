"""A design measured, not built: big meshes laid out with each island's boundary pinned to the proxy's.

    python benchmarks/proxy_pinned.py MESH [--chunks 0,3,5] [--anchors-only] [--unfold-rounds 3] [--cut-loose]
        [--proxy-faces 3000] [--out DIR]

Over 20k faces, most of predict's time goes into the full-resolution repair and final merge
(docs/predict.md, "Why big meshes are still 3.5-5x xatlas's time"): the islands traced back from
the proxy are flattened by LSCM with a free boundary, which folds over at a few boundary
vertices, and every fold costs a split and whole-island flattenings, then merges that try to
glue the halves back. This script measures the alternative, chunk by chunk (as
``predict`` cuts the mesh, each chunk alone, one process):

- **current**: ``geometric_seams`` on the chunk's proxy, traced back, then ``unwrap`` with its
  repair and the final merge (what ``predict`` does to a chunk);
- **pinned**: the proxy's seams unwrapped, repaired and merged *on the proxy* (a few thousand
  faces), traced back; each full-resolution island matched to its proxy island (the proxy
  vertices inside it vote), then flattened by one LSCM solve with its boundary pinned: the
  proxy's vertices on it where the proxy's checked layout put them (``--anchors-only``), or
  also every boundary vertex between them, placed by the shape of the island's own free LSCM
  boundary there, turned and scaled onto the two anchors (the default). No repair, no merge at
  full resolution: islands left overlapping are counted, with their offending faces. With
  ``--unfold-rounds N``, an overlapping pinned island is solved again (up to N rounds) with the
  boundary vertices of its overlapping faces pinned on the straight line between their anchors.
  With ``--cut-loose``, each island still overlapping is then cut apart at its offending faces,
  every part (the offenders' clusters and the rest's connected parts) keeping its layout, and
  the parts are checked again. ``--proxy-faces``: the whole mesh's proxy size (a chunk gets its
  share), 6,000 as in predict by default.

Per chunk: seconds, islands, distortion, overlap (the scorer's), and for the pinned layout how
many islands were matched, pinned, left free (no proxy vertex inside), and overlapping (with
how many faces, and how many of those touch the island's boundary). Writes results.json.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from seamcrafter import layout as LAYOUT
from seamcrafter import parts as PARTS
from seamcrafter import predict as P
from seamcrafter.geometric import GeometricOptions, decimate_to, edge_costs, geometric_seams, trace_edges
from seamcrafter.mesh import Mesh, load_mesh
from seamcrafter.metrics import evaluate, face_geometry
from seamcrafter.pack import pack_islands
from seamcrafter.repair import _bad_pieces
from seamcrafter.solvers import _signed_areas, _untangle
from seamcrafter.topology import edge_topology
from seamcrafter.unwrap import UnwrapOptions, flatten_islands


def chunk_meshes(mesh, which):
    """(index, chunk Mesh, share of the mesh's faces) for the chunks ``predict`` would make."""
    chunks = PARTS.part_chunks(mesh.F, GeometricOptions()) or [np.arange(len(mesh.F))]
    for k in which if which else range(len(chunks)):
        faces = chunks[k]
        verts, Fl = np.unique(mesh.F[faces], return_inverse=True)
        yield k, Mesh(V=mesh.V[verts], F=Fl.reshape(-1, 3)), len(faces) / len(mesh.F)


def current(mc, g, proxy, opt):
    t = time.perf_counter()
    edges, _, flat = geometric_seams(mc.V, mc.F, g, return_flat=True, proxy=proxy)
    uv, *_ = LAYOUT.unwrap_merged(mc, edges, flat, replace(opt, geometric=g))
    return time.perf_counter() - t, evaluate(mc.V, mc.F, uv).scores


def _proxy_wedges(Fp, pieces):
    """{proxy vertex: {piece: its UV there, or None when the piece has two wedges there}}."""
    out: dict = {}
    for j, (fj, Flj, uvj, *_) in enumerate(pieces):
        vv, ww = Fp[fj].reshape(-1), Flj.reshape(-1)
        o = np.lexsort((ww, vv))
        vv, ww = vv[o], ww[o]
        start = np.flatnonzero(np.concatenate([[True], vv[1:] != vv[:-1]]))
        for s, e in zip(start, np.append(start[1:], len(vv))):
            out.setdefault(int(vv[s]), {})[j] = uvj[ww[s]] if ww[s] == ww[e - 1] else None
    return out


def _pinned_piece(V, F, x, inv, at_proxy, anchors_only):
    """One full-resolution island ``x`` laid out pinned to its proxy island: (piece, kind)."""
    import igl

    faces, Fl, uv_free = x[0], x[1], x[2]
    n = len(uv_free)
    Vw = np.empty((n, 3))
    Vw[Fl.reshape(-1)] = V[F[faces].reshape(-1)]
    vert = np.empty(n, dtype=np.int64)
    vert[Fl.reshape(-1)] = F[faces].reshape(-1)
    t = edge_topology(Fl)
    on_b = np.zeros(n, dtype=bool)
    on_b[t.E[t.face_count == 1].reshape(-1)] = True
    votes: dict = {}
    for w in np.flatnonzero(~on_b):
        p = inv[vert[w]]
        if p >= 0 and len(at_proxy.get(int(p), {})) == 1:
            j = next(iter(at_proxy[int(p)]))
            votes[j] = votes.get(j, 0) + 1
    if not votes:
        return x, "free"
    J = max(votes, key=votes.get)
    he = np.concatenate([Fl[:, [0, 1]], Fl[:, [1, 2]], Fl[:, [2, 0]]])
    bh = he[~np.isin(he[:, 0] * n + he[:, 1], he[:, 1] * n + he[:, 0])]
    nxt = dict(zip(bh[:, 0].tolist(), bh[:, 1].tolist()))
    if len(nxt) != len(bh):
        return x, "free"
    anchor = {w: at_proxy[int(inv[vert[w]])][J] for w in nxt
              if inv[vert[w]] >= 0 and at_proxy.get(int(inv[vert[w]]), {}).get(J) is not None}
    b, bc, seen, straight = [], [], set(), {}
    for s0 in nxt:
        if s0 in seen:
            continue
        loop, w = [s0], nxt[s0]
        seen.add(s0)
        while w != s0 and w not in seen:
            loop.append(w)
            seen.add(w)
            w = nxt.get(w, s0)
        an = [i for i, w in enumerate(loop) if w in anchor]
        if len(an) < 2:
            return x, "free"
        L = len(loop)
        for k, a in enumerate(an):
            e = an[(k + 1) % len(an)]
            za, ze = complex(*uv_free[loop[a]]), complex(*uv_free[loop[e]])
            qa, qe = complex(*anchor[loop[a]]), complex(*anchor[loop[e]])
            run = [(a + s) % L for s in range((e - a) % L or L)]
            seg = np.linalg.norm(Vw[[loop[i] for i in run]] - Vw[[loop[(i + 1) % L] for i in run]], axis=1)
            along = np.concatenate([[0.0], np.cumsum(seg)])
            for k2, i in enumerate(run):  # where the vertex lies on the straight line between the anchors
                f = along[k2] / along[-1] if along[-1] > 0 else 0.0
                q = qa + (qe - qa) * f
                straight[loop[i]] = (q.real, q.imag)
            for i in run:
                if anchors_only and loop[i] not in anchor:
                    continue
                if loop[i] in anchor or abs(ze - za) < 1e-12:
                    q = complex(*anchor[loop[i]]) if loop[i] in anchor else qa
                else:  # the free boundary's shape between the anchors, turned and scaled onto them
                    q = qa + (complex(*uv_free[loop[i]]) - za) * (qe - qa) / (ze - za)
                b.append(loop[i])
                bc.append((q.real, q.imag))
    try:
        uv, _ = igl.lscm(Vw, Fl, np.asarray(b, dtype=np.int64), np.asarray(bc, dtype=np.float64))
        uv = np.asarray(uv, dtype=np.float64)
    except Exception:
        return x, "free"
    if uv.shape != (n, 2) or not np.isfinite(uv).all():
        return x, "free"
    state = {"Vw": Vw, "Fl": Fl, "pins": dict(zip(b, bc)), "straight": straight, "on_b": on_b}
    uv = _oriented(uv, Vw, Fl)
    if uv is None:
        return x, "flipped"
    return (faces, Fl, uv, *x[3:], state), "pinned"


def _oriented(uv, Vw, Fl):
    """The layout turned counter-clockwise, a few flipped faces untangled; None if flipped."""
    s = _signed_areas(uv, Fl)
    if s.sum() < 0:
        uv[:, 0] *= -1
        s = -s
    if not (s > 0).all():
        return _untangle(uv, Vw, Fl, 0.05)
    return uv


def _unfold(piece, offenders):
    """A pinned island solved again with the boundary vertices of its ``offenders`` (global face
    ids) pinned on the straight line between their anchors: the fold's vertices between its
    neighbours. The piece, or None."""
    import igl

    faces, Fl, st = piece[0], piece[1], piece[-1]
    off = np.isin(faces, offenders)
    pins = dict(st["pins"])
    for w in np.unique(Fl[off]):
        if st["on_b"][w] and w in st["straight"]:
            pins[int(w)] = st["straight"][int(w)]
    b = np.fromiter(pins, dtype=np.int64)
    try:
        uv, _ = igl.lscm(st["Vw"], Fl, b, np.asarray([pins[w] for w in b.tolist()], dtype=np.float64))
        uv = np.asarray(uv, dtype=np.float64)
    except Exception:
        return None
    if uv.shape != (len(st["Vw"]), 2) or not np.isfinite(uv).all():
        return None
    uv = _oriented(uv, st["Vw"], Fl)
    if uv is None:
        return None
    return (faces, Fl, uv, *piece[3:-1], {**st, "pins": pins})


def _cut_apart(piece, offenders):
    """A piece split at its ``offenders`` (global face ids) into connected parts -- the
    offenders' clusters and the rest's -- each keeping its layout: [(piece, made of offenders)]."""
    from seamcrafter.topology import _components

    faces, Fl, uv = piece[0], piece[1], piece[2]
    off = np.isin(faces, offenders)
    t = edge_topology(Fl)
    inner = t.face_count == 2
    c = t.order[t.start[:-1][inner]] // 3, t.order[t.start[:-1][inner] + 1] // 3
    same = off[c[0]] == off[c[1]]
    _, lab = _components(len(faces), c[0][same], c[1][same])
    out = []
    for k in np.unique(lab):
        sel = lab == k
        w, Fk = np.unique(Fl[sel], return_inverse=True)
        out.append(((faces[sel], Fk.reshape(-1, 3), uv[w].copy(), False, 0, 0), bool(off[sel][0])))
    return out


def pinned(mc, g, proxy, opt, anchors_only=False, unfold_rounds=0, cut_loose=False):
    V, F = mc.V, mc.F
    t0 = time.perf_counter()
    keep, Fp = proxy
    gp = replace(g, proxy_above=0, split_overlapping_after=None)
    edges_p, _, flat_p = geometric_seams(V[keep], Fp, gp, return_flat=True, proxy=None)
    _, _, all_p, _, isl_p = LAYOUT.unwrap_merged(Mesh(V=V[keep], F=Fp), edges_p, flat_p, replace(opt, geometric=gp))
    topo = edge_topology(F)
    edges = trace_edges(V, F, topo, keep[all_p], edge_costs(V, F, topo, g)) if len(all_p) else np.zeros((0, 2), np.int64)
    uo = UnwrapOptions(method="lscm", fallbacks=False)
    st = flatten_islands(V, F, edges, uo)
    inv = np.full(len(V), -1, dtype=np.int64)
    inv[keep] = np.arange(len(keep))
    at_proxy = _proxy_wedges(Fp, isl_p.pieces)
    pieces, kinds = [], []
    for x in st.pieces:
        piece, kind = _pinned_piece(V, F, x, inv, at_proxy, anchors_only)
        pieces.append(piece)
        kinds.append(kind)
    centroids = V[F].mean(axis=1)
    bad = _bad_pieces([x[:6] for x in pieces], st.area, len(F), uo, centroids)
    unfolded = 0
    for _ in range(unfold_rounds):
        fixed = {}
        for i, (_, _, offenders, *_) in bad.items():
            if kinds[i] == "pinned":
                again = _unfold(pieces[i], offenders)
                if again is not None:
                    fixed[i] = again
        if not fixed:
            break
        for i, piece in fixed.items():
            pieces[i] = piece
        idx = sorted(fixed)
        still = _bad_pieces([pieces[i][:6] for i in idx], st.area, len(F), uo, centroids)
        unfolded += len(fixed) - len(still)
        bad = {**{i: v for i, v in bad.items() if i not in fixed}, **{idx[k]: v for k, v in still.items()}}
    loose = {"islands_cut": 0, "pieces_made": 0, "offender_pieces": 0, "still_overlapping": 0}
    if cut_loose and bad:
        # each overlapping island cut apart at its offending faces, every part keeping its
        # layout: the offenders' clusters and the rest's connected parts become islands
        idx = sorted(bad)
        made, owner = [], []
        for i in idx:
            parts = _cut_apart(pieces[i], bad[i][2])
            loose["islands_cut"] += 1
            loose["pieces_made"] += len(parts)
            loose["offender_pieces"] += sum(1 for _, off in parts if off)
            made += [q for q, _ in parts]
            owner += [i] * len(parts)
        still = _bad_pieces([q[:6] for q in made], st.area, len(F), uo, centroids)
        loose["still_overlapping"] = len(still)
        keep_i = [k for k in range(len(pieces)) if k not in bad]
        pieces = [pieces[k] for k in keep_i] + made
        kinds = [kinds[k] for k in keep_i] + ["cut loose"] * len(made)
        bad = {len(keep_i) + k: v for k, v in still.items()}
    area = face_geometry(V, F).area
    placed = pack_islands([(u, f, area[fc]) for fc, f, u, *_ in pieces], gap=opt.unwrap.gap)
    uv = np.full((len(F), 3, 2), np.nan)
    for (fc, f, *_), u in zip(pieces, placed):
        uv[fc] = u[f]
    seconds = time.perf_counter() - t0  # with the overlap check and the packing, as current's
    overlapping = []
    for i, (_, _, offenders, *_) in bad.items():
        fc, fl, u = pieces[i][0], pieces[i][1], pieces[i][2]
        tt = edge_topology(fl)
        ob = np.zeros(len(u), dtype=bool)
        ob[tt.E[tt.face_count == 1].reshape(-1)] = True
        off = np.isin(fc, offenders)
        overlapping.append({"faces": int(len(fc)), "kind": kinds[i], "offending_faces": int(off.sum()),
                            "offending_on_boundary": int(ob[fl[off]].any(axis=1).sum())})
    kinds_count = {k: kinds.count(k) for k in sorted(set(kinds))}
    kinds_count["unfolded"] = unfolded
    if cut_loose:
        kinds_count["cut_loose"] = loose
    return seconds, evaluate(V, F, uv).scores, kinds_count, overlapping


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mesh")
    ap.add_argument("--chunks", default="", help="comma-separated chunk indices (default: all)")
    ap.add_argument("--anchors-only", action="store_true", help="pin only the proxy's vertices on each boundary")
    ap.add_argument("--unfold-rounds", type=int, default=0,
                    help="rounds of pinning an overlapping island's fold vertices on the line between their anchors")
    ap.add_argument("--cut-loose", action="store_true",
                    help="cut each island left overlapping apart at its offending faces, every part keeping its layout")
    ap.add_argument("--proxy-faces", type=int, default=GeometricOptions().proxy_faces, help="the whole mesh's proxy size")
    ap.add_argument("--out", default="bench-out/proxy-pinned")
    a = ap.parse_args(argv)
    mesh = load_mesh(a.mesh)
    opt = P.PredictOptions()
    opt = replace(opt, geometric=replace(opt.geometric, proxy_faces=a.proxy_faces))
    which = [int(c) for c in a.chunks.split(",") if c]
    rows = []
    for k, mc, share in chunk_meshes(mesh, which):
        g = PARTS.chunk_options(opt.geometric, share, len(mesh.F)) if share < 1 else opt.geometric
        proxy = decimate_to(mc.V, mc.F, max(1, int(round(opt.geometric.proxy_faces * share))))
        if proxy is None:
            continue
        tc, sc = current(mc, g, proxy, opt)
        tp, sp, kinds, over = pinned(mc, g, proxy, opt, a.anchors_only, a.unfold_rounds, a.cut_loose)
        row = {"chunk": k, "faces": len(mc.F),
               "current": {"seconds": tc, "islands": sc.islands, "distortion": sc.distortion, "overlap": sc.overlap_fraction},
               "pinned": {"seconds": tp, "islands": sp.islands, "distortion": sp.distortion, "overlap": sp.overlap_fraction,
                          "islands_by_kind": kinds, "overlapping_islands": over}}
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps({"mesh": a.mesh, "anchors_only": a.anchors_only, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
