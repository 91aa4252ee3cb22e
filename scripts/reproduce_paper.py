"""Reproduce the paper's SAC vs baseline result (Sec. IV-B, V): train, evaluate, tabulate.  Resumable.

1. train SAC for each seed (default 0, 1, 2; 2×10^4 steps) with ``multifinger train --config FILE --seed S
   --steps N``, the recipe FILE being ``configs/paper-sac.yaml`` (the paper's settings) unless ``--config``
   names another: finished runs are skipped, runs with a checkpoint are resumed, the rest started —
   ``--train-jobs`` at a time, each in its own process (log: ``--log-dir``/sac_<tag>_seed<S>.log);
2. evaluate every seed's final policy with the paper's protocol (100 test objects × 5 repetitions)
   and the baseline synergy on the same objects and episode seeds (the evaluator resumes);
3. copy the small files (CSV logs, per-episode JSONL, summaries) into ``<results>/`` and write their report,
   ``<results>/report/`` (``multifinger report``: the comparison table with paired differences from the
   baseline, training curves, success per object, failure reasons; paper: baseline 43.2 %, SAC 58.4 %).

    python scripts/reproduce_paper.py                      # everything, paper settings
    python scripts/reproduce_paper.py --stage summary      # only copy what exists under --runs and report it
    python scripts/reproduce_paper.py --stage table        # rebuild the report from the copies in --results
    python scripts/reproduce_paper.py --config configs/step-0.2s.yaml --tag dt02   # a variant (own folders)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


PAPER = {"baseline": 0.432, "sac": 0.584}  # paper Sec. V / abstract
PAPER_RECIPE = ROOT / "configs" / "paper-sac.yaml"  # the paper's settings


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


# ------------------------------------------------------------------ 3. report
def stage_summary(args: argparse.Namespace, run_dir: Path) -> dict:
    """Copy the runs' small files into ``--results``, then write the report of ``--results`` into
    ``--results``/report (``multifinger report``: index.html, report.md, table.json, figures/), the baseline
    as the reference; returns the report's table.

    With ``--stage table`` nothing is copied: the report is rebuilt from the records already in ``--results``.
    """
    from agents.recipes import EVAL_FILES, TRAIN_FILES, copy_files, protocol_suffix
    from agents.report import TABLE_HEADER, build_report, markdown_table, table_cells

    res = Path(args.results)
    res.mkdir(parents=True, exist_ok=True)
    screen = protocol_suffix(args.limit, args.repeats)
    if args.stage != "table":
        for s in args.seeds:
            if (run_dir / f"seed{s}" / "summary.json").exists():
                copy_files(run_dir / f"seed{s}", res / f"train_{args.tag}_seed{s}", TRAIN_FILES)
        for name in [f"sac_{args.tag}_seed{s}" for s in args.seeds] + ["baseline"]:
            src = _eval_dir(args, name)
            if (src / "episodes.jsonl").exists():
                copy_files(src, res / f"eval_{src.name}", EVAL_FILES)
    # a screening run pairs with the full baseline's episodes of the same objects and repetitions
    reference = next((n for n in ("baseline", f"baseline{screen}") if (res / f"eval_{n}" / "episodes.jsonl").exists()), None)
    table = build_report([res], res / "report", reference=reference, media=False,
                         title="SAC and the baseline synergy on the paper's protocol")
    print(markdown_table(TABLE_HEADER, [table_cells(e, table["reference"]) for e in table["rows"]]))
    print(f"paper (Sec. V): baseline {100 * PAPER['baseline']:.1f} %, SAC {100 * PAPER['sac']:.1f} %; "
          f"report: {res / 'report' / 'index.html'}")
    return table


# ------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> None:
    """Parse the arguments and run the chosen stages."""
    from agents.train_cli import config_file

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stage", choices=["all", "train", "eval", "summary", "table"], default="all",
                   help="table: the report from the copies in --results (nothing trained, evaluated or copied)")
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
