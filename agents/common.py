"""What the single-agent SAC and the (later) multi-agent SACs share.

* :func:`mlp` — the Stable Baselines "LnMlp" body: Linear → LayerNorm → ReLU per hidden layer;
* :class:`GaussianHead` — SB2's squashed-Gaussian parameterisation (log σ clipped to [−20, 2]);
* :class:`RunLogger` — one CSV row per event plus the same scalars to TensorBoard;
* :func:`save_checkpoint` / :func:`load_checkpoint` — atomic writes (temp file, then ``os.replace``)
  and loads that fail with a message naming the file and what did not match; :func:`export_actor`, the
  actor-only file of a training checkpoint;
* :func:`seed_everything`, :func:`rng_state`, :func:`set_rng_state` — Python, NumPy and torch RNGs;
* :class:`TrainConfig` — one training run as one typed tree: the fields every trainer has (units and
  sources in the comments) with the episodes' :class:`~multifinger.task.TaskConfig` as ``task``, and
  :func:`config_from_args`, which builds one from ``multifinger train``'s config file and ``--set``
  settings and refuses a setting the algorithm does not have.

Only torch (and the simulation core's configs) are imported at module level; TorchRL stays in the trainers
(it takes seconds to import).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Iterable, Sequence

import numpy as np
import torch
from torch import nn

from multifinger.atomic import atomic_write
from multifinger.task import TaskConfig

# Episodes an evaluation or training worker process runs before it is replaced by a fresh one.  Bullet's Dantzig
# LCP solver, which the scene uses, keeps a little of every contact solve (about 0.1 MB an episode,
# docs/results/reproducibility.md); only a process's end returns it.  Episodes do not depend on what ran before
# them, so recycling the workers changes no record, and long runs' memory stays bounded.
RECYCLE_EPISODES = 200
LOG_STD_MIN = -20.0  # SB2 sac/policies.py: LOG_STD_MIN
LOG_STD_MAX = 2.0  # SB2 sac/policies.py: LOG_STD_MAX


# ------------------------------------------------------------------ networks
def mlp(in_dim: int, out_dim: int, hidden: Sequence[int] = (64, 64), layer_norm: bool = True,
        activation: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    """An MLP: per hidden layer Linear → (LayerNorm) → activation, then a linear output layer."""
    layers: list[nn.Module] = []
    d = in_dim
    for h in hidden:
        layers.append(nn.Linear(d, h))
        if layer_norm:  # SB2 common/tf_layers.py mlp(): layer_norm(center, scale) before the activation
            layers.append(nn.LayerNorm(h))
        layers.append(activation())
        d = h
    layers.append(nn.Linear(d, out_dim))
    return nn.Sequential(*layers)


class GaussianHead(nn.Module):
    """Splits a 2·d vector into (loc, scale) with log σ clipped to [−20, 2] (SB2's SAC policy)."""

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Return ``(loc, scale)``."""
        loc, log_std = x.chunk(2, dim=-1)
        return loc, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp()


class QNet(nn.Module):
    """Q(s, a) over the concatenated observation and action."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (64, 64), layer_norm: bool = True,
                 kt_scale: float = 1.0) -> None:
        super().__init__()
        self.obs_scale = ObsScale(kt_scale_vector(obs_dim, kt_scale)) if kt_scale != 1.0 else None
        self.net = mlp(obs_dim + act_dim, 1, hidden, layer_norm)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q value, shape ``[..., 1]``."""
        if self.obs_scale is not None:
            obs = self.obs_scale(obs)
        return self.net(torch.cat([obs, action], dim=-1))


class ObsScale(nn.Module):
    """Multiplies each observation slot by a fixed factor (a unit change, stored with the weights)."""

    def __init__(self, scale: Sequence[float]) -> None:
        super().__init__()
        self.register_buffer("scale", torch.as_tensor(list(scale), dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs * scale``."""
        return obs * self.scale


