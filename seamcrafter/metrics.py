"""The seam evaluation system: how good is a UV map? (``docs/metrics.md`` has the formulas.)

The paper judges seams by the UV map they produce:

- **distortion** -- area-weighted mean over faces of |sigma1^2 - sigma2^2|, sigma the singular values
  of the face's 3D->UV Jacobian, after scaling each island's UV area to its 3D area;
- **islands** -- connected components of faces sharing an edge whose UV corners agree (fragmentation).

Beyond the paper: texel stretch (the share of surface whose texel density is off 2x from its
island's, and PartUV's per-island area distortion), symmetric Dirichlet energy, flipped faces,
UV overlap, seam length. The paper's distortion sees only angles -- a conformal map that
shrinks half an island to a speck scores 0 -- so every report gives both kinds side by side.
All of it is numpy in / numbers out; nothing here reads or writes files.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .raster import coverage_counts, layout_transform
from .tolerances import TOL
from .topology import edge_topology, uv_islands, uv_seam_mask


@dataclass
class FaceGeometry:
    """Per-face 3D quantities. area (m,), degenerate (m,) bool, q1x, q2x, q2y (m,) local frame."""

    area: np.ndarray
    degenerate: np.ndarray
    q1x: np.ndarray
    q2x: np.ndarray
    q2y: np.ndarray


def face_geometry(V: np.ndarray, F: np.ndarray) -> FaceGeometry:
    """Each face's corners in an orthonormal frame of its own plane.

    q0 = (0, 0), q1 = (|e1|, 0), q2 = (e2.x, e2.y) with e1 = p1 - p0, e2 = p2 - p0,
    x = e1 / |e1| and y completing a right-handed frame in the plane.
    """
    p0, p1, p2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    e1, e2 = p1 - p0, p2 - p0
    # the cross product and norms written out: np.cross and np.linalg.norm cost more in set-up
    # than in arithmetic on the few-hundred-face pieces this runs on by the thousand (same sums)
    a, b = e1.T, e2.T
    nx, ny, nz = a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]
    dbl = np.sqrt(nx * nx + ny * ny + nz * nz)
    l1 = np.sqrt(e1[:, 0] * e1[:, 0] + e1[:, 1] * e1[:, 1] + e1[:, 2] * e1[:, 2])
    longest2 = np.maximum.reduce([l1**2, (e2**2).sum(1), ((p2 - p1) ** 2).sum(1)])
    degenerate = ~(dbl > TOL.face_degenerate_rel * longest2)
    with np.errstate(invalid="ignore", divide="ignore"):
        q1x = l1
        q2x = (e1 * e2).sum(1) / l1
        q2y = dbl / l1
    return FaceGeometry(area=0.5 * dbl, degenerate=degenerate, q1x=q1x, q2x=q2x, q2y=q2y)


def jacobians(geo: FaceGeometry, uv: np.ndarray) -> np.ndarray:
    """3D->UV Jacobian of each face, (m, 2, 2): J = [u1-u0, u2-u0] . [q1-q0, q2-q0]^-1."""
    W = np.stack([uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]], axis=2)  # columns are UV edges
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        inv = np.zeros((len(uv), 2, 2))
        inv[:, 0, 0] = 1.0 / geo.q1x
        inv[:, 0, 1] = -geo.q2x / (geo.q1x * geo.q2y)
        inv[:, 1, 1] = 1.0 / geo.q2y
        return W @ inv  # NaN/inf on degenerate faces, which are never measured


def singular_values(J: np.ndarray):
    """Closed-form singular values of 2x2 matrices J (m, 2, 2): (sigma1 >= sigma2 >= 0, det)."""
    a, b, c, d = J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], J[:, 1, 1]
    Q = 0.5 * np.sqrt((a + d) ** 2 + (c - b) ** 2)
    R = 0.5 * np.sqrt((a - d) ** 2 + (c + b) ** 2)
    return Q + R, np.abs(Q - R), a * d - b * c


@dataclass
class Normalised:
    """Per-face singular values after each island's mirror and area rescaling (see evaluate)."""

    s1: np.ndarray
    s2: np.ndarray
    det: np.ndarray
    measured: np.ndarray  # faces with UV, not degenerate in 3D, in a non-collapsed island
    collapsed: np.ndarray  # (n_islands,) islands with zero UV area
    uv: np.ndarray  # UVs after the per-island mirror (not rescaled)


