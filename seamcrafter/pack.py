"""Pack flattened UV islands into the unit square without overlap.

Each island is scaled so its UV area equals its 3D area -- one texel density for the whole
mesh -- then rotated so its smallest-area bounding rectangle is axis-aligned and lying flat,
then placed by shelf packing (tallest first). The shelf width is chosen among a few
candidates to make the layout as square as possible, and the result is scaled uniformly into
[0, 1]^2. Rectangles never overlap, so islands that don't overlap themselves never overlap
each other.
"""

from __future__ import annotations

import numpy as np


def min_area_rotation(points: np.ndarray) -> np.ndarray:
    """2x2 rotation that makes the minimum-area bounding rectangle of points (k, 2) axis-aligned
    with its longer side along x."""
    pts = points[np.isfinite(points).all(axis=1)]
    if len(pts) < 3:
        return np.eye(2)
    try:
        from scipy.spatial import ConvexHull

        hull = pts[ConvexHull(pts).vertices]
    except Exception:  # collinear or coincident points
        return np.eye(2)
    edges = np.roll(hull, -1, axis=0) - hull
    ang = np.arctan2(edges[:, 1], edges[:, 0])
    c, s = np.cos(ang), np.sin(ang)
    # rotate by -ang so each hull edge in turn lies along x; measure the bounding box
    xr = hull[None, :, 0] * c[:, None] + hull[None, :, 1] * s[:, None]
    yr = -hull[None, :, 0] * s[:, None] + hull[None, :, 1] * c[:, None]
    w = xr.max(1) - xr.min(1)
    h = yr.max(1) - yr.min(1)
    k = int(np.argmin(w * h))
    R = np.array([[c[k], s[k]], [-s[k], c[k]]])
    if h[k] > w[k]:  # lie flat: longer side horizontal
        R = np.array([[0.0, 1.0], [-1.0, 0.0]]) @ R
    return R


def _shelf(sizes: np.ndarray, width: float, gap: float):
    """Shelf-pack rectangles sizes (k, 2), tallest first; returns lower-left corners and extent."""
    order = np.argsort(-sizes[:, 1], kind="stable")
    pos = np.zeros_like(sizes)
    x = y = shelf_h = 0.0
    used_w = 0.0
    for i in order:
        w, h = sizes[i]
        if x > 0 and x + w > width:
            y += shelf_h + gap
            x = 0.0
            shelf_h = 0.0
        pos[i] = (x, y)
        x += w + gap
        used_w = max(used_w, x - gap)
        shelf_h = max(shelf_h, h)
    return pos, used_w, y + shelf_h


def pack_islands(islands, gap: float = 0.004, rotate: bool = True, rotations: dict | None = None):
    """Lay out islands in [0, 1]^2.

    islands: list of (uv (k, 2), F (f, 3) local faces, area3d (f,)) -- a flattened island, its
    faces, and their 3D areas. Returns a list of packed uv arrays (k, 2), same order.
    ``gap`` is the space left between islands, as a fraction of the final square's side;
    ``rotate=False`` skips the bounding-rectangle rotation (a quicker, looser layout).
    ``rotations``: a dict kept between calls that pack many of the same islands again; each
    island's rotation is remembered by its uv array (the array is held, so it stays the same).
    """
    if not islands:
        return []
    placed = []
    sizes = []
    for uv, F, area3 in islands:
        a = uv[F[:, 1]] - uv[F[:, 0]]
        b = uv[F[:, 2]] - uv[F[:, 0]]
        area_uv = 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()
        a3 = float(np.sum(area3))
        s = np.sqrt(a3 / area_uv) if area_uv > 0 and a3 > 0 else 1.0
        p = (uv - np.nanmean(uv, axis=0)) * s
        if rotate:
            hit = rotations.get(id(uv)) if rotations is not None else None
            if hit is not None and hit[0] is uv:
                R = hit[1]
            else:
                R = min_area_rotation(p)  # of the rescaled points: the same as of uv's
                if rotations is not None:
                    rotations[id(uv)] = (uv, R)
            p = p @ R.T
        p = np.nan_to_num(p)
        lo = p.min(axis=0)
        p = p - lo
        placed.append(p)
        sizes.append(p.max(axis=0))
    sizes = np.asarray(sizes, dtype=np.float64)
    # islands that are lines or points still need a little room
    scale_ref = float(np.sqrt(np.sum(sizes[:, 0] * sizes[:, 1]))) or float(sizes.max()) or 1.0
    sizes = np.maximum(sizes, 1e-9 * scale_ref)
    g = gap * scale_ref * 1.1
    best = None
    base = np.sqrt(np.sum((sizes[:, 0] + g) * (sizes[:, 1] + g)))
    for f in (0.9, 1.0, 1.1, 1.25, 1.5):
        width = max(base * f, float(sizes[:, 0].max()))
        pos, W, H = _shelf(sizes, width, g)
        side = max(W, H)
        if best is None or side < best[0]:
            best = (side, pos)
    side, pos = best
    return [np.clip((p + o) / side, 0.0, 1.0) for p, o in zip(placed, pos)]
