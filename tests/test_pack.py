"""Packing islands into the unit square: shelf rows and nested islands (seamcrafter.pack)."""

import numpy as np
import pytest

import seamcrafter.pack as pack
from seamcrafter.metrics import overlap_fraction, packing_fill
from seamcrafter.pack import _TURNS, _texel_masks, _turned_masks, pack_islands
from seamcrafter.raster import coverage_counts, layout_transform


def _squares(cells):
    """An island of unit squares at integer cells [(x, y)], two triangles each: (uv, F, area3d)."""
    uv, F = [], []
    for x, y in cells:
        k = len(uv)
        uv += [(x, y), (x + 1, y), (x + 1, y + 1), (x, y + 1)]
        F += [(k, k + 1, k + 2), (k, k + 2, k + 3)]
    F = np.array(F)
    return np.array(uv, dtype=float), F, np.full(len(F), 0.5)


def _star(rng, n, radius):
    """A star-shaped polygon (a fan from its centre; corners less than half a turn apart, so it
    never overlaps itself)."""
    ang = (np.arange(n) + rng.uniform(0, 0.8, n)) * 2 * np.pi / n
    r = radius * rng.uniform(0.3, 1.0, n)
    uv = np.concatenate([[[0.0, 0.0]], np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)])
    F = np.array([(0, 1 + i, 1 + (i + 1) % n) for i in range(n)])
    a = uv[F[:, 1]] - uv[F[:, 0]]
    b = uv[F[:, 2]] - uv[F[:, 0]]
    return uv, F, 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def _layout(islands, placed):
    """(t, 3, 2) triangles of the packed islands, and each triangle's island."""
    tris = np.concatenate([p[F] for p, (_, F, _) in zip(placed, islands)])
    owner = np.repeat(np.arange(len(islands)), [len(F) for _, F, _ in islands])
    return tris, owner


def test_two_l_shapes_nest_into_a_rectangle_where_their_boxes_cannot():
    # two L trominoes (3 unit squares, each in a 2 x 2 box): boxes side by side fill 6 of a 4 x 4
    # square; nested (one turned half a turn) they make a 3 x 2 rectangle: 6 of 3 x 3
    ell = _squares([(0, 0), (1, 0), (0, 1)])
    islands = [ell, (ell[0].copy(), ell[1], ell[2])]
    shelf = packing_fill(_layout(islands, pack_islands(islands, rotate=False, method="shelf"))[0])
    nest = packing_fill(_layout(islands, pack_islands(islands, rotate=False, method="nest"))[0])
    assert shelf < 0.4
    assert nest > 0.6  # 6 / 9 less the gaps
    tris, _ = _layout(islands, pack_islands(islands, rotate=False, method="nest"))
    assert overlap_fraction(tris, 2048) == 0.0


@pytest.mark.parametrize("seed", range(4))
def test_nested_islands_never_overlap_one_another(seed):
    rng = np.random.default_rng(seed)
    islands = [_star(rng, int(rng.integers(4, 24)), float(rng.uniform(0.05, 1.0))) for _ in range(int(rng.integers(5, 60)))]
    placed = pack_islands(islands, method="nest")
    tris, owner = _layout(islands, placed)
    assert np.isfinite(tris).all() and tris.min() >= 0.0 and tris.max() <= 1.0
    # rastered finely, no pixel centre lies in two islands (each is a fan: never in two of its own faces)
    origin, scale = layout_transform(tris, 2048)
    assert (coverage_counts((tris - origin) * scale, 2048) <= 1).all()
    # and each island is only moved: turned, shifted and scaled like all the others (their UV
    # areas are their 3D areas here)
    ratios = []
    for (uv, F, _), p in zip(islands, placed):
        e0, e1 = uv[F[:, 1]] - uv[F[:, 0]], p[F[:, 1]] - p[F[:, 0]]
        ratios.append(np.linalg.norm(e1, axis=1) / np.linalg.norm(e0, axis=1))
    ratios = np.concatenate(ratios)
    assert np.allclose(ratios, ratios[0])


def _polyomino(rng, n):
    """n unit squares joined edge to edge, grown at random from one."""
    cells = {(0, 0)}
    while len(cells) < n:
        x, y = list(cells)[rng.integers(len(cells))]
        dx, dy = [(1, 0), (-1, 0), (0, 1), (0, -1)][rng.integers(4)]
        cells.add((x + dx, y + dy))
    return _squares(sorted(cells))


def test_nesting_fills_more_of_the_square_than_shelves_on_irregular_islands():
    rng = np.random.default_rng(7)
    islands = [_polyomino(rng, int(rng.integers(3, 9))) for _ in range(30)]
    fill = {m: packing_fill(_layout(islands, pack_islands(islands, rotate=False, method=m))[0]) for m in pack.PACKINGS}
    # (0.50 against 0.47: polyominoes are small next to the grid, most go in by their box; on
    # predict's layouts of the corpus the median is 0.48 against 0.36)
    assert fill["nest"] > 1.04 * fill["shelf"]


