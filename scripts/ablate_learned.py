"""Ablation of the learned-grasp-parameters recipe: the recipe with one ingredient removed in turn.  Resumable.

The recipe is ``configs/episode-rlpd.yaml`` (docs/results/learned-grasp-parameters.md).  Each row below
trains it with a few ``--set`` changes, one seed, the paper's budget of 400 training episodes, then
evaluates the policy on the protocol's episodes (``--repeats`` repetitions of every test object; the same
episodes as the synergy's) and tabulates success and the paired difference against the synergy on those
episodes.  The full recipe's row is the committed evaluation of the recipe's seed 0
(``results/learned-grasp-parameters/eval_seed0``), restricted to the same repetitions:

1. train the rows ``--train-jobs`` at a time (finished runs are skipped, interrupted ones resumed):
   ``multifinger train --config configs/episode-rlpd.yaml --seed S --set ... --out RUNS/<row>``;
2. after each batch, evaluate its runs' final policies
   (``multifinger evaluate --policy sac --checkpoint RUNS/<row>/final.pt --repeats R --out RUNS/<row>/eval``;
   a folder with fewer repetitions is extended);
3. print a Markdown table and write ``RUNS/ablation.json``.

    python scripts/ablate_learned.py                                   # every row, the full protocol
    python scripts/ablate_learned.py --rows no-prior-data paper-observation
    python scripts/ablate_learned.py --stage table                     # tabulate what exists
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.recipes import run_jobs  # noqa: E402
from multifinger import stats  # noqa: E402

RECIPE = "configs/episode-rlpd.yaml"
RECIPE_EVAL = ROOT / "results" / "learned-grasp-parameters" / "eval_seed0"  # the recipe's seed 0, full protocol
# row -> (what is removed, --set changes to the recipe)
ROWS: dict[str, tuple[str, list[str]]] = {
    "no-prior-data": ("prior data (online data only, same budget)", ["prior_data=null"]),
    "paper-observation": ("the full observation (Eq. 7 only: no wrist height, grasp z or phase)",
                          ["task.observation=paper"]),
    "twin-critics": ("the critic ensemble (SAC's twin Q instead of 10 with REDQ's target)", ["num_critics=2"]),
    "eq9-reward": ("the protocol-aligned reward (Eq. 9 as written, no success term)",
                   ["task.reward.w1=5.0", "task.reward.w3=20.0", "task.success_bonus=0.0"]),
    # per-step actions: the residual map on the synergy's schedule (50 steps an episode, 2x10^4 steps = 400
    # episodes); prior data are one-decision episodes and cannot serve a per-step learner
    "per-step-residual": ("the per-episode action (per-step residual actions, AR(1) exploration noise, no prior data)",
                          ["task.action_mode=residual", "prior_data=null", "total_steps=20000", "gradient_steps=1",
                           "noise_correlation=0.9", "checkpoint_every=2000"]),
    "per-step-residual-white-noise": ("the per-episode action and correlated exploration (per-step residual, "
                                      "independent noise each step)",
                                      ["task.action_mode=residual", "prior_data=null", "total_steps=20000",
                                       "gradient_steps=1", "checkpoint_every=2000"]),
}


def multifinger(*argv: str) -> list[str]:
    """A ``multifinger`` command line run with this interpreter."""
    return [sys.executable, "-m", "agents.cli", *argv]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", nargs="+", choices=list(ROWS), default=list(ROWS), help="rows to run (default: all)")
    p.add_argument("--stage", choices=["all", "table"], default="all", help="table: only tabulate what exists")
    p.add_argument("--seed", type=int, default=0, help="training seed of every row")
    p.add_argument("--runs", type=Path, default=Path("runs/ablation"), help="run folders")
    p.add_argument("--synergy", type=Path, default=ROOT / "results" / "paper-reproduction" / "eval_baseline",
                   help="the synergy's protocol evaluation (its repetition 0 is the screen)")
    p.add_argument("--policy-arg", action="append", default=[], metavar="KEY=VALUE",
                   help="keyword of the evaluated sac policy, e.g. candidates=64 (repeatable)")
    p.add_argument("--repeats", type=int, default=5, help="repetitions of every test object (the protocol's: 5)")
    p.add_argument("--train-jobs", type=int, default=1, help="training processes at a time")
    args = p.parse_args(argv)
    runs = args.runs.resolve()
    if args.stage == "all":
        for k in range(0, len(args.rows), args.train_jobs):  # a batch of rows trains in parallel, then is evaluated
            batch = args.rows[k:k + args.train_jobs]
            jobs = []
            for row in batch:
                out = runs / row
                if (out / "final.pt").exists():
                    continue
                sets = [a for s in ROWS[row][1] for a in ("--set", s)]
                resume = ["--resume"] if (out / "checkpoint.pt").exists() else []
                jobs.append((row, multifinger("train", "--config", RECIPE, "--seed", str(args.seed), *sets, "--out",
                                              str(out), "--no-progress", *resume), runs / f"{row}.train.log"))
            run_jobs(jobs, args.train_jobs, ROOT)
            for row in batch:
                extra = [a for s in args.policy_arg for a in ("--policy-arg", s)]
                with open(runs / f"{row}.eval.log", "a") as log:
                    subprocess.run(multifinger("evaluate", "--policy", "sac", "--checkpoint",
                                               str(runs / row / "final.pt"), *extra, "--repeats", str(args.repeats),
                                               "--out", str(runs / row / "eval")),
                                   cwd=ROOT, check=True, stdout=log, stderr=subprocess.STDOUT)
    def records(folder: Path) -> list[dict]:
        return [r for r in stats.read_records(folder / "episodes.jsonl") if r["repeat"] < args.repeats]

    synergy = records(args.synergy)
    base = stats.success_table(synergy)
    rows, lines = [], ["| removed | success | 95 % CI | − synergy, points (paired 95 % CI) | training wall s |",
                       "|---|---|---|---|---|"]
    lines.append(stats.md_row(["(the synergy)", stats.fmt_pct(stats.mean_success(synergy)),
                               stats.fmt_ci(stats.table_ci(base)), "", ""]))
    evals = {"full-recipe": RECIPE_EVAL, **{row: runs / row / "eval" for row in args.rows}}
    removed = {"full-recipe": "nothing (the recipe, seed 0)", **{row: ROWS[row][0] for row in args.rows}}
    for row, folder in evals.items():
        recs = records(folder)
        if not recs:
            continue
        table, keys = stats.success_table(recs), {(r["object_id"], r["repeat"]) for r in recs}
        same = stats.success_table([r for r in synergy if (r["object_id"], r["repeat"]) in keys])  # the same episodes
        d = stats.paired_diff(table, same)
        summary = (RECIPE_EVAL.parent / "train_seed0" if row == "full-recipe" else runs / row) / "summary.json"
        wall = json.loads(summary.read_text())["wall_s"] if summary.exists() else None
        rows.append({"row": row, "removed": removed[row], "settings": ROWS.get(row, ("", []))[1], "episodes": len(recs),
                     "success": stats.mean_success(recs), "ci95": stats.table_ci(table), "diff_vs_synergy": d,
                     "train_wall_s": wall})
        lines.append(stats.md_row([removed[row], stats.fmt_pct(rows[-1]["success"]), stats.fmt_ci(rows[-1]["ci95"]),
                                   stats.fmt_diff(d), "" if wall is None else f"{wall:,.0f}"]))
    print("\n".join(lines))
    runs.mkdir(parents=True, exist_ok=True)
    (runs / "ablation.json").write_text(json.dumps({"recipe": RECIPE, "seed": args.seed, "repeats": args.repeats,
                                                    "policy_args": args.policy_arg, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
