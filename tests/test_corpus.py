"""Island counts on the real corpus, checked against an independent OBJ reader.

The reference count below shares no code with seamcrafter: it reads ``v``/``vt``/``f`` lines
itself and union-finds faces across edges whose two UV corners agree on both faces.

Two details follow the library's documented definitions (mesh.py, topology.py) and matter on
real files:
- positions are welded by value ("one vertex per distinct 3D position"): the corpus README says
  its files are already welded, but e.g. bevy__cakebirthday.obj repeats 15 ``v`` lines;
- UV corners are compared by value, not by ``vt`` index: after welding, the two copies of a
  vertex carry different vt indices with equal UVs (in that file, counting by vt index gives
  450 islands where the value-based definition gives 448).
For every other corpus file the plain "vt indices agree" rule gives the same answer.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest

# shared/ sits beside the checkout (../shared/corpus); SEAMCRAFT_CORPUS overrides
CORPUS = Path(os.environ.get("SEAMCRAFT_CORPUS", Path(__file__).resolve().parents[2] / "shared" / "corpus"))
ALL_FILES = sorted(CORPUS.glob("*.obj")) if CORPUS.is_dir() else []

pytestmark = pytest.mark.skipif(not ALL_FILES, reason="corpus not available")


def reference_island_count(path: Path) -> int:
    position_id: dict = {}
    vertex = []  # file vertex index (0-based) -> welded id
    texcoord = []
    faces = []  # lists of (welded vertex, uv or None)
    with open(path) as fh:
        for line in fh:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                key = tuple(float(x) + 0.0 for x in parts[1:4])
                vertex.append(position_id.setdefault(key, len(position_id)))
            elif parts[0] == "vt":
                texcoord.append((float(parts[1]) + 0.0, float(parts[2]) + 0.0))
            elif parts[0] == "f":
                corners = []
                for c in parts[1:]:
                    fields = c.split("/")
                    vi = int(fields[0])
                    vi = vi - 1 if vi > 0 else len(vertex) + vi
                    t = None
                    if len(fields) > 1 and fields[1]:
                        ti = int(fields[1])
                        t = texcoord[ti - 1 if ti > 0 else len(texcoord) + ti]
                    corners.append((vertex[vi], t))
                faces.append(corners)

    parent = list(range(len(faces)))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    first_face_on = {}  # (lower vertex, higher vertex, uv at lower, uv at higher) -> a face
    counted = []
    for f, corners in enumerate(faces):
        if any(t is None for _, t in corners) or len({v for v, _ in corners}) < 3:
            continue  # no UV, or collapsed by welding: not part of any island
        counted.append(f)
        for k in range(len(corners)):
            (a, ta), (b, tb) = corners[k], corners[(k + 1) % len(corners)]
            if a > b:
                a, b, ta, tb = b, a, tb, ta
            g = first_face_on.setdefault((a, b, ta, tb), f)
            parent[find(f)] = find(g)
    return len({find(f) for f in counted})


def spread_sample(n=12):
    """n files evenly spread over the sorted corpus (small to ~37k faces), plus the file with
    duplicated vertices."""
    idx = np.linspace(0, len(ALL_FILES) - 1, n).round().astype(int)
    picked = [ALL_FILES[i] for i in sorted(set(idx.tolist()))]
    special = CORPUS / "bevy__cakebirthday.obj"
    if special.exists() and special not in picked:
        picked.append(special)
    return picked


def cli_islands(cli, paths):
    result = cli("score", "--json", *paths)
    assert "Traceback" not in result.output
    records = json.loads(result.stdout)
    assert result.exit_code == 0, [r for r in records if not r["ok"]]
    return {Path(r["mesh"]).name: r["islands"] for r in records}


def test_reference_counter_on_a_hand_made_obj(tmp_path):
    # two unit squares in one file, one UV island each, plus a stray face without vt
    text = ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\n"
            "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 5 0\nvt 6 0\nvt 6 1\nvt 5 1\n"
            "f 1/1 2/2 3/3\nf 1/1 3/3 4/4\nf 2/5 5/6 6/7\nf 2/5 6/7 3/8\nf 4 3 6\n")
    p = tmp_path / "two.obj"
    p.write_text(text)
    assert reference_island_count(p) == 2


def test_islands_of_a_corpus_sample_match_the_independent_count(cli):
    sample = spread_sample()
    assert len(sample) >= 12
    got = cli_islands(cli, sample)
    want = {p.name: reference_island_count(p) for p in sample}
    assert got == want


@pytest.mark.slow
def test_islands_of_the_whole_corpus_match_the_independent_count(cli):
    got = cli_islands(cli, [CORPUS])  # the folder: every mesh in it
    want = {p.name: reference_island_count(p) for p in ALL_FILES}
    assert got == want
