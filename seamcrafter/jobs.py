"""File-level jobs: what one subcommand does to one input, with files in and files out.

The CLI calls these and only formats their results; benchmarks and tests call them directly.
Every output is checked for writability before the work starts and written atomically.
"""

from __future__ import annotations

import errno
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from .errors import MeshError, SeamcraftError
from .io_util import atomic_write_all, ensure_writable, file_sha256, remove_stale_temps
from .mesh import MESH_EXTENSIONS, Mesh, load_mesh, mesh_bytes
from .metrics import evaluate
from .seams import SeamSet, read_seams, seam_edges_for_mesh, seams_text
from .topology import uv_seam_edges
from .unwrap import UnwrapOptions, unwrap


def meshes_in_folder(folder) -> list[Path]:
    """Mesh files under ``folder``, recursively, sorted. Raises MeshError if there are none."""
    p = Path(folder)
    found = sorted(q for q in p.rglob("*") if q.is_file() and q.suffix.lower() in MESH_EXTENSIONS)
    if not found:
        raise MeshError(p, f"folder holds no mesh files ({', '.join(MESH_EXTENSIONS)})")
    return found


def find_meshes(inputs) -> list[Path]:
    """Mesh files named by ``inputs``: files as given, folders searched recursively (sorted)."""
    out = []
    for item in inputs:
        p = Path(item)
        out.extend(meshes_in_folder(p) if p.is_dir() else [p])
    return out


def seams_of(mesh: Mesh, seams_path=None, from_uv: bool = False) -> np.ndarray:
    """Seam edges (k, 2) for a mesh: from a seams file, or the mesh's own UV seams."""
    if from_uv:
        if not mesh.has_uv():
            raise MeshError(mesh.source, "has no UVs, so it has no seams of its own to use")
        return uv_seam_edges(mesh.F, mesh.uv)
    return seam_edges_for_mesh(read_seams(seams_path), mesh, seams_path)


def unwrap_file(mesh_path, out_path, seams_path=None, from_uv=False, preview_path=None, seams_out=None,
                options: UnwrapOptions | None = None, weld: float = 0.0, merge: bool = False) -> dict:
    """Cut ``mesh_path`` along its seams, flatten, pack, and write ``out_path`` (.obj or .glb).
    ``weld``: load_mesh's weld_distance. ``merge``: then glue neighbouring islands back where
    the union lies flat, as predict's final merge does (:func:`seamcrafter.layout.unwrap_merged`):
    seams are only taken away, and ``seams_out`` gets the ones left.

    Returns a summary dict (islands, cuts made, seconds, scores of the result).
    """
    outs = [p for p in (out_path, preview_path, seams_out) if p is not None]
    for p in outs:
        refuse_overwriting_input(p, mesh_path)
        ensure_writable(p)
    remove_stale_temps(outs)  # a killed earlier run's (another live run's stay)
    if Path(out_path).suffix.lower() not in (".obj", ".glb"):
        from .errors import OutputError

        raise OutputError(out_path, "output must be .obj or .glb")
    t0 = time.perf_counter()
    mesh = load_mesh(mesh_path, weld_distance=weld)
    t_load = time.perf_counter() - t0
    edges = seams_of(mesh, seams_path, from_uv)
    given, merges = len(edges), 0
    if merge:
        from .layout import unwrap_merged
        from .prediction import PredictOptions

        popt = PredictOptions() if options is None else PredictOptions(unwrap=options)
        uv, rep, cut, merges, _ = unwrap_merged(mesh, edges, None, popt)
        edges, extra = cut, np.zeros((0, 2), dtype=np.int64)  # (the merged seams: given + extra cuts - glued)
    else:
        uv, rep, extra = unwrap(mesh.V, mesh.F, edges, options)
    out = Mesh(V=mesh.V, F=mesh.F, uv=uv, source=str(out_path))
    header = f"written by seamcraft unwrap from {Path(mesh_path).name}: {rep.islands} UV islands"
    ev = evaluate(mesh.V, mesh.F, uv)
    files = [(out_path, mesh_bytes(out, out_path, header=header))]
    if preview_path is not None:
        from .preview import render_uv_preview

        files.append((preview_path, render_uv_preview(uv, ev.face_distortion, caption=_caption(Path(mesh_path).name, ev.scores),
                                     V=mesh.V, F=mesh.F)))
    if seams_out is not None:
        all_edges = np.concatenate([edges, extra]) if len(extra) else edges
        files.append((seams_out, seams_text(SeamSet.for_mesh(mesh, edges=all_edges, source="unwrap")).encode("utf-8")))
    atomic_write_all(files)  # all outputs or none
    summary = {
        "mesh": str(mesh_path),
        "output": str(out_path),
        "faces": mesh.n_faces,
        "vertices": mesh.n_vertices,
        "seam_edges_in": int(given),
        "merges": int(merges),
        **{k: v for k, v in rep.as_dict().items() if k not in ("seconds", "notes")},
        "notes": rep.notes + input_notes(mesh),
        "scores": _clean(ev.scores.as_dict()),
        "seconds": {"load": t_load, **rep.seconds},
    }
    return summary


