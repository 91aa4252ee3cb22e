"""Reproduce the paper's SAC vs baseline result (Sec. IV-B, V): train, evaluate, tabulate.  Resumable.

1. train SAC for each seed (default 0, 1, 2; 2×10^4 steps) with ``multifinger train --config FILE --seed S
   --steps N``, the recipe FILE being ``configs/paper-sac.yaml`` (the paper's settings) unless ``--config``
   names another: finished runs are skipped, runs with a checkpoint are resumed, the rest started —
   ``--train-jobs`` at a time, each in its own process (log: ``--log-dir``/sac_<tag>_seed<S>.log);
2. evaluate every seed's final policy with the paper's protocol (100 test objects × 5 repetitions)
   and the baseline synergy on the same objects and episode seeds (the evaluator resumes);
3. write ``<results>/summary.json`` and ``<results>/table.md`` (paper: baseline 43.2 %, SAC 58.4 %),
   and copy the small files (CSV logs, per-episode JSONL, summaries) into ``<results>/``.

    python scripts/reproduce_paper.py                      # everything, paper settings
    python scripts/reproduce_paper.py --stage summary      # only re-tabulate what exists under --runs
    python scripts/reproduce_paper.py --stage table        # re-tabulate the copies in --results (no runs needed)
    python scripts/reproduce_paper.py --config configs/step-0.2s.yaml --tag dt02   # a variant (own folders)
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from multifinger import stats  # noqa: E402

PAPER = {"baseline": 0.432, "sac": 0.584}  # paper Sec. V / abstract
PAPER_RECIPE = ROOT / "configs" / "paper-sac.yaml"  # the paper's settings


def _sha256(path: Path) -> str | None:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16] if path.exists() else None


# ------------------------------------------------------------------ 1. training
def train_argv(args: argparse.Namespace, seed: int, out: Path, resume: bool) -> list[str]:
    """The ``multifinger train`` options of one seed: the recipe file, the seed, the budget, the run folder."""
    return ["--config", args.config, "--seed", str(seed), "--steps", str(args.steps), "--out", str(out),
            "--no-progress"] + (["--resume"] if resume else [])


def train_cmd(args: argparse.Namespace, seed: int, out: Path, resume: bool) -> list[str]:
    """The ``multifinger train`` command line of one seed."""
    return [sys.executable, "-m", "agents.cli", "train", *train_argv(args, seed, out, resume)]


def recipe(args: argparse.Namespace):
    """The run config that the recipe's training command builds (seed aside); it must be a SAC config."""
    from agents.train_cli import build_run_config

    seed = args.seeds[0]
    cfg = build_run_config(train_argv(args, seed, Path(args.runs) / args.tag / f"seed{seed}", False))
    if cfg.algo != "sac":
        raise SystemExit(f"{args.config} is a recipe for {cfg.algo!r}; this script trains and evaluates SAC")
    return cfg


def stage_train(args: argparse.Namespace, run_dir: Path) -> None:
    """Train every seed that is not finished, ``--train-jobs`` processes at a time."""
    from agents.recipes import run_jobs
    from agents.sac import CHECKPOINT_NAME, run_finished

    jobs = []
    for s in args.seeds:
        out = run_dir / f"seed{s}"
        if run_finished(out, args.steps):
            print(f"[train] seed {s}: finished, skipped ({out})")
            continue
        resume = (out / CHECKPOINT_NAME).exists()
        jobs.append((f"seed {s}" + (" (resume)" if resume else ""), train_cmd(args, s, out, resume),
                     Path(args.log_dir or run_dir / "logs") / f"sac_{args.tag}_seed{s}.log"))
    run_jobs(jobs, args.train_jobs, cwd=ROOT)


# ------------------------------------------------------------------ 2. evaluation
def _task_overrides(args: argparse.Namespace) -> dict:
    """The recipe's episode settings that its evaluations take over (``EvalSpec.task_overrides``)."""
    from agents.common import task_overrides_from_config

    return task_overrides_from_config(args.recipe.to_dict())


