"""What the geometric search charges a layout: per-face distortion, the area charge, per-island sums.

The search (:mod:`seamcrafter.relief`, :mod:`seamcrafter.merge`, :mod:`seamcrafter.geometric`) ranks
cuts and unions by these numbers: the paper's |s1^2 - s2^2| per face after each island is
normalised to its 3D area, plus (``GeometricOptions.area_weight``) a charge for texel stretch,
|ln r| of each face's area ratio to its island's; flipped and collapsed faces are charged well
above any target.
"""

from __future__ import annotations

import numpy as np

from .metrics import face_geometry, normalised_jacobians

# distortion charged to a face flipped in a search flattening: well above any target
FLIP_DISTORTION = 1.0


# ... and to a face whose area shrinks below this share of its island's mean (area-normalised)
COLLAPSE_DET = 0.01


def _plain_distortion(V, F, st):
    """(m,) the paper's per-face |s1^2 - s2^2| of a flattening (0 where not measured)."""
    m = len(F)
    geo = face_geometry(V, F)
    norm = normalised_jacobians(geo, np.nan_to_num(st.corner_uv(m)), st.island_of_face(m), len(st.pieces))
    return np.where(norm.measured, np.abs(norm.s1**2 - norm.s2**2), 0.0)


def _weighted(d, area, faces) -> float:
    w = area[faces]
    return float((d[faces] * w).sum() / w.sum()) if w.sum() > 0 else 0.0


def _face_distortion(V, F, st, geo=None, area_weight: float = 0.0, angle_part: bool = False):
    """Per-face |s1^2 - s2^2| (0 where not measured) plus ``area_weight`` x its area
    distortion (:func:`_area_charge`), weights (3D area), island labels; with ``angle_part``
    also the per-face charge without the area term (from the same flattening's Jacobians).
    geo: face_geometry(V, F), if the caller has it."""
    m = len(F)
    uv = st.corner_uv(m)
    island = st.island_of_face(m)
    geo = face_geometry(V, F) if geo is None else geo
    norm = normalised_jacobians(geo, np.nan_to_num(uv), island, len(st.pieces))
    d0 = np.where(norm.measured, np.abs(norm.s1**2 - norm.s2**2), 0.0)
    d = d0 + area_weight * _area_charge(norm) if area_weight else d0
    # the search flattens without flip-free fallbacks; a flipped face counts as badly stretched
    # (|s1^2 - s2^2| doesn't see a flip), so relief cuts go where the layout folds.
    # So does a face shrunk to nothing: |s1^2 - s2^2| of a collapsed face is ~0, yet a
    # conformal map collapses protrusions (limbs, fingers) exponentially, and they fold next.
    # The charge grows with how far the face shrank (decades below COLLAPSE_DET; folds most):
    # a protrusion shrinks most at its tip, and a relief cut from the tip opens all of it.
    with np.errstate(divide="ignore", invalid="ignore"):
        decades = np.where(norm.det > 0, np.log10(COLLAPSE_DET / np.maximum(norm.det, 1e-300)), 10.0)
    collapsed = norm.measured & (norm.det < COLLAPSE_DET)
    charge = FLIP_DISTORTION + np.clip(decades, 0.0, 10.0)
    d = np.where(collapsed, charge, d)
    w = np.where(norm.measured, geo.area, 0.0)
    if angle_part:
        return d, w, island, np.where(collapsed, charge, d0)
    return d, w, island


def _over_target(V, F, st, target, area_weight: float = 0.0):
    """[(faces, distortion)] for flattened islands whose distortion exceeds the target."""
    d, w, island = _face_distortion(V, F, st, area_weight=area_weight)
    num = np.bincount(island, weights=d * w, minlength=len(st.pieces))
    den = np.bincount(island, weights=w, minlength=len(st.pieces))
    out = []
    for i, (faces, *_rest) in enumerate(st.pieces):
        if den[i] > 0 and num[i] / den[i] > target and len(faces) > 2:
            out.append((faces, float(num[i] / den[i])))
    return out


def _layout_distortion(geo, corner_uv, lab, n, area_weight: float = 0.0):
    """(m,) per-face |s1^2 - s2^2| of a layout, each island normalised, plus ``area_weight`` x
    its area distortion (:func:`_area_charge`); (m,) weights (3D area, 0 where not measured)."""
    norm = normalised_jacobians(geo, np.nan_to_num(corner_uv), lab, n)
    d = np.where(norm.measured, np.abs(norm.s1**2 - norm.s2**2), 0.0)
    if area_weight:
        d = d + area_weight * _area_charge(norm)
    return d, np.where(norm.measured, geo.area, 0.0)


#: the most _area_charge charges a face (one of zero UV area)
AREA_CHARGE_CAP = 20.0


def _area_charge(norm) -> np.ndarray:
    """(m,) how far each measured face's texel density strays from its island's: |ln r| with
    r = |det J| after the island's normalisation (metrics.texel_stretch), at most
    AREA_CHARGE_CAP (zero UV area); 0 where not measured. Near r = 1 it is max(r, 1/r) - 1, the
    scorer's area distortion less 1; unlike that measure it is not clipped at 10: a search that
    cuts a sphere open sees each cut relieve a region squeezed 1000x to 100x, where a clipped
    charge sees no gain and gives up."""
    r = np.abs(norm.det)
    live = norm.measured & (r > 0) & np.isfinite(r)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.minimum(np.abs(np.log(np.where(live, r, 1.0))), AREA_CHARGE_CAP)
    return np.where(live, a, np.where(norm.measured, AREA_CHARGE_CAP, 0.0))
