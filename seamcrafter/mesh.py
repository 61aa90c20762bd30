"""Meshes with per-corner UVs: one in-memory form, loaded from and written to common formats.

The form every stage uses (:class:`Mesh`):

- ``V``  (n, 3) float64 -- positions, welded by value (one vertex per distinct 3D position);
- ``F``  (m, 3) int64   -- triangles indexing ``V``;
- ``uv`` (m, 3, 2) float64 or None -- the UV of each face corner, NaN where a face has none.

Keeping UVs per corner (not per vertex) is what makes seams exact: a seam is an edge whose two
faces disagree about the UV of one of its endpoints (see :mod:`seamcrafter.topology`).

Loading goes through trimesh with ``process=False`` (its ``maintain_order`` mode drops OBJ UV
seams); scene graphs are flattened with their node transforms; polygons arrive triangulated.
Before trimesh sees a text file, bytes that aren't UTF-8 are let through where they can only be
names or comments (see :func:`_lenient_text`), and an OBJ's face indices are checked and made
absolute (see :func:`_obj_checked_text`).
"""

from __future__ import annotations

import hashlib
import io
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import MeshError
from .io_util import atomic_write_bytes

MESH_EXTENSIONS = (".obj", ".glb", ".gltf", ".ply", ".off", ".stl")


@dataclass
class Mesh:
    V: np.ndarray
    F: np.ndarray
    uv: np.ndarray | None = None
    source: str | None = None
    # faces dropped at load because two of their corners welded to the same vertex
    dropped_faces: int = 0
    notes: list[str] = field(default_factory=list)  # what else loading changed, for the user

    @property
    def n_vertices(self) -> int:
        return int(len(self.V))

    @property
    def n_faces(self) -> int:
        return int(len(self.F))

    def has_uv(self) -> bool:
        return self.uv is not None and bool(np.isfinite(self.uv).any())

    def fingerprint(self) -> str:
        """A short hash of the welded mesh (float32 positions + faces).

        Seams files record it, so a seams file can't silently be applied to another mesh.
        float32 so that the same mesh written to GLB (float32) and read back still matches.
        """
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self.V, dtype="<f4").tobytes())
        h.update(np.ascontiguousarray(self.F, dtype="<i8").tobytes())
        return h.hexdigest()[:16]


# ----------------------------------------------------------------------------------------------
# loading
# ----------------------------------------------------------------------------------------------


