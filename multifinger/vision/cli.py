"""``multifinger vision train | evaluate | show``: the GG-CNN planner's sub-commands."""

from __future__ import annotations

import argparse


def _run(args: argparse.Namespace) -> None:
    if args.vision_command == "train":
        from multifinger.vision.train import main

        main(args.rest)
    elif args.vision_command == "evaluate":
        from multifinger.vision.evaluate import main

        main(args.rest)
    else:
        from multifinger.vision.show import show

        show(args.object, args.out, **({"weights": args.weights} if args.weights else {}))
        print(f"wrote {args.out}")


def register(sub) -> None:
    """Add ``vision`` and its sub-commands to the ``multifinger`` parser."""
    v = sub.add_parser("vision", help="GG-CNN planner: train weights, evaluate, draw Fig. 4")
    vs = v.add_subparsers(dest="vision_command", required=True)
    t = vs.add_parser("train", help="render + label data, train GG-CNN (args of python -m multifinger.vision.train)",
                      add_help=False)
    t.add_argument("rest", nargs=argparse.REMAINDER)
    e = vs.add_parser("evaluate", help="Cornell-style metric, parallel-jaw lifts, inference time",
                      add_help=False)
    e.add_argument("rest", nargs=argparse.REMAINDER)
    s = vs.add_parser("show", help="a Fig. 4-like picture for one object")
    s.add_argument("--object", type=int, required=True, help="object id")
    s.add_argument("--out", required=True, help="output PNG")
    s.add_argument("--weights", default=None, help="GG-CNN weights (default: the shipped ones)")
    v.set_defaults(func=_run)
