"""Evaluation throughput: protocol episodes per minute with 1 and 2 worker processes (one run, medians).

    python scripts/bench_evaluation.py [--episodes 40] [--policy baseline] [--planner ggcnn]

Each setting evaluates the same first N test objects (one repetition) into a fresh temporary folder; the
figure printed is episodes per minute of wall-clock, start-up of the worker processes included.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

from agents.evaluation import EvalSpec, evaluate


def main() -> None:
    """Print a small table and one JSON line."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--policy", default="baseline")
    p.add_argument("--planner", default="ggcnn", choices=["ggcnn", "geometric"])
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    a = p.parse_args()
    spec = EvalSpec(policy=a.policy, repeats=1, limit=a.episodes, planner=a.planner)
    res = {}
    for w in a.workers:
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            s = evaluate(spec, d, workers=w, progress=False)
            wall = time.perf_counter() - t
        res[w] = {"episodes_per_min": round(60 * s["episodes"] / wall, 1), "wall_s": round(wall, 1),
                  "success": s["mean_success"]}
        print(f"workers {w}: {res[w]['episodes_per_min']:6.1f} episodes/min  ({s['episodes']} episodes, {wall:.0f} s)")
    if 1 in res and len(res) > 1:
        for w in res:
            res[w]["speedup_vs_1"] = round(res[w]["episodes_per_min"] / res[1]["episodes_per_min"], 2)
    print(json.dumps({"policy": a.policy, "planner": a.planner, "episodes": a.episodes, "results": res}))


if __name__ == "__main__":
    main()