def close_vertices(positions: np.ndarray, distance: float) -> np.ndarray:
    """(k,) for each position, the first position (lowest index) of its cluster: positions
    closer than ``distance`` to each other, joined transitively. positions (k, 3)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    k = len(positions)
    pairs = cKDTree(positions).query_pairs(distance, output_type="ndarray") if distance > 0 and k else np.zeros((0, 2), int)
    if len(pairs) == 0:
        return np.arange(k)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(k, k))
    _, label = connected_components(g, directed=False)
    first = np.full(label.max() + 1, k, dtype=np.int64)
    np.minimum.at(first, label, np.arange(k))
    return first[label]


def weld(positions: np.ndarray, faces: np.ndarray, distance: float = 0.0):
    """Weld vertices with identical positions -- and, with ``distance`` > 0, vertices closer
    than that to each other (clusters joined transitively), each at its first vertex's place.

    positions (k, 3), faces (m, 3) indexing positions.
    Returns V (n, 3) in order of first occurrence and F (m, 3) indexing V.
    """
    positions = np.asarray(positions, dtype=np.float64)
    if len(positions) == 0:
        return positions.reshape(0, 3), np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if distance > 0:
        positions = positions[close_vertices(positions, distance)]
    # +0.0 turns -0.0 into 0.0 so the two weld together
    uniq, first, inverse = np.unique(positions + 0.0, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)  # keep the file's vertex order
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    V = uniq[order]
    F = rank[inverse.reshape(-1)][np.asarray(faces, dtype=np.int64)]
    return V, F.astype(np.int64)


def _flatten_trimesh_object(obj, path):
    """trimesh Trimesh or Scene -> list of (positions, faces, per-vertex uv or None)."""
    import trimesh

    parts = []
    if isinstance(obj, trimesh.Scene):
        for node in obj.graph.nodes_geometry:
            transform, geom_name = obj.graph[node]
            geom = obj.geometry.get(geom_name)
            if not isinstance(geom, trimesh.Trimesh):
                continue
            pos = np.asarray(geom.vertices, dtype=np.float64)
            pos = pos @ transform[:3, :3].T + transform[:3, 3]
            parts.append((pos, np.asarray(geom.faces), _vertex_uv(geom), np.linalg.det(transform[:3, :3]) < 0))
    elif isinstance(obj, trimesh.Trimesh):
        parts.append((np.asarray(obj.vertices, dtype=np.float64), np.asarray(obj.faces), _vertex_uv(obj), False))
    return parts


def _vertex_uv(geom):
    uv = getattr(geom.visual, "uv", None)
    if uv is None:
        return None
    uv = np.asarray(uv, dtype=np.float64)
    if uv.ndim != 2 or uv.shape[1] < 2 or len(uv) != len(geom.vertices):
        return None
    return uv[:, :2]


# ----------------------------------------------------------------------------------------------
# text formats: names and comments in any encoding, geometry in ASCII
# ----------------------------------------------------------------------------------------------

# a byte that isn't UTF-8, as "surrogateescape" decoding keeps it
_UNDECODABLE = re.compile(r"[\udc80-\udcff]")
# control characters no text file has (tab, line and page breaks and DOS's end-of-file ^Z aside):
# a file that isn't UTF-8 and has them is binary, whatever its '#'s seem to say
_BINARY_CONTROL = re.compile(r"[\x00-\x08\x0e-\x19\x1b-\x1f\x7f]")

# OBJ statements whose arguments are names (of files, materials, objects, groups), not numbers
_OBJ_NAME_STATEMENTS = frozenset({"mtllib", "usemtl", "o", "g", "maplib", "usemap", "shadow_obj", "trace_obj"})


# where _lenient_text lets a byte that isn't UTF-8 stand: a name (kept as the file's byte) or a
# comment (made "?": trimesh parses a comment after numbers on a line as more numbers, and
# can't encode the byte back to do it)
_NAME, _COMMENT = "name", "comment"


def _obj_name_or_comment(line: str, col: int):
    if "#" in line[:col]:
        return _COMMENT
    return _NAME if line.split(None, 1)[0] in _OBJ_NAME_STATEMENTS else None


def _off_comment(line: str, col: int):
    return _COMMENT if "#" in line[:col] else None


def _stl_name(line: str, col: int):
    return _NAME if line.split(None, 1)[0].lower() in ("solid", "endsolid") else None


def _ply_comment(line: str, col: int):
    return _NAME if line.split(None, 1)[0] in ("comment", "obj_info") else None


def _lenient_text(data: bytes, path, fmt: str, where) -> str:
    """``data`` decoded as UTF-8, except that bytes that aren't UTF-8 may stand in lines that
    carry names, and in comments: ``where(line, column)`` of the line's first such byte says
    which it is (_NAME, _COMMENT), or None where such a byte can't be. A file that is UTF-8
    comes back as it is, as trimesh would have read it.

    A file written on a Latin-1 or cp1252 system has such bytes in its comments and names, and
    they are no part of the geometry. They are decoded with "surrogateescape", not replaced and
    not guessed at (latin-1): a name keeps the file's own bytes, so an ``mtllib`` name still
    opens the file of that name on disk (Python opens such a str with the very same bytes), and
    two names that differ still differ (errors="replace" would make both "\ufffd"). In comments,
    which nothing reads, they become "?". Anywhere else -- or with control characters that no
    text has -- the file isn't text in an encoding we can read: MeshError.
    """
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        pass
    text = data.decode("utf-8", "surrogateescape")
    unreadable = MeshError(path, f"not a readable {fmt} mesh (binary data or unknown text encoding)")
    if _BINARY_CONTROL.search(text):
        raise unreadable
    pieces, done = [], 0  # text[:done] is checked, as pieces
    m = _UNDECODABLE.search(text)
    while m is not None:
        start = text.rfind("\n", 0, m.start()) + 1
        end = text.find("\n", m.start())
        end = len(text) if end < 0 else end
        kind = where(text[start:end], m.start() - start)
        if kind is None:
            raise unreadable
        if kind == _COMMENT:
            pieces += [text[done:start], _UNDECODABLE.sub("?", text[start:end])]
            done = end
        m = _UNDECODABLE.search(text, end)  # this line is done: on to the next
    return "".join(pieces) + text[done:] if pieces else text


def _ascii_safe(text: str) -> bytes:
    """Text from _lenient_text as UTF-8 bytes for trimesh's byte-reading loaders, each byte that
    wasn't UTF-8 (only in names and comments, which we don't use) now "?": one byte for one, so
    the length a binary STL is recognised by stays the same."""
    return _UNDECODABLE.sub("?", text).encode("utf-8")


def _stl_is_binary(p: Path) -> bool:
    # trimesh's test: the face count in the 84-byte header matches the file's size
    size = p.stat().st_size
    with open(p, "rb") as fh:
        head = fh.read(84)
    return len(head) == 84 and size == 84 + 50 * int(np.frombuffer(head[80:84], "<u4")[0])


def _ply_header_fixed(p: Path):
    """A PLY file's bytes with non-UTF-8 bytes in its header's comment/obj_info lines made "?"
    (trimesh decodes each header line as strict UTF-8), or None when there are none."""
    with open(p, "rb") as fh:
        header = [fh.readline(1024)]
        if not header[0].startswith(b"ply"):
            return None  # not a PLY file: trimesh says so
        while len(header) < 10000 and header[-1] and header[-1].strip() != b"end_header":
            header.append(fh.readline(65536))
        head = b"".join(header)
        try:
            head.decode("utf-8")
            return None
        except UnicodeDecodeError:
            pass
        text = head.decode("utf-8", "surrogateescape")
        for line in text.splitlines():
            if _UNDECODABLE.search(line) and _ply_comment(line, 0) is None:
                return None  # a non-name header line: trimesh says what is wrong with it
        return _ascii_safe(text) + fh.read()


def _trimesh_input(p: Path, ext: str):
    """What to hand trimesh.load for the file p, and the OBJ text (None for other formats).

    That is the path where trimesh can read the file as it is; else a file object with the
    contents made readable: bytes that aren't UTF-8 let through in names and comments (see
    _lenient_text; trimesh's own fallback for them needs an encoding detector that isn't
    installed, and PLY headers it decodes strictly). An OBJ always goes as its text, its face
    indices checked (see _obj_checked_text). Raises MeshError."""
    if ext == ".obj":
        text = _obj_checked_text(_lenient_text(p.read_bytes(), p, "OBJ", _obj_name_or_comment), p)
        try:  # bytes where they can be: StringIO copies a str into 4 bytes a character
            return io.BytesIO(text.encode("utf-8")), text
        except UnicodeEncodeError:  # a name kept a byte that isn't UTF-8 (see _lenient_text)
            return io.StringIO(text), text
    if ext == ".off":
        data = p.read_bytes()
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:
            return io.StringIO(_lenient_text(data, p, "OFF", _off_comment)), None
    elif ext == ".stl" and not _stl_is_binary(p):  # a binary STL's header trimesh reads leniently
        data = p.read_bytes()
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:
            return io.BytesIO(_ascii_safe(_lenient_text(data, p, "STL", _stl_name))), None
    elif ext == ".ply":
        fixed = _ply_header_fixed(p)
        if fixed is not None:
            return io.BytesIO(fixed), None
    return str(p), None


# ----------------------------------------------------------------------------------------------
# OBJ face indices
# ----------------------------------------------------------------------------------------------

_OBJ_KINDS = ("v", "vt", "vn")  # the three indices of a face corner v/vt/vn, in that order
_OBJ_FACE_CHARS = b"0123456789/ \t\nf"  # all the face lines of the usual file have


def _obj_has_vt(text: str) -> bool:
    return text.startswith("vt ") or "\nvt " in text


def _obj_lines(raw: bytes):
    """The counts of v, vt and vn records ({kind: count}) in OBJ text ``raw`` (UTF-8), counted
    as trimesh counts them (lines that start with "v ", "vt ", "vn "), and its face lines
    ("f ...") as one uint8 array, newlines between them, with their number (0 and None when
    there are none). numpy over all lines at once: a Python loop over a 300k-face file's lines
    costs a second, as much as trimesh's whole load."""
    b = np.frombuffer(raw, dtype=np.uint8)
    n = len(b)
    if n == 0:
        return dict.fromkeys(_OBJ_KINDS, 0), None, 0
    nl = np.flatnonzero(b == ord("\n"))
    starts = np.concatenate(([0], nl + 1))
    length = np.concatenate((nl, [n])) - starts
    c0, c1, c2 = (b[np.minimum(starts + k, n - 1)] for k in range(3))
    v = (c0 == ord("v")) & (length >= 2)
    counts = {"v": int((v & (c1 == ord(" "))).sum()),
              "vt": int((v & (c1 == ord("t")) & (c2 == ord(" ")) & (length >= 3)).sum()),
              "vn": int((v & (c1 == ord("n")) & (c2 == ord(" ")) & (length >= 3)).sum())}
    f = np.flatnonzero((c0 == ord("f")) & (c1 == ord(" ")) & (length >= 2))
    if not len(f):
        return counts, None, 0
    if f[-1] - f[0] + 1 == len(f):  # one block of faces, as exporters write them
        faces = b[starts[f[0]]:starts[f[-1]] + length[f[-1]]]
    else:
        is_face = np.zeros(len(starts), dtype=bool)
        is_face[f] = True
        faces = b[np.repeat(is_face, np.diff(np.append(starts, n)))]
    return counts, faces, len(f)