def kt_scale_vector(obs_dim: int, kt_scale: float, n_segments: int = 10) -> list[float]:
    """Per-slot factors of an observation: ``kt_scale`` for every κ and τ slot, 1 for the others.

    Every layout of :class:`multifinger.task.ObservationLayout` starts with S of Eq. 7 and appends its extras,
    so the κ/τ slots are those of the ``paper`` layout whatever ``obs_dim`` is.
    """
    from multifinger.task import ObservationLayout

    layout = ObservationLayout(n_segments)
    if obs_dim < layout.dim:
        raise ValueError(f"observation of {obs_dim} slots is shorter than S's {layout.dim}")
    out = np.ones(obs_dim)
    out[layout.kt_indices()] = float(kt_scale)
    return out.tolist()


def actor_body(obs_dim: int, act_dim: int, hidden: Sequence[int] = (64, 64), layer_norm: bool = True,
               kt_scale: float = 1.0) -> nn.Sequential:
    """The policy network: (κ/τ unit scaling,) MLP to 2·act_dim, then :class:`GaussianHead` → (loc, scale)."""
    layers: list[nn.Module] = [mlp(obs_dim, 2 * act_dim, hidden, layer_norm), GaussianHead()]
    if kt_scale != 1.0:
        layers.insert(0, ObsScale(kt_scale_vector(obs_dim, kt_scale)))
    return nn.Sequential(*layers)


def tanh_normal_actor(body: nn.Module, obs_key, action_key, spec, loc_key="loc", scale_key="scale"):
    """A TorchRL ``ProbabilisticActor``: ``body`` maps ``obs_key`` to (loc, scale) of a TanhNormal on [-1, 1]."""
    from tensordict.nn import TensorDictModule
    from torchrl.modules import ProbabilisticActor, TanhNormal

    return ProbabilisticActor(
        TensorDictModule(body, in_keys=[obs_key], out_keys=[loc_key, scale_key]),
        in_keys={"loc": loc_key, "scale": scale_key}, out_keys=[action_key], spec=spec, distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=False)


def sac_loss(cfg: "TrainConfig", actor, qvalue, action_spec, num_critics: int = 2, **keys):
    """TorchRL's ``SACLoss`` (twin Q, learned α from ``alpha_init``, TD(0) targets), its ``SoftUpdate`` and three Adams.

    ``num_critics`` > 2: TorchRL's ``REDQLoss`` instead — an ensemble whose TD target takes the minimum over a
    random pair of target critics (REDQ, Chen et al. 2021), with α effectively unclamped (1e-8..1e8) as in SAC.  ``keys`` are the loss's
    tensordict keys (``set_keys``) for agents whose data are nested (multi-agent groups).
    Returns ``(loss, updater, {"actor", "critic", "alpha": optimiser})``.
    """
    from torchrl.objectives import REDQLoss, SACLoss, SoftUpdate, ValueEstimators

    common = dict(loss_function="l2", alpha_init=cfg.alpha_init, fixed_alpha=False, action_spec=action_spec,
                  target_entropy="auto" if cfg.target_entropy is None else cfg.target_entropy)
    if num_critics == 2:
        loss = SACLoss(actor, qvalue, num_qvalue_nets=2, **common)
    else:
        loss = REDQLoss(actor, qvalue, num_qvalue_nets=num_critics, sub_sample_len=2, min_alpha=1e-8, max_alpha=1e8,
                        **common)
    if keys:
        loss.set_keys(**keys)
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.gamma)
    if cfg.compile:  # in place, so the state_dict keys stay the eager loss's; a fresh compiler cache per loss, so
        torch.compiler.reset()  # that runs one after another in a process never reach its recompilation limit
        loss.compile(dynamic=False)
    optim = {"actor": torch.optim.Adam(list(loss.actor_network_params.flatten_keys().values()), lr=cfg.lr),
             "critic": torch.optim.Adam(list(loss.qvalue_network_params.flatten_keys().values()), lr=cfg.lr),
             "alpha": torch.optim.Adam([loss.log_alpha], lr=cfg.lr)}
    return loss, SoftUpdate(loss, tau=cfg.tau), optim


# TorchRL SACLoss output key -> train.csv column
LOSS_COLUMNS = {"loss_actor": "actor_loss", "loss_qvalue": "qvalue_loss", "loss_alpha": "alpha_loss", "alpha": "alpha",
                "entropy": "entropy"}


