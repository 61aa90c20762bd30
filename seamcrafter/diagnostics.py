"""Is the model learning its seams from the mesh? The numbers ``pretrain`` logs beside its loss.

- **A geometry-free baseline** (:class:`CopyBaseline`), fitted on the train split's sequences:
  it never sees a mesh. Each coordinate token of a segment is predicted as a mixture of three
  guesses -- the same coordinate of the previous segment (segments are sorted, so it often
  repeats), the same coordinate of this segment's first endpoint (for the second endpoint's
  three), and the slot's token frequencies (Laplace-smoothed) -- with per-slot weights fitted
  by EM on the train split; where a segment may start, EOS gets the train split's share of
  sequence ends among segment starts. Its mean negative log-likelihood on the validation
  targets is what a model that ignores its condition can reach with this much context.
- **The loss with the condition swapped** (``val_loss_shuffled``): each validation sequence
  scored against another mesh's point clouds. A model that reads its condition loses here.
- **The vertex-constrained losses** (``val_loss_vertex``, ``baseline_loss_vertex``): the
  model's and the baseline's distributions renormalised over the coordinates a mesh vertex
  allows given the endpoint's earlier ones (seamcrafter.vertex_constraint). The mask reads the
  mesh, so both drop far below the full-softmax numbers; the model beats the masked baseline
  only with what it learned beyond the mask.
- **Per-slot losses**: the mean loss of the targets in each slot of a segment (``y0 z0 x0 y1
  z1 x1``: yzx order, first then second endpoint) and of EOS.

Library code: numpy in, numbers out; ``seamcrafter.train`` logs them at every validation.
"""

from __future__ import annotations

import numpy as np

#: the six coordinate slots of a segment (yzx order, first endpoint then second), then EOS
SLOTS = ("y0", "z0", "x0", "y1", "z1", "x1", "eos")
EOS_SLOT = 6


def target_slots(tokens: np.ndarray, targets: np.ndarray, bins: int) -> np.ndarray:
    """(T - 1,) the slot of each next-token target of one sequence (``tokens`` (T,) starting
    with BOS; ``targets`` (T,) the same with positions not learned set to PAD): 0..5 for the
    coordinates of a segment, 6 for EOS, -1 for a target that does not count (PAD).

    Target k is the token at position k + 1; positions 1..6n hold the n segments' coordinates,
    so a coordinate at position p is slot (p - 1) % 6."""
    t = np.asarray(targets)[1:]
    pos = np.arange(1, len(targets))
    slot = np.where(t == bins + 1, EOS_SLOT, (pos - 1) % 6)  # bins + 1: EOS
    return np.where(t == bins + 2, -1, slot).astype(np.int64)  # bins + 2: PAD


