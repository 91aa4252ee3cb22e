"""Multi-agent ablation: MASAC / ISAC × finger parameter sharing on/off × seeds.  Resumable.

1. train every variant × seed (default seeds 0 1 2, 2×10^4 steps) with ``multifinger train --config
   configs/paper-<masac|isac>[-unshared].yaml --seed S --steps N``: finished runs are skipped, runs with a
   checkpoint resumed, the rest started — ``--train-jobs`` at a time, each in its own process
   (log: ``--log-dir``/ma_<variant>_seed<S>.log);
2. evaluate every final policy with the paper's protocol (100 test objects × 5 repetitions, the
   episode seeds of the SAC and baseline evaluations; each evaluation resumes where it stopped);
3. write ``<results>/summary.json`` and ``<results>/table.md``: per variant the pooled success with a
   95 % bootstrap CI over objects, every seed, training wall-clock; the baseline and single-agent
   SAC rows come from ``<sac-results>/summary.json`` when it exists for the same protocol, and paired
   differences from their per-episode files when those exist too.

    python scripts/ablate_multiagent.py                          # everything (hours: see docs/multiagent.md)
    python scripts/ablate_multiagent.py --stage summary          # re-tabulate what exists under --runs
    python scripts/ablate_multiagent.py --stage table            # re-tabulate the copies in --results (no runs needed)
    python scripts/ablate_multiagent.py --variants masac_shared --seeds 0 --steps 200 --limit 1 --repeats 1 \\
        --runs runs/scratch/ma_smoke --results runs/scratch/ma_smoke/results    # a smoke test
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from multifinger import stats  # noqa: E402

VARIANTS: dict[str, Path] = {  # name → its recipe (algorithm and finger sharing)
    "masac_shared": ROOT / "configs" / "paper-masac.yaml",
    "masac_unshared": ROOT / "configs" / "paper-masac-unshared.yaml",
    "isac_shared": ROOT / "configs" / "paper-isac.yaml",
    "isac_unshared": ROOT / "configs" / "paper-isac-unshared.yaml",
}


# ------------------------------------------------------------------ 1. training
def train_argv(args: argparse.Namespace, variant: str, seed: int, out: Path, resume: bool) -> list[str]:
    """The ``multifinger train`` options of one variant and seed: its recipe file, the seed, the budget, the folder."""
    return ["--config", str(VARIANTS[variant]), "--seed", str(seed), "--steps", str(args.steps), "--out", str(out),
            "--no-progress"] + (["--resume"] if resume else [])


def train_cmd(args: argparse.Namespace, variant: str, seed: int, out: Path, resume: bool) -> list[str]:
    """The ``multifinger train`` command line of one variant and seed."""
    return [sys.executable, "-m", "agents.cli", "train", *train_argv(args, variant, seed, out, resume)]


def recipes(args: argparse.Namespace) -> dict:
    """Each variant's run config, as its training command builds it (seed aside); all share one planner."""
    from agents.train_cli import build_run_config

    out = {v: build_run_config(train_argv(args, v, args.seeds[0], Path(args.runs) / v / f"seed{args.seeds[0]}",
                                          False)) for v in args.variants}
    planners = {cfg.task.planner for cfg in out.values()}
    if len(planners) != 1:
        raise SystemExit(f"the variants' recipes use the planners {sorted(planners)}: the ablation needs one")
    return out


def stage_train(args: argparse.Namespace) -> None:
    """Train every variant × seed that is not finished, ``--train-jobs`` processes at a time."""
    from agents.masac import CHECKPOINT_NAME, run_finished
    from agents.recipes import run_jobs

    jobs = []
    for v in args.variants:
        for s in args.seeds:
            out = Path(args.runs) / v / f"seed{s}"
            if run_finished(out, args.steps):
                print(f"[train] {v} seed {s}: finished, skipped ({out})")
                continue
            resume = (out / CHECKPOINT_NAME).exists()
            jobs.append((f"{v} seed {s}" + (" (resume)" if resume else ""), train_cmd(args, v, s, out, resume),
                         Path(args.log_dir) / f"ma_{v}_seed{s}.log"))
    run_jobs(jobs, args.train_jobs, cwd=ROOT, poll_s=2.0)


# ------------------------------------------------------------------ 2. evaluation
def eval_spec(args: argparse.Namespace, variant: str, ckpt: Path):
    """The evaluation spec of one final policy (the paper's protocol unless --limit/--repeats)."""
    from agents.evaluation import EvalSpec
    from agents.learned import checkpoint_task_overrides

    return EvalSpec(policy=args.recipes[variant].algo, split="test", repeats=args.repeats, limit=args.limit, base_seed=0,
                    planner=args.planner, policy_kwargs={"checkpoint": str(ckpt.resolve())},
                    task_overrides=checkpoint_task_overrides(ckpt))  # the run's own episode settings