# ------------------------------------------------------------------ configuration
@dataclass
class TrainConfig:
    """One training run as one typed tree: the algorithm's settings (the paper's where it gives them, SB2 SAC's
    defaults otherwise; each algorithm's subclass adds its own), the budget and seed, and the episodes' settings
    as ``task`` (scene, reward, action map, observation, synergy: :class:`multifinger.task.TaskConfig`)."""

    algos: ClassVar[tuple[str, ...]] = ()  # the values ``algo`` may take: each algorithm's config names its own
    algo: str = ""  # the algorithm, as ``multifinger train --algo`` names it
    seed: int = 0
    total_steps: int = 20_000  # paper Sec. IV-B: "overall training conducted for 2×10^4 steps"
    split: str = "train"  # paper Sec. IV-B: trained on the 100 training objects
    train_mode: str = "train"  # paper: plain 50-step episodes; "place" (ours): the same 50 steps, then the scripted
    #                            carry and release, so training experiences the carry; "test": the test episodes
    #                            (freeze rule: a lift ends the episode early and forfeits Eq. 9's remaining rewards)
    task: TaskConfig = field(default_factory=TaskConfig)  # the episodes: paper Sec. IV-B's 50 steps, GG-CNN plans,
    #                                                       Eq. 8 actions, Eq. 9 reward (docs/learning.md)
    reward_scale: float = 1.0  # ours: 1 = the paper's Eq. 9 unscaled (SB2 does not scale rewards)
    hidden: tuple[int, ...] = (64, 64)  # paper Sec. IV-B: two hidden layers of 64
    layer_norm: bool = True  # paper Sec. IV-B: "layer normalized version of this policy" (SB2 LnMlpPolicy)
    kt_scale: float = 1.0  # ours: κ, τ (1/m in S) multiplied by this before every net; 0.01 = 1/cm (no unit in paper)
    lr: float = 3e-4  # SB2 SAC default learning_rate (all nets and the entropy coefficient)
    gamma: float = 0.99  # SB2 SAC default gamma
    buffer_size: int = 50_000  # SB2 SAC default buffer_size (transitions)
    batch_size: int = 64  # SB2 SAC default batch_size
    learning_starts: int = 100  # SB2 SAC default: uniform random actions and no updates before this step
    train_freq: int = 1  # SB2 SAC default: update every env step
    gradient_steps: int = 1  # SB2 SAC default: one gradient step per update
    tau: float = 0.005  # SB2 SAC default soft target update coefficient
    target_update_interval: int = 1  # SB2 SAC default: soft update after every gradient step
    alpha_init: float = 0.1  # paper Sec. IV-B: entropy coefficient learned, initial value 0.1 (SB2 'auto_0.1')
    num_critics: int = 2  # SB2/TorchRL SAC: twin Q; more = an ensemble whose TD target is the minimum over a random
    #                       pair (REDQ, Chen et al. 2021; used by RLPD, Ball et al. 2023), the actor following their mean
    prior_data: str | None = None  # ours: a prior dataset folder or episode records (agents/prior.py); then
    #                                ``prior_ratio`` of every batch is drawn from it and the rest from the online buffer
    #                                (RLPD's symmetric sampling)
    prior_ratio: float = 0.5  # RLPD (Ball et al. 2023): half of each batch from the prior data
    target_entropy: float | None = None  # SB2 default 'auto' = −dim(A) (None here means auto; per agent in MASAC)
    checkpoint_every: int = 1_000  # ours: env steps between checkpoints (a multiple of task.max_steps)
    save_buffer: bool = True  # ours: store the replay buffer's filled part in checkpoints (exact resume)
    num_threads: int = 1  # ours: torch threads (one core per run; one thread keeps a run bit-reproducible)
    env_workers: int = 0  # ours: 0 = the env steps in the training process; K >= 1 = K envs in worker processes,
    #                       stepped side by side in rounds of one episode each while this process makes the
    #                       updates, so the policy acts one round behind them (agents/envpool.py)
    loss: str = "torchrl"  # ours: "torchrl" = TorchRL's SACLoss (twin Q) or REDQLoss (an ensemble), one per agent
    #                        group in MASAC/ISAC; "fused" = the same losses on batched critic ensembles
    #                        (agents/ensemble.py), about 2× (SAC) to 4× (MASAC/ISAC) cheaper a gradient step
    compile: bool = False  # ours: torch.compile each loss (its forward and backward graphs): gradient steps of the
    #                      paper's small nets ~1.8× faster alone, a run ~7 % faster, after ~30 s of compilation; the
    #                      losses agree with the eager ones to ~1e-7, not bit for bit (needs a C++ compiler)
    progress: bool = True  # ours: tqdm bar with the live episode reward

    def __post_init__(self) -> None:
        if self.algo not in self.algos:
            raise ValueError(f"{type(self).__name__}.algo must be one of {list(self.algos)}, got {self.algo!r}")
        if not isinstance(self.task, TaskConfig):
            raise ValueError(f"task must be a multifinger.task.TaskConfig, got {type(self.task).__name__}")
        if self.train_mode not in ("train", "place", "test"):
            raise ValueError(f"train_mode must be 'train', 'place' or 'test', got {self.train_mode!r}")
        if self.checkpoint_every <= 0 or self.checkpoint_every % self.task.max_steps:
            raise ValueError(f"checkpoint_every ({self.checkpoint_every}) must be a positive multiple of task.max_steps "
                             f"({self.task.max_steps}) so that checkpoints fall on episode ends")
        if self.env_workers < 0:
            raise ValueError(f"env_workers must be >= 0 (0 = the env in the training process), got {self.env_workers}")
        if self.loss not in ("torchrl", "fused"):
            raise ValueError(f"loss must be 'torchrl' or 'fused', got {self.loss!r}")
        if self.num_critics < 2:
            raise ValueError(f"num_critics must be >= 2 (twin Q or an ensemble), got {self.num_critics}")
        if not 0.0 < self.prior_ratio < 1.0:
            raise ValueError(f"prior_ratio must lie in (0, 1), got {self.prior_ratio}")
        if self.task.success_bonus and self.train_mode == "train":
            raise ValueError(f"task.success_bonus={self.task.success_bonus} needs train_mode 'place' or 'test' (only "
                             "those episodes run the scripted place that decides success)")

    def to_dict(self) -> dict:
        """The whole tree as JSON-able values (what ``config.json`` and checkpoints hold)."""
        from multifinger.config import to_plain

        return to_plain(self)

    def task_config(self) -> TaskConfig:
        """The training episodes' :class:`~multifinger.task.TaskConfig` (``task``)."""
        return self.task


