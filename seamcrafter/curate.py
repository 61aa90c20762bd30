"""Curate artist-UV meshes into training shards: load, repair, validate, extract seams, normalise.

``seamcraft curate INPUTS... -o CURATED`` (and :func:`curate`) turns a pile of mesh files into
Parquet shards with one row per accepted mesh (``docs/curated-format.md`` documents the schema),
``manifest.json`` and ``rejected.csv``. Per mesh, in a child process with a time limit:

1. **prescan**  -- OBJ/PLY face counts read from the text/header, so a huge mesh is rejected
   (``too_many_faces``) before it is parsed;
2. **load**     -- :func:`seamcrafter.mesh.load_mesh` (positions welded by value, per-corner UVs);
3. **repair**   -- :func:`repair`: merge duplicate vertices, drop faces with a repeated vertex,
   duplicate faces, degenerate (zero-area) faces and unreferenced vertices, never splitting an
   artist UV island. Done in numpy, on the per-corner (wedge) UVs directly: pymeshlab's filters
   keep wedge UVs but round them to float32 (measured: bevy__fox's come back up to 3e-8 off, so
   two corners differing only in float64 would merge and erase a seam), and they drop every
   degenerate/duplicate face, which splits islands on 8 corpus meshes (see :func:`repair`).
   Where no island is at stake the result equals pymeshlab's (tests/test_curate.py checks it);
4. **validate** -- :class:`CurateOptions` thresholds, checked in a fixed order; the first that
   fails is the rejection's reason code (:data:`REASONS`);
5. **seams**    -- the artist seams (:func:`seamcrafter.topology.uv_seam_mask`): interior edges
   where the UV is discontinuous; open-boundary edges are stored apart;
6. **normalise** -- centre the bounding box, divide by half its longest side: the mesh fits in
   [-1, 1]^3 and its longest side spans it exactly; original = V * scale + centre.

Shards, resumability and fan-out: the inputs (files, folders searched recursively, ``.txt``
lists of paths) are sorted and deduplicated; ``shard_index``/``num_shards`` keep the inputs whose
path hashes to the shard, so array jobs split a corpus with no coordinator. A shard's inputs are
cut into chunks of ``chunk_size``; each chunk becomes one Parquet file, written under a temp name
and renamed, carrying its accepted rows and, in its metadata, its members and rejections. A
chunk file is thus either complete or absent: a rerun skips the chunks present, and a run killed
at any moment (kill -9) then rerun gives the same rows as an uninterrupted one. The chunk's name
hashes its members (paths and content hashes), so a changed input list recomputes exactly the
chunks it touches. ``manifest.json`` and ``rejected.csv`` are rebuilt from the chunk files
(:func:`rebuild_manifest`); :func:`iter_curated` reads the chunk files only.

Library code: raises :class:`~seamcrafter.errors.SeamcraftError`, prints nothing; progress goes
to an optional :class:`Reporter`.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import time
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .errors import MeshError, OutputError, SeamcraftError
from .io_util import atomic_open, atomic_write_all, ensure_writable, file_sha256, parquet_meta
from .isolate import run_isolated
from .mesh import MESH_EXTENSIONS, weld
from .tolerances import TOL

SCHEMA_VERSION = 1
FORMAT = "seamcraft-curated"
META_KEY = b"seamcraft.curated"  # Parquet key-value metadata of every chunk file
MANIFEST = "manifest.json"
REJECTED = "rejected.csv"
LIST_EXTENSIONS = (".txt",)

# Stable rejection reason codes (rejected.csv's ``reason`` column), in the order they are checked.
REASONS = {
    "missing": "a path in a list file does not exist",
    "unreadable": "not a readable mesh file (junk, unsupported format, no faces, bad indices)",
    "duplicate": "same file content as an earlier input (kept once, under the first path)",
    "too_many_faces": "more faces than max_faces (found before parsing where the format allows)",
    "no_uv": "no face carries a UV, or every UV is the same point",
    "degenerate": "nothing left after repair (every face degenerate) or a zero-size bounding box",
    "too_few_faces": "fewer faces than min_faces after repair",
    "low_uv_coverage": "faces with UVs are a smaller share than min_uv_coverage",
    "non_manifold": "edges with three or more faces are a larger share than max_nonmanifold_edges",
    "fragmented_uv": "UV islands per face above max_islands_per_face (box/planar-mapped props)",
    "zero_area_uv": "faces collapsed to zero UV area above max_zero_area_uv",
    "uv_overlap": "UV overlap fraction above max_overlap (stacked or mirrored islands)",
    "timeout": "no result within timeout_s",
    "crashed": "the process curating it died (e.g. out of memory, a native crash)",
    "internal_error": "a bug in seamcraft (detail has the exception)",
}


@dataclass
class CurateOptions:
    """What counts as a usable artist-UV mesh, and how the work is cut up.

    Shares are fractions in [0, 1]; a mesh passes when its value is <= a max_* (>= a min_*).
    """

    min_faces: int = 10
    max_faces: int = 200_000
    min_uv_coverage: float = 0.95  # share of faces with a UV on all three corners
    max_overlap: float = 0.10  # seamcrafter.metrics.overlap_fraction of the artist layout
    max_zero_area_uv: float = 0.05  # share of UV faces with zero UV area (corpus README: 5%)
    max_islands_per_face: float = 0.25  # corpus README's fragmented_uv flag
    max_nonmanifold_edges: float = 0.01  # share of edges with >= 3 faces
    overlap_resolution: int = 1024  # raster used for the overlap fraction (the scorer's default)
    timeout_s: float = 300.0  # per mesh, in its own process
    chunk_size: int = 16  # meshes per Parquet file (the unit of resumption)

    def validation_dict(self) -> dict:
        """The options that decide which rows a run produces (a rerun must use the same)."""
        d = asdict(self)
        d.pop("timeout_s")
        return d

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.validation_dict(), sort_keys=True).encode()).hexdigest()[:16]

    def check(self) -> None:
        """Raise ValueError on nonsensical values (the CLI turns it into a usage error)."""
        if self.min_faces < 1 or self.max_faces < self.min_faces:
            raise ValueError(f"need 1 <= min_faces <= max_faces (got {self.min_faces}, {self.max_faces})")
        for name in ("min_uv_coverage", "max_overlap", "max_zero_area_uv", "max_nonmanifold_edges"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1] (got {v})")
        if self.max_islands_per_face < 0:
            raise ValueError("max_islands_per_face must be >= 0")
        if self.chunk_size < 1 or self.timeout_s <= 0:
            raise ValueError("chunk_size must be >= 1 and timeout_s > 0")


class Rejected(Exception):
    """A mesh fails curation: ``reason`` is a code from :data:`REASONS`, ``detail`` says why."""

    def __init__(self, reason: str, detail: str):
        assert reason in REASONS, reason
        self.reason, self.detail = reason, detail
        super().__init__(f"{reason}: {detail}")


# ----------------------------------------------------------------------------------------------
# repair
# ----------------------------------------------------------------------------------------------


@dataclass
class RepairReport:
    merged_vertices: int = 0  # vertices welded into another with the same position
    collapsed_faces: int = 0  # faces with a repeated vertex (after welding)
    duplicate_faces: int = 0  # same vertex set as an earlier face (same UVs, or dropped safely)
    degenerate_faces: int = 0  # zero 3D area (TOL.face_degenerate_rel, the scorer's definition), dropped
    kept_faces: int = 0  # degenerate or UV-different duplicate faces kept: dropping them splits an island
    unreferenced_vertices: int = 0
    face_index: np.ndarray | None = None  # (m',) the input face each output face is


def repair(V: np.ndarray, F: np.ndarray, uv: np.ndarray | None):
    """Clean a triangle mesh without changing its artist UV islands.

    V (n, 3) float, F (m, 3) int, uv (m, 3, 2) or None. Faces are only ever dropped, never
    re-wound or re-indexed, so every surviving corner keeps its exact UV. In order:

    1. merge vertices with identical positions; drop faces with a repeated vertex;
    2. drop exact duplicates: the vertex set and the UV at each vertex of an earlier face
       (they join the island of the face they copy through the same edges, so no island or
       seam between surviving faces changes);
    3. drop degenerate faces (zero 3D area) and duplicates whose UVs differ (a second UV
       sheet on the same triangle) -- except in an island that dropping them would split
       (a zero-area sliver can be the only UV-continuous link between two halves of an island:
       on the corpus, dropping every one turns homedecor_wine_rack's 509 islands into 569).
       In such an island, candidates are dropped one by one (face order) only while it stays
       in one piece; the others stay (``kept_faces``). An edge a dropped face shared with a
       surviving one becomes open boundary;
    4. drop unreferenced vertices.

    An island disappears only when all its faces go (a zero-area island; a duplicate sheet).
    Returns V' (n', 3) float64, F' (m', 3) int64, uv' (m', 3, 2) or None, :class:`RepairReport`
    (its ``face_index`` maps output faces to input faces); faces and vertices keep their order.
    """
    from .topology import uv_islands

    rep = RepairReport()
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    uv = None if uv is None else np.asarray(uv, dtype=np.float64)
    n0 = len(V)
    V, F = weld(V, F)
    rep.merged_vertices = n0 - len(V)
    collapsed = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 2] == F[:, 0])
    rep.collapsed_faces = int(collapsed.sum())
    F = F[~collapsed]
    uv = None if uv is None else uv[~collapsed]
    index = np.flatnonzero(~collapsed)
    m = len(F)
    if m == 0:
        rep.face_index = index
        return V[:0], F, uv, rep

    # duplicates: faces grouped by vertex set; within a group, exact = same UV at each vertex
    order = np.argsort(F, axis=1)
    Fs = np.take_along_axis(F, order, axis=1)
    _, first_of_set, set_id = np.unique(Fs, axis=0, return_index=True, return_inverse=True)
    set_id = set_id.reshape(-1)
    dup_set = first_of_set[set_id] != np.arange(m)  # not the first face with its vertex set
    if uv is not None:
        uvs = np.take_along_axis(uv, order[:, :, None], axis=1).reshape(m, 6) + 0.0
        key = np.concatenate([Fs, np.ascontiguousarray(uvs).view(np.int64)], axis=1)
        _, first_of_key, key_id = np.unique(key, axis=0, return_index=True, return_inverse=True)
        exact = first_of_key[key_id.reshape(-1)] != np.arange(m)
    else:
        exact = dup_set
    keep = ~exact
    p0, p1, p2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    dbl = np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)
    longest2 = np.maximum.reduce([((p1 - p0) ** 2).sum(1), ((p2 - p0) ** 2).sum(1), ((p2 - p1) ** 2).sum(1)])
    degenerate = ~(dbl > TOL.face_degenerate_rel * longest2) & keep
    candidate = (degenerate | dup_set) & keep
    if candidate.any() and uv is not None:
        # restore the candidates of every island that dropping them would split
        base = np.flatnonzero(keep)
        _, lab0 = uv_islands(F[base], uv[base])
        trial = ~candidate[base]
        _, lab1 = uv_islands(F[base][trial], uv[base][trial])
        sub = lab0[trial]
        has = sub >= 0
        pairs = np.unique(np.stack([sub[has], lab1[has]], axis=1), axis=0)
        split = np.flatnonzero(np.bincount(pairs[:, 0], minlength=int(lab0.max()) + 1) > 1)
        restore = np.zeros(m, dtype=bool)
        for x in split.tolist():
            restore[_needed(F, uv, base[lab0 == x], candidate)] = True
        rep.kept_faces = int(restore.sum())
        candidate &= ~restore
    rep.duplicate_faces = int((exact | (candidate & dup_set)).sum())
    rep.degenerate_faces = int((candidate & ~dup_set).sum())
    keep &= ~candidate
    F = F[keep]
    uv = None if uv is None else uv[keep]
    rep.face_index = index[keep]
    used = np.zeros(len(V), dtype=bool)
    used[F.reshape(-1)] = True
    rep.unreferenced_vertices = int((~used).sum())
    if rep.unreferenced_vertices:
        new_id = np.cumsum(used) - 1
        V, F = V[used], new_id[F]
    return V, F, uv, rep


_GREEDY_LIMIT = 256  # candidates in one island beyond which all of them simply stay


def _needed(F, uv, faces: np.ndarray, candidate: np.ndarray) -> np.ndarray:
    """The candidate faces of one island (``faces``, indices into F) that keep it in one piece:
    greedily, in face order, each candidate is dropped if the island stays connected without it."""
    from .topology import uv_islands

    cand = np.flatnonzero(candidate[faces])
    if len(cand) > _GREEDY_LIMIT:
        return faces[cand]
    present = np.ones(len(faces), dtype=bool)
    for j in cand.tolist():
        present[j] = False
        sub = faces[present]
        if uv_islands(F[sub], uv[sub])[0] != 1:
            present[j] = True
    return faces[present & candidate[faces]]


# ----------------------------------------------------------------------------------------------
# normalisation
# ----------------------------------------------------------------------------------------------


def normalise(V: np.ndarray):
    """Centre the bounding box and scale its longest side to span [-1, 1].

    V (n, 3). Returns (Vn (n, 3) float64, centre (3,), scale) with V = Vn * scale + centre.
    Raises Rejected('degenerate') for a zero-size box.
    """
    V = np.asarray(V, dtype=np.float64)
    lo, hi = V.min(axis=0), V.max(axis=0)
    centre = (lo + hi) / 2
    scale = float((hi - lo).max() / 2)
    if not scale > 0 or not math.isfinite(scale):
        raise Rejected("degenerate", "all vertices at one point")
    return np.clip((V - centre) / scale, -1.0, 1.0), centre, scale


# ----------------------------------------------------------------------------------------------
# one mesh
# ----------------------------------------------------------------------------------------------


def prescan_faces(path) -> int | None:
    """A lower bound on the triangle count read without parsing the mesh, or None if unknown.

    OBJ: the number of ``f`` lines (polygons become >= 1 triangle each); PLY: the header's
    ``element face N``; binary STL: the count in its header; GLB/glTF: the triangles of each
    mesh some node uses, counted once (instances only add)."""
    p = Path(path)
    ext = p.suffix.lower()
    try:
        if ext == ".obj":
            n, tail = 0, b"\n"
            with open(p, "rb") as fh:
                while block := fh.read(1 << 22):
                    data = tail[-1:] + block
                    n += data.count(b"\nf ") + data.count(b"\nf\t")
                    tail = block
            return n
        if ext == ".ply":
            with open(p, "rb") as fh:
                head = fh.read(1 << 16)
            for line in head.split(b"\n"):
                parts = line.split()
                if len(parts) == 3 and parts[0] == b"element" and parts[1] == b"face":
                    return int(parts[2])
                if line.strip() == b"end_header":
                    break
        if ext in (".glb", ".gltf"):
            return _gltf_triangles(p)
        if ext == ".stl":
            with open(p, "rb") as fh:
                head = fh.read(84)
            if len(head) == 84 and head[:5].lower() != b"solid":
                n = int.from_bytes(head[80:84], "little")
                if p.stat().st_size == 84 + 50 * n:
                    return n
    except (OSError, ValueError, KeyError, TypeError, IndexError, AttributeError):
        return None
    return None


def _gltf_triangles(p: Path) -> int | None:
    """Triangles of the meshes a glTF's nodes use, from its JSON (no buffers read)."""
    with open(p, "rb") as fh:
        if p.suffix.lower() == ".glb":
            head = fh.read(20)
            if len(head) < 20 or head[:4] != b"glTF" or head[16:20] != b"JSON":
                return None
            doc = json.loads(fh.read(int.from_bytes(head[12:16], "little")))
        else:
            doc = json.loads(fh.read())
    accessors = doc.get("accessors", [])
    used = {n["mesh"] for n in doc.get("nodes", []) if "mesh" in n}
    n = 0
    for k in used:
        for prim in doc["meshes"][k].get("primitives", []):
            if prim.get("mode", 4) != 4:  # points, lines, strips and fans: leave them to the loader
                continue
            acc = prim["indices"] if "indices" in prim else prim["attributes"]["POSITION"]
            n += int(accessors[acc]["count"]) // 3
    return n


