"""The paper's test protocol as a reusable, resumable evaluator (Sec. V).

Each object of the split is run once per repetition, ``repeats`` repetitions with different seeds
(the paper: 100 test objects × 5).  Every finished episode is appended to ``episodes.jsonl`` at
once (one JSON object a line, flushed and fsync'ed), so an interrupted evaluation resumes where it
stopped; ``summary.json`` is written atomically at the end.  An ``--out`` folder that holds a
*different* evaluation (other policy, split, seeds or settings) is refused, never mixed; the same
evaluation with more repetitions or objects extends the folder, and each summary covers exactly the
episodes its run asked for.

Confidence intervals (:mod:`multifinger.stats`): the 95 % interval of the mean success is a percentile
bootstrap over *objects* (each object's repetitions resampled together, 10,000 resamples, seeded), which
accounts for the objects being the main source of variance; the Wilson score interval over all episodes
is reported beside it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import json
import multiprocessing as mp
import os
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from agents.common import RECYCLE_EPISODES
from multifinger.atomic import atomic_write_json
from multifinger.stats import failure_counts, mean_success, read_records, success_table, table_ci, wilson_ci
from multifinger.config import apply_overrides  # noqa: F401  (re-exported: EvalSpec.task_overrides' rules)

SPLITS = ("train", "test")
EPISODES_PER_TASK = 10  # an evaluation's episodes per Ray task (one episode runner built per task)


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

    def __post_init__(self) -> None:
        if self.split not in SPLITS:
            raise ValueError(f"unknown split {self.split!r}; expected one of {list(SPLITS)}")
        if isinstance(self.repeats, bool) or not isinstance(self.repeats, int) or self.repeats < 1:
            raise ValueError(f"repeats must be an integer >= 1, got {self.repeats!r}")
        if self.limit is not None and (isinstance(self.limit, bool) or not isinstance(self.limit, int) or self.limit < 1):
            raise ValueError(f"limit must be None (all objects) or an integer >= 1, got {self.limit!r}")

    def key(self) -> str:
        """A stable hash of the spec."""
        return _hash(dataclasses.asdict(self))

    def episodes_key(self) -> str:
        """A hash of what defines the episodes themselves — everything but ``repeats`` and ``limit``.

        A folder holds the episodes of one such family; a later run with more repetitions or objects extends
        it (repetition r, object o is the same episode whatever the run asked for), and each run's summary
        covers exactly the episodes it asked for.
        """
        return _episodes_key(dataclasses.asdict(self))


def _hash(d: dict) -> str:
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def _episodes_key(spec: dict) -> str:
    return _hash({k: v for k, v in spec.items() if k not in ("repeats", "limit")})


def episode_seed(base_seed: int, repeat: int, object_id: int) -> int:
    """The seed of one episode: distinct per repetition and object, stable across runs."""
    return int(np.random.SeedSequence([base_seed, repeat, object_id]).generate_state(1)[0])


def _task_config(spec: EvalSpec):
    return spec_task_config(dataclasses.asdict(spec))


def spec_task_config(spec: dict):
    """The episode settings (:class:`~multifinger.task.TaskConfig`) of an evaluation spec as ``meta.json`` holds it."""
    from multifinger.task import TaskConfig

    return apply_overrides(TaskConfig(planner=spec.get("planner", "ggcnn")), spec.get("task_overrides") or {})


# ------------------------------------------------------------------ worker side
_WORKER: dict = {}


def episode_runner(spec: EvalSpec, gui: bool = False):
    """``(task, policy)`` that run ``spec``'s episodes with :func:`run_episode`, built as every evaluation worker
    builds them (torch on one thread); ``gui`` shows the scene in PyBullet's window."""
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    from agents.registry import make_policy
    from multifinger.scene import GraspScene
    from multifinger.task import PickPlaceTask

    config = _task_config(spec)
    task = PickPlaceTask(config, scene=GraspScene(config.scene, gui=True) if gui else None)
    return task, make_policy(spec.policy, **spec.policy_kwargs)


def _init_worker(spec_dict: dict) -> None:
    """A worker's start keeps only the spec: its first episode builds the runner (:func:`_work`), so that an error
    there (a checkpoint removed during the run, say) comes back to the parent as that episode's exception; from
    a pool's initializer it would be printed and the failing worker replaced, again and again, forever."""
    _WORKER.clear()
    _WORKER["spec_dict"] = spec_dict


