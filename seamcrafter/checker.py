"""Checker renders: the mesh drawn in 3D with a checker texture through its UVs, seams as lines.

What an artist looks at first after an unwrap: where the squares stay square and the same size,
texel density holds; where they stretch, shrink or shear, a texture will too; the red lines are
where the texture is cut. Software rasterised with :func:`seamcrafter.raster.spans` (no GPU, no
display), orthographic, a z-buffer, flat Lambert shading lit from the viewer (both sides of a
face, so open meshes read too).

The checker's squares are sized on the surface, not in UV: one square is a 40th of the mesh's
bounding-box diagonal at the layout's mean texel density, whatever range its UVs span (a packed
[0, 1] layout and an artist's UDIM tiles look alike).
"""

from __future__ import annotations

import numpy as np

from .raster import spans

# (yaw, pitch) in degrees of the default views: a three-quarter view from the front left and
# from above, and the back right -- between them every side of a closed model shows once
DEFAULT_VIEWS = ((35.0, 20.0), (215.0, 20.0))
CHECKS_PER_DIAGONAL = 40
_LIGHT_SQUARE = np.array([236.0, 236.0, 236.0])
_DARK_SQUARE = np.array([64.0, 64.0, 74.0])
_NO_UV = np.array([200.0, 60.0, 160.0])  # faces without UVs: magenta, as a missing texture
_SEAM = np.array([230, 40, 40], dtype=np.uint8)
_BACKGROUND = np.array([24, 24, 28], dtype=np.uint8)


def view_rotation(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """(3, 3) rotation taking world coordinates (y up) to view coordinates: x right, y up, z
    towards the viewer. yaw turns the model about y (0: looking along -z at its front), pitch
    tilts the viewer up (positive: seen from above)."""
    a, b = np.radians(yaw_deg), np.radians(pitch_deg)
    turn = np.array([[np.cos(a), 0.0, -np.sin(a)], [0.0, 1.0, 0.0], [np.sin(a), 0.0, np.cos(a)]])
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(b), -np.sin(b)], [0.0, np.sin(b), np.cos(b)]])
    return tilt @ turn


def checker_size(V: np.ndarray, F: np.ndarray, uv: np.ndarray) -> float:
    """The side of one checker square in UV units: a 40th of the bounding-box diagonal, scaled by
    the layout's mean texel density sqrt(UV area / 3D area) over faces with UVs (1 if none)."""
    diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0))) if len(V) else 1.0
    e1, e2 = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    a3 = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    u1, u2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    auv = 0.5 * np.abs(u1[:, 0] * u2[:, 1] - u1[:, 1] * u2[:, 0])
    ok = np.isfinite(auv) & (a3 > 0)
    density = np.sqrt(auv[ok].sum() / a3[ok].sum()) if ok.any() and auv[ok].sum() > 0 else 1.0
    return max(diag, 1e-12) / CHECKS_PER_DIAGONAL * density


