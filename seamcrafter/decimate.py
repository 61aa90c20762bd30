"""The search proxy's decimation: a coarser copy of a mesh whose vertices are a subset of its own.

:func:`decimate_to` makes it. Until 2026-12-18 (e9eb006) it was MeshLab's quadric edge collapse alone
(pymeshlab, :func:`meshlab_collapse`), which keeps the topology, the boundary and the normals, at
20-40 us a collapse: 0.7 s of CPU for the tea set's 40k faces (a sixth of predict's work there),
13.6 s for a 327k-face scan (half of it).

meshoptimizer's simplifier (the optional ``fast`` extra, ``pip install 'seamcraft[fast]'``) also
collapses edges onto vertices of the mesh, 30-60x faster, but checks no link condition: it can
pinch a surface into a non-manifold edge or vertex, or close a handle without a trace. So when
it is installed (:func:`fast_collapse`):

1. meshoptimizer collapses the mesh to the target, its boundary locked;
2. where that pinched the surface, the pinched vertices and their one-ring are locked, and it
   collapses the mesh again (at most ``LOCK_ROUNDS`` times; a noisy 327k-face sphere needs 4);
3. every part (connected component) whose topology still differs from the mesh's -- Euler
   characteristic, components, boundary edges, non-manifold edges -- is put back as it was
   (the sci-fi helmet's parts with handles close them cleanly), and MeshLab collapses those
   parts to the faces meshoptimizer had left them -- or the whole mesh, as before, where those
   parts hold most of its faces (``MOSTLY_RESTORED``).

Without meshoptimizer, or where it fails, MeshLab collapses the whole mesh. meshoptimizer to
twice the target and MeshLab the rest was measured too, and not kept: on a noisy sphere the
search then made 428 islands where either alone makes 30-40 (docs/predict.md, 2026-12-18, e9eb006).
"""

from __future__ import annotations

import numpy as np

from .topology import _components, edge_topology

# rounds of locking the vertices meshoptimizer pinched and collapsing again
LOCK_ROUNDS = 8
# a mesh whose parts meshoptimizer broke hold more than this share of its faces is MeshLab's alone
MOSTLY_RESTORED = 0.5


def decimate_to(V: np.ndarray, F: np.ndarray, faces: int):
    """The search proxy: :func:`decimate_in_place` to ``faces`` faces, again with more when that
    was out of reach (below): (keep, Fp) or None."""
    proxy = decimate_in_place(V, F, faces)
    if proxy is not None and len(proxy[1]) > 1.5 * faces and len(proxy[1]) + faces < len(F):
        # the target was out of reach: many small parts that can't lose a face (the topology
        # is kept) or a long boundary (kept too) hold most of the budget, and the collapse took
        # it all from the smooth large parts -- a dome of 500 faces left as 20 nearly flat
        # ones, which the search never cuts (scene_179f5b: four such islands at 0.37-0.96;
        # with meshoptimizer's collapse the scene went 0.027 -> 0.131 without this). Again,
        # with the budget those parts would have had: faces beyond what couldn't go
        proxy = decimate_in_place(V, F, len(proxy[1]) + faces) or proxy
    return proxy


def decimate_in_place(V: np.ndarray, F: np.ndarray, faces: int):
    """A coarser copy of the mesh whose vertices are a subset of V: (keep (p,) indices into V,
    Fp (q, 3) faces over them), or None when decimation fails or changes the topology.

    V (n, 3), F (m, 3); ``faces``: the target. MeshLab's quadric edge collapse with the
    collapsed edge's surviving vertex kept where it was, the topology (genus, components) and
    the boundary preserved; by meshoptimizer instead where it is installed and keeps the
    topology of a part (module docstring).
    """
    F = np.asarray(F, dtype=np.int64)
    fast = fast_collapse(V, F, faces) if len(F) > faces else None
    if fast is None:
        return meshlab_collapse(V, F, faces)
    kept, restored, share = fast
    if len(restored):
        vr, Fr = np.unique(restored, return_inverse=True)
        rest = meshlab_collapse(V[vr], Fr.reshape(-1, 3), share)
        if rest is None:
            return meshlab_collapse(V, F, faces)
        kept = np.concatenate([kept, vr[rest[0]][rest[1]]])
    used, Fl = np.unique(kept, return_inverse=True)
    return used, Fl.reshape(-1, 3)


