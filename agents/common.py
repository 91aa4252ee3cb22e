"""What the single-agent SAC and the (later) multi-agent SACs share.

* :func:`mlp` — the Stable Baselines "LnMlp" body: Linear → LayerNorm → ReLU per hidden layer;
* :class:`GaussianHead` — SB2's squashed-Gaussian parameterisation (log σ clipped to [−20, 2]);
* :class:`RunLogger` — one CSV row per event plus the same scalars to TensorBoard;
* :func:`save_checkpoint` / :func:`load_checkpoint` — atomic writes (temp file, then ``os.replace``)
  and loads that fail with a message naming the file and what did not match;
* :func:`seed_everything`, :func:`rng_state`, :func:`set_rng_state` — Python, NumPy and torch RNGs;
* :class:`TrainConfig` — the fields every trainer has (units and sources in the comments).

Only torch is imported at module level; TorchRL stays in the trainers (it takes seconds to import).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import torch
from torch import nn

from multifinger.atomic import atomic_write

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
    """Per-slot factors of S (Eq. 7): ``kt_scale`` for every κ and τ slot, 1 for the others (wrist, grasps, phase)."""
    from multifinger.task import NUM_FINGERS, NUM_GRASPS

    n_head, n_kt = 3 + 4 * NUM_GRASPS, 2 * NUM_FINGERS * n_segments
    if obs_dim < n_head + n_kt:
        raise ValueError(f"observation of {obs_dim} slots is shorter than S's {n_head + n_kt}")
    return [1.0] * n_head + [float(kt_scale)] * n_kt + [1.0] * (obs_dim - n_head - n_kt)


def actor_body(obs_dim: int, act_dim: int, hidden: Sequence[int] = (64, 64), layer_norm: bool = True,
               kt_scale: float = 1.0) -> nn.Sequential:
    """The policy network: (κ/τ unit scaling,) MLP to 2·act_dim, then :class:`GaussianHead` → (loc, scale)."""
    layers: list[nn.Module] = [mlp(obs_dim, 2 * act_dim, hidden, layer_norm), GaussianHead()]
    if kt_scale != 1.0:
        layers.insert(0, ObsScale(kt_scale_vector(obs_dim, kt_scale)))
    return nn.Sequential(*layers)


# ------------------------------------------------------------------ action parameterisation
GRASP0_YAW_SLOT, GRASP0_Q_SLOT = 5, 6  # observation_names(): grasp0_yaw, grasp0_q


def residual_phi(action: np.ndarray, obs: np.ndarray, half_range_rad: float) -> np.ndarray:
    """Re-map a1 so that φ = (best grasp's wrist yaw) + a1 · half_range, clipped to Eq. 8's [0, π/2]."""
    from multifinger.task import grasp_to_wrist_yaw

    a = np.array(action, dtype=np.float32, copy=True)
    if obs[GRASP0_Q_SLOT] > 0 or obs[GRASP0_YAW_SLOT] != 0:
        phi0 = grasp_to_wrist_yaw(float(obs[GRASP0_YAW_SLOT]))
    else:  # no grasp planned: the task keeps yaw 0
        phi0 = 0.0
    phi = float(np.clip(phi0 + float(np.clip(a[1], -1, 1)) * half_range_rad, 0.0, math.pi / 2))
    a[1] = 2.0 * phi / (math.pi / 2) - 1.0
    return a


# ------------------------------------------------------------------ configuration
# TaskConfig fields that TrainConfig sets from its own fields (TaskConfig name → TrainConfig name)
_OWNED_TASK_FIELDS = {"planner": "planner", "max_steps": "episode_steps", "action_duration_s": "action_duration_s",
                      "action_mode": "action_mode", "observe_phase": "observe_phase", "success_bonus": "success_bonus"}


@dataclass
class TrainConfig:
    """Fields every trainer shares (subclasses add the algorithm's own)."""

    seed: int = 0
    total_steps: int = 20_000  # paper Sec. IV-B: "overall training conducted for 2×10^4 steps"
    episode_steps: int = 50  # paper Sec. IV-B: 50 steps per episode (TaskConfig.max_steps)
    split: str = "train"  # paper Sec. IV-B: trained on the 100 training objects
    planner: str = "ggcnn"  # paper Sec. IV-A: GG-CNN grasp plans in the observation
    action_duration_s: float = 0.1  # ours (TaskConfig default): the paper does not give the time per step
    reward_scale: float = 1.0  # ours: 1 = the paper's Eq. 9 unscaled (SB2 does not scale rewards)
    action_mode: str = "absolute"  # paper Eq. 8 (TaskConfig.action_mode); "residual" = ours, on the synergy
    observe_phase: bool = False  # ours (TaskConfig.observe_phase): t / max_steps appended to S
    train_mode: str = "train"  # paper: plain 50-step episodes; "place" (ours): the same 50 steps, then the scripted
    #                            carry and release, so training experiences the carry; "test": the test episodes
    #                            (freeze rule: a lift ends the episode early and forfeits Eq. 9's remaining rewards)
    success_bonus: float = 0.0  # ours (TaskConfig.success_bonus): reward for a successful place; train_mode place/test
    task_overrides: dict = field(default_factory=dict)  # further TaskConfig settings, dotted keys for nested ones
    #   ({"scene.gripper.command_min_rad": 0.0}); they travel with the checkpoint into its evaluations
    checkpoint_every: int = 1_000  # ours: env steps between checkpoints (a multiple of episode_steps)
    save_buffer: bool = True  # ours: store the replay buffer in checkpoints (exact resume; ~20 MB)
    num_threads: int = 1  # ours: torch threads (one core per run on the 2-core machine)
    progress: bool = True  # ours: tqdm bar with the live episode reward

    def __post_init__(self) -> None:
        if self.train_mode not in ("train", "place", "test"):
            raise ValueError(f"train_mode must be 'train', 'place' or 'test', got {self.train_mode!r}")
        if self.success_bonus and self.train_mode == "train":
            raise ValueError(f"success_bonus={self.success_bonus} needs train_mode 'place' or 'test' (only those "
                             "episodes run the scripted place that decides success)")
        if self.task_overrides:
            clash = sorted(k for k in self.task_overrides if k.partition(".")[0] in _OWNED_TASK_FIELDS)
            if clash:
                raise ValueError(f"task_overrides {clash} are settings of the training config itself: use its "
                                 f"own fields/flags ({', '.join(_OWNED_TASK_FIELDS.values())})")
            self.task_config()  # unknown or invalid settings fail here, not in the middle of a run

    def to_dict(self) -> dict:
        """A JSON-able copy."""
        return dataclasses.asdict(self)

    def task_config(self, **kw):
        """The training episodes' :class:`~multifinger.task.TaskConfig` (``kw``: further fields)."""
        from multifinger.task import TaskConfig

        from multifinger.config import apply_overrides

        base = TaskConfig(**{task: getattr(self, own) for task, own in _OWNED_TASK_FIELDS.items()}, **kw)
        return apply_overrides(base, self.task_overrides) if self.task_overrides else base


def task_overrides_from_config(config: dict) -> dict:
    """The evaluator's ``EvalSpec.task_overrides`` that reproduce a run's episode settings (its saved config)."""
    from multifinger.task import TaskConfig

    default = TaskConfig()
    out = {}
    for name in ("action_duration_s", "action_mode", "observe_phase"):
        if name in config and config[name] != getattr(default, name):
            out[name] = config[name]
    out.update(config.get("task_overrides") or {})
    return out


def config_from_dict(cls: type, data: dict) -> Any:
    """Build dataclass ``cls`` from ``data``; unknown keys raise a ValueError naming them."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"unknown {cls.__name__} fields {unknown}; known: {sorted(names)}")
    kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()}
    return cls(**kw)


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


def _norm(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


def load_state_checked(module: nn.Module | torch.optim.Optimizer, state: dict, what: str, path: str | os.PathLike) -> None:
    """``module.load_state_dict(state)`` with errors re-raised as :class:`CheckpointError` naming ``what``."""
    try:
        module.load_state_dict(state)
    except (RuntimeError, ValueError, KeyError) as exc:
        raise CheckpointError(f"checkpoint {path}: {what} does not match this run's network: {exc}") from exc


# ------------------------------------------------------------------ logging
class RunLogger:
    """Appends rows to ``<dir>/<name>.csv`` and the numeric fields to TensorBoard under ``<dir>/tb``."""

    def __init__(self, run_dir: str | os.PathLike, tensorboard: bool = True) -> None:
        self.dir = Path(run_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self._files: dict[str, tuple[Any, csv.DictWriter]] = {}
        self.t0 = time.perf_counter()
        self.tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(self.dir / "tb"))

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
    """Drop rows whose ``step`` exceeds ``max_step`` (after a resume from an earlier checkpoint)."""
    path = Path(path)
    if not path.exists():
        return
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        return
    i = rows[0].index("step") if "step" in rows[0] else None
    if i is None:
        return
    keep = [rows[0]] + [r for r in rows[1:] if r and int(float(r[i])) <= max_step]
    atomic_write(path, lambda fh: csv.writer(fh).writerows(keep), newline="")


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, torch.Tensor):
        return f"{float(v):.6g}"
    return v
