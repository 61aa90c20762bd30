"""seamcrafter.ties: what the geometry makes equal stays equal, whatever the last bit."""

import numpy as np

from seamcrafter.ties import exact_sum_costs, tie_key


def test_values_an_ulp_apart_are_one_key_and_values_that_differ_stay_apart():
    x = np.array([1.0, np.nextafter(1.0, 2.0), np.nextafter(1.0, 0.0), 1.0 + 2.0**-10, 0.5, 3.0])
    k = tie_key(x)
    assert k[0] == k[1] == k[2]  # an ULP either way: one key
    assert k[3] > k[0] and k[4] < k[0] < k[5]
    # the grid: 2**-20 of the power of two above the top value (3.0 -> 4 -> unit 2**-18)
    assert tie_key(np.array([3.0, 1.0 + 2.0**-21]))[1] == 1.0
    assert tie_key(np.array([3.0, 1.0 + 1.25 * 2.0**-18]))[1] == 1.0 + 2.0**-18
    # order by key, then by index: the tie goes to the lower index whichever bit is larger
    assert np.lexsort((np.arange(3), -tie_key(x[:3])))[0] == 0


def test_tie_key_keeps_infinities_nans_and_all_zero_input():
    k = tie_key(np.array([np.inf, 2.0, -np.inf, np.nan]))
    assert k[0] == np.inf and k[1] == 2.0 and k[2] == -np.inf and np.isnan(k[3])
    assert np.array_equal(tie_key(np.zeros(3)), np.zeros(3))


def test_costs_rounded_to_one_power_of_two_sum_exactly_in_any_order():
    rng = np.random.default_rng(0)
    c = exact_sum_costs(rng.random(1000) * 5.0)
    a, b = c[:500], c[500:]
    # two paths made of the same edges in other orders: the same length, to the bit
    assert a.sum() + b.sum() == sum(reversed(c.tolist())) == float(np.sort(c).sum())
    # mirrored edges, equal but for the last bit, give paths exactly as long
    left = np.array([0.3, 0.7, 1.1])
    right = np.nextafter(left, 2.0)
    q = exact_sum_costs(np.concatenate([left, right]))
    assert q[:3].sum() == q[3:].sum()
    assert (q >= 0).all() and np.abs(q - np.concatenate([left, right])).max() <= 2.0**-30
    # a tiny positive cost stays positive (a zero-cost edge would make paths free); the unit:
    # 2**-30 of the power of two above the top cost (1.0 -> 2 -> 2**-29)
    assert exact_sum_costs(np.array([1.0, 1e-20, 0.0])).tolist()[1:] == [2.0**-29, 0.0]


def test_a_mirror_symmetric_mesh_gets_the_same_seams_under_any_last_bit(shapes):
    # each half's vertices mirror the other's exactly, so the search meets exact ties (mirror-
    # image vertices stretch alike, mirror-image paths are equally long); one ULP of noise on
    # every coordinate (another machine's BLAS kernel) used to pick among them: 193-289 seam
    # edges and distortion 0.032-0.044 over five jitters. Broken by tie keys, the seams do not
    # move at all
    from seamcrafter.geometric import GeometricOptions, geometric_seams

    V, F = shapes.mirrored_ellipsoid(3)
    mirror = V * [-1.0, 1.0, 1.0]
    assert np.array_equal(np.unique(mirror, axis=0), np.unique(V, axis=0))  # exactly symmetric

    def seams(Vj):
        edges, _ = geometric_seams(Vj, F, GeometricOptions())
        return {tuple(e) for e in np.sort(np.asarray(edges), axis=1).tolist()}

    got = [seams(shapes.ulp_jitter(V, seed)) for seed in range(1, 5)]
    assert len(got[0]) > 100  # a real search: many cuts
    assert all(g == got[0] for g in got[1:])
