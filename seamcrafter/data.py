"""Training data: seam token sequences with point clouds sampled fresh each epoch.

:class:`SeamDataset` holds one split ("train" or "val") of a TOKENS folder (written by
``seamcraft tokenize``; read through :func:`seamcrafter.tokenizer.iter_tokens`). Item ``(epoch, i)``
is mesh ``i`` as seen in ``epoch``:

1. augmentation (train only): a random similarity (rotation about y in 10 degree steps, scale,
   translation; :func:`seamcrafter.pointcloud.random_similarity`) followed, when the result leaves
   [-1, 1]^3, by a uniform shrink about the origin (:func:`~seamcrafter.pointcloud.fit_unit_cube`;
   rescaling keeps seams straight where clipping would bend them). The SAME transform moves the
   mesh and the seams: tokens are decoded to segments, the endpoints transformed, re-encoded with
   :func:`seamcrafter.tokenizer.encode_segments` (which re-sorts them and re-quantises; a segment
   that becomes degenerate at the bin size is dropped there);
2. geometry and topology point clouds sampled from the (augmented) mesh;
3. cropping, when the sequence is longer than the model's ``max_len`` (see :func:`crop_tokens`).

All randomness of item ``(epoch, i)`` comes from ``numpy.random.default_rng([seed, epoch, i])``: an
item is the same whichever process, worker or rank loads it, and whenever. That is what makes
resumed training exact and the design DistributedSampler-friendly: :class:`EpochBatches` shuffles
per epoch from ``(seed, epoch)``, shards by rank, and is indexed by a global batch counter, so the
data position in a checkpoint is one integer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .config import DataConfig
from .errors import SeamcraftError
from .pointcloud import fit_unit_cube, random_similarity, sample_surface, sample_topology


class DataError(SeamcraftError):
    """A TOKENS folder is missing, empty, or has no rows for the split asked for."""


@dataclass
class Example:
    """One mesh's training data as stored: tokens (L,) int, V (n, 3) float in [-1,1], F (m, 3) int."""

    id: str
    tokens: np.ndarray
    V: np.ndarray
    F: np.ndarray


def load_split(tokens_dir, split: str, required: bool = True) -> list[Example]:
    """The rows of ``split`` in a TOKENS folder, in the folder's deterministic order.

    An empty split raises DataError when ``required`` (training needs a train split; a missing
    val split only means no validation loss)."""
    from pathlib import Path

    from .tokenizer import iter_tokens

    p = Path(tokens_dir)
    if not p.exists():
        raise DataError(tokens_dir, "no such TOKENS folder (make one with seamcraft tokenize)")
    if not p.is_dir():
        raise DataError(tokens_dir, "is a file, not a TOKENS folder")
    out = [Example(row.id, np.asarray(row.tokens, dtype=np.int64), np.asarray(row.V, dtype=np.float64),
                   np.asarray(row.F, dtype=np.int64)) for row in iter_tokens(p, split=split)]
    if required and not out:
        raise DataError(tokens_dir, f"holds no '{split}' rows")
    return out


def crop_tokens(tokens: np.ndarray, max_len: int, vocab, mode: str, rng: np.random.Generator):
    """Fit a sequence into ``max_len`` tokens; returns (tokens, targets), both (T,) int64.

    ``targets`` is ``tokens`` with positions that must not be learned set to PAD (the loss ignores
    PAD). A sequence that fits is returned whole. A longer one keeps K = (max_len - 2) // 6 whole
    segments after BOS (room is always left for EOS), starting at segment s0:

    - ``"prefix"``: s0 = 0, no EOS (the model never learns to stop such a mesh, but sees its start);
    - ``"random"``: s0 uniform in [0, n - K]; EOS is kept when the window reaches the end. A window
      that does not start at the beginning still opens with BOS (the model's grammar needs it), but
      its first segment's six tokens are context only (targets PAD): what follows BOS in a real
      sequence is always the first segment, and the model should not learn otherwise.

    The paper trains on full sequences; this is the CPU-sized compromise.
    """
    tokens = np.asarray(tokens, dtype=np.int64)
    if len(tokens) <= max_len:
        return tokens, tokens.copy()
    n = (len(tokens) - 2) // 6
    K = (max_len - 2) // 6
    if K < 1:
        raise ValueError(f"max_len {max_len} can't hold one segment")
    s0 = 0 if mode == "prefix" else int(rng.integers(0, n - K + 1))
    body = tokens[1 + 6 * s0: 1 + 6 * (s0 + K)]
    tail = [vocab.eos] if s0 + K == n else []
    out = np.concatenate([[vocab.bos], body, tail]).astype(np.int64)
    targets = out.copy()
    if s0 > 0:
        targets[1:7] = vocab.pad
    return out, targets