def meshlab_collapse(V: np.ndarray, F: np.ndarray, faces: int):
    """MeshLab's quadric edge collapse to ``faces`` faces: (keep (p,) indices into V, Fp (q, 3))
    or None (MeshLab failed, or moved a vertex)."""
    import pymeshlab
    from scipy.spatial import cKDTree

    # decimated at unit size: MeshLab's collapse has thresholds of its own in absolute units
    # (measured: the same mesh at 16x its size decimated differently), and the same mesh in
    # other units should get the same proxy
    size = float(np.ptp(V, axis=0).max()) if len(V) else 0.0
    V = V / size if size > 0 else V
    try:
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F.astype(np.int32)))
        ms.meshing_decimation_quadric_edge_collapse(
            targetfacenum=int(faces), preserveboundary=True, boundaryweight=2.0, preservenormal=True,
            preservetopology=True, optimalplacement=False, planarquadric=True, autoclean=True)
        pm = ms.current_mesh()
        Vp, Fp = np.asarray(pm.vertex_matrix(), dtype=np.float64), np.asarray(pm.face_matrix(), dtype=np.int64)
    except Exception:
        return None
    if len(Fp) == 0:
        return None
    dist, keep = cKDTree(V).query(Vp)
    scale = float(np.ptp(V, axis=0).max()) or 1.0
    if dist.max() > 1e-9 * scale or len(np.unique(keep)) != len(keep):
        return None
    return keep.astype(np.int64), Fp


def fast_collapse(V: np.ndarray, F: np.ndarray, faces: int):
    """meshoptimizer's collapse of F (m, 3) towards ``faces`` faces, steps 1-3 of the module
    docstring: (kept (q, 3): the collapsed faces of the parts whose topology it kept, restored
    (r, 3): F's faces of the others, share: the faces it had left those others, at least one
    each), faces over V's own vertex ids. None when meshoptimizer is not installed or fails, or
    the parts it broke hold more than ``MOSTLY_RESTORED`` of the faces: MeshLab would do most of
    the work anyway, after the rounds spent here (the helmet's first half, 63% of its faces in
    parts with handles, took 0.27 s so against MeshLab's 0.23 s for the whole half)."""
    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    if len(F) == 0:
        return None
    size = float(np.ptp(V, axis=0).max())
    Vn = np.ascontiguousarray(V / size if size > 0 else V, dtype=np.float32)
    topo = edge_topology(F)
    E = topo.E
    k, part = _components(n, np.concatenate([F[:, 0], F[:, 1]]), np.concatenate([F[:, 1], F[:, 2]]))
    part_f = part[F[:, 0]].astype(np.int64)
    before = part_topology(n, F, part_f, k, topo=topo, comp=part)
    size_of = np.bincount(part_f, minlength=k)
    lock = np.zeros(n, dtype=bool)
    for _ in range(LOCK_ROUNDS):
        Fp = meshopt_simplify(Vn, F, faces, lock)
        if Fp is None:
            return None
        part_p = part[Fp[:, 0]].astype(np.int64)
        changed = (before != part_topology(n, Fp, part_p, k)).any(axis=1)
        pinched = pinched_vertices(n, Fp)
        # a part changed with no pinch left in it closed a handle: no lock will bring it back
        lost = changed & (np.bincount(part[pinched], minlength=k) == 0)
        if size_of[lost].sum() > MOSTLY_RESTORED * len(F):
            return None
        if not pinched.any():
            break
        near = pinched[E[:, 0]] | pinched[E[:, 1]]
        lock[E[near].reshape(-1)] = True
    if size_of[changed].sum() > MOSTLY_RESTORED * len(F):
        return None
    share = int(np.maximum(np.bincount(part_p, minlength=k)[changed], 1).sum())
    return Fp[~changed[part_p]], F[changed[part_f]], share


def _meshopt():
    """(meshopt_simplifyWithAttributes, the lock-border flag) of the installed meshoptimizer, or
    None: not installed, or a build without the library or the function (MeshLab alone then)."""
    try:
        import meshoptimizer
        from meshoptimizer._loader import lib

        return lib.meshopt_simplifyWithAttributes, int(meshoptimizer.SIMPLIFY_LOCK_BORDER)
    except Exception:
        return None


def meshopt_version() -> str | None:
    """The version of the meshoptimizer predict decimates with, or None where it can't use one
    (MeshLab decimates alone): what the bench report names."""
    if _meshopt() is None:
        return None
    import importlib.metadata

    try:
        return importlib.metadata.version("meshoptimizer")
    except importlib.metadata.PackageNotFoundError:
        return "unknown version"