def normalised_jacobians(geo: FaceGeometry, uv: np.ndarray, island: np.ndarray, n_islands: int) -> Normalised:
    """Each island mirrored to positive orientation and scaled so its UV area equals its 3D
    area, then every face's Jacobian singular values. island (m,) labels, -1 = no UV."""
    use = (island >= 0) & ~geo.degenerate
    uva = uv[:, 1] - uv[:, 0]
    uvb = uv[:, 2] - uv[:, 0]
    uv_area_signed = 0.5 * (uva[:, 0] * uvb[:, 1] - uva[:, 1] * uvb[:, 0])
    lab = np.where(use, island, n_islands)  # bucket n_islands collects the unused faces
    k = n_islands + 1
    area3 = np.bincount(lab, weights=np.where(use, geo.area, 0), minlength=k)[:n_islands]
    area_uv_signed = np.bincount(lab, weights=np.where(use, uv_area_signed, 0), minlength=k)[:n_islands]
    area_uv_abs = np.bincount(lab, weights=np.where(use, np.abs(uv_area_signed), 0), minlength=k)[:n_islands]
    # each island's UV extent (its bounding-box side) decides what "zero UV area" means for it
    lo = np.full((k, 2), np.inf)
    hi = np.full((k, 2), -np.inf)
    corner_lab = np.repeat(lab, 3)
    flat = uv.reshape(-1, 2)
    for d in range(2):
        np.minimum.at(lo[:, d], corner_lab, np.where(np.isfinite(flat[:, d]), flat[:, d], np.inf))
        np.maximum.at(hi[:, d], corner_lab, np.where(np.isfinite(flat[:, d]), flat[:, d], -np.inf))
    extent = np.max(hi - lo, axis=1)[:n_islands]
    collapsed = ~(area_uv_abs > TOL.island_collapsed_rel * np.maximum(extent, 0) ** 2) | ~(area3 > 0)
    # uniform texel density: UV area := 3D area, island by island; mirrored islands are flipped
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(collapsed, 0.0, np.sqrt(area3 / np.maximum(area_uv_abs, 1e-300)))
    mirror = area_uv_signed < 0
    face_scale = np.where(use, np.append(scale, 0.0)[lab], 0.0)
    face_mirror = np.where(use, np.append(mirror, False)[lab], False)
    uv_n = uv.copy()
    uv_n[face_mirror, :, 0] *= -1.0
    with np.errstate(invalid="ignore", over="ignore"):
        J = jacobians(geo, uv_n) * face_scale[:, None, None]
    s1, s2, det = singular_values(J)
    measured = use & ~np.append(collapsed, True)[lab]
    return Normalised(s1, s2, det, measured, collapsed, uv_n)


#: texel density off its island's by this factor either way counts as stretched (texel_off_2x)
TEXEL_OFF_FACTOR = 2.0
#: a face's area distortion max(r, 1/r) counts at most this much (PartUV's clip; r = 0: 10)
AREA_DISTORTION_CLIP = 10.0
#: a face's symmetric Dirichlet energy counts at most this much: one collapsed face (energy
#: infinite, or 1e10 a hair from it) would otherwise outweigh any number of good ones. 100 is
#: the energy of a face stretched 10x one way (sigma = 10, 1); an isometric face has 4
SYMMETRIC_DIRICHLET_CAP = 100.0

#: the paper's two metrics (Eq. 4): what :func:`dominates` compares unless told otherwise
PAPER_METRICS = ("distortion", "islands")


@dataclass
class Scores:
    """What ``seamcraft score`` reports for one UV map (see docs/metrics.md)."""

    faces: int
    uv_coverage: float
    islands: int
    distortion: float
    symmetric_dirichlet: float
    texel_off_2x: float
    area_distortion_worst: float
    area_distortion_mean: float
    flipped_fraction: float
    overlap_fraction: float
    packing_fill: float
    seam_length: float
    seam_edges: int
    degenerate_faces: int
    degenerate_islands: int
    zero_area_uv_faces: int
    seconds: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class Evaluation:
    """Scores plus the per-face arrays the preview draws."""

    scores: Scores
    face_distortion: np.ndarray  # (m,) |s1^2 - s2^2|, NaN where not measured
    island_of_face: np.ndarray  # (m,) island label, -1 without UV
    measured: np.ndarray  # (m,) bool, faces that count in the means
    flipped: np.ndarray  # (m,) bool
    uv_normalised: np.ndarray  # (m, 3, 2) UVs after per-island orientation fix (not rescaled)