def run_episode(task, policy, object_id: int, repeat: int, seed: int) -> dict:
    """One protocol episode (:meth:`multifinger.task.PickPlaceTask.run_protocol`) with ``policy``'s grasp phase.

    The record holds only what the episode determines — the same (spec, object, repeat, seed) gives the same
    record in any process, worker layout or order; the wall-clock of the episode is returned apart, under
    ``"duration_s"``, and stored in ``timings.jsonl``, not in the records.
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    rec = task.run_protocol(object_id, seed, lambda t: policy.grasp(t, rng))
    rec = {"object_id": rec.pop("object_id"), "repeat": int(repeat), **rec}
    rec["duration_s"] = round(time.perf_counter() - t0, 3)
    return rec


def _work(job: tuple[int, int, int]) -> dict:
    object_id, repeat, seed = job
    if "task" not in _WORKER:
        _WORKER["task"], _WORKER["policy"] = episode_runner(EvalSpec(**_WORKER["spec_dict"]))
    return {**run_episode(_WORKER["task"], _WORKER["policy"], object_id, repeat, seed), "worker_pid": os.getpid()}


def _run_here(spec_dict: dict, jobs: Iterable[tuple[int, int, int]]) -> Iterator[dict]:
    """The records of ``jobs``, played one after another in this process by one runner (closed at the end)."""
    _init_worker(spec_dict)
    try:
        for job in jobs:
            yield _work(job)
    finally:
        if "task" in _WORKER:
            _WORKER.pop("task").scene.close()


def run_jobs(spec_dict: dict, jobs: list[tuple[int, int, int]]) -> list[dict]:
    """The records of ``jobs`` (``(object_id, repeat, seed)``), run in this process: one chunk of an evaluation
    for a remote worker (:mod:`agents.distributed`), which returns them to the process that writes the files."""
    return list(_run_here(spec_dict, jobs))


def _local_results(spec: EvalSpec, todo: list[tuple[int, int, int]], workers: int) -> Iterator[tuple[int, dict]]:
    """``(index in todo, record)`` of every job, run on this machine: a short run in this process, a longer one in
    ``workers`` worker processes replaced every RECYCLE_EPISODES episodes."""
    if not todo:
        return
    spec_dict = dataclasses.asdict(spec)
    if len(todo) <= 1 or (workers == 1 and len(todo) <= RECYCLE_EPISODES):
        yield from enumerate(_run_here(spec_dict, todo))
        return
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers, initializer=_init_worker, initargs=(spec_dict,), maxtasksperchild=RECYCLE_EPISODES) as pool:
        yield from enumerate(pool.imap(_work, todo))


def in_job_order(results: Iterable[tuple[int, dict]]) -> Iterator[dict]:
    """The records of ``(index, record)`` pairs that arrive in any order, in index order: each is held back until
    every record before it has come, so that the records file is the same whatever ran the episodes and when."""
    held: dict[int, dict] = {}
    nxt = 0
    for index, rec in results:
        held[index] = rec
        while nxt in held:
            yield held.pop(nxt)
            nxt += 1
    if held:
        raise RuntimeError(f"episodes {sorted(held)} of this run came back without episode {nxt}")


# ------------------------------------------------------------------ summary
def summarise(records: list[dict], spec: EvalSpec, wall_s: float | None = None, workers: int = 1) -> dict:
    """Mean success, per-repetition success, CIs and failure reasons of a set of episode records."""
    table = success_table(records)
    per_repeat = table.repeat_success()
    k = sum(bool(r["success"]) for r in records)
    out = {
        "policy": spec.policy, "split": spec.split, "planner": spec.planner, "spec_key": spec.key(),
        "episodes": len(records), "objects": len(table.object_ids), "repeats": len(per_repeat),
        "mean_success": mean_success(records),
        "per_repeat_success": {str(rep): v for rep, v in per_repeat.items()},
        "ci95_bootstrap_objects": table_ci(table),
        "ci95_wilson": wilson_ci(k, len(records)),
        "failure_reasons": failure_counts(records),
    }
    if wall_s is not None:
        out["wall_s"] = round(wall_s, 1)
        out["workers"] = workers
    return out


# ------------------------------------------------------------------ files
def _drop_partial_last_line(path: Path) -> None:
    """Cut a last line that has no newline (the write a kill interrupted), so appends start on a fresh line."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as fh:
            fh.truncate(data.rfind(b"\n") + 1)
            fh.flush()
            os.fsync(fh.fileno())


