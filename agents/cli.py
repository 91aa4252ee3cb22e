"""Sub-commands of ``multifinger`` that run policies: evaluate, quickstart (and train, added by the RL modules)."""

from __future__ import annotations

import argparse
import json


def _evaluate(args: argparse.Namespace) -> None:
    from agents.evaluation import EvalSpec, evaluate

    kwargs, overrides = parse_key_values(args.policy_arg, "--policy-arg"), parse_key_values(args.task_set, "--task-set")
    if args.checkpoint:
        from agents.learned import checkpoint_task_overrides

        kwargs["checkpoint"] = args.checkpoint
        overrides = {**checkpoint_task_overrides(args.checkpoint), **overrides}  # the run's own episode settings
    spec = EvalSpec(policy=args.policy, split=args.split, repeats=args.repeats, limit=args.limit,
                    base_seed=args.seed, planner=args.planner, policy_kwargs=kwargs, task_overrides=overrides)
    if overrides:
        print(f"episode settings (the checkpoint's training run, then --task-set): {overrides}")
    summary = evaluate(spec, args.out, workers=args.workers)
    _print_summary(summary)


def parse_key_values(items: list[str] | None, flag: str) -> dict:
    """``["k=v", ...]`` → ``{k: v}``; values are read as JSON when they parse (numbers, booleans), else as text."""
    out = {}
    for item in items or []:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"multifinger: {flag} expects KEY=VALUE, got {item!r}")
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            out[key] = raw
    return out


def _print_summary(summary: dict) -> None:
    lo, hi = summary["ci95_bootstrap_objects"] or (float("nan"), float("nan"))
    print(f"policy {summary['policy']}  split {summary['split']}  episodes {summary['episodes']}  "
          f"success {100 * summary['mean_success']:.1f}%  95% CI [{100 * lo:.1f}, {100 * hi:.1f}]")
    print("failure reasons:", summary["failure_reasons"])
    print(json.dumps(summary))


def _quickstart(args: argparse.Namespace) -> None:
    from agents.evaluation import EvalSpec, evaluate

    spec = EvalSpec(policy="baseline", split="test", repeats=1, limit=args.limit, planner=args.planner)
    print(f"quickstart: the paper's baseline synergy on the first {args.limit} test objects, one repetition")
    _print_summary(evaluate(spec, args.out, workers=1))
    print(f"episode records: {args.out}/episodes.jsonl   summary: {args.out}/summary.json")


def register(sub) -> None:
    """Add this module's sub-commands to the ``multifinger`` parser."""
    from agents.evaluation import SPLITS

    e = sub.add_parser("evaluate", help="the paper's test protocol for a policy")
    e.add_argument("--policy", required=True, help="baseline | random | sac | masac | isac")
    e.add_argument("--split", default="test", choices=list(SPLITS))
    e.add_argument("--repeats", type=int, default=5, help="repetitions with different seeds (paper: 5)")
    e.add_argument("--limit", type=int, default=None, help="only the first N objects of the split")
    e.add_argument("--workers", type=int, default=1, help="parallel worker processes")
    e.add_argument("--seed", type=int, default=0, help="base seed of the repetitions")
    e.add_argument("--planner", default="ggcnn", choices=["ggcnn", "geometric"])
    e.add_argument("--checkpoint", default=None, help="checkpoint of a learned policy")
    e.add_argument("--policy-arg", action="append", metavar="KEY=VALUE",
                   help="keyword argument of the policy, e.g. close_command_rad=0.4 for the baseline (repeatable)")
    e.add_argument("--task-set", action="append", metavar="KEY=VALUE",
                   help="episode setting, dotted for nested ones, e.g. residual.latch_pose=false (repeatable)")
    e.add_argument("--out", required=True, help="output folder (resumes a matching evaluation)")
    e.set_defaults(func=_evaluate)

    from agents import train_cli  # `multifinger train` lives with the RL code

    train_cli.register(sub)

    q = sub.add_parser("quickstart", help="a few-minute run of the main job on defaults")
    q.add_argument("--limit", type=int, default=10)
    q.add_argument("--planner", default="ggcnn", choices=["ggcnn", "geometric"])
    q.add_argument("--out", default="runs/quickstart")
    q.set_defaults(func=_quickstart)
