"""The flattening maps unwrap chooses from: LSCM, ARAP, Tutte's embedding, the local untangling of
a few folds, hole filling; and the small measures they are judged by (signed areas, flips).

Each takes one piece as vertices (n, 3) and faces (f, 3) and returns UVs (n, 2), or None when
the solve fails; :mod:`seamcrafter.flatten` decides which to try, in what order.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp

from .metrics import face_geometry
from .topology import (
    edge_topology,
    weighted_graph,
)


def _corner_angles(uv, F) -> np.ndarray:
    """(f, 3) signed angle of each face's corners in the layout uv (n, 2) (negative where the
    face is flipped): summed around a vertex, how far its faces wind."""
    # column by column: numpy is slow on rows of length 2 and 3 (3-4x; the same bits)
    X, Y = uv[:, 0][F], uv[:, 1][F]
    out = np.empty(F.shape)
    for k in range(3):
        i, j, l = k, (k + 1) % 3, (k + 2) % 3
        ux, uy = X[:, j] - X[:, i], Y[:, j] - Y[:, i]
        wx, wy = X[:, l] - X[:, i], Y[:, l] - Y[:, i]
        out[:, k] = np.arctan2(ux * wy - uy * wx, ux * wx + uy * wy)
    return out


def _signed_areas(uv, F):
    # column by column (4x faster than gathering (f, 2) rows; the same bits)
    x, y = uv[:, 0], uv[:, 1]
    x0, y0 = x[F[:, 0]], y[F[:, 0]]
    return 0.5 * ((x[F[:, 1]] - x0) * (y[F[:, 2]] - y0) - (y[F[:, 1]] - y0) * (x[F[:, 2]] - x0))


def _n_flipped(uv, F):
    s = _signed_areas(uv, F)
    if not np.isfinite(s).all():
        return len(F)
    sign = 1.0 if s.sum() >= 0 else -1.0
    return int((s * sign <= 0).sum())


def _lscm(Vs, Fs):
    import igl

    b = _far_boundary_pair(Vs, Fs)
    d = float(np.linalg.norm(Vs[b[0]] - Vs[b[1]])) or 1.0
    try:
        uv, _ = igl.lscm(Vs, Fs, b, np.array([[0.0, 0.0], [d, 0.0]]))
    except Exception:
        return None
    uv = np.asarray(uv)
    if uv.shape != (len(Vs), 2) or not np.isfinite(uv).all() or np.abs(_signed_areas(uv, Fs)).sum() <= 0:
        return None
    return uv


# ARAP's working scale: each piece's mean edge length (a power of two keeps rescaling exact).
# Measured on the corpus against the mean edge at 1 (dynamics at full weight): median
# distortion 0.026 against 0.036, the same islands
ARAP_EDGE = 2.0**-8


def _arap(Vs, Fs, uv0, iterations, scale=None):
    """``iterations`` of ARAP from uv0 (n, 2); None when the solve fails.

    libigl's ARAP without pins needs its dynamics term (an inertia that keeps the global step
    well posed), whose weight against the elastic energy grows with the square of the mesh's
    units: in millimetres the iterations would barely move, in kilometres the term vanishes.
    So each piece is solved at a scale where its mean edge is ``ARAP_EDGE``, small enough for
    the inertia to be negligible, and scaled back: the same surface in other units gets the
    same layout, scaled. scale (n,): each vertex's piece's mean edge length (default: one
    piece, Fs's)."""
    import igl

    if scale is None:
        t = edge_topology(Fs)
        ell = np.linalg.norm(Vs[t.E[:, 0]] - Vs[t.E[:, 1]], axis=1)
        scale = np.full(len(Vs), float(ell.mean()) if len(ell) else 1.0)
    scale = (np.where(scale > 0, scale, 1.0) / ARAP_EDGE)[:, None]
    try:
        data = igl.ARAPData()
        data.with_dynamics = True
        data.max_iter = int(iterations)
        igl.arap_precomputation(np.ascontiguousarray(Vs / scale), Fs, 2, np.zeros(0, dtype=np.int32), data)
        uv = np.asarray(igl.arap_solve(np.zeros((0, 2)), data, np.ascontiguousarray(uv0 / scale))) * scale
    except Exception:
        return None
    if uv.shape != uv0.shape or not np.isfinite(uv).all():
        return None
    return uv


def _slim(Vs, Fs, uv0, iterations):
    """``iterations`` of SLIM (symmetric Dirichlet) from the flip-free uv0 (n, 2), which sets the
    scale (its area should match the surface's); None when the solve fails."""
    import igl

    try:
        data = igl.slim_precompute(np.asfortranarray(Vs), np.asfortranarray(Fs.astype(np.int32)),
                                   np.asfortranarray(uv0), igl.MappingEnergyType.SYMMETRIC_DIRICHLET,
                                   np.zeros(0, dtype=np.int32), np.zeros((0, 2)), 0.0)
        uv = np.asarray(igl.slim_solve(data, int(iterations)), dtype=np.float64)[:, :2]
    except Exception:
        return None
    return uv if uv.shape == uv0.shape and np.isfinite(uv).all() else None


def _far_boundary_pair(Vs, Fs):
    t = edge_topology(Fs)
    bv = np.unique(t.E[t.face_count == 1])
    if len(bv) < 2:
        bv = np.arange(len(Vs))
    a = bv[np.argmin(Vs[bv, 0] + Vs[bv, 1] + Vs[bv, 2])]
    b = bv[np.argmax(np.linalg.norm(Vs[bv] - Vs[a], axis=1))]
    if a == b:
        b = bv[0] if bv[0] != a else bv[-1]
    return np.array([a, b], dtype=np.int64)


def _tutte(Vs, Fs):
    """Uniform-weight Tutte embedding with the longest boundary loop on a circle."""
    import igl

    loop = np.asarray(igl.boundary_loop(Fs))
    if len(loop) < 3:
        return None
    n = len(Vs)
    seg = np.linalg.norm(Vs[np.roll(loop, -1)] - Vs[loop], axis=1)
    ang = 2 * np.pi * np.concatenate([[0], np.cumsum(seg)[:-1]]) / max(seg.sum(), 1e-300)
    r = np.sqrt(max(float(np.abs(face_geometry(Vs, Fs).area).sum()), 1e-300) / np.pi)
    fixed = np.zeros(n, dtype=bool)
    fixed[loop] = True
    uv = np.zeros((n, 2))
    uv[loop] = r * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    t = edge_topology(Fs)
    E = t.E
    A = weighted_graph(n, E[:, 0], E[:, 1], np.ones(len(E)))
    L = sp.diags(np.asarray(A.sum(axis=1)).ravel()) - A
    free = np.flatnonzero(~fixed)
    if len(free):
        from scipy.sparse.linalg import spsolve

        Lff = L[free][:, free].tocsc()
        rhs = -(L[free][:, loop] @ uv[loop])
        try:
            with warnings.catch_warnings():  # a singular system (not a disk) is handled below
                warnings.simplefilter("ignore")
                sol = spsolve(Lff, rhs)
        except Exception:
            return None
        uv[free] = np.asarray(sol).reshape(-1, 2)
    if not np.isfinite(uv).all():
        return None
    return uv


def _untangle(uv, Vs, Fs, max_share: float, rings=(2, 6)):
    """The layout uv (n, 2) of faces Fs (f, 3) over Vs (n, 3) with its flipped faces relaid: the vertices
    around them (a few rings of faces, growing until it works) placed by Tutte's uniform
    weights inside the ring of vertices that stay where they are. None when that leaves a face
    flipped or wildly stretched (``_sane_stretch``), or more than ``max_share`` of the faces
    flip (then it isn't a local fold).

    Tutte's embedding is flip-free when the fixed ring is convex; around a local fold it is
    usually close enough, and the result is checked, never assumed.
    """
    from scipy.sparse.linalg import spsolve

    bad = ~(_signed_areas(uv, Fs) > 0)
    if not bad.any() or bad.sum() > max(1, max_share * len(Fs)):
        return None
    n = len(uv)
    vf = sp.csr_matrix((np.ones(3 * len(Fs)), (Fs.reshape(-1), np.repeat(np.arange(len(Fs)), 3))),
                       shape=(n, len(Fs)))
    region = bad.copy()
    done = 0
    for r in rings:
        for _ in range(r - done):  # grow the region by one ring of faces
            verts = np.unique(Fs[region])
            region[vf[verts].indices] = True
        done = r
        # everything below is local to the region: the rest of the layout stays as it is
        faces = np.flatnonzero(region)
        verts, Fr = np.unique(Fs[faces], return_inverse=True)
        Fr = Fr.reshape(-1, 3)
        # vertices with a face outside the region stay fixed
        touching = vf[verts]
        outside = np.bincount(np.repeat(np.arange(len(verts)), np.diff(touching.indptr)),
                              weights=~region[touching.indices], minlength=len(verts)) > 0
        t = edge_topology(Fr)
        border = t.E[t.face_count == 1]
        on_boundary = np.zeros(len(verts), dtype=bool)  # of the piece (a region-only border
        on_boundary[border.reshape(-1)] = True          # edge has a fixed end: no matter)
        # interior vertices average all their neighbours; boundary vertices only their two
        # neighbours along the boundary (a fold of the free boundary is straightened, not
        # pulled in)
        A_in = weighted_graph(len(verts), t.E[:, 0], t.E[:, 1], np.ones(len(t.E)))
        A_b = weighted_graph(len(verts), border[:, 0], border[:, 1], np.ones(len(border)))
        A = (sp.diags(on_boundary.astype(float)) @ A_b + sp.diags((~on_boundary).astype(float)) @ A_in).tocsr()
        uv_r = uv[verts]
        # free: vertices whose faces are all in the region (on the boundary: a second try)
        for with_boundary in (False, True):
            free = np.flatnonzero(~outside & (with_boundary | ~on_boundary))
            if len(free) == 0 or (with_boundary and not on_boundary[free].any()):
                continue
            fixed_uv = uv_r.copy()
            fixed_uv[free] = 0.0
            Af = A[free]
            L = sp.diags(np.asarray(Af.sum(axis=1)).ravel()) - Af[:, free]
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    sol = np.asarray(spsolve(L.tocsc(), Af @ fixed_uv)).reshape(-1, 2)
            except Exception:
                return None
            out_r = uv_r.copy()
            out_r[free] = sol
            if np.isfinite(out_r).all() and (_signed_areas(out_r, Fr) > 0).all() and _sane_stretch(out_r, Vs[verts], Fr):
                out = uv.copy()
                out[verts] = out_r
                return out
    return None


def _filled_cached(Vs, Fs, cache):
    """``_filled``, computed once per piece (LSCM's and Tutte's fallbacks both want it)."""
    if "filled" not in cache:
        cache["filled"] = _filled(Vs, Fs)
        cache["holes"] = cache["filled"] is not None
    return cache["filled"]


def _filled(Vs, Fs):
    """The piece with its holes closed: every boundary loop but the longest gets a fan of faces
    around a new vertex at the loop's centroid. Returns (V (n + h, 3), F (f + k, 3)) with the
    piece's vertices and faces first, or None when there is one loop, the boundary isn't a set
    of simple loops, or a fill face would be degenerate."""
    import igl

    t = edge_topology(Fs)
    n_boundary = int((t.face_count == 1).sum())
    if n_boundary == 0:
        return None
    try:
        loops = [np.asarray(x, dtype=np.int64) for x in igl.boundary_loop_all(Fs)]
    except Exception:
        return None
    if len(loops) < 2 or sum(len(x) for x in loops) != n_boundary:
        return None
    allv = np.concatenate(loops)
    if len(np.unique(allv)) != len(allv) or any(len(x) < 3 for x in loops):
        return None
    perimeter = [float(np.linalg.norm(Vs[np.roll(x, -1)] - Vs[x], axis=1).sum()) for x in loops]
    outer = int(np.argmax(perimeter))
    n = len(Vs)
    half = set((Fs[:, [0, 1, 2]] * n + Fs[:, [1, 2, 0]]).reshape(-1).tolist())
    newV, newF = [], []
    for k, loop in enumerate(loops):
        if k == outer:
            continue
        c = n + len(newV)
        newV.append(Vs[loop].mean(axis=0))
        a, b = loop, np.roll(loop, -1)
        # a fill face runs each boundary edge the other way round from the face that owns it
        if int(a[0]) * n + int(b[0]) in half:
            newF.append(np.stack([b, a, np.full(len(a), c)], axis=1))
        else:
            newF.append(np.stack([a, b, np.full(len(a), c)], axis=1))
    Vf = np.vstack([Vs, np.array(newV)])
    fill = np.concatenate(newF)
    if face_geometry(Vf, fill).degenerate.any():
        return None
    return Vf, np.vstack([Fs, fill])


def _isometric_triangle(Vl, tri):
    p0, p1, p2 = Vl[tri]
    e1, e2 = p1 - p0, p2 - p0
    l1 = np.linalg.norm(e1)
    x = e2 @ e1 / l1 if l1 > 0 else 0.0
    y = np.linalg.norm(np.cross(e1, e2)) / l1 if l1 > 0 else 0.0
    return np.array([[0.0, 0.0], [l1, 0.0], [x, y]])


def _planar_projection(Vs):
    c = Vs - Vs.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    return c @ vt[:2].T


def _orient(uv, F):
    """Mirror a layout whose total signed area is negative (no mirrored islands)."""
    if _signed_areas(uv, F).sum() < 0:
        uv = uv.copy()
        uv[:, 0] *= -1
    return uv


def _place_leftovers(Vl, Fl, uv):
    """Place vertices used only by degenerate faces, on the segment of their face's others."""
    for _ in range(len(Vl)):
        missing = np.isnan(uv[:, 0])
        if not missing.any():
            return
        progress = False
        for f in Fl[missing[Fl].any(axis=1)]:
            known = [v for v in f if not np.isnan(uv[v, 0])]
            unknown = [v for v in f if np.isnan(uv[v, 0])]
            if len(known) == 2:
                a, b = known
                ab = Vl[b] - Vl[a]
                den = float(ab @ ab)
                for v in unknown:
                    s = float((Vl[v] - Vl[a]) @ ab / den) if den > 0 else 0.0
                    uv[v] = uv[a] + s * (uv[b] - uv[a])
                progress = True
            elif len(known) == 1:
                for v in unknown:
                    uv[v] = uv[known[0]]
                progress = True
        if not progress:
            uv[missing] = 0.0
            return


def _area_matched(uv, Vs, Fs):
    """uv scaled about its centroid so its total (unsigned) area equals the 3D area."""
    a_uv = float(np.abs(_signed_areas(uv, Fs)).sum())
    a_3d = float(face_geometry(Vs, Fs).area.sum())
    if a_uv <= 0 or a_3d <= 0:
        return uv
    c = uv.mean(axis=0)
    return c + (uv - c) * np.sqrt(a_3d / a_uv)


def _sane_stretch(uv, Vs, Fs, limit: float = 1e3) -> bool:
    """False for a broken solve: some face stretched over ``limit`` times (after matching the
    layout's area to the surface's), e.g. one vertex flung far away."""
    from .metrics import jacobians, singular_values

    geo = face_geometry(Vs, Fs)
    ok = ~geo.degenerate
    if not ok.any():
        return True
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        s1, s2, _ = singular_values(jacobians(geo, _area_matched(uv, Vs, Fs)[Fs]))
        worst = np.nanmax(np.where(ok, np.maximum(s1, 1.0 / np.maximum(s2, 1e-300)), 0.0))
    return bool(np.isfinite(worst) and worst < limit)


def _planar_layout(Vs, Fs, cos_tol: float = 1e-7):
    """Exact isometric layout of a flat island (all normals within ~0.03 deg): its projection
    onto its own plane. None if the island is not flat or the projection folds."""
    n = np.cross(Vs[Fs[:, 1]] - Vs[Fs[:, 0]], Vs[Fs[:, 2]] - Vs[Fs[:, 0]])
    total = n.sum(axis=0)
    norm = np.linalg.norm(total)
    lengths = np.linalg.norm(n, axis=1)
    if norm <= 0 or (lengths <= 0).any():
        return None
    axis = total / norm
    if ((n @ axis) / lengths < 1.0 - cos_tol).any():
        return None
    helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    uv = np.stack([Vs @ u, Vs @ v], axis=1)
    return uv if _n_flipped(uv, Fs) == 0 and _signed_areas(uv, Fs).sum() > 0 else None
