"""The paper's test protocol as a reusable, resumable evaluator (Sec. V).

Each object of the split is run once per repetition, ``repeats`` repetitions with different seeds
(the paper: 100 test objects × 5).  Every finished episode is appended to ``episodes.jsonl`` at
once (one JSON object a line, flushed and fsync'ed), so an interrupted evaluation resumes where it
stopped; ``summary.json`` is written atomically at the end.  An ``--out`` folder that holds a
*different* evaluation (other policy, split, seeds or settings) is refused, never mixed.

Confidence intervals: the 95 % interval of the mean success is a percentile bootstrap over
*objects* (each object's repetitions resampled together, 10,000 resamples, seeded), which accounts
for the objects being the main source of variance; the Wilson score interval over all episodes is
reported beside it.
"""

from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import json
import math
import multiprocessing as mp
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from multifinger.atomic import atomic_write_json
from multifinger.config import apply_overrides  # noqa: F401  (re-exported: EvalSpec.task_overrides' rules)

SPLITS = ("train", "test")


@dataclass(frozen=True)
class EvalSpec:
    """What is evaluated; two folders with equal specs hold the same evaluation."""

    policy: str
    split: str = "test"
    repeats: int = 5  # paper Sec. V: five runs of the 100 test objects
    limit: int | None = None  # first N objects of the split (None = all)
    base_seed: int = 0
    planner: str = "ggcnn"
    policy_kwargs: dict = field(default_factory=dict)
    task_overrides: dict = field(default_factory=dict)

    def key(self) -> str:
        """A stable hash of the spec."""
        return hashlib.sha256(json.dumps(dataclasses.asdict(self), sort_keys=True).encode()).hexdigest()[:16]


def episode_seed(base_seed: int, repeat: int, object_id: int) -> int:
    """The seed of one episode: distinct per repetition and object, stable across runs."""
    return int(np.random.SeedSequence([base_seed, repeat, object_id]).generate_state(1)[0])


def _task_config(spec: EvalSpec):
    from multifinger.task import TaskConfig

    return apply_overrides(TaskConfig(planner=spec.planner), spec.task_overrides)


# ------------------------------------------------------------------ worker side
_WORKER: dict = {}


def _init_worker(spec_dict: dict) -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    from agents.policy import make_policy
    from multifinger.task import PickPlaceTask

    spec = EvalSpec(**spec_dict)
    _WORKER["spec"] = spec
    _WORKER["task"] = PickPlaceTask(_task_config(spec))
    _WORKER["policy"] = make_policy(spec.policy, **spec.policy_kwargs)


def run_episode(task, policy, object_id: int, repeat: int, seed: int) -> dict:
    """One protocol episode: reset, the policy's grasp phase, scripted place, judged success."""
    from multifinger.scene import PhysicsDivergenceError

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    try:
        task.reset(object_id, seed=seed)
        policy.grasp(task, rng)
        steps = task.t
        success, reason = task.place()
    except PhysicsDivergenceError as exc:
        success, reason, steps = False, f"physics_divergence: {exc}", task.t
    return {"object_id": int(object_id), "repeat": int(repeat), "seed": int(seed), "success": bool(success),
            "reason": reason, "max_lift_m": round(float(task.max_lift_m), 4), "agent_steps": int(steps),
            "num_grasps": len(task.grasps), "sim_time_s": round(task.scene.sim_time_s, 3),
            "duration_s": round(time.perf_counter() - t0, 3)}


def _work(job: tuple[int, int, int]) -> dict:
    object_id, repeat, seed = job
    return run_episode(_WORKER["task"], _WORKER["policy"], object_id, repeat, seed)