def _obj_faces_plainly_ok(faces: np.ndarray, n_faces: int, counts: dict) -> bool:
    """True when every face index is a positive one in range: the usual file, checked with
    numpy over all faces at once. ``faces``, ``n_faces``: from _obj_lines. False leaves the
    decision to _obj_resolve_faces: negative, zero or out-of-range indices, comments on face
    lines, anything odd."""
    raw = faces.tobytes()
    if raw.translate(None, _OBJ_FACE_CHARS) or raw.count(b"f") != n_faces:
        return False  # something besides digits, slashes and blanks, or an "f" not opening a line
    b = faces
    digit = (b >= ord("0")) & (b <= ord("9"))
    slash = b == ord("/")
    sp = np.flatnonzero(slash)  # never 0: the lines open with "f"
    if len(sp) and (sp[-1] + 1 == len(b) or not (digit[sp - 1] | slash[sp - 1]).all()
                    or not (digit[sp + 1] | slash[sp + 1]).all() or (slash[sp - 1] & slash[sp + 1]).any()):
        return False  # a slash not between numbers (v/vt) or in a pair between them (v//vn)
    st = np.flatnonzero(digit[1:] & ~digit[:-1]) + 1  # where each number starts
    if (b[st] == ord("0")).any():
        return False  # a 0, or a number written with a leading 0
    one = slash[st - 1]
    two = one & slash[st - 2]
    # which index of its corner a number is: 0 (v) after a blank, 2 (vn) after "//", and after a
    # single "/" one more than the number before it
    k = np.arange(len(st))
    anchor = np.maximum.accumulate(np.where(one & ~two, 0, k))
    depth = np.where(two[anchor], 2, 0) + (k - anchor)
    if (depth > 2).any():
        return False
    ends = np.flatnonzero(digit[:-1] & ~digit[1:]) + 1
    if digit[-1]:
        ends = np.append(ends, len(b))
    digits = ends - st
    # in range: fewer digits than the count has, or as many and a value no greater
    for d, kind in enumerate(_OBJ_KINDS):
        mine = depth == d
        if not mine.any():
            continue
        width = len(str(counts[kind])) if counts[kind] else 0
        if (digits[mine] > width).any():
            return False
        tie = st[mine][digits[mine] == width]
        value = np.zeros(len(tie), dtype=np.int64)
        for j in range(width):
            value = value * 10 + (b[tie + j] - ord("0"))
        if (value > counts[kind]).any():
            return False
    return True