# The flat layout of run configs written before the episode settings became the ``task`` tree (the run folders
# under results/): its top-level name → the key under ``task``
_FLAT_TASK_KEYS = {"planner": "planner", "episode_steps": "max_steps", "action_duration_s": "action_duration_s",
                   "action_mode": "action_mode", "observe_phase": "observe_phase", "success_bonus": "success_bonus",
                   "reward_w2_per_m": "reward.w2", "phi_half_range_rad": "phi_residual_rad"}
# Settings of a run's episodes that an evaluation of it does not take over: the planner is the evaluation's own
# (``multifinger evaluate --planner``); Eq. 9's weights and the success bonus change rewards, never an episode's
# course or its success
_NOT_EVALUATED = ("planner", "reward", "success_bonus")


def upgrade_config(data: dict, cls: type | None = None) -> dict:
    """A saved run config in this version's layout, the episode settings under ``task``.

    The flat layout kept them at the top level (``episode_steps`` for ``task.max_steps``, ``reward_w2_per_m``
    for ``task.reward.w2``, null meaning RewardConfig's w2) with further ones as dotted keys in ``task_overrides``,
    and recorded settings an algorithm lacks as null: with ``cls``, those nulls are dropped.
    """
    if "task" in data:
        return dict(data)
    names = {f.name for f in dataclasses.fields(cls)} if cls is not None else set(data)
    out: dict = {}
    task: dict = {}
    for key, value in data.items():
        if key in _FLAT_TASK_KEYS:
            if value is not None:
                task[_FLAT_TASK_KEYS[key]] = value
        elif key == "task_overrides":
            task.update(value or {})
        elif value is not None or key in names:
            out[key] = value
    return {**out, "task": task}


