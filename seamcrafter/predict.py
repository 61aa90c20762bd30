"""``predict``: seams for a mesh, and the UV map they give.

Today the seams come from the geometric generator (:mod:`seamcrafter.geometric`); a trained
checkpoint will add model candidates that the evaluation system chooses among.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .geometric import GeometricOptions, geometric_seams
from .unwrap import UnwrapOptions, unwrap


@dataclass
class PredictOptions:
    geometric: GeometricOptions = field(default_factory=GeometricOptions)
    # The seams are searched with ARAP in view (so area stretch gets cuts too); the final map is
    # LSCM: conformal, so the paper's |s1^2 - s2^2| is lowest, with little area stretch left
    # (measured on the corpus: median symmetric Dirichlet 4.5 against ARAP's 4.4).
    unwrap: UnwrapOptions = field(default_factory=lambda: UnwrapOptions(method="lscm"))


def predict_seams(V: np.ndarray, F: np.ndarray, options: PredictOptions | None = None):
    """Seam edges (k, 2) for the welded mesh V (n, 3), F (m, 3), and what was done (dict)."""
    opt = options or PredictOptions()
    return geometric_seams(V, F, opt.geometric)


def predict_uv(mesh, options: PredictOptions | None = None):
    """Seams and UV map for a :class:`seamcrafter.mesh.Mesh`.

    Returns (uv (m, 3, 2) per-corner UVs in [0, 1]^2, info dict with the seam edges under
    ``"seam_edges"``, the generator's and unwrap's reports and seconds).
    """
    opt = options or PredictOptions()
    t = time.perf_counter()
    edges, gen = predict_seams(mesh.V, mesh.F, opt)
    t_gen = time.perf_counter() - t
    uv, rep, extra = unwrap(mesh.V, mesh.F, edges, opt.unwrap)
    all_edges = np.concatenate([edges, extra]) if len(extra) else edges
    info = {
        "method": "geometric",
        "seam_edges": all_edges,
        "generator": gen,
        "unwrap": rep.as_dict(),
        "seconds": {"seams": t_gen, "unwrap": rep.seconds.get("total", 0.0), "total": time.perf_counter() - t},
    }
    return uv, info
