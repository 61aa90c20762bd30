"""seamcrafter: artist-quality UV seams, automatically.

The library behind the ``seamcraft`` command. Each paper concept has one module:

- :mod:`seamcrafter.mesh`      -- load/write meshes with per-corner UVs (trimesh underneath)
- :mod:`seamcrafter.topology`  -- edges, UV seams, UV islands, cutting a mesh along seams
- :mod:`seamcrafter.seams`     -- the seams file format and projection of 3D segments onto a mesh
- :mod:`seamcrafter.unwrap`    -- seams -> disk-like islands -> flattened, packed UV map
- :mod:`seamcrafter.metrics`   -- the seam evaluation system (distortion, islands, ...)
- :mod:`seamcrafter.preview`   -- PNG pictures of UV layouts coloured by distortion
"""

__version__ = "0.1.0"