def baseline_spec(args: argparse.Namespace):
    """The baseline's evaluation spec (the paper's protocol)."""
    from agents.evaluation import EvalSpec

    return EvalSpec(policy="baseline", split="test", repeats=args.repeats, limit=args.limit, base_seed=0,
                    planner=args.planner)


def sac_spec(args: argparse.Namespace, ckpt: Path):
    """One SAC seed's evaluation spec; its episode settings are the training run's."""
    from agents.evaluation import EvalSpec
    from agents.learned import checkpoint_task_overrides

    overrides = checkpoint_task_overrides(ckpt)  # the run's own episode settings
    if overrides != _task_overrides(args):
        raise SystemExit(f"{ckpt} was trained with episode settings {overrides}, but {args.config} has "
                         f"{_task_overrides(args)}; pass the run's --config")
    return EvalSpec(policy="sac", split="test", repeats=args.repeats, limit=args.limit, base_seed=0,
                    planner=args.planner, policy_kwargs={"checkpoint": str(ckpt.resolve())},
                    task_overrides=overrides)


def _eval_dir(args: argparse.Namespace, name: str) -> Path:
    """Where the evaluation ``name`` of this protocol runs (``--runs``/eval/NAME[_lL_rR])."""
    from agents.recipes import protocol_suffix

    return Path(args.runs) / "eval" / f"{name}{protocol_suffix(args.limit, args.repeats)}"


def stage_eval(args: argparse.Namespace, run_dir: Path) -> None:
    """Evaluate every trained seed and the baseline (each resumes where it stopped)."""
    from agents.evaluation import evaluate
    from agents.sac import FINAL_NAME

    jobs = []
    for s in args.seeds:
        ckpt = run_dir / f"seed{s}" / FINAL_NAME
        if not ckpt.exists():
            print(f"[eval] seed {s}: no {ckpt}, skipped")
            continue
        jobs.append((f"sac_{args.tag}_seed{s}", sac_spec(args, ckpt)))
    if not args.skip_baseline:
        jobs.append(("baseline", baseline_spec(args)))
    for name, spec in jobs:  # a finished evaluation returns its summary unchanged
        out = _eval_dir(args, name)
        print(f"[eval] {name} → {out}", flush=True)
        s = evaluate(spec, out, workers=args.eval_workers, progress=not args.no_progress)
        print(f"[eval] {name}: success {100 * s['mean_success']:.1f}%  wall {s.get('wall_s')} s", flush=True)


# ------------------------------------------------------------------ 3. summary
def _sources(args: argparse.Namespace, run_dir: Path) -> tuple:
    """``(eval folder of NAME, train folder of seed S)`` functions: the runs, or their copies in ``--results`` for ``--stage table``."""
    res = Path(args.results)
    if args.stage == "table":
        return (lambda name: res / f"eval_{_eval_dir(args, name).name}"), (lambda s: res / f"train_{args.tag}_seed{s}")
    return (lambda name: _eval_dir(args, name)), (lambda s: run_dir / f"seed{s}")


def _json(path: Path) -> dict:
    return json.loads(path.read_text()) if path.exists() else {}


