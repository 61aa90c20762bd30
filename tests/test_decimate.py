"""The search proxy's decimation: meshoptimizer where it keeps a part's topology, MeshLab for the
rest (seamcrafter.decimate)."""

import numpy as np
import pytest

from seamcrafter import decimate as D
from seamcrafter.topology import edge_topology


def _topology(F):
    """(chi, boundary edges, non-manifold edges) of faces F over their own vertices."""
    t = edge_topology(F)
    return len(np.unique(F)) - t.n_edges + len(F), int((t.face_count == 1).sum()), int((t.face_count > 2).sum())


def test_pinched_vertices_hand_made():
    # two triangles meeting at vertex 0 only (a bowtie): 0 is pinched, no other vertex
    assert np.flatnonzero(D.pinched_vertices(5, np.array([[0, 1, 2], [0, 3, 4]]))).tolist() == [0]
    # three faces on the edge 0-1: both its ends
    fin = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    assert np.flatnonzero(D.pinched_vertices(5, fin)).tolist() == [0, 1]
    # a fan of six triangles round vertex 0 (a hexagon) and a closed octahedron: none
    fan = np.array([[0, k, k % 6 + 1] for k in range(1, 7)])
    assert not D.pinched_vertices(7, fan).any()
    octa = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    assert not D.pinched_vertices(6, octa).any()
    # the octahedron and the fan sharing vertex 0 of both: 0 is pinched (two fans)
    both = np.concatenate([octa, np.array([[0, 7 + k, 7 + (k + 1) % 6] for k in range(6)])])
    assert np.flatnonzero(D.pinched_vertices(13, both)).tolist() == [0]


def test_part_topology_per_part(shapes):
    V, F = shapes.icosphere(2)  # 320 faces, closed: chi 2
    cap = F[V[F].mean(axis=1)[:, 2] > 0.5]  # an open disk: chi 1
    nv = len(V)
    both = np.concatenate([F, cap + nv])
    part = np.repeat([0, 1], [len(F), len(cap)])
    got = D.part_topology(2 * nv, both, part, 2)
    chi, boundary, nonmanifold = _topology(cap)
    assert got[0].tolist() == [2, 1, 0, 0]
    assert got[1].tolist() == [chi, 1, boundary, nonmanifold] and chi == 1 and boundary > 0


def test_without_meshoptimizer_the_proxy_is_meshlabs(shapes, monkeypatch):
    V, F = shapes.icosphere(4)
    monkeypatch.setattr(D, "meshopt_simplify", lambda *a: None)
    keep, Fp = D.decimate_in_place(V, F, 800)
    keep2, Fp2 = D.meshlab_collapse(V, F, 800)
    assert np.array_equal(keep, keep2) and np.array_equal(Fp, Fp2)


def test_a_part_meshoptimizer_breaks_goes_to_meshlab(shapes, monkeypatch):
    # two spheres; a stand-in simplifier that leaves the first as it is and deletes the second
    # (its topology changed): the first is kept as the simplifier left it, the second collapsed
    # by MeshLab, closed and genus 0 still
    V1, F1 = shapes.icosphere(3)
    V = np.concatenate([V1, V1 + [3.0, 0, 0]])
    F = np.concatenate([F1, F1 + len(V1)])
    calls = []

    def fake(Vn, F_, target, lock):
        calls.append(lock.copy())
        return F_[: len(F1)].copy()

    monkeypatch.setattr(D, "meshopt_simplify", fake)
    keep, Fp = D.decimate_in_place(V, F, 200)
    assert len(calls) == 1  # nothing pinched: one call
    G = keep[Fp]
    first, second = G[(G < len(V1)).all(axis=1)], G[(G >= len(V1)).all(axis=1)]
    assert len(first) + len(second) == len(Fp)
    assert {tuple(sorted(f)) for f in first} == {tuple(sorted(f)) for f in F1}
    assert len(second) < len(F1) and _topology(second) == (2, 0, 0)


def test_pinches_are_locked_and_collapsed_again(shapes, monkeypatch):
    # a stand-in simplifier that pinches the mesh at vertex 5 (two of its faces rewired into a
    # bowtie) until vertex 5 and its ring are locked; then returns the mesh as it was
    V, F = shapes.icosphere(2)
    ring5 = np.unique(F[(F == 5).any(axis=1)])
    calls = []

    def fake(Vn, F_, target, lock):
        calls.append(lock.copy())
        if lock[ring5].all():
            return F_.copy()
        return np.array([[5, 100, 101], [5, 102, 103]])

    monkeypatch.setattr(D, "meshopt_simplify", fake)
    got = D.fast_collapse(V, F, 100)
    assert len(calls) == 2 and not calls[0].any()
    assert set(np.flatnonzero(calls[1])) >= set(ring5.tolist())
    kept, restored, _ = got
    assert np.array_equal(kept, F) and len(restored) == 0


@pytest.mark.parametrize("level, target", [(4, 800), (5, 2000)])
def test_meshoptimizer_proxy_keeps_vertices_topology_and_size(shapes, level, target):
    pytest.importorskip("meshoptimizer")
    V, F = shapes.icosphere(level)
    kept, restored, _ = D.fast_collapse(V, F, target)
    assert len(restored) == 0  # a sphere keeps its topology
    keep, Fp = D.decimate_in_place(V, F, target)
    assert abs(len(Fp) - target) <= 4 and len(np.unique(keep)) == len(keep) and keep.max() < len(V)
    assert _topology(Fp) == (2, 0, 0)
    assert np.array_equal(keep[Fp], kept)  # the proxy is meshoptimizer's, no MeshLab pass after it


def test_a_broken_meshoptimizer_is_no_meshoptimizer(monkeypatch):
    # a package that imports but whose library lacks the function (another build, another
    # version): the simplifier says None, and predict decimates with MeshLab
    import sys
    import types

    fake = types.ModuleType("meshoptimizer")
    loader = types.ModuleType("meshoptimizer._loader")
    loader.lib = object()
    fake._loader = loader
    monkeypatch.setitem(sys.modules, "meshoptimizer", fake)
    monkeypatch.setitem(sys.modules, "meshoptimizer._loader", loader)
    Vn = np.zeros((3, 3), dtype=np.float32)
    assert D.meshopt_simplify(Vn, np.array([[0, 1, 2]]), 1, np.zeros(3, dtype=bool)) is None
    assert D.meshopt_version() is None  # and the bench report says MeshLab decimates alone