def test_nesting_falls_back_to_shelves_for_one_island_and_for_very_many():
    rng = np.random.default_rng(1)
    one = [_star(rng, 9, 1.0)]
    assert all(np.array_equal(a, b) for a, b in zip(pack_islands(one, method="nest"), pack_islands(one)))
    many = [_star(rng, 4, 0.1) for _ in range(pack.NEST_MAX_ISLANDS + 1)]
    assert all(np.array_equal(a, b) for a, b in zip(pack_islands(many, method="nest"), pack_islands(many)))


def test_an_unknown_packing_is_refused():
    with pytest.raises(ValueError, match="unknown packing"):
        pack_islands([_squares([(0, 0)])], method="tight")


@pytest.mark.parametrize("seed", range(3))
def test_every_point_of_an_island_lies_in_a_masked_texel_in_every_turn(seed):
    # big faces (many texels), thin slivers and faces under a texel
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 40, size=(12, 2))
    pts = np.concatenate([pts, pts[:3] + [[0.01, 15.0], [0.02, 15.0], [0.0, 0.03]]])
    F = np.array([(0, 1, 2), (3, 4, 5), (6, 7, 8), (9, 10, 11), (0, 12, 13), (5, 14, 6)])
    (M, lo), = _texel_masks([pts], [F], 1.0)
    w = rng.dirichlet(np.ones(3), size=4000)
    inside = np.einsum("sk,fkd->fsd", w, pts[F]).reshape(-1, 2)  # points of every face
    inside = np.concatenate([inside, pts])
    for (Mk, lok), R in zip(_turned_masks(M, lo), _TURNS):
        t = np.floor(inside @ R.T).astype(np.int64) - lok
        assert (t >= 0).all() and (t < np.array(Mk.shape[::-1])).all()
        assert Mk[t[:, 1], t[:, 0]].all()


def test_nearly_collapsed_islands_are_shelved_not_rastered():
    # a needle of almost no area, scaled to its 3D area, spans a huge box: no grid holds it
    # (a zigzag strip's islands spanned 1e10 texels and ran out of memory)
    needle = (np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 1e-9]]), np.array([[0, 1, 2]]), np.array([1.0]))
    islands = [_squares([(0, 0), (1, 0), (0, 1)]), needle, _squares([(0, 0), (1, 0), (0, 1)])]
    got, shelf = pack_islands(islands, method="nest"), pack_islands(islands, method="shelf")
    assert all(np.array_equal(a, b) for a, b in zip(got, shelf))


@pytest.mark.parametrize("seed", range(3))
def test_masks_made_beforehand_give_the_same_nest_as_masks_made_while_packing(seed):
    # predict's chunks raster their islands (island_masks) on the texel of the whole mesh's
    # area, in parallel; packed with those, or with only some of them (a copy's are made when
    # packed), the layout is the one pack_islands makes on that texel itself
    rng = np.random.default_rng(seed)
    islands = [_star(rng, int(rng.integers(4, 24)), float(rng.uniform(0.05, 1.0))) for _ in range(int(rng.integers(5, 40)))]
    texel = pack.nest_texel(1.1 * sum(float(a.sum()) for _, _, a in islands))
    alone = pack_islands(islands, method="nest", texel=texel)
    masks = pack.island_masks(islands, texel, rotations={})
    assert len(masks) == len(islands)
    some = [m if i % 3 else None for i, m in enumerate(masks)]
    for given in (masks, some):
        placed = pack_islands(islands, method="nest", texel=texel, masks=given)
        assert all(np.array_equal(a, b) for a, b in zip(alone, placed))
    # and they are masks of the texels: a wrong one changes the layout
    wrong = [(np.ones((M.shape[0] + 4, M.shape[1] + 4), dtype=bool), lo) for M, lo in masks]
    assert not all(np.array_equal(a, b) for a, b in
                   zip(alone, pack_islands(islands, method="nest", texel=texel, masks=wrong)))


def test_chunks_raster_nothing_for_islands_no_grid_holds(monkeypatch):
    # the needle above, in a chunk: its box would fill a grid of ~1e9 texels, so the chunk
    # rasters none of its islands (the packing of all of them goes to shelves anyway)
    needle = (np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 1e-9]]), np.array([[0, 1, 2]]), np.array([1.0]))
    islands = [_squares([(0, 0), (1, 0), (0, 1)]), needle]
    rastered = []
    real = pack._texel_masks
    monkeypatch.setattr(pack, "_texel_masks", lambda *a: rastered.append(1) or real(*a))
    texel = pack.nest_texel(4.0)
    assert pack.island_masks(islands, texel, rotations={}) == [None, None]
    assert not rastered
    assert len(pack.island_masks(islands[:1], texel, rotations={})) == 1 and rastered