def stage_summary(args: argparse.Namespace, run_dir: Path) -> dict:
    """Write ``summary.json`` and ``table.md`` into ``--results`` and copy the small files there.

    With ``--stage table`` the records are read from those copies instead and nothing is copied.
    """
    from agents.recipes import EVAL_FILES, copy_files, protocol_suffix, run_entry
    from multifinger.atomic import atomic_write_json, atomic_write_text
    from multifinger.reward import RewardConfig

    res = Path(args.results)
    res.mkdir(parents=True, exist_ok=True)
    copy = args.stage != "table"
    cfg = args.recipe
    w2 = cfg.task.reward.w2
    eval_src, train_src = _sources(args, run_dir)
    base_dir = eval_src("baseline")
    base = stats.read_records(base_dir / "episodes.jsonl")
    screen = protocol_suffix(args.limit, args.repeats)
    if not base and screen:
        # a screening run: the full baseline evaluation's first repetitions use the very same episode seeds
        full = res / "eval_baseline" if args.stage == "table" else Path(args.runs) / "eval" / "baseline"
        ids = None
        if args.limit is not None:
            from multifinger.objects import load_split

            ids = {e.object_id for e in load_split("test")[: args.limit]}
        base = [r for r in stats.read_records(full / "episodes.jsonl")
                if r["repeat"] < args.repeats and (ids is None or r["object_id"] in ids)]
        if base:
            base_dir = full
    base_table = stats.success_table(base)
    sac_runs = []
    out: dict = {"tag": args.tag, "planner": args.planner, "steps": args.steps, "seeds": args.seeds,
                 "repeats": args.repeats, "limit": args.limit, "task_overrides": _task_overrides(args),
                 "reward_scale": cfg.reward_scale, "reward_w2_per_m": None if w2 == RewardConfig().w2 else w2,
                 "kt_scale": cfg.kt_scale, "phi_residual_rad": cfg.task.phi_residual_rad, "paper": PAPER,
                 "ggcnn_weights_sha256_16": _sha256(ROOT / "multifinger/vision/weights/ggcnn_sim.pt"), "runs": {}}
    if base:
        bs = _json(base_dir / "summary.json")
        out["baseline"] = {**stats.success_summary(base), "eval_wall_s": bs.get("wall_s"), "eval_workers": bs.get("workers")}
        if copy:
            copy_files(base_dir, res / f"eval_{base_dir.name}", EVAL_FILES)
    for s in args.seeds:
        rd, ed = train_src(s), eval_src(f"sac_{args.tag}_seed{s}")
        entry, recs = run_entry(rd, ed, res / f"train_{args.tag}_seed{s}" if copy else None,
                                res / f"eval_{ed.name}" if copy else None)
        if recs:
            sac_runs.append(recs)
            entry["mean_agent_steps"] = float(np.mean([r["agent_steps"] for r in recs]))
            if base:
                entry["minus_baseline"] = _paired(stats.success_table(recs), base_table)
        out["runs"][str(s)] = entry
    if sac_runs:
        pooled = stats.pool_seeds(sac_runs)
        seed_means = [e["mean_success"] for e in out["runs"].values() if "mean_success" in e]
        out["sac"] = {"seeds_evaluated": len(sac_runs), "episodes": sum(map(len, sac_runs)),
                      "mean_success": stats.mean_success([r for rs in sac_runs for r in rs]),
                      "seed_mean_std": list(stats.seed_spread(seed_means)),
                      "ci95_bootstrap_objects": stats.table_ci(pooled)}
        if base:
            d = _paired(pooled, base_table)
            out["sac_minus_baseline"] = {**d, "target_met": bool(d["mean"] >= 0.10 and d["ci_lo"] > 0 and
                                                                 out["sac"]["ci95_bootstrap_objects"][0] >
                                                                 out["baseline"]["ci95_bootstrap_objects"][1])}
    name = "summary.json" if args.tag == "paper" and not screen else f"summary_{args.tag}{screen}.json"
    atomic_write_json(res / name, out)
    table = render_table(out)
    atomic_write_text(res / ("table.md" if args.tag == "paper" and not screen else f"table_{args.tag}{screen}.md"), table)
    print(table)
    return out


def _paired(a, b) -> dict:
    return dict(zip(("mean", "ci_lo", "ci_hi"), stats.paired_diff_ci(a, b)))