class _RecordWriter:
    """Appends one finished episode at a time: its record to ``episodes.jsonl``, its wall-clock and worker to
    ``timings.jsonl`` (each line flushed and fsync'ed) and the evaluation's wall-clock so far to ``wall.json``."""

    def __init__(self, out: Path, wall_s, bar=None) -> None:
        self.out, self.wall_s, self.bar = out, wall_s, bar

    def __enter__(self) -> "_RecordWriter":
        self.records = open(self.out / "episodes.jsonl", "a")
        self.timings = open(self.out / "timings.jsonl", "a")
        return self

    def __exit__(self, *exc) -> None:
        self.records.close()
        self.timings.close()

    def write(self, rec: dict) -> None:
        """Write ``rec`` (a worker's record: ``duration_s`` and ``worker_pid`` go to the timings, not the record)."""
        rec = dict(rec)
        timing = {"object_id": rec["object_id"], "repeat": rec["repeat"], "duration_s": rec.pop("duration_s"),
                  "worker_pid": rec.pop("worker_pid")}
        for f, row in ((self.records, rec), (self.timings, timing)):
            f.write(json.dumps(row) + "\n")
            f.flush()
            os.fsync(f.fileno())
        atomic_write_json(self.out / "wall.json", {"wall_s": round(self.wall_s(), 3)})
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(success=rec["success"], reason=rec["reason"][:20])


def protocol_spec(policy: str, policy_kwargs: dict | None = None, overrides: dict | None = None,
                  planner: str = "ggcnn", **fields) -> EvalSpec:
    """The :class:`EvalSpec` of ``policy`` (with ``policy_kwargs``): the episode settings of the training run behind
    its checkpoint, if it has one, then ``overrides``, each checked and in one spelling per setting; ``fields`` are
    EvalSpec's others (``split``, ``repeats``, ``limit``, ``base_seed``)."""
    from agents.learned import checkpoint_task_overrides, policy_checkpoint
    from multifinger.cli import task_config_from_overrides
    from multifinger.config import config_diff

    kwargs = dict(policy_kwargs or {})
    checkpoint = policy_checkpoint(policy, kwargs)
    merged = {**(checkpoint_task_overrides(checkpoint) if checkpoint else {}), **(overrides or {})}
    task = task_config_from_overrides(merged, "the checkpoint's run config, then --set", planner=planner)
    return EvalSpec(policy=policy, planner=planner, policy_kwargs=kwargs,
                    task_overrides=config_diff(task, task_config_from_overrides({}, planner=planner)), **fields)


