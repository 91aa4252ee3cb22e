"""``multifinger train``: one sub-command for every RL algorithm of the project.

A training run is one typed config (the algorithm's dataclass, e.g. :class:`agents.sac.SACConfig`, with
the episodes' :class:`multifinger.task.TaskConfig` as ``task``).  The command line builds it from the
dataclass defaults, then a YAML file (``--config``, e.g. one of the recipes in ``configs/``), then
dotted ``--set KEY=VALUE`` settings and the shorthands ``--seed``, ``--steps`` and ``--no-progress``
(:func:`agents.common.config_from_args`); with ``--resume``, the run's own ``config.json`` comes first.

Algorithms are looked up in :data:`ALGOS`, name → ``"module:function"``; the function receives the
parsed ``argparse.Namespace``, and its module defines ``config_from_args(args)``, which builds the
config (a bad setting is refused in one line, exit status 2, before anything is trained or written).
Entries are strings so that ``multifinger --help`` does not import torch/TorchRL.  To add an algorithm,
add a line to ``ALGOS`` or call :func:`register_algo` before :func:`register` runs.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from pathlib import Path

from multifinger.cli import Parser, key_value, non_negative_int, output_folder, positive_int

ALGOS: dict[str, str] = {
    "sac": "agents.sac:main_from_args",
    "masac": "agents.masac:main_from_args",
    "isac": "agents.masac:main_from_args",
}
CONFIGS = Path(__file__).resolve().parents[1] / "configs"  # the recipes: one YAML file per documented run


def register_algo(name: str, target: str) -> None:
    """Make ``--algo name`` run ``target`` ("module:function"; the module defines ``config_from_args(args)``)."""
    ALGOS[name] = target


def resolve(name: str) -> Callable[[argparse.Namespace], None]:
    """The function behind ``--algo name``."""
    if name not in ALGOS:
        raise ValueError(f"unknown algorithm {name!r}; expected one of {sorted(ALGOS)}")
    module, func = ALGOS[name].split(":")
    return getattr(importlib.import_module(module), func)


def config_file(text: str) -> str:
    """A YAML file of settings: a path, or the name of a recipe in ``configs/`` (``paper-sac`` or ``paper-sac.yaml``)."""
    for path in (Path(text), CONFIGS / text, CONFIGS / f"{text}.yaml"):
        if path.is_file():
            return str(path)
    recipes = ", ".join(sorted(p.stem for p in CONFIGS.glob("*.yaml")))
    raise argparse.ArgumentTypeError(f"{text!r} is no file and no recipe in {CONFIGS}; the recipes: {recipes}")


def _with_algo(args: argparse.Namespace) -> argparse.Namespace:
    """``args`` with ``algo`` set: ``--algo`` or the algorithm its config file or resumed run names."""
    from agents.common import algorithm_name

    args.algo = algorithm_name(args, sorted(ALGOS))
    return args


def _train(args: argparse.Namespace) -> None:
    resolve(_with_algo(args).algo)(args)


def build_run_config(argv: list[str]):
    """The config that ``multifinger train *argv`` would train, built and checked; nothing is trained or written.

    Recipes (``scripts/``) and tests read a recipe's settings through it, from the very command line they run.
    """
    args = _with_algo(build_parser().parse_args(argv))
    module = ALGOS[args.algo].partition(":")[0]
    return importlib.import_module(module).config_from_args(args)


def add_arguments(t: argparse.ArgumentParser) -> None:
    """The options of ``multifinger train`` (every other setting is a ``--set`` key of the run config)."""
    t.add_argument("--algo", choices=sorted(ALGOS), default=None,
                   help="algorithm (unset: the 'algo' of --config, or of the resumed run)")
    t.add_argument("--config", type=config_file, default=None, metavar="FILE",
                   help="YAML file of settings, nested like the run config, e.g. configs/paper-sac.yaml (a recipe "
                        "of configs/ may be named without the folder: paper-sac)")
    t.add_argument("--set", action="append", type=key_value, metavar="KEY=VALUE",
                   help="a setting of the run config, dotted for nested ones, after --config: e.g. gradient_steps=4, "
                        "task.reward.w2=100, task.action_mode=episode, share_fingers=false (repeatable)")
    t.add_argument("--seed", type=non_negative_int, default=None, metavar="S",
                   help="seed of the environment, networks and replay (--set seed=S; unset: the config's, 0)")
    t.add_argument("--steps", dest="total_steps", type=positive_int, default=None, metavar="N",
                   help="env steps (--set total_steps=N; unset: the config's, the paper's 20000)")
    t.add_argument("--out", type=output_folder, required=True, help="run folder (config.json, CSV, TensorBoard, "
                   "checkpoints)")
    t.add_argument("--resume", action="store_true",
                   help="continue OUT/checkpoint.pt with OUT/config.json's settings (--steps may extend it)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar (--set progress=false)")


def build_parser() -> argparse.ArgumentParser:
    """A stand-alone parser of ``multifinger train``'s options."""
    p = Parser(prog="multifinger train")
    add_arguments(p)
    return p


def register(sub) -> None:
    """Add ``train`` to the ``multifinger`` sub-command parser."""
    t = sub.add_parser("train", help="train an RL agent on SoftGrasp (paper Sec. IV-B)",
                       description="Train an RL agent on SoftGrasp (paper Sec. IV-B). The run's settings: the "
                                   "algorithm's defaults (the paper's), then --config FILE, then --set KEY=VALUE; "
                                   "OUT/config.json records them all. --resume continues a run.")
    add_arguments(t)
    t.set_defaults(func=_train)
