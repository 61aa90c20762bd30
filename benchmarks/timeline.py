"""Where `predict`'s wall time goes with every CPU: each task of each `fork_map` (the two decimated
halves and the side job, then the chunks) with the process that ran it and when it started and
ended, and predict's own stage times.

    python benchmarks/timeline.py MESH... [--workers 2] [--out bench-out/timeline]

Per mesh, in a fresh child process: `predict_uv` with `PredictOptions(workers=N)`, every task
logged from inside the process that runs it (perf_counter is the system's monotonic clock, the
same in forked children). Writes results.json and results.md: per mesh the phases (decimation,
chunks, packing) with their wall and CPU seconds and how busy the CPUs were, then every task.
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
    from seamcrafter.mesh import load_mesh
    from seamcrafter.predict import PredictOptions, predict_uv

    mesh = load_mesh(path)
    log = tempfile.NamedTemporaryFile("w", suffix=".jsonl", delete=False)
    log.close()
    real = isolate.fork_map
    calls = [0]

    def logged(fn, n_tasks, workers, cost=None):
        call = calls[0]
        calls[0] += 1

        def task(i):
            t0 = time.perf_counter()
            out = fn(i)
            t1 = time.perf_counter()
            # one short append per task: whole lines, whichever process writes
            with open(log.name, "a") as fh:
                fh.write(json.dumps({"call": call, "task": i, "pid": os.getpid(), "start": t0, "end": t1,
                                     "cost": None if cost is None else float(cost[i])}) + "\n")
            return out

        return real(task, n_tasks, workers, cost)

    isolate.fork_map = logged
    try:
        t0 = time.perf_counter()
        _, info = predict_uv(mesh, PredictOptions(workers=workers))
        wall = time.perf_counter() - t0
    finally:
        isolate.fork_map = real
    tasks = [json.loads(line) for line in open(log.name)]
    os.unlink(log.name)
    for t in tasks:
        t["start"] -= t0
        t["end"] -= t0
    phases = []
    for call in sorted({t["call"] for t in tasks}):
        mine = [t for t in tasks if t["call"] == call]
        start, end = min(t["start"] for t in mine), max(t["end"] for t in mine)
        busy = sum(t["end"] - t["start"] for t in mine)
        phases.append({"call": call, "tasks": len(mine), "start": start, "end": end, "task_seconds": busy,
                       "busy_share": busy / max((end - start) * workers, 1e-12)})
    return {"faces": len(mesh.F), "workers": workers, "wall_s": wall, "seconds": info["seconds"],
            "phases": phases, "tasks": sorted(tasks, key=lambda t: (t["call"], t["start"]))}


PHASE_NAMES = {0: "decimation (halves + side job)", 1: "chunks"}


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
            lines.append(f"| {PHASE_NAMES.get(p['call'], p['call'])} | {p['tasks']} | {p['start']:.3f} | {p['end']:.3f} "
                         f"| {p['task_seconds']:.3f} | {p['busy_share']:.0%} |")
        lines.append(f"| after the last task (packing) | | {r['phases'][-1]['end']:.3f} | {r['wall_s']:.3f} | | |")
        lines += ["", "| phase | task | process | from s | to s | seconds | cost (faces) |", "|---|---:|---:|---:|---:|---:|---:|"]
        for t in r["tasks"]:
            cost = "" if t["cost"] is None else f"{t['cost']:,.0f}"
            lines.append(f"| {PHASE_NAMES.get(t['call'], t['call'])} | {t['task']} | {t['pid']} | {t['start']:.3f} "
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
