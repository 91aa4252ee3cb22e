"""The ``multifinger`` command: one entry point for the researchers' jobs.

:func:`main` builds the whole parser: the simulation core's sub-commands (``bench``, ``lift-test``,
``vision``, from :mod:`multifinger.cli` and :mod:`multifinger.vision.cli`), the ones that run
policies (``evaluate``, ``sweep``, ``quickstart``, here), ``train`` (:mod:`agents.train_cli`), ``report``
(:mod:`agents.report`) and ``episode`` (:mod:`agents.media`).

Bad input ends in one line on stderr naming the value and what was expected, with exit status 2:
argument values are checked by the parser, and a ``ValueError``, ``FileNotFoundError`` or
checkpoint error raised by a command becomes ``multifinger: error: <message>``.  Any other
exception is a bug: one line with its type, exit status 1.  ``multifinger --debug …`` prints the
traceback instead.  Run it as ``multifinger …`` or ``python -m agents.cli …``.
"""

from __future__ import annotations

import argparse
import json
import sys
import traceback
from pathlib import Path

from multifinger import cli as core_cli
from multifinger.cli import (PLANNERS, Parser, existing_file, key_value, non_negative_int, output_folder,
                             parse_key_values, positive_int, task_config_from_overrides)
from multifinger.vision import cli as vision_cli

__all__ = ["build_parser", "main", "parse_key_values", "ray_address", "register"]

# ------------------------------------------------------------------ evaluate
def _evaluate(args: argparse.Namespace) -> None:
    from agents.evaluation import evaluate

    spec = _evaluation_spec(args)
    if spec.task_overrides:
        print(f"episode settings (the checkpoint's training run, then --set): {spec.task_overrides}")
    summary = evaluate(spec, args.out, workers=args.workers, ray_address=args.ray)
    _print_summary(summary)


def _evaluation_spec(args: argparse.Namespace):
    """The :class:`~agents.evaluation.EvalSpec` of ``multifinger evaluate``'s arguments: the policy with its
    keywords, and the episode settings of the checkpoint's training run, then ``--set`` (each checked)."""
    from agents.evaluation import protocol_spec
    from agents.registry import check_policy_args

    kwargs, overrides = parse_key_values(args.policy_arg, "--policy-arg"), parse_key_values(args.set, "--set")
    if "planner" in overrides:
        raise ValueError(f"--set planner={overrides['planner']!r}: the planner of an evaluation is --planner")
    task_config_from_overrides(overrides, planner=args.planner)  # every --set value, checked
    if args.checkpoint:
        kwargs["checkpoint"] = args.checkpoint
    check_policy_args(args.policy, kwargs)  # before the checkpoint is read; evaluate() builds the policy
    return protocol_spec(args.policy, kwargs, overrides, planner=args.planner, split=args.split, repeats=args.repeats,
                         limit=args.limit, base_seed=args.seed)


def ray_address(text: str) -> str:
    """A Ray address: ``local``, ``auto``, ``ray://HOST:PORT`` or ``HOST:PORT`` (:mod:`agents.distributed`)."""
    from agents.distributed import check_address

    try:
        return check_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


RAY_HELP = ("run on Ray: 'local' starts Ray on this machine, 'auto' joins the running cluster, or a head node's "
            "'ray://HOST:PORT' or 'HOST:PORT' (needs the extra: pip install 'multifinger[ray]'; unset: this machine "
            "only)")


# ------------------------------------------------------------------ sweep
def _sweep(args: argparse.Namespace) -> None:
    from agents.sweep import sweep

    sweep(args.config, args.seeds, args.out, with_evaluation=args.evaluate, ray_address=args.ray,
          echo=lambda line: print(line, flush=True))


def _print_summary(summary: dict) -> None:
    lo, hi = summary["ci95_bootstrap_objects"] or (float("nan"), float("nan"))
    print(f"policy {summary['policy']}  split {summary['split']}  episodes {summary['episodes']}  "
          f"success {100 * summary['mean_success']:.1f}%  95% CI [{100 * lo:.1f}, {100 * hi:.1f}]")
    print("failure reasons:", summary["failure_reasons"])
    print(json.dumps(summary))


# ------------------------------------------------------------------ quickstart
def quickstart_specs(limit: int, planner: str = "ggcnn") -> dict:
    """The quickstart's evaluations: the baseline synergy and the shipped policy on the first ``limit`` test objects,
    one repetition, both in the scene the shipped policy was trained in (its ``scene.*`` settings), so that the
    two run the same episodes."""
    from agents.evaluation import protocol_spec
    from agents.learned import PRETRAINED_ACTOR, checkpoint_task_overrides
    from multifinger.config import scene_settings

    scene = scene_settings(checkpoint_task_overrides(PRETRAINED_ACTOR))
    fields = {"planner": planner, "split": "test", "repeats": 1, "limit": limit}
    return {"baseline": protocol_spec("baseline", overrides=scene, **fields), "pretrained": protocol_spec("pretrained", **fields)}