class CopyBaseline:
    """The geometry-free baseline (module docstring). ``fit`` on train sequences, then ``nll``."""

    def __init__(self, bins: int = 1024, em_rounds: int = 20):
        self.bins = bins
        self.em_rounds = em_rounds
        self.unigram = np.full((6, bins), 1.0 / bins)
        self.weights = np.tile([0.0, 0.0, 1.0], (6, 1))  # (slot, [prev segment, first endpoint, frequency])
        self.p_eos = 0.5

    def _events(self, seqs):
        """Per coordinate target: (slot, token, prev-segment candidate or -1, first-endpoint
        candidate or -1); and (EOS count, segment-start count)."""
        slots, toks, prev, other = [], [], [], []
        ends = starts = 0
        for s in seqs:
            s = np.asarray(s, dtype=np.int64)
            body = s[1:]
            stop = np.flatnonzero(body == self.bins + 1)
            coords = body[: stop[0]] if len(stop) else body[body < self.bins]
            n = len(coords) // 6
            seg = coords[: 6 * n].reshape(n, 6)
            if n == 0:
                continue
            sl = np.tile(np.arange(6), n)
            pv = np.concatenate([np.full(6, -1), seg[:-1].reshape(-1)])
            # the first endpoint's y z x, as candidates for the second endpoint's y z x
            ot = np.concatenate([np.concatenate([np.full(3, -1), r[:3]]) for r in seg])
            slots.append(sl)
            toks.append(seg.reshape(-1))
            prev.append(pv)
            other.append(ot)
            starts += n + (1 if len(stop) else 0)
            ends += 1 if len(stop) else 0
        if not slots:
            z = np.zeros(0, dtype=np.int64)
            return (z, z, z, z), ends, starts
        return (np.concatenate(slots), np.concatenate(toks), np.concatenate(prev), np.concatenate(other)), ends, starts

    def fit(self, sequences) -> CopyBaseline:
        """Fit on sequences (each (T,) BOS, 6n coordinate tokens, EOS)."""
        (sl, tok, pv, ot), ends, starts = self._events(sequences)
        counts = np.ones((6, self.bins))
        np.add.at(counts, (sl, tok), 1.0)
        self.unigram = counts / counts.sum(axis=1, keepdims=True)
        self.p_eos = (ends + 1.0) / (starts + 2.0)
        hit_p = (pv == tok).astype(float)
        hit_o = (ot == tok).astype(float)
        uni = self.unigram[sl, tok]
        w = np.tile([1 / 3, 1 / 3, 1 / 3], (6, 1))
        w[:3, 1] = 0.0  # the first endpoint has no first endpoint to copy
        w /= w.sum(axis=1, keepdims=True)
        for _ in range(self.em_rounds):  # EM on the mixture weights, slot by slot
            comp = np.stack([w[sl, 0] * hit_p, w[sl, 1] * hit_o, w[sl, 2] * uni], axis=1)
            resp = comp / np.maximum(comp.sum(axis=1, keepdims=True), 1e-300)
            for s in range(6):
                r = resp[sl == s]
                if len(r):
                    w[s] = r.mean(axis=0)
        self.weights = w
        return self

    def target_nll(self, tokens: np.ndarray, targets: np.ndarray, allowed: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """(nll (k,), slot (k,)) of one sequence's counted targets (as :func:`target_slots`).

        ``allowed`` (T, V) bool (seamcrafter.vertex_constraint.target_masks): the distribution
        at each position renormalised over the tokens allowed there -- the baseline the
        vertex-constrained loss is compared with (the mask reads the mesh; the rest does not)."""
        tokens = np.asarray(tokens, dtype=np.int64)
        slots = target_slots(tokens, targets, self.bins)
        out_nll, out_slot = [], []
        for k, s in enumerate(slots):
            if s < 0:
                continue
            pos = k + 1
            t = int(tokens[pos])
            at_start = (pos - 1) % 6 == 0
            if s == EOS_SLOT:
                p = self.p_eos
            else:
                prev = int(tokens[pos - 6]) if pos - 6 >= 1 else -1
                other = int(tokens[pos - 3]) if s >= 3 else -1
                w = self.weights[s]
                p = w[0] * (t == prev) + w[1] * (t == other) + w[2] * self.unigram[s, t]
                if at_start:
                    p *= 1.0 - self.p_eos  # a segment starts where the sequence could have ended
            if allowed is not None:
                p /= max(self._mass(allowed[k], tokens, pos, at_start), 1e-300)
            out_nll.append(-np.log(max(p, 1e-300)))
            out_slot.append(s)
        return np.asarray(out_nll), np.asarray(out_slot, dtype=np.int64)

    def _mass(self, row: np.ndarray, tokens: np.ndarray, pos: int, at_start: bool) -> float:
        """The probability the baseline gives the tokens ``row`` (V,) allows at position pos."""
        s = (pos - 1) % 6
        prev = int(tokens[pos - 6]) if pos - 6 >= 1 else -1
        other = int(tokens[pos - 3]) if s >= 3 else -1
        w = self.weights[s]
        ok = row[: self.bins]
        mix = w[2] * float(self.unigram[s][ok].sum())
        mix += w[0] * (prev >= 0 and bool(ok[prev])) + w[1] * (other >= 0 and bool(ok[other]))
        if at_start:
            return self.p_eos * bool(row[self.bins + 1]) + (1.0 - self.p_eos) * mix
        return mix

    def nll(self, items) -> tuple[float, dict]:
        """Mean NLL over the counted targets of ``items`` ((tokens, targets) pairs) and the mean
        per slot ({SLOTS name: nats}, slots with no target left out)."""
        nll, slot = [], []
        for tokens, targets in items:
            a, b = self.target_nll(tokens, targets)
            nll.append(a)
            slot.append(b)
        nll = np.concatenate(nll) if nll else np.zeros(0)
        slot = np.concatenate(slot) if slot else np.zeros(0, dtype=np.int64)
        return (float(nll.mean()) if len(nll) else float("nan")), slot_means(nll, slot)


def slot_means(nll: np.ndarray, slot: np.ndarray) -> dict:
    """{SLOTS name: mean of ``nll`` over targets of that slot} (slot -1 left out)."""
    return {SLOTS[s]: float(nll[slot == s].mean()) for s in range(len(SLOTS)) if (slot == s).any()}
