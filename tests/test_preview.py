"""The UV preview: island outlines and per-face colours."""

import io

import numpy as np
from PIL import Image

from seamcrafter.preview import _uv_boundary_segments, colormap, render_uv_preview


def _segment_set(seg):
    return {tuple(sorted(tuple(p) for p in s)) for s in np.asarray(seg).tolist()}


def test_a_square_of_two_triangles_is_outlined_by_its_four_sides():
    # the diagonal is shared (the same UVs on both faces), so it is not an outline; -0.0 and
    # 0.0 are the same point
    uv = np.array([[[0.0, 0.0], [1, 0], [1, 1]], [[-0.0, 0.0], [1, 1], [0, 1]]])
    assert _segment_set(_uv_boundary_segments(uv)) == {
        ((0.0, 0.0), (1.0, 0.0)), ((1.0, 0.0), (1.0, 1.0)), ((0.0, 1.0), (1.0, 1.0)), ((0.0, 0.0), (0.0, 1.0))}


def test_an_edge_cut_into_two_islands_is_outlined_on_both_sides():
    # the same 3D edge, laid out twice (a seam): each copy is used by one face only
    uv = np.array([[[0.0, 0.0], [1, 0], [1, 1]], [[2.0, 0.0], [3, 1], [2, 1]]])
    assert len(_uv_boundary_segments(uv)) == 6


def test_faces_without_uvs_are_left_out_of_the_outlines():
    uv = np.array([[[0.0, 0.0], [1, 0], [1, 1]], [[np.nan, np.nan]] * 3])
    assert len(_uv_boundary_segments(uv)) == 3
    assert _uv_boundary_segments(np.full((2, 3, 2), np.nan)).shape == (0, 2, 2)


def test_each_face_is_painted_in_its_own_distortion_colour():
    # two triangles far apart: a pixel inside each has that face's colour
    uv = np.array([[[0.0, 0.0], [1, 0], [0, 1]], [[2.0, 2.0], [3, 2], [2, 3]]])
    png = render_uv_preview(uv, np.array([0.0, 1.0]), resolution=256)
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    frame = 3.0 * 1.04  # the layout's side with its 2% margin on each side
    for (u, v), value in (((0.25, 0.25), 0.0), ((2.25, 2.25), 1.0)):
        col = int((u + 0.06) / frame * 256)
        row = 255 - int((v + 0.06) / frame * 256)
        assert tuple(img[row, col]) == tuple(colormap(np.array([value]))[0])


def test_a_long_caption_stays_inside_the_image():
    # a long file name used to run off the right edge: it is shrunk, then shortened in its middle
    uv = np.array([[[0.0, 0.0], [1, 0], [0, 1]]])
    caption = "a_very_long_mesh_file_name_from_some_asset_library_" * 4 + ".obj: 105 islands, distortion 0.100"
    for resolution in (256, 1024):
        img = np.asarray(Image.open(io.BytesIO(render_uv_preview(uv, np.array([0.0]), resolution=resolution,
                                                                  caption=caption))).convert("RGB"))
        legend = img[resolution:]
        background = legend[0, -1]
        assert (legend[:, -6:] == background).all()  # nothing drawn in the last few columns
        second_line = legend[legend.shape[0] // 2:, resolution // 3 + 24:]
        assert (second_line != background).any()  # ... and the caption is there