def _quickstart(args: argparse.Namespace) -> None:
    from agents.evaluation import evaluate
    from multifinger.stats import fmt_diff, paired_diff, read_records, success_table

    specs = quickstart_specs(args.limit, args.planner)
    scene = specs["baseline"].task_overrides  # the shipped policy's scene settings, nothing else
    print(f"quickstart: the paper's baseline synergy and the shipped learned policy on the first {args.limit} test "
          "objects, one repetition, the same episodes" + (f", in the shipped policy's scene ({scene})" if scene else ""))
    tables = {}
    for policy, spec in specs.items():
        out = Path(args.out) / policy
        _print_summary(evaluate(spec, out, workers=1))
        tables[policy] = success_table(read_records(out / "episodes.jsonl"))
    print("pretrained − baseline, points (paired 95 % CI over objects):",
          fmt_diff(paired_diff(tables["pretrained"], tables["baseline"])))
    print(f"episode records: {args.out}/<policy>/episodes.jsonl   summaries: {args.out}/<policy>/summary.json")


def _ceiling(args: argparse.Namespace) -> None:
    from agents.ceiling import run_ceiling
    from agents.variants import GRIDS

    settings = parse_key_values(args.set, "--set")
    task_config_from_overrides(settings)  # every --set value, checked before anything runs
    s = run_ceiling(args.out, split=args.split, repeats=args.repeats, limit=args.limit, workers=args.workers,
                    grid=GRIDS[args.grid], variants=args.variants, settings=settings)
    if args.variants:
        for name, v in s["variants"].items():
            print(f"{name}: success {100 * v['mean_success']:.1f}% over {v['episodes']} episodes")
        print(json.dumps({n: v["mean_success"] for n, v in s["variants"].items()}))
        return
    print((Path(args.out) / "summary.md").read_text())
    print(json.dumps({k: s[k] for k in ("synergy", "best_fixed", "ceiling")}))


def _export_actor(args: argparse.Namespace) -> None:
    from agents.common import export_actor

    before = Path(args.checkpoint).stat().st_size
    out = export_actor(args.checkpoint, args.out)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB; the checkpoint: {before / 1e6:.2f} MB)")


