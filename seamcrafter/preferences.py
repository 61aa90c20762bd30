"""Preference pairs (paper section 3.3): the evaluation system ranks a model's own candidates.

``seamcraft sample`` writes K candidates per mesh (seams files, their token sequences and the
seed of the point clouds they were conditioned on: SAMPLES/index.jsonl, SAMPLES/meshes.parquet).
Here every candidate is unwrapped and scored (:func:`seamcrafter.sample.score_candidate`, each in
a child process with a time limit; PAIRS/scores.jsonl, appended as they finish, so a rerun
resumes), and candidate a is *chosen* over candidate b of the same mesh when a rule says a wins:

- ``joint``: strictly lower distortion AND strictly fewer islands (the paper's Eq. 4);
- ``distortion``, ``fragments``: the ablation's single-metric rules (Table 3);
- ``joint+stretch``: joint, and texel stretch (the share of surface off 2x) no worse -- beyond
  the paper: a conformal map can win on distortion by squeezing half an island to a speck.

A candidate that failed to project or unwrap, or whose layout flips or overlaps, is never chosen
(it may still be rejected). Files written (docs/preferences.md): PAIRS/<rule>.parquet, one row
per pair; PAIRS/meshes.parquet, the normalised meshes the candidates were sampled for (what DPO
rebuilds the point clouds from); PAIRS/summary.json.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from .errors import SeamcraftError
from .metrics import dominates

# rule -> (metrics strictly lower, metrics no worse)
RULES = {
    "joint": (("distortion", "islands"), ()),
    "distortion": (("distortion",), ()),
    "fragments": (("islands",), ()),
    "joint+stretch": (("distortion", "islands"), ("texel_off_2x",)),
}
SCORE_KEYS = ("islands", "distortion", "texel_off_2x", "area_distortion_worst", "symmetric_dirichlet",
              "flipped_fraction", "overlap_fraction", "seam_edges")


class PreferenceError(SeamcraftError):
    """A samples folder or pairs file is missing, malformed, or holds nothing to pair."""


def can_be_chosen(score: dict) -> bool:
    """A candidate may win a pair: it was scored, its layout has no flipped face and no overlap,
    and its distortion and islands are numbers."""
    if not score.get("ok", False):
        return False
    d, n = score.get("distortion"), score.get("islands")
    return (d is not None and n is not None and math.isfinite(d) and n > 0
            and score.get("flipped_fraction") == 0 and score.get("overlap_fraction") == 0)


def _as_scores(score: dict):
    nan = float("nan")
    return SimpleNamespace(**{k: (nan if score.get(k) is None else score[k]) for k in SCORE_KEYS})


def wins(a: dict, b: dict, rule: str) -> bool:
    """Whether candidate score ``a`` is chosen over ``b`` under ``rule`` (dicts of SCORE_KEYS and
    ``ok``). A failed ``b`` (not scored, or no number) loses to any candidate that may be chosen."""
    if rule not in RULES:
        raise ValueError(f"unknown rule {rule!r} (one of {', '.join(RULES)})")
    if not can_be_chosen(a):
        return False
    if not b.get("ok", False) or b.get("distortion") is None or b.get("islands") is None:
        return True
    strictly, no_worse = RULES[rule]
    return dominates(_as_scores(a), _as_scores(b), metrics=strictly, no_worse=no_worse)


def pairs_for_mesh(scores: list[dict], rule: str) -> list[tuple[int, int]]:
    """(chosen, rejected) index pairs among one mesh's candidates, in index order."""
    return [(i, j) for i in range(len(scores)) for j in range(len(scores)) if i != j and wins(scores[i], scores[j], rule)]


@dataclass
class Candidate:
    """One sampled candidate, as SAMPLES/index.jsonl records it."""

    key: str  # "<mesh name>.c<j>": unique in the samples folder
    mesh: str  # the mesh file its seams belong to
    mesh_id: str  # the row of SAMPLES/meshes.parquet with its normalised mesh
    candidate: int
    seams_path: str  # its seams file
    token_ids: list
    cloud_seed: int