# ------------------------------------------------------------------ statistics
def bootstrap_ci(per_object: np.ndarray, n_boot: int = 10_000, seed: int = 0, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap CI of the mean success, resampling objects (rows of ``per_object``)."""
    per_object = np.asarray(per_object, float)
    if per_object.shape[0] < 2:
        m = float(per_object.mean()) if per_object.size else float("nan")
        return m, m
    rng = np.random.default_rng(seed)
    means = per_object.mean(axis=1)
    idx = rng.integers(0, len(means), size=(n_boot, len(means)))
    boot = means[idx].mean(axis=1)
    lo, hi = np.quantile(boot, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(lo), float(hi)


def wilson_ci(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval for ``k`` successes in ``n`` trials."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return c - h, c + h


def summarise(records: list[dict], spec: EvalSpec, wall_s: float | None = None, workers: int = 1) -> dict:
    """Mean success, per-repetition success, CIs and failure reasons of a set of episode records."""
    ids = sorted({r["object_id"] for r in records})
    reps = sorted({r["repeat"] for r in records})
    table = np.full((len(ids), len(reps)), np.nan)
    for r in records:
        table[ids.index(r["object_id"]), reps.index(r["repeat"])] = float(r["success"])
    complete = table[~np.isnan(table).any(axis=1)]
    k = int(sum(r["success"] for r in records))
    n = len(records)
    reasons: dict[str, int] = {}
    for r in records:
        key = r["reason"].split(":")[0]
        reasons[key] = reasons.get(key, 0) + 1
    out = {
        "policy": spec.policy, "split": spec.split, "planner": spec.planner, "spec_key": spec.key(),
        "episodes": n, "objects": len(ids), "repeats": len(reps),
        "mean_success": k / n if n else float("nan"),
        "per_repeat_success": {str(rep): float(np.nanmean(table[:, j])) for j, rep in enumerate(reps)},
        "ci95_bootstrap_objects": bootstrap_ci(complete) if len(complete) else None,
        "ci95_wilson": wilson_ci(k, n),
        "failure_reasons": dict(sorted(reasons.items())),
        "mean_episode_s": float(np.mean([r["duration_s"] for r in records])) if records else None,
    }
    if wall_s is not None:
        out["wall_s"] = round(wall_s, 1)
        out["workers"] = workers
    return out


# ------------------------------------------------------------------ files
def _read_records(path: Path) -> list[dict]:
    if not path.exists():
        return []
    out = []
    with open(path) as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:  # a line cut by a crash: that episode is simply re-run
                continue
    return out


def evaluate(spec: EvalSpec, out_dir: str | os.PathLike, workers: int = 1, progress: bool = True) -> dict:
    """Run (or resume) the protocol for ``spec`` into ``out_dir``; returns the summary."""
    from agents.policy import policy_names

    if spec.split not in SPLITS:
        raise ValueError(f"unknown split {spec.split!r}; expected one of {list(SPLITS)}")
    if spec.policy not in policy_names():
        raise ValueError(f"unknown policy {spec.policy!r}; expected one of {policy_names()}")
    if spec.repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {spec.repeats}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lock = open(out / ".lock", "w")
    try:  # one writer per folder: a second process would append the same episodes twice
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        raise RuntimeError(f"another evaluation is writing to {out}; wait for it or choose another --out") from None
    try:
        return _evaluate_locked(spec, out, workers, progress)
    finally:
        fcntl.flock(lock, fcntl.LOCK_UN)
        lock.close()


def _evaluate_locked(spec: EvalSpec, out: Path, workers: int, progress: bool) -> dict:
    from multifinger.objects import load_split

    meta_path = out / "meta.json"
    meta = {"spec": dataclasses.asdict(spec), "spec_key": spec.key()}
    if meta_path.exists():
        old = json.loads(meta_path.read_text())
        if old.get("spec_key") != spec.key():
            raise ValueError(f"{out} holds a different evaluation (spec {old.get('spec')}); "
                             f"refusing to mix it with {meta['spec']}: choose another --out")
    else:
        atomic_write_json(meta_path, meta)
    entries = load_split(spec.split)
    if spec.limit is not None:
        entries = entries[: spec.limit]
    jobs = [(e.object_id, rep, episode_seed(spec.base_seed, rep, e.object_id))
            for rep in range(spec.repeats) for e in entries]
    ep_path = out / "episodes.jsonl"
    done = {(r["object_id"], r["repeat"]) for r in _read_records(ep_path)}
    todo = [j for j in jobs if (j[0], j[1]) not in done]
    summary_path, wall_path = out / "summary.json", out / "wall.json"
    if not todo and summary_path.exists():  # finished before: nothing to run, the summary stands
        old_summary = json.loads(summary_path.read_text())
        if old_summary.get("spec_key") == spec.key() and old_summary.get("episodes") == len(jobs):
            return old_summary
    # wall-clock of earlier, possibly interrupted runs of this evaluation (updated after every episode)
    before = float(json.loads(wall_path.read_text()).get("wall_s", 0.0)) if wall_path.exists() else 0.0
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc=f"evaluate {spec.policy}", unit="ep")
    with open(ep_path, "a") as fh:
        def record(rec: dict) -> None:
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
            atomic_write_json(wall_path, {"wall_s": round(before + time.perf_counter() - t0, 3)})
            if bar is not None:
                bar.update(1)
                bar.set_postfix(success=rec["success"], reason=rec["reason"][:20])

        if workers == 1 or len(todo) <= 1:
            _init_worker(dataclasses.asdict(spec))
            for job in todo:
                record(_work(job))
            _WORKER["task"].scene.close()
        else:
            ctx = mp.get_context("spawn")
            with ctx.Pool(workers, initializer=_init_worker, initargs=(dataclasses.asdict(spec),)) as pool:
                for rec in pool.imap_unordered(_work, todo):
                    record(rec)
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t0
    records = [r for r in _read_records(ep_path) if (r["object_id"], r["repeat"]) in {(j[0], j[1]) for j in jobs}]
    summary = summarise(records, spec, wall_s=before + wall, workers=workers)  # all runs of this evaluation
    summary["wall_s_this_run"] = round(wall, 1)
    summary["episodes_per_min_this_run"] = round(60.0 * len(todo) / wall, 2) if todo and wall > 0 else None
    atomic_write_json(summary_path, summary)
    return summary
