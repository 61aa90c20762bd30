"""Vertex-constrained decoding and loss (beyond the paper).

Every endpoint of a tokenised seam is a mesh vertex, written at its home bin
(:func:`seamcrafter.tokenizer.vertex_home_bins`). So the coordinate that may follow the ones
already emitted for an endpoint is one of a small set read off the mesh: its y among the
vertices' y, then its z among the z of the vertices with that y, then its x among the x of the
vertices with that y and z. :class:`VertexSet` answers that question for one mesh;

- sampling (:class:`seamcrafter.model.SeamGrammar` with ``vertex_sets``) masks every other
  coordinate, on top of the canonical-order grammar, so every sampled endpoint is a vertex;
- training and validation (:func:`target_masks`) can renormalise the softmax over the same set:
  ``train.vertex_softmax`` trains on that loss, and every validation reports it beside the full
  softmax's (``val_loss_vertex``).

An endpoint is the integer key y*B^2 + z*B + x (lexicographic yzx order is integer order). The
mesh's keys, sorted, are grouped by their first 1, 2, 3 coordinates; the keys with a given
prefix, and the keys within any key interval, are a contiguous run of the sorted keys, so the
values allowed for coordinate i are the i-th coordinates of a contiguous run of level-i groups.
"""

from __future__ import annotations

import numpy as np

SEGMENT = 6


class VertexSet:
    """The endpoint keys of one mesh: ``bins`` (k, 3) int yzx (``vertex_home_bins``), B bins."""

    def __init__(self, bins_yzx: np.ndarray, B: int):
        q = np.unique(np.asarray(bins_yzx, dtype=np.int64).reshape(-1, 3), axis=0)
        if len(q) == 0:
            raise ValueError("a vertex set needs at least one vertex")
        self.B = int(B)
        self.keys = (q[:, 0] * B + q[:, 1]) * B + q[:, 2]  # sorted, as q is
        self.max_key = int(self.keys[-1])
        # level i: groups of keys sharing their first i+1 coordinates; start index and value
        self.group_of, self.values = [], []
        for i in range(3):
            prefix = self.keys // B ** (2 - i)
            new = np.concatenate([[True], prefix[1:] != prefix[:-1]])
            self.group_of.append(np.cumsum(new) - 1)  # (k,) the level-i group of each key
            self.values.append(q[new, i])  # (groups,) coordinate i of each group

    def count(self, lo: int, hi: int) -> int:
        """How many vertex keys lie in [lo, hi]."""
        return int(np.searchsorted(self.keys, hi, side="right") - np.searchsorted(self.keys, lo, side="left"))

    def allowed(self, i: int, prefix: int, lo: int = 0, hi: int | None = None) -> np.ndarray:
        """(B,) bool: the values coordinate i (0 y, 1 z, 2 x) may take after the endpoint's first
        i coordinates ``prefix`` (their key y*B + z, or y; 0 when i = 0) such that some vertex
        key with that prefix lies in [lo, hi] (the grammar's interval; whole range by default)."""
        B, s = self.B, self.B ** (3 - i)
        hi = self.max_key if hi is None else hi
        a = max(lo, prefix * s)
        b = min(hi, (prefix + 1) * s - 1)
        out = np.zeros(B, dtype=bool)
        if a > b:
            return out
        r0 = int(np.searchsorted(self.keys, a, side="left"))
        r1 = int(np.searchsorted(self.keys, b, side="right"))
        if r1 <= r0:
            return out
        g = self.group_of[i]
        out[self.values[i][g[r0]: g[r1 - 1] + 1]] = True
        return out

    def prefix_masks(self, slots: np.ndarray, prefixes: np.ndarray) -> np.ndarray:
        """(n, B) bool, row j = ``allowed(slots[j] % 3, prefixes[j])`` (no interval), vectorised."""
        n, B = len(slots), self.B
        out = np.zeros((n, B), dtype=bool)
        for i in range(3):
            rows = np.flatnonzero(slots % 3 == i)
            if len(rows) == 0:
                continue
            s = B ** (3 - i)
            p = prefixes[rows]
            r0 = np.searchsorted(self.keys, p * s, side="left")
            r1 = np.searchsorted(self.keys, (p + 1) * s, side="left")
            ok = r1 > r0
            rows, r0, r1 = rows[ok], r0[ok], r1[ok]
            g = self.group_of[i]
            g0, g1 = g[r0], g[r1 - 1]
            n_each = g1 - g0 + 1
            which = np.repeat(np.arange(len(rows)), n_each)
            grp = np.repeat(g0 - np.cumsum(n_each) + n_each, n_each) + np.arange(int(n_each.sum()))
            out[rows[which], self.values[i][grp]] = True
        return out


def target_masks(tokens: np.ndarray, vertices: VertexSet, vocab) -> np.ndarray:
    """(T, V) bool: row t = the tokens the vertex-constrained softmax allows at position t + 1 of
    ``tokens`` (T,) (BOS, 6 coordinates per segment, EOS, PAD), given tokens[: t + 1].

    A coordinate's row holds the values of the vertices that share the endpoint's coordinates
    before it (read from ``tokens``, as the model sees them); at a segment boundary EOS is allowed
    too, so an EOS target's row (always at a boundary) allows EOS and the vertices' y values.
    Rows whose next token is PAD, or past the end, allow everything (a PAD target's loss is
    ignored)."""
    tokens = np.asarray(tokens, dtype=np.int64)
    T, B = len(tokens), vocab.bins
    out = np.ones((T, vocab.size), dtype=bool)
    nxt = np.arange(1, T + 1)  # the position each row predicts
    slot = (nxt - 1) % SEGMENT
    # rows predicting a coordinate inside the sequence's coordinate run
    coord = (nxt < T)
    coord[coord] = tokens[nxt[coord]] < B
    # ... and the boundary rows whose next token is EOS allow EOS and the y values alike
    boundary = (nxt < T) & (slot == 0)
    boundary[boundary] = tokens[nxt[boundary]] == vocab.eos
    rows = np.flatnonzero(coord | boundary)
    i = slot[rows] % 3
    # the endpoint's coordinates before coordinate i of position p = t + 1 are the inputs at
    # positions p - i .. p - 1 (as the model saw them): coordinate i - k sits at p - k
    prefix = np.zeros(len(rows), dtype=np.int64)
    for k in range(1, 3):
        has = i >= k
        prefix[has] += tokens[rows[has] + 1 - k] * B ** (k - 1)
    masks = vertices.prefix_masks(i, prefix)
    out[rows, :B] = masks
    out[rows, B:] = False
    at_boundary = slot[rows] == 0
    out[rows[at_boundary], vocab.eos] = True
    return out
