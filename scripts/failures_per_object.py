"""Failure reasons per test object for several evaluations of the same protocol.

Reads the per-episode records of each evaluation folder and writes one markdown file: success and the
dominant failure per flatness tercile (the object's smallest extent), the overlap of the objects each
policy ever solves, and one row per object.  Evaluations of one policy over several seeds are pooled by
giving the same name more than once.

    python scripts/failures_per_object.py baseline=results/paper-reproduction/eval_baseline \\
        sac=results/paper-reproduction/eval_sac_paper_seed0 sac=results/paper-reproduction/eval_sac_paper_seed1 \\
        sac=results/paper-reproduction/eval_sac_paper_seed2 --out results/paper-reproduction/failures_per_object.md
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from multifinger import stats  # noqa: E402

SHORT = {"not_lifted": "not lifted", "dropped_before_target": "dropped", "outside_target": "outside",
         "stuck_to_gripper": "stuck", "physics_divergence": "physics divergence", "physics_error": "physics divergence",
         "success": "success"}


def load(pairs: list[str]) -> dict[str, list[dict]]:
    """``name=folder`` pairs → records per name (folders of one name pooled)."""
    out: dict[str, list[dict]] = {}
    for pair in pairs:
        name, sep, folder = pair.partition("=")
        if not sep or not name:
            raise SystemExit(f"expected NAME=FOLDER, got {pair!r}")
        if not (Path(folder) / "episodes.jsonl").exists():
            raise SystemExit(f"{Path(folder) / 'episodes.jsonl'} does not exist (expected an evaluation folder for {name!r})")
        out.setdefault(name, []).extend(stats.read_records(Path(folder) / "episodes.jsonl"))
    return out


def _reason(r: dict) -> str:
    reason = stats.failure_reason(r)
    return SHORT.get(reason, reason)


def report(recs: dict[str, list[dict]]) -> str:
    """The markdown report."""
    from multifinger.objects import get_entry

    names = list(recs)
    ids = sorted({r["object_id"] for rs in recs.values() for r in rs})
    flat = {i: get_entry(i).extents_m[2] for i in ids}  # smallest extent, m
    per = {n: {i: [] for i in ids} | stats.by_object(recs[n]) for n in names}  # every object, seen or not
    edges = np.quantile([flat[i] for i in ids], [1 / 3, 2 / 3])
    groups = {f"flat (smallest extent < {100 * edges[0]:.1f} cm)": [i for i in ids if flat[i] < edges[0]],
              "middle": [i for i in ids if edges[0] <= flat[i] < edges[1]],
              f"thick (≥ {100 * edges[1]:.1f} cm)": [i for i in ids if flat[i] >= edges[1]]}
    lines = ["# Failure reasons per test object", "",
             "Episodes: " + ", ".join(f"{n} {len(recs[n])}" for n in names) + ".", "",
             "## By flatness (terciles of the object's smallest extent)", "",
             "| objects | " + " | ".join(f"{n}: success · reasons" for n in names) + " |",
             "|---|" + "---|" * len(names)]
    for label, g in groups.items():
        cells = []
        for n in names:
            rs = [r for i in g for r in per[n][i]]
            c = Counter(_reason(r) for r in rs)
            cells.append(f"{100 * c['success'] / max(len(rs), 1):.1f} % · " +
                         ", ".join(f"{k} {v}" for k, v in c.most_common() if k != "success"))
        lines.append(f"| {label}, {len(g)} | " + " | ".join(cells) + " |")
    solved = {n: {i for i in ids if any(r["success"] for r in per[n][i])} for n in names}
    lines += ["", "## Objects solved at least once", ""]
    for n in names:
        lines.append(f"- {n}: {len(solved[n])} of {len(ids)}")
    for a in names:
        for b in names:
            if a < b:
                lines.append(f"- {a} and {b}: {len(solved[a] & solved[b])}; {a} only: {len(solved[a] - solved[b])}; "
                             f"{b} only: {len(solved[b] - solved[a])}")
    lines += ["", "## Per object", "",
              "| object | extents (cm) | " + " | ".join(f"{n}: successes · main failure" for n in names) + " |",
              "|---|---|" + "---|" * len(names)]
    for i in ids:
        ext = " × ".join(f"{100 * v:.1f}" for v in get_entry(i).extents_m)
        cells = []
        for n in names:
            rs = per[n][i]
            fails = Counter(_reason(r) for r in rs if not r["success"])
            main = fails.most_common(1)[0][0] if fails else "—"
            cells.append(f"{sum(r['success'] for r in rs)}/{len(rs)} · {main}")
        lines.append(f"| {i} | {ext} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    """Parse the arguments, write the report, print its summary part."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("evals", nargs="+", metavar="NAME=FOLDER")
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args(argv)
    from multifinger.atomic import atomic_write_text

    text = report(load(a.evals))
    atomic_write_text(a.out, text)
    print(text.split("## Per object")[0])


if __name__ == "__main__":
    main()
