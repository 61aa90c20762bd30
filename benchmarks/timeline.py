"""Where `predict`'s wall time goes with every CPU: each task of its `TaskPool` (the two decimated
halves, the copies and the mesh's creases, then the chunks; for a mesh with no proxy, the
chunks of its `fork_map`) with the process that ran it and when it started and ended, and
predict's own stage times.

    python benchmarks/timeline.py MESH... [--workers 2] [--out bench-out/timeline]

Per mesh, in a fresh child process: `predict_uv` with `PredictOptions(workers=N)`, every task
logged from inside the process that runs it (perf_counter is the system's monotonic clock, the
same in forked children). Writes results.json and results.md: per mesh the phases (decimation
and side jobs, chunks -- they overlap: a chunk starts once its half is decimated -- packing)
with their wall and CPU seconds and how busy the CPUs were, then every task.
A mesh predicted whole (one part) has no tasks: its row says so.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from seamcrafter.isolate import run_isolated  # noqa: E402


def timeline(path: str, workers: int) -> dict:
    import seamcrafter.isolate as isolate
    from seamcrafter.jobs import warm_up
    from seamcrafter.mesh import load_mesh
    from seamcrafter.prediction import PredictOptions, predict_uv

    warm_up(predict=True)  # as bench's children are: imports done before the clock
    mesh = load_mesh(path)
    log = tempfile.NamedTemporaryFile("w", suffix=".jsonl", delete=False)
    log.close()
    real = isolate.TaskPool

    def record(kind, index, cost, t0, t1):
        # one short append per task: whole lines, whichever process writes
        with open(log.name, "a") as fh:
            fh.write(json.dumps({"kind": kind, "task": index, "pid": os.getpid(), "start": t0, "end": t1,
                                 "cost": cost}) + "\n")

    class Logged(real):
        """predict's TaskPool, each task logged by the process that runs it."""

        def __init__(self, fn, workers):
            def task(wrapped):
                key, cost, payload = wrapped
                t0 = time.perf_counter()
                out = fn(payload)
                record(key[0], key[1] if len(key) > 1 else None, cost, t0, time.perf_counter())
                return out

            super().__init__(task, workers)

        def submit(self, key, payload, cost=0.0):
            super().submit(key, (key, float(cost), payload), cost)

    real_map = isolate.fork_map

    def logged_map(fn, n_tasks, workers, cost=None):
        # (predict's chunks of a mesh with no proxy: nothing to wait for, one fork_map)
        def task(i):
            t0 = time.perf_counter()
            out = fn(i)
            record("chunk", i, None if cost is None else float(cost[i]), t0, time.perf_counter())
            return out

        return real_map(task, n_tasks, workers, cost)

    isolate.TaskPool, isolate.fork_map = Logged, logged_map
    try:
        t0 = time.perf_counter()
        _, info = predict_uv(mesh, PredictOptions(workers=workers))
        wall = time.perf_counter() - t0
    finally:
        isolate.TaskPool, isolate.fork_map = real, real_map
    tasks = [json.loads(line) for line in open(log.name)]
    os.unlink(log.name)
    for t in tasks:
        t["start"] -= t0
        t["end"] -= t0
        t["phase"] = "chunks" if t["kind"] == "chunk" else "decimation and side jobs"
    phases = []
    for name in ("decimation and side jobs", "chunks"):
        mine = [t for t in tasks if t["phase"] == name]
        if not mine:
            continue
        start, end = min(t["start"] for t in mine), max(t["end"] for t in mine)
        busy = sum(t["end"] - t["start"] for t in mine)
        phases.append({"phase": name, "tasks": len(mine), "start": start, "end": end, "task_seconds": busy,
                       "busy_share": busy / max((end - start) * workers, 1e-12)})
    return {"faces": len(mesh.F), "workers": workers, "wall_s": wall, "seconds": info["seconds"],
            "phases": phases, "tasks": sorted(tasks, key=lambda t: t["start"])}


def report(results: dict) -> str:
    lines = ["# predict's wall time with every CPU, task by task", ""]
    for name, r in results.items():
        lines.append(f"## {name}")
        lines.append("")
        if "error" in r:
            lines += [f"failed: {r['error']}", ""]
            continue
        lines.append(f"{r['faces']:,} faces, {r['workers']} workers, wall {r['wall_s']:.3f} s; predict's seconds: "
                     + ", ".join(f"{k} {v:.3f}" for k, v in r["seconds"].items()))
        lines.append("")
        if not r["phases"]:
            lines += ["predicted whole (one part): no tasks", ""]
            continue
        lines += ["| phase | tasks | from s | to s | task seconds | CPUs busy |", "|---|---:|---:|---:|---:|---:|"]
        for p in r["phases"]:
            lines.append(f"| {p['phase']} | {p['tasks']} | {p['start']:.3f} | {p['end']:.3f} "
                         f"| {p['task_seconds']:.3f} | {p['busy_share']:.0%} |")
        lines.append(f"| after the last task (packing) | | {max(p['end'] for p in r['phases']):.3f} | {r['wall_s']:.3f} | | |")
        lines += ["", "| task | index | process | from s | to s | seconds | cost (faces) |", "|---|---:|---:|---:|---:|---:|---:|"]
        for t in r["tasks"]:
            cost = f"{t['cost']:,.0f}" if t["kind"] in ("half", "chunk") else ""
            lines.append(f"| {t['kind']} | {'' if t['task'] is None else t['task']} | {t['pid']} | {t['start']:.3f} "
                         f"| {t['end']:.3f} | {t['end'] - t['start']:.3f} | {cost} |")
        lines.append("")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("meshes", nargs="+")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="bench-out/timeline")
    ap.add_argument("--limit-s", type=float, default=300.0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for path in args.meshes:
        name = Path(path).stem
        got = run_isolated(timeline, path, args.workers, timeout=args.limit_s)  # a failure never stops the rest
        r = results[name] = got.value if got.status == "ok" else {"error": f"{got.status} {got.error or ''}".strip()}
        print(name, "failed: " + r["error"] if "error" in r else f"wall {r['wall_s']:.3f} s", flush=True)
    tmp = out / "results.json.tmp"
    tmp.write_text(json.dumps(results, indent=1))
    tmp.replace(out / "results.json")
    tmp = out / "results.md.tmp"
    tmp.write_text(report(results))
    tmp.replace(out / "results.md")
    print(f"wrote {out / 'results.md'}")


if __name__ == "__main__":
    main()
