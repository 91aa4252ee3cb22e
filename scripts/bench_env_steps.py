"""Env steps per second, resets included, of the Gymnasium env under random actions, for one or more source trees.

Each tree (a checkout of this repository, e.g. an older commit in a git worktree) is measured in its own
subprocess, the trees taking turns ``--repeats`` times: ``gymnasium.make("multifinger/SoftGrasp-v0")``
with its defaults (the training split), ``--episodes`` episodes of uniform random actions from a seeded
action space, every reset counted.  The figures are env steps per CPU second of that subprocess
(``time.process_time``: other jobs on the machine change them little) and per wall-clock second; the
table gives medians and each tree's ratio to the first tree; the last line is one JSON object.

    git worktree add /tmp/old 4b8eb67
    python scripts/bench_env_steps.py --trees /tmp/old . --episodes 10 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# runs inside the measured tree: argv = tree, episodes, seed; prints one JSON line
_MEASURE = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
import gymnasium as gym
import envs  # registers multifinger/SoftGrasp-v0
import multifinger
episodes, seed = int(sys.argv[2]), int(sys.argv[3])
env = gym.make("multifinger/SoftGrasp-v0")
env.action_space.seed(seed)
env.reset(seed=seed)  # warm-up: first object loads, planner start-up
cpu0, wall0, steps = time.process_time(), time.perf_counter(), 0
for k in range(episodes):
    env.reset(seed=seed + 1 + k)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        done = terminated or truncated
cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
env.close()
print(json.dumps({"steps": steps, "episodes": episodes, "cpu_s": cpu, "wall_s": wall,
                  "package": multifinger.__file__}))
"""


def measure(tree: Path, episodes: int, seed: int) -> dict:
    """One run in ``tree``: env steps, CPU and wall seconds (the subprocess's last stdout line)."""
    r = subprocess.run([sys.executable, "-c", _MEASURE, str(tree), str(episodes), str(seed)], cwd=tree,
                       capture_output=True, text=True)
    if r.returncode != 0:
        last = r.stderr.strip().splitlines()[-1] if r.stderr.strip() else f"exit status {r.returncode}"
        raise SystemExit(f"the env of {tree} failed: {last}")
    result = json.loads(r.stdout.strip().splitlines()[-1])
    if not Path(result["package"]).resolve().is_relative_to(tree):  # an installed copy would shadow the tree's
        raise SystemExit(f"{tree}: multifinger was imported from {result['package']}, not from the tree")
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--trees", type=Path, nargs="+", default=[ROOT], help="source trees; ratios are to the first")
    p.add_argument("--episodes", type=int, default=10, help="timed episodes per run (after one untimed reset)")
    p.add_argument("--repeats", type=int, default=3, help="runs of each tree, taking turns")
    p.add_argument("--seed", type=int, default=0, help="seed of the resets and the action space")
    a = p.parse_args(argv)
    for t in a.trees:
        if not (t / "envs" / "__init__.py").is_file():
            p.error(f"--trees: {str(t)!r} is not a checkout of this project (no envs/__init__.py)")
    if a.episodes < 1 or a.repeats < 1:
        p.error(f"--episodes and --repeats must be >= 1, got {a.episodes} and {a.repeats}")
    runs: dict[str, list[dict]] = {str(t): [] for t in a.trees}
    for _ in range(a.repeats):
        for t in a.trees:
            runs[str(t)].append(measure(t.resolve(), a.episodes, a.seed))
    out = {}
    for t, rs in runs.items():
        cpu = [r["steps"] / r["cpu_s"] for r in rs]
        wall = [r["steps"] / r["wall_s"] for r in rs]
        out[t] = {"steps_per_cpu_s": [round(x, 1) for x in cpu], "steps_per_wall_s": [round(x, 1) for x in wall],
                  "median_steps_per_cpu_s": round(statistics.median(cpu), 1),
                  "median_steps_per_wall_s": round(statistics.median(wall), 1), "steps": rs[0]["steps"]}
    first = out[str(a.trees[0])]
    print("| tree | env steps per CPU s (runs) | median | × first | env steps per wall s, median | × first |")
    print("|---|---|---|---|---|---|")
    for t, o in out.items():
        o["ratio_cpu"] = round(o["median_steps_per_cpu_s"] / first["median_steps_per_cpu_s"], 2)
        o["ratio_wall"] = round(o["median_steps_per_wall_s"] / first["median_steps_per_wall_s"], 2)
        print(f"| {t} | {', '.join(map(str, o['steps_per_cpu_s']))} | {o['median_steps_per_cpu_s']} | "
              f"{o['ratio_cpu']:.2f}× | {o['median_steps_per_wall_s']} | {o['ratio_wall']:.2f}× |")
    print(json.dumps({"episodes": a.episodes, "repeats": a.repeats, "seed": a.seed, "trees": out}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