class SeamDataset(torch.utils.data.Dataset):
    """One split of a TOKENS folder. ``ds[(epoch, i)]`` (or ``ds[i]``, epoch 0) -> dict of
    tokens (T,) long, targets (T,) long, geometry (N_g, 6) float32, topology (N_t, 6) float32."""

    def __init__(self, examples: list[Example], vocab, cfg: DataConfig, max_len: int, seed: int = 0,
                 train: bool = True, vertex_masks: bool = False):
        self.examples = examples
        self.vocab = vocab
        self.cfg = cfg
        self.max_len = int(max_len)
        self.seed = int(seed)
        self.train = train  # False: no augmentation, prefix crop (validation is repeatable)
        # each item also gets "allowed" (T, vocab) bool: the tokens the vertex-constrained
        # softmax allows for each position's target (seamcrafter.vertex_constraint.target_masks)
        self.vertex_masks = vertex_masks
        self._home = {}  # i -> the unaugmented mesh's vertex home bins (they don't change)

    def __len__(self) -> int:
        return len(self.examples)

    def __getitem__(self, key):
        epoch, i = key if isinstance(key, tuple) else (0, key)
        ex = self.examples[i]
        rng = np.random.default_rng([self.seed, int(epoch), int(i)])
        V, tokens, homes = ex.V, ex.tokens, None
        if self.train and self.cfg.augment:
            V, tokens, homes = self.augmented(ex, rng)
        geometry = sample_surface(V, ex.F, self.cfg.geometry_points, rng)
        topology = sample_topology(V, ex.F, self.cfg.topology_points, rng)
        tokens, targets = crop_tokens(tokens, self.max_len, self.vocab, self.cfg.crop if self.train else "prefix", rng)
        item = {"tokens": torch.from_numpy(tokens), "targets": torch.from_numpy(targets),
                "geometry": torch.from_numpy(geometry), "topology": torch.from_numpy(topology)}
        if self.vertex_masks:
            from .vertex_constraint import VertexSet, target_masks

            if homes is None:
                homes = self.homes(i)
            item["allowed"] = torch.from_numpy(target_masks(tokens, VertexSet(homes, self.vocab.bins), self.vocab))
        return item

    def homes(self, i: int) -> np.ndarray:
        """Mesh i's vertex home bins (k, 3) yzx, as stored (unaugmented)."""
        from .tokenizer import vertex_home_bins

        if i not in self._home:
            ex = self.examples[i]
            self._home[i] = vertex_home_bins(ex.V, ex.F, self.vocab.bins)
        return self._home[i]

    def augmented(self, ex: Example, rng: np.random.Generator):
        """(V', tokens', home bins'): the mesh and its seam tokens under one random similarity.

        Each moved endpoint is snapped to the moved mesh's nearest vertex and written at that
        vertex's home bin (:func:`seamcrafter.tokenizer.vertex_home_bins`), as the tokenizer
        writes an unaugmented mesh's: re-quantising the moved bin centre instead could land a
        bin beside the vertex, a token no vertex-constrained softmax allows."""
        from .tokenizer import _endpoint_bins, _Projector, decode_tokens, dequantise, encode_segments

        c = self.cfg
        T = fit_unit_cube(random_similarity(rng, c.rotation_step_deg, (c.scale_min, c.scale_max), c.translate), ex.V)
        segments = decode_tokens(ex.tokens, self.vocab)
        V = T.apply(ex.V)
        proj = _Projector(V, ex.F, self.vocab.bins)
        home, _, _ = proj.homes(proj.used)  # (u, 3) xyz bins of the used vertices
        if len(segments):
            _, nearest = proj.tree.query(T.apply(segments.reshape(-1, 3)))
            moved = dequantise(home[nearest], self.vocab.bins).reshape(-1, 2, 3)
        else:
            moved = segments
        return V, np.asarray(encode_segments(moved, self.vocab), dtype=np.int64), _endpoint_bins(proj, home)