def curate_mesh(path, options: CurateOptions) -> dict:
    """Curate one mesh file. Returns the row (see docs/curated-format.md) without id/source/
    sha256, which the caller adds. Raises :class:`Rejected` with a reason code."""
    from .mesh import load_mesh
    from .metrics import evaluate, face_geometry
    from .topology import edge_topology, uv_islands, uv_seam_mask

    o = options
    pre = prescan_faces(path)
    if pre is not None and pre > o.max_faces:
        raise Rejected("too_many_faces", f"at least {pre} faces > max_faces {o.max_faces} (not parsed)")
    try:
        mesh = load_mesh(path)
    except MeshError as err:
        raise Rejected("unreadable", err.problem) from None
    if mesh.n_faces > o.max_faces:
        raise Rejected("too_many_faces", f"{mesh.n_faces} faces > max_faces {o.max_faces}")
    if not mesh.has_uv():
        raise Rejected("no_uv", "no face has UV coordinates")
    finite = mesh.uv[np.isfinite(mesh.uv).all(axis=(1, 2))]
    if not (np.ptp(finite.reshape(-1, 2), axis=0) > 0).any():
        raise Rejected("no_uv", f"every UV is the same point {tuple(finite[0, 0].tolist())} (UVs lost in conversion)")
    faces_in, vertices_in = mesh.n_faces + mesh.dropped_faces, mesh.n_vertices
    islands_in = uv_islands(mesh.F, mesh.uv)[0]
    V, F, uv, rep = repair(mesh.V, mesh.F, mesh.uv)
    rep.collapsed_faces += mesh.dropped_faces  # load_mesh dropped these already
    m = len(F)
    if m == 0:
        raise Rejected("degenerate", "no faces left after repair (all degenerate)")
    if m < o.min_faces:
        raise Rejected("too_few_faces", f"{m} faces < min_faces {o.min_faces}")

    has_uv = np.isfinite(uv).all(axis=(1, 2))
    if not has_uv.any():
        raise Rejected("no_uv", "no face with UVs left after repair")
    coverage = float(has_uv.mean())
    if coverage < o.min_uv_coverage:
        raise Rejected("low_uv_coverage", f"UVs on {coverage:.1%} of faces < {o.min_uv_coverage:.0%}")
    topo = edge_topology(F)
    nonmanifold = int((topo.face_count > 2).sum())
    nm_share = nonmanifold / max(topo.n_edges, 1)
    if nm_share > o.max_nonmanifold_edges:
        raise Rejected("non_manifold", f"{nonmanifold} of {topo.n_edges} edges ({nm_share:.1%}) have 3+ faces "
                                       f"> {o.max_nonmanifold_edges:.1%}")
    n_islands, _ = uv_islands(F, uv, topo)
    per_face = n_islands / int(has_uv.sum())
    if per_face > o.max_islands_per_face:
        raise Rejected("fragmented_uv", f"{n_islands} UV islands on {int(has_uv.sum())} faces "
                                        f"({per_face:.2f} per face) > {o.max_islands_per_face:g}")

    ev = evaluate(V, F, uv, overlap_resolution=o.overlap_resolution)
    s = ev.scores
    # zero UV area: measured faces with a vanishing singular value, plus the faces of islands
    # collapsed to zero UV area (the scorer leaves those out of its means; so it does faces of
    # zero 3D area, which repair kept to hold an island together -- those don't count here)
    flat3d = face_geometry(V, F).degenerate
    zero_uv = s.zero_area_uv_faces + int((has_uv & ~ev.measured & ~flat3d).sum())
    zero_share = zero_uv / int(has_uv.sum())
    if zero_share > o.max_zero_area_uv:
        raise Rejected("zero_area_uv", f"{zero_uv} UV faces ({zero_share:.1%}) have zero UV area > {o.max_zero_area_uv:.0%}")
    if s.overlap_fraction > o.max_overlap:
        raise Rejected("uv_overlap", f"{s.overlap_fraction:.1%} of the UV layout is covered twice > {o.max_overlap:.0%}")

    seam = uv_seam_mask(F, uv, topo)
    boundary = topo.face_count == 1
    seam_edges = topo.E[seam & ~boundary]
    boundary_edges = topo.E[boundary]
    Vn, centre, scale = normalise(V)
    stats = {
        "faces": m,
        "vertices": len(V),
        "faces_in": int(faces_in),
        "vertices_in": int(vertices_in),
        "islands": int(n_islands),
        "islands_in": int(islands_in),
        "components": _face_components(F, topo),
        "seam_edges": len(seam_edges),
        "boundary_edges": len(boundary_edges),
        "nonmanifold_edges": nonmanifold,
        "artist_distortion": _finite_or_none(s.distortion),
        "symmetric_dirichlet": _finite_or_none(s.symmetric_dirichlet),
        "texel_off_2x": _finite_or_none(s.texel_off_2x),
        "area_distortion_worst": _finite_or_none(s.area_distortion_worst),
        "flipped_fraction": float(s.flipped_fraction),
        "uv_coverage": coverage,
        "overlap_fraction": float(s.overlap_fraction),
        "zero_area_uv_share": float(zero_share),
        "islands_per_face": float(per_face),
        "seam_length": float(s.seam_length),
        "merged_vertices": rep.merged_vertices,
        "collapsed_faces": rep.collapsed_faces,
        "degenerate_faces": rep.degenerate_faces,
        "duplicate_faces": rep.duplicate_faces,
        "kept_faces": rep.kept_faces,
        "unreferenced_vertices": rep.unreferenced_vertices,
    }
    return {
        "V": Vn.astype(np.float32),
        "F": F.astype(np.int32),
        "seam_edges": seam_edges.astype(np.int32),
        "boundary_edges": boundary_edges.astype(np.int32),
        "uv": uv.astype(np.float32),
        "centre": centre,
        "scale": scale,
        "stats": stats,
    }


