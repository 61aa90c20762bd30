"""`seamcraft curate` over a corpus: accepted, rejected by reason, throughput, resume cost.

    python benchmarks/curate_corpus.py [CORPUS=../shared/corpus] [--out bench-out/curate] [--workers 2]

Runs, as subprocesses, exactly the command a user types:

    seamcraft curate CORPUS -o OUT/curated --workers N --json

into a fresh OUT/curated (timed, wall clock, meshes/s over all inputs), then the same command
again (every chunk resumed: the cost of a no-op rerun), and writes OUT/results.json and
OUT/results.md with the counts, the rejection reasons and the face-count quantiles of the
accepted meshes. Timings depend on what else the machine runs; the report records the load.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(corpus: Path, out: Path, workers: int) -> tuple[dict, float]:
    exe = [sys.executable, "-c", "from seamcrafter.cli.main import main; main()"]
    cmd = exe + ["curate", str(corpus), "-o", str(out), "--workers", str(workers), "--json"]
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t
    if proc.returncode != 0:
        sys.exit(f"curate failed ({proc.returncode}): {proc.stderr.strip()}")
    return json.loads(proc.stdout), wall


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("corpus", nargs="?", default=str(ROOT.parent / "shared" / "corpus"))
    ap.add_argument("--out", default=str(ROOT / "bench-out" / "curate"))
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    out = Path(args.out)
    curated = out / "curated"
    if curated.exists():
        shutil.rmtree(curated)
    out.mkdir(parents=True, exist_ok=True)
    load_before = os.getloadavg()[0]
    first, wall = run(Path(args.corpus), curated, args.workers)
    again, wall_again = run(Path(args.corpus), curated, args.workers)
    from seamcrafter.curate import read_manifest

    manifest = read_manifest(curated)
    c = first["counts"]
    result = {
        "command": f"seamcraft curate {args.corpus} -o {curated} --workers {args.workers} --json",
        "inputs": c["inputs"], "accepted": c["accepted"], "rejected": c["rejected"],
        "rejected_by_reason": c["rejected_by_reason"],
        "wall_s": round(wall, 2), "meshes_per_s": round(c["inputs"] / wall, 2),
        "library_seconds": first["this_run"]["seconds"],
        "rerun_wall_s": round(wall_again, 2), "rerun_chunks_resumed": again["this_run"]["chunks_resumed"],
        "rerun_processed": again["this_run"]["processed"],
        "accepted_faces": manifest["faces"],
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "load_1min_before": round(load_before, 2), "load_1min_after": round(os.getloadavg()[0], 2)},
    }
    (out / "results.json").write_text(json.dumps(result, indent=1) + "\n")
    headline = (f"{c['inputs']} inputs, **{c['accepted']} accepted**, {c['rejected']} rejected; "
                f"{result['wall_s']} s wall ({result['meshes_per_s']} meshes/s, {args.workers} workers, "
                f"load {result['machine']['load_1min_before']} before); a rerun resumes "
                f"{result['rerun_chunks_resumed']} chunks in {result['rerun_wall_s']} s.")
    lines = [f"# curate over {args.corpus}", "", f"`{result['command']}`", "", headline, "",
             "| reason | meshes |", "|---|---:|"]
    lines += [f"| {k} | {v} |" for k, v in sorted(c["rejected_by_reason"].items(), key=lambda kv: -kv[1])]
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
