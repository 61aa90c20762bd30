"""The numbers pretrain logs beside its loss: the geometry-free baseline, slots, shuffled loss."""

import math

import numpy as np
import pytest

from seamcrafter.diagnostics import SLOTS, CopyBaseline, target_slots

BINS = 8
BOS, EOS, PAD = BINS, BINS + 1, BINS + 2


def test_target_slots_by_hand():
    # BOS, two segments (12 coordinates), EOS, then padding: targets are tokens[1:]
    tokens = np.array([BOS, *range(6), *range(6), EOS, PAD, PAD])
    slots = target_slots(tokens, tokens, BINS)
    assert slots.tolist() == [0, 1, 2, 3, 4, 5, 0, 1, 2, 3, 4, 5, 6, -1, -1]
    assert SLOTS[6] == "eos" and SLOTS[:3] == ("y0", "z0", "x0")


def test_copy_baseline_by_hand():
    # one train sequence, one segment whose second endpoint repeats its first: the fitted
    # weights copy the first endpoint for y1 z1 x1 (EM drives the frequency share to ~0) and
    # use the slot frequencies (Laplace: 2 / 9 for the token seen) for y0 z0 x0; EOS's share of
    # segment starts, (1 + 1) / (2 + 2) = 1/2. On the same sequence: y0 pays the start's
    # chance of not ending, ln(9); z0, x0 ln(4.5); the copies ~0; EOS ln 2
    seq = np.array([BOS, 1, 2, 3, 1, 2, 3, EOS])
    b = CopyBaseline(bins=BINS).fit([seq])
    assert b.p_eos == pytest.approx(0.5)
    assert np.allclose(b.weights[:3], [0, 0, 1]) and np.allclose(b.weights[3:], [0, 1, 0], atol=1e-9)
    mean, per = b.nll([(seq, seq)])
    assert per["y0"] == pytest.approx(math.log(9)) and per["z0"] == pytest.approx(math.log(4.5))
    assert per["y1"] == pytest.approx(0.0, abs=1e-9) and per["eos"] == pytest.approx(math.log(2))
    assert mean == pytest.approx((math.log(9) + 2 * math.log(4.5) + math.log(2)) / 7)


def test_the_baseline_copies_the_previous_segment_where_the_data_does():
    # sorted segments often share their first coordinate with the one before: in these, y0
    # always repeats, so the baseline learns to copy it and pays next to nothing there, while a
    # frequency-only guess (no copy) pays ~ln(number of distinct values)
    rng = np.random.default_rng(0)
    seqs = []
    for _ in range(30):
        y = int(rng.integers(0, BINS))
        segs = [[y, *rng.integers(0, BINS, 5).tolist()] for _ in range(4)]
        seqs.append(np.array([BOS, *[c for s in segs for c in s], EOS]))
    b = CopyBaseline(bins=BINS).fit(seqs)
    assert b.weights[0, 0] > 0.6  # y0 copies the previous segment's y0
    _, per = b.nll([(s, s) for s in seqs])
    freq_only = CopyBaseline(bins=BINS, em_rounds=0)
    freq_only.fit(seqs)
    freq_only.weights = np.tile([0.0, 0.0, 1.0], (6, 1))
    _, per_freq = freq_only.nll([(s, s) for s in seqs])
    assert per["y0"] < per_freq["y0"] - 0.5