def _lines(count: int, kind: str) -> str:
    return f"{count or 'no'} '{kind}' line{'' if count == 1 else 's'}"


def _obj_resolve_faces(text: str, path, counts: dict) -> str:
    """Every face index checked line by line: MeshError naming the line for an index 0, one past
    the file's count (positive) or reaching before its first record (negative), or a malformed
    corner. Negative (relative) indices are made absolute, since trimesh counts them back from
    the end of the file, not from the face's line; comments on face lines are dropped. Returns
    text, rewritten where that was needed."""
    seen = dict.fromkeys(_OBJ_KINDS, 0)
    lines = text.split("\n")
    changed = False
    for n, line in enumerate(lines, 1):
        if line.startswith("v "):
            seen["v"] += 1
        elif line.startswith("vt "):
            seen["vt"] += 1
        elif line.startswith("vn "):
            seen["vn"] += 1
        elif line.startswith("f "):
            corners, relative = [], False
            for token in line[2:].split("#", 1)[0].split():
                parts = token.split("/")
                if len(parts) > 3 or not parts[0]:
                    raise MeshError(path, f"malformed face corner '{token[:20]}' on line {n}")
                out = []
                for kind, part in zip(_OBJ_KINDS, parts):
                    if not part:  # v//vn: no vt
                        out.append("")
                        continue
                    try:
                        i = int(part)
                    except ValueError:
                        raise MeshError(path, f"malformed face corner '{token[:20]}' on line {n}") from None
                    if i == 0:
                        raise MeshError(path, f"{kind} index 0 out of range on line {n} (OBJ indices start at 1)")
                    if i > counts[kind]:
                        raise MeshError(path, f"{kind} index {i} out of range on line {n} "
                                              f"(the file has {_lines(counts[kind], kind)})")
                    if i < 0:
                        if -i > seen[kind]:
                            raise MeshError(path, f"{kind} index {i} out of range on line {n} "
                                                  f"({_lines(seen[kind], kind)} before it)")
                        i, relative = seen[kind] + i + 1, True
                    out.append(str(i))
                corners.append("/".join(out))
            if relative or "#" in line:  # trimesh reads a comment on a face line as corners
                lines[n - 1] = "f " + " ".join(corners)
                changed = True
    return "\n".join(lines) if changed else text


