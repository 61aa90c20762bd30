"""One ULP of noise must not swing a user's result: real meshes, each coordinate moved by -1, 0
or +1 ULP (what another machine's BLAS kernel or CPU does to the last bit), predicted again.

The spread is a property of the product, measured in full by benchmarks/ulp_spread.py (the table
in docs/testing.md); this slow test runs it on a few corpus meshes picked by a fixed rule and
holds it to a bound well above what was measured (islands x1.05, distortion x1.08 at most) and
far below a swing a user would notice.
"""

import importlib.util
import os
from pathlib import Path

import pytest

CORPUS = Path(os.environ.get("SEAMCRAFT_CORPUS", Path(__file__).resolve().parents[2] / "shared" / "corpus"))

HAVE_CORPUS = CORPUS.is_dir() and any(CORPUS.glob("*.obj"))


def _bench():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "ulp_spread.py"
    spec = importlib.util.spec_from_file_location("ulp_spread", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
@pytest.mark.skipif(not HAVE_CORPUS, reason="corpus not available")
def test_one_ulp_of_noise_moves_islands_and_distortion_little_on_real_meshes(capsys):
    bench = _bench()
    rows = [bench.spread(p, variants=4) for p in bench.pick_meshes(CORPUS, 5, 3000)]
    with capsys.disabled():
        print("\n" + bench.table(rows, 4))
    for r in rows:
        assert r["flipped_or_overlapping"] == 0, r["mesh"]
        assert r["islands_max"] - r["islands_min"] <= max(2, 0.15 * r["islands_min"]), r["mesh"]
        assert r["distortion_ratio"] <= 1.3, r["mesh"]


def test_ulp_jitter_moves_each_coordinate_by_at_most_one_ulp():
    import numpy as np

    bench = _bench()
    rng = np.random.default_rng(0)
    V = rng.normal(size=(500, 3)) * 10.0 ** rng.integers(-3, 4, size=(500, 1))
    J = bench.ulp_jitter(V, 1)
    steps = np.abs(J - V) / np.spacing(np.abs(V))
    assert set(np.unique(steps)) <= {0.0, 1.0, 0.5}  # 0.5: the step down across a power of two
    assert (J != V).mean() > 0.5  # about 2/3 move
    assert np.array_equal(bench.ulp_jitter(V, 1), J) and not np.array_equal(bench.ulp_jitter(V, 2), J)