def collate(items: list[dict], pad: int) -> dict:
    """Stack items into a batch: tokens/targets (B, T) padded with PAD on the right; geometry
    (B, N_g, 6), topology (B, N_t, 6); n_tokens = real (non-PAD) target tokens predicted."""
    T = max(len(it["tokens"]) for it in items)
    tokens = torch.full((len(items), T), pad, dtype=torch.long)
    targets = torch.full((len(items), T), pad, dtype=torch.long)
    for b, it in enumerate(items):
        tokens[b, : len(it["tokens"])] = it["tokens"]
        targets[b, : len(it["targets"])] = it["targets"]
    out = {"tokens": tokens, "targets": targets,
           "geometry": torch.stack([it["geometry"] for it in items]),
           "topology": torch.stack([it["topology"] for it in items]),
           "n_tokens": int((targets[:, 1:] != pad).sum())}
    if all("allowed" in it for it in items):  # (B, T, V); padding allows everything
        allowed = torch.ones((len(items), T, items[0]["allowed"].size(-1)), dtype=torch.bool)
        for b, it in enumerate(items):
            allowed[b, : len(it["allowed"])] = it["allowed"]
        out["allowed"] = allowed
    return out


class EpochBatches(torch.utils.data.Sampler):
    """Endless batches of ``(epoch, index)`` keys, resumable from a global batch counter.

    Epoch e is a permutation drawn from ``(seed, e)``, padded by wrapping to a multiple of
    ``world`` (as DistributedSampler does) and sharded ``perm[rank::world]``; each rank's shard is
    cut into batches of ``batch_size`` (the last may be short; every rank has the same count).
    Batch number ``k`` (counted from 0 over all epochs) is the same on every run, so a checkpoint
    stores ``k`` and a resumed run continues from batch ``k``.
    """

    def __init__(self, n: int, batch_size: int, seed: int = 0, rank: int = 0, world: int = 1,
                 shuffle: bool = True, start: int = 0):
        self.n, self.batch_size, self.seed = n, batch_size, seed
        self.rank, self.world, self.shuffle, self.start = rank, world, shuffle, start
        self.per_rank = -(-n // world)
        self.batches_per_epoch = -(-self.per_rank // batch_size)

    def epoch_shard(self, epoch: int) -> np.ndarray:
        perm = np.random.default_rng([self.seed, epoch]).permutation(self.n) if self.shuffle else np.arange(self.n)
        perm = np.resize(perm, self.per_rank * self.world)  # wrap-around padding
        return perm[self.rank:: self.world]

    def batch(self, k: int) -> list[tuple[int, int]]:
        epoch, b = divmod(k, self.batches_per_epoch)
        shard = self.epoch_shard(epoch)
        return [(epoch, int(i)) for i in shard[b * self.batch_size: (b + 1) * self.batch_size]]

    def __iter__(self):
        k = self.start
        while True:
            yield self.batch(k)
            k += 1

    def __len__(self):  # endless; DataLoader only needs this for len(loader)
        return 2**62


def shard_batches(n: int, batch_size: int, rank: int = 0, world: int = 1, limit: int = 0) -> list[list[int]]:
    """Validation batches for one rank: items rank, rank + world, ... in order, no padding (each
    item is counted once over all ranks); ``limit`` > 0 caps the number of batches per rank over
    the whole split (the first limit * world batches of the split in order)."""
    idx = np.arange(n)
    if limit > 0:
        idx = idx[: limit * world * batch_size]
    mine = idx[rank::world]
    return [[(0, int(i)) for i in mine[s: s + batch_size]] for s in range(0, len(mine), batch_size)]
