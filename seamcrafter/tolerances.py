"""One table of numeric tolerances, used everywhere (trimesh-style).

Every comparison against "zero" in the geometry code goes through one of these, so that the
unwrapper and the scorer agree on what is degenerate.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Tolerances:
    # A face is degenerate in 3D when its double area is below this fraction of its longest edge
    # squared (i.e. its smallest altitude is ~1e-8 of its longest edge: a needle or a point).
    face_degenerate_rel: float = 1e-8
    # A face is a needle (no width to see) when its double area is below this fraction of its
    # longest edge squared: its smallest altitude under 1/1000 of its longest edge. Its normal,
    # exact or not, says nothing about the surface's bend, so crease angles and cut costs read
    # the normal of the face across its longest edge (see geometric.surface_normals).
    face_needle_rel: float = 1e-3
    # A UV island is collapsed when its UV area is below this fraction of its 3D area, measured
    # after both are expressed relative to their own bounding boxes (see metrics.island_scales).
    island_collapsed_rel: float = 1e-10
    # A UV triangle counts as zero-area (and has no finite symmetric Dirichlet energy) when its
    # smaller singular value, after island rescaling, is below this.
    sigma_zero: float = 1e-6
    # A face counts as flipped only when det J < -flip_det (rescaled), so round-off on
    # near-degenerate UV triangles is not reported as a flip.
    flip_det: float = 1e-12
    # Two parts are copies of each other (seamcrafter.copies) when, matched vertex to vertex and
    # brought onto each other by a similarity, no vertex lies further than this from its match,
    # relative to the part's RMS radius (an OBJ's 6 decimals on a part of unit size: 1e-6)
    copy_rel: float = 1e-5
    # ... or, when more, this fraction of the mesh's largest coordinate: what the 6 significant
    # digits most files are written with leave of a small part far from the origin
    copy_coordinate_rel: float = 1e-5


TOL = Tolerances()
