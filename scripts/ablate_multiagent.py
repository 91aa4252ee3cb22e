"""Multi-agent ablation: MASAC / ISAC × finger parameter sharing on/off × seeds.  Resumable.

1. train every variant × seed (default seeds 0 1 2, 2×10^4 steps) with ``multifinger train --config
   configs/paper-<masac|isac>[-unshared].yaml --seed S --steps N``: finished runs are skipped, runs with a
   checkpoint resumed, the rest started — ``--train-jobs`` at a time, each in its own process
   (log: ``--log-dir``/ma_<variant>_seed<S>.log);
2. evaluate every final policy with the paper's protocol (100 test objects × 5 repetitions, the
   episode seeds of the SAC and baseline evaluations; each evaluation resumes where it stopped);
3. copy the small files into ``<results>/`` and write the report of them and of ``<sac-results>/`` (the
   baseline and single-agent SAC rows), ``<results>/report/`` (``multifinger report``): per variant the pooled
   success with a 95 % bootstrap CI over objects, every seed, the paired difference from ``--reference``
   (single-agent SAC) on the same episodes, training curves, success per object, failure reasons.

    python scripts/ablate_multiagent.py                          # everything (hours: see docs/multiagent.md)
    python scripts/ablate_multiagent.py --stage summary          # only copy what exists under --runs and report it
    python scripts/ablate_multiagent.py --stage table            # rebuild the report from the copies in --results
    python scripts/ablate_multiagent.py --set loss=fused --runs runs/ma-fused --results runs/ma-fused/results
                                                                 # the same losses at a third of the cost a step
    python scripts/ablate_multiagent.py --variants masac_shared --seeds 0 --steps 200 --limit 1 --repeats 1 \\
        --runs runs/scratch/ma_smoke --results runs/scratch/ma_smoke/results    # a smoke test
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


VARIANTS: dict[str, Path] = {  # name → its recipe (algorithm and finger sharing)
    "masac_shared": ROOT / "configs" / "paper-masac.yaml",
    "masac_unshared": ROOT / "configs" / "paper-masac-unshared.yaml",
    "isac_shared": ROOT / "configs" / "paper-isac.yaml",
    "isac_unshared": ROOT / "configs" / "paper-isac-unshared.yaml",
}


# ------------------------------------------------------------------ 1. training
def train_argv(args: argparse.Namespace, variant: str, seed: int, out: Path, resume: bool) -> list[str]:
    """The ``multifinger train`` options of one variant and seed: its recipe file, the seed, the budget, the folder."""
    settings = [a for kv in args.set for a in ("--set", kv)]
    return ["--config", str(VARIANTS[variant]), *settings, "--seed", str(seed), "--steps", str(args.steps),
            "--out", str(out), "--no-progress"] + (["--resume"] if resume else [])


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


# ------------------------------------------------------------------ 3. report
def stage_summary(args: argparse.Namespace) -> dict:
    """Copy the runs' small files into ``--results``, then write the report of ``--results`` and ``--sac-results``
    (the baseline and single-agent SAC) into ``--results``/report (``multifinger report``), ``--reference`` as the
    reference; returns the report's table.

    With ``--stage table`` nothing is copied: the report is rebuilt from the records already in ``--results``.
    """
    from agents.recipes import EVAL_FILES, TRAIN_FILES, copy_files
    from agents.report import TABLE_HEADER, build_report, markdown_table, table_cells

    res = Path(args.results)
    res.mkdir(parents=True, exist_ok=True)
    if args.stage != "table":
        for v in args.variants:
            for s in args.seeds:
                rd, ed = Path(args.runs) / v / f"seed{s}", eval_dir(args, v, s)
                if (rd / "summary.json").exists():
                    copy_files(rd, res / f"train_{v}_seed{s}", TRAIN_FILES)
                if (ed / "episodes.jsonl").exists():
                    copy_files(ed, res / f"eval_{ed.name}", EVAL_FILES)
    paths, reference = [res], args.reference
    if Path(args.sac_results).is_dir():
        paths.append(Path(args.sac_results))
    else:
        print(f"[report] no {args.sac_results}: the report has no baseline and SAC rows and no reference")
        reference = None
    table = build_report(paths, res / "report", reference=reference, media=False,
                         title="Multi-agent ablation: MASAC / ISAC × finger sharing")
    print(markdown_table(TABLE_HEADER, [table_cells(e, table["reference"]) for e in table["rows"]]))
    print("MASAC: critics on the global state S and the joint action; ISAC: each agent's critic on its own "
          "observation and action. shared/unshared: one actor/critic for the four fingers, or one each.")
    print(f"report: {res / 'report' / 'index.html'}")
    return table


# ------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> None:
    """Parse the arguments and run the chosen stages."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stage", choices=["all", "train", "eval", "summary", "table"], default="all",
                   help="table: the report from the copies in --results (nothing trained, evaluated or copied)")
    p.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--limit", type=int, default=None, help="first N test objects only (smoke runs)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a setting of every variant's training run besides its recipe (multifinger train --set), "
                        "e.g. loss=fused; give runs made so their own --runs and --results")
    p.add_argument("--train-jobs", type=int, default=2)
    p.add_argument("--eval-workers", type=int, default=2)
    p.add_argument("--runs", default=str(ROOT / "runs" / "multiagent"))
    p.add_argument("--results", default=str(ROOT / "results" / "multiagent-ablation"))
    p.add_argument("--sac-results", default=str(ROOT / "results" / "paper-reproduction"),
                   help="the baseline and single-agent SAC records (scripts/reproduce_paper.py's --results)")
    p.add_argument("--reference", default="sac_paper",
                   help="the report's reference row (by name, e.g. baseline): the others' paired differences are from it")
    p.add_argument("--log-dir", default=str(ROOT / "runs" / "multiagent" / "logs"))
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    try:
        args.recipes = recipes(args)
    except ValueError as e:  # a bad --set: one line, exit status 2
        p.error(str(e))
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