def task_overrides_from_config(config: dict) -> dict:
    """The evaluator's ``EvalSpec.task_overrides`` that give its episodes a run's own settings: where the run's
    ``task`` (from its saved config, in either layout) differs from TaskConfig's defaults, as dotted keys, less
    the settings an evaluation does not take over (planner, reward, success bonus)."""
    from multifinger.config import build_config, config_diff

    task = build_config(TaskConfig, [("the run's config", upgrade_config(config)["task"])])
    return {k: v for k, v in config_diff(task, TaskConfig()).items() if k.partition(".")[0] not in _NOT_EVALUATED}


def config_from_dict(cls: type, data: dict, source: str = "config") -> Any:
    """Build the config ``cls`` from a saved config (either layout: :func:`upgrade_config`); an unknown key or a
    wrong type raises a ValueError naming it (``source`` names where ``data`` came from)."""
    from multifinger.config import build_config

    return build_config(cls, [(source, upgrade_config(data, cls))])


def resumed_run_config(args: Any) -> dict | None:
    """The saved ``config.json`` of the run that ``multifinger train --resume`` continues (None without one)."""
    path = Path(args.out) / "config.json"
    if not getattr(args, "resume", False) or not path.is_file():
        return None
    return json.loads(path.read_text())


def command_line_settings(args: Any) -> list[tuple[str, dict]]:
    """The settings of a ``multifinger train`` command line after the resumed run's own, in the order they
    apply: the ``--config`` file, then ``--set`` items with the shorthands ``--seed``, ``--steps`` and
    ``--no-progress`` (a setting given twice among those is refused)."""
    from multifinger.cli import split_key_value
    from multifinger.config import load_settings

    layers = [(args.config, load_settings(args.config))] if getattr(args, "config", None) else []
    given: dict[str, Any] = {}
    for item in getattr(args, "set", None) or []:
        key, value = split_key_value(item)
        if key in given:
            raise ValueError(f"--set {key} is given twice ({given[key]!r} and {value!r})")
        given[key] = value
    for key, value, flag in (("seed", getattr(args, "seed", None), "--seed"),
                             ("total_steps", getattr(args, "total_steps", None), "--steps"),
                             ("progress", False if getattr(args, "no_progress", False) else None, "--no-progress")):
        if value is not None:
            if key in given:
                raise ValueError(f"{flag} and --set {key}={given[key]!r} both set {key}: give it once")
            given[key] = value
    return layers + [("--set", given)]


def algorithm_name(args: Any, known: Sequence[str]) -> str:
    """The algorithm of a ``multifinger train`` command line: ``--algo``, the ``algo`` of the ``--config`` file,
    of ``--set`` or of the resumed run; every one of them that names an algorithm must name the same."""
    named = [("--algo", args.algo)] if getattr(args, "algo", None) else []
    saved = resumed_run_config(args)
    if saved and saved.get("algo"):
        named.append((f"the resumed run's {Path(args.out) / 'config.json'}", saved["algo"]))
    for source, settings in command_line_settings(args):
        if "algo" in settings:
            named.append((source, settings["algo"]))
    if not named:
        raise ValueError(f"no algorithm given: pass --algo ({', '.join(known)}) or a --config file with 'algo: NAME'")
    if len({name for _, name in named}) > 1:
        raise ValueError("the algorithm is given as " + ", ".join(f"{n!r} by {src}" for src, n in named)
                         + ": name one")
    source, name = named[0]
    if name not in known:
        raise ValueError(f"unknown algorithm {name!r} (from {source}); expected one of {', '.join(known)}")
    return name


