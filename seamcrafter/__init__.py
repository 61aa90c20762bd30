"""seamcrafter: artist-quality UV seams, automatically.

    import seamcrafter
    result = seamcrafter.predict(trimesh_mesh)   # or a file path, or (vertices, faces)
    result.seam_edges, result.uv, result.scores, result.unwrapped  # see seamcrafter.api

The library behind the ``seamcraft`` command. Each paper concept has one module:

- :mod:`seamcrafter.mesh`       -- load/write meshes with per-corner UVs (trimesh underneath)
- :mod:`seamcrafter.topology`   -- edges, UV seams, UV islands, cutting a mesh along seams
- :mod:`seamcrafter.seams`      -- the seams file format and projection of 3D segments onto a mesh
- :mod:`seamcrafter.prediction` -- seams for a mesh (the geometric generator, best-of-K)
- :mod:`seamcrafter.unwrap`     -- seams -> disk-like islands -> flattened, packed UV map
- :mod:`seamcrafter.metrics`    -- the seam evaluation system (distortion, islands, texel stretch)
- :mod:`seamcrafter.preview`    -- PNG pictures of UV layouts and checker renders
- :mod:`seamcrafter.api`        -- :func:`predict` for pipelines
"""

__version__ = "0.1.0"


def predict(mesh, faces=None, options=None, **overrides):
    """Seams and an unwrapped UV map for a trimesh.Trimesh, a mesh file, or vertices (n, 3)
    with faces (m, 3): :func:`seamcrafter.api.predict` (imported on first call, so ``import
    seamcrafter`` stays light)."""
    from .api import predict as _predict

    return _predict(mesh, faces, options, **overrides)