def register(sub) -> None:
    """Add ``evaluate``, ``sweep``, ``train``, ``export-actor``, ``report``, ``episode``, ``ceiling`` and
    ``quickstart`` to the ``multifinger`` parser."""
    from agents import media, report, train_cli  # `multifinger train` lives with the RL code; report and episode
    from agents.evaluation import SPLITS
    from agents.registry import policy_names
    from agents.variants import GRIDS

    e = sub.add_parser("evaluate", help="the paper's test protocol for a policy",
                       description="The paper's test protocol (Sec. V) for a policy; resumes a matching --out.")
    e.add_argument("--policy", required=True, help=" | ".join(policy_names()))
    e.add_argument("--split", default="test", choices=list(SPLITS), help="object split")
    e.add_argument("--repeats", type=positive_int, default=5, help="repetitions with different seeds (the paper's protocol: 5)")
    e.add_argument("--limit", type=positive_int, default=None, help="only the first N objects of the split (unset: all)")
    e.add_argument("--workers", type=positive_int, default=1, help="parallel worker processes")
    e.add_argument("--seed", type=non_negative_int, default=0, help="base seed of the repetitions")
    e.add_argument("--planner", default="ggcnn", choices=PLANNERS, help="grasp planner of the episodes")
    e.add_argument("--checkpoint", type=existing_file, default=None,
                   help="checkpoint of a learned policy (needed by sac, masac, isac)")
    e.add_argument("--policy-arg", action="append", type=key_value, metavar="KEY=VALUE",
                   help="keyword argument of the policy, e.g. close_command_rad=0.4 for the baseline (repeatable)")
    e.add_argument("--set", action="append", type=key_value, metavar="KEY=VALUE",
                   help="episode setting of multifinger.task.TaskConfig, dotted for nested ones, e.g. "
                        "residual.latch_pose=false (repeatable; after the checkpoint's own)")
    e.add_argument("--out", type=output_folder, required=True, help="output folder (resumes a matching evaluation)")
    e.add_argument("--ray", type=ray_address, default=None, metavar="ADDRESS",
                   help=RAY_HELP.replace("run on Ray", "run the episodes as Ray tasks (instead of --workers)"))
    e.set_defaults(func=_evaluate)

    w = sub.add_parser("sweep", help="train (and evaluate) every config file with every seed, optionally on Ray",
                       description="Trains every (--config, --seed) pair into OUT/<config name>/seed<S>, as "
                                   "'multifinger train --config FILE --seed S' does; with --evaluate, runs the test "
                                   "protocol on each final.pt into OUT/<config name>/seed<S>/eval. Finished runs "
                                   "are skipped, interrupted ones resumed; one line per run.")
    w.add_argument("--config", type=train_cli.config_file, nargs="+", required=True, metavar="FILE",
                   help="YAML files of run settings (recipes of configs/ by name, e.g. paper-sac)")
    w.add_argument("--seeds", type=non_negative_int, nargs="+", default=[0], metavar="S", help="seeds of every config")
    w.add_argument("--out", type=output_folder, required=True, help="sweep folder (resumes the runs in it)")
    w.add_argument("--evaluate", action="store_true",
                   help="evaluate each final.pt on the test protocol (multifinger evaluate's defaults)")
    w.add_argument("--ray", type=ray_address, default=None, metavar="ADDRESS",
                   help=RAY_HELP.replace("run on Ray", "run each (config, seed) as one Ray task"))
    w.set_defaults(func=_sweep)

    train_cli.register(sub)
    x = sub.add_parser("export-actor", help="the actor-only file of a training checkpoint (to commit or share)",
                       description="Writes the run's config and its actor(s) — what 'multifinger evaluate --policy "
                                   "sac|masac|isac --checkpoint' reads — without critics, optimisers or replay "
                                   "buffer; the actor.pt files committed beside the results are made this way.")
    x.add_argument("checkpoint", type=existing_file, help="a training run's final.pt or checkpoint.pt")
    x.add_argument("--out", required=True, help="the file to write (replaced if it exists)")
    x.set_defaults(func=_export_actor)
    report.register(sub)
    media.register(sub)

    c = sub.add_parser("ceiling", help="the grasp ceiling: the protocol with every variant of a grid of synergies",
                       description="Runs the protocol episodes with every open-loop synergy of the documented grid "
                                   "(agents/ceiling.py), the same seeds for all; writes per-variant records and a "
                                   "summary (synergy, best fixed variant, ceiling), overall and per object.")
    c.add_argument("--split", default="test", choices=list(SPLITS), help="object split")
    c.add_argument("--repeats", type=positive_int, default=5, help="repetitions with different seeds (the paper's protocol: 5)")
    c.add_argument("--limit", type=positive_int, default=None, help="only the first N objects of the split (unset: all)")
    c.add_argument("--workers", type=positive_int, default=1, help="parallel worker processes")
    c.add_argument("--grid", default="default", choices=list(GRIDS),
                   help="which grid of variants (agents/variants.py: GRIDS)")
    c.add_argument("--variants", nargs="+", default=None, metavar="NAME",
                   help="run only these variants of the grid, e.g. to extend them to more --repeats (unset: all; "
                        "the summary is then not rewritten)")
    c.add_argument("--set", action="append", type=key_value, metavar="KEY=VALUE",
                   help="episode setting of every variant (multifinger.task.TaskConfig, dotted), e.g. "
                        "scene.gripper.joint_speed_radps=3.0; not the ones the variants set (action_mode, "
                        "observation, episode_action, synergy) (repeatable)")
    c.add_argument("--out", type=output_folder, required=True, help="output folder (resumes a matching run)")
    c.set_defaults(func=_ceiling)

    q = sub.add_parser("quickstart", help="a few-minute run of the main job on defaults",
                       description="The paper's baseline synergy and the shipped learned policy (--policy "
                                   "pretrained) on the first test objects, one repetition, the same episodes.")
    q.add_argument("--limit", type=positive_int, default=10, help="number of test objects (the first N)")
    q.add_argument("--planner", default="ggcnn", choices=PLANNERS, help="grasp planner of the episodes")
    q.add_argument("--out", type=output_folder, default="runs/quickstart", help="output folder")
    q.set_defaults(func=_quickstart)


# ------------------------------------------------------------------ the command
def build_parser() -> argparse.ArgumentParser:
    """The argument parser with all sub-commands."""
    p = Parser(prog="multifinger", description="One entry point for the researchers' jobs: physics checks, "
               "evaluation of policies (the paper's protocol), RL training, the GG-CNN planner.")
    p.add_argument("--debug", action="store_true", help="print the traceback of an error")
    sub = p.add_subparsers(dest="command", required=True)
    core_cli.register(sub)
    register(sub)
    vision_cli.register(sub)
    return p


def _user_errors() -> tuple[type[BaseException], ...]:
    """Exception types that report bad input, not a bug (checkpoint errors only once their module is loaded)."""
    errors: tuple[type[BaseException], ...] = (ValueError, FileNotFoundError)
    common = sys.modules.get("agents.common")  # imports torch: looked up, not imported
    return errors + ((common.CheckpointError,) if common is not None else ())


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (0, 2 for bad input, 1 for a bug)."""
    core_cli.import_pybullet_quietly()
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except Exception as exc:  # noqa: BLE001 - every error ends in one line (or the traceback with --debug)
        user = isinstance(exc, _user_errors())
        if args.debug:
            traceback.print_exc()
        else:
            text = " ".join(str(exc).split()) or type(exc).__name__
            print(f"multifinger: error: {text}" if user else
                  f"multifinger: error: {type(exc).__name__}: {text} (run with --debug for the traceback)",
                  file=sys.stderr)
        return 2 if user else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
