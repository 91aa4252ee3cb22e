"""``multifinger vision train | evaluate | show``: the GG-CNN planner's sub-commands.

Their options are those of ``python -m multifinger.vision.train | evaluate | show``, declared once in
:mod:`multifinger.vision.options`.
"""

from __future__ import annotations

import argparse

from multifinger.vision.options import add_evaluate_args, add_show_args, add_train_args


def _run(args: argparse.Namespace) -> None:
    if args.vision_command == "train":
        from multifinger.vision.train import main_from_args
    elif args.vision_command == "evaluate":
        from multifinger.vision.evaluate import main_from_args
    else:
        from multifinger.vision.show import main_from_args
    main_from_args(args)


def register(sub) -> None:
    """Add ``vision`` and its sub-commands to the ``multifinger`` parser."""
    v = sub.add_parser("vision", help="GG-CNN planner: train weights, evaluate, draw Fig. 4",
                       description="The GG-CNN grasp planner: train its weights, evaluate it, draw Fig. 4.")
    vs = v.add_subparsers(dest="vision_command", required=True)
    for name, add_args, summary in (
        ("train", add_train_args, "render + label data, train GG-CNN"),
        ("evaluate", add_evaluate_args, "Cornell-style metric, parallel-jaw lifts, inference time"),
        ("show", add_show_args, "a Fig. 4-like picture for one object"),
    ):
        add_args(vs.add_parser(name, help=summary, description=summary[0].upper() + summary[1:] + "."))
    v.set_defaults(func=_run)
