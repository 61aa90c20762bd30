"""Ties the geometry makes, kept ties whatever the last bit.

A mirrored chair has pairs of vertices that stretch exactly alike and pairs of paths exactly as
long; computed, each pair differs in its last bits, and those bits move with the machine (its
BLAS kernel, its CPU) and with one ULP of noise in the input. A search that picks the larger of
two such values lets that bit choose its seams: the same mesh got 13 islands on one machine and
14 on another. Rounded to a grid far coarser than the noise (2**-20 of the largest value) and
then compared, the two are equal, and the tie goes to the lower index, as the mesh numbers them
(benchmarks/ulp_spread.py measures what is left).
"""

from __future__ import annotations

import numpy as np

#: the grid, relative to the largest magnitude: far above float64 noise (2**-52), far below
#: any difference a search should act on
TIE_BITS = 20


def tie_key(values: np.ndarray, bits: int = TIE_BITS) -> np.ndarray:
    """``values`` (any shape, float) rounded to multiples of 2**-bits x the power of two above
    their largest finite magnitude, to sort or compare by: values within that of each other compare equal (unless
    a multiple's midpoint falls between them). Infinite values stay infinite, NaN stays NaN."""
    x = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(x)
    top = float(np.abs(x[finite]).max()) if finite.any() else 0.0
    if top == 0.0:
        return x.copy()
    unit = np.ldexp(1.0, int(np.frexp(top)[1]) - bits)  # a power of two: the rounding is exact
    return np.where(finite, np.round(x / unit) * unit, x)


def exact_sum_costs(cost: np.ndarray, bits: int = 30) -> np.ndarray:
    """Edge costs (k,) >= 0 rounded to multiples of one power of two (2**-bits x the power of
    two above the largest):
    any path's sum of them is then exact (below 2**(53 - bits) edges of the largest cost), so
    two paths the geometry makes equally long are equally long here, and a shortest-path search
    breaks the tie by its own order, not by rounding. A positive cost stays positive."""
    c = np.asarray(cost, dtype=np.float64)
    finite = np.isfinite(c)
    top = float(c[finite].max()) if finite.any() else 0.0
    if top <= 0.0:
        return c.copy()
    unit = np.ldexp(1.0, int(np.frexp(top)[1]) - bits)
    q = np.round(c / unit) * unit
    return np.where(finite, np.where((c > 0) & (q == 0), unit, q), c)
