"""Soak test: thousands of protocol episodes in one process, watching memory, file descriptors and reset time.

Episodes alternate between the random policy and the baseline synergy, over the test objects in turn
(episode ``2k`` and ``2k + 1`` run object ``k mod N`` with the evaluator's episode seed of repetition
``k div N``), all on one :class:`multifinger.task.PickPlaceTask`.  At every checkpoint (``--every``
episodes, and after the warm-up) the table gets the process's resident memory (``/proc/self/statm``),
its open file descriptors (``/proc/self/fd``) and the median CPU time of ``task.reset`` since the last
checkpoint (CPU time, not wall-clock, so that other jobs sharing the machine do not distort the comparison).  The last line printed is one JSON object:

* ``rss_growth_mb``, ``fd_growth``: last checkpoint minus the one after the ``--warmup`` episodes;
* ``first_window_reset_s``, ``last_window_reset_s``: median reset time of the first window after the
  warm-up and of the last window; a window is one round of both policies over every test object
  (fewer episodes when the run is too short for two such windows: half of what follows the warm-up);
* ``episodes``, ``wall_s``, the success rate of each policy, and ``problems`` (empty when it passed).

Exit status 1 when the resident memory grew by 50 MB or more, the file descriptors grew, or the last
window's median reset took more than 1.5× the first window's.

    python scripts/soak.py                                   # 2,000 episodes, GG-CNN planner (the protocol's)
    python scripts/soak.py --episodes 200 --every 20 --planner geometric --out runs/soak/short.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RSS_GROWTH_LIMIT_MB = 50.0  # resident memory may grow by less than this after the warm-up
RESET_SLOWDOWN_LIMIT = 1.5  # last window's median reset time at most this × the first window's
POLICIES = ("random", "baseline")


def rss_mb() -> float:
    """Resident memory of this process (MiB), from ``/proc/self/statm`` (second field: resident pages)."""
    with open("/proc/self/statm") as fh:
        resident_pages = int(fh.read().split()[1])
    return resident_pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def open_fds() -> int:
    """Open file descriptors of this process (entries of ``/proc/self/fd``; the listing's own one included)."""
    return len(os.listdir("/proc/self/fd"))


def verdict(rss_growth_mb: float, fd_growth: int, first_reset_s: float, last_reset_s: float) -> list[str]:
    """The soak's problems, one line each (empty: it passed)."""
    problems = []
    if rss_growth_mb >= RSS_GROWTH_LIMIT_MB:
        problems.append(f"resident memory grew by {rss_growth_mb:.1f} MB (limit: less than {RSS_GROWTH_LIMIT_MB:g} MB)")
    if fd_growth > 0:
        problems.append(f"open file descriptors grew by {fd_growth} (expected none)")
    if last_reset_s > RESET_SLOWDOWN_LIMIT * first_reset_s:
        problems.append(f"median reset time went from {first_reset_s:.4f} s to {last_reset_s:.4f} s "
                        f"(more than {RESET_SLOWDOWN_LIMIT:g}×)")
    return problems


class ResetTimer:
    """Wraps ``task.reset`` (as an instance attribute) and records the CPU time of every call."""

    def __init__(self, task) -> None:
        self._reset = task.reset
        self.durations_s: list[float] = []
        task.reset = self

    def __call__(self, *args, **kwargs):
        t0 = time.process_time()  # CPU time of this process: other jobs on the machine do not change it
        try:
            return self._reset(*args, **kwargs)
        finally:
            self.durations_s.append(time.process_time() - t0)


def soak(episodes: int, every: int, warmup: int, planner: str) -> dict:
    """Run the soak; returns ``{"summary": ..., "checkpoints": [...]}`` and prints the table as it goes."""
    from agents.evaluation import episode_seed, run_episode
    from agents.registry import make_policy
    from multifinger.objects import load_split
    from multifinger.task import PickPlaceTask, TaskConfig

    ids = [e.object_id for e in load_split("test")]
    task = PickPlaceTask(TaskConfig(planner=planner))
    policies = {name: make_policy(name) for name in POLICIES}
    timer = ResetTimer(task)
    successes = {name: 0 for name in POLICIES}
    counts = {name: 0 for name in POLICIES}
    checkpoints: list[dict] = []
    print(f"{'episodes':>8} {'wall s':>8} {'RSS MB':>8} {'fds':>5} {'median reset s':>15}", flush=True)
    t0 = time.perf_counter()
    try:
        for i in range(episodes):
            name, k = POLICIES[i % 2], i // 2
            obj, rep = ids[k % len(ids)], k // len(ids)
            rec = run_episode(task, policies[name], obj, rep, episode_seed(0, rep, obj))
            successes[name] += bool(rec["success"])
            counts[name] += 1
            done = i + 1
            if done % every == 0 or done == warmup or done == episodes:
                since = checkpoints[-1]["episodes"] if checkpoints else 0
                row = {"episodes": done, "wall_s": round(time.perf_counter() - t0, 2), "rss_mb": round(rss_mb(), 2),
                       "fds": open_fds(), "median_reset_s": round(statistics.median(timer.durations_s[since:]), 5)}
                checkpoints.append(row)
                print(f"{row['episodes']:>8} {row['wall_s']:>8.1f} {row['rss_mb']:>8.1f} {row['fds']:>5} "
                      f"{row['median_reset_s']:>15.4f}", flush=True)
    finally:
        task.scene.close()
    wall = time.perf_counter() - t0
    after_warmup = next(c for c in checkpoints if c["episodes"] == warmup)
    last = checkpoints[-1]
    window = min(2 * len(ids), (episodes - warmup) // 2)
    resets = timer.durations_s
    if len(resets) != episodes:  # the windows below index resets by episode
        raise RuntimeError(f"expected one task.reset per episode, got {len(resets)} for {episodes} episodes")
    first_s = statistics.median(resets[warmup: warmup + window])
    last_s = statistics.median(resets[episodes - window:])
    summary = {"episodes": episodes, "wall_s": round(wall, 1), "planner": planner, "warmup_episodes": warmup,
               "window_episodes": window,
               "rss_growth_mb": round(last["rss_mb"] - after_warmup["rss_mb"], 2),
               "rss_mb_after_warmup": after_warmup["rss_mb"], "rss_mb_last": last["rss_mb"],
               "fd_growth": last["fds"] - after_warmup["fds"], "fds_after_warmup": after_warmup["fds"],
               "fds_last": last["fds"],
               "first_window_reset_s": round(first_s, 5), "last_window_reset_s": round(last_s, 5),
               "success": {n: round(successes[n] / counts[n], 4) if counts[n] else None for n in POLICIES}}
    summary["problems"] = verdict(summary["rss_growth_mb"], summary["fd_growth"], summary["first_window_reset_s"],
                                  summary["last_window_reset_s"])
    return {"summary": summary, "checkpoints": checkpoints}


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run the soak, print the table and the JSON line; the exit status."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=2000, help="protocol episodes in all (default 2000)")
    p.add_argument("--every", type=int, default=100, help="episodes between checkpoints (default 100)")
    p.add_argument("--warmup", type=int, default=50, help="episodes before the reference checkpoint (default 50)")
    p.add_argument("--planner", choices=["ggcnn", "geometric"], default="ggcnn")
    p.add_argument("--out", type=Path, default=None, help="also write the summary and the checkpoints to FILE.json")
    a = p.parse_args(argv)
    if a.every < 1:
        p.error(f"--every must be >= 1 episode, got {a.every}")
    if a.warmup < 1:
        p.error(f"--warmup must be >= 1 episode, got {a.warmup}")
    if a.episodes < a.warmup + 2:
        p.error(f"--episodes must be at least --warmup + 2 = {a.warmup + 2} (two reset windows after the "
                f"warm-up), got {a.episodes}")
    if a.out is not None and a.out.suffix != ".json":
        p.error(f"--out must name a .json file, got {str(a.out)!r}")
    result = soak(a.episodes, a.every, a.warmup, a.planner)
    if a.out is not None:
        from multifinger.atomic import atomic_write_json

        atomic_write_json(a.out, result)
    for line in result["summary"]["problems"]:
        print(f"[soak] problem: {line}", file=sys.stderr)
    print(json.dumps(result["summary"]), flush=True)
    return 1 if result["summary"]["problems"] else 0


if __name__ == "__main__":
    sys.exit(main())
