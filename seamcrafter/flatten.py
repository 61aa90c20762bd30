"""Flattening each island: unwrap's step 3, and the cascade of fallbacks.

Many pieces are solved at once as one block-diagonal system (:func:`_flatten_pieces`); a piece
that flips, stretches wildly or smears its texture goes down :data:`FLATTEN_LEVELS` (ARAP,
LSCM, LSCM untangled, LSCM with holes filled, Tutte + SLIM, Tutte) until a map is flip-free and
sane (:func:`_flatten_solid`). T-junction slivers are closed into the surface around them
(:func:`_solve_faces`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .metrics import face_geometry
from .solvers import (
    _arap,
    _area_matched,
    _filled_cached,
    _isometric_triangle,
    _lscm,
    _n_flipped,
    _orient,
    _place_leftovers,
    _planar_layout,
    _planar_projection,
    _sane_stretch,
    _signed_areas,
    _tutte,
    _untangle,
)
from .topology import (
    _components,
    edge_topology,
)

if TYPE_CHECKING:
    from .unwrap import FlatIslands, UnwrapOptions


def _flatten_piece(V, faces, wedge_of_corner, wedge_vertex, degenerate, opt, level=0, cache=None):
    """Flatten the island made of ``faces`` starting at FLATTEN_LEVELS[level].

    Returns (faces, Fl, uv_l, used_fallback, n_flipped, level)."""
    w_local, Fl = np.unique(wedge_of_corner[faces], return_inverse=True)
    Fl = Fl.reshape(-1, 3)
    Vl = V[wedge_vertex[w_local]]
    uv_l, fell_back = _flatten_island(Vl, Fl, degenerate[faces], opt, level, cache)
    solid = Fl[~degenerate[faces]]
    flipped = _n_flipped(uv_l, solid) if len(solid) else 0
    return faces, Fl, uv_l, fell_back, flipped, level


def _reusable(V, pieces, wedge_of_corner, wedge_vertex, reuse: FlatIslands, opt):
    """({index in pieces: reuse's piece tuple} for pieces of ``reuse`` that are still there with
    the same faces, cut so that the layout still fits (corners on one wedge now had one UV then),
    flip-free (and, with fallbacks, not wildly stretched); the same for those that are there but
    flip: their layout is the fallback cascade's first solve. A checked ``reuse`` is kept
    whatever flattening made it, and not checked for stretch again."""
    def key(faces):
        return (len(faces), int(faces[0]), int(faces[-1]), int(faces.sum())) if len(faces) else None

    prev = {key(x[0]): x for x in reuse.pieces if reuse.checked or (not x[3] and x[5] == 0)}
    kept, flipped = {}, {}
    for i, faces in enumerate(pieces):
        x = prev.get(key(faces))
        if x is None or not np.array_equal(x[0], faces):
            continue
        w_local, Fl = np.unique(wedge_of_corner[faces], return_inverse=True)
        Fl = Fl.reshape(-1, 3)
        if not np.array_equal(Fl, x[1]):
            # wedges numbered (or cut) otherwise: carry the layout over corner by corner
            corner = x[2][x[1]].reshape(-1, 2)
            uv = np.empty((len(w_local), 2))
            uv[Fl.reshape(-1)] = corner
            if not np.array_equal(uv[Fl.reshape(-1)], corner):
                continue  # two corners on one wedge now had two UVs then: glued since
            x = (x[0], Fl, uv, *x[3:])
        (kept if x[4] == 0 else flipped)[i] = x
    if opt.fallbacks and kept and not reuse.checked:
        # the cascade would not have kept an insane layout: check it as _flatten_pieces does
        idx = list(kept)
        uv = np.concatenate([kept[i][2] for i in idx])
        nw = np.cumsum([0] + [len(kept[i][2]) for i in idx])
        Fl = np.concatenate([kept[i][1] + nw[k] for k, i in enumerate(idx)])
        Vw = np.concatenate([V[wedge_vertex[np.unique(wedge_of_corner[pieces[i]])]] for i in idx])
        fp = np.repeat(np.arange(len(idx)), [len(kept[i][1]) for i in idx])
        sane = _sane_stretch_grouped(uv, Vw, Fl, fp, len(idx))
        kept = {i: kept[i] for k, i in enumerate(idx) if sane[k]}
    return kept, flipped


def _flatten_pieces(V, pieces, wedge_of_corner, wedge_vertex, degenerate, opt, level=0):
    """``_flatten_piece`` for many pieces at once: [(faces, Fl, uv_l, used_fallback, n_flipped,
    level)] in the order of ``pieces``.

    Pieces share no wedge, so LSCM (and ARAP from it) of all of them is one block-diagonal
    system: one solve instead of one per piece, whose per-call overhead dominates on meshes
    made of many small parts. Each block is pinned as ``_lscm`` pins a piece alone, so the
    result is the same. Pieces the batch can't take (no solid face, solid faces in several
    parts, a failed solve) and, with ``opt.fallbacks``, pieces that flip or stretch wildly go
    through ``_flatten_piece`` (which reuses the batch's solve as its first attempt).
    """

    out = [None] * len(pieces)
    first = level if opt.method == "arap" else max(level, 1)
    if len(pieces) == 0:
        return []
    sizes = np.array([len(f) for f in pieces], dtype=np.int64)
    if first > 1 or sizes.sum() == 0:
        return [_flatten_piece(V, f, wedge_of_corner, wedge_vertex, degenerate, opt, level) for f in pieces]
    P = len(pieces)
    faces = np.concatenate(pieces)
    face_piece = np.repeat(np.arange(P), sizes)
    # wedges numbered piece by piece, each piece's in increasing wedge id: exactly the local
    # numbering _flatten_piece gives it (np.unique), offset by the piece's first wedge
    w_all, Fw = np.unique(wedge_of_corner[faces], return_inverse=True)
    Fw = Fw.reshape(-1, 3)
    w_piece = np.empty(len(w_all), dtype=np.int64)
    w_piece[Fw.reshape(-1)] = np.repeat(face_piece, 3)
    order = np.lexsort((w_all, w_piece))
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    Fw = rank[Fw]
    w_piece = w_piece[order]
    Vw = V[wedge_vertex[w_all[order]]]
    w_start = np.concatenate([[0], np.cumsum(np.bincount(w_piece, minlength=P))])
    f_start = np.concatenate([[0], np.cumsum(sizes)])
    deg = degenerate[faces]

    # the faces solved for (the solid, non-degenerate ones, T-junctions closed: _solve_faces)
    # of the pieces the batch takes: one part each
    S, S_src, junctions = _solve_faces(Vw, Fw, deg)
    S_piece = face_piece[S_src]
    ok = np.bincount(S_piece, minlength=P) > 0
    Fs = S[ok[S_piece]]
    n_w = len(Vw)
    if len(Fs):
        _, comp = _components(n_w, np.concatenate([Fs[:, 0], Fs[:, 1]]), np.concatenate([Fs[:, 1], Fs[:, 2]]))
        used = np.zeros(n_w, dtype=bool)
        used[Fs.reshape(-1)] = True
        pc = np.unique(w_piece[used] * (n_w + 1) + comp[used])
        ok &= np.bincount(pc // (n_w + 1), minlength=P) <= 1
    uv_w = np.full((n_w, 2), np.nan)
    lscm_w = arap_w = None
    if ok.any():
        Fs, sp_face = S[ok[S_piece]], S_piece[ok[S_piece]]
        pins, ok = _batch_pins(Vw, Fs, w_piece, ok)
        Fs, sp_face = S[ok[S_piece]], S_piece[ok[S_piece]]
    if ok.any():
        pin_of = np.full((P, 2), -1, dtype=np.int64)
        pin_of[w_piece[pins[:, 0]]] = pins
        lscm_w = _lscm_blocks(Vw, Fs, sp_face, pin_of, np.flatnonzero(ok))
        s = _signed_areas(lscm_w, Fs)
        bad_p = np.bincount(sp_face[~np.isfinite(s)], minlength=P) > 0
        area_abs = np.bincount(sp_face, weights=np.where(np.isfinite(s), np.abs(s), 0.0), minlength=P)
        ok &= ~bad_p & (area_abs > 0)
        Fs, sp_face = S[ok[S_piece]], S_piece[ok[S_piece]]
        uv_w = lscm_w.copy()
        if first == 0 and opt.arap_iterations > 0 and len(Fs):
            sv = np.unique(Fs)
            Fs_l = np.searchsorted(sv, Fs)
            start = _area_matched_grouped(lscm_w[sv], Vw[sv], Fs_l, sp_face, w_piece[sv], P)
            # each piece at its own scale, as alone (its mean edge length)
            t = edge_topology(Fs_l)
            ell = np.linalg.norm(Vw[sv][t.E[:, 0]] - Vw[sv][t.E[:, 1]], axis=1)
            e_piece = w_piece[sv][t.E[:, 0]]
            mean_edge = np.bincount(e_piece, weights=ell, minlength=P) / np.maximum(np.bincount(e_piece, minlength=P), 1)
            conformal = np.zeros(P, dtype=bool)
            if opt.conformal_max_area_distortion is not None:
                conformal = ok & (_area_distortion_grouped(lscm_w, Vw, Fs, sp_face, P) <= opt.conformal_max_area_distortion)
            solve = ~conformal[w_piece[sv]]
            uv_a = lscm_w[sv].copy()
            if solve.any():
                keep_f = ~conformal[sp_face]
                if solve.all():
                    Vg, Fg, sg, scg = Vw[sv], Fs_l, start, mean_edge[w_piece[sv]]
                else:  # the pieces that need it, alone
                    gidx = np.flatnonzero(solve)
                    remap = np.full(len(sv), -1, dtype=np.int64)
                    remap[gidx] = np.arange(len(gidx))
                    Vg, Fg, sg, scg = Vw[sv][gidx], remap[Fs_l[keep_f]], start[gidx], mean_edge[w_piece[sv][gidx]]
                uv_g = _arap(Vg, Fg, sg, opt.arap_iterations, scale=scg)
                if uv_g is not None:
                    uv_a[solve] = uv_g
                else:
                    uv_a = None
            if uv_a is None:
                ok[:] = False  # per piece, as before, finds which piece broke the solve
            else:
                arap_w = np.full((n_w, 2), np.nan)
                arap_w[sv] = uv_a
                uv_w = arap_w.copy()
    if ok.any():
        _close_t_junctions(uv_w, junctions)
        # mirror pieces laid out clockwise; count flips; with fallbacks, check the stretch
        s = _signed_areas(uv_w, Fs)
        mirror = np.bincount(sp_face, weights=np.nan_to_num(s), minlength=P) < 0
        uv_w[:, 0] = np.where(mirror[w_piece], -uv_w[:, 0], uv_w[:, 0])
        s = np.where(mirror[sp_face], -s, s)
        flipped = np.bincount(sp_face, weights=(~(s > 0)).astype(float), minlength=P).astype(np.int64)
        if opt.fallbacks:
            sane = _sane_stretch_grouped(uv_w, Vw, Fs, sp_face, P)
            redo = ok & ((flipped > 0) | ~sane)
        else:
            redo = np.zeros(P, dtype=bool)
    leftover = np.bincount(w_piece[np.isnan(uv_w[:, 0])], minlength=P) > 0
    for p in range(P):
        f = pieces[p]
        if ok[p] and not redo[p]:
            Fl = Fw[f_start[p]:f_start[p + 1]] - w_start[p]
            uv_l = uv_w[w_start[p]:w_start[p + 1]].copy()
            if leftover[p]:
                _place_leftovers(Vw[w_start[p]:w_start[p + 1]], Fl, uv_l)
            n_flipped = int(flipped[p])
            if (level > 0 and opt.method == "arap" and opt.fallbacks and n_flipped == 0
                    and _texel_off(uv_l, Vw[w_start[p]:w_start[p + 1]], Fl) > opt.fallback_max_texel_off):
                # the repair's conformal retry of a piece ARAP laid over itself: flat and
                # flip-free, but smearing a texture over much of it -- counted as a fold, so
                # that the repair splits it and flattens the halves with ARAP again
                n_flipped = 1
            out[p] = (f, Fl, uv_l, False, n_flipped, level)
        else:
            cache = {}
            if ok[p]:  # the batch's solve is the cascade's first attempt: don't redo it
                sl = slice(w_start[p], w_start[p + 1])
                sv_p = np.unique(S[S_piece == p]) - w_start[p]
                if lscm_w is not None:
                    cache["lscm"] = lscm_w[sl][sv_p]
                if arap_w is not None:
                    cache["arap"] = arap_w[sl][sv_p]
            out[p] = _flatten_piece(V, f, wedge_of_corner, wedge_vertex, degenerate, opt, level, cache)
    return out


def _lscm_blocks(Vw, Fs, face_piece, pin_of, pieces):
    """LSCM of the listed pieces in one solve: (n, 2) UVs of the wedges Vw (n, 3), NaN where
    not solved. Fs (f, 3) solid faces, face_piece (f,) their pieces, pin_of (P, 2) each piece's
    two pinned wedges. A solve that fails (one singular piece is enough) is retried on each
    half of the pieces, so a bad piece costs log(P) solves and doesn't sink the others."""
    import igl

    out = np.full((len(Vw), 2), np.nan)
    todo = [np.asarray(pieces, dtype=np.int64)]
    want = np.zeros(len(pin_of), dtype=bool)
    while todo:
        group = todo.pop()
        want[:] = False
        want[group] = True
        Fg = Fs[want[face_piece]]
        if len(Fg) == 0:
            continue
        sv, Fl = np.unique(Fg, return_inverse=True)
        Fl = Fl.reshape(-1, 3)
        pins = pin_of[group]
        b = np.searchsorted(sv, pins.reshape(-1))
        d = np.linalg.norm(Vw[pins[:, 0]] - Vw[pins[:, 1]], axis=1)
        bc = np.zeros((len(b), 2))
        bc[1::2, 0] = np.where(d > 0, d, 1.0)
        try:
            uv, _ = igl.lscm(Vw[sv], Fl, b, bc)
            uv = np.asarray(uv, dtype=np.float64)
            solved = uv.shape == (len(sv), 2)
        except Exception:
            solved = False
        if solved:
            out[sv] = uv
        elif len(group) > 1:
            todo += [group[: len(group) // 2], group[len(group) // 2:]]
    return out


def _piece_area_ratios(uv, Vs, Fs, face_piece, P):
    """Per face of pieces laid out in uv (n, 2) over Vs (n, 3), Fs (f, 3), face_piece (f,) in
    0..P-1: (3D areas (f,), r (f,) the UV/3D area ratio relative to its piece's, each piece's 3D
    and UV area (P,), (P,)). A NaN UV area counts as zero."""
    a3 = face_geometry(Vs, Fs).area
    auv = np.nan_to_num(np.abs(_signed_areas(uv, Fs)))
    t3 = np.bincount(face_piece, weights=a3, minlength=P)
    tuv = np.bincount(face_piece, weights=auv, minlength=P)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (auv / tuv[face_piece]) / (a3 / t3[face_piece])
    return a3, r, t3, tuv


def _texel_off_grouped(uv, Vs, Fs, face_piece, P):
    """``_texel_off`` piece by piece: (P,) share of each piece's 3D area off 2x from its texel
    density (zero-UV-area faces are off; 1 for a piece with no area)."""
    a3, r, t3, tuv = _piece_area_ratios(uv, Vs, Fs, face_piece, P)
    off = ~((r >= 0.5) & (r <= 2.0)) & (a3 > 0)
    share = np.bincount(face_piece, weights=np.where(off, a3, 0.0), minlength=P)
    return np.where((t3 > 0) & (tuv > 0), share / np.maximum(t3, 1e-300), 1.0)


def _area_distortion_grouped(uv, Vs, Fs, face_piece, P):
    """(P,) each piece's area distortion as metrics.texel_stretch measures an island's: the
    area-weighted mean of max(r, 1/r) over its faces, r = (UV area / piece's UV area) / (3D
    area / piece's 3D area), clipped at 10 (inf for a piece with no area in UV or 3D)."""
    a3, r, t3, tuv = _piece_area_ratios(uv, Vs, Fs, face_piece, P)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.minimum(np.maximum(r, 1.0 / r), 10.0)
    d = np.where(np.isfinite(d), d, 10.0)
    mean = np.bincount(face_piece, weights=np.where(a3 > 0, d * a3, 0.0), minlength=P) / np.maximum(t3, 1e-300)
    return np.where((t3 > 0) & (tuv > 0), mean, np.inf)


def _batch_pins(Vw, Fs, w_piece, ok):
    """Two pinned vertices (p, 2) per piece, as ``_far_boundary_pair`` picks them for a piece
    alone: the boundary vertex with the least x + y + z, and the boundary vertex farthest from
    it (all the piece's vertices when it has under two on its boundary). Pieces whose two pins
    coincide are dropped from ``ok`` (returned updated)."""
    P = len(ok)
    t = edge_topology(Fs)
    used = np.zeros(len(Vw), dtype=bool)
    used[Fs.reshape(-1)] = True
    on_b = np.zeros(len(Vw), dtype=bool)
    on_b[t.E[t.face_count == 1].reshape(-1)] = True
    few = np.bincount(w_piece[on_b], minlength=P) < 2
    cand = np.flatnonzero(used & (on_b | few[w_piece]))
    cp = w_piece[cand]
    key = Vw[cand].sum(axis=1)
    o = np.lexsort((cand, key, cp))
    firsts = o[np.concatenate([[True], cp[o][1:] != cp[o][:-1]])]
    a_of = np.full(P, -1, dtype=np.int64)
    a_of[cp[firsts]] = cand[firsts]
    dist = np.linalg.norm(Vw[cand] - Vw[a_of[cp]], axis=1)
    o = np.lexsort((cand, -dist, cp))
    firsts = o[np.concatenate([[True], cp[o][1:] != cp[o][:-1]])]
    b_of = np.full(P, -1, dtype=np.int64)
    b_of[cp[firsts]] = cand[firsts]
    ok = ok & (a_of >= 0) & (b_of >= 0) & (a_of != b_of)
    return np.stack([a_of, b_of], axis=1)[ok], ok


def _area_matched_grouped(uv, Vs, Fs, face_piece, vert_piece, P):
    """``_area_matched`` piece by piece: each piece scaled about its centroid so its UV area
    equals its 3D area."""
    a_uv = np.bincount(face_piece, weights=np.abs(_signed_areas(uv, Fs)), minlength=P)
    a_3d = np.bincount(face_piece, weights=face_geometry(Vs, Fs).area, minlength=P)
    cnt = np.maximum(np.bincount(vert_piece, minlength=P), 1)
    c = np.stack([np.bincount(vert_piece, weights=uv[:, k], minlength=P) for k in range(2)], axis=1) / cnt[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where((a_uv > 0) & (a_3d > 0), np.sqrt(a_3d / a_uv), 1.0)
    return c[vert_piece] + (uv - c[vert_piece]) * f[vert_piece, None]


def _sane_stretch_grouped(uv_w, Vw, Fs, face_piece, P, limit: float = 1e3):
    """``_sane_stretch`` piece by piece: (P,) False where a face stretches over ``limit``."""
    from .metrics import jacobians, singular_values

    geo = face_geometry(Vw, Fs)
    vert_piece = np.zeros(len(Vw), dtype=np.int64)
    vert_piece[Fs.reshape(-1)] = np.repeat(face_piece, 3)
    uvm = _area_matched_grouped(np.nan_to_num(uv_w), Vw, Fs, face_piece, vert_piece, P)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        s1, s2, _ = singular_values(jacobians(geo, uvm[Fs]))
        worst = np.where(~geo.degenerate, np.maximum(s1, 1.0 / np.maximum(s2, 1e-300)), 0.0)
    worst = np.where(np.isfinite(worst), worst, np.inf)
    top = np.zeros(P)
    np.maximum.at(top, face_piece, worst)
    return top < limit


def _solve_faces(V, F, degenerate):
    """The faces (k, 3) a flattening solves for -- F's non-degenerate ones, every T-junction
    closed -- the face of F (k,) each came from, and the T-junctions closed: (j, 4) rows
    (m, a, b, y) and (j,) t, m at a + t (b - a) in 3D, y the far corner of the face across a-b.

    V (n, 3), F (m, 3), degenerate (m,) bool (faces degenerate in 3D: no solve can weigh them).
    A degenerate face (a, b, m) has its third vertex m on its longest edge a-b. Left out of the
    solve, it would leave a crack there: the face g = (b, a, y) across a-b on one side, the
    faces ending at m on the other, joined only at a and b -- a free boundary inside the
    surface, which a conformal map opens or folds over (100 such slivers took a 5,120-face
    sphere from 3 islands to 42: every fold is an overlap the repair splits). So g is split at m
    into (b, m, y) and (m, a, y) for the solve instead: the surface is whole again and m is
    laid out between a and b. g keeps its own corners in the layout (its UVs are a, b, y's),
    so a straight edge a-b in the layout: ``_close_t_junctions`` then puts m on it.

    Only clean T-junctions: each of the sliver's edges glued to exactly one other face, none of
    them degenerate, each g split once. Chains of slivers (the wine rack's runs of 2-3 along a
    slat) are left out of the solve as before: closed one by one they put some m far off its
    edge, and moving it back tore the faces around it (measured: distortion 0.029 -> 0.11).
    """
    F = np.asarray(F, dtype=np.int64)
    src = np.arange(len(F))
    none = (np.zeros((0, 4), dtype=np.int64), np.zeros(0))
    keep = ~degenerate
    if not degenerate.any():
        return F, src, none
    # half-edges of the faces touching a degenerate face's vertices (the only ones looked up)
    hot = np.zeros(int(F.max()) + 1, dtype=bool)
    hot[F[degenerate].reshape(-1)] = True
    near = np.flatnonzero(hot[F].any(axis=1))
    half, count = {}, {}
    for f, c in zip(near.tolist(), F[near].tolist()):
        for k in range(3):
            h = (c[k], c[(k + 1) % 3])
            half[h] = f
            count[h] = count.get(h, 0) + 1
    split, junctions, added, added_src = set(), [], [], []
    for d in np.flatnonzero(degenerate).tolist():
        c = F[d].tolist()
        across = []
        for k in range(3):
            h = (c[(k + 1) % 3], c[k])
            across.append(half.get(h) if count.get(h, 0) == 1 and count.get(h[::-1], 0) == 1 else None)
        if any(g is None or g == d or degenerate[g] for g in across) or len(set(c)) < 3:
            continue
        lens = [float(((V[c[(k + 1) % 3]] - V[c[k]]) ** 2).sum()) for k in range(3)]
        k = int(np.argmax(lens))
        a, b, m = c[k], c[(k + 1) % 3], c[(k + 2) % 3]
        g = across[k]
        if g in split:
            continue
        cg = F[g].tolist()
        j = cg.index(b)
        y = cg[(j + 2) % 3]
        if cg[(j + 1) % 3] != a or y == m:
            continue
        split.add(g)
        ab = V[b] - V[a]
        den = float(ab @ ab)
        junctions.append((m, a, b, y, float((V[m] - V[a]) @ ab / den) if den > 0 else 0.5))
        added += [(b, m, y), (m, a, y)]
        added_src += [g, g]
    if not split:
        return F[keep], src[keep], none
    keep[list(split)] = False
    S = np.concatenate([F[keep], np.array(added, dtype=np.int64)])
    J = np.array([j[:4] for j in junctions], dtype=np.int64)
    return S, np.concatenate([src[keep], np.array(added_src, dtype=np.int64)]), (J, np.array([j[4] for j in junctions]))


# how far a T-junction's middle vertex is laid off its edge, as a share of the edge: enough for
# the zero-area sliver to stay positive in float32 UVs, too little to change any measure
SLIVER_LIFT = 1e-4


def _close_t_junctions(uv, junctions) -> None:
    """Put each T-junction's middle vertex on the edge it lies on (``_solve_faces``), in place:
    uv (n, 2), junctions ((j, 4) rows (m, a, b, y), (j,) t): uv[m] = uv[a] + t (uv[b] - uv[a]),
    then ``SLIVER_LIFT`` x |ab| off the line, away from y.

    The face across a-b keeps a straight edge there in any layout, while the solve lays m out
    by its own faces, a little off that line: to one side the sliver opens (harmless), to the
    other the faces at m overlap the face across (measured: every island of a sphere with 100
    slivers overlapped). On the line nothing overlaps; a hair off it, away from the face
    across, the sliver keeps a positive orientation once positions and UVs are rounded to
    float32 (a GLB file), where it may no longer be degenerate (exactly on the line, a GLB of
    craft_speederd re-scored with one such face flipped)."""
    J, t = junctions
    if len(J) == 0:
        return
    m, a, b, y = J[:, 0], J[:, 1], J[:, 2], J[:, 3]
    ok = np.isfinite(uv[a]).all(axis=1) & np.isfinite(uv[b]).all(axis=1) & np.isfinite(uv[y]).all(axis=1)
    m, a, b, y, t = m[ok], a[ok], b[ok], y[ok], t[ok]
    ab = uv[b] - uv[a]
    left = np.stack([-ab[:, 1], ab[:, 0]], axis=1)  # ab turned left
    y_side = np.sign(ab[:, 0] * (uv[y, 1] - uv[a, 1]) - ab[:, 1] * (uv[y, 0] - uv[a, 0]))
    uv[m] = uv[a] + t[:, None] * ab - (SLIVER_LIFT * y_side)[:, None] * left


def _flatten_island(Vl, Fl, degenerate, opt: UnwrapOptions, level: int = 0, cache=None):
    """UVs (w, 2) for one island's local vertices, oriented counter-clockwise.

    Vl (w, 3), Fl (f, 3) local indices, degenerate (f,) faces degenerate in 3D (they are left
    out of the solve; their vertices are placed afterwards). Returns (uv, used_fallback).
    """
    uv = np.full((len(Vl), 2), np.nan)
    solid, _, junctions = _solve_faces(Vl, Fl, degenerate)
    if len(solid) == 0:
        # an island made only of degenerate faces: lay its points along its longest direction
        c = Vl - Vl.mean(axis=0)
        d = np.linalg.svd(c, full_matrices=False)[2][0] if len(Vl) > 1 else np.zeros(3)
        uv[:, 0] = c @ d
        uv[:, 1] = 0.0
        return uv, False
    used, Fs = np.unique(solid, return_inverse=True)
    Fs = Fs.reshape(-1, 3)
    Vs = Vl[used]
    fell_back = False
    if len(Fs) == 1:
        uvs = _isometric_triangle(Vs, Fs[0])
    else:
        uvs, fell_back = _flatten_solid(Vs, Fs, opt, level, cache)
    uv[used] = uvs
    _close_t_junctions(uv, junctions)
    if len(used) < len(Vl):
        _place_leftovers(Vl, Fl, uv)
    return uv, fell_back


# Flattening methods, tried in this order until one gives no flipped face. A piece that
# overlaps itself under ARAP is flattened again from LSCM on (see unwrap's repair loop).
FLATTEN_LEVELS = ("arap", "lscm", "lscm+untangled", "lscm+filled", "tutte+slim", "tutte")


def _flatten_solid(Vs, Fs, opt: UnwrapOptions, level: int = 0, cache=None):
    """UVs for a connected piece of non-degenerate faces; returns (uv, used_fallback)."""
    planar = _planar_layout(Vs, Fs)
    if planar is not None and level == 0:
        return planar, False
    first = level if opt.method == "arap" else max(level, 1)
    cache = {} if cache is None else cache  # solves already made for this piece, by level name
    if not opt.fallbacks:
        uv = _flatten_with(FLATTEN_LEVELS[first], Vs, Fs, opt, cache)
        if uv is not None and np.isfinite(uv).all():
            return _orient(uv, Fs), False
    for k in range(first, len(FLATTEN_LEVELS)):
        if FLATTEN_LEVELS[k].startswith("tutte") and not opt.tutte_fallbacks:
            break
        uv = _flatten_with(FLATTEN_LEVELS[k], Vs, Fs, opt, cache)
        if uv is not None and _n_flipped(uv, Fs) == 0 and _sane_stretch(uv, Vs, Fs):
            # fallbacks (Tutte's maps above all) are flip-free but can stretch a piece far more
            # than splitting it would: past the bar (_fallback_bar: fallback_max_distortion, or
            # the noise floor on a noisy surface, where split pieces would fold again) the
            # piece is left to the repair loop
            if k > first and _distortion(uv, Vs, Fs) > _fallback_bar(Vs, Fs, opt, cache, first):
                continue
            if k > first and opt.method == "arap" and _texel_off(uv, Vs, Fs) > opt.fallback_max_texel_off:
                # a fallback that keeps angles but not areas (Tutte's above all) smears a
                # texture over much of the piece: the repair splits the piece instead
                continue
            return _orient(uv, Fs), k > first
    # nothing is flip-free: the least bad layout we have, with at least one face flipped so
    # that the repair loop splits the piece
    tried = [uv for uv in (cache.get(n) for n in FLATTEN_LEVELS) if uv is not None]
    if tried:
        flipped = [uv for uv in tried if _n_flipped(uv, Fs) > 0]
        if flipped:
            return _orient(min(flipped, key=lambda uv: (not _sane_stretch(uv, Vs, Fs), _n_flipped(uv, Fs))), Fs), True
        return _flip_smallest(_orient(tried[0], Fs), Fs), True
    return _orient(_planar_projection(Vs), Fs), True


def _texel_off(uv, Vs, Fs) -> float:
    """Share of one piece's 3D area whose UV/3D area ratio is off 2x from the piece's
    (metrics.texel_stretch's texel_off_2x for the piece alone; zero-UV-area faces are off)."""
    a3 = face_geometry(Vs, Fs).area
    auv = np.abs(_signed_areas(uv, Fs))
    t3, tuv = float(a3.sum()), float(auv.sum())
    if not (t3 > 0 and tuv > 0):
        return 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (auv / tuv) / (a3 / t3)
    off = ~((r >= 0.5) & (r <= 2.0)) & (a3 > 0)
    return float(a3[off].sum() / t3)


def _fallback_bar(Vs, Fs, opt, cache, first) -> float:
    """The most distortion a fallback map may have: fallback_max_distortion, or, on a surface
    where the first solve itself is that distorted (noise: every piece folds somewhere and
    splitting can't get below the noise), fallback_max_ratio x the first solve's, up to
    fallback_noise_cap. The noise is the first solve's median face distortion: spread over the
    whole surface it is noise, piled on a few faces it is a collapse that splitting fixes.""" 
    first_uv = cache.get(FLATTEN_LEVELS[first])
    if first_uv is None or not np.isfinite(first_uv).all():
        return opt.fallback_max_distortion
    noise = _distortion(first_uv, Vs, Fs, median=True)
    if _rough(Vs, Fs):
        # on a rough surface the median at the piece's scale is no measure of the noise: a
        # sphere with 2% noise opened by a short cut spans decades of scale, and its median
        # face swung from 0.33 to 0.08 with the cut (one island, or 1,100). Each face at its
        # own scale it stays at 1.0. (Not on smooth pieces: there a collapsed limb, not
        # noise, is what makes faces anisotropic, and is split)
        noise = max(noise, _distortion(first_uv, Vs, Fs, median=True, local=True))
    noise = min(opt.fallback_max_ratio * noise, opt.fallback_noise_cap)
    return max(opt.fallback_max_distortion, noise)


# a piece is rough (noise, a scan) when the median angle between neighbouring faces is over
# this many degrees: 45 on a sphere with 2% radial noise, 34 with 1%; smooth bodies ~5-10
ROUGH_DIHEDRAL_DEG = 30.0


def _rough(Vs, Fs) -> bool:
    """Whether the median angle between the normals of neighbouring faces of the piece Vs (n, 3),
    Fs (f, 3) exceeds ROUGH_DIHEDRAL_DEG."""
    t = edge_topology(Fs)
    two, c1, c2 = t.manifold_pairs()
    if len(two) == 0:
        return False
    n = np.cross(Vs[Fs[:, 1]] - Vs[Fs[:, 0]], Vs[Fs[:, 2]] - Vs[Fs[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    cos = np.clip((n[c1 // 3] * n[c2 // 3]).sum(axis=1), -1.0, 1.0)
    return bool(np.median(cos) < np.cos(np.radians(ROUGH_DIHEDRAL_DEG)))


def _distortion(uv, Vs, Fs, median: bool = False, local: bool = False) -> float:
    """The paper's area-weighted |s1^2 - s2^2| of one piece's layout (scaled to its 3D area);
    with ``median``, the area-weighted median face's instead of the mean: what most of the
    surface has (noise spreads distortion everywhere; a collapse piles it on a few faces);
    with ``local``, each face at its own area scale (|s1^2 - s2^2| / (s1 s2) = |s1/s2 - s2/s1|):
    its anisotropy alone, whatever the map does to areas elsewhere."""
    from .metrics import jacobians, singular_values

    geo = face_geometry(Vs, Fs)
    ok = ~geo.degenerate
    if not ok.any():
        return 0.0
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        s1, s2, _ = singular_values(jacobians(geo, _area_matched(uv, Vs, Fs)[Fs]))
        d = np.abs(s1**2 - s2**2)
        if local:
            d = d / (s1 * s2)
    if median:
        d, w = np.nan_to_num(d[ok], nan=np.inf), geo.area[ok]
        o = np.argsort(d)
        c = np.cumsum(w[o])
        return float(d[o][min(int(np.searchsorted(c, c[-1] / 2)), len(o) - 1)])
    return float(np.nansum(np.where(ok, d * geo.area, 0.0)) / geo.area[ok].sum())


def _flip_smallest(uv, Fs):
    """A flip-free layout marked for splitting: the vertices of its most shrunken face are
    mirrored through that face's first edge (the repair loop splits from there)."""
    s = _signed_areas(uv, Fs)
    f = Fs[int(np.argmin(s))]
    uv = uv.copy()
    a, b, c = uv[f[0]], uv[f[1]], uv[f[2]]
    e = (b - a) / max(float(np.linalg.norm(b - a)), 1e-300)
    p = c - a
    uv[f[2]] = a + 2 * (p @ e) * e - p
    return uv


def _flatten_with(name, Vs, Fs, opt, cache):
    import igl

    if name in cache:
        return cache[name]
    uv = None
    if name == "lscm":
        uv = _lscm(Vs, Fs)
    elif name == "lscm+untangled":
        # a few flipped faces in an otherwise good map (slivers, a fold at one vertex): relaid
        # locally, the rest of the map kept -- far cheaper than splitting the piece, and no
        # extra island
        start = _flatten_with("lscm", Vs, Fs, opt, cache)
        if start is not None and np.isfinite(start).all():
            uv = _untangle(_orient(start, Fs), Vs, Fs, opt.untangle_max_share)
    elif name == "lscm+filled":
        # LSCM's free boundary folds most easily around holes: closed by fill faces (dropped
        # afterwards), they stay open and flat. Only worth a solve when there are holes.
        filled = _filled_cached(Vs, Fs, cache)
        uvf = _lscm(*filled) if filled is not None else None
        uv = None if uvf is None else uvf[: len(Vs)]
    elif name == "arap":
        start = _flatten_with("lscm", Vs, Fs, opt, cache)
        if (start is not None and opt.conformal_max_area_distortion is not None and np.isfinite(start).all()
                and _area_distortion_grouped(start, Vs, Fs, np.zeros(len(Fs), dtype=np.int64), 1)[0]
                <= opt.conformal_max_area_distortion):
            uv = start  # its conformal map keeps areas already (as _flatten_pieces decides)
        elif start is not None and opt.arap_iterations > 0:
            # ARAP's local-global iterations don't rescale well: started from a layout smaller
            # or larger than the surface they stall far from the isometry. Match areas first.
            uv = _arap(Vs, Fs, _area_matched(start, Vs, Fs), opt.arap_iterations)
        else:
            uv = start
    elif name == "tutte":
        # Tutte's embedding is a bijection only for a disk: holes are closed first (a fan
        # around a new vertex each), and their fill faces dropped afterwards
        filled = _filled_cached(Vs, Fs, cache)
        Vf, Ff = filled if filled is not None else (Vs, Fs)
        uvf = _tutte(Vf, Ff)
        cache["tutte_filled"] = (Vf, Ff, uvf)
        uv = None if uvf is None else uvf[: len(Vs)]
    elif name == "tutte+slim":
        # Tutte's embedding is flip-free on a disk; SLIM then lowers distortion keeping it so
        # (on the hole-filled piece: the fill faces keep holes from folding over the surface)
        start = _flatten_with("tutte", Vs, Fs, opt, cache)
        Vf, Ff, startf = cache["tutte_filled"]
        iterations = min(opt.slim_iterations, max(3, opt.slim_iterations * opt.slim_max_faces // max(len(Ff), 1)))
        # SLIM's few iterations take a Tutte map's distortion down by 2-3x, not more (measured
        # on makehuman pieces): from far past fallback_max_distortion it can't get under it, so
        # don't try (on a noisy surface the bare Tutte map may still pass the noise bar)
        if (start is not None and _n_flipped(startf, Ff) == 0 and opt.slim_iterations > 0
                and len(Ff) <= opt.slim_cap_faces
                and _distortion(start, Vs, Fs) <= 3 * opt.fallback_max_distortion):
            try:
                sd = igl.slim_precompute(
                    np.asfortranarray(Vf), np.asfortranarray(Ff.astype(np.int32)), np.asfortranarray(startf),
                    igl.MappingEnergyType.SYMMETRIC_DIRICHLET, np.zeros(0, dtype=np.int32), np.zeros((0, 2)), 0.0,
                )
                uv = np.asarray(igl.slim_solve(sd, iterations))[: len(Vs), :2]
                if not np.isfinite(uv).all():
                    uv = None
            except Exception:
                uv = None
    cache[name] = uv
    return uv