def render_view(V: np.ndarray, F: np.ndarray, uv: np.ndarray | None, seam_edges: np.ndarray | None = None,
                size: int = 512, yaw: float = 35.0, pitch: float = 20.0, square: float | None = None) -> np.ndarray:
    """(size, size, 3) uint8 image of the mesh V (n, 3), F (m, 3) seen from (yaw, pitch),
    textured with a checker through the per-corner uv (m, 3, 2) (None or NaN: magenta), the
    visible parts of seam_edges (k, 2) drawn in red. square: the checker square in UV units
    (default :func:`checker_size`). Row 0 is the top of the picture."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    m = len(F)
    uv = np.full((m, 3, 2), np.nan) if uv is None else np.asarray(uv, dtype=np.float64)
    R = int(size)
    img = np.empty((R, R, 3), dtype=np.uint8)
    img[:] = _BACKGROUND
    if m == 0:
        return img
    if square is None:
        square = checker_size(V, F, uv)
    # view space, the bounding sphere fitted into the picture with a margin
    P = (V - (V.min(axis=0) + V.max(axis=0)) / 2) @ view_rotation(yaw, pitch).T
    radius = float(np.linalg.norm(P, axis=1).max()) or 1.0
    s = 0.46 * R / radius
    xy = P[:, :2] * s + R / 2
    depth = P[:, 2] * s  # in pixels: towards the viewer is larger
    tri = xy[F]
    zbuf = np.full(R * R, -np.inf)
    face = np.full(R * R, -1, dtype=np.int64)
    bary = np.zeros((R * R, 2))
    for t, row, c0, c1 in spans(tri, R):
        n = c1 - c0
        total = int(n.sum())
        t = np.repeat(t, n)
        col = np.repeat(c0, n) + (np.arange(total) - np.repeat(np.cumsum(n) - n, n))
        row = np.repeat(row, n)
        b1, b2 = _barycentric(tri[t], col + 0.5, row + 0.5)
        z = depth[F[t, 0]] * (1 - b1 - b2) + depth[F[t, 1]] * b1 + depth[F[t, 2]] * b2
        pix = row * R + col
        # the nearest candidate per pixel in this chunk, then against what is drawn already
        o = np.lexsort((-z, pix))
        first = np.concatenate([[True], pix[o][1:] != pix[o][:-1]])
        o = o[first]
        win = z[o] > zbuf[pix[o]]
        o = o[win]
        zbuf[pix[o]], face[pix[o]] = z[o], t[o]
        bary[pix[o], 0], bary[pix[o], 1] = b1[o], b2[o]
    drawn = np.flatnonzero(face >= 0)
    f = face[drawn]
    b1, b2 = bary[drawn, 0], bary[drawn, 1]
    corner = uv[f]
    puv = corner[:, 0] * (1 - b1 - b2)[:, None] + corner[:, 1] * b1[:, None] + corner[:, 2] * b2[:, None]
    cells = np.floor(np.nan_to_num(puv, nan=0.0) / square).astype(np.int64)
    light = ((cells[:, 0] + cells[:, 1]) % 2) == 0
    colour = np.where(light[:, None], _LIGHT_SQUARE, _DARK_SQUARE)
    colour[~np.isfinite(puv).all(axis=1)] = _NO_UV
    # flat shading, lit from the viewer (and a little from above), both sides alike
    nrm = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    lamp = np.array([0.25, 0.45, 1.0]) / np.linalg.norm([0.25, 0.45, 1.0])
    shade = 0.3 + 0.7 * np.abs(nrm @ lamp)
    flat = img.reshape(-1, 3)
    flat[drawn] = np.clip(colour * shade[f][:, None], 0, 255).astype(np.uint8)
    if seam_edges is not None and len(seam_edges):
        hit = _visible_line_pixels(xy, depth, np.asarray(seam_edges, dtype=np.int64).reshape(-1, 2), zbuf, R)
        flat[hit] = _SEAM
    return img[::-1]  # raster rows go up, image rows go down


def _barycentric(tri: np.ndarray, x: np.ndarray, y: np.ndarray):
    """(b1, b2) of points (x, y) in triangles tri (s, 3, 2): p = a + b1 (b - a) + b2 (c - a)."""
    ax, ay = tri[:, 0, 0], tri[:, 0, 1]
    ux, uy = tri[:, 1, 0] - ax, tri[:, 1, 1] - ay
    vx, vy = tri[:, 2, 0] - ax, tri[:, 2, 1] - ay
    det = ux * vy - uy * vx
    det = np.where(det == 0, 1e-300, det)
    px, py = x - ax, y - ay
    return (px * vy - py * vx) / det, (ux * py - uy * px) / det


def _visible_line_pixels(xy, depth, edges, zbuf, R: int) -> np.ndarray:
    """Flat pixel indices of the segments ``edges`` (k, 2) of screen points xy (n, 2), depths
    (n,), that no nearer surface hides: sampled every half pixel, a sample shown where its depth
    is within 1.5 px of the z-buffer's at its pixel or at a neighbour's (an edge lies on the
    border of the faces beside it), drawn 2 px wide."""
    a, b = xy[edges[:, 0]], xy[edges[:, 1]]
    length = np.linalg.norm(b - a, axis=1)
    n = np.ceil(length * 2).astype(np.int64) + 1
    k = np.repeat(np.arange(len(edges)), n)
    t = (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(np.maximum(n - 1, 1), n)
    p = a[k] + (b[k] - a[k]) * t[:, None]
    z = depth[edges[k, 0]] * (1 - t) + depth[edges[k, 1]] * t
    col, row = np.floor(p[:, 0]).astype(np.int64), np.floor(p[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < R) & (row >= 0) & (row < R)
    col, row, z = col[inside], row[inside], z[inside]
    near = np.full(len(z), -np.inf)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            r2, c2 = np.clip(row + dr, 0, R - 1), np.clip(col + dc, 0, R - 1)
            near = np.maximum(near, zbuf[r2 * R + c2])
    seen = z >= near - 1.5
    row, col = row[seen], col[seen]
    out = [row * R + col, row * R + np.clip(col + 1, 0, R - 1), np.clip(row + 1, 0, R - 1) * R + col]
    return np.unique(np.concatenate(out))


def render_views(V, F, uv, seam_edges=None, size: int = 512, views=DEFAULT_VIEWS) -> list[np.ndarray]:
    """:func:`render_view` from each (yaw, pitch) of ``views``, one checker size for all."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    uvf = np.full((len(F), 3, 2), np.nan) if uv is None else np.asarray(uv, dtype=np.float64)
    square = checker_size(V, F, uvf)
    return [render_view(V, F, uvf, seam_edges, size, yaw, pitch, square) for yaw, pitch in views]
