"""Checker renders (seamcrafter.checker): hand-placed squares with known pictures."""

import numpy as np
import pytest

from seamcrafter.checker import checker_size, render_view, render_views, view_rotation

SQUARE_V = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
SQUARE_F = np.array([[0, 1, 2], [0, 2, 3]])
# flat shading of a face turned to the viewer: 0.3 + 0.7 * (its normal . the lamp)
FACING = 0.3 + 0.7 / np.linalg.norm([0.25, 0.45, 1.0])
BACKGROUND = (24, 24, 28)


def test_view_rotation_turns_the_model_and_tilts_the_viewer():
    np.testing.assert_allclose(view_rotation(0, 0), np.eye(3), atol=1e-15)
    # yaw 90: the model's +x side faces the viewer (+z in view space)
    np.testing.assert_allclose(view_rotation(90, 0) @ [1, 0, 0], [0, 0, 1], atol=1e-15)
    # pitch 90: seen from above, the model's up (+y) points at the viewer
    np.testing.assert_allclose(view_rotation(0, 90) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    R = view_rotation(35, 20)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)


def test_checker_size_is_a_fortieth_of_the_diagonal_at_the_layouts_texel_density():
    uv = 3.0 * SQUARE_V[:, :2][SQUARE_F]  # UVs at 3x the surface's scale: density 3
    assert checker_size(SQUARE_V, SQUARE_F, uv) == pytest.approx(np.sqrt(2) / 40 * 3)


def _pixel(img, x, y, size):
    """The picture's pixel at model position (x, y) of the unit square seen from the front
    (its centre at the picture's, the bounding sphere's radius sqrt(1/2) at 0.46 of the side)."""
    s = 0.46 * size / np.sqrt(0.5)
    col = int(np.floor((x - 0.5) * s + size / 2))
    row = int(np.floor((y - 0.5) * s + size / 2))
    return img[size - 1 - row, col]


def test_a_square_facing_the_viewer_shows_its_four_checks_and_background_around():
    size = 64
    uv = SQUARE_V[:, :2][SQUARE_F]
    img = render_view(SQUARE_V, SQUARE_F, uv, size=size, yaw=0, pitch=0, square=0.5)
    light, dark = np.floor(236 * FACING), np.floor(np.array([64, 64, 74]) * FACING)
    # cells (0, 0) and (1, 1) light, (1, 0) and (0, 1) dark
    for (x, y), want in {(0.25, 0.25): light, (0.75, 0.75): light, (0.75, 0.25): dark, (0.25, 0.75): dark}.items():
        np.testing.assert_allclose(_pixel(img, x, y, size), want, atol=1)
    assert tuple(img[0, 0]) == BACKGROUND and tuple(img[-1, -1]) == BACKGROUND
    # the square covers (2 * 0.5 * s)^2 pixels, s its scale
    s = 0.46 * size / np.sqrt(0.5)
    covered = (img != np.array(BACKGROUND, dtype=np.uint8)).any(axis=2).sum()
    assert abs(covered - s * s) < 4 * s


@pytest.mark.parametrize("budget", [None, 1])
@pytest.mark.parametrize("front_first", [True, False])
def test_the_nearer_surface_hides_the_farther_whatever_the_face_order(front_first, budget, monkeypatch):
    if budget is not None:  # each face in a chunk of spans of its own: the z-buffer across chunks
        monkeypatch.setattr("seamcrafter.raster._SPAN_BUDGET", budget)
    # a small square 0.5 in front of the unit one, over its middle, without UVs (magenta)
    small = np.array([[0.3, 0.3, 0.5], [0.7, 0.3, 0.5], [0.7, 0.7, 0.5], [0.3, 0.7, 0.5]])
    V = np.concatenate([SQUARE_V, small])
    back, front = SQUARE_F, SQUARE_F + 4
    F = np.concatenate([front, back] if front_first else [back, front])
    uv = np.full((4, 3, 2), np.nan)
    uv_back = SQUARE_V[:, :2][SQUARE_F]
    uv[(2, 3) if front_first else (0, 1),] = uv_back
    size = 96
    img = render_view(V, F, uv, size=size, yaw=0, pitch=0, square=0.5)
    # the middle (the front square over it) is magenta; the back square's corner is checker
    s = 0.46 * size / np.linalg.norm(V.max(0) - (V.min(0) + V.max(0)) / 2)
    mid = img[size // 2, size // 2].astype(float)
    np.testing.assert_allclose(mid, np.floor(np.array([200, 60, 160]) * FACING), atol=1)
    corner = img[size // 2 + int(0.4 * s), size // 2 - int(0.4 * s)]  # model (0.1, 0.1)
    np.testing.assert_allclose(corner, np.floor(236 * FACING), atol=1)


def test_seams_show_where_seen_and_not_behind_a_nearer_surface():
    small = np.array([[0.3, 0.3, 0.5], [0.7, 0.3, 0.5], [0.7, 0.7, 0.5], [0.3, 0.7, 0.5]])
    V = np.concatenate([SQUARE_V, small])
    F = np.concatenate([SQUARE_F, SQUARE_F + 4])
    uv = np.concatenate([SQUARE_V[:, :2][SQUARE_F], small[:, :2][SQUARE_F]])
    size = 128
    img = render_view(V, F, uv, seam_edges=np.array([[0, 2]]), size=size, yaw=0, pitch=0, square=0.5)
    red = (img[..., 0] == 230) & (img[..., 1] == 40) & (img[..., 2] == 40)
    rows, cols = np.nonzero(red)
    assert len(rows) > 20
    # the diagonal runs from the lower left to the upper right: row + col stays near size
    assert np.abs(rows + cols - size).max() <= 3
    # none inside the front square (model 0.3..0.7, scaled about the picture's centre)
    radius = np.linalg.norm(V.max(0) - (V.min(0) + V.max(0)) / 2)
    s = 0.46 * size / radius
    centre = (V.min(0) + V.max(0)) / 2
    lo, hi = (0.3 - centre[0]) * s + size / 2, (0.7 - centre[0]) * s + size / 2
    inside = (cols > lo + 1) & (cols < hi - 1) & (size - 1 - rows > lo + 1) & (size - 1 - rows < hi - 1)
    assert not inside.any()
    # without the front square the diagonal runs through the middle too
    img2 = render_view(SQUARE_V, SQUARE_F, uv[:2], seam_edges=np.array([[0, 2]]), size=size, yaw=0, pitch=0, square=0.5)
    assert (img2[size // 2 - 2: size // 2 + 3, size // 2 - 2: size // 2 + 3] == [230, 40, 40]).all(axis=2).any()


def test_views_of_a_closed_ball_each_show_it_and_use_one_checker_size(shapes):
    V, F = shapes.icosphere(2)
    uv = np.stack([V[F][..., 0], V[F][..., 1]], axis=-1)  # a planar projection: fine for a picture
    views = render_views(V, F, uv, size=48)
    assert len(views) == 2
    for v in views:
        assert v.shape == (48, 48, 3) and v.dtype == np.uint8
        drawn = (v != np.array(BACKGROUND, dtype=np.uint8)).any(axis=2).mean()
        # a ball fills pi * 0.46^2 of the square
        assert drawn == pytest.approx(np.pi * 0.46**2, abs=0.05)