def input_notes(mesh) -> list[str]:
    """What about the input mesh shaped the result, for the user to fix if they want: what
    loading changed (vertices welded within a distance, faces dropped), and edges between two
    faces wound against each other (a UV island can't hold both windings without flipping one
    face, so every unwrap cuts there)."""
    from .topology import edge_topology, face_links

    notes = list(mesh.notes)
    if mesh.dropped_faces:
        notes.append(f"dropped {mesh.dropped_faces} faces whose corners weld to one vertex")
    if len(mesh.F):
        topo = edge_topology(mesh.F)
        linked = np.zeros(topo.n_edges, dtype=bool)
        linked[face_links(mesh.V, mesh.F, topo).edge] = True
        n = int(((topo.face_count == 2) & ~linked).sum())
        if n:
            notes.append(f"{n} edges join faces wound in opposite directions (normals that disagree): "
                         "cut there, as one island can't hold both windings without flipped faces; "
                         "make the winding consistent to keep them whole")
    return notes


def score_file(mesh_path, seams_path=None, preview_path=None, overlap_resolution: int = 1024,
               options: UnwrapOptions | None = None, weld: float = 0.0) -> dict:
    """Score one mesh's UV map (or, with ``seams_path``, the UV map ``unwrap`` makes from it).
    ``weld``: load_mesh's weld_distance.

    Returns a flat record: mesh, the scores of :class:`seamcrafter.metrics.Scores`, seconds.
    """
    if preview_path is not None:
        ensure_writable(preview_path)
    seconds = {}
    t = time.perf_counter()
    mesh = load_mesh(mesh_path, weld_distance=weld)
    seconds["load"] = time.perf_counter() - t
    if seams_path is not None:
        t = time.perf_counter()
        edges = seams_of(mesh, seams_path)
        uv, rep, _ = unwrap(mesh.V, mesh.F, edges, options)
        seconds["unwrap"] = time.perf_counter() - t
    else:
        if not mesh.has_uv():
            raise MeshError(mesh_path, "has no UVs to score (give --seams FILE to unwrap it first)")
        uv = mesh.uv
    ev = evaluate(mesh.V, mesh.F, uv, overlap_resolution=overlap_resolution)
    seconds.update(ev.scores.seconds)
    if preview_path is not None:
        from .preview import write_uv_preview

        t = time.perf_counter()
        write_uv_preview(preview_path, uv, ev.face_distortion, caption=_caption(Path(mesh_path).name, ev.scores),
                         V=mesh.V, F=mesh.F)
        seconds["preview"] = time.perf_counter() - t
    rec = {"mesh": str(mesh_path), "ok": True}
    rec.update(_clean({k: v for k, v in ev.scores.as_dict().items() if k != "seconds"}))
    seconds["total"] = sum(seconds.values())
    rec["seconds"] = {k: round(v, 6) for k, v in seconds.items()}
    return rec


# predict_file writes the unwrapped mesh in a process of its own beside the scores and the
# preview for meshes of more faces than this
OUTPUTS_APART_ABOVE = 20_000


def predict_outputs(mesh_path, out_dir=None, fmt: str = "obj", preview: bool = True) -> dict:
    """Where :func:`predict_file` writes, {"seams", "mesh"[, "preview"]: Path}: into ``out_dir``
    as ``<stem>.seams.json``, ``<stem>.<fmt>``, ``<stem>.png``; with ``out_dir`` None beside the
    mesh, as ``<stem>.seams.json``, ``<stem>.uv.<fmt>``, ``<stem>.uv.png`` (so ``chair.obj``
    gets ``chair.uv.obj``, never its own name). Raises OutputError if one of them is the input."""
    src = Path(mesh_path)
    stem = src.stem
    if out_dir is None:
        folder, tag = src.parent, ".uv"
    else:
        folder, tag = Path(out_dir), ""
    paths = {"seams": folder / f"{stem}.seams.json", "mesh": folder / f"{stem}{tag}.{fmt}"}
    if preview:
        paths["preview"] = folder / f"{stem}{tag}.png"
    for p in paths.values():
        refuse_overwriting_input(p, src)
    return paths


