"""The Python API for pipelines: ``seamcrafter.predict(mesh)`` on a trimesh, arrays or a file.

    import trimesh, seamcrafter
    result = seamcrafter.predict(trimesh.load("chair.obj", process=False), target_distortion=0.05)
    result.scores.islands, result.scores.distortion, result.scores.texel_off_2x
    result.unwrapped.export("chair_uv.glb")      # a trimesh with TextureVisuals UVs
    result.seam_edges                            # (k, 2) vertex pairs of result.V

``seamcraft predict`` is this call plus writing files (:func:`seamcrafter.jobs.predict_file`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from .errors import MeshError
from .mesh import Mesh, corner_wedges, load_mesh, weld


@dataclass
class Prediction:
    """What :func:`predict` gives back, on the welded mesh (vertices at one position are one).

    V (n, 3), F (m, 3): the welded mesh the seams and UVs refer to (faces whose corners weld
    together are dropped: ``dropped_faces``); seam_edges (k, 2): vertex index pairs of V cut
    as seams; uv (m, 3, 2): per-corner UVs in [0, 1]^2; info: what the generator and unwrap
    did (the CLI's --json record holds the same). ``scores`` (the evaluation system,
    :class:`seamcrafter.metrics.Scores`) and ``unwrapped`` (a trimesh.Trimesh with its
    vertices split along the seams and ``TextureVisuals`` UVs) are computed when first read.
    """

    V: np.ndarray
    F: np.ndarray
    seam_edges: np.ndarray
    uv: np.ndarray
    info: dict
    dropped_faces: int = 0
    _evaluation: object = field(default=None, repr=False)

    @property
    def seam_segments(self) -> np.ndarray:
        """(k, 2, 3) the seam edges as 3D segments (the seams file's ``segments`` form)."""
        return self.V[self.seam_edges]

    @property
    def evaluation(self):
        """:class:`seamcrafter.metrics.Evaluation` of the layout (scores and per-face distortion)."""
        if self._evaluation is None:
            from .metrics import evaluate

            self._evaluation = evaluate(self.V, self.F, self.uv)
        return self._evaluation

    @property
    def scores(self):
        return self.evaluation.scores

    @property
    def unwrapped(self):
        """trimesh.Trimesh of the unwrapped mesh: one vertex per (vertex, UV) pair, so seams are
        where vertices split; ``visual.uv`` (n', 2) per vertex."""
        import trimesh
        from trimesh.visual import TextureVisuals

        wedge_of_corner, wedge_vertex, wedge_uv = corner_wedges(self.F, self.uv)
        Fw = wedge_of_corner.reshape(-1, 3)
        return trimesh.Trimesh(vertices=self.V[wedge_vertex], faces=Fw, visual=TextureVisuals(uv=wedge_uv),
                               process=False)


def as_mesh(mesh, faces=None) -> Mesh:
    """A :class:`seamcrafter.mesh.Mesh` from what a pipeline holds: a Mesh, a trimesh.Trimesh
    (or Scene: its geometry with the scene's transforms), a mesh file path, or vertex positions
    (n, 3) with ``faces`` (m, 3). Vertices at one position are welded, as load_mesh does.
    Raises MeshError on an empty mesh, non-finite positions or out-of-range faces."""
    if isinstance(mesh, Mesh):
        return mesh
    if isinstance(mesh, (str, Path)):
        return load_mesh(mesh)
    if faces is None:
        try:
            import trimesh
        except ImportError:  # pragma: no cover - trimesh is a dependency
            trimesh = None
        if trimesh is not None and isinstance(mesh, (trimesh.Trimesh, trimesh.Scene)):
            if isinstance(mesh, trimesh.Scene):
                mesh = mesh.to_geometry() if hasattr(mesh, "to_geometry") else mesh.dump(concatenate=True)
            positions, faces = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)
        else:
            raise TypeError("predict takes a trimesh.Trimesh, a seamcrafter Mesh, a mesh file path, or "
                            "vertices (n, 3) with faces (m, 3)")
    else:
        positions = np.asarray(mesh, dtype=np.float64)
    faces = np.asarray(faces)
    if positions.ndim != 2 or positions.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise MeshError(None, f"vertices must be (n, 3) and faces (m, 3), not {positions.shape} and {faces.shape}")
    if len(faces) == 0:
        raise MeshError(None, "no faces")
    if not np.isfinite(positions).all():
        raise MeshError(None, "NaN or infinite vertex coordinates")
    faces = faces.astype(np.int64)
    if faces.min() < 0 or faces.max() >= len(positions):
        raise MeshError(None, "faces index vertices that don't exist")
    V, F = weld(positions, faces)
    keep = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])
    if not keep.any():
        raise MeshError(None, "no faces left after welding (every face is collapsed)")
    return Mesh(V=V, F=F[keep], dropped_faces=int((~keep).sum()))


def predict(mesh, faces=None, options=None, **overrides) -> Prediction:
    """Seams and an unwrapped UV map for ``mesh``, as ``seamcraft predict`` makes them.

    mesh: a trimesh.Trimesh / Scene, a :class:`seamcrafter.mesh.Mesh`, a mesh file path, or
    vertex positions (n, 3) with ``faces`` (m, 3). options: a
    :class:`seamcrafter.prediction.PredictOptions`; ``overrides`` set its fields or its
    ``geometric`` (:class:`seamcrafter.geometric.GeometricOptions`) or ``unwrap``
    (:class:`seamcrafter.unwrap.UnwrapOptions`) fields by name, e.g.
    ``predict(tm, target_distortion=0.05, max_islands=10, workers=1)``; a name in none of them
    raises TypeError. Raises MeshError for a mesh that can't be used.
    """
    from .prediction import PredictOptions, predict_uv

    opt = options or PredictOptions()
    if overrides:
        opt = _with_overrides(opt, overrides)
    m = as_mesh(mesh, faces)
    uv, info = predict_uv(m, opt)
    return Prediction(V=m.V, F=m.F, seam_edges=np.asarray(info["seam_edges"], dtype=np.int64).reshape(-1, 2), uv=uv,
                      info=info, dropped_faces=m.dropped_faces)


def _with_overrides(opt, overrides: dict):
    """``opt`` (PredictOptions) with each override set on it, or on its geometric or unwrap
    options, whichever has a field of that name (PredictOptions' own first)."""
    own = {f.name for f in fields(opt)} - {"geometric", "unwrap"}
    groups = {"geometric": {f.name for f in fields(opt.geometric)}, "unwrap": {f.name for f in fields(opt.unwrap)}}
    top, sub = {}, {"geometric": {}, "unwrap": {}}
    for k, v in overrides.items():
        if k in own:
            top[k] = v
        elif k in groups["geometric"]:
            sub["geometric"][k] = v
        elif k in groups["unwrap"]:
            sub["unwrap"][k] = v
        else:
            raise TypeError(f"predict() got an unknown option {k!r} (not a field of PredictOptions, "
                            "GeometricOptions or UnwrapOptions)")
    return replace(opt, geometric=replace(opt.geometric, **sub["geometric"]), unwrap=replace(opt.unwrap, **sub["unwrap"]),
                   **top)


__all__ = ["Prediction", "as_mesh", "predict"]
