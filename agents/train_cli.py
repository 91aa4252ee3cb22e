"""``multifinger train``: one sub-command for every RL algorithm of the project.

Algorithms are looked up in :data:`ALGOS`, name → ``"module:function"``; the function receives the
parsed ``argparse.Namespace``.  Entries are strings so that ``multifinger --help`` does not import
torch/TorchRL.  To add an algorithm (e.g. the multi-agent SACs), add a line to ``ALGOS`` or call
:func:`register_algo` before :func:`register` runs; algorithm-specific flags go in
:data:`EXTRA_ARGS` (name → callable adding arguments to the parser).
"""

from __future__ import annotations

import argparse
import importlib
from typing import Callable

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
    resolve(args.algo)(args)


def register(sub) -> None:
    """Add ``train`` to the ``multifinger`` sub-command parser."""
    t = sub.add_parser("train", help="train an RL agent on SoftGrasp (paper Sec. IV-B)")
    t.add_argument("--algo", required=True, choices=sorted(ALGOS), help="algorithm")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--steps", dest="total_steps", type=int, default=None, help="env steps (paper: 20000)")
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    t.add_argument("--planner", default="ggcnn", choices=["ggcnn", "geometric"])
    t.add_argument("--action-duration", dest="action_duration_s", type=float, default=None,
                   help="seconds each action is held (default 0.1; the paper does not say)")
    t.add_argument("--action-mode", dest="action_mode", choices=["absolute", "residual"], default=None,
                   help="absolute = paper Eq. 8 (default); residual = the action perturbs the baseline synergy "
                        "(ours, multifinger.task.ResidualConfig)")
    t.add_argument("--observe-phase", dest="observe_phase", action="store_const", const=True, default=None,
                   help="append the episode phase t / 50 to the observation (ours; useful with --action-mode residual)")
    t.add_argument("--train-mode", dest="train_mode", choices=["train", "place", "test"], default=None,
                   help="train = the paper's plain 50-step episodes (default); place = the same, then the scripted "
                        "carry and release (ours); test = the test episodes with the freeze rule (ours)")
    t.add_argument("--success-bonus", dest="success_bonus", type=float, default=None,
                   help="reward added when the scripted place succeeds (ours; needs --train-mode place|test; default 0)")
    t.add_argument("--actor-init-log-std", dest="actor_init_log_std", type=float, default=None,
                   help="sac: zero the actor's output layer so it starts at μ = 0 with σ = e^this (ours; residual RL)")
    t.add_argument("--actor-warmup-steps", dest="actor_warmup_steps", type=int, default=None,
                   help="sac: env steps before the actor and α start learning (critics learn from the start; default 0)")
    t.add_argument("--target-entropy", dest="target_entropy", type=float, default=None,
                   help="sac: SAC's target entropy (default −dim A = −6, SB2's 'auto')")
    t.add_argument("--reward-scale", dest="reward_scale", type=float, default=None,
                   help="multiply Eq. 9 rewards before learning (default 1)")
    t.add_argument("--reward-w2", dest="reward_w2_per_m", type=float, default=None,
                   help="w2 of Eq. 9 per metre (default 1; 100 = 1 per cm)")
    t.add_argument("--kt-scale", dest="kt_scale", type=float, default=None,
                   help="factor on κ, τ before the networks (default 1 = 1/m; 0.01 = 1/cm)")
    t.add_argument("--phi-residual", dest="phi_half_range_rad", type=float, default=None,
                   help="make φ a residual of ± this many rad around the best grasp's wrist yaw (default: Eq. 8's absolute φ)")
    t.add_argument("--task-set", dest="task_set", action="append", metavar="KEY=VALUE",
                   help="any other episode setting of multifinger.task.TaskConfig, dotted for nested ones, e.g. "
                        "scene.gripper.command_min_rad=0 (repeatable; evaluations of the run use it too)")
    t.add_argument("--checkpoint-every", dest="checkpoint_every", type=int, default=None,
                   help="env steps between checkpoints (default 1000)")
    t.add_argument("--no-save-buffer", action="store_true", help="leave the replay buffer out of checkpoints")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--out", required=True, help="run folder (CSV, TensorBoard, checkpoints)")
    for add in EXTRA_ARGS.values():
        add(t)
    t.set_defaults(func=_train)


# ---- the multi-agent SACs (agents/masac.py); their flags are defined here so that --help imports no torch
def _multiagent_args(parser: argparse.ArgumentParser) -> None:
    """Flags of ``--algo masac|isac`` (ignored by the other algorithms)."""
    parser.add_argument("--share-fingers", dest="share_fingers", action=argparse.BooleanOptionalAction, default=True,
                        help="masac/isac: one actor and critic for the four fingers (default) or one per finger")
    parser.add_argument("--full-observation", action="store_true",
                        help="masac/isac: every agent observes the whole S instead of its own slice")


register_algo("masac", "agents.masac:main_from_args", _multiagent_args)
register_algo("isac", "agents.masac:main_from_args")  # the same flags (registered once, with masac)
