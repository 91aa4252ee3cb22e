"""``multifinger train``: one sub-command for every RL algorithm of the project.

Algorithms are looked up in :data:`ALGOS`, name → ``"module:function"``; the function receives the
parsed ``argparse.Namespace``.  Entries are strings so that ``multifinger --help`` does not import
torch/TorchRL.  To add an algorithm (e.g. the multi-agent SACs), add a line to ``ALGOS`` or call
:func:`register_algo` before :func:`register` runs; algorithm-specific flags go in
:data:`EXTRA_ARGS` (name → callable adding arguments to the parser).  When the function's module
also defines ``config_from_args(args)``, it is called first, so that a bad setting is refused (one
line, exit status 2) before anything is trained or written.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable

from multifinger.cli import (PLANNERS, finite_float, key_value, non_negative_int, output_folder, parse_key_values,
                             positive_float, positive_int, task_config_from_overrides)

ALGOS: dict[str, str] = {
    "sac": "agents.sac:main_from_args",
    # "masac": "agents.masac:main_from_args",  # added by the multi-agent SAC module
    # "isac": "agents.masac:main_from_args",
}
EXTRA_ARGS: dict[str, Callable[[argparse.ArgumentParser], None]] = {}


def register_algo(name: str, target: str, add_args: Callable[[argparse.ArgumentParser], None] | None = None) -> None:
    """Make ``--algo name`` run ``target`` ("module:function"); ``add_args`` adds its own flags."""
    ALGOS[name] = target
    if add_args is not None:
        EXTRA_ARGS[name] = add_args


def resolve(name: str) -> Callable[[argparse.Namespace], None]:
    """The function behind ``--algo name``."""
    if name not in ALGOS:
        raise ValueError(f"unknown algorithm {name!r}; expected one of {sorted(ALGOS)}")
    module, func = ALGOS[name].split(":")
    return getattr(importlib.import_module(module), func)


def _train(args: argparse.Namespace) -> None:
    task_config_from_overrides(parse_key_values(args.task_set, "--task-set"))  # every --task-set value, checked
    resolve(args.algo)(args)


# Numeric settings of the training configuration: flag, config field, value check, help (unset: the config's default).
_TUNING_FLAGS = [
    ("--action-duration", "action_duration_s", positive_float, "seconds each action is held (unset: 0.1; the paper does not say)"),
    ("--success-bonus", "success_bonus", finite_float,
     "reward added when the scripted place succeeds (ours; needs --train-mode place|test; unset: 0)"),
    ("--actor-init-log-std", "actor_init_log_std", finite_float,
     "sac: zero the actor's output layer so it starts at μ = 0 with σ = e^this (ours; residual RL)"),
    ("--actor-warmup-steps", "actor_warmup_steps", non_negative_int,
     "sac: env steps before the actor and α start learning (critics learn from the start; unset: 0)"),
    ("--target-entropy", "target_entropy", finite_float, "sac: SAC's target entropy (unset: −dim A = −6, SB2's 'auto')"),
    ("--reward-scale", "reward_scale", positive_float, "multiply Eq. 9 rewards before learning (unset: 1)"),
    ("--reward-w2", "reward_w2_per_m", finite_float, "w2 of Eq. 9 per metre (unset: 1; 100 = 1 per cm)"),
    ("--kt-scale", "kt_scale", positive_float, "factor on κ, τ before the networks (unset: 1 = 1/m; 0.01 = 1/cm)"),
    ("--phi-residual", "phi_half_range_rad", positive_float,
     "make φ a residual of ± this many rad around the best grasp's wrist yaw (unset: Eq. 8's absolute φ)"),
    ("--checkpoint-every", "checkpoint_every", positive_int, "env steps between checkpoints (unset: 1000)"),
]


def register(sub) -> None:
    """Add ``train`` to the ``multifinger`` sub-command parser."""
    t = sub.add_parser("train", help="train an RL agent on SoftGrasp (paper Sec. IV-B)",
                       description="Train an RL agent on SoftGrasp (paper Sec. IV-B); --resume continues a run.")
    t.add_argument("--algo", required=True, choices=sorted(ALGOS), help="algorithm")
    t.add_argument("--seed", type=non_negative_int, default=0, help="seed of the environment, networks and replay")
    t.add_argument("--steps", dest="total_steps", type=positive_int, default=None,
                   help="env steps (unset: the algorithm's default, the paper's 20000)")
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    t.add_argument("--planner", default="ggcnn", choices=PLANNERS, help="grasp planner of the episodes")
    t.add_argument("--action-mode", dest="action_mode", choices=["absolute", "residual"], default=None,
                   help="absolute = paper Eq. 8 (unset: absolute); residual = the action perturbs the baseline synergy "
                        "(ours, multifinger.task.ResidualConfig)")
    t.add_argument("--observe-phase", dest="observe_phase", action="store_const", const=True, default=None,
                   help="append the episode phase t / 50 to the observation (ours; useful with --action-mode residual)")
    t.add_argument("--train-mode", dest="train_mode", choices=["train", "place", "test"], default=None,
                   help="train = the paper's plain 50-step episodes (unset: train); place = the same, then the scripted "
                        "carry and release (ours); test = the test episodes with the freeze rule (ours)")
    for flag, dest, kind, text in _TUNING_FLAGS:
        t.add_argument(flag, dest=dest, type=kind, default=None, help=text)
    t.add_argument("--task-set", dest="task_set", action="append", type=key_value, metavar="KEY=VALUE",
                   help="any other episode setting of multifinger.task.TaskConfig, dotted for nested ones, e.g. "
                        "scene.gripper.command_min_rad=0 (repeatable; evaluations of the run use it too)")
    t.add_argument("--no-save-buffer", action="store_true", help="leave the replay buffer out of checkpoints")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--out", type=output_folder, required=True, help="run folder (CSV, TensorBoard, checkpoints)")
    for add in EXTRA_ARGS.values():
        add(t)
    t.set_defaults(func=_train)


# ---- the multi-agent SACs (agents/masac.py); their flags are defined here so that --help imports no torch
def _multiagent_args(parser: argparse.ArgumentParser) -> None:
    """Flags of ``--algo masac|isac`` (the other algorithms refuse them)."""
    parser.add_argument("--share-fingers", dest="share_fingers", action=argparse.BooleanOptionalAction, default=True,
                        help="masac/isac: one actor and critic for the four fingers, or one per finger")
    parser.add_argument("--full-observation", action="store_true",
                        help="masac/isac: every agent observes the whole S instead of its own slice")


register_algo("masac", "agents.masac:main_from_args", _multiagent_args)
register_algo("isac", "agents.masac:main_from_args")  # the same flags (registered once, with masac)