def _obj_checked_text(text: str, path) -> str:
    """OBJ text whose face indices all name records that exist, negative ones made absolute;
    MeshError otherwise. Line ends and continuation lines are joined as trimesh joins them, so
    that line counts and numbers here are trimesh's."""
    if text.startswith("\ufeff"):  # a UTF-8 byte order mark (Windows tools): else line 1 is no "v "
        text = text[1:]
    if "\r" in text or "\\" in text:  # (one-character searches: fast)
        text = text.replace("\r\n", "\n").replace("\\\n", "")
    counts, faces, n_faces = _obj_lines(text.encode("utf-8", "surrogateescape"))
    if faces is None or _obj_faces_plainly_ok(faces, n_faces, counts):
        return text
    return _obj_resolve_faces(text, path, counts)


def load_mesh(path, weld_distance: float = 0.0) -> Mesh:
    """Load a mesh file (OBJ, GLB/glTF, PLY, OFF, STL) into the welded per-corner-UV form.

    Vertices at the same position are one vertex. ``weld_distance`` > 0 welds vertices closer
    than that share of the bounding box's diagonal too (a polygon soup whose copies of a vertex
    differ by round-off; ``Mesh.notes`` then says how many moved).
    Raises :class:`MeshError` naming the file and the problem.
    """
    import trimesh

    p = Path(path)
    if not p.exists():
        raise MeshError(path, "no such file")
    if p.is_dir():
        raise MeshError(path, "is a folder, not a mesh file")
    ext = p.suffix.lower()
    if ext not in MESH_EXTENSIONS:
        raise MeshError(path, f"unsupported mesh format '{ext or p.name}' (supported: {', '.join(MESH_EXTENSIONS)})")
    if p.stat().st_size == 0:
        raise MeshError(path, "empty file")
    try:
        source, obj_text_checked = _trimesh_input(p, ext)
    except OSError as exc:  # unreadable (permissions, I/O): said as when trimesh opened the file
        raise MeshError(path, f"not a readable {ext[1:].upper()} mesh ({_short(exc)})") from None
    try:
        if isinstance(source, str):
            obj = trimesh.load(source, process=False)
        else:
            obj = trimesh.load(source, file_type=ext[1:], resolver=trimesh.resolvers.FilePathResolver(str(p)),
                               process=False)
    except ImportError:  # trimesh reaches for an optional text-encoding detector on binary junk
        raise MeshError(path, f"not a readable {ext[1:].upper()} mesh (binary data or unknown text encoding)") from None
    except Exception as exc:  # trimesh raises many types on garbage input
        raise MeshError(path, f"not a readable {ext[1:].upper()} mesh ({_short(exc)})") from None
    parts = _flatten_trimesh_object(obj, p)
    parts = [x for x in parts if len(x[1])]
    if not parts:
        raise MeshError(path, "no faces (not a triangle mesh, or an empty one)")

    if ext == ".obj" and all(uv is None for _, _, uv, _ in parts) and _obj_has_vt(obj_text_checked):
        # trimesh can drop `vt` (an .mtl naming missing images, UVs on only some faces)
        parts = _load_obj_plain(obj_text_checked) or parts

    positions, faces, corner_uv = [], [], []
    offset = 0
    any_uv = any(uv is not None for _, _, uv, _ in parts)
    for pos, fc, uv, mirrored in parts:
        fc = np.asarray(fc, dtype=np.int64)
        if mirrored:  # a mirroring node transform turns faces inside out; keep them outward
            fc = fc[:, ::-1]
        positions.append(pos)
        faces.append(fc + offset)
        if any_uv:
            corner_uv.append(uv[fc] if uv is not None else np.full((len(fc), 3, 2), np.nan))
        offset += len(pos)
    positions = np.concatenate(positions)
    faces = np.concatenate(faces)
    if not np.isfinite(positions).all():
        raise MeshError(path, "NaN or infinite vertex coordinates")
    if faces.min() < 0 or faces.max() >= len(positions):
        raise MeshError(path, "faces index vertices that don't exist")
    notes = []
    V, F = weld(positions, faces)
    if weld_distance > 0:  # the welded-by-value mesh, welded again within the distance
        n_exact = len(V)
        V, F = weld(V, F, float(weld_distance) * float(np.linalg.norm(V.max(axis=0) - V.min(axis=0))))
        if len(V) < n_exact:
            notes.append(f"welded {n_exact - len(V)} vertices into others closer than {weld_distance:g} of the diagonal")
    uv = np.concatenate(corner_uv) if any_uv else None
    if uv is not None:
        bad = ~np.isfinite(uv).all(axis=(1, 2))
        uv[bad] = np.nan  # a face has a UV on all three corners or on none
    # a triangle whose corners weld together has no edges of its own: drop it
    keep = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])
    dropped = int((~keep).sum())
    if dropped:
        F = F[keep]
        uv = None if uv is None else uv[keep]
    if len(F) == 0:
        raise MeshError(path, "no faces left after welding (every face is collapsed)")
    return Mesh(V=V, F=F, uv=uv, source=str(p), dropped_faces=dropped, notes=notes)