def _ray_results(spec: EvalSpec, todo: list[tuple[int, int, int]]) -> Iterator[tuple[int, dict]]:
    """``(index in todo, record)`` of every job, run as Ray tasks of EPISODES_PER_TASK consecutive jobs on the
    connected cluster, in the order the tasks finish (:func:`in_job_order` restores the job order).  A Ray
    worker process, like a local one, runs at most RECYCLE_EPISODES episodes before it is replaced."""
    from agents import distributed

    spec_dict = dataclasses.asdict(spec)
    starts = list(range(0, len(todo), EPISODES_PER_TASK))
    calls = [(spec_dict, todo[i:i + EPISODES_PER_TASK]) for i in starts]
    for k, records in distributed.run_tasks(run_jobs, calls, max_calls=max(1, RECYCLE_EPISODES // EPISODES_PER_TASK)):
        for j, rec in enumerate(records):
            yield starts[k] + j, rec


def evaluate(spec: EvalSpec, out_dir: str | os.PathLike, workers: int = 1, progress: bool = True,
             ray_address: str | None = None) -> dict:
    """Run (or resume) the protocol for ``spec`` into ``out_dir``; returns the summary.

    The episodes run in this process or ``workers`` local worker processes; with ``ray_address`` (``"local"``,
    ``"auto"``, ``"ray://host:port"`` or ``"host:port"``, :func:`agents.distributed.connect`) they run as Ray tasks
    instead.  Either way the records are written in job order, so the files are the same.
    """
    from agents.registry import policy_names

    if spec.policy not in policy_names():
        raise ValueError(f"unknown policy {spec.policy!r}; expected one of {policy_names()}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if ray_address is not None:
        from agents import distributed

        distributed.check_address(ray_address)
        distributed.import_ray()  # a missing extra fails before any file
        if workers != 1:
            raise ValueError(f"workers={workers} (--workers) runs local worker processes and a Ray address (--ray) "
                             "runs the episodes on the cluster's CPUs: give one of them")
    from agents.registry import make_policy
    from multifinger.actions import make_action_map

    make_policy(spec.policy, **spec.policy_kwargs).check(make_action_map(_task_config(spec)))  # fail before any file
    with contextlib.ExitStack() as stack:
        if ray_address is not None:  # an unreachable cluster fails before any file too
            stack.enter_context(distributed.connect(ray_address))
            workers = distributed.cluster_cpus()  # the summary's workers: the cluster's CPUs
        out = Path(out_dir)
        stack.enter_context(_folder_lock(out))
        return _evaluate_locked(spec, out, workers, progress, ray_address)


@contextlib.contextmanager
def _folder_lock(out: Path) -> Iterator[None]:
    """``out`` created and held by this process while the block runs: one writer per folder (a second process
    would append the same episodes twice)."""
    out.mkdir(parents=True, exist_ok=True)
    lock = open(out / ".lock", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        raise RuntimeError(f"another evaluation is writing to {out}; wait for it or choose another --out") from None
    try:
        yield
    finally:
        fcntl.flock(lock, fcntl.LOCK_UN)
        lock.close()


def code_commit() -> str | None:
    """The git commit of the code that runs (``+changes`` when tracked files differ from it); ``None`` outside a
    git checkout (an installed package)."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=root, capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+changes" if dirty else "")


def _evaluate_locked(spec: EvalSpec, out: Path, workers: int, progress: bool, ray_address: str | None) -> dict:
    from multifinger.objects import load_split

    meta_path = out / "meta.json"
    meta = {"spec": dataclasses.asdict(spec), "spec_key": spec.key(), "episodes_key": spec.episodes_key(),
            "code_commit": code_commit()}
    if meta_path.exists():
        old = json.loads(meta_path.read_text())
        if _episodes_key(old.get("spec", {})) != spec.episodes_key():
            raise ValueError(f"{out} holds a different evaluation (spec {old.get('spec')}); "
                             f"refusing to mix it with {meta['spec']}: choose another --out")
    atomic_write_json(meta_path, meta)  # the latest run's spec (more repetitions or objects extend the folder)
    entries = load_split(spec.split)
    if spec.limit is not None:
        entries = entries[: spec.limit]
    jobs = [(e.object_id, rep, episode_seed(spec.base_seed, rep, e.object_id))
            for rep in range(spec.repeats) for e in entries]
    ep_path, timing_path = out / "episodes.jsonl", out / "timings.jsonl"
    for path in (ep_path, timing_path):
        _drop_partial_last_line(path)  # a line cut by a kill: that episode is simply run again
    done = {(r["object_id"], r["repeat"]) for r in read_records(ep_path)}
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
    if ray_address is None:
        results = _local_results(spec, todo, workers)
    else:  # Ray tasks of EPISODES_PER_TASK episodes on the cluster evaluate() connected to
        results = _ray_results(spec, todo)
    with _RecordWriter(out, lambda: before + time.perf_counter() - t0, bar) as writer:
        # episodes are written in job order whatever ran them (this process, K workers, Ray tasks), so the
        # records file of a run is the same for all of them and after an interruption and resume
        for rec in in_job_order(results):
            writer.write(rec)
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t0
    wanted = {(j[0], j[1]) for j in jobs}
    records = [r for r in read_records(ep_path) if (r["object_id"], r["repeat"]) in wanted]
    durations = [r["duration_s"] for r in read_records(timing_path)]
    summary = summarise(records, spec, wall_s=before + wall, workers=workers)  # all runs of this evaluation
    summary["mean_episode_s"] = round(float(np.mean(durations)), 3) if durations else None
    summary["wall_s_this_run"] = round(wall, 1)
    summary["episodes_per_min_this_run"] = round(60.0 * len(todo) / wall, 2) if todo and wall > 0 else None
    atomic_write_json(summary_path, summary)
    return summary