def refuse_overwriting_input(out_path, in_path) -> None:
    """Raise OutputError if ``out_path`` is the file ``in_path`` (same path, or a link to it)."""
    from .errors import OutputError

    a, b = Path(out_path), Path(in_path)
    same = a.resolve() == b.resolve()
    if not same and a.exists() and b.exists():
        try:
            same = os.path.samefile(a, b)
        except OSError:
            same = False
    if same:
        raise OutputError(out_path, f"is the input mesh {b.name}: writing it would overwrite the input "
                                    "(give another -o)")


def predict_file(mesh_path, out_dir, fmt: str = "obj", preview: bool = True, options=None, weld: float = 0.0) -> dict:
    """Seams + unwrapped mesh (+ preview) for one mesh, written where :func:`predict_outputs`
    says (into ``out_dir``, or beside the mesh when it is None), all or nothing. ``weld``:
    load_mesh's weld_distance (the outputs are of the welded mesh).

    Returns a summary dict (paths, islands, distortion, seconds)."""
    from .api import predict

    paths = predict_outputs(mesh_path, out_dir, fmt, preview)
    for p in paths.values():
        ensure_writable(p)
    t0 = time.perf_counter()
    mesh = load_mesh(mesh_path, weld_distance=weld)
    result = predict(mesh, options=options)  # the API's call; what follows writes it out
    uv, info = result.uv, result.info
    out = Mesh(V=mesh.V, F=mesh.F, uv=uv, source=str(paths["mesh"]))

    def outputs(k):
        try:
            return made(k)
        except Exception as exc:  # raised here as it was there, whichever process made it
            return exc

    def made(k):
        if k == 0:  # the unwrapped mesh (an OBJ's text: the repr of every coordinate)
            from .topology import uv_islands

            header = f"written by seamcraft predict from {Path(mesh_path).name}: {uv_islands(mesh.F, uv)[0]} UV islands"
            return mesh_bytes(out, paths["mesh"], header=header)
        ev = evaluate(mesh.V, mesh.F, uv)  # the scores, and the preview drawn from them
        if not preview:
            return ev, None
        from .preview import render_uv_preview

        return ev, render_uv_preview(uv, ev.face_distortion, caption=_caption(Path(mesh_path).name, ev.scores),
                                     V=mesh.V, F=mesh.F)

    # on a big mesh the two take a CPU each (a 327k-face scan: 1.4 s for the OBJ beside 1.9 s
    # for the scores and the preview); a small one's are done before a fork would pay off
    from .isolate import cpu_count, fork_map

    workers = 1
    if mesh.n_faces > OUTPUTS_APART_ABOVE:
        workers = options.workers if options is not None and options.workers is not None else cpu_count()
    got = fork_map(outputs, 2, workers, cost=[1, 2])
    for x in got:
        if isinstance(x, Exception):
            raise x
    mesh_data, (ev, png) = got
    files = [
        (paths["seams"], seams_text(SeamSet.for_mesh(mesh, edges=info["seam_edges"], source=info["method"])).encode("utf-8")),
        (paths["mesh"], mesh_data),
    ]
    if png is not None:
        files.append((paths["preview"], png))
    atomic_write_all(files)
    gen = info["generator"]
    return {
        "mesh": str(mesh_path),
        "outputs": {k: str(v) for k, v in paths.items()},
        "method": info["method"],
        "faces": mesh.n_faces,
        "islands": ev.scores.islands,
        "distortion": None if math.isnan(ev.scores.distortion) else ev.scores.distortion,
        # texel stretch (docs/metrics.md): None where nothing is measurable
        **{k: None if math.isnan(getattr(ev.scores, k)) else getattr(ev.scores, k)
           for k in ("texel_off_2x", "area_distortion_worst", "area_distortion_mean", "symmetric_dirichlet")},
        "flipped_fraction": ev.scores.flipped_fraction,
        "overlap_fraction": ev.scores.overlap_fraction,
        "packing_fill": ev.scores.packing_fill,
        "seam_edges": int(len(info["seam_edges"])),
        "generator": {k: v for k, v in gen.items() if k != "seconds"},
        "split_islands": info["unwrap"]["split_islands"],
        "notes": list(info["unwrap"].get("notes", [])) + input_notes(mesh),
        "seconds": {**{k: round(v, 4) for k, v in info["seconds"].items()}, "all": round(time.perf_counter() - t0, 4)},
        **({k: info[k] for k in ("candidates", "winner", "why")} if "winner" in info else {}),
    }