def _load_obj_plain(text: str):
    """Fallback OBJ reader for files whose ``vt`` trimesh drops (e.g. an .mtl naming missing
    images, or UVs on only some faces): v, vt and f lines, polygons fan-triangulated, faces
    without a complete set of vt get NaN UVs. ``text`` is _obj_checked_text's (indices in range).
    Returns parts in _flatten_trimesh_object's form."""
    pos, tex, corners_v, corners_t = [], [], [], []
    for line in text.split("\n"):
        if line.startswith("v "):
            pos.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("vt "):
            tex.append([float(x) for x in (line.split()[1:3] + ["0"])[:2]])
        elif line.startswith("f "):
            refs = [r.split("/") for r in line.split()[1:]]
            vi = [int(r[0]) for r in refs]
            ti = [int(r[1]) if len(r) > 1 and r[1] else 0 for r in refs]
            vi = [v - 1 if v > 0 else len(pos) + v for v in vi]
            ti = [t - 1 if t > 0 else (len(tex) + t if t < 0 else -1) for t in ti]
            for k in range(1, len(vi) - 1):
                corners_v.append([vi[0], vi[k], vi[k + 1]])
                corners_t.append([ti[0], ti[k], ti[k + 1]])
    if not corners_v or not pos:
        return None
    P = np.asarray(pos, dtype=np.float64)
    Fv = np.asarray(corners_v, dtype=np.int64)
    Ft = np.asarray(corners_t, dtype=np.int64)
    if Fv.min() < 0 or Fv.max() >= len(P):
        return None
    T = np.asarray(tex, dtype=np.float64).reshape(-1, 2)
    ok = (Ft >= 0).all(axis=1) & (Ft < len(T)).all(axis=1)
    uv = np.full((len(Fv), 3, 2), np.nan)
    uv[ok] = T[Ft[ok]]
    # one "vertex" per corner so per-vertex UV is per-corner UV; welding restores topology
    return [(P[Fv].reshape(-1, 3), np.arange(3 * len(Fv)).reshape(-1, 3), uv.reshape(-1, 2), False)]


