"""Pack flattened UV islands into the unit square without overlap.

Each island is scaled so its UV area equals its 3D area -- one texel density for the whole
mesh -- then rotated so its smallest-area bounding rectangle is axis-aligned and lying flat.

- ``shelf`` (quick): the rectangles shelf-packed, tallest first, the shelf width chosen among a
  few candidates to make the layout as square as possible. Rectangles never overlap, so islands
  that don't overlap themselves never overlap each other.
- ``nest`` (the layouts predict and unwrap hand out): islands nest into each other's gaps. Each
  is rastered conservatively on a grid of about NEST_TEXELS texels across the layout (every
  point of it lies in a marked texel), and placed biggest first, turned by quarter turns, where
  its texels meet no texel taken (each island's grown by the gap): big islands rest on the
  skyline by their own shape, small ones go into the gaps left by their bounding box; the
  lowest place, then the leftmost. Texels never overlap, so again islands never overlap each
  other. Measured on predict's layouts of 24 corpus meshes: the median layout fills 0.48 of its
  square (shelf: 0.36), in a median 18 ms (shelf: 2 ms). Where it doesn't beat the shelf layout
  (a single island, a few boxes, more than NEST_MAX_ISLANDS islands), the shelf layout is kept.

Either way the result is scaled uniformly into [0, 1]^2.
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


def pack_islands(islands, gap: float = 0.004, rotate: bool = True, rotations: dict | None = None,
                 method: str = "shelf", texel: float | None = None, masks: list | None = None):
    """Lay out islands in [0, 1]^2.

    islands: list of (uv (k, 2), F (f, 3) local faces, area3d (f,)) -- a flattened island, its
    faces, and their 3D areas. Returns a list of packed uv arrays (k, 2), same order.
    ``gap`` is the space left between islands, as a fraction of the final square's side;
    ``rotate=False`` skips the bounding-rectangle rotation (a quicker, looser layout).
    ``rotations``: a dict kept between calls that pack many of the same islands again; each
    island's rotation is remembered by its uv array (the array is held, so it stays the same).
    ``method``: ``shelf`` or ``nest`` (see the module's docstring).
    ``texel``: the nest grid's texel side, in 3D units (default :func:`nest_texel` of the islands'
    area); ``masks``: per island, its texels on that grid as :func:`island_masks` gives them, or
    None (rastered here) -- masks made beforehand, elsewhere (a mesh's chunks, in parallel).
    """
    if method not in PACKINGS:
        raise ValueError(f"unknown packing {method!r} (one of {', '.join(PACKINGS)})")
    if not islands:
        return []
    placed, areas = [], []
    for uv, F, area3 in islands:
        p, a = _laid_flat(uv, F, area3, rotate, rotations)
        placed.append(p)
        areas.append(a)
    sizes = np.asarray([p.max(axis=0) for p in placed], dtype=np.float64)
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
    if method == "nest" and 1 < len(placed) <= NEST_MAX_ISLANDS:
        nested = _nest(placed, [F for _, F, _ in islands], float(np.sum(areas)), gap, texel, masks)
        if nested is not None and nested[0] < side:
            return nested[1]
    return [np.clip((p + o) / side, 0.0, 1.0) for p, o in zip(placed, pos)]


PACKINGS = ("shelf", "nest")
NEST_MAX_ISLANDS = 500  # more islands than this are shelf-packed: on a grid this coarse each is a few
# texels and the gaps cost more than nesting wins (the ship's 1,735: 0.32 either way, 0.8 s)
NEST_TEXELS = 224  # the grid across the layout islands are rastered on when nested
NEST_FILL = 0.6  # ... as if they would fill this share of it (sets the texel size)
NEST_RETRY = 0.15  # a layout further than this from square is nested again at another width
NEST_BIG_TURNS = 4  # quarter turns tried for a big island (small ones: 2)
NEST_TABLE_EVERY = 8  # small islands placed between two summed-area tables of the taken texels
NEST_BIG_TEXELS = 2000  # islands of more texels rest on the skyline by their shape; the rest fill gaps by their box
_TURNS = (np.eye(2), np.array([[0.0, -1.0], [1.0, 0.0]]), -np.eye(2), np.array([[0.0, 1.0], [-1.0, 0.0]]))


def nest_texel(total_area: float) -> float:
    """The side of a texel of the nest grid for islands of ``total_area`` (in 3D units): about
    NEST_TEXELS across the layout, as if they filled NEST_FILL of it."""
    return float(np.sqrt(total_area / NEST_FILL) / NEST_TEXELS)


def _laid_flat(uv, F, area3, rotate: bool = True, rotations: dict | None = None):
    """An island (uv (k, 2), F (f, 3), area3 (f,)) as pack_islands lays it out before placing
    it: (points (k, 2) scaled to its 3D area, turned (``rotate``: its minimum-area rectangle
    lying flat; ``rotations`` as pack_islands'), lower-left at 0; its area at that scale)."""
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
    p = p - p.min(axis=0)
    return p, (area_uv * s * s if np.isfinite(area_uv) else 0.0)


def island_masks(islands, texel: float, rotations: dict | None = None) -> list:
    """The texels of each island (uv, F, area3) on the nest grid of side ``texel``, laid out and
    turned as :func:`pack_islands` will lay it (with ``rotate``, its default, and the same
    ``rotations``): masks to hand to pack_islands(masks=, texel=), made where the islands are
    (each chunk of a mesh, in parallel) rather than where they are packed. [(mask, texel index
    of its [0, 0])], as ``_texel_masks`` gives them."""
    if not islands:
        return []
    points = [_laid_flat(uv, F, area3, True, rotations)[0] for uv, F, area3 in islands]
    if not _grid_holds(points, texel):
        # no grid holds these (a nearly collapsed island's box), so none holds all the islands
        # they are packed with: those are shelf-packed, and nothing is rastered here
        return [None] * len(islands)
    return [(M, lo) for M, lo in _texel_masks(points, [F for _, F, _ in islands], texel)]


def _grid_holds(points, h: float) -> bool:
    """Whether the nest grid of texel side h can hold the islands ``points``: islands whose
    boxes are far bigger than their areas (nearly collapsed ones: a zigzag strip's spanned 1e10
    texels) would need a grid too big to hold. (True for some islands if true for all of them.)"""
    box = np.array([p.max(axis=0) for p in points]) / h
    return bool(np.isfinite(box).all() and box.max() <= 8 * NEST_TEXELS
                and (box[:, 0] * box[:, 1]).sum() <= 16 * NEST_TEXELS ** 2)


def _nest(points, faces, total_area: float, gap: float, texel: float | None = None, masks: list | None = None):
    """The islands ``points`` (each (k, 2), at its rotation, lower-left at 0) with ``faces`` nested
    (module docstring): (side, [uv (k, 2) in [0, 1]^2]) -- side in the points' units, to
    compare with the shelf layout's -- or None (nothing to pack). texel, masks: as
    :func:`pack_islands`' (a mask given is not rastered again)."""
    if not total_area > 0:
        return None
    h = nest_texel(total_area) if texel is None else float(texel)  # a texel's side
    if not _grid_holds(points, h):  # shelves take them
        return None
    g = max(1, int(round(gap * NEST_TEXELS)))
    given = [None] * len(points) if masks is None else list(masks)
    todo = [i for i, x in enumerate(given) if x is None]
    for i, x in zip(todo, _texel_masks([points[i] for i in todo], [faces[i] for i in todo], h) if todo else []):
        given[i] = x
    masks = [_turned_masks(M, lo) for M, lo in given]
    areas = np.array([m[0][0].sum() for m in masks], dtype=np.float64)
    narrow = max(min(m[0][0].shape) for m in masks) + 2 * g
    order = np.argsort(-areas, kind="stable")
    W = max(narrow, int(np.ceil(np.sqrt(areas.sum() / 0.6))))  # (the masks fill about 0.6 of it)
    place, H = _nest_in(masks, order, W, g)
    # far from square: once more, as wide as the first was tall and wide; and an island longer
    # than the grid is wide stands on end and makes the layout tall: as wide as it is long
    longest = max(max(m[0][0].shape) for m in masks) + 2 * g
    widths = []
    if abs(H / W - 1) > NEST_RETRY:
        widths.append(max(narrow, int(round(np.sqrt(W * H)))))
    if W < longest <= 2 * W and H > 1.05 * W:
        widths.append(longest)
    for W2 in dict.fromkeys(w for w in widths if w != W):
        p2, H2 = _nest_in(masks, order, W2, g)
        if max(W2, H2) < max(W, H):
            place, W, H = p2, W2, H2
    side = max(W, H)
    out = []
    for p, (k, shift) in zip(points, place):
        out.append(np.clip(((p / h) @ _TURNS[k].T + shift) / side, 0.0, 1.0))
    return side * h, out


def _texel_masks(points, faces, h: float):
    """The texels each island covers, conservatively: [(mask (h, w) bool, texel index (2,) of its
    [0, 0])], an island's points (k, 2) divided by the texel side h. Every point of every face
    lies in a masked texel (closed squares): the texels of the vertices, of points every texel
    along the edges longer than one, and of the pixel centres faces cover, grown by one texel (a
    point of a face lies in a texel whose centre the face covers, or within half a texel of a
    point sampled on its edges; a face with no edge over a texel lies within one of a vertex).
    All islands at once: per-island calls cost more than the work on small islands."""
    from .raster import spans

    P = len(points)
    q = np.concatenate(points) / h
    owner = [np.repeat(np.arange(P), [len(p) for p in points])]
    cells = [np.floor(q).astype(np.int64)]
    start = np.cumsum([0] + [len(p) for p in points])[:-1]
    F = np.concatenate([f + o for f, o in zip(faces, start)])
    f_owner = np.repeat(np.arange(P), [len(f) for f in faces])
    T = q[F]
    e = T[:, [1, 2, 0]] - T  # (f, 3, 2) edge vectors
    length = np.nan_to_num(np.sqrt((e ** 2).sum(axis=2)))
    f, k = np.nonzero(length > 1)
    if len(f):
        n = np.ceil(length[f, k]).astype(np.int64)  # n steps of at most a texel
        t = (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
        pts = np.repeat(T[f, k], n, axis=0) + t[:, None] * np.repeat(e[f, k], n, axis=0)
        cells.append(np.floor(pts).astype(np.int64))
        owner.append(np.repeat(f_owner[f], n))
        # the centres the long faces cover: each island's faces moved to its own corner at 0
        big = np.unique(f)
        b_owner = f_owner[big]
        corner = np.full((P, 2), 1 << 40, dtype=np.int64)
        np.minimum.at(corner, b_owner, np.floor(np.nanmin(T[big], axis=1)).astype(np.int64))
        px = T[big] - corner[b_owner][:, None, :]
        for tri, row, c0, c1 in spans(px, int(np.nanmax(px)) + 2):
            m = c1 - c0
            col = np.repeat(c0, m) + (np.arange(int(m.sum())) - np.repeat(np.cumsum(m) - m, m))
            who = np.repeat(b_owner[tri], m)
            cells.append(np.stack([col, np.repeat(row, m)], axis=1) + corner[who])
            owner.append(who)
    cells, owner = np.concatenate(cells), np.concatenate(owner)
    order = np.argsort(owner, kind="stable")
    cells = cells[order]
    bounds = np.concatenate([[0], np.cumsum(np.bincount(owner, minlength=P))])
    out = []
    for i in range(P):
        c = cells[bounds[i]:bounds[i + 1]]
        lo = c.min(axis=0)
        c = c - lo
        M = np.zeros((int(c[:, 1].max()) + 1, int(c[:, 0].max()) + 1), dtype=bool)
        M[c[:, 1], c[:, 0]] = True
        out.append((_dilate(M, 1), lo - 1))
    return out


def _dilate(M: np.ndarray, r: int) -> np.ndarray:
    """M (h, w) bool grown by r texels on every side (a (2r+1)^2 square): (h + 2r, w + 2r)."""
    h, w = M.shape
    rows = np.zeros((h + 2 * r, w), dtype=bool)
    for d in range(2 * r + 1):
        rows[d:d + h] |= M
    out = np.zeros((h + 2 * r, w + 2 * r), dtype=bool)
    for d in range(2 * r + 1):
        out[:, d:d + w] |= rows
    return out


def _turned_masks(M: np.ndarray, lo: np.ndarray):
    """The mask (rows y, columns x; [0, 0] the texel ``lo``) of an island in each quarter turn
    about the texel grid's origin, which maps texels onto texels: [(mask, texel index of its
    [0, 0])] for _TURNS' turns. (A quarter turn (x, y) -> (-y, x) takes texel (i, j), the
    closed square [i, i + 1] x [j, j + 1], onto texel (-j - 1, i).)"""
    h, w = M.shape
    x, y = int(lo[0]), int(lo[1])
    return [(M, lo),
            (M.T[:, ::-1], np.array([-y - h, x])),
            (M[::-1, ::-1], np.array([-x - w, -y - h])),
            (M.T[::-1, :], np.array([y, -x - w]))]


def _nest_in(masks, order, W: int, g: int):
    """Place the islands' masks in ``order`` on a grid W texels wide: ([(quarter turn, shift (2,)
    of the island's texel coordinates)], height used).

    Big islands (over NEST_BIG_TEXELS texels) rest on the skyline (per column, the row above
    every texel taken in it) by their own shape -- each column's lowest texel above the skyline
    there -- in each of NEST_BIG_TURNS quarter turns: their bottoms fit the tops below them.
    Small ones go, in two turns, where their bounding box meets no texel taken, gaps below the
    skyline included, found for every place at once by a summed-area table of the taken texels.
    The table is made again every NEST_TABLE_EVERY small islands; the boxes of the islands placed
    since are kept clear of (a box that meets one is not free: no less safe, a little less
    tight). Each island goes where its top is lowest, then leftmost."""
    from numpy.lib.stride_tricks import sliding_window_view

    O = np.zeros((W + 64, W), dtype=bool)  # texels taken (each island's grown by g)
    sky = np.zeros(W, dtype=np.int64)  # per column, the row above every texel taken in it
    top = 0
    place = [None] * len(masks)
    S, recent = None, []  # the summed-area table, and the stamps' boxes placed since it was made
    for i in order:
        turns = masks[i]
        big = turns[0][0].size > NEST_BIG_TEXELS
        if big:
            turns = turns[:NEST_BIG_TURNS]
        else:  # a box is the same box turned by a half turn, and nearly so by a quarter when square
            turns = turns[:1] if abs(turns[0][0].shape[0] - turns[0][0].shape[1]) <= 1 else turns[:2]
        mh_max = max(M.shape[0] for M, _ in turns)
        Hb = top + mh_max
        if Hb > len(O):
            O = np.concatenate([O, np.zeros((Hb + W, W), dtype=bool)])
        if not big and (S is None or len(recent) >= NEST_TABLE_EVERY or len(S) < Hb + 1):
            rows = min(len(O), Hb + 2 * mh_max)  # some rows to spare for the islands that follow
            S = np.zeros((rows + 1, W + 1), dtype=np.int32)
            S[1:, 1:] = np.cumsum(np.cumsum(O[:rows], axis=0, dtype=np.int32), axis=1)
            recent = []
        best = None
        for k, (M, _) in enumerate(turns):
            mh, mw = M.shape
            if mw > W:
                continue
            if big:
                # resting on the skyline: in each column its lowest texel on the skyline or above
                has = M.any(axis=0)
                rest = np.maximum((sliding_window_view(sky, mw)[:, has] - M.argmax(axis=0)[has]).max(axis=1), 0)
                x = int(np.argmin(rest))
                y = int(rest[x])
            else:
                # the box's lowest row at most ``top`` (above it every place is free)
                box = S[mh:top + mh + 1, mw:] - S[:top + 1, mw:] - S[mh:top + mh + 1, :W + 1 - mw] + S[:top + 1, :W + 1 - mw]
                free = box == 0
                for y0, y1, x0, x1 in recent:
                    free[max(0, y0 - mh + 1):max(0, y1), max(0, x0 - mw + 1):max(0, x1)] = False
                rows_free = free.any(axis=1)
                if not rows_free.any():
                    continue
                y = int(rows_free.argmax())
                x = int(free[y].argmax())
            if best is None or (y + mh, x) < best[0]:
                best = ((y + mh, x), k, x, y)
        if best is None:  # wider than the grid every way it turns (never: W is at least as wide as any)
            best = (None, 0, 0, top)
        _, k, x, y = best
        M, lo = turns[k]
        stamp = _dilate(M, g)
        y0, x0 = y - g, x - g
        need = y0 + stamp.shape[0]
        if need > len(O):
            O = np.concatenate([O, np.zeros((need + W, W), dtype=bool)])
        sx0, sy0 = max(0, -x0), max(0, -y0)
        sx1 = min(stamp.shape[1], W - x0)
        O[y0 + sy0:need, x0 + sx0:x0 + sx1] |= stamp[sy0:, sx0:sx1]
        recent.append((y0 + sy0, need, x0 + sx0, x0 + sx1))
        part = stamp[sy0:, sx0:sx1]
        has = part.any(axis=0)
        cols = np.arange(x0 + sx0, x0 + sx1)[has]
        sky[cols] = np.maximum(sky[cols], y0 + sy0 + part.shape[0] - part[::-1].argmax(axis=0)[has])
        top = max(top, y + M.shape[0])
        place[i] = (k, np.array([x, y], dtype=np.float64) - lo)
    return place, top