def config_from_args(cls: type, args: Any, name: str) -> Any:
    """The ``cls`` config of algorithm ``name`` from ``multifinger train``'s arguments (``--config``, ``--set``,
    ``--seed``, ``--steps``, ``--no-progress``; with ``--resume``, on top of the run's saved config).

    A setting ``cls`` does not have, or a value of the wrong type, raises a ValueError naming it and the type.
    """
    from multifinger.config import build_config

    layers = [("--algo", {"algo": name})]
    saved = resumed_run_config(args)
    if saved is not None:
        layers.append((str(Path(args.out) / "config.json"), upgrade_config(saved, cls)))
    return build_config(cls, layers + command_line_settings(args))


# ------------------------------------------------------------------ seeding
def seed_everything(seed: int) -> None:
    """Seed Python's ``random``, NumPy's global RNG and torch."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def rng_state() -> dict:
    """The Python, NumPy-global and torch RNG states (all loadable with ``weights_only=True``)."""
    py = random.getstate()
    np_state = np.random.get_state()
    return {"python": [py[0], list(py[1]), py[2]],
            "numpy": [np_state[0], torch.from_numpy(np_state[1].astype(np.int64)), *map(int, np_state[2:4]),
                      float(np_state[4])],
            "torch": torch.get_rng_state()}


def set_rng_state(state: dict) -> None:
    """Restore what :func:`rng_state` returned."""
    v, internal, gauss = state["python"]
    random.setstate((v, tuple(internal), gauss))
    n = state["numpy"]
    np.random.set_state((n[0], n[1].numpy().astype(np.uint32), int(n[2]), int(n[3]), float(n[4])))
    torch.set_rng_state(state["torch"])


# ------------------------------------------------------------------ checkpoints
class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable or does not match the run that loads it."""


def save_checkpoint(path: str | os.PathLike, payload: dict) -> Path:
    """Write ``payload`` with ``torch.save`` atomically (temp file beside ``path``, then ``os.replace``)."""
    return atomic_write(path, lambda fh: torch.save(payload, fh), binary=True)


