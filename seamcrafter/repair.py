"""Repairing layouts: islands that flip or overlap themselves are split and flattened again.

Each round finds the offending pieces (a proof of injectivity first, :func:`_certainly_injective`;
a raster where it can't decide, :func:`_overlapping_pieces`) and re-flattens or splits them
(:func:`_repair_round`: a conformal retry, slits into wound boundary fans, a crushed patch cut
off, a split in two between the offending faces, or the faces cut loose).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .flatten import _flatten_pieces
from .metrics import face_geometry
from .pack import pack_islands
from .solvers import _corner_angles, _n_flipped, _signed_areas
from .ties import exact_sum_costs, tie_key
from .topology import (
    _components,
    cut_wedges,
    edge_topology,
    face_components,
    weighted_graph,
)


def _repair_round(V, F, flat, bad, round_no, links, joined, degenerate, opt, rep, m, force_split=False,
                  isolate=False):
    """Re-flatten or split the ``bad`` pieces; returns (flat, indices of new pieces, wedges)."""
    new_parts, retry = [], []
    hopeless = []  # per new part: its island had tried every fallback, and still flipped
    corner_link = np.full(3 * m, -1, dtype=np.int64)
    corner_link[links.a] = np.arange(len(links.a))
    corner_link[links.b] = np.arange(len(links.b))
    index = _LinkIndex(links, m)
    for i, (fa, fb, offenders, *sites) in bad.items():
        rastered = len(sites) > 1  # the places the raster found (not the proof's wound fans)
        more = opt.split_sites - 1 if not rastered or round_no >= opt.raster_sites_from_round else 0
        level = flat[i][5]
        n_before = len(new_parts)
        if isolate:
            new_parts.extend(_isolate_faces(flat[i][0], offenders, links, joined, m, index))
            rep.split_islands += 1
        elif not force_split and flat[i][4] == 0 and level == 0 and opt.method == "arap":
            # overlaps itself: try a conformal map first (Tutte's would not overlap but
            # stretches far too much to be worth it; splitting is better then)
            retry.append((flat[i][0], 1))
        elif (not force_split and flat[i][4] == 0 and round_no < opt.slit_rounds
              and len(flat[i][0]) <= opt.slit_max_faces
              and _slit_wound_fans(flat[i], links, joined, degenerate, corner_link) > 0):
            # its boundary folds over at a few vertices: a slit into each of them lets the fold
            # open, and the island stays whole (flattened again next round, and checked)
            new_parts.append(flat[i][0])
        elif (not force_split and flat[i][4] > 0 and opt.crushed_max_share > 0
              and (region := _crushed_region(V, F, flat[i], links, joined, degenerate, index,
                                             opt.crushed_scale, opt.crushed_max_share)) is not None):
            # it flips where its map crushes a few faces to nothing (a badly shaped patch): cut
            # that patch off; the rest keeps its shape, and halving it would only move the
            # flip into a half that flips again
            ids, a, b = index.inside(flat[i][0], joined)
            joined[links.edge[ids[region[a] != region[b]]]] = False
            new_parts.extend([flat[i][0][region], flat[i][0][~region]])
            rep.split_islands += 1
        elif round_no < opt.voronoi_split_rounds + 1 or force_split:
            parts = _split_faces(V, F, flat[i][0], links, joined, (fa, fb), balance=fb is None, index=index)
            for sa, sb in _more_sites(F, sites[0] if sites else None, (fa, fb), more):
                for j, p in enumerate(parts):
                    if len(p) > 1 and np.isin([sa, sb], p).all():
                        parts[j:j + 1] = _split_faces(V, F, p, links, joined, (sa, sb), index=index)
                        break
            new_parts.extend(parts)
            rep.split_islands += 1
        else:  # splitting in two didn't settle it: cut the offending faces loose
            new_parts.extend(_isolate_faces(flat[i][0], offenders, links, joined, m, index))
            rep.split_islands += 1
        hopeless += [bool(flat[i][3] and flat[i][4] > 0)] * (len(new_parts) - n_before)
    # a split side (a level set) can come in several blobs, slits can cut a strip through, and
    # a cut along a non-manifold edge cuts every sheet on it: each connected part is a piece
    parts = _connected_parts_many(new_parts, links, joined, m, index)
    new_parts = [p for ps in parts for p in ps]
    hopeless = [h for ps, h in zip(parts, hopeless) for _ in ps]
    _, wedge_of_corner = cut_wedges(F, links, joined)
    wedge_vertex = np.empty(wedge_of_corner.max() + 1, dtype=np.int64)
    wedge_vertex[wedge_of_corner.reshape(-1)] = F.reshape(-1)
    flat = [x for i, x in enumerate(flat) if i not in bad]
    if rep.nonmanifold_edges:
        # a cut along a non-manifold edge cuts every sheet on it: a piece of another sheet
        # there may have come apart. Its layout still holds, part by part
        flat = _split_disconnected(flat, links, joined, degenerate, m)
    unchecked = list(range(len(flat), len(flat) + len(new_parts) + len(retry)))
    flat += _flatten_pieces(V, [f for f, h in zip(new_parts, hopeless) if not h], wedge_of_corner, wedge_vertex,
                            degenerate, opt)
    flat += _flatten_pieces(V, [f for f, h in zip(new_parts, hopeless) if h], wedge_of_corner, wedge_vertex,
                            degenerate, replace(opt, tutte_fallbacks=False))
    flat += _flatten_pieces(V, [f for f, _ in retry], wedge_of_corner, wedge_vertex, degenerate, opt, 1)
    return flat, unchecked, wedge_of_corner, wedge_vertex


def _bad_pieces(group, area, m, opt, centroids):
    """{index in group: (face, other face or None, offending faces[, pairs[, True]])} for pieces
    that flip or overlap themselves; pairs (w, 2): one face pair per wound fan for those the
    proof shows wound (``_split_seeds``), one per place (and True) for those the raster finds
    overlapping at several (``_split_seed``)."""
    # only flip-free pieces are rastered: a broken one (flipped, maybe flung far) would dwarf
    # the others in the shared frame and hide their overlaps
    clean = [i for i, x in enumerate(group) if x[4] == 0]
    # of those, the ones proven injective need no raster either, nor do the ones the proof
    # shows to overlap (a boundary fan wound past 2 pi)
    bad = {}
    if clean:
        proven, shown = _certainly_injective([group[i] for i in clean], witnesses=True)
        bad = {clean[k]: v for k, v in _split_seeds(shown, centroids).items()}
        clean = [i for i, ok in zip(clean, proven) if not ok and i not in bad]
    found = _overlap_in_group([group[i] for i in clean], area, opt, centroids) if clean else {}
    # rastered together, each piece spans only part of the grid: each also alone (see unwrap)
    rest = [k for k in range(len(clean)) if k not in found]
    for k, hit in zip(rest, _overlaps_alone([group[clean[k]] for k in rest], opt.alone_resolution)):
        if hit is not None:
            found[k] = _split_seed(hit, centroids, group[clean[k]])
    bad.update({clean[i]: v for i, v in found.items()})
    for i, (faces, Fl, uv_l, _, n_flipped, _) in enumerate(group):
        if n_flipped and i not in bad:
            s = _signed_areas(uv_l, Fl)
            s = s if s.sum() >= 0 else -s
            bad[i] = (int(faces[int(np.argmin(s))]), None, faces[s <= 0])
    return bad


def _more_sites(F, pairs, first, k):
    """Up to k more seed pairs (face, face) of ``pairs`` (c, 2), none touching (sharing a vertex
    with) the faces of ``first`` or of a pair taken before: one per separate wound fan."""
    if k <= 0 or pairs is None or len(pairs) < 2:
        return []
    near = set(F[list(first)].reshape(-1).tolist()) if first[1] is not None else set(F[first[0]].tolist())
    out = []
    for a, b in pairs:
        vs = set(F[[a, b]].reshape(-1).tolist())
        if vs & near:
            continue
        out.append((int(a), int(b)))
        near |= vs
        if len(out) == k:
            break
    return out


def _split_seeds(witnesses, centroids) -> dict:
    """{piece: (face, face, offending faces, pairs (w, 2))} from the proof's witnesses (c, 3)
    (piece, face, face): per piece, the pair of faces farthest apart on the surface (as the
    raster's pairs are chosen), all faces of its witnesses, and its witnesses' face pairs, the
    farthest apart first (one per wound fan: where else the repair may split it in the same
    round, ``_more_sites``)."""
    out = {}
    if len(witnesses) == 0:
        return out
    gap = np.linalg.norm(centroids[witnesses[:, 1]] - centroids[witnesses[:, 2]], axis=1)
    o = np.lexsort((-gap, witnesses[:, 0]))
    c = witnesses[o]
    starts = np.flatnonzero(np.concatenate([[True], c[1:, 0] != c[:-1, 0]]))
    for k, st in enumerate(starts):
        end = starts[k + 1] if k + 1 < len(starts) else len(c)
        out[int(c[st, 0])] = (int(c[st, 1]), int(c[st, 2]), np.unique(c[st:end, 1:]), c[st:end, 1:])
    return out


def _overlap_in_group(group, area, opt, centroids):
    """{index in group: (face, other face or None, offending faces)} for pieces whose layout
    overlaps itself, the pieces packed side by side in one frame and rastered together."""
    placed = pack_islands([(uv_l, Fl, area[faces]) for faces, Fl, uv_l, *_ in group], gap=opt.gap, rotate=False)
    faces_all = np.concatenate([x[0] for x in group])
    corner_uv = np.concatenate([uv_p[x[1]] for x, uv_p in zip(group, placed)])
    sub = [(np.arange(len(x[0])) + off,) for x, off in zip(group, np.cumsum([0] + [len(x[0]) for x in group])[:-1])]
    # a coarser grid while splitting; the final layout is checked on the full one
    found = _overlapping_pieces(corner_uv, sub, opt.overlap_resolution // 2)
    bad = {}
    for i, (pairs, allf) in found.items():
        bad[i] = _split_seed([[(faces_all[a], faces_all[b]) for a, b in pairs], faces_all[sorted(allf)]], centroids,
                             group[i])
    return bad


def _split_seed(hit, centroids, piece=None):
    """(face, other face or None, offending faces (k,)[, pairs (w, 2), True]) from a raster's
    [overlapping face pairs, all overlapping faces in their piece's order] (global ids). With
    the ``piece`` (faces, Fl, ...) they lie in, also one pair for each other place it overlaps
    (``_overlap_sites``), where the repair may split it in the same round (``_more_sites``),
    and True: the places are the raster's (``UnwrapOptions.raster_sites_from_round``)."""
    pairs, allf = hit
    allf = np.asarray(allf, dtype=np.int64)
    fb = None
    if pairs:
        # of the faces lying on top of each other, split between the pair farthest apart on
        # the surface: they belong to the two layers that fold over one another
        p = np.asarray(pairs, dtype=np.int64)
        k = int(np.argmax(np.linalg.norm(centroids[p[:, 0]] - centroids[p[:, 1]], axis=1)))
        fa, fb = int(p[k, 0]), int(p[k, 1])
        if piece is not None:
            sites = _overlap_sites(piece[0], piece[1], p, allf, centroids)
            if len(sites) > 1:
                return fa, fb, allf, sites, True
    else:
        fa = int(allf[0])
    return fa, fb, allf


def _overlap_sites(faces, Fl, pairs, offenders, centroids):
    """(s, 2) one overlapping face pair per separate place a piece overlaps itself, the pair
    farthest apart on the surface of each, those places ordered by it (farthest first).
    faces (f,) the piece's faces, Fl (f, 3) their wedges, pairs (c, 2) overlapping face pairs
    and offenders (k,) all overlapping faces (global ids). A place is a group of offending
    faces joined through shared corners in the layout or by lying on one another: the two
    sides of a slit that cross, or one fold of the boundary."""
    order = np.argsort(faces, kind="stable")

    def local(g):
        return order[np.searchsorted(faces[order], g)]

    off = local(offenders)
    k = len(off)
    rank = np.full(len(faces), -1, dtype=np.int64)
    rank[off] = np.arange(k)
    pa, pb = rank[local(pairs[:, 0])], rank[local(pairs[:, 1])]
    keep = (pa >= 0) & (pb >= 0)
    pairs, pa, pb = pairs[keep], pa[keep], pb[keep]
    if len(pairs) == 0:
        return pairs
    W = Fl[off]
    _, lab = _components(k + int(Fl.max()) + 1, np.concatenate([np.repeat(np.arange(k), 3), pa]),
                         np.concatenate([k + W.reshape(-1), pb]))
    site = lab[pa]
    gap = np.linalg.norm(centroids[pairs[:, 0]] - centroids[pairs[:, 1]], axis=1)
    o = np.lexsort((-gap, site))
    first = o[np.concatenate([[True], site[o][1:] != site[o][:-1]])]
    first = first[np.argsort(-gap[first], kind="stable")]
    return pairs[first]


def _certainly_injective(pieces, witnesses: bool = False, folded: bool = False):
    """(p,) True for each piece whose layout provably doesn't overlap itself (False: not known).
    With ``witnesses``, also the proof that some overlap: (ok, witnesses (c, 3) rows of (piece,
    face, face): two faces (global ids, ``piece[0]``) that overlap -- the first and last faces
    around a boundary vertex whose (all positive) faces wind more than once around it; they
    cover the same sector next to it. (Boundary edges that cross are an overlap too, but often
    one far below a pixel of the checks: those islands are left to the raster, which judges
    what shows.) With ``folded`` instead, also (p,) True for each piece shown to overlap itself
    at a vertex: every face positive, and an interior vertex's angles summing to 4 pi or more
    (its fan wound twice), or a boundary vertex's past 2 pi -- an overlap whatever a raster of it
    would show.

    A piecewise-linear map with every triangle positively oriented is locally injective where
    each interior vertex's angles sum to 2 pi and each boundary vertex's to at most 2 pi. It is
    then injective if its boundary loops are simple, don't touch one another, and exactly one of
    them (the outer) runs counter-clockwise: each point is covered by as many layers as the sum
    of the loops' winding numbers around it, which is then 0 or 1. Checked exactly (segment
    pairs found through a grid, tests by orientation signs, touching counted as crossing), so
    this is much cheaper than rastering and misses nothing a raster would find.
    """
    P = len(pieces)
    ok = np.ones(P, dtype=bool)
    none = np.zeros((0, 3), dtype=np.int64)
    if P == 0:
        return (ok, none) if witnesses else (ok, ok.copy()) if folded else ok
    nw = np.array([len(x[2]) for x in pieces], dtype=np.int64)
    woff = np.concatenate([[0], np.cumsum(nw)])
    Fl = np.concatenate([x[1] + woff[i] for i, x in enumerate(pieces)])
    uv = np.concatenate([x[2] for x in pieces]).astype(np.float64)
    fp = np.repeat(np.arange(P), [len(x[1]) for x in pieces])
    wp = np.repeat(np.arange(P), nw)
    finite = np.isfinite(uv).all(axis=1)
    ok[wp[~finite]] = False
    uv = np.where(finite[:, None], uv, 0.0)
    # each piece relative to one of its points: cross products of nearby points stay exact-ish
    uv = uv - uv[woff[:-1]][wp] if len(uv) else uv
    s = _signed_areas(uv, Fl)
    ok[fp[~(s > 0)]] = False
    positive = ok.copy()
    # angle sums
    ang = _corner_angles(uv, Fl)
    total = np.bincount(Fl.reshape(-1), weights=ang.reshape(-1), minlength=len(uv))
    t = edge_topology(Fl)
    ok[fp[t.order[t.start[:-1][t.face_count > 2]] // 3]] = False
    bnd = np.flatnonzero(t.face_count == 1)
    on_b = np.zeros(len(uv), dtype=bool)
    on_b[t.E[bnd].reshape(-1)] = True
    used = np.zeros(len(uv), dtype=bool)
    used[Fl.reshape(-1)] = True
    inner_bad = used & ~on_b & (np.abs(total - 2 * np.pi) > 1e-6)
    bnd_bad = on_b & (total > 2 * np.pi * (1 + 1e-9))
    ok[wp[inner_bad | bnd_bad]] = False
    fold = positive & (np.bincount(wp[inner_bad | bnd_bad], minlength=P) > 0)

    def done(ok, fans):
        return (ok, fans) if witnesses else (ok, fold) if folded else ok

    if len(bnd) == 0:
        return done(ok, none)
    deg = np.bincount(t.E[bnd].reshape(-1), minlength=len(uv))
    ok[wp[on_b & (deg != 2)]] = False
    # boundary half-edges as the faces run them, and each loop's signed area
    corner = t.order[t.start[:-1][bnd]]
    f, k = corner // 3, corner % 3
    ha, hb = Fl[f, k], Fl[f, (k + 1) % 3]
    glob = np.concatenate([np.asarray(x[0], dtype=np.int64) for x in pieces]) if witnesses else None
    fans = none
    if witnesses:
        # a boundary vertex wound more than once: the faces of its boundary edges overlap
        wound = np.flatnonzero(bnd_bad & positive[wp] & (deg == 2))
        f_in = np.full(len(uv), -1, dtype=np.int64)
        f_in[hb] = f
        f_out = np.full(len(uv), -1, dtype=np.int64)
        f_out[ha] = f
        keep = (f_in[wound] >= 0) & (f_out[wound] >= 0) & (f_in[wound] != f_out[wound])
        wound = wound[keep]
        fans = np.stack([wp[wound], glob[f_in[wound]], glob[f_out[wound]]], axis=1)
    n_loops, loop = _components(len(uv), ha, hb)
    contrib = 0.5 * (uv[ha, 0] * uv[hb, 1] - uv[ha, 1] * uv[hb, 0])
    larea = np.bincount(loop[ha], weights=contrib, minlength=n_loops)
    lpiece = np.full(n_loops, -1, dtype=np.int64)
    lpiece[loop[ha]] = wp[ha]
    real = lpiece >= 0
    pos = np.bincount(lpiece[real], weights=(larea[real] > 0).astype(float), minlength=P)
    zero = np.bincount(lpiece[real], weights=(larea[real] == 0).astype(float), minlength=P)
    ok &= (pos == 1) & (zero == 0)
    # segment pairs sharing a grid cell (cells twice a piece's mean boundary edge)
    seg_p = wp[ha]
    length = np.linalg.norm(uv[hb] - uv[ha], axis=1)
    h = 2.0 * np.bincount(seg_p, weights=length, minlength=P) / np.maximum(np.bincount(seg_p, minlength=P), 1)
    h = np.where(h > 0, h, 1.0)[seg_p]
    lo = np.floor(np.minimum(uv[ha], uv[hb]) / h[:, None]).astype(np.int64)
    hi = np.floor(np.maximum(uv[ha], uv[hb]) / h[:, None]).astype(np.int64)
    nx, ny = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    many = nx * ny > 256
    ok[seg_p[many]] = False
    live = np.flatnonzero(ok[seg_p] & ~many)
    if len(live) == 0:
        return done(ok, fans)
    cnt = (nx * ny)[live]
    seg = np.repeat(live, cnt)
    r = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    cx = lo[seg, 0] + r % nx[seg]
    cy = lo[seg, 1] + r // nx[seg]
    cx -= cx.min()
    cy -= cy.min()
    key = (seg_p[seg] * (int(cx.max()) + 1) + cx) * (int(cy.max()) + 1) + cy
    o = np.argsort(key, kind="stable")
    key, seg = key[o], seg[o]
    starts = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1]]))
    size = np.diff(np.concatenate([starts, [len(key)]]))
    # every pair within a cell: element i of a cell pairs with the ones after it
    pos_in = np.arange(len(key)) - np.repeat(starts, size)
    after = np.repeat(size, size) - pos_in - 1
    if int(after.sum()) > 5_000_000:
        ok[:] = False
        return done(ok, fans)
    i = np.repeat(np.arange(len(key)), after)
    j = i + 1 + (np.arange(len(i)) - np.repeat(np.cumsum(after) - after, after))
    A, B = seg[i], seg[j]
    share = (ha[A] == ha[B]) | (ha[A] == hb[B]) | (hb[A] == ha[B]) | (hb[A] == hb[B])
    A, B = A[~share], B[~share]

    def orient(p, q, r_):
        return (q[:, 0] - p[:, 0]) * (r_[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r_[:, 0] - p[:, 0])

    p1, p2, q1, q2 = uv[ha[A]], uv[hb[A]], uv[ha[B]], uv[hb[B]]
    o1, o2 = orient(p1, p2, q1), orient(p1, p2, q2)
    cross = (o1 * o2 <= 0) & (orient(q1, q2, p1) * orient(q1, q2, p2) <= 0)
    # collinear segments meet only where their extents overlap
    lo_p, hi_p = np.minimum(p1, p2), np.maximum(p1, p2)
    lo_q, hi_q = np.minimum(q1, q2), np.maximum(q1, q2)
    overlap = (np.maximum(lo_p, lo_q) <= np.minimum(hi_p, hi_q)).all(axis=1)
    cross &= ~((o1 == 0) & (o2 == 0)) | overlap
    ok[seg_p[A[cross]]] = False
    return done(ok, fans)


def _overlapping_pieces(corner_uv, flat, resolution, frame=None):
    """Pieces with a triangle that shares a pixel centre with another triangle.

    Returns {piece index: [overlapping face pairs of the piece, all its overlapping faces]}.
    frame: (origin, scale) of the pixel grid, by default the layout's own (layout_transform).

    Works on the rasteriser's row spans: sorted by (row, first column), a span overlaps an
    earlier one of its row iff it starts before the furthest end seen so far in that row.
    """
    from .raster import layout_transform, spans

    piece_of_face = np.empty(len(corner_uv), dtype=np.int64)
    for i, x in enumerate(flat):
        piece_of_face[x[0]] = i
    origin, scale = frame if frame is not None else layout_transform(corner_uv, resolution)
    chunks = list(spans((corner_uv - origin) * scale, resolution))
    if not chunks:
        return {}
    tri, row, c0, c1 = (np.concatenate(x) for x in zip(*chunks))
    stride = resolution + 1
    # by (row, first column): one stable sort of one int64 key, ~3x faster than lexsort
    order = np.argsort(row * stride + c0, kind="stable")
    tri, row, c0, c1 = tri[order], row[order], c0[order], c1[order]
    n = len(tri)
    if n == 0:  # (spans in chunks, all of them empty: zero-area pieces cover no centre)
        return {}
    # running max of (row, end) with the index of the span that reached it
    key = (row * stride + c1) * n + np.arange(n)
    run = np.maximum.accumulate(key)
    prev = np.empty(n, dtype=np.int64)
    prev[0] = -1
    prev[1:] = run[:-1]
    hit = (prev >= 0) & (prev // n > row * stride + c0)
    a, b = tri[hit], tri[prev[hit] % n]
    out = {}
    for fa, fb in zip(a.tolist(), b.tolist()):
        pa, pb = int(piece_of_face[fa]), int(piece_of_face[fb])
        if pa == pb:  # one island over itself
            rec = out.setdefault(pa, [[], set()])
            rec[0].append((fa, fb))
            rec[1].update((fa, fb))
        else:  # (packing keeps islands apart, so this is only a safety net)
            out.setdefault(pa, [[], set()])[1].add(fa)
            out.setdefault(pb, [[], set()])[1].add(fb)
    return out


def _overlaps_alone(pieces, resolution):
    """Per piece, None or [overlapping face pairs, all its overlapping faces] (global face ids,
    ``piece[0]``) when the piece, rastered alone with its bounding square filling a grid of
    ``resolution`` pixels, has a pixel centre covered twice (the faces in the piece's order):
    the finest any packing at that resolution shows it (a crossing of two boundary edges far
    below a pixel there is left, as by every raster). All None for a resolution of 0."""
    out = []
    if not resolution:
        return [None] * len(pieces)
    for faces, Fl, uv_l, *_ in pieces:
        hit = _overlapping_pieces(uv_l[Fl], [(np.arange(len(faces)),)], resolution).get(0)
        out.append(None if hit is None else [[(int(faces[a]), int(faces[b])) for a, b in hit[0]],
                                             faces[sorted(hit[1])]])
    return out


def _split_disconnected(flat, links, joined, degenerate, m):
    """The pieces of ``flat`` with those whose faces no longer connect (through joined links)
    replaced by their parts, each keeping its share of the layout."""
    _, comp = face_components(m, links, joined)
    out = []
    for x in flat:
        faces, Fl, uv_l = x[0], x[1], x[2]
        c = comp[faces]
        if (c == c[0]).all():
            out.append(x)
            continue
        for lab in np.unique(c):
            idx = np.flatnonzero(c == lab)
            w, Fp = np.unique(Fl[idx], return_inverse=True)
            Fp = Fp.reshape(-1, 3)
            uv = uv_l[w]
            solid = Fp[~degenerate[faces[idx]]]
            out.append((faces[idx], Fp, uv, x[3], _n_flipped(uv, solid) if len(solid) else 0, x[5]))
    return out


class _LinkIndex:
    """The links of each face (as the first face of the link), so that a piece's own links are
    found in time proportional to the piece, not to the mesh: the repair cuts hundreds of
    small pieces per round on a mesh of many parts."""

    def __init__(self, links, m):
        self.f1, self.f2 = links.a // 3, links.b // 3
        self.edge = links.edge
        self.order = np.argsort(self.f1, kind="stable")
        self.start = np.concatenate([[0], np.cumsum(np.bincount(self.f1, minlength=m))])
        self.local = np.full(m, -1, dtype=np.int64)  # scratch, -1 outside the piece being read

    def inside(self, faces, joined):
        """Link ids (sorted) joining two faces of ``faces`` through a joined edge, and both
        faces' positions in ``faces``."""
        lo, hi = self.start[faces], self.start[faces + 1]
        count = hi - lo
        total = int(count.sum())
        offset = np.repeat(lo - np.cumsum(count) + count, count)
        ids = np.sort(self.order[offset + np.arange(total)])
        self.local[faces] = np.arange(len(faces))
        a, b = self.local[self.f1[ids]], self.local[self.f2[ids]]
        self.local[faces] = -1
        keep = (b >= 0) & joined[self.edge[ids]]
        return ids[keep], a[keep], b[keep]


def _connected_parts(faces, links, joined, m, index: _LinkIndex | None = None):
    """The connected parts (face sets) of the piece ``faces``, through its joined links."""
    return _connected_parts_many([faces], links, joined, m, index)[0]


def _connected_parts_many(pieces, links, joined, m, index: _LinkIndex | None = None):
    """``_connected_parts`` of each of the disjoint ``pieces``, all in one pass: a list of each
    piece's parts, ordered by their first face in the piece, faces in piece order."""
    if any(len(p) == 0 for p in pieces):
        full = [i for i, p in enumerate(pieces) if len(p)]
        parts = dict(zip(full, _connected_parts_many([pieces[i] for i in full], links, joined, m, index)))
        return [parts.get(i, []) for i in range(len(pieces))]
    if not pieces:
        return []
    index = index or _LinkIndex(links, m)
    faces = np.concatenate(pieces)
    _, a, b = index.inside(faces, joined)
    sizes = np.array([len(p) for p in pieces])
    piece = np.repeat(np.arange(len(pieces)), sizes)
    same = piece[a] == piece[b]  # the pieces are disjoint: a link between two is not theirs
    k, lab = _components(len(faces), a[same], b[same])
    # labels follow the first node of each component, and pieces are contiguous: each piece's
    # parts get consecutive labels, in order of their first face
    order = np.argsort(lab, kind="stable")
    parts = [faces[p] for p in np.split(order, np.cumsum(np.bincount(lab, minlength=k))[:-1])]
    first_label = np.minimum.reduceat(lab, np.cumsum(sizes) - sizes)
    n_parts = np.diff(np.append(first_label, k))
    out, at = [], 0
    for p, n in zip(pieces, n_parts.tolist()):
        out.append([p] if n == 1 else parts[at:at + n])
        at += n
    return out


def _isolate_faces(faces, offenders, links, joined, m, index: _LinkIndex | None = None):
    """Cut every joined edge of the ``offenders`` faces within the piece ``faces``; return the
    piece's connected parts (each offender becomes an island of its own)."""
    index = index or _LinkIndex(links, m)
    ids, a, b = index.inside(faces, joined)
    off = np.isin(faces, offenders)
    joined[links.edge[ids[off[a] | off[b]]]] = False
    return _connected_parts(faces, links, joined, m, index)


def _crushed_region(V, F, piece, links, joined, degenerate, index, scale: float, max_share: float):
    """(f,) bool over a flipped piece's faces: the patches its layout crushes, around its
    flipped faces -- each flipped face and the faces joined to it whose UV/3D area scale is
    under ``scale`` x the piece's median, one ring of faces more -- or None when they hold
    more than ``max_share`` of the piece's faces (a limb the conformal map shrinks: a split
    across it, not a patch cut off, is the fix)."""
    faces, Fl, uv = piece[0], piece[1], piece[2]
    solid = ~degenerate[faces]
    s = _signed_areas(uv, Fl)
    if s[solid].sum() < 0:
        s = -s
    flipped = solid & ~(s > 0)
    if not flipped.any() or not np.isfinite(s[solid]).all():
        return None
    area = face_geometry(V, F[faces]).area
    ratio = np.where(solid, np.abs(s) / np.where(solid, area, 1.0), np.inf)
    low = flipped | (solid & (ratio < scale * np.median(ratio[solid]))) | ~solid
    _, a, b = index.inside(faces, joined)
    both = low[a] & low[b]
    k, lab = _components(len(faces), a[both], b[both])
    region = np.isin(lab, np.unique(lab[flipped]))
    core = region.copy()
    region[a[core[b]]] = True  # one ring more
    region[b[core[a]]] = True
    if region.sum() > max_share * len(faces) or region.all():
        return None
    return region


SPLIT_MIN_SHARE = 0.25


def _slit_wound_fans(piece, links, joined, degenerate, corner_link) -> int:
    """Cut one edge into the piece at each boundary vertex whose fan of faces winds past 2 pi
    in its layout (LSCM's free boundary folding over a concave corner): the edge in the middle
    of the fan, by angle, when it leads to an interior vertex. Updates ``joined``; returns the
    number of edges cut."""
    faces, Fl, uv = piece[0], piece[1], piece[2]
    solid = ~degenerate[faces]
    if not np.isfinite(uv[Fl[solid]]).all():
        return 0
    ang = _corner_angles(uv, Fl)
    ang = np.where(solid[:, None], ang, 0.0)
    total = np.bincount(Fl.reshape(-1), weights=ang.reshape(-1), minlength=len(uv))
    t = edge_topology(Fl)
    on_b = np.zeros(len(uv), dtype=bool)
    on_b[t.E[t.face_count == 1].reshape(-1)] = True
    cut = 0
    for v in np.flatnonzero(on_b & (total > 2 * np.pi * (1 + 1e-9))):
        fk = np.argwhere(Fl == v)  # (face, corner) at v
        nxt = {int(Fl[f, (k + 1) % 3]): (int(f), int(k)) for f, k in fk}  # keyed by p of (v, p, q)
        q_of = {int(Fl[f, (k + 2) % 3]) for f, k in fk}
        starts = [key for key in nxt if key not in q_of]  # p of the fan's first face
        if len(starts) != 1 or len(nxt) != len(fk):
            continue
        fan, p = [], starts[0]
        while p in nxt and len(fan) < len(fk):
            f, k = nxt[p]
            fan.append((f, k))
            p = int(Fl[f, (k + 2) % 3])
        if len(fan) != len(fk) or len(fan) < 2:
            continue
        run = np.cumsum([ang[f, k] for f, k in fan])
        j = min(int(np.searchsorted(run, run[-1] / 2)), len(fan) - 2)
        f, k = fan[j]
        if on_b[Fl[f, (k + 2) % 3]]:
            continue  # the middle edge runs to the boundary: cutting it would split the piece
        link = corner_link[3 * faces[f] + (k + 2) % 3]  # the half-edge q -> v of face f
        if link >= 0 and joined[links.edge[link]]:
            joined[links.edge[link]] = False
            cut += 1
    return cut


def _split_faces(V, F, faces, links, joined, seeds=(None, None), balance: bool = False,
                 index: _LinkIndex | None = None):
    """Split an island in two between two seed faces, along the level set of (graph distance
    over face centroids to the first seed - to the second): 0, or with ``balance`` the level
    nearest 0 that gives each side at least a quarter of the faces. Cuts the edges between the
    parts in ``joined``. Returns the parts' face sets.

    seeds: global face ids; a missing second seed is the face farthest from the first, a
    missing first seed the face farthest from an arbitrary one."""
    from scipy.sparse.csgraph import dijkstra as _dijkstra

    index = index or _LinkIndex(links, len(F))
    ids, a, b = index.inside(faces, joined)
    e_ids = links.edge[ids]

    def local(f):  # a global face id's position in the piece (-1: not in it)
        at = np.flatnonzero(faces == f)
        return int(at[0]) if len(at) else -1

    cen = V[F[faces]].mean(axis=1)
    w = np.linalg.norm(cen[a] - cen[b], axis=1)
    w = w + 1e-12 * (float(w.mean()) if len(w) else 0.0)  # no zero weights, whatever the units
    # exact path sums (ties.py): faces the geometry puts as far from both seeds are as far to
    # the bit, and the bisector puts them on one side whatever the machine's last bit
    w = exact_sum_costs(w)
    n = len(faces)
    G = weighted_graph(n, a, b, w)
    if seeds[0] is None:
        d0 = _dijkstra(G, indices=0)
        s0 = int(np.argmax(tie_key(np.where(np.isfinite(d0), d0, -1))))
    else:
        s0 = local(seeds[0])
    d1 = _dijkstra(G, indices=s0)
    if seeds[1] is None or local(seeds[1]) == s0:
        s1 = int(np.argmax(tie_key(np.where(np.isfinite(d1), d1, -1))))
    else:
        s1 = local(seeds[1])
    if s1 == s0:
        s1 = (s0 + 1) % n
    d2 = _dijkstra(G, indices=s1)
    # the bisector of the two seeds (d1 = d2), with balance moved along d1 - d2 as far as it
    # takes for each side to get at least a quarter of the faces: the plain bisector can leave
    # a tenth of a body on one side where the faces are coarse, and peeling a tenth off per
    # round takes the repair ten rounds, not two or three
    both = np.isfinite(d1) & np.isfinite(d2)
    t = np.full(len(d1), np.inf)  # unreachable from s0: s1's side
    t[np.isfinite(d1) & ~np.isfinite(d2)] = -np.inf
    t[both] = d1[both] - d2[both]
    level = 0.0
    if balance and both.any():
        # quantiles over the faces reachable from both (infinite ones would make them NaN)
        lo, hi = np.quantile(t[both], [SPLIT_MIN_SHARE, 1 - SPLIT_MIN_SHARE])
        level = float(np.clip(0.0, lo, hi))
    side = t > level  # True: nearer s1
    side[s0], side[s1] = False, True
    joined[e_ids[side[a] != side[b]]] = False
    # ties in distance can leave a half in several pieces: return connected parts
    same = side[a] == side[b]
    k, lab = _components(n, a[same], b[same])
    order = np.argsort(lab, kind="stable")
    cuts = np.cumsum(np.bincount(lab, minlength=k))[:-1]
    return [faces[p] for p in np.split(order, cuts)]