def _face_components(F: np.ndarray, topo) -> int:
    """Connected components of faces sharing an edge (any edge, manifold or not)."""
    from .topology import _components

    e_sorted = topo.EMAP.reshape(-1)[topo.order]
    same = e_sorted[1:] == e_sorted[:-1]  # consecutive corners of one edge: join their faces
    n, _ = _components(len(F), topo.order[:-1][same] // 3, topo.order[1:][same] // 3)
    return int(n)


def _finite_or_none(x):
    return float(x) if x is not None and math.isfinite(x) else None


def _child_curate(path: str, options: CurateOptions):
    """What the child process runs: ("ok", row) or ("rejected", reason, detail)."""
    _die_with_parent()
    try:
        return ("ok", curate_mesh(path, options))
    except Rejected as r:
        return ("rejected", r.reason, r.detail)
    except MemoryError:
        return ("rejected", "crashed", "out of memory")


def _die_with_parent():
    """Linux: the kernel kills this child if the thread that forked it dies (a kill -9'd run
    must not leave orphans curating on)."""
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux/glibc: the timeout still bounds a stall
        return


# ----------------------------------------------------------------------------------------------
# inputs and shards
# ----------------------------------------------------------------------------------------------


@dataclass
class InputEntry:
    source: str  # the path as given (or as joined from a list file)
    path: Path
    missing: bool = False  # named by a list file but not there: rejected 'missing'


def find_inputs(inputs) -> list[InputEntry]:
    """Files, folders (recursive) and ``.txt`` lists (one path per line, ``#`` comments, relative
    to the list's folder) -> entries sorted by source, deduplicated by resolved path.

    Raises MeshError for a command-line path that doesn't exist, an empty folder, or a file
    that is neither a mesh nor a list. Entries of a list file that don't exist are kept as
    ``missing`` (rejected with that reason) so one stale line doesn't stop a cluster job."""
    if not inputs:
        raise MeshError(None, "no inputs given")
    found: list[InputEntry] = []

    def add_path(p: Path, from_list: bool):
        if p.is_dir():
            found.extend(InputEntry(str(q), q) for q in sorted(p.rglob("*"))
                         if q.is_file() and q.suffix.lower() in MESH_EXTENSIONS)
        elif p.is_file() or from_list:
            found.append(InputEntry(str(p), p, missing=not p.exists()))

    for item in inputs:
        p = Path(item)
        if not p.exists():
            raise MeshError(p, "no such file or folder")
        if p.is_dir():
            before = len(found)
            add_path(p, False)
            if len(found) == before:
                raise MeshError(p, f"folder holds no mesh files ({', '.join(MESH_EXTENSIONS)})")
        elif p.suffix.lower() in LIST_EXTENSIONS:
            try:
                lines = p.read_text(encoding="utf-8").splitlines()
            except (OSError, UnicodeDecodeError) as exc:
                raise MeshError(p, f"can't read the list ({getattr(exc, 'strerror', None) or exc})") from None
            for line in lines:
                line = line.strip()
                if line and not line.startswith("#"):
                    q = Path(line)
                    add_path(q if q.is_absolute() else p.parent / q, True)
        elif p.suffix.lower() in MESH_EXTENSIONS:
            add_path(p, False)
        else:
            raise MeshError(p, f"not a mesh ({', '.join(MESH_EXTENSIONS)}) nor a .txt list of paths")
    found.sort(key=lambda e: e.source)
    out, seen = [], set()
    for e in found:
        key = os.path.realpath(e.path)
        if key not in seen:
            seen.add(key)
            out.append(e)
    return out


def shard_of(source: str, num_shards: int) -> int:
    """The shard an input belongs to: a hash of its path, so adding files moves no others."""
    return int.from_bytes(hashlib.sha256(source.encode("utf-8")).digest()[:8], "big") % num_shards


@dataclass
class Chunk:
    index: int
    name: str  # part-SSSS-of-NNNN-CCCCC-HHHHHHHH.parquet
    members: list  # [(entry, sha256 or None)]


def shard_prefix(shard_index: int, num_shards: int) -> str:
    return f"part-{shard_index:04d}-of-{num_shards:04d}-"


def plan_chunks(entries: list[InputEntry], shard_index: int, num_shards: int, chunk_size: int) -> list[Chunk]:
    """This shard's inputs, hashed, cut into chunks named after their members."""
    mine = [e for e in entries if shard_of(e.source, num_shards) == shard_index]
    hashed = []
    for e in mine:
        try:
            digest = None if e.missing else file_sha256(e.path)
        except OSError:
            digest = None
        hashed.append((e, digest))
    chunks = []
    for c, start in enumerate(range(0, len(hashed), chunk_size)):
        members = hashed[start : start + chunk_size]
        h = hashlib.sha256(json.dumps([[e.source, d] for e, d in members]).encode()).hexdigest()[:8]
        chunks.append(Chunk(c, f"{shard_prefix(shard_index, num_shards)}{c:05d}-{h}.parquet", members))
    return chunks


# ----------------------------------------------------------------------------------------------
# Parquet rows
# ----------------------------------------------------------------------------------------------

STAT_FIELDS = (  # (name, type) of the stats struct; docs/curated-format.md says what each is
    ("faces", "int64"), ("vertices", "int64"), ("faces_in", "int64"), ("vertices_in", "int64"),
    ("islands", "int64"), ("islands_in", "int64"), ("components", "int64"), ("seam_edges", "int64"), ("boundary_edges", "int64"),
    ("nonmanifold_edges", "int64"), ("artist_distortion", "float64"), ("symmetric_dirichlet", "float64"),
    ("flipped_fraction", "float64"), ("uv_coverage", "float64"), ("overlap_fraction", "float64"),
    ("zero_area_uv_share", "float64"), ("islands_per_face", "float64"), ("seam_length", "float64"),
    ("merged_vertices", "int64"), ("collapsed_faces", "int64"), ("degenerate_faces", "int64"),
    ("duplicate_faces", "int64"), ("kept_faces", "int64"), ("unreferenced_vertices", "int64"),
    # texel stretch of the artist layout (since 2026-12-25: chunks written before lack them)
    ("texel_off_2x", "float64"), ("area_distortion_worst", "float64"),
)


def arrow_schema():
    import pyarrow as pa

    return pa.schema([
        ("id", pa.string()),
        ("source", pa.string()),
        ("sha256", pa.string()),
        ("n_vertices", pa.int32()),
        ("n_faces", pa.int32()),
        ("V", pa.list_(pa.float32())),  # (n, 3) row-major, normalised into [-1, 1]^3
        ("F", pa.list_(pa.int32())),  # (m, 3)
        ("seam_edges", pa.list_(pa.int32())),  # (k, 2) sorted vertex pairs
        ("boundary_edges", pa.list_(pa.int32())),  # (b, 2)
        ("uv", pa.list_(pa.float32())),  # (m, 3, 2) per corner, NaN = face without UV
        ("centre", pa.list_(pa.float64(), 3)),
        ("scale", pa.float64()),
        ("stats", pa.struct([(n, getattr(pa, t)()) for n, t in STAT_FIELDS])),
    ])


def rows_table(rows: list[dict], meta: dict):
    """Accepted rows -> a pyarrow Table with the schema above and ``meta`` in its metadata."""
    import pyarrow as pa

    schema = arrow_schema()
    cols = {name: [] for name in schema.names}
    for r in rows:
        cols["id"].append(r["id"])
        cols["source"].append(r["source"])
        cols["sha256"].append(r["sha256"])
        cols["n_vertices"].append(len(r["V"]))
        cols["n_faces"].append(len(r["F"]))
        for k in ("V", "F", "seam_edges", "boundary_edges", "uv"):
            cols[k].append(np.ascontiguousarray(r[k]).reshape(-1))
        cols["centre"].append([float(x) for x in r["centre"]])
        cols["scale"].append(float(r["scale"]))
        cols["stats"].append({n: r["stats"].get(n) for n, _ in STAT_FIELDS})
    arrays = []
    for f in schema:
        if f.name in ("V", "F", "seam_edges", "boundary_edges", "uv"):
            arrays.append(_list_array(cols[f.name], f.type))
        else:
            arrays.append(pa.array(cols[f.name], type=f.type))
    full_meta = {META_KEY: json.dumps(meta, sort_keys=True).encode("utf-8"),
                 b"schema_version": str(SCHEMA_VERSION).encode()}
    return pa.Table.from_arrays(arrays, schema=schema.with_metadata(full_meta))


def _list_array(parts: list[np.ndarray], list_type):
    """A ListArray from flat numpy arrays without a Python loop over the values."""
    import pyarrow as pa

    value_type = list_type.value_type
    np_dtype = np.float32 if value_type == pa.float32() else np.int32
    lengths = np.array([len(p) for p in parts], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int32)
    values = np.concatenate(parts).astype(np_dtype) if parts else np.zeros(0, np_dtype)
    return pa.ListArray.from_arrays(pa.array(offsets, type=pa.int32()), pa.array(values, type=value_type))


def write_chunk(path: Path, rows: list[dict], meta: dict) -> None:
    """One chunk file, atomically (temp file + rename): complete or absent."""
    import pyarrow.parquet as pq

    table = rows_table(rows, meta)
    with atomic_open(path, "wb") as fh:
        pq.write_table(table, fh, compression="zstd")


def chunk_meta(path) -> dict:
    """The seamcraft metadata of a chunk file (members, rejections, shard, options)."""
    return parquet_meta(path, META_KEY, SCHEMA_VERSION, "seamcraft curated chunk")


def chunk_files(folder) -> list[Path]:
    """The complete chunk files in a curated folder, sorted by name (temp files excluded)."""
    return sorted(p for p in Path(folder).glob("part-*.parquet") if p.is_file())


# ----------------------------------------------------------------------------------------------
# the public read API
# ----------------------------------------------------------------------------------------------


@dataclass
class CuratedMesh:
    """One curated mesh as the tokenizer and the training code see it.

    V (n, 3) float32 in [-1, 1]^3; F (m, 3) int32; seam_edges (k, 2) int32 interior artist
    seams; boundary_edges (b, 2) int32 open boundary; uv (m, 3, 2) float32 per-corner artist UVs
    (NaN rows: faces without UV); original positions = V * scale + centre.
    """

    id: str
    source: str
    V: np.ndarray
    F: np.ndarray
    seam_edges: np.ndarray
    boundary_edges: np.ndarray
    uv: np.ndarray
    centre: np.ndarray
    scale: float
    stats: dict
    sha256: str = ""


def iter_curated(folder, batch_size: int = 32) -> Iterator[CuratedMesh]:
    """Every mesh of a curated folder: chunk file by chunk file (sorted names), rows in source
    order within a chunk. Each id is yielded once (a file curated by two shards under two
    paths: the first wins). Reads the chunk files only (manifest.json is not needed)."""
    import pyarrow.parquet as pq

    folder = Path(folder)
    if not folder.is_dir():
        raise SeamcraftError(folder, "no such curated folder")
    seen: set = set()
    for path in chunk_files(folder):
        chunk_meta(path)  # checks the schema version
        pf = pq.ParquetFile(str(path))
        for batch in pf.iter_batches(batch_size=batch_size):
            cols = {name: batch.column(name) for name in batch.schema.names}
            flat = {k: _flat(cols[k]) for k in ("V", "F", "seam_edges", "boundary_edges", "uv")}
            ids = cols["id"].to_pylist()
            sources = cols["source"].to_pylist()
            shas = cols["sha256"].to_pylist()
            centres = cols["centre"].to_pylist()
            scales = cols["scale"].to_pylist()
            stats = cols["stats"].to_pylist()
            for i in range(batch.num_rows):
                if ids[i] in seen:
                    continue
                seen.add(ids[i])

                yield CuratedMesh(
                    id=ids[i], source=sources[i],
                    V=_row(flat["V"], i, (-1, 3)), F=_row(flat["F"], i, (-1, 3)),
                    seam_edges=_row(flat["seam_edges"], i, (-1, 2)),
                    boundary_edges=_row(flat["boundary_edges"], i, (-1, 2)),
                    uv=_row(flat["uv"], i, (-1, 3, 2)),
                    centre=np.asarray(centres[i], dtype=np.float64), scale=float(scales[i]),
                    stats=stats[i], sha256=shas[i],
                )


def _row(flat, i: int, shape) -> np.ndarray:
    """Row i of a flattened list column, reshaped; a copy (writable, its own memory)."""
    values, offsets = flat
    return values[offsets[i] : offsets[i + 1]].reshape(shape).copy()


def _flat(arr):
    """(values, offsets) of a ListArray as numpy: row i is values[offsets[i]:offsets[i + 1]]
    (``.values`` ignores a slice's offset and ``.offsets`` index into it, so they agree)."""
    return arr.values.to_numpy(zero_copy_only=False), arr.offsets.to_numpy()


def read_manifest(folder) -> dict:
    """The manifest of a curated folder, rebuilt from its chunk files and shard parts (the same
    as manifest.json after the last job finished; nothing is written)."""
    return _manifest(Path(folder))[0]


# ----------------------------------------------------------------------------------------------
# manifest
# ----------------------------------------------------------------------------------------------


def _part_name(shard_index: int, num_shards: int) -> str:
    return f"manifest-{shard_index:04d}-of-{num_shards:04d}.json"


def _read_parts(folder: Path) -> list[dict]:
    parts = []
    for p in sorted(folder.glob("manifest-*-of-*.json")):
        try:
            parts.append(json.loads(p.read_text(encoding="utf-8")))
        except (OSError, ValueError):
            raise SeamcraftError(p, "unreadable manifest part (delete it and rerun that shard)") from None
    return parts


def _manifest(folder: Path):
    """(manifest dict, rejected rows) from the chunk files and shard parts present."""
    import pyarrow.parquet as pq

    parts = _read_parts(folder)
    files, rejected, first_source = [], [], {}
    accepted = 0
    faces = []
    for path in chunk_files(folder):
        meta = chunk_meta(path)
        tbl = pq.read_table(str(path), columns=["id", "source", "sha256", "n_faces"]).to_pylist()
        for row in tbl:
            if row["id"] in first_source:  # the same file curated by another shard, under another path
                rejected.append({"source": row["source"], "sha256": row["sha256"], "reason": "duplicate",
                                 "detail": f"same content as {first_source[row['id']]} (another shard)"})
                continue
            first_source[row["id"]] = row["source"]
            accepted += 1
            faces.append(row["n_faces"])
        rejected.extend(meta["rejected"])
        files.append({"file": path.name, "shard": meta["shard_index"], "chunk": meta["chunk"],
                      "rows": len(tbl), "rejected": len(meta["rejected"]), "members": len(meta["members"])})
    by_reason: dict = {}
    for r in rejected:
        by_reason[r["reason"]] = by_reason.get(r["reason"], 0) + 1
    rejected.sort(key=lambda r: r["source"])
    num_shards = parts[0]["num_shards"] if parts else None
    done_chunks = {f["file"] for f in files}
    shards = []
    for p in parts:
        present = sum(c in done_chunks for c in p["chunks"])
        shards.append({"shard_index": p["shard_index"], "inputs": p["inputs"], "chunks": len(p["chunks"]),
                       "chunks_present": present, "complete": present == len(p["chunks"]),
                       "seconds": p.get("seconds"), "finished_at": p.get("finished_at")})
    manifest = {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "seamcraft_version": __version__,
        "options": parts[0]["options"] if parts else None,
        "num_shards": num_shards,
        "shards": shards,
        "complete": bool(parts) and len(parts) == num_shards and all(s["complete"] for s in shards),
        "counts": {"inputs": accepted + len(rejected), "accepted": accepted, "rejected": len(rejected),
                   "rejected_by_reason": dict(sorted(by_reason.items()))},
        "faces": _quantiles(faces),
        "files": files,
    }
    return manifest, rejected


def _quantiles(xs):
    if not xs:
        return None
    a = np.asarray(xs)
    return {"min": int(a.min()), "median": float(np.median(a)), "max": int(a.max()), "total": int(a.sum())}


def rebuild_manifest(folder) -> dict:
    """Rewrite manifest.json and rejected.csv from the chunk files present; returns the manifest.

    Each job of a sharded run calls it when it finishes; run it again (``seamcraft curate
    --rebuild-manifest -o DIR``) once all jobs are done if two finished at the same moment."""
    folder = Path(folder)
    manifest, rejected = _manifest(folder)
    for p in [*folder.glob(f".{MANIFEST}.*.part"), *folder.glob(f".{REJECTED}.*.part")]:
        try:  # a killed job's temp files; another job's write in flight is seconds old
            if time.time() - p.stat().st_mtime > 600:
                p.unlink()
        except OSError:
            pass
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["file", "reason", "detail", "sha256"])
    for r in rejected:
        w.writerow([r["source"], r["reason"], r["detail"], r.get("sha256") or ""])
    atomic_write_all([(folder / MANIFEST, (json.dumps(manifest, indent=1) + "\n").encode("utf-8")),
                      (folder / REJECTED, buf.getvalue().encode("utf-8"))])
    return manifest