def evaluate(V: np.ndarray, F: np.ndarray, uv: np.ndarray, overlap_resolution: int = 1024) -> Evaluation:
    """Score a UV map.

    V (n, 3) float, F (m, 3) int, uv (m, 3, 2) float per-corner UVs (NaN rows: no UV).
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    uv = np.asarray(uv, dtype=np.float64)
    m = len(F)
    seconds = {}

    t = time.perf_counter()
    topo = edge_topology(F)
    n_islands, island = uv_islands(F, uv, topo)
    seam = uv_seam_mask(F, uv, topo)
    seconds["islands"] = time.perf_counter() - t

    t = time.perf_counter()
    geo = face_geometry(V, F)
    has_uv = island >= 0
    norm = normalised_jacobians(geo, uv, island, n_islands)
    s1, s2, det, measured, collapsed, uv_n = norm.s1, norm.s2, norm.det, norm.measured, norm.collapsed, norm.uv
    w = np.where(measured, geo.area, 0.0)
    wsum = float(w.sum())
    face_dist = np.where(measured, np.abs(s1**2 - s2**2), np.nan)
    distortion = float(np.nansum(face_dist * w) / wsum) if wsum > 0 else float("nan")
    stretch = texel_stretch(geo, norm, island, n_islands)
    sym_dir = stretch["symmetric_dirichlet"]
    flipped = measured & (det < -TOL.flip_det)
    n_measured = int(measured.sum())
    flipped_fraction = float(flipped.sum() / n_measured) if n_measured else 0.0
    seconds["distortion"] = time.perf_counter() - t

    t = time.perf_counter()
    overlap, fill = _coverage(uv[has_uv], overlap_resolution)
    seconds["overlap"] = time.perf_counter() - t

    e_len = np.linalg.norm(V[topo.E[:, 0]] - V[topo.E[:, 1]], axis=1)
    total_area = float(geo.area.sum())
    seam_len = float(e_len[seam].sum() / np.sqrt(total_area)) if total_area > 0 else 0.0

    scores = Scores(
        faces=m,
        uv_coverage=float(has_uv.mean()) if m else 0.0,
        islands=int(n_islands),
        distortion=distortion,
        symmetric_dirichlet=sym_dir,
        texel_off_2x=stretch["texel_off_2x"],
        area_distortion_worst=stretch["area_distortion_worst"],
        area_distortion_mean=stretch["area_distortion_mean"],
        flipped_fraction=flipped_fraction,
        overlap_fraction=overlap,
        packing_fill=fill,
        seam_length=seam_len,
        seam_edges=int(seam.sum()),
        degenerate_faces=int((geo.degenerate & has_uv).sum()),
        degenerate_islands=int(collapsed.sum()),
        zero_area_uv_faces=int((measured & ~(s2 > TOL.sigma_zero)).sum()),
        seconds=seconds,
    )
    return Evaluation(scores, face_dist, island, measured, flipped, uv_n)


def texel_stretch(geo: FaceGeometry, norm: Normalised, island: np.ndarray, n_islands: int) -> dict:
    """How far texel density strays within islands, and the symmetric Dirichlet energy.

    r_t = |det J_t| after the island's normalisation (its UV area := its 3D area) is face t's
    UV/3D area ratio relative to its island's; islands are compared to themselves, so packing
    scale does not enter. The faces that count: with UV, not degenerate in 3D; a face of a
    collapsed island, or of zero UV area, has r = 0. Returns:

    - ``texel_off_2x``: share of their area with r < 1/2 or r > 2 (TEXEL_OFF_FACTOR);
    - ``area_distortion_worst`` / ``_mean``: per island the area-weighted mean of
      min(max(r, 1/r), 10) (PartUV's chart area distortion); the worst island's, and the
      area-weighted mean over islands (= over the surface);
    - ``symmetric_dirichlet``: area-weighted mean of min(s1^2 + s2^2 + s1^-2 + s2^-2, 100),
      zero-UV-area and collapsed faces at the cap (SYMMETRIC_DIRICHLET_CAP).

    NaN for each when no face counts. geo, norm: :func:`face_geometry`,
    :func:`normalised_jacobians`; island (m,) labels, -1 = no UV."""
    counted = (island >= 0) & ~geo.degenerate
    nan = float("nan")
    if not counted.any():
        return {"texel_off_2x": nan, "area_distortion_worst": nan, "area_distortion_mean": nan,
                "symmetric_dirichlet": nan}
    area = np.where(counted, geo.area, 0.0)
    total = float(area.sum())
    live = norm.measured & (norm.s2 > TOL.sigma_zero)  # a finite, nonzero area scale
    r = np.where(live, np.abs(norm.det), 0.0)
    off = counted & ((r < 1.0 / TEXEL_OFF_FACTOR) | (r > TEXEL_OFF_FACTOR))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ad = np.where(live, np.maximum(r, 1.0 / np.where(live, r, 1.0)), np.inf)
        sd = norm.s1**2 + norm.s2**2 + 1.0 / norm.s1**2 + 1.0 / norm.s2**2
    ad = np.minimum(ad, AREA_DISTORTION_CLIP)
    sd = np.where(live, np.minimum(sd, SYMMETRIC_DIRICHLET_CAP), SYMMETRIC_DIRICHLET_CAP)
    lab = np.where(counted, island, n_islands)
    i_area = np.bincount(lab, weights=area, minlength=n_islands + 1)[:n_islands]
    i_ad = np.bincount(lab, weights=ad * area, minlength=n_islands + 1)[:n_islands]
    has = i_area > 0
    return {
        "texel_off_2x": float(area[off].sum() / total) if total > 0 else nan,
        # (a mean of values clipped at 10 can round a hair past it)
        "area_distortion_worst": float(min((i_ad[has] / i_area[has]).max(), AREA_DISTORTION_CLIP)) if has.any() else nan,
        "area_distortion_mean": float(i_ad[has].sum() / i_area[has].sum()) if has.any() else nan,
        "symmetric_dirichlet": float((sd * area).sum() / total) if total > 0 else nan,
    }


_OVERLAP_SPANS = 6e6


def overlap_fraction(uv: np.ndarray, resolution: int = 1024) -> float:
    """Share of the covered UV area that is covered twice or more (pixel-centre sampling).

    uv (t, 3, 2). The layout is sampled on a resolution x resolution grid over its bounding
    square (coarser when triangles are stacked many deep, to bound the work); a pixel centre covered by >= 2 triangles counts as overlapped. 0 for a flat,
    non-overlapping layout; 1 when every covered point is covered at least twice.
    """
    return _coverage(uv, resolution)[0]


def packing_fill(uv: np.ndarray, resolution: int = 1024) -> float:
    """Share of the layout's bounding square that its triangles cover (pixel-centre sampling, as
    :func:`overlap_fraction`; a centre covered twice counts once): how much of a square texture
    the islands would use. uv (t, 3, 2). 1 for a square of two triangles, 0.5 for one triangle
    that is half its bounding square."""
    return _coverage(uv, resolution)[1]


def _coverage(uv: np.ndarray, resolution: int = 1024) -> tuple[float, float]:
    """(overlap_fraction, packing_fill) of a layout uv (t, 3, 2) from one raster."""
    if len(uv) == 0:
        return 0.0, 0.0
    uv = uv[np.isfinite(uv).all(axis=(1, 2))]
    if len(uv) == 0:
        return 0.0, 0.0
    # The rasteriser's work is one span per (triangle, pixel row). Stacked layouts (hair cards,
    # tiles) make every triangle span many rows; lower the resolution to bound the work.
    origin, scale = layout_transform(uv, resolution)
    rows = float(((uv[:, :, 1].max(axis=1) - uv[:, :, 1].min(axis=1)) * scale + 1).sum())
    if rows > _OVERLAP_SPANS:
        resolution = max(128, int(resolution * _OVERLAP_SPANS / rows))
        origin, scale = layout_transform(uv, resolution)
    counts = coverage_counts((uv - origin) * scale, resolution)
    covered = int((counts >= 1).sum())
    overlap = float((counts >= 2).sum() / covered) if covered else 0.0
    return overlap, covered / float(resolution * resolution)


def dominates(a: Scores, b: Scores, metrics: tuple[str, ...] = PAPER_METRICS, no_worse: tuple[str, ...] = ()) -> bool:
    """a beats b iff strictly lower on every one of ``metrics`` and no higher on any of
    ``no_worse`` (Scores field names, all lower-is-better). The default is the paper's
    preference (Eq. 4): strictly lower distortion AND strictly fewer islands. A NaN never wins."""
    if not metrics and not no_worse:
        raise ValueError("dominates needs at least one metric")
    for name in metrics + no_worse:
        if name not in _LOWER_IS_BETTER:
            raise ValueError(f"unknown metric {name!r} (one of {', '.join(_LOWER_IS_BETTER)})")
    strictly = all(getattr(a, m) < getattr(b, m) for m in metrics)
    return strictly and all(getattr(a, m) <= getattr(b, m) for m in no_worse)


# the Scores fields a preference may compare (lower is better for each)
_LOWER_IS_BETTER = ("distortion", "islands", "symmetric_dirichlet", "texel_off_2x", "area_distortion_worst",
                    "area_distortion_mean", "flipped_fraction", "overlap_fraction", "seam_length")
