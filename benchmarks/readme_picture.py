"""The README's picture: a mesh unwrapped by ``seamcraft predict`` beside xatlas, as an artist
checks a layout -- a checker texture through the UVs (seams in red) and the flat layout coloured
by distortion -- each row captioned with the evaluation system's scores.

    python benchmarks/readme_picture.py [examples/spot.obj] [--out docs/images/spot-vs-xatlas.png]
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _row(name, V, F, uv, panel: int):
    from PIL import Image, ImageDraw

    from seamcrafter.checker import DEFAULT_VIEWS, render_views
    from seamcrafter.metrics import evaluate
    from seamcrafter.preview import _font, render_uv_preview
    from seamcrafter.topology import uv_seam_edges

    ev = evaluate(V, F, uv)
    s = ev.scores
    layout = Image.open(io.BytesIO(render_uv_preview(uv, ev.face_distortion, resolution=panel)))
    layout = layout.crop((0, 0, panel, panel))  # the layout without its legend
    views = render_views(V, F, uv, uv_seam_edges(F, uv), size=panel, views=DEFAULT_VIEWS)
    caption_h = panel // 10
    row = Image.new("RGB", (panel * (1 + len(views)), panel + caption_h), (24, 24, 28))
    for k, v in enumerate(views):
        row.paste(Image.fromarray(v), (k * panel, 0))
    row.paste(layout, (len(views) * panel, 0))
    text = (f"{name}: {s.islands} islands, distortion {s.distortion:.3f}, "
            f"{s.texel_off_2x:.1%} of the surface off 2x in texel density, symmetric Dirichlet {s.symmetric_dirichlet:.3f}")
    ImageDraw.Draw(row).text((12, panel + caption_h // 4), text, fill=(230, 230, 230), font=_font(max(12, caption_h // 2)))
    return row, s


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mesh", nargs="?", default=str(ROOT / "examples" / "spot.obj"))
    ap.add_argument("--out", default=str(ROOT / "docs" / "images" / "spot-vs-xatlas.png"))
    ap.add_argument("--panel", type=int, default=480)
    args = ap.parse_args()

    from PIL import Image

    import seamcrafter
    from seamcrafter.bench import MethodContext, _xatlas
    from seamcrafter.mesh import load_mesh

    mesh = load_mesh(args.mesh)
    ours = seamcrafter.predict(mesh)
    xa_uv, _ = _xatlas(mesh, MethodContext())
    rows = [_row("seamcraft predict", mesh.V, mesh.F, ours.uv, args.panel),
            _row("xatlas", mesh.V, mesh.F, xa_uv, args.panel)]
    pic = Image.new("RGB", (rows[0][0].width, sum(r.height for r, _ in rows)), (24, 24, 28))
    y = 0
    for r, _ in rows:
        pic.paste(r, (0, y))
        y += r.height
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    pic.save(args.out, optimize=True)
    for name, (_, s) in zip(("seamcraft predict", "xatlas"), rows):
        print(f"{name}: islands {s.islands}, distortion {s.distortion:.4f}, off 2x {s.texel_off_2x:.4f}, "
              f"worst island area distortion {s.area_distortion_worst:.3f}, symmetric Dirichlet {s.symmetric_dirichlet:.4f}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