def meshopt_simplify(Vn: np.ndarray, F: np.ndarray, target: int, lock: np.ndarray):
    """meshoptimizer's simplifier (meshopt_simplifyWithAttributes, no attributes): faces (q, 3)
    over the vertices Vn (n, 3) float32 collapsed towards ``target`` faces, the boundary and the
    vertices where ``lock`` (n,) bool locked, no error limit; None where it isn't installed.

    Called through ctypes with the C signature declared here: the package (0.2.30a0) declares
    none for this function, and its own wrapper can't pass the lock."""
    import ctypes

    got = _meshopt()
    if got is None:
        return None
    fn, lock_border = got
    P = ctypes.POINTER
    fn.argtypes = [P(ctypes.c_uint), P(ctypes.c_uint), ctypes.c_size_t, P(ctypes.c_float), ctypes.c_size_t,
                   ctypes.c_size_t, P(ctypes.c_float), ctypes.c_size_t, P(ctypes.c_float), ctypes.c_size_t,
                   P(ctypes.c_ubyte), ctypes.c_size_t, ctypes.c_float, ctypes.c_uint, P(ctypes.c_float)]
    fn.restype = ctypes.c_size_t
    idx = np.ascontiguousarray(F.reshape(-1), dtype=np.uint32)
    dst = np.zeros_like(idx)
    lk = np.ascontiguousarray(lock, dtype=np.uint8)
    Vn = np.ascontiguousarray(Vn, dtype=np.float32)
    count = fn(dst.ctypes.data_as(P(ctypes.c_uint)), idx.ctypes.data_as(P(ctypes.c_uint)), len(idx),
               Vn.ctypes.data_as(P(ctypes.c_float)), len(Vn), 12, P(ctypes.c_float)(), 0, P(ctypes.c_float)(), 0,
               lk.ctypes.data_as(P(ctypes.c_ubyte)), 3 * int(target), 1.0, lock_border,
               P(ctypes.c_float)())
    return dst[:count].reshape(-1, 3).astype(np.int64)


def pinched_vertices(n: int, F: np.ndarray) -> np.ndarray:
    """(n,) True at the vertices of non-manifold edges (more than two faces) and at vertices
    whose faces make more than one fan (faces meeting at a vertex only: two cones tip to tip).
    F (m, 3) faces over n vertices."""
    F = np.asarray(F, dtype=np.int64)
    out = np.zeros(n, dtype=bool)
    if len(F) == 0:
        return out
    t = edge_topology(F)
    out[t.E[t.face_count > 2].reshape(-1)] = True
    # each corner is joined to the two edges it lies on, each edge's end at the corner's vertex
    # a node of its own: a vertex's corners then fall into one component per fan
    m = len(F)
    c = np.arange(3 * m)
    f, k = c // 3, c % 3
    v = F[f, k]
    e_next, e_prev = t.EMAP[f, k], t.EMAP[f, (k + 2) % 3]
    end_next = 3 * m + 2 * e_next + (t.E[e_next, 0] == v)
    end_prev = 3 * m + 2 * e_prev + (t.E[e_prev, 0] == v)
    nodes = 3 * m + 2 * len(t.E)
    _, lab = _components(nodes, np.concatenate([c, c]), np.concatenate([end_next, end_prev]))
    fans = np.unique(v * nodes + lab[c])
    out |= np.bincount(fans // nodes, minlength=n) > 1
    return out


def part_topology(n: int, F: np.ndarray, part: np.ndarray, k: int, topo=None, comp=None) -> np.ndarray:
    """(k, 4) per part label: Euler characteristic, connected components, boundary edges and
    non-manifold edges of the faces F (m, 3) labelled ``part`` (m,) in [0, k), over n vertices.
    topo: F's edge topology and comp (n,): its vertices' components, when already known."""
    F = np.asarray(F, dtype=np.int64)
    if len(F) == 0:
        return np.zeros((k, 4), dtype=np.int64)
    t = topo if topo is not None else edge_topology(F)
    e_part = part[t.order[t.start[:-1]] // 3]
    v_part = np.full(n, -1, dtype=np.int64)
    v_part[F.reshape(-1)] = np.repeat(part, 3)
    used = v_part >= 0
    chi = np.bincount(v_part[used], minlength=k) - np.bincount(e_part, minlength=k) + np.bincount(part, minlength=k)
    if comp is None:
        _, comp = _components(n, np.concatenate([F[:, 0], F[:, 1]]), np.concatenate([F[:, 1], F[:, 2]]))
    pairs = np.unique(part * n + comp[F[:, 0]])
    comps = np.bincount(pairs // n, minlength=k)
    boundary = np.bincount(e_part[t.face_count == 1], minlength=k)
    nonmanifold = np.bincount(e_part[t.face_count > 2], minlength=k)
    return np.stack([chi, comps, boundary, nonmanifold], axis=1)