def _short(exc: Exception) -> str:
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return msg[:120]


# ----------------------------------------------------------------------------------------------
# writing
# ----------------------------------------------------------------------------------------------


def corner_wedges(F: np.ndarray, uv: np.ndarray | None):
    """Group face corners into wedges: distinct (vertex, UV) pairs.

    Returns wedge_of_corner (m, 3) int64, wedge_vertex (w,) vertex of each wedge, wedge_uv (w, 2)
    (NaN for faces without UV). Corners of one vertex with equal UV values share a wedge.
    """
    m = len(F)
    if uv is None:
        uv = np.full((m, 3, 2), np.nan)
    key = np.empty((m * 3, 3), dtype=np.int64)
    key[:, 0] = F.reshape(-1)
    flat_uv = np.ascontiguousarray(uv.reshape(-1, 2) + 0.0)
    key[:, 1:] = flat_uv.view(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    wedge_of_corner = rank[inverse.reshape(-1)].reshape(m, 3)
    firsts = first[order]
    return wedge_of_corner, F.reshape(-1)[firsts], flat_uv[firsts]


def _fmt_lines(fmt: str, rows: np.ndarray) -> list[str]:
    """One line per row, ``fmt % row`` (rows (k, ...) of ints): one format of all the rows at
    once, split, twice as fast as a format per row."""
    if len(rows) == 0:
        return []
    return ("\n".join([fmt] * len(rows)) % tuple(rows.reshape(-1).tolist())).split("\n")


def _fmt_rows(prefix: str, rows: np.ndarray) -> str:
    # %r is Python's shortest round-trip repr: written positions read back bit-identical
    fmt = prefix + " " + " ".join(["%r"] * rows.shape[1])
    return "\n".join(fmt % tuple(r) for r in rows.tolist())


def obj_text(mesh: Mesh, header: str | None = None) -> str:
    """The mesh as OBJ text: ``v``, one ``vt`` per distinct (vertex, UV) corner, ``f v/vt``."""
    lines = []
    if header:
        lines.extend("# " + h for h in header.splitlines())
    if len(mesh.V):
        lines.append(_fmt_rows("v", mesh.V))
    F1 = mesh.F + 1
    if mesh.uv is not None and np.isfinite(mesh.uv).any():
        wedge_of_corner, _, wedge_uv = corner_wedges(mesh.F, mesh.uv)
        has = np.isfinite(wedge_uv).all(axis=1)
        vt_index = np.cumsum(has) * has  # 1-based, 0 where the wedge has no UV
        lines.append(_fmt_rows("vt", wedge_uv[has]))
        T = vt_index[wedge_of_corner]
        face_has = (T > 0).all(axis=1)
        out = np.empty(len(F1), dtype=object)
        out[face_has] = _fmt_lines("f %d/%d %d/%d %d/%d", np.stack([F1, T], axis=2)[face_has])
        out[~face_has] = _fmt_lines("f %d %d %d", F1[~face_has])
        lines.append("\n".join(out.tolist()))
    else:
        lines.append(_fmt_rows("f", F1))
    return "\n".join(lines) + "\n"


def glb_bytes(mesh: Mesh) -> bytes:
    """The mesh as binary glTF with TEXCOORD_0: one glTF vertex per (vertex, UV) corner."""
    import trimesh
    from trimesh.visual import TextureVisuals

    wedge_of_corner, wedge_vertex, wedge_uv = corner_wedges(mesh.F, mesh.uv)
    # order glTF vertices by mesh vertex, so welding them on load gives back the same vertex
    # order (and so the same fingerprint) as the mesh written
    perm = np.argsort(wedge_vertex, kind="stable")
    rank = np.empty_like(perm)
    rank[perm] = np.arange(len(perm))
    wedge_of_corner, wedge_vertex, wedge_uv = rank[wedge_of_corner], wedge_vertex[perm], wedge_uv[perm]
    positions = mesh.V[wedge_vertex]
    kwargs = {}
    if mesh.uv is not None and np.isfinite(wedge_uv).all():
        kwargs["visual"] = TextureVisuals(uv=float32_safe_uv(wedge_of_corner, wedge_uv))
    tm = trimesh.Trimesh(vertices=positions, faces=wedge_of_corner, process=False, **kwargs)
    return tm.export(file_type="glb")


# nudges float32_safe_uv tries at most, each this many float32 steps (ulps) farther
GLB_UV_NUDGE_ROUNDS = 8
GLB_UV_NUDGE_ULPS = 4


def _glb_uv_stored(uv: np.ndarray) -> np.ndarray:
    """The float32 TEXCOORD_0 a GLB holds for uv (w, 2): glTF's v runs downwards, so (u, 1 - v)."""
    return np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1).astype(np.float32)