def render_table(s: dict) -> str:
    """The markdown table of one summary."""
    lines = [f"# SAC vs baseline — tag `{s['tag']}`, planner {s['planner']}, {s['steps']} steps, "
             f"test split × {s['repeats']} repetitions" + (f", first {s['limit']} objects" if s['limit'] else ""),
             "", f"task overrides: {s['task_overrides'] or 'none'}; reward scale {s['reward_scale']}; "
             f"w2 per m: {s.get('reward_w2_per_m') or 'default (1)'}; κ/τ factor in the nets: {s.get('kt_scale', 1.0)}; "
             f"φ residual: {s.get('phi_residual_rad') or 'none (Eq. 8 absolute)'}", "",
             "| policy | episodes | success % (ours) | 95 % CI (bootstrap over objects) | paper % | train wall-clock | eval wall-clock |",
             "|---|---|---|---|---|---|---|"]
    b = s.get("baseline")
    if b:
        lines.append(f"| baseline synergy | {b['episodes']} | {stats.fmt_pct(b['mean_success'])} | {stats.fmt_ci(b['ci95_bootstrap_objects'])} | "
                     f"{stats.fmt_pct(PAPER['baseline'])} | — | {b.get('eval_wall_s')} s ({b.get('eval_workers')} workers) |")
    for seed, e in s["runs"].items():
        if "mean_success" in e or "train_wall_s" in e:
            lines.append(f"| SAC seed {seed} | {e.get('episodes', '—')} | {stats.fmt_pct(e.get('mean_success'))} | "
                         f"{stats.fmt_ci(e.get('ci95_bootstrap_objects'))} | | {e.get('train_wall_s', '—')} s | "
                         f"{e.get('eval_wall_s', '—')} s ({e.get('eval_workers', '—')} workers) |")
    if "sac" in s:
        a = s["sac"]
        lines.append(f"| **SAC, {a['seeds_evaluated']} seeds pooled** | {a['episodes']} | **{stats.fmt_pct(a['mean_success'])}** "
                     f"(seed mean ± sd {stats.fmt_pct(a['seed_mean_std'][0])} ± {stats.fmt_pct(a['seed_mean_std'][1])}) | "
                     f"{stats.fmt_ci(a['ci95_bootstrap_objects'])} | {stats.fmt_pct(PAPER['sac'])} | | |")
    if "sac_minus_baseline" in s:
        d = s["sac_minus_baseline"]
        lines += ["", f"SAC − baseline: {100 * d['mean']:+.1f} points, paired 95 % CI [{100 * d['ci_lo']:+.1f}, "
                      f"{100 * d['ci_hi']:+.1f}] (paper: +15.2).  Target (≥ 10 points, CIs apart): "
                      f"{'met' if d['target_met'] else 'NOT met'}."]
    reasons = [("baseline", b.get("failure_reasons") if b else None)] + \
              [(f"SAC seed {k}", e.get("failure_reasons")) for k, e in s["runs"].items()]
    lines += ["", "Failure reasons (episodes):", ""]
    lines += [f"- {n}: {r}" for n, r in reasons if r]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> None:
    """Parse the arguments and run the chosen stages."""
    from agents.train_cli import config_file

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stage", choices=["all", "train", "eval", "summary", "table"], default="all",
                   help="table: summary.json and table.md from the copies in --results (nothing trained, evaluated or copied)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--config", default=str(PAPER_RECIPE), type=lambda text: str(Path(config_file(text)).resolve()),
                   help="the SAC recipe: a run config file (configs/); its planner is the evaluations' too")
    p.add_argument("--tag", default=None, help="name of this configuration (folders and result files; unset: "
                   "'paper' for configs/paper-sac.yaml, else the file's name)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--limit", type=int, default=None, help="first N test objects only (smoke runs)")
    p.add_argument("--train-jobs", type=int, default=2)
    p.add_argument("--eval-workers", type=int, default=2)
    p.add_argument("--skip-baseline", action="store_true")
    p.add_argument("--runs", default=str(ROOT / "runs" / "sac"))
    p.add_argument("--results", default=str(ROOT / "results" / "paper-reproduction"))
    p.add_argument("--log-dir", default=None, help="training logs (default: RUNS/TAG/logs)")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    args.tag = args.tag or ("paper" if Path(args.config).resolve() == PAPER_RECIPE else Path(args.config).stem)
    args.recipe = recipe(args)
    args.planner = args.recipe.task.planner
    run_dir = Path(args.runs) / args.tag
    t0 = time.perf_counter()
    if args.stage in ("all", "train"):
        stage_train(args, run_dir)
    if args.stage in ("all", "eval"):
        stage_eval(args, run_dir)
    if args.stage in ("all", "summary", "eval", "table"):
        stage_summary(args, run_dir)
    print(f"[reproduce] done in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
