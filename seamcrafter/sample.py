"""Sampling seams from a trained checkpoint: point clouds -> tokens -> segments -> mesh edges.

For each mesh: normalise it into [-1, 1]^3 the way ``seamcraft curate`` does
(:func:`seamcrafter.curate.normalise`), sample its geometry and topology point clouds (seeded),
let the model generate ``k`` token sequences (temperature / top-p / seed), decode them to 3D
segments, map them back to the mesh's own coordinates, and project them onto its edges
(:func:`seamcrafter.seams.project_segments`: nearest vertices + shortest edge path).

The model is rebuilt from the checkpoint alone (``config.json`` + ``model.safetensors``,
:func:`seamcrafter.train.load_model`). Entry points:

- :func:`sample_seams` ``(mesh, checkpoint, k, seed)`` -> k edge arrays (predict's best-of-K);
- :func:`sample_uv` ``(mesh, checkpoint, seed)`` -> (uv, info) through :func:`seamcrafter.unwrap.unwrap`
  (bench's ``model:CKPT`` method);
- :func:`sample_to_folder`: what ``seamcraft sample`` runs -- one seams file per mesh per
  candidate plus ``index.jsonl``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .errors import SeamcraftError
from .io_util import atomic_write_text, ensure_writable
from .mesh import Mesh, load_mesh
from .pointcloud import sample_surface, sample_topology
from .seams import SeamSet, project_segments, write_seams
from .topology import edge_topology, uv_seam_mask


@dataclass
class SampleOptions:
    """How candidates are drawn."""

    k: int = 5  # candidates per mesh
    seed: int = 0  # point clouds and token sampling; the same seed gives the same candidates
    temperature: float = 1.0  # 0: greedy
    top_p: float = 0.95  # nucleus sampling (1: off)
    max_tokens: int | None = None  # None: the model's max_len
    device: str = "auto"
    # every sampled endpoint one of the mesh's vertices (seamcrafter.vertex_constraint): the
    # grammar masks each coordinate to the values a vertex with the endpoint's earlier ones has
    vertex_constrained: bool = True


class Sampler:
    """A checkpoint's model, ready to generate seams for meshes."""

    def __init__(self, checkpoint, device: str = "auto"):
        from .train import load_model, resolve_device

        self.device = resolve_device(device)
        self.model, self.cfg, self.checkpoint = load_model(checkpoint, device=self.device)
        # generate with the run's thread count: token-by-token decoding is latency-bound, and extra
        # threads on a busy CPU cost more in synchronisation than they give (1 thread: ~9x faster here)
        self.threads = self.cfg.train.threads if self.device.type == "cpu" else 0
        from .tokenizer import Vocab

        self.vocab = Vocab(bins=self.cfg.model.bins)

    def point_clouds(self, Vn: np.ndarray, F: np.ndarray, seed: int):
        """Geometry (N_g, 6) and topology (N_t, 6) float32 tensors for normalised V (n, 3), F (m, 3)."""
        return condition_clouds(Vn, F, self.cfg.data, seed)

    def generate(self, Vn: np.ndarray, F: np.ndarray, opts: SampleOptions) -> tuple[list[np.ndarray], float]:
        """``opts.k`` token sequences (each [BOS, ..., EOS]) for one normalised mesh, and the seconds
        the model took."""
        geo, topo = self.point_clouds(Vn, F, opts.seed)
        gen = torch.Generator().manual_seed(int(opts.seed))
        from .train import torch_threads

        t0 = time.perf_counter()
        vertex_sets = [self.vertex_set(Vn, F)] if opts.vertex_constrained else None
        with torch_threads(self.threads):
            seqs = self.model.generate(geo[None].to(self.device), topo[None].to(self.device),
                                       max_tokens=opts.max_tokens, temperature=opts.temperature, top_p=opts.top_p,
                                       generator=gen, num_samples=opts.k, vertex_sets=vertex_sets)
        return [np.asarray(s, dtype=np.int64) for s in seqs], time.perf_counter() - t0

    def vertex_set(self, Vn: np.ndarray, F: np.ndarray):
        """The endpoint keys a tokenised seam of the normalised mesh can hold (its vertices' bins)."""
        from .tokenizer import vertex_home_bins
        from .vertex_constraint import VertexSet

        return VertexSet(vertex_home_bins(Vn, F, self.vocab.bins), self.vocab.bins)

    def on_vertex(self, tokens: np.ndarray, vertex_set) -> float:
        """The share of a sequence's endpoints that are vertex keys of ``vertex_set`` (1 for none)."""
        q = np.asarray(tokens[1:], dtype=np.int64)
        q = q[q < self.vocab.bins]
        q = q[: len(q) // 3 * 3].reshape(-1, 3)
        if len(q) == 0:
            return 1.0
        B = self.vocab.bins
        keys = (q[:, 0] * B + q[:, 1]) * B + q[:, 2]
        return float(np.isin(keys, vertex_set.keys).mean())

    def segments(self, tokens: np.ndarray) -> np.ndarray:
        """Token sequence -> segments (s, 2, 3) in normalised coordinates (bin centres)."""
        from .tokenizer import decode_tokens

        return decode_tokens(tokens, self.vocab)


_SAMPLERS: dict = {}


def get_sampler(checkpoint, device: str = "auto") -> Sampler:
    """A Sampler per (checkpoint, device), loaded once per process (bench calls per mesh)."""
    from .train import resolve_checkpoint

    key = (str(resolve_checkpoint(checkpoint).resolve()), device)
    if key not in _SAMPLERS:
        _SAMPLERS[key] = Sampler(checkpoint, device)
    return _SAMPLERS[key]


def normalised(mesh: Mesh):
    """(Vn (n, 3) in [-1, 1]^3, centre (3,), scale) as curate normalises; original = Vn * scale + centre."""
    from .curate import Rejected, normalise

    try:
        return normalise(mesh.V)
    except Rejected as err:
        raise SeamcraftError(mesh.source, f"can't sample seams: {err.detail}") from None


def candidates_for_mesh(sampler: Sampler, mesh: Mesh, opts: SampleOptions, Vn=None, F_model=None, centre=None,
                        scale=None) -> list[dict]:
    """k candidates for ``mesh``: dicts of tokens, segments (s, 2, 3) in the mesh's coordinates,
    edges (e, 2) of ``mesh``, and the model's seconds. The model sees ``Vn``/``F_model`` (a curated
    mesh's own normalised arrays) when given, else ``mesh`` normalised as curate does."""
    if Vn is None:
        Vn, centre, scale = normalised(mesh)
        F_model = mesh.F
    seqs, seconds = sampler.generate(Vn, F_model, opts)
    topo = edge_topology(mesh.F)
    vertices = sampler.vertex_set(Vn, F_model)
    out = []
    for tokens in seqs:
        seg = sampler.segments(tokens) * scale + np.asarray(centre, dtype=np.float64)
        edges = project_segments(mesh.V, mesh.F, seg, topo=topo)
        out.append({"tokens": tokens, "segments": seg, "edges": edges, "seconds": seconds / max(len(seqs), 1),
                    "on_vertex": sampler.on_vertex(tokens, vertices)})
    return out


def sample_seams(mesh: Mesh, checkpoint, k: int = 5, seed: int = 0, **options) -> list[np.ndarray]:
    """k candidate seam edge sets (each (e, 2) int64, vertex pairs of ``mesh``) from a checkpoint."""
    opts = SampleOptions(k=k, seed=seed, **options)
    sampler = get_sampler(checkpoint, opts.device)
    return [c["edges"] for c in candidates_for_mesh(sampler, mesh, opts)]


def sample_uv(mesh: Mesh, checkpoint, seed: int = 0, **options):
    """One sampled seam set, unwrapped: (uv (m, 3, 2) per-corner UVs, info dict). bench's model:CKPT."""
    from .unwrap import unwrap

    t0 = time.perf_counter()
    opts = SampleOptions(k=1, seed=seed, **options)
    cand = candidates_for_mesh(get_sampler(checkpoint, opts.device), mesh, opts)[0]
    t1 = time.perf_counter()
    uv, rep, _ = unwrap(mesh.V, mesh.F, cand["edges"])
    return uv, {"segments": int(len(cand["segments"])), "seam_edges": int(len(cand["edges"])),
                "tokens": int(len(cand["tokens"])), "islands": int(rep.islands),
                "seconds": {"sample": t1 - t0, "unwrap": time.perf_counter() - t1}}


def artist_seams(mesh: Mesh) -> np.ndarray | None:
    """The mesh's interior artist seams (k, 2) (UV discontinuities, open boundary excluded: what
    curate and the tokenizer train on), or None without UVs."""
    if not mesh.has_uv():
        return None
    topo = edge_topology(mesh.F)
    return topo.E[uv_seam_mask(mesh.F, mesh.uv, topo) & (topo.face_count != 1)]


def edge_recall_precision(got: np.ndarray, want: np.ndarray) -> tuple[float, float]:
    """(recall, precision) of edge set ``got`` against ``want`` (both (k, 2)); 1.0 for an empty set."""
    g = {tuple(e) for e in np.sort(np.asarray(got, dtype=np.int64).reshape(-1, 2), axis=1).tolist()}
    w = {tuple(e) for e in np.sort(np.asarray(want, dtype=np.int64).reshape(-1, 2), axis=1).tolist()}
    hit = len(g & w)
    return (hit / len(w) if w else 1.0), (hit / len(g) if g else 1.0)


# ----------------------------------------------------------------------------------------------
# seamcraft sample
# ----------------------------------------------------------------------------------------------


@dataclass
class _Item:
    name: str  # output stem
    mesh: Mesh  # what the seams file belongs to (the source mesh file as load_mesh reads it)
    mesh_path: str
    id: str | None = None
    Vn: np.ndarray | None = None  # curated: the model's normalised view of the mesh
    F: np.ndarray | None = None
    centre: np.ndarray | None = None
    scale: float | None = None


def is_curated_folder(path) -> bool:
    p = Path(path)
    return p.is_dir() and not is_tokens_folder(p) and ((p / "manifest.json").exists() or any(p.glob("*.parquet")))


def is_tokens_folder(path) -> bool:
    p = Path(path) / "manifest.json"
    if not p.is_file():
        return False
    try:
        return json.loads(p.read_text(encoding="utf-8")).get("format") == "seamcraft-tokens"
    except (OSError, ValueError):
        return False


def _ids_of_split(tokens_dir, split: str) -> set[str]:
    from .tokenizer import iter_tokens

    return {row.id for row in iter_tokens(tokens_dir, split=split, with_mesh=False)}


def _normalised_item(mid, source, Vn, F, centre, scale, uv, out_dir) -> _Item:
    """An item for a mesh stored normalised (curated or tokens row): the seams go onto the source
    file as load_mesh reads it; if that file is gone, onto a de-normalised copy written into
    ``out_dir`` (so the seams files still have a mesh to belong to)."""
    src = Path(source)
    mesh = None
    if src.is_file():
        try:
            mesh = load_mesh(src)
        except SeamcraftError:
            mesh = None
    if mesh is None:
        from .mesh import write_mesh

        src = Path(out_dir) / f"{src.stem}-{mid}.obj"
        V = np.asarray(Vn, dtype=np.float64) * scale + np.asarray(centre, dtype=np.float64)
        mesh = Mesh(V=V, F=np.asarray(F, dtype=np.int64), uv=None if uv is None else np.asarray(uv, dtype=np.float64),
                    source=str(src))
        write_mesh(mesh, src)
    return _Item(src.stem, mesh, str(src), mid, np.asarray(Vn, dtype=np.float64), np.asarray(F, dtype=np.int64),
                 np.asarray(centre, dtype=np.float64), float(scale))


def iter_inputs(data, out_dir, split: str | None = None, split_ids: set | None = None, limit: int = 0):
    """Items to sample, from one of:

    - a TOKENS folder (``split``: only that split's rows) -- the model sees exactly what it was
      trained or validated on;
    - a curated folder (``split_ids``: only those ids);
    - mesh files / folders of meshes, normalised as curate does.
    """
    from .jobs import find_meshes

    data = list(data) if isinstance(data, (list, tuple)) else [data]

    def capped(items):
        for count, item in enumerate(items, 1):
            yield item
            if limit and count >= limit:
                return

    if len(data) == 1 and is_tokens_folder(data[0]):
        from .tokenizer import iter_tokens

        rows = iter_tokens(data[0], split=split)
        yield from capped(_normalised_item(r.id, r.source, r.V, r.F, r.centre, r.scale, None, out_dir) for r in rows)
        return
    if len(data) == 1 and is_curated_folder(data[0]):
        from .curate import iter_curated

        rows = (m for m in iter_curated(data[0]) if split_ids is None or m.id in split_ids)
        yield from capped(_normalised_item(m.id, m.source, m.V, m.F, m.centre, m.scale, m.uv, out_dir) for m in rows)
        return
    if split is not None or split_ids is not None:
        raise SeamcraftError(data[0], "--split needs a TOKENS or curated folder as --data")
    yield from capped(_Item(p.stem, load_mesh(p), str(p)) for p in find_meshes(data))


def score_candidate(mesh: Mesh, edges: np.ndarray) -> dict:
    """The seam evaluation system on one candidate: unwrap along its edges (the same unwrap as
    ``seamcraft unwrap --seams``) and score the UV map. Returns islands, distortion, ... (NaN -> None)."""
    from .metrics import evaluate
    from .unwrap import unwrap

    t0 = time.perf_counter()
    uv, rep, _ = unwrap(mesh.V, mesh.F, edges)
    sc = evaluate(mesh.V, mesh.F, uv).scores
    out = {k: getattr(sc, k) for k in ("islands", "distortion", "texel_off_2x", "area_distortion_worst",
                                       "symmetric_dirichlet", "flipped_fraction", "overlap_fraction", "seam_edges")}
    out = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in out.items()}
    out["score_seconds"] = time.perf_counter() - t0
    return out