def _glb_uv_read(stored: np.ndarray) -> np.ndarray:
    """What a reader (trimesh) gets back from ``stored``: 1 - v again, in float32."""
    return np.stack([stored[:, 0], np.float32(1.0) - stored[:, 1]], axis=1).astype(np.float64)


def _uv_area_sign(uv: np.ndarray, F: np.ndarray) -> np.ndarray:
    a = uv[F[:, 1]] - uv[F[:, 0]]
    b = uv[F[:, 2]] - uv[F[:, 0]]
    return np.sign(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def float32_safe_uv(F: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """uv (w, 2) float64 of the triangles F (m, 3) nudged so that every triangle keeps its
    orientation once a GLB stores the UVs in float32 and a reader flips v back.

    A needle triangle's UV area can be ~1e-10 of its island's: float32 round-off (6e-8 at 1.0)
    moves its apex across its long edge, and the file then holds a flipped face that the float64
    layout didn't have. Such a face's apex (the corner opposite its longest UV edge) moves away
    from that edge, GLB_UV_NUDGE_ULPS float32 steps more each round, until both the stored and
    the read-back triangles have the float64 sign. Zero-area triangles are left as they are.
    Returns a copy; the moves are a few 1e-7 of the UV range, only at needle triangles."""
    uv = np.array(uv, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    want = _uv_area_sign(uv, F)
    ulp = float(np.spacing(np.float32(max(1.0, float(np.abs(uv).max()) if len(uv) else 1.0))))
    for k in range(1, GLB_UV_NUDGE_ROUNDS + 1):
        stored = _glb_uv_stored(uv)
        # storing mirrors v: a triangle's stored sign is the opposite of its sign
        bad = (want != 0) & ((_uv_area_sign(_glb_uv_read(stored), F) != want)
                             | (_uv_area_sign(stored.astype(np.float64), F) != -want))
        if not bad.any():
            break
        Fb = F[bad]
        P = uv[Fb]  # (b, 3, 2)
        edge_len = np.stack([np.linalg.norm(P[:, (i + 2) % 3] - P[:, (i + 1) % 3], axis=1) for i in range(3)], axis=1)
        apex = np.argmax(edge_len, axis=1)  # the corner opposite the longest edge
        rows = np.arange(len(Fb))
        p, q, r = P[rows, apex], P[rows, (apex + 1) % 3], P[rows, (apex + 2) % 3]
        d = r - q
        normal = np.stack([-d[:, 1], d[:, 0]], axis=1)  # left of q -> r: where a positive apex lies
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
        step = (want[bad] * k * GLB_UV_NUDGE_ULPS * ulp)[:, None] * normal
        # p sits near the line q-r: moving it along the normal sets the sign, whatever side it is on
        target = q + ((p - q) * d).sum(axis=1, keepdims=True) / np.maximum((d * d).sum(axis=1, keepdims=True), 1e-300) * d
        uv[Fb[rows, apex]] = target + step
    return uv


def mesh_bytes(mesh: Mesh, path, header: str | None = None) -> bytes:
    """The file contents for writing ``mesh`` to ``path``: OBJ (with vt) or GLB, by extension."""
    ext = Path(path).suffix.lower()
    if ext == ".obj":
        return obj_text(mesh, header).encode("utf-8")
    if ext == ".glb":
        return glb_bytes(mesh)
    from .errors import OutputError

    raise OutputError(path, f"can't write '{ext or os.path.basename(str(path))}' meshes (use .obj or .glb)")


def write_mesh(mesh: Mesh, path, header: str | None = None) -> None:
    """Write OBJ (with vt) or GLB (TEXCOORD_0) atomically; the format follows the extension."""
    atomic_write_bytes(path, mesh_bytes(mesh, path, header))
