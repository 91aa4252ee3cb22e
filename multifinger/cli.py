"""The ``multifinger`` command: one entry point for the researchers' jobs.

Heavy imports (torch, torchrl) happen inside the sub-commands that need them, so that
``multifinger --help`` and the physics-only commands start fast.
"""

from __future__ import annotations

import argparse
import sys


def _bench(args: argparse.Namespace) -> None:
    if args.what == "scene":
        from multifinger.bench import main

        main()


def _lift(args: argparse.Namespace) -> None:
    from multifinger.lift_test import main

    main(args.objects)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with all sub-commands."""
    p = argparse.ArgumentParser(prog="multifinger", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    b = sub.add_parser("bench", help="speed benchmarks (print a table, then one JSON line)")
    b.add_argument("what", choices=["scene"])
    b.set_defaults(func=_bench)

    lt = sub.add_parser("lift-test", help="scripted lift: descend, close all fingers, lift 15 cm")
    lt.add_argument("--objects", type=int, default=20, help="number of test objects (default 20)")
    lt.set_defaults(func=_lift)

    from agents import cli as agents_cli
    from multifinger.vision import cli as vision_cli

    agents_cli.register(sub)
    vision_cli.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the command line."""
    args = build_parser().parse_args(argv)
    args.func(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