def write_sample_meshes(path, meshes: list[dict]) -> None:
    """SAMPLES/meshes.parquet: per sampled mesh its key (the seams files' stem), tokens/curated
    id, mesh file, and the normalised vertices (flattened n*3 float64) and faces (m*3 int64)
    the model saw -- with a record's cloud_seed, the very point clouds it was conditioned on
    (:func:`condition_clouds`)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .io_util import atomic_write_bytes

    schema = pa.schema([("mesh_key", pa.string()), ("id", pa.string()), ("mesh", pa.string()),
                        ("vertices", pa.list_(pa.float64())), ("faces", pa.list_(pa.int64()))])
    sink = pa.BufferOutputStream()
    pq.write_table(pa.Table.from_pylist(meshes, schema=schema), sink)
    atomic_write_bytes(path, sink.getvalue().to_pybytes())


def read_sample_meshes(path) -> dict:
    """{mesh_key: (Vn (n, 3), F (m, 3))} of a meshes.parquet (:func:`write_sample_meshes`)."""
    import pyarrow.parquet as pq

    out = {}
    for r in pq.read_table(path).to_pylist():
        out[r["mesh_key"]] = (np.asarray(r["vertices"], dtype=np.float64).reshape(-1, 3),
                              np.asarray(r["faces"], dtype=np.int64).reshape(-1, 3))
    return out


def condition_clouds(Vn: np.ndarray, F: np.ndarray, data_cfg, seed: int):
    """The geometry (N_g, 6) and topology (N_t, 6) float32 point clouds of normalised V (n, 3), F
    (m, 3) for ``seed``: what :meth:`Sampler.point_clouds` conditions sampling on, and what
    DPO scores a sampled candidate under."""
    rng = np.random.default_rng([int(seed), 0x5EA])
    geo = sample_surface(Vn, F, data_cfg.geometry_points, rng)
    topo = sample_topology(Vn, F, data_cfg.topology_points, rng)
    return torch.from_numpy(geo), torch.from_numpy(topo)


def sample_to_folder(checkpoint, data, out_dir, opts: SampleOptions, tokens_dir=None, split: str | None = None,
                     limit: int = 0, reporter=None, score: bool = False) -> dict:
    """``seamcraft sample``: CANDIDATES/<name>.c<j>.seams.json for each mesh and candidate j,
    CANDIDATES/index.jsonl with one record per candidate (mesh, id, mesh_key, candidate, seed,
    cloud_seed, n_segments, n_edges, path, tokens (how many), token_ids (the sequence),
    temperature, top_p, vertex_constrained, on_vertex: the share of its endpoints on a mesh
    vertex, and recall/precision against the artist seams where the mesh has UVs), and
    CANDIDATES/meshes.parquet (:func:`write_sample_meshes`).
    With ``score``, each record also holds the candidate's scores (:func:`score_candidate`).
    ``reporter(record)`` sees each record. Returns a summary with sampling throughput."""
    out = Path(out_dir)
    sampler = get_sampler(checkpoint, opts.device)  # a bad checkpoint fails before anything is made
    ensure_writable(out / "index.jsonl")
    split_ids = None
    one = data if not isinstance(data, (list, tuple)) else (data[0] if len(data) == 1 else None)
    if split is not None and not (one is not None and is_tokens_folder(one)):
        if tokens_dir is None:
            raise SeamcraftError(None, "--split with a curated --data needs --tokens TOKENS (the folder that defines the split)")
        split_ids = _ids_of_split(tokens_dir, split)
    records, names, meshes = [], {}, []
    tokens_total, model_seconds = 0, 0.0
    t0 = time.perf_counter()
    for item in iter_inputs(data, out, split, split_ids, limit):
        name = item.name if item.name not in names else f"{item.name}-{item.id or len(names)}"
        names[name] = True
        if item.Vn is None:  # a mesh file: normalised as curate does, what the model sees
            item.Vn, item.centre, item.scale = normalised(item.mesh)
            item.F = item.mesh.F
        cands = candidates_for_mesh(sampler, item.mesh, opts, item.Vn, item.F, item.centre, item.scale)
        # what preference learning needs to score these candidates again under the same condition
        meshes.append({"mesh_key": name, "id": item.id, "mesh": item.mesh_path,
                       "vertices": np.asarray(item.Vn, dtype=np.float64).reshape(-1).tolist(),
                       "faces": np.asarray(item.F, dtype=np.int64).reshape(-1).tolist()})
        want = artist_seams(item.mesh)
        for j, c in enumerate(cands):
            path = out / f"{name}.c{j}.seams.json"
            write_seams(path, SeamSet.for_mesh(item.mesh, edges=c["edges"], segments=c["segments"],
                                               source="model", checkpoint=str(sampler.checkpoint), candidate=j,
                                               seed=opts.seed))
            rec = {"mesh": item.mesh_path, "id": item.id, "mesh_key": name, "candidate": j, "seed": opts.seed,
                   "cloud_seed": opts.seed, "n_segments": int(len(c["segments"])), "n_edges": int(len(c["edges"])),
                   "path": str(path), "tokens": int(len(c["tokens"])), "token_ids": [int(t) for t in c["tokens"]],
                   "temperature": opts.temperature, "top_p": opts.top_p,
                   "vertex_constrained": opts.vertex_constrained, "on_vertex": c["on_vertex"]}
            if want is not None:
                r, p = edge_recall_precision(c["edges"], want)
                rec.update({"artist_edges": int(len(want)), "recall": r, "precision": p})
            if score:
                rec.update(score_candidate(item.mesh, c["edges"]))
            records.append(rec)
            tokens_total += len(c["tokens"])
            model_seconds += c["seconds"]
            if reporter is not None:
                reporter(rec)
        write_sample_meshes(out / "meshes.parquet", meshes)
        atomic_write_text(out / "index.jsonl", "".join(json.dumps(r) + "\n" for r in records))
    if not records:
        raise SeamcraftError(data if not isinstance(data, (list, tuple)) else data[0], "no meshes to sample")
    return {"candidates": len(records), "meshes": len(names), "checkpoint": str(sampler.checkpoint),
            "tokens": tokens_total, "model_seconds": model_seconds,
            "tokens_per_s": tokens_total / model_seconds if model_seconds > 0 else math.nan,
            "seconds": time.perf_counter() - t0, "index": str(out / "index.jsonl")}