def load_checkpoint(path: str | os.PathLike, kind: str | None = None,
                    expect: dict | None = None) -> dict:
    """Load a checkpoint; ``kind`` must equal its ``"kind"`` and every ``expect`` item its ``"meta"`` entry."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is reported the same way
        raise CheckpointError(f"checkpoint {path} could not be read: {type(exc).__name__}: {exc}") from exc
    if not isinstance(data, dict) or "kind" not in data:
        raise CheckpointError(f"checkpoint {path} is not a multifinger checkpoint (no 'kind' entry)")
    if kind is not None and data["kind"] != kind:
        raise CheckpointError(f"checkpoint {path} is a {data['kind']!r} checkpoint, expected {kind!r}")
    if expect:
        meta = data.get("meta", {})
        bad = [f"{k}: checkpoint has {meta.get(k)!r}, this run needs {v!r}"
               for k, v in expect.items() if _norm(meta.get(k)) != _norm(v)]
        if bad:
            raise CheckpointError(f"checkpoint {path} is incompatible with this run: " + "; ".join(bad))
    return data


POLICY_ENTRIES = ("actor", "actors")  # what a policy reads of a checkpoint: SAC's actor, MASAC/ISAC's actors by group
_RUN_ENTRIES = ("kind", "meta", "config", "step", "episode")  # what the run was


def export_actor(checkpoint: str | os.PathLike, out: str | os.PathLike) -> Path:
    """Write the actor-only file of a training checkpoint (``final.pt`` or ``checkpoint.pt``) to ``out``: the
    run's kind, meta, config, step and episode and its actor(s) — what ``multifinger evaluate --policy sac|masac|isac
    --checkpoint`` and the report read — without critics, optimisers, replay buffer or RNG states.  The file
    committed beside a result (``actor.pt``) or shipped with the package is made this way.  Written atomically."""
    src, dst = Path(checkpoint), Path(out)
    if dst.is_dir() or (dst.exists() and dst.resolve() == src.resolve()):
        raise ValueError(f"--out {dst} is {'a folder' if dst.is_dir() else 'the checkpoint itself'} "
                         "(expected the path of a new file)")
    data = load_checkpoint(src)
    policy = [k for k in POLICY_ENTRIES if k in data]
    missing = [k for k in _RUN_ENTRIES if k not in data]
    if not policy or missing:
        raise CheckpointError(f"checkpoint {src} lacks {missing or ' or '.join(POLICY_ENTRIES)} "
                              "(expected a training run's final.pt or checkpoint.pt)")
    return save_checkpoint(dst, {k: data[k] for k in (*_RUN_ENTRIES, *policy)})


def _norm(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


def load_state_checked(module: nn.Module | torch.optim.Optimizer, state: dict, what: str,
                       path: str | os.PathLike) -> None:
    """``module.load_state_dict(state)`` with errors re-raised as :class:`CheckpointError` naming ``what``."""
    try:
        module.load_state_dict(state)
    except (RuntimeError, ValueError, KeyError) as exc:
        raise CheckpointError(f"checkpoint {path}: {what} does not match this run's network: {exc}") from exc


def load_loss_state(loss, state: dict, what: str, path: str | os.PathLike) -> None:
    """:func:`load_state_checked` for a loss module of :func:`sac_loss`: TorchRL registers the target-entropy
    buffer on the loss's first use, so a checkpoint saved after training holds it and a fresh loss must first
    create it."""
    if "target_entropy_buffer" in state:
        _ = loss.target_entropy
    load_state_checked(loss, state, what, path)


# ------------------------------------------------------------------ logging
class RunLogger:
    """Appends rows to ``<dir>/<name>.csv`` and the numeric fields to TensorBoard under ``<dir>/tb``.

    ``purge_step``: TensorBoard hides the events of earlier writers at this step and later (a resumed
    run logs them again).
    """

    def __init__(self, run_dir: str | os.PathLike, tensorboard: bool = True, purge_step: int | None = None) -> None:
        self.dir = Path(run_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self._files: dict[str, tuple[Any, csv.DictWriter]] = {}
        self.t0 = time.perf_counter()
        self.tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(self.dir / "tb"), purge_step=purge_step)

    def log(self, name: str, row: dict, step: int, fields: Iterable[str] | None = None) -> None:
        """Write one row to ``<name>.csv`` (header from ``fields`` or the first row) and to TensorBoard."""
        if name not in self._files:
            path = self.dir / f"{name}.csv"
            keys = list(fields) if fields is not None else list(row)
            if path.exists() and path.stat().st_size > 0:
                with open(path) as fh:
                    header = fh.readline().strip().split(",")
                keys = header
                fh = open(path, "a", newline="")
                writer = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
            else:
                fh = open(path, "w", newline="")
                writer = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
                writer.writeheader()
            self._files[name] = (fh, writer)
        fh, writer = self._files[name]
        writer.writerow({k: _fmt(v) for k, v in row.items()})
        fh.flush()
        if self.tb is not None:
            for k, v in row.items():
                if isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and k != "step":
                    if math.isfinite(float(v)):
                        self.tb.add_scalar(f"{name}/{k}", float(v), step)

    def close(self) -> None:
        """Flush and close every file."""
        for fh, _ in self._files.values():
            fh.close()
        self._files.clear()
        if self.tb is not None:
            self.tb.flush()
            self.tb.close()
            self.tb = None


def truncate_csv(path: str | os.PathLike, max_step: int) -> None:
    """Keep the header and the complete rows whose ``step`` is at most ``max_step`` (after a resume from an
    earlier checkpoint); a last row cut short by a killed process is dropped too."""
    path = Path(path)
    if not path.exists():
        return
    with open(path, newline="") as fh:
        text = fh.read()
    text = text[:text.rfind("\n") + 1]  # "" or up to the last complete line
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:  # not even a complete header: the logger starts the file again
        atomic_write(path, lambda fh: None)
        return
    if "step" not in rows[0]:
        return
    i = rows[0].index("step")
    keep = [rows[0]] + [r for r in rows[1:] if len(r) == len(rows[0]) and _step_at_most(r[i], max_step)]
    atomic_write(path, lambda fh: csv.writer(fh).writerows(keep), newline="")


def _step_at_most(value: str, max_step: int) -> bool:
    try:
        return int(float(value)) <= max_step
    except ValueError:
        return False


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, torch.Tensor):
        return f"{float(v):.6g}"
    return v