def eval_dir(args: argparse.Namespace, variant: str, seed: int) -> Path:
    """Where one seed's evaluation lives (runs of another length than 2×10^4 steps get their own folder)."""
    from agents.recipes import protocol_suffix

    steps = "" if args.steps == 20_000 else f"_s{args.steps}"
    return Path(args.runs) / "eval" / f"{variant}_seed{seed}{steps}{protocol_suffix(args.limit, args.repeats)}"


def stage_eval(args: argparse.Namespace) -> None:
    """Evaluate every trained seed of every variant (each evaluation resumes where it stopped)."""
    from agents.evaluation import evaluate
    from agents.masac import FINAL_NAME

    for v in args.variants:
        for s in args.seeds:
            ckpt = Path(args.runs) / v / f"seed{s}" / FINAL_NAME
            if not ckpt.exists():
                print(f"[eval] {v} seed {s}: no {ckpt}, skipped")
                continue
            out = eval_dir(args, v, s)  # a finished evaluation returns its summary unchanged
            print(f"[eval] {v} seed {s} → {out}", flush=True)
            r = evaluate(eval_spec(args, v, ckpt), out, workers=args.eval_workers, progress=not args.no_progress)
            print(f"[eval] {v} seed {s}: success {100 * r['mean_success']:.1f}%  wall {r.get('wall_s')} s", flush=True)


# ------------------------------------------------------------------ 3. summary
def reference_rows(args: argparse.Namespace) -> tuple[dict, dict[str, stats.SuccessTable]]:
    """Baseline and SAC entries of ``<sac-results>/summary.json`` (same protocol only) and their success tables."""
    from agents.recipes import protocol_suffix

    path = Path(args.sac_results) / "summary.json"
    if not path.exists():
        return {}, {}
    s = json.loads(path.read_text())
    same = (s.get("repeats"), s.get("limit"), s.get("planner")) == (args.repeats, args.limit, args.planner)
    if not same:
        print(f"[summary] {path} is another protocol (repeats {s.get('repeats')}, limit {s.get('limit')}, "
              f"planner {s.get('planner')}): its rows are left out")
        return {}, {}
    rows = {k: s[k] for k in ("baseline", "sac") if k in s}
    tables: dict[str, stats.SuccessTable] = {}
    suffix = protocol_suffix(args.limit, args.repeats)
    base = stats.read_records(Path(args.sac_results) / f"eval_baseline{suffix}" / "episodes.jsonl")
    if base:
        tables["baseline"] = stats.success_table(base)
    sac = [r for seed in s.get("seeds", []) if (r := stats.read_records(
        Path(args.sac_results) / f"eval_sac_{s.get('tag', 'paper')}_seed{seed}{suffix}" / "episodes.jsonl"))]
    if sac:
        tables["sac"] = stats.pool_seeds(sac)
    return rows, tables


def _json(path: Path) -> dict:
    return json.loads(path.read_text()) if path.exists() else {}


def stage_summary(args: argparse.Namespace) -> dict:
    """Write ``summary.json`` and ``table.md`` into ``--results`` and copy the small files there.

    With ``--stage table`` the records are read from those copies instead and nothing is copied.
    """
    from agents.recipes import run_entry
    from multifinger.atomic import atomic_write_json, atomic_write_text

    res = Path(args.results)
    res.mkdir(parents=True, exist_ok=True)
    copy = args.stage != "table"
    refs, ref_tables = reference_rows(args)
    out: dict = {"steps": args.steps, "seeds": args.seeds, "repeats": args.repeats, "limit": args.limit,
                 "planner": args.planner, "reference": refs, "variants": {}}
    for v in args.variants:
        cfg = args.recipes[v]
        entry: dict = {"algo": cfg.algo, "share_fingers": cfg.share_fingers, "runs": {}}
        runs = []
        for s in args.seeds:
            rd, ed = Path(args.runs) / v / f"seed{s}", eval_dir(args, v, s)
            if not copy:
                rd, ed = res / f"train_{v}_seed{s}", res / f"eval_{ed.name}"
            run, recs = run_entry(rd, ed, res / f"train_{v}_seed{s}" if copy else None,
                                  res / f"eval_{ed.name}" if copy else None)
            if recs:
                runs.append(recs)
            entry["runs"][str(s)] = run
        if runs:
            pooled = stats.pool_seeds(runs)
            seed_means = [r["mean_success"] for r in entry["runs"].values() if "mean_success" in r]
            walls = [r["train_wall_s"] for r in entry["runs"].values() if "train_wall_s" in r]
            entry["pooled"] = {"seeds_evaluated": len(runs), "episodes": sum(map(len, runs)),
                               "mean_success": stats.mean_success([r for rs in runs for r in rs]),
                               "ci95_bootstrap_objects": stats.table_ci(pooled),
                               "seed_mean_std": list(stats.seed_spread(seed_means)),
                               "train_wall_s_mean": float(np.mean(walls)) if walls else None}
            for name, table in ref_tables.items():  # paired over objects (same objects and episode seeds)
                entry["pooled"][f"minus_{name}"] = dict(zip(("mean", "ci_lo", "ci_hi"),
                                                            stats.paired_diff_ci(pooled, table)))
        out["variants"][v] = entry
    atomic_write_json(res / "summary.json", out)
    table = render_table(out)
    atomic_write_text(res / "table.md", table)
    print(table)
    return out


