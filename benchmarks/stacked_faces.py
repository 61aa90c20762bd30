"""A small mesh with faces given many times over (the same vertex ids, stacked): do
`seamcraft predict` and `seamcraft unwrap --seams-from-uv` stay near-linear in the faces?

    python benchmarks/stacked_faces.py [--copies 1000,3000,10000] [--stack face,mesh]
        [--out bench-out/stacked] [--limit-s 1800] [--mem-limit-gb 0]

The mesh: an open tube of 24 x 12 cells (576 faces) with a UV layout cut along one line, plus
N copies of its faces, in one of two ways:

- ``face``: N copies of one face: its three edges carry N + 2 faces each (the defect as
  reported: 10,000 copies took predict 221 s and 7.1 GB, when edges were paired into sheets
  from the table of every pair of their faces, cnt^2 an edge);
- ``mesh``: N copies of every face (the tube's faces N + 1 times over): every edge carries
  thousands of faces, and the mesh has 576 (N + 1) faces.

Each command runs in a child process of its own, timed by wall clock, its peak memory the
rusage ``os.wait4`` gives back (the child's or any process it waited for, whichever is more);
``--mem-limit-gb`` caps each child's address space (RLIMIT_AS), so that a run that would
exhaust the machine fails instead. To measure another version of the code, put its checkout
first on the path: ``PYTHONPATH=/path/to/old python benchmarks/stacked_faces.py`` (the
children inherit it). Writes results.json and results.md into --out.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

NU, NV = 24, 12  # cells around and along the tube: 2 * 24 * 12 = 576 faces


def tube():
    """V (n, 3), F (576, 3), the texture-vertex ids of each face's corners TF (576, 3) and
    VT (t, 2): the tube's layout cut along angle 0 (its column u = 1 repeats column u = 0's
    vertices)."""
    th = 2 * np.pi * np.arange(NU) / NU
    V = np.array([[np.cos(t), np.sin(t), 2.0 * j / NV] for j in range(NV + 1) for t in th])
    F, TF = [], []
    for j in range(NV):
        for i in range(NU):
            a, b = j * NU + i, j * NU + (i + 1) % NU
            c, d = (j + 1) * NU + i, (j + 1) * NU + (i + 1) % NU
            ta, tb = j * (NU + 1) + i, j * (NU + 1) + i + 1
            tc, td = (j + 1) * (NU + 1) + i, (j + 1) * (NU + 1) + i + 1
            F += [[a, b, d], [a, d, c]]
            TF += [[ta, tb, td], [ta, td, tc]]
    VT = np.array([[i / NU, j / NV] for j in range(NV + 1) for i in range(NU + 1)])
    return V, np.asarray(F), np.asarray(TF), VT


def stacked(copies: int, stack: str):
    """The tube with ``copies`` more copies of one of its faces (stack='face') or of all of
    them ('mesh'): V, F, TF, VT as :func:`tube` gives them."""
    V, F, TF, VT = tube()
    extra = np.zeros(copies, dtype=np.int64) if stack == "face" else np.tile(np.arange(len(F)), copies)
    return V, np.concatenate([F, F[extra]]), np.concatenate([TF, TF[extra]]), VT


def write_obj(path: Path, copies: int, stack: str) -> int:
    """The stacked tube as an OBJ with its UVs; returns its face count."""
    V, F, TF, VT = stacked(copies, stack)
    with open(path, "w") as fh:
        fh.writelines("v %.17g %.17g %.17g\n" % tuple(v) for v in V)
        fh.writelines("vt %.17g %.17g\n" % tuple(t) for t in VT)
        # a face's line once, written as many times as the face is
        line = [f"f {a + 1}/{ta + 1} {b + 1}/{tb + 1} {c + 1}/{tc + 1}\n"
                for (a, b, c), (ta, tb, tc) in zip(F[:576].tolist(), TF[:576].tolist())]
        fh.writelines(line)
        if stack == "face":
            fh.write(line[0] * copies)
        else:
            block = "".join(line)
            for _ in range(copies):
                fh.write(block)
    return len(F)


def measure(argv: list[str], limit_s: float, mem_limit_gb: float) -> dict:
    """Run ``argv`` as a child: wall seconds, peak resident MB, exit code; killed past ``limit_s``."""
    def cap():
        if mem_limit_gb > 0:
            size = int(mem_limit_gb * 2**30)
            resource.setrlimit(resource.RLIMIT_AS, (size, size))

    t = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, preexec_fn=cap)
    said = []
    # the child's output drained as it comes, so a chatty child can't block on a full pipe
    reader = threading.Thread(target=lambda: said.extend(proc.stdout.read().decode(errors="replace").splitlines()))
    reader.start()
    killed = False
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        if time.perf_counter() - t > limit_s:
            proc.kill()
            killed = True
            pid, status, usage = os.wait4(proc.pid, 0)
            break
        time.sleep(0.05)
    seconds = time.perf_counter() - t
    reader.join()
    proc.returncode = rc = os.waitstatus_to_exitcode(status)
    said = [line.strip() for line in said if line.strip()]
    error = "killed past the time limit" if killed else ((said[-1] if said else "no message") if rc else None)
    return {"seconds": round(seconds, 2), "peak_mb": round(usage.ru_maxrss / 1024.0, 1), "rc": rc, "error": error}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--copies", default="1000,3000,10000", help="comma-separated copy counts")
    ap.add_argument("--stack", default="face,mesh", help="face (copies of one face), mesh (of every face), or both")
    ap.add_argument("--commands", default="predict,unwrap")
    ap.add_argument("--out", default="bench-out/stacked")
    ap.add_argument("--limit-s", type=float, default=1800.0, help="per command")
    ap.add_argument("--mem-limit-gb", type=float, default=0.0, help="address-space cap per command (0: none)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    exe = str(Path(sys.executable).with_name("seamcraft"))
    rows = []
    for stack in args.stack.split(","):
        for n in [int(c) for c in args.copies.split(",")]:
            mesh = out / f"tube_{stack}_x{n}.obj"
            faces = write_obj(mesh, n, stack)
            for cmd in args.commands.split(","):
                if cmd == "predict":
                    argv = [exe, "predict", str(mesh), "-o", str(out / f"predict_{stack}_x{n}"), "--no-preview", "--force"]
                else:
                    argv = [exe, "unwrap", str(mesh), "--seams-from-uv", "-o", str(out / f"unwrap_{stack}_x{n}.obj")]
                r = {"stack": stack, "copies": n, "faces": faces, "command": cmd,
                     **measure(argv, args.limit_s, args.mem_limit_gb)}
                rows.append(r)
                print(json.dumps(r), flush=True)
            mesh.unlink()
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    lines = ["| stacked | copies | faces | command | s | peak MB | result |", "|---|---:|---:|---|---:|---:|---|"]
    lines += [f"| {r['stack']} | {r['copies']:,} | {r['faces']:,} | {r['command']} | {r['seconds']:.1f} | "
              f"{r['peak_mb']:,.0f} | {'ok' if r['rc'] == 0 else 'failed: ' + str(r['error'])} |" for r in rows]
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