def read_samples(samples_dir) -> tuple[list[Candidate], Path]:
    """The candidates of a ``seamcraft sample`` folder (written with token ids), and its
    meshes.parquet. Raises PreferenceError naming the file and what is missing."""
    d = Path(samples_dir)
    index, meshes = d / "index.jsonl", d / "meshes.parquet"
    if not index.is_file():
        raise PreferenceError(index, "no such file (is this a seamcraft sample folder?)")
    if not meshes.is_file():
        raise PreferenceError(meshes, "no such file (samples written before sample kept its meshes: sample again)")
    out = []
    for n, line in enumerate(index.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            r = json.loads(line)
            out.append(Candidate(key=Path(r["path"]).name.removesuffix(".seams.json"), mesh=r["mesh"],
                                 mesh_id=r["mesh_key"], candidate=int(r["candidate"]), seams_path=r["path"],
                                 token_ids=[int(t) for t in r["token_ids"]], cloud_seed=int(r["cloud_seed"])))
        except (ValueError, KeyError, TypeError) as exc:
            raise PreferenceError(index, f"line {n}: not a sample record with token ids ({type(exc).__name__}: {exc})") from None
    if not out:
        raise PreferenceError(index, "holds no candidates")
    return out, meshes


def _score_one(c: Candidate) -> dict:
    """Runs in a child: the candidate's seams unwrapped and scored."""
    from .mesh import load_mesh
    from .sample import score_candidate
    from .seams import read_seams, seam_edges_for_mesh

    mesh = load_mesh(c.mesh)
    edges = seam_edges_for_mesh(read_seams(c.seams_path), mesh, c.seams_path)
    return score_candidate(mesh, edges)


def score_candidates(cands: list[Candidate], scores_path, workers: int = 1, limit_s: float = 300.0,
                     on_done=None) -> dict:
    """{candidate key: score dict (SCORE_KEYS, ``ok``, and ``error`` when not ok)}: the ones
    already in ``scores_path`` (JSONL) read back, the rest scored in child processes and
    appended there as each finishes. ``on_done(key, score)`` sees each new one."""
    from .isolate import failure_reason
    from .workers import map_isolated_interruptibly

    path = Path(scores_path)
    done: dict = {}
    if path.is_file():
        for line in path.read_text(encoding="utf-8").splitlines():
            try:
                e = json.loads(line)
                done[e["key"]] = e["score"]
            except (ValueError, KeyError, TypeError):
                continue  # a torn last line from a killed run
    todo = [c for c in cands if c.key not in done]

    def record(i, outcome):
        c = todo[i]
        if outcome.status == "ok":
            s = {"ok": True, **{k: outcome.value.get(k) for k in SCORE_KEYS}}
        else:
            s = {"ok": False, "error": failure_reason(outcome, limit_s)}
        done[c.key] = s
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps({"key": c.key, "score": s}) + "\n")
        if on_done is not None:
            on_done(c.key, s)

    map_isolated_interruptibly(_score_one, todo, workers=workers, timeout=float(limit_s) if limit_s else float("inf"),
                               on_done=record)
    return done


def build_pairs(cands: list[Candidate], scores: dict, rule: str, max_per_mesh: int = 0) -> list[dict]:
    """The pair rows of ``rule``: per mesh (in order), every (chosen, rejected) of its candidates;
    with ``max_per_mesh`` > 0, the first that many (candidate order)."""
    by_mesh: dict = {}
    for c in cands:
        by_mesh.setdefault(c.mesh_id, []).append(c)
    rows = []
    for mesh_id, group in by_mesh.items():
        group = sorted(group, key=lambda c: c.candidate)
        sc = [scores.get(c.key, {"ok": False}) for c in group]
        found = pairs_for_mesh(sc, rule)
        if max_per_mesh > 0:
            found = found[:max_per_mesh]
        for i, j in found:
            a, b = group[i], group[j]
            rows.append({"mesh_id": mesh_id, "mesh": a.mesh, "cloud_seed": a.cloud_seed, "rule": rule,
                         "chosen": a.key, "rejected": b.key, "chosen_tokens": a.token_ids, "rejected_tokens": b.token_ids,
                         "chosen_scores": {k: sc[i].get(k) for k in SCORE_KEYS},
                         "rejected_scores": {k: sc[j].get(k) for k in SCORE_KEYS}})
    return rows


def write_pairs(path, rows: list[dict]) -> None:
    """PAIRS/<rule>.parquet, atomically: one row per pair (columns in docs/preferences.md)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .io_util import atomic_write_bytes

    score_type = pa.struct([(k, pa.int64() if k in ("islands", "seam_edges") else pa.float64()) for k in SCORE_KEYS])
    schema = pa.schema([("mesh_id", pa.string()), ("mesh", pa.string()), ("cloud_seed", pa.int64()),
                        ("rule", pa.string()), ("chosen", pa.string()), ("rejected", pa.string()),
                        ("chosen_tokens", pa.list_(pa.int32())), ("rejected_tokens", pa.list_(pa.int32())),
                        ("chosen_scores", score_type), ("rejected_scores", score_type)])
    table = pa.Table.from_pylist(rows, schema=schema)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write_bytes(path, sink.getvalue().to_pybytes())


def read_pairs(path) -> list[dict]:
    """The rows of a pairs file (dicts, as :func:`build_pairs` makes them)."""
    import pyarrow.parquet as pq

    p = Path(path)
    if not p.is_file():
        raise PreferenceError(p, "no such file")
    try:
        return pq.read_table(p).to_pylist()
    except Exception as exc:  # pyarrow raises many types on a bad file
        raise PreferenceError(p, f"not a pairs file ({type(exc).__name__}: {exc})") from None


def summary_of(cands: list[Candidate], scores: dict, rules: dict) -> dict:
    """Candidates, how many could be chosen, and per rule: pairs in all, pairs per mesh (median,
    max), the share of meshes with none."""
    meshes = sorted({c.mesh_id for c in cands})
    out = {"candidates": len(cands), "meshes": len(meshes),
           "scored_ok": sum(1 for c in cands if scores.get(c.key, {}).get("ok")),
           "can_be_chosen": sum(1 for c in cands if can_be_chosen(scores.get(c.key, {}))), "rules": {}}
    for rule, rows in rules.items():
        per = [sum(1 for r in rows if r["mesh_id"] == m) for m in meshes]
        out["rules"][rule] = {"pairs": len(rows), "pairs_per_mesh_median": float(np.median(per)) if per else 0.0,
                              "pairs_per_mesh_max": int(max(per)) if per else 0,
                              "meshes_without_pairs": float(np.mean([p == 0 for p in per])) if per else 1.0}
    return out
