"""A small vectorised scanline rasteriser for UV layouts (numpy only).

Used to measure UV overlap (how many triangles cover each pixel centre) and to draw previews.
Pixel (i, j) has its centre at (i + 0.5, j + 0.5). A triangle covers the centres of row j whose
y lies in [ymin, ymax) and, along the row, whose x lies in [x_left, x_right): the classic
half-open fill rule. Edge crossings are computed with each edge's endpoints in a canonical
order, so two triangles that share an edge get bit-identical crossings and never both claim a
centre on it: a flat, non-overlapping layout covers every centre at most once.

The work is proportional to the number of (triangle, row) spans, not pixels.
"""

from __future__ import annotations

import numpy as np

_SPAN_BUDGET = 2_000_000  # (triangle, row) pairs handled per chunk


def layout_transform(uv_points: np.ndarray, resolution: int, margin: float = 0.0):
    """Square frame mapping UV points into pixel space [0, resolution)^2.

    Returns (origin (2,), scale) with pixel = (uv - origin) * scale. y is up in UV; callers
    flip rows when they draw an image.
    """
    pts = np.asarray(uv_points).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) == 0:
        return np.zeros(2), 1.0
    lo = pts.min(axis=0)
    hi = pts.max(axis=0)
    side = float(max(hi[0] - lo[0], hi[1] - lo[1]))
    if side <= 0:
        side = 1.0
    side *= 1.0 + 2 * margin
    centre = (lo + hi) / 2
    return centre - side / 2, resolution / side


def _edge_table(tri_px):
    """Each triangle's edges k -> k+1 in canonical order (lower endpoint first): per edge k a
    tuple of (t,) arrays -- that endpoint (sx, sy), the upper one's y (ty), and dx/dy. An edge
    is active on rows with sy <= y < ty (half-open), where it crosses at x = sx + (y - sy) * dx/dy.
    (Flat (t,) arrays, not (t, 3): gathering and comparing whole columns is several times faster
    than numpy's row-wise work on length-3 rows.)"""
    table = []
    for k in range(3):
        ax, ay = tri_px[:, k, 0], tri_px[:, k, 1]
        bx, by = tri_px[:, (k + 1) % 3, 0], tri_px[:, (k + 1) % 3, 1]
        swap = (ay > by) | ((ay == by) & (ax > bx))
        sx = np.where(swap, bx, ax)
        sy = np.where(swap, by, ay)
        tx = np.where(swap, ax, bx)
        ty = np.where(swap, ay, by)
        with np.errstate(invalid="ignore", divide="ignore"):
            slope = (tx - sx) / (ty - sy)
        table.append((sx, sy, ty, slope))
    return table


# twice the pixel-space area under which a triangle covers no pixel centre (see spans)
SLIVER_PX2 = 1e-9


def spans(tri_px: np.ndarray, resolution: int):
    """Covered pixel runs of each triangle, row by row.

    tri_px (t, 3, 2) triangles in pixel coordinates. Yields chunks of
    (triangle index (s,), row (s,), first column (s,), end column (s,) exclusive), non-empty
    runs only. Zero-area (twice the area under SLIVER_PX2 pixels) and non-finite triangles cover
    nothing.
    """
    tri_px = np.asarray(tri_px, dtype=np.float64)
    t = len(tri_px)
    if t == 0:
        return
    ys = tri_px[:, :, 1]
    valid = np.isfinite(tri_px).all(axis=(1, 2))
    # a sliver of next to no area (a zero-area face laid along an edge, off it by rounding)
    # covers nothing either: it could only catch the centres its edge passes through exactly,
    # which the face beside it owns (a 45-degree edge through a row of centres: 1 px of
    # "overlap" on a square and a face laid on its diagonal)
    with np.errstate(invalid="ignore", over="ignore"):
        e1, e2 = tri_px[:, 1] - tri_px[:, 0], tri_px[:, 2] - tri_px[:, 0]
        valid &= np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) > SLIVER_PX2
    r0 = np.ceil(np.where(valid, ys.min(axis=1), 0) - 0.5).astype(np.int64)
    r1 = np.ceil(np.where(valid, ys.max(axis=1), 0) - 0.5).astype(np.int64)  # exclusive
    r0 = np.clip(r0, 0, resolution)
    r1 = np.clip(r1, 0, resolution)
    rows = np.where(valid, np.maximum(r1 - r0, 0), 0)
    edges = _edge_table(tri_px)
    cum = np.cumsum(rows)
    begin = 0
    while begin < t:
        base = cum[begin - 1] if begin else 0
        end = int(np.searchsorted(cum, base + _SPAN_BUDGET, side="right"))
        end = min(max(end, begin + 1), t)
        idx = np.arange(begin, end)
        begin = end
        n = rows[idx]
        total = int(n.sum())
        if total == 0:
            continue
        tri = np.repeat(idx, n)
        row = r0[tri] + (np.arange(total) - np.repeat(np.cumsum(n) - n, n))
        cy = row + 0.5
        # the edges' canonical form is per triangle (computed once), the crossings per row;
        # an inactive edge is out of the min and max (a NaN crossing leaves its row unfilled)
        xl = xr = None
        for sx, sy, ty, slope in edges:
            sy_r = sy[tri]
            active = (sy_r <= cy) & (cy < ty[tri])
            with np.errstate(invalid="ignore", over="ignore"):
                x = sx[tri] + (cy - sy_r) * slope[tri]
            lo, hi = np.where(active, x, np.inf), np.where(active, x, -np.inf)
            xl = lo if xl is None else np.minimum(xl, lo)
            xr = hi if xr is None else np.maximum(xr, hi)
        ok = np.isfinite(xl) & np.isfinite(xr)
        c0 = np.clip(np.ceil(np.where(ok, xl, 0) - 0.5), 0, resolution).astype(np.int64)
        c1 = np.clip(np.ceil(np.where(ok, xr, 0) - 0.5), 0, resolution).astype(np.int64)
        keep = ok & (c1 > c0)
        yield tri[keep], row[keep], c0[keep], c1[keep]


def coverage_counts(tri_px: np.ndarray, resolution: int) -> np.ndarray:
    """(resolution, resolution) int32 grid: how many triangles cover each pixel centre."""
    R = resolution
    diff = np.zeros(R * (R + 1), dtype=np.int64)
    for _, row, c0, c1 in spans(tri_px, R):
        diff += np.bincount(row * (R + 1) + c0, minlength=diff.size)
        diff -= np.bincount(row * (R + 1) + c1, minlength=diff.size)
    return np.cumsum(diff.reshape(R, R + 1), axis=1)[:, :R].astype(np.int32)


def face_id_image(tri_px: np.ndarray, resolution: int) -> np.ndarray:
    """(resolution, resolution) int64 grid of the triangle covering each centre (-1 = none).

    Row 0 is y in [0, 1). Where triangles overlap, the later one wins.
    """
    R = resolution
    img = np.full(R * R, -1, dtype=np.int64)
    for tri, row, c0, c1 in spans(tri_px, R):
        n = c1 - c0
        total = int(n.sum())
        off = np.arange(total) - np.repeat(np.cumsum(n) - n, n)
        col = np.repeat(c0, n) + off
        img[np.repeat(row, n) * R + col] = np.repeat(tri, n)
    return img.reshape(R, R)