def render_table(s: dict) -> str:
    """The markdown table of the ablation."""
    lines = [f"# Multi-agent ablation — planner {s['planner']}, {s['steps']} steps, seeds {s['seeds']}, "
             f"test split × {s['repeats']} repetitions" + (f", first {s['limit']} objects" if s["limit"] else ""), "",
             "| policy | seeds | episodes | success % | 95 % CI (bootstrap over objects) | − baseline (paired 95 % CI) "
             "| − SAC (paired 95 % CI) | train wall-clock per seed | train steps/s |",
             "|---|---|---|---|---|---|---|---|---|"]
    ref = s.get("reference", {})
    if "baseline" in ref:
        b = ref["baseline"]
        lines.append(stats.md_row(["baseline synergy", "—", b["episodes"], stats.fmt_pct(b["mean_success"]),
                                   stats.fmt_ci(b["ci95_bootstrap_objects"]), "", "", "—", "—"]))
    if "sac" in ref:
        a = ref["sac"]
        lines.append(stats.md_row(["SAC (single agent)", a["seeds_evaluated"], a["episodes"], stats.fmt_pct(a["mean_success"]),
                                   stats.fmt_ci(a["ci95_bootstrap_objects"]), "", "", "", ""]))
    for v, e in s["variants"].items():
        p = e.get("pooled")
        walls = [r["train_wall_s"] for r in e["runs"].values() if "train_wall_s" in r]
        rates = [r["train_steps_per_s"] for r in e["runs"].values() if r.get("train_steps_per_s")]
        wall = f"{np.mean(walls) / 60:.1f} min" if walls else "—"
        rate = f"{np.mean(rates):.1f}" if rates else "—"
        if p:
            lines.append(f"| **{v}** | {p['seeds_evaluated']} | {p['episodes']} | **{stats.fmt_pct(p['mean_success'])}** "
                         f"(seed mean ± sd {stats.fmt_pct(p['seed_mean_std'][0])} ± {stats.fmt_pct(p['seed_mean_std'][1])}) | "
                         f"{stats.fmt_ci(p['ci95_bootstrap_objects'])} | {stats.fmt_diff(p.get('minus_baseline'))} | {stats.fmt_diff(p.get('minus_sac'))} | "
                         f"{wall} | {rate} |")
        else:
            lines.append(f"| {v} | — | — | not evaluated | | | | {wall} | {rate} |")
        for seed, r in e["runs"].items():
            if "mean_success" in r:
                lines.append(f"| &nbsp;&nbsp;{v} seed {seed} | 1 | {r['episodes']} | {stats.fmt_pct(r['mean_success'])} | "
                             f"{stats.fmt_ci(r['ci95_bootstrap_objects'])} | | | {r.get('train_wall_s', '—')} s | "
                             f"{r.get('train_steps_per_s', '—')} |")
    lines += ["", "MASAC: critics on the global state S and the joint action; ISAC: each agent's critic on its own "
              "observation and action. shared/unshared: one actor/critic for the four fingers, or one each.", ""]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> None:
    """Parse the arguments and run the chosen stages."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stage", choices=["all", "train", "eval", "summary", "table"], default="all",
                   help="table: summary.json and table.md from the copies in --results (nothing trained, evaluated or copied)")
    p.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--limit", type=int, default=None, help="first N test objects only (smoke runs)")
    p.add_argument("--train-jobs", type=int, default=2)
    p.add_argument("--eval-workers", type=int, default=2)
    p.add_argument("--runs", default=str(ROOT / "runs" / "multiagent"))
    p.add_argument("--results", default=str(ROOT / "results" / "multiagent-ablation"))
    p.add_argument("--sac-results", default=str(ROOT / "results" / "paper-reproduction"), help="where the SAC/baseline summary is")
    p.add_argument("--log-dir", default=str(ROOT / "runs" / "multiagent" / "logs"))
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    args.recipes = recipes(args)
    args.planner = next(iter(args.recipes.values())).task.planner  # the training runs' and the evaluations'
    t0 = time.perf_counter()
    if args.stage in ("all", "train"):
        stage_train(args)
    if args.stage in ("all", "eval"):
        stage_eval(args)
    if args.stage in ("all", "eval", "summary", "table"):
        stage_summary(args)
    print(f"[ablate] done in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
