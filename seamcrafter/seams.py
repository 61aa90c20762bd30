"""Seams on disk, and projecting predicted 3D segments onto a mesh.

A seams file is JSON (``*.seams.json``), documented in ``docs/seams-format.md``::

    {
      "format": "seamcraft.seams",
      "version": 1,
      "mesh": {"path": "chair.obj", "fingerprint": "3f9c...", "vertices": 812, "faces": 1620},
      "source": "artist-uv",
      "edges": [[0, 5], [5, 9], ...],                 # mesh edges as vertex-index pairs, and/or
      "segments": [[[x, y, z], [x, y, z]], ...]       # 3D segments in the mesh's coordinates
    }

``edges`` are seam edges of that exact mesh (vertex indices of the welded mesh, see
:mod:`seamcrafter.mesh`). ``segments`` are what the model emits; they are turned into edges by
:func:`project_segments` -- each endpoint to its nearest mesh vertex, then the shortest edge path
between the two (the paper's projection). ``mesh.fingerprint`` ties the file to its mesh.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .errors import SeamsFileError
from .io_util import atomic_write_text, read_text
from .topology import edge_lookup, edge_topology, shortest_edge_paths

SEAMS_FORMAT = "seamcraft.seams"
SEAMS_VERSION = 1


@dataclass
class SeamSet:
    """Seams for one mesh: edges (k, 2) int64 and/or segments (s, 2, 3) float64."""

    edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    segments: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    mesh_fingerprint: str | None = None
    mesh_vertices: int | None = None
    mesh_faces: int | None = None
    mesh_path: str | None = None
    source: str | None = None
    extra: dict = field(default_factory=dict)

    @classmethod
    def for_mesh(cls, mesh, edges=None, segments=None, source=None, **extra):
        return cls(
            edges=np.zeros((0, 2), dtype=np.int64) if edges is None else np.asarray(edges, dtype=np.int64).reshape(-1, 2),
            segments=np.zeros((0, 2, 3)) if segments is None else np.asarray(segments, dtype=np.float64).reshape(-1, 2, 3),
            mesh_fingerprint=mesh.fingerprint(),
            mesh_vertices=mesh.n_vertices,
            mesh_faces=mesh.n_faces,
            mesh_path=mesh.source,
            source=source,
            extra=extra,
        )

    def to_json(self) -> dict:
        doc = {
            "format": SEAMS_FORMAT,
            "version": SEAMS_VERSION,
            "mesh": {
                "path": self.mesh_path,
                "fingerprint": self.mesh_fingerprint,
                "vertices": self.mesh_vertices,
                "faces": self.mesh_faces,
            },
            "source": self.source,
            "edges": np.sort(self.edges, axis=1).tolist(),
            "segments": self.segments.tolist(),
        }
        doc.update(self.extra)
        return doc


def seams_text(seams: SeamSet) -> str:
    """The JSON text of a seams file."""
    return json.dumps(seams.to_json(), separators=(",", ":")) + "\n"


def write_seams(path, seams: SeamSet) -> None:
    """Write a seams file atomically."""
    atomic_write_text(path, seams_text(seams))


def read_seams(path) -> SeamSet:
    """Read and validate a seams file. Raises :class:`SeamsFileError` naming the problem."""
    text = read_text(path, SeamsFileError, "seams file")
    if not text.strip():
        raise SeamsFileError(path, "empty file")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SeamsFileError(path, f"not JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(doc, dict) or doc.get("format") != SEAMS_FORMAT:
        raise SeamsFileError(path, f"not a seams file (no \"format\": \"{SEAMS_FORMAT}\")")
    if doc.get("version") != SEAMS_VERSION:
        raise SeamsFileError(path, f"unsupported seams file version {doc.get('version')!r} (this seamcraft reads {SEAMS_VERSION})")
    mesh = doc.get("mesh") or {}
    try:
        edges = np.asarray(doc.get("edges") or [], dtype=np.float64).reshape(-1, 2)
        segments = np.asarray(doc.get("segments") or [], dtype=np.float64).reshape(-1, 2, 3)
    except (ValueError, TypeError):
        raise SeamsFileError(path, "\"edges\" must be [[a, b], ...] and \"segments\" [[[x, y, z], [x, y, z]], ...]") from None
    if len(edges) and (not np.isfinite(edges).all() or (edges != np.round(edges)).any() or edges.min() < 0):
        raise SeamsFileError(path, "\"edges\" must hold non-negative integer vertex indices")
    if not np.isfinite(segments).all():
        raise SeamsFileError(path, "\"segments\" hold NaN or infinite coordinates")
    known = {"format", "version", "mesh", "source", "edges", "segments"}
    return SeamSet(
        edges=edges.astype(np.int64),
        segments=segments,
        mesh_fingerprint=mesh.get("fingerprint"),
        mesh_vertices=mesh.get("vertices"),
        mesh_faces=mesh.get("faces"),
        mesh_path=mesh.get("path"),
        source=doc.get("source"),
        extra={k: v for k, v in doc.items() if k not in known},
    )


def check_same_mesh(seams: SeamSet, mesh, seams_path) -> None:
    """Raise SeamsFileError if the seams file was made for a different mesh."""
    if seams.mesh_fingerprint is None:
        raise SeamsFileError(seams_path, "records no mesh fingerprint, so it can't be checked against the mesh")
    if seams.mesh_fingerprint != mesh.fingerprint():
        made_for = f" ({seams.mesh_path})" if seams.mesh_path else ""
        size = ""
        if seams.mesh_vertices is not None and seams.mesh_faces is not None:
            size = f", {seams.mesh_vertices} vertices / {seams.mesh_faces} faces vs {mesh.n_vertices} / {mesh.n_faces}"
        raise SeamsFileError(seams_path, f"was made for another mesh{made_for}: fingerprint mismatch{size}")


def seam_edges_for_mesh(seams: SeamSet, mesh, seams_path) -> np.ndarray:
    """All seam edges (k, 2) of ``mesh`` named by ``seams``: its edges plus projected segments.

    Checks the file belongs to the mesh and that every edge exists; raises SeamsFileError.
    """
    check_same_mesh(seams, mesh, seams_path)
    topo = edge_topology(mesh.F)
    edges = seams.edges
    if len(edges):
        ids = edge_lookup(topo.E, mesh.n_vertices)(edges)
        missing = edges[ids < 0]
        if len(missing):
            a, b = missing[0]
            raise SeamsFileError(seams_path, f"names {len(missing)} edges the mesh doesn't have (first: {a}-{b})")
    if len(seams.segments):
        projected = project_segments(mesh.V, mesh.F, seams.segments, topo=topo)
        edges = np.concatenate([edges, projected]) if len(edges) else projected
    if len(edges) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    return np.unique(np.sort(edges, axis=1), axis=0)


def project_segments(V: np.ndarray, F: np.ndarray, segments: np.ndarray, topo=None) -> np.ndarray:
    """Project 3D segments onto the mesh's edges (the paper's seam projection).

    V (n, 3), F (m, 3), segments (s, 2, 3). Each endpoint snaps to its nearest mesh vertex;
    the shortest path along mesh edges (Euclidean edge lengths) between the two snapped
    vertices becomes seam edges. Segments whose ends snap to one vertex, or to vertices in
    different connected components, contribute nothing. Returns unique edges (k, 2), sorted pairs.
    """
    segments = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 3)
    if len(segments) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    topo = topo or edge_topology(F)
    used = np.unique(F)
    tree = cKDTree(V[used])
    _, nearest = tree.query(segments.reshape(-1, 3))
    ends = used[nearest].reshape(-1, 2)
    E = topo.E
    w = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    w = np.maximum(w, 1e-12 * max(float(w.max()), 1e-300))  # zero-length edges still connect
    return shortest_edge_paths(V, E, w, ends)
