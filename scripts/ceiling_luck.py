"""How much of the grasp ceiling is luck: the ceiling against the held-out per-object choice.

Given two or more evaluations of the same protocol episodes (e.g. fixed grasp variants extended to the full
protocol with ``multifinger ceiling --variants ... --repeats 5``), this prints each one's success, the
ceiling over them (the share of episodes in which any of them succeeds) and the held-out per-object choice
(:func:`agents.ceiling.held_out_choice`: for each object and repetition, the variant that succeeded most often
on that object's other repetitions), with 95 % CIs over objects and the choice's paired difference from the
best single variant, and each variant's success with two tries as if they were independent repetitions
(:func:`agents.ceiling.independent_tries`: what a re-grasp after a failure could be worth).  The last line
is one JSON object with the same figures.

    python scripts/ceiling_luck.py results/grasp-ceiling/test-x5/variants/F0.4_2s \\
        results/grasp-ceiling/test-x5/variants/F0.4-0.2_2s_axis
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.ceiling import held_out_summary, independent_tries  # noqa: E402
from multifinger.stats import bootstrap_ci, fmt_ci, fmt_diff, fmt_pct, read_records, success_table  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("folders", nargs="+", type=Path, help="evaluation folders of the same episodes (≥ 2)")
    args = p.parse_args(argv)
    if len(args.folders) < 2:
        p.error(f"give at least 2 evaluation folders, got {len(args.folders)}")
    tables = {f.name: success_table(read_records(f / "episodes.jsonl")) for f in args.folders}
    first = next(iter(tables.values()))
    for name, t in tables.items():
        if t.object_ids != first.object_ids or not np.array_equal(t.seeds, first.seeds):
            p.error(f"{name} did not run the same episodes as {args.folders[0].name}")
    stack = np.stack([t.success for t in tables.values()])
    best = max(tables, key=lambda n: tables[n].success.mean())
    some, held = stack.max(axis=0), held_out_summary(stack, tables[best])
    two = {n: independent_tries(t.success, 2) for n, t in tables.items()}
    out = {"variants": {n: float(t.success.mean()) for n, t in tables.items()},
           "two_tries": {n: float(v.mean()) for n, v in two.items()},
           "ceiling": float(some.mean()), "ceiling_ci95": list(bootstrap_ci(some)),
           "held_out_choice": held["mean_success"], "held_out_choice_ci95": held["ci95"],
           "held_out_minus_best": held["minus_best_fixed"],
           "objects": len(first.object_ids), "repeats": int(stack.shape[2])}
    for n, t in tables.items():
        print(f"{n}: {fmt_pct(t.success.mean())} % {fmt_ci(bootstrap_ci(t.success))}; two independent tries "
              f"{fmt_pct(two[n].mean())} % {fmt_ci(bootstrap_ci(two[n][:, None]))}")
    print(f"ceiling (any of them succeeds): {fmt_pct(out['ceiling'])} % {fmt_ci(out['ceiling_ci95'])}")
    print(f"held-out per-object choice: {fmt_pct(out['held_out_choice'])} % {fmt_ci(out['held_out_choice_ci95'])}, "
          f"{fmt_diff(out['held_out_minus_best'])} points over {best}")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