# predict_many's record of finished meshes, one JSON line each, in the output folder: a rerun
# skips a mesh whose file, options and outputs are unchanged
PREDICT_MANIFEST = ".seamcraft-predict.jsonl"


def predict_fingerprint(fmt: str = "obj", preview: bool = True, options=None, weld: float = 0.0,
                        beside: bool = False) -> str:
    """What a prediction depends on besides the mesh file: seamcraft's version, the output
    format, the preview, the weld distance, every option, the checkpoint file (size, mtime) if
    any, and whether the outputs were named for a folder of their own or beside the mesh."""
    import hashlib
    from dataclasses import asdict

    from . import __version__
    from .prediction import PredictOptions

    opt = options or PredictOptions()
    options = {k: v for k, v in asdict(opt).items() if k != "workers"}  # how many processes never changes a result
    d = {"version": __version__, "code": _code_digest(), "format": fmt, "preview": bool(preview), "options": options}
    if weld:
        d["weld"] = float(weld)
    if beside:
        d["beside"] = True
    if opt.checkpoint:
        from .train import resolve_checkpoint

        ck = Path(resolve_checkpoint(opt.checkpoint))
        st = ck.stat()
        d["checkpoint_file"] = [str(ck.resolve()), st.st_size, st.st_mtime_ns]
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _code_digest() -> str:
    """SHA-256 of the library's own source: a checkout changed since (same version number)
    predicts differently, so its results don't resume."""
    import hashlib

    h = hashlib.sha256()
    for f in sorted(Path(__file__).resolve().parent.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _predict_record(mesh_path, out_dir, fmt, preview, options, weld=0.0) -> dict:
    """predict_file's summary, or the failed record of a SeamcraftError (a bad mesh)."""
    try:
        rec = predict_file(mesh_path, out_dir, fmt=fmt, preview=preview, options=options, weld=weld)
        rec["ok"] = True
        return rec
    except SeamcraftError as err:
        return failed_record(mesh_path, err)


class _ManifestTail:
    """A predict manifest read as it grows: {stem: entry} (the last entry per stem), each
    :meth:`read` taking only the lines appended since the last one -- other runs into the same
    folder append too. A line not yet ended (one being written, or torn by a kill) is left for
    later; one that never parses is skipped."""

    def __init__(self, path: Path):
        self.path = path
        self.offset = 0
        self.done: dict = {}

    def read(self) -> dict:
        try:
            with open(self.path, "rb") as fh:
                fh.seek(self.offset)
                data = fh.read()
        except (FileNotFoundError, IsADirectoryError):
            return self.done
        end = data.rfind(b"\n") + 1
        for line in data[:end].splitlines():
            try:
                e = json.loads(line.decode("utf-8", errors="replace"))
                self.done[e["stem"]] = e
            except (ValueError, KeyError, TypeError):
                continue
        self.offset += end
        return self.done


def _read_manifest(path: Path) -> dict:
    """{stem: entry} of a predict manifest (the last entry per stem; a torn last line, from a
    run killed mid-write, is skipped)."""
    return _ManifestTail(path).read()


def claim_path(out_dir, stem: str) -> Path:
    """The claim file of mesh ``stem`` in a predict output folder (io_util.try_claim): held by
    the run predicting it, so a second run into the folder predicts the other meshes."""
    return Path(out_dir) / f".{stem}.claim"


# how long a run whose meshes left are all claimed by other runs waits before it looks again
CLAIM_POLL_S = 0.2


def predict_many(paths, out_dir, fmt: str = "obj", preview: bool = True, options=None, workers: int = 1,
                 limit_s: float = 0.0, resume: bool = True, on_record=None, weld: float = 0.0) -> list[dict]:
    """:func:`predict_file` for many meshes: records (in the order of ``paths``).

    ``out_dir`` None writes each mesh's outputs beside it (:func:`predict_outputs`), the
    manifest and claims in its folder, one folder after another.

    Each mesh runs in a process of its own (where the OS can fork), ``workers`` at once: a
    crash of a native library (SIGSEGV) or, with ``limit_s`` > 0, a run past that many seconds
    is that mesh's failure, and the others go on. A failed mesh's record has ``ok`` False and
    ``error`` (one line). With ``resume``, a mesh finished before into the same ``out_dir``
    with the same file bytes, options and outputs present is not run again: its earlier record
    comes back with ``resumed`` True. ``on_record(record)`` is called as each mesh finishes
    (resumed ones first), in the order they finish, one call at a time.

    Runs into the same ``out_dir`` at the same time share the meshes: each claims a mesh
    (:func:`claim_path`) before predicting it, and a mesh another run holds is waited for and
    then taken from that run's record (``resumed``), or predicted here if that run failed it or
    died. Temp files a killed run left in ``out_dir`` are removed (io_util.remove_stale_temps).
    On Ctrl-C (KeyboardInterrupt) the meshes in progress are killed, unrecorded
    (workers.run_workers).
    """
    paths = [Path(p) for p in paths]
    run = dict(fmt=fmt, preview=preview, options=options, workers=workers, limit_s=limit_s, resume=resume,
               on_record=on_record, weld=weld)
    if out_dir is not None:
        return _predict_into(paths, Path(out_dir), False, **run)
    records: list = [None] * len(paths)
    folders: dict = {}
    for i, p in enumerate(paths):
        folders.setdefault(p.parent, []).append(i)
    for folder, idx in folders.items():
        for i, rec in zip(idx, _predict_into([paths[i] for i in idx], folder, True, **run)):
            records[i] = rec
    return records


def _predict_into(paths, out_dir: Path, beside: bool, fmt, preview, options, workers, limit_s, resume, on_record,
                  weld) -> list[dict]:
    """predict_many for meshes whose manifest and claims live in ``out_dir``: their outputs in it,
    or (``beside``) each beside its mesh, all of which are in ``out_dir``."""
    import threading
    from collections import deque
    from functools import partial

    from .io_util import release_claim, try_claim
    from .isolate import can_fork, failure_reason, run_isolated
    from .workers import run_workers

    manifest = out_dir / PREDICT_MANIFEST
    if paths:
        ensure_writable(manifest)
        where = None if beside else out_dir
        remove_stale_temps(q for p in paths for f in ("obj", "glb") for q in predict_outputs(p, where, f).values())
    fingerprint = predict_fingerprint(fmt, preview, options, weld, beside)
    tail = _ManifestTail(manifest)
    records: list = [None] * len(paths)
    keys: list = [None] * len(paths)

    def finish(i, rec):
        records[i] = rec
        if rec.get("ok") and keys[i] is not None and not rec.get("resumed"):
            line = (json.dumps({"stem": paths[i].stem, "key": keys[i], "record": rec}) + "\n").encode("utf-8")
            try:
                fd = os.open(manifest, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
                try:  # one write of a whole line: lines of runs appending at once don't interleave
                    if os.write(fd, line) != len(line):  # (a regular file writes short only when full)
                        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                finally:
                    os.close(fd)
            except OSError as exc:
                from .errors import OutputError

                raise OutputError(manifest, f"can't write ({exc.strerror or exc})") from None
        if on_record is not None:
            on_record(rec)

    def finished_before(i) -> bool:
        """Whether mesh i is recorded done (by an earlier run, or another one now), outputs
        there: if so, finished with that record."""
        e = tail.read().get(paths[i].stem) if resume else None
        if (e is not None and keys[i] is not None and e.get("key") == keys[i]
                and all(Path(q).is_file() for q in e["record"].get("outputs", {}).values())):
            finish(i, {**e["record"], "mesh": str(paths[i]), "resumed": True})
            return True
        return False

    todo = []
    for i, p in enumerate(paths):
        try:
            keys[i] = f"{file_sha256(p)[:16]}-{fingerprint}"
        except OSError:
            keys[i] = None  # unreadable: predict_file says why
        if not finished_before(i):
            todo.append(i)

    if not todo:
        return records
    if not can_fork():  # no cheap child processes here: in this one
        for i in todo:
            finish(i, _run_here(paths[i], None if beside else out_dir, fmt, preview, options, weld))
        return records

    warm_up(predict=True)
    if workers > 1 and len(todo) > 1:  # meshes at once share the CPUs a mesh's parts would spread over
        from dataclasses import replace

        from .isolate import cpu_count
        from .prediction import PredictOptions

        options = replace(options or PredictOptions(), workers=max(1, cpu_count() // min(workers, len(todo))))
    job = partial(_predict_record, out_dir=None if beside else out_dir, fmt=fmt, preview=preview, options=options,
                  weld=weld)
    timeout = float(limit_s) if limit_s and limit_s > 0 else float("inf")
    pending = deque(todo)
    lock = threading.Lock()  # pending, the manifest's tail, records and on_record: one thread at a time

    def claim_next(stop):
        """(index, claim) of the next mesh this run now holds, None when none is left. A mesh
        another run holds waits its turn; one it finished meanwhile is finished here from its record."""
        while not stop.is_set():
            with lock:
                held = []
                while pending:
                    i = pending.popleft()
                    c = try_claim(claim_path(out_dir, paths[i].stem))
                    if c is None:
                        held.append(i)
                    elif finished_before(i):  # (read after the claim: a record is written before its claim goes)
                        release_claim(c)
                    else:
                        pending.extendleft(reversed(held))
                        return i, c
                if not held:
                    return None
                pending.extend(held)
            stop.wait(CLAIM_POLL_S)
        return None

    def work(stop):
        while (got := claim_next(stop)) is not None:
            i, c = got
            try:
                o = run_isolated(job, paths[i], timeout=timeout)
                with lock:
                    if stop.is_set():  # interrupted: killed, or done too late to be recorded
                        return
                    finish(i, o.value if o.status == "ok" else
                           {"mesh": str(paths[i]), "ok": False, "error": failure_reason(o, limit_s)})
            finally:
                release_claim(c)

    run_workers(work, min(max(1, int(workers)), len(todo)))
    return records


def _run_here(mesh_path, out_dir, fmt, preview, options, weld=0.0) -> dict:
    try:
        return _predict_record(mesh_path, out_dir, fmt, preview, options, weld)
    except MemoryError:
        return {"mesh": str(mesh_path), "ok": False, "error": "out of memory"}
    except Exception as exc:  # a bug: this mesh's failure, not the batch's
        return {"mesh": str(mesh_path), "ok": False, "error": f"internal error ({type(exc).__name__}: {exc})"}


def warm_up(predict: bool = False) -> None:
    """Import now what scoring (and, with ``predict``, predicting) imports lazily, so children
    forked from this process don't each pay for it (measured: 0.25 s per scored mesh)."""
    import importlib

    names = ["trimesh", "trimesh.exchange.load", "PIL.Image", "PIL.ImageDraw", "PIL.ImageFont", "scipy.ndimage",
             "scipy.optimize", "scipy.spatial", "seamcrafter.preview", "seamcrafter.raster"]
    if predict:
        names += ["igl", "pymeshlab", "meshoptimizer._loader", "seamcrafter.prediction", "seamcrafter.geometric",
                  "seamcrafter.pack"]
    for name in names:
        try:
            importlib.import_module(name)
        except (ImportError, OSError):  # an optional one missing (or its native library): the child will say so if it needs it
            continue


def failed_record(mesh_path, err: SeamcraftError) -> dict:
    """A record for a mesh that could not be scored; the error names the file at fault when
    that is not the mesh itself (e.g. its seams file)."""
    same = err.path is None or Path(err.path) == Path(mesh_path)
    return {"mesh": str(mesh_path), "ok": False, "error": err.problem if same else str(err)}


def preview_names(paths) -> list[str]:
    """A distinct PNG file name for each mesh path: its stem, or where stems collide, its path
    relative to the common folder (extension kept) with separators turned into '__'."""
    paths = [Path(p) for p in paths]
    stems = [p.stem for p in paths]
    if len(set(stems)) == len(stems):
        return [s + ".png" for s in stems]
    import os

    root = Path(os.path.commonpath([str(p.resolve().parent) for p in paths]))
    names = []
    for p in paths:
        rel = p.resolve().relative_to(root)  # keeps the extension: a.obj and a.glb differ
        names.append("__".join(rel.parts) + ".png")
    return names


def _clean(d: dict) -> dict:
    """NaN -> None so JSON output stays valid JSON."""
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in d.items()}


def _caption(name: str, s) -> str:
    d = "n/a" if s.distortion != s.distortion else f"{s.distortion:.3f}"
    return f"{name}: {s.islands} islands, distortion {d}"
