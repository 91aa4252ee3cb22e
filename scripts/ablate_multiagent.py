"""Multi-agent ablation (issue 6): MASAC / ISAC × finger parameter sharing on/off × seeds.  Resumable.

1. train every variant × seed (default seeds 0 1 2, 2×10^4 steps) with ``multifinger train --algo
   masac|isac --share-fingers|--no-share-fingers``: finished runs are skipped, runs with a checkpoint
   resumed, the rest started — ``--train-jobs`` at a time, each in its own process
   (log: ``--log-dir``/ma_<variant>_seed<S>.log);
2. evaluate every final policy with the paper's protocol (100 test objects × 5 repetitions, the
   episode seeds of the SAC and baseline evaluations; each evaluation resumes where it stopped);
3. write ``<results>/summary.json`` and ``<results>/table.md``: per variant the pooled success with a
   95 % bootstrap CI over objects, every seed, training wall-clock; the baseline and single-agent
   SAC rows come from ``<sac-results>/summary.json`` when it exists for the same protocol, and paired
   differences from their per-episode files when those exist too.

    python scripts/ablate_multiagent.py                          # everything (hours: see docs/multiagent.md)
    python scripts/ablate_multiagent.py --stage summary          # re-tabulate what exists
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
sys.path.insert(0, str(ROOT / "scripts"))

import reproduce_paper as rp  # noqa: E402  (bootstrap CIs, atomic JSON, record and file copies)

VARIANTS: dict[str, tuple[str, bool]] = {  # name → (algo, share_fingers)
    "masac_shared": ("masac", True),
    "masac_unshared": ("masac", False),
    "isac_shared": ("isac", True),
    "isac_unshared": ("isac", False),
}


# ------------------------------------------------------------------ 1. training
def train_cmd(args: argparse.Namespace, variant: str, seed: int, out: Path, resume: bool) -> list[str]:
    """The ``multifinger train`` command line of one variant and seed."""
    algo, share = VARIANTS[variant]
    cmd = [sys.executable, "-m", "multifinger.cli", "train", "--algo", algo,
           "--share-fingers" if share else "--no-share-fingers", "--seed", str(seed), "--steps", str(args.steps),
           "--planner", args.planner, "--out", str(out), "--no-progress"]
    for flag, value in (("--action-mode", args.action_mode), ("--kt-scale", args.kt_scale),
                        ("--reward-w2", args.reward_w2)):
        if value is not None:
            cmd += [flag, str(value)]
    return cmd + (["--resume"] if resume else [])


def stage_train(args: argparse.Namespace) -> None:
    """Train every variant × seed that is not finished, ``--train-jobs`` processes at a time."""
    from agents.masac import CHECKPOINT_NAME, run_finished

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
    rp.run_jobs(jobs, args.train_jobs, poll_s=2.0)


# ------------------------------------------------------------------ 2. evaluation
def eval_spec(args: argparse.Namespace, variant: str, ckpt: Path):
    """The evaluation spec of one final policy (the paper's protocol unless --limit/--repeats)."""
    from agents.evaluation import EvalSpec
    from agents.learned import checkpoint_task_overrides

    return EvalSpec(policy=VARIANTS[variant][0], split="test", repeats=args.repeats, limit=args.limit, base_seed=0,
                    planner=args.planner, policy_kwargs={"checkpoint": str(ckpt.resolve())},
                    task_overrides=checkpoint_task_overrides(ckpt))  # the run's own episode settings


def _suffix(args: argparse.Namespace) -> str:
    return "" if args.limit is None and args.repeats == 5 else f"_l{args.limit}_r{args.repeats}"


def eval_dir(args: argparse.Namespace, variant: str, seed: int) -> Path:
    """Where one seed's evaluation lives (runs of another length than 2×10^4 steps get their own folder)."""
    steps = "" if args.steps == 20_000 else f"_s{args.steps}"
    return Path(args.runs) / "eval" / f"{variant}_seed{seed}{steps}{_suffix(args)}"


def stage_eval(args: argparse.Namespace) -> None:
    """Evaluate every trained seed of every variant (each evaluation resumes where it stopped)."""
    from agents.evaluation import evaluate
    from agents.masac import FINAL_NAME

    n_eps = rp._n_episodes(args)
    for v in args.variants:
        for s in args.seeds:
            ckpt = Path(args.runs) / v / f"seed{s}" / FINAL_NAME
            if not ckpt.exists():
                print(f"[eval] {v} seed {s}: no {ckpt}, skipped")
                continue
            spec, out = eval_spec(args, v, ckpt), eval_dir(args, v, s)
            done = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
            if done.get("spec_key") == spec.key() and done.get("episodes") == n_eps:
                print(f"[eval] {v} seed {s}: done ({out})")
                continue
            print(f"[eval] {v} seed {s} → {out}", flush=True)
            r = evaluate(spec, out, workers=args.eval_workers, progress=not args.no_progress)
            print(f"[eval] {v} seed {s}: success {100 * r['mean_success']:.1f}%  wall {r.get('wall_s')} s", flush=True)


# ------------------------------------------------------------------ 3. summary
def _merge(groups: list[dict[int, list[float]]]) -> dict[int, list[float]]:
    out: dict[int, list[float]] = {}
    for g in groups:
        for k, v in g.items():
            out.setdefault(k, []).extend(v)
    return out


def reference_rows(args: argparse.Namespace) -> tuple[dict, dict[str, dict[int, list[float]]]]:
    """Baseline and SAC entries of ``<sac-results>/summary.json`` (same protocol only) and their per-object records."""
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
    recs: dict[str, dict[int, list[float]]] = {}
    suffix = _suffix(args)
    base = rp._records(Path(args.sac_results) / f"eval_baseline{suffix}")
    if base:
        recs["baseline"] = rp.per_object(base)
    sac = [rp.per_object(r) for seed in s.get("seeds", []) if
           (r := rp._records(Path(args.sac_results) / f"eval_sac_{s.get('tag', 'paper')}_seed{seed}{suffix}"))]
    if sac:
        recs["sac"] = _merge(sac)
    return rows, recs


def stage_summary(args: argparse.Namespace) -> dict:
    """Write ``summary.json`` and ``table.md`` into ``--results`` and copy the small files there."""
    res = Path(args.results)
    res.mkdir(parents=True, exist_ok=True)
    refs, ref_recs = reference_rows(args)
    out: dict = {"steps": args.steps, "seeds": args.seeds, "repeats": args.repeats, "limit": args.limit,
                 "planner": args.planner, "reference": refs, "variants": {}}
    for v in args.variants:
        algo, share = VARIANTS[v]
        entry: dict = {"algo": algo, "share_fingers": share, "runs": {}}
        groups = []
        for s in args.seeds:
            rd, ed = Path(args.runs) / v / f"seed{s}", eval_dir(args, v, s)
            run: dict = {}
            if (rd / "summary.json").exists():
                ts = json.loads((rd / "summary.json").read_text())
                run.update(train_steps=ts["steps"], train_wall_s=ts["wall_s"], train_steps_per_s=ts["steps_per_s"])
                rp._copy_train(rd, res / f"train_{v}_seed{s}")
            recs = rp._records(ed)
            if recs:
                es = json.loads((ed / "summary.json").read_text()) if (ed / "summary.json").exists() else {}
                g = rp.per_object(recs)
                groups.append(g)
                run.update(episodes=len(recs), mean_success=float(np.mean([r["success"] for r in recs])),
                           ci95_bootstrap_objects=rp.boot_mean_ci([g]), failure_reasons=es.get("failure_reasons"),
                           eval_wall_s=es.get("wall_s"), eval_workers=es.get("workers"))
                rp._copy(ed, res / f"eval_{ed.name}")
            entry["runs"][str(s)] = run
        if groups:
            allrec = [x for g in groups for vals in g.values() for x in vals]
            seed_means = [r["mean_success"] for r in entry["runs"].values() if "mean_success" in r]
            walls = [r["train_wall_s"] for r in entry["runs"].values() if "train_wall_s" in r]
            entry["pooled"] = {"seeds_evaluated": len(groups), "episodes": len(allrec),
                               "mean_success": float(np.mean(allrec)),
                               "ci95_bootstrap_objects": rp.boot_mean_ci(groups),
                               "seed_mean_std": [float(np.mean(seed_means)),
                                                 float(np.std(seed_means, ddof=1)) if len(seed_means) > 1 else 0.0],
                               "train_wall_s_mean": float(np.mean(walls)) if walls else None}
            for name, recs in ref_recs.items():  # paired over objects (same objects and episode seeds)
                d, lo, hi = rp.boot_diff_ci(groups, recs)
                entry["pooled"][f"minus_{name}"] = {"mean": d, "ci_lo": lo, "ci_hi": hi}
        out["variants"][v] = entry
    rp._atomic_json(res / "summary.json", out)
    table = render_table(out)
    (res / "table.md").write_text(table)
    print(table)
    return out


def _diff(p: dict, name: str) -> str:
    d = p.get(f"minus_{name}")
    return "—" if not d else f"{100 * d['mean']:+.1f} [{100 * d['ci_lo']:+.1f}, {100 * d['ci_hi']:+.1f}]"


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
        lines.append(f"| baseline synergy | — | {b['episodes']} | {rp._pct(b['mean_success'])} | "
                     f"{rp._ci(b['ci95_bootstrap_objects'])} | | | — | — |")
    if "sac" in ref:
        a = ref["sac"]
        lines.append(f"| SAC (single agent) | {a['seeds_evaluated']} | {a['episodes']} | "
                     f"{rp._pct(a['mean_success'])} | "
                     f"{rp._ci(a['ci95_bootstrap_objects'])} | | | | |")
    for v, e in s["variants"].items():
        p = e.get("pooled")
        walls = [r["train_wall_s"] for r in e["runs"].values() if "train_wall_s" in r]
        rates = [r["train_steps_per_s"] for r in e["runs"].values() if r.get("train_steps_per_s")]
        wall = f"{np.mean(walls) / 60:.1f} min" if walls else "—"
        rate = f"{np.mean(rates):.1f}" if rates else "—"
        if p:
            lines.append(f"| **{v}** | {p['seeds_evaluated']} | {p['episodes']} | **{rp._pct(p['mean_success'])}** "
                         f"(seed mean ± sd {rp._pct(p['seed_mean_std'][0])} ± {rp._pct(p['seed_mean_std'][1])}) | "
                         f"{rp._ci(p['ci95_bootstrap_objects'])} | {_diff(p, 'baseline')} | {_diff(p, 'sac')} | "
                         f"{wall} | {rate} |")
        else:
            lines.append(f"| {v} | — | — | not evaluated | | | | {wall} | {rate} |")
        for seed, r in e["runs"].items():
            if "mean_success" in r:
                lines.append(f"| &nbsp;&nbsp;{v} seed {seed} | 1 | {r['episodes']} | {rp._pct(r['mean_success'])} | "
                             f"{rp._ci(r['ci95_bootstrap_objects'])} | | | {r.get('train_wall_s', '—')} s | "
                             f"{r.get('train_steps_per_s', '—')} |")
    lines += ["", "MASAC: critics on the global state S and the joint action; ISAC: each agent's critic on its own "
              "observation and action. shared/unshared: one actor/critic for the four fingers, or one each.", ""]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> None:
    """Parse the arguments and run the chosen stages."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stage", choices=["all", "train", "eval", "summary"], default="all")
    p.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--planner", default="ggcnn", choices=["ggcnn", "geometric"])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--limit", type=int, default=None, help="first N test objects only (smoke runs)")
    p.add_argument("--action-mode", choices=["absolute", "residual"], default=None,
                   help="training action map (default absolute = paper Eq. 8; see multifinger.task.ResidualConfig)")
    p.add_argument("--kt-scale", type=float, default=None, help="factor on κ, τ inside the networks")
    p.add_argument("--reward-w2", type=float, default=None, help="w2 of Eq. 9 per metre (training only)")
    p.add_argument("--train-jobs", type=int, default=2)
    p.add_argument("--eval-workers", type=int, default=2)
    p.add_argument("--runs", default=str(ROOT / "runs" / "multiagent"))
    p.add_argument("--results", default=str(ROOT / "results" / "multiagent"))
    p.add_argument("--sac-results", default=str(ROOT / "results" / "sac"), help="where the SAC/baseline summary is")
    p.add_argument("--log-dir", default=str(ROOT / "runs" / "multiagent" / "logs"))
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    if args.stage in ("all", "train"):
        stage_train(args)
    if args.stage in ("all", "eval"):
        stage_eval(args)
    if args.stage in ("all", "eval", "summary"):
        stage_summary(args)
    print(f"[ablate] done in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
