"""PNG pictures of UV layouts, faces coloured by distortion (as in the paper's figures), with
checker renders of the mesh beside them when the mesh is given (:mod:`seamcrafter.checker`).

Dark purple = no distortion, bright yellow = |sigma1^2 - sigma2^2| >= ``vmax``; faces that are not
measured (degenerate in 3D, collapsed islands) are grey; island outlines are drawn in white.
"""

from __future__ import annotations

import io

import numpy as np

from .io_util import atomic_write_bytes
from .raster import face_id_image, layout_transform

# viridis, sampled at 11 points
_VIRIDIS = np.array([
    [0.267, 0.005, 0.329], [0.283, 0.141, 0.458], [0.254, 0.265, 0.530], [0.207, 0.372, 0.553],
    [0.164, 0.471, 0.558], [0.128, 0.567, 0.551], [0.135, 0.659, 0.518], [0.267, 0.749, 0.441],
    [0.478, 0.821, 0.318], [0.741, 0.873, 0.150], [0.993, 0.906, 0.144],
])
_BACKGROUND = (24, 24, 28)
_UNMEASURED = (120, 120, 120)


def colormap(t: np.ndarray) -> np.ndarray:
    """Values t in [0, 1] (n,) -> RGB uint8 (n, 3), viridis."""
    t = np.clip(np.nan_to_num(t, nan=0.0), 0.0, 1.0) * (len(_VIRIDIS) - 1)
    i = np.minimum(t.astype(int), len(_VIRIDIS) - 2)
    f = (t - i)[:, None]
    rgb = _VIRIDIS[i] * (1 - f) + _VIRIDIS[i + 1] * f
    return (rgb * 255 + 0.5).astype(np.uint8)


def _uv_boundary_segments(uv: np.ndarray) -> np.ndarray:
    """UV-space edges (k, 2, 2) used by one face only: the outlines of the islands.

    uv (m, 3, 2). Corners are matched by their exact UV values: each distinct UV point gets an
    id (one 1-D sort of the points, read as complex numbers), each edge the key lo * n + hi of
    its two ids (one more 1-D sort); a 2-D ``np.unique(axis=0)`` of the edges' four floats took
    1.1 s on 96k faces."""
    a = uv.reshape(-1, 2)
    b = uv[:, [1, 2, 0]].reshape(-1, 2)
    ok = np.isfinite(a).all(1) & np.isfinite(b).all(1)
    a, b = a[ok], b[ok]
    if len(a) == 0:
        return np.zeros((0, 2, 2))
    # +0.0 turns -0.0 into 0.0, so the two match as one point
    pts = np.ascontiguousarray(np.concatenate([a, b]) + 0.0).view(np.complex128).reshape(-1)
    _, pid = np.unique(pts, return_inverse=True)
    pid = pid.reshape(-1).astype(np.int64)
    n = int(pid.max()) + 1
    ia, ib = pid[: len(a)], pid[len(a):]
    keys = np.minimum(ia, ib) * n + np.maximum(ia, ib)
    _, inv, counts = np.unique(keys, return_inverse=True, return_counts=True)
    once = counts[inv.reshape(-1)] == 1
    return np.stack([a[once], b[once]], axis=1)


def render_uv_preview(uv: np.ndarray, face_values: np.ndarray, resolution: int = 1024, vmax: float = 1.0,
                      caption: str | None = None, V: np.ndarray | None = None, F: np.ndarray | None = None) -> bytes:
    """PNG bytes of a UV layout; given the mesh (V (n, 3), F (m, 3)), beside it a column of
    checker renders of the mesh through these UVs, the UV seams in red
    (:mod:`seamcrafter.checker`).

    uv (m, 3, 2) per-corner UVs; face_values (m,) per-face distortion (NaN = not measured).
    """
    from PIL import Image, ImageDraw

    R = int(resolution)
    origin, scale = layout_transform(uv, R, margin=0.02)
    px = (uv - origin) * scale
    ids = face_id_image(px, R)[::-1]  # image rows go down, UV v goes up
    rgb = np.empty((R, R, 3), dtype=np.uint8)
    rgb[:] = _BACKGROUND
    covered = ids >= 0
    # one colour per face, then looked up per pixel (a million pixels, often far fewer faces)
    vals = np.asarray(face_values, dtype=np.float64) / vmax
    colours = colormap(vals)
    colours[np.isnan(vals)] = _UNMEASURED
    rgb[covered] = colours[ids[covered]]
    legend_h = max(40, R // 16)
    img = Image.new("RGB", (R, R + legend_h), _BACKGROUND)
    img.paste(Image.fromarray(rgb), (0, 0))
    draw = ImageDraw.Draw(img)
    seg = _uv_boundary_segments(uv)
    if len(seg):
        p = (seg - origin) * scale
        p[..., 1] = R - p[..., 1]
        for (x0, y0), (x1, y1) in p.tolist():
            draw.line([(x0, y0), (x1, y1)], fill=(235, 235, 235), width=1)
    # legend: colour bar 0 .. vmax and a caption
    bar_w = R // 3
    bar = colormap(np.linspace(0, 1, bar_w))
    bar_img = Image.fromarray(np.repeat(bar[None], legend_h // 3, axis=0))
    y0 = R + legend_h // 6
    img.paste(bar_img, (8, y0))
    size = max(10, legend_h // 4)
    font = _font(size)
    draw.text((8, y0 + legend_h // 3 + 1), "0", fill=(220, 220, 220), font=font)
    draw.text((8 + bar_w - 40, y0 + legend_h // 3 + 1), f">={vmax:g}", fill=(220, 220, 220), font=font)
    # what the colours mean, and the caption (file name and scores) on a line of its own: a
    # long file name on one line with both ran off the image's edge
    x = bar_w + 24
    lines = ["distortion |s1^2 - s2^2| per face"] + ([caption] if caption else [])
    for k, line in enumerate(lines):
        line, f = _fitted(draw, line, R - x - 8, size)
        draw.text((x, y0 + k * (legend_h * 2 // 5)), line, fill=(230, 230, 230), font=f)
    if V is not None and F is not None:
        img = _with_checker_views(img, V, F, uv)
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=False)
    return buf.getvalue()


def _with_checker_views(layout, V, F, uv):
    """The layout picture with a column of checker views of the mesh on its right, each as
    tall as half of it."""
    from PIL import Image

    from .checker import DEFAULT_VIEWS, render_views
    from .topology import uv_seam_edges

    side = layout.height // len(DEFAULT_VIEWS)
    seams = uv_seam_edges(np.asarray(F), uv) if np.isfinite(uv).any() else None
    views = render_views(V, F, uv, seams, size=side)
    out = Image.new("RGB", (layout.width + side, layout.height), _BACKGROUND)
    out.paste(layout, (0, 0))
    for k, v in enumerate(views):
        out.paste(Image.fromarray(v), (layout.width, k * side))
    return out


def _fitted(draw, text: str, width: float, size: int):
    """``text`` and a font it fits ``width`` pixels in: the font shrunk down to 8 px, then the
    text shortened in its middle (an ellipsis), so the start and the scores at its end stay."""
    for s in range(size, 7, -1):
        font = _font(s)
        if draw.textlength(text, font=font) <= width:
            return text, font
    for keep in range(len(text) - 1, 0, -1):
        short = text[: keep // 2] + "..." + text[len(text) - (keep - keep // 2):]
        if draw.textlength(short, font=font) <= width:
            return short, font
    return "...", font


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def write_uv_preview(path, uv, face_values, **kwargs) -> None:
    atomic_write_bytes(path, render_uv_preview(uv, face_values, **kwargs))