# ----------------------------------------------------------------------------------------------
# the run
# ----------------------------------------------------------------------------------------------


class Reporter:
    """Progress hooks; the CLI's draws a bar. The default does nothing."""

    def start(self, total: int, done: int) -> None: ...

    def advance(self, source: str, status: str) -> None: ...


@dataclass
class CurateResult:
    manifest: dict  # the whole folder's (all shards present)
    shard_inputs: int  # inputs of this shard
    chunks: int  # chunks of this shard
    chunks_resumed: int  # already complete before this run
    processed: int  # meshes curated in this run
    accepted: int  # this run's accepted meshes
    rejected_by_reason: dict = field(default_factory=dict)  # this run's
    seconds: float = 0.0

    @property
    def meshes_per_s(self) -> float:
        return self.processed / self.seconds if self.seconds > 0 else 0.0


def curate(inputs, out_dir, options: CurateOptions | None = None, shard_index: int = 0, num_shards: int = 1,
           workers: int = 1, reporter: Reporter | None = None) -> CurateResult:
    """Curate ``inputs`` into ``out_dir`` (this shard's chunks only), resuming what is there."""
    options = options or CurateOptions()
    options.check()
    if not 0 <= shard_index < num_shards:
        raise ValueError(f"shard index {shard_index} not in [0, {num_shards})")
    reporter = reporter or Reporter()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(out, "is a file, not a folder (-o takes the curated folder)")
    entries = find_inputs(inputs)  # bad inputs fail before anything is created
    ensure_writable(out / MANIFEST)
    _check_compatible(out, options, num_shards)
    t0 = time.perf_counter()
    chunks = plan_chunks(entries, shard_index, num_shards, options.chunk_size)
    expected = {c.name for c in chunks}
    prefix = shard_prefix(shard_index, num_shards)
    # leftovers of this shard: temp files of a killed run, chunks of an older input list
    part_name = _part_name(shard_index, num_shards)
    for p in [*out.glob(f".{prefix}*"), *out.glob(f".{part_name}.*.part")]:
        p.unlink(missing_ok=True)
    for p in out.glob(f"{prefix}*.parquet"):
        if p.name not in expected:
            p.unlink(missing_ok=True)
    part = {"format": FORMAT, "schema_version": SCHEMA_VERSION, "seamcraft_version": __version__,
            "shard_index": shard_index, "num_shards": num_shards, "options": options.validation_dict(),
            "options_fingerprint": options.fingerprint(), "inputs": sum(len(c.members) for c in chunks),
            "chunks": [c.name for c in chunks], "started_at": _now(), "finished_at": None, "seconds": None}
    atomic_write_all([(out / part_name, json.dumps(part, indent=1).encode("utf-8"))])

    todo = [c for c in chunks if not (out / c.name).exists()]
    result = CurateResult(manifest={}, shard_inputs=part["inputs"], chunks=len(chunks),
                          chunks_resumed=len(chunks) - len(todo), processed=0, accepted=0)
    reporter.start(sum(len(c.members) for c in todo), part["inputs"] - sum(len(c.members) for c in todo))
    _warm_imports()

    # per chunk: rows and rejections as they arrive; a chunk is written once all its members are in
    state = {c.index: {"rows": {}, "rejected": {}, "left": len(c.members)} for c in todo}

    def settle(c: Chunk, k: int, outcome):
        entry, digest = c.members[k]
        st = state[c.index]
        if outcome[0] == "ok":
            row = dict(outcome[1], id=digest[:16], source=entry.source, sha256=digest)
            st["rows"][k] = row
            result.accepted += 1
            status = "accepted"
        else:
            _, reason, detail = outcome
            st["rejected"][k] = {"source": entry.source, "sha256": digest, "reason": reason, "detail": detail}
            result.rejected_by_reason[reason] = result.rejected_by_reason.get(reason, 0) + 1
            status = reason
        result.processed += 1
        st["left"] -= 1
        reporter.advance(entry.source, status)
        if st["left"] == 0:
            meta = {"format": FORMAT, "schema_version": SCHEMA_VERSION, "seamcraft_version": __version__,
                    "shard_index": shard_index, "num_shards": num_shards, "chunk": c.index,
                    "options_fingerprint": options.fingerprint(),
                    "members": [[e.source, d] for e, d in c.members],
                    "rejected": [st["rejected"][i] for i in sorted(st["rejected"])]}
            write_chunk(out / c.name, [st["rows"][i] for i in sorted(st["rows"])], meta)
            del state[c.index]

    # planned rejections need no process: missing, unreadable (no hash), duplicate content
    first_of: dict = {}
    for ch in chunks:
        for e, d in ch.members:
            if d is not None:
                first_of.setdefault(d, e.source)
    tasks = []
    for c in todo:
        for k, (e, d) in enumerate(c.members):
            if e.missing:
                settle(c, k, ("rejected", "missing", "listed but no such file"))
            elif d is None:
                settle(c, k, ("rejected", "unreadable", "can't read the file"))
            elif first_of[d] != e.source:
                settle(c, k, ("rejected", "duplicate", f"same content as {first_of[d]}"))
            else:
                tasks.append((c, k))

    def one(c: Chunk, k: int):
        o = run_isolated(_child_curate, str(c.members[k][0].path), options, timeout=options.timeout_s)
        if o.status == "ok":
            return o.value
        if o.status == "timeout":
            return ("rejected", "timeout", f"no result within {options.timeout_s:g} s")
        if o.status == "crashed":
            return ("rejected", "crashed", o.error or "child died")
        return ("rejected", "internal_error", (o.error or "").strip().splitlines()[0][:300] if o.error else "error")

    if workers <= 1:
        for c, k in tasks:
            settle(c, k, one(c, k))
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            pending = {}
            it = iter(tasks)
            for c, k in it:
                pending[pool.submit(one, c, k)] = (c, k)
                if len(pending) >= 2 * workers:
                    break
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    c, k = pending.pop(f)
                    settle(c, k, f.result())
                    nxt = next(it, None)
                    if nxt is not None:
                        pending[pool.submit(one, *nxt)] = nxt

    result.seconds = time.perf_counter() - t0
    part.update(finished_at=_now(), seconds=round(result.seconds, 3), processed=result.processed)
    atomic_write_all([(out / part_name, json.dumps(part, indent=1).encode("utf-8"))])
    result.manifest = rebuild_manifest(out)
    return result


def _check_compatible(out: Path, options: CurateOptions, num_shards: int) -> None:
    """A folder holds one run: same options and shard count for every job writing into it."""
    if not out.is_dir():
        return
    for part in _read_parts(out):
        if part.get("num_shards") != num_shards:
            raise SeamcraftError(out, f"holds a curate run with --num-shards {part.get('num_shards')}, not "
                                      f"{num_shards} (curate into a new folder, or delete this one)")
        if part.get("options_fingerprint") != options.fingerprint():
            theirs = part.get("options", {})
            diff = ", ".join(f"{k} {theirs.get(k)} -> {v}" for k, v in options.validation_dict().items()
                             if theirs.get(k) != v)
            raise SeamcraftError(out, f"holds a curate run with other options ({diff}); curate into a new "
                                      "folder, or delete this one")


def _warm_imports():
    """Import in the parent what each forked child needs, so children start warm."""
    import pyarrow.parquet  # noqa: F401
    import trimesh  # noqa: F401

    from . import metrics, topology  # noqa: F401


def _now() -> str:
    import datetime as _dt

    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
