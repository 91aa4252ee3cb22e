"""Soft Actor-Critic on ``multifinger/SoftGrasp-v0`` (paper Sec. IV-B), one readable file.

Read it top to bottom: configuration → env → networks → loss/optimisers → replay buffer →
checkpoint helpers → the training loop.  The pieces are TorchRL's (``GymWrapper`` with an
``InitTracker``, ``ProbabilisticActor`` + ``TanhNormal``, ``ValueOperator`` twin Q-nets,
``SACLoss`` with a TD(0) estimator, ``SoftUpdate``, ``ReplayBuffer`` over ``LazyTensorStorage``);
the loop is a plain ``env.step`` loop — one env, one gradient step per env step — which on this
machine is as fast as a ``Collector`` and lets checkpoints fall exactly on episode boundaries.

The paper used Stable Baselines (SB2) SAC with ``LnMlpPolicy`` (2 × 64, ReLU, layer norm), the
entropy coefficient learned from 0.1 and every other setting at the SB2 default; the defaults of
:class:`SACConfig` are those, each with its source.  Where TorchRL's SAC differs from SB2's, the
difference is stated in ``docs/sac.md`` (SB2 learns a state-value net V and its target; TorchRL's
v2 loss used here bootstraps from twin target Q-nets instead).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from agents.common import (CheckpointError, QNet, RunLogger, TrainConfig, actor_body, config_from_dict,
                           load_checkpoint, load_state_checked, rng_state, save_checkpoint, seed_everything,
                           set_rng_state, truncate_csv)

CHECKPOINT_KIND = "sac"
CHECKPOINT_NAME = "checkpoint.pt"  # latest resumable state
FINAL_NAME = "final.pt"  # the finished run (no replay buffer): what the evaluator loads
TRAIN_CSV = "train"  # one row per episode in <out>/train.csv


# ====================================================================== 1. configuration
@dataclass
class SACConfig(TrainConfig):
    """SAC settings: the paper's where it gives them, SB2 SAC's defaults otherwise."""

    hidden: tuple[int, ...] = (64, 64)  # paper Sec. IV-B: two hidden layers of 64
    layer_norm: bool = True  # paper Sec. IV-B: "layer normalized version of this policy" (SB2 LnMlpPolicy)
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
    target_entropy: float | None = None  # SB2 default 'auto' = −dim(A) = −6 (None here means auto)
    kt_scale: float = 1.0  # ours: κ, τ (1/m in S) multiplied by this before both nets; 0.01 = 1/cm (unit not in paper)
    phi_half_range_rad: float | None = None  # ours: None = Eq. 8's absolute φ ∈ [0, π/2]; a value makes
    #                                          φ = best grasp's wrist yaw + a1 · this (a residual on the plan)
    reward_w2_per_m: float | None = None  # ours: w2 of Eq. 9 per metre; None = RewardConfig's (1/m, the unit of
    #                                       d_c is not stated in the paper); 100 would read w2 = 1 per cm
    actor_init_log_std: float | None = None  # ours: None = PyTorch's default init; a value zero-initialises the
    #                                          actor's output layer: μ = 0 (the synergy in residual mode), σ = e^value
    actor_warmup_steps: int = 0  # ours: env steps before the actor and α are updated (the critics learn from the
    #                              first update on); 0 = SB2's behaviour. With residual actions the actor then starts
    #                              following a critic that has seen the synergy's neighbourhood, not a random one

    def task_config(self, **kw):
        """The training episodes' TaskConfig, with Eq. 9's w2 from ``reward_w2_per_m`` when it is set."""
        from multifinger.reward import RewardConfig

        if self.reward_w2_per_m is not None:
            kw.setdefault("reward", RewardConfig(w2=self.reward_w2_per_m))
        return super().task_config(**kw)

    def to_dict(self) -> dict:
        """A JSON-able copy."""
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        return d


# fields that may differ between a checkpoint and the run resuming it
_RESUMABLE_FIELDS = {"total_steps", "checkpoint_every", "save_buffer", "num_threads", "progress"}
_RUN_FIELDS = {"seed"}  # always present in a checkpoint; never filled from defaults
_META_DEFAULTS = {"kt_scale": 1.0, "phi_half_range_rad": None}  # meta entries newer than the oldest checkpoints


# ====================================================================== 2. environment
def make_env(cfg: SACConfig, seed: int, object_ids=None):
    """The training env: SoftGraspEnv (``cfg.train_mode``) → TorchRL ``GymWrapper`` → ``InitTracker``."""
    from torchrl.envs import GymWrapper, InitTracker, TransformedEnv

    from envs.soft_grasp import SoftGraspEnv

    task = cfg.task_config()
    raw = SoftGraspEnv(split=cfg.split, object_ids=object_ids, mode=cfg.train_mode, task_config=task)
    inner = raw if cfg.phi_half_range_rad is None else ResidualPhiWrapper(raw, cfg.phi_half_range_rad)
    env = TransformedEnv(GymWrapper(inner, device="cpu"), InitTracker())
    env.set_seed(seed)
    return env, raw


def _residual_phi_wrapper_cls():
    import gymnasium as gym

    from agents.common import residual_phi

    class _ResidualPhi(gym.Wrapper):
        """Agent-side action map: a1 is a residual on the planner's best-grasp yaw (see ``residual_phi``)."""

        def __init__(self, env, half_range_rad: float) -> None:
            super().__init__(env)
            self.half_range_rad = float(half_range_rad)
            self._obs = None

        def reset(self, **kw):
            obs, info = self.env.reset(**kw)
            self._obs = obs
            return obs, info

        def step(self, action):
            a = np.asarray(action, dtype=np.float32)
            if a.shape == (6,) and np.all(np.isfinite(a)):
                a = residual_phi(a, self._obs, self.half_range_rad)
            out = self.env.step(a)
            self._obs = out[0]
            return out

    return _ResidualPhi


def ResidualPhiWrapper(env, half_range_rad: float):  # noqa: N802 - a class factory (gymnasium imported lazily)
    """Wrap ``env`` so that the agent's a1 is a residual around the best grasp's wrist yaw."""
    return _residual_phi_wrapper_cls()(env, half_range_rad)


# ====================================================================== 3. networks
def init_actor_output(body: torch.nn.Module, act_dim: int, log_std: float) -> None:
    """Zero the actor's output layer, then set its log σ biases: the initial policy is tanh(N(0, e^(2·log_std)))."""
    last = [m for m in body.modules() if isinstance(m, torch.nn.Linear)][-1]
    if last.out_features != 2 * act_dim:
        raise ValueError(f"the actor's last Linear has {last.out_features} outputs, expected 2·{act_dim}")
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()
        last.bias[act_dim:] = float(log_std)


def make_actor_critic(cfg: SACConfig, env):
    """A TanhNormal ``ProbabilisticActor`` and one Q ``ValueOperator`` (SACLoss makes the twin)."""
    from tensordict.nn import TensorDictModule
    from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator

    obs_dim = env.observation_spec["observation"].shape[-1]
    act_dim = env.action_spec.shape[-1]
    body = actor_body(obs_dim, act_dim, cfg.hidden, cfg.layer_norm, cfg.kt_scale)
    if cfg.actor_init_log_std is not None:
        init_actor_output(body, act_dim, cfg.actor_init_log_std)
    actor = ProbabilisticActor(
        TensorDictModule(body, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"], spec=env.action_spec, distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=False)
    qvalue = ValueOperator(QNet(obs_dim, act_dim, cfg.hidden, cfg.layer_norm, cfg.kt_scale), in_keys=["observation", "action"])
    return actor, qvalue, body


# ====================================================================== 4. loss, target updates, optimisers
def make_loss(cfg: SACConfig, actor, qvalue, env):
    """``SACLoss`` (twin Q, learned α from ``alpha_init``), TD(0) targets, ``SoftUpdate`` and 3 Adams."""
    from torchrl.objectives import SACLoss, SoftUpdate, ValueEstimators

    loss = SACLoss(actor, qvalue, num_qvalue_nets=2, loss_function="l2", alpha_init=cfg.alpha_init,
                   fixed_alpha=False, action_spec=env.action_spec,
                   target_entropy="auto" if cfg.target_entropy is None else cfg.target_entropy)
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.gamma)
    updater = SoftUpdate(loss, tau=cfg.tau)
    optim = {
        "actor": torch.optim.Adam(list(loss.actor_network_params.flatten_keys().values()), lr=cfg.lr),
        "critic": torch.optim.Adam(list(loss.qvalue_network_params.flatten_keys().values()), lr=cfg.lr),
        "alpha": torch.optim.Adam([loss.log_alpha], lr=cfg.lr),
    }
    return loss, updater, optim


# ====================================================================== 5. replay buffer
def make_buffer(cfg: SACConfig):
    """A uniform replay buffer of ``buffer_size`` transitions in a ``LazyTensorStorage``."""
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    return ReplayBuffer(storage=LazyTensorStorage(cfg.buffer_size), batch_size=cfg.batch_size)


_KEEP = ("observation", "action", ("next", "observation"), ("next", "reward"), ("next", "done"),
         ("next", "terminated"), ("next", "truncated"))


# ====================================================================== 6. checkpoints
def _meta(cfg: SACConfig, obs_dim: int, act_dim: int) -> dict:
    return {"algo": "sac", "obs_dim": obs_dim, "act_dim": act_dim, "hidden": list(cfg.hidden),
            "layer_norm": cfg.layer_norm, "kt_scale": cfg.kt_scale, "phi_half_range_rad": cfg.phi_half_range_rad}


def _check_config(saved: dict, cfg: SACConfig, path: Path) -> None:
    now = cfg.to_dict()
    defaults = SACConfig().to_dict()  # a field newer than the checkpoint counts as its default
    saved = {**{k: v for k, v in defaults.items() if k not in _RUN_FIELDS}, **saved}
    bad = [f"{k}: checkpoint {saved.get(k)!r} vs run {now[k]!r}" for k in now
           if k not in _RESUMABLE_FIELDS and saved.get(k) != now[k]]
    if bad:
        raise CheckpointError(f"checkpoint {path} was written with other settings: " + "; ".join(bad))


def load_actor(path: str | Path) -> tuple[torch.nn.Module, dict]:
    """The deterministic-ready actor body (obs → (loc, scale)) of a SAC checkpoint, and its meta."""
    data = load_checkpoint(path, kind=CHECKPOINT_KIND)
    m = data["meta"]
    body = actor_body(m["obs_dim"], m["act_dim"], tuple(m["hidden"]), m["layer_norm"], m.get("kt_scale", 1.0))
    load_state_checked(body, data["actor"], "actor", path)
    body.eval()
    return body, data


# ====================================================================== 7. training
def load_for_resume(src: Path, kind: str, meta: dict, cfg: TrainConfig, meta_defaults: dict | None = None) -> dict:
    """Load a checkpoint to resume from and check that its meta and settings match this run."""
    data = load_checkpoint(src, kind=kind)
    saved_meta = {**(meta_defaults or {}), **data.get("meta", {})}
    bad = [f"{k}: checkpoint has {saved_meta.get(k)!r}, this run needs {v!r}" for k, v in meta.items()
           if saved_meta.get(k) != v]
    if bad:
        raise CheckpointError(f"checkpoint {src} is incompatible with this run: " + "; ".join(bad))
    _check_config(data["config"], cfg, src)
    return data


def restore_training_state(data: dict, src: Path, optim: dict, rb, env_rng: np.random.Generator,
                           out: Path) -> tuple[int, int, float]:
    """Restore optimisers, replay buffer and RNGs; trim the CSV; return (step, episode, wall_s)."""
    for name, opt in optim.items():
        load_state_checked(opt, data["optim"][name], f"{name} optimiser", src)
    if data.get("buffer") is not None:
        rb.load_state_dict(data["buffer"])
    set_rng_state(data["rng"])
    env_rng.bit_generator.state = json.loads(data["env_rng"])
    step, episode, wall_s = int(data["step"]), int(data["episode"]), float(data["wall_s"])
    truncate_csv(out / f"{TRAIN_CSV}.csv", step)
    return step, episode, wall_s


def training_state(kind: str, meta: dict, cfg: TrainConfig, step: int, episode: int, wall_s: float, optim: dict,
                   rb, with_buffer: bool, env_rng: np.random.Generator) -> dict:
    """The checkpoint entries every trainer writes (the models are added by the caller)."""
    return {"kind": kind, "meta": meta, "config": cfg.to_dict(), "step": step, "episode": episode, "wall_s": wall_s,
            "optim": {k: o.state_dict() for k, o in optim.items()},
            "buffer": rb.state_dict() if with_buffer and len(rb) else None,
            "rng": rng_state(), "env_rng": json.dumps(env_rng.bit_generator.state)}


def start_run(cfg: TrainConfig, out_dir: str | Path, resume: bool | str) -> tuple[Path, Path]:
    """Check a run folder and the checkpoint cadence, pin threads and seed; returns (folder, checkpoint path)."""
    out = Path(out_dir)
    ckpt_path = out / CHECKPOINT_NAME
    if not resume and ckpt_path.exists():
        raise CheckpointError(f"{ckpt_path} exists: pass resume=True (--resume) to continue it, or another --out")
    if cfg.checkpoint_every % cfg.episode_steps:
        raise ValueError(f"checkpoint_every ({cfg.checkpoint_every}) must be a multiple of episode_steps "
                         f"({cfg.episode_steps}) so that checkpoints fall on episode ends")
    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    return out, ckpt_path


def train(cfg: SACConfig, out_dir: str | Path, resume: bool | str = False, object_ids=None, env_factory=None) -> dict:
    """Train (or resume) SAC into ``out_dir``; returns a summary dict (also written to ``summary.json``).

    ``resume=True`` continues from ``out_dir/checkpoint.pt`` (an error if it is missing), a path
    continues from that file; ``resume=False`` refuses a folder that already holds a checkpoint.
    ``env_factory(cfg, seed, object_ids) -> (torchrl_env, gym_env)`` replaces :func:`make_env` (tests
    use it to check that the learner solves a task with a known optimum).
    """
    from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

    out, ckpt_path = start_run(cfg, out_dir, resume)

    # ---- build everything (a resume rebuilds the same objects, then overwrites their state)
    env, raw = (env_factory or make_env)(cfg, cfg.seed, object_ids)
    actor, qvalue, body = make_actor_critic(cfg, env)
    loss, updater, optim = make_loss(cfg, actor, qvalue, env)
    rb = make_buffer(cfg)
    obs_dim, act_dim = env.observation_spec["observation"].shape[-1], env.action_spec.shape[-1]
    meta = _meta(cfg, obs_dim, act_dim)
    step, episode, wall_before = 0, 0, 0.0

    if resume:
        src = ckpt_path if resume is True else Path(resume)
        data = load_for_resume(src, CHECKPOINT_KIND, meta, cfg, _META_DEFAULTS)
        load_state_checked(loss, data["loss"], "loss module (actor, critics, targets, log α)", src)
        step, episode, wall_before = restore_training_state(data, src, optim, rb, raw.np_random, out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    logger = RunLogger(out)
    t0 = time.perf_counter()

    def wall() -> float:
        return wall_before + time.perf_counter() - t0

    def checkpoint(path: Path, with_buffer: bool) -> None:
        save_checkpoint(path, {
            **training_state(CHECKPOINT_KIND, meta, cfg, step, episode, wall(), optim, rb, with_buffer, raw.np_random),
            "actor": body.state_dict(), "loss": loss.state_dict()})

    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.total_steps, initial=step, desc=f"sac seed {cfg.seed}", unit="step", smoothing=0.05)

    # ---- the loop: act → step → store → learn → (episode end: log, checkpoint, reset)
    next_ckpt = (step // cfg.checkpoint_every + 1) * cfg.checkpoint_every
    td = env.reset()
    ep_reward, ep_len, ep_losses = 0.0, 0, []
    while step < cfg.total_steps:
        if step < cfg.learning_starts:  # SB2: uniform random actions before learning starts
            td["action"] = torch.rand(act_dim) * 2.0 - 1.0
        else:
            with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
                td = actor(td)
        try:
            td = env.step(td)
        except Exception as exc:  # a diverged physics step: drop the episode's last transition, reset
            from multifinger.scene import PhysicsDivergenceError

            if not isinstance(exc, PhysicsDivergenceError):
                raise
            logger.log("events", {"step": step, "episode": episode, "event": f"physics_divergence: {exc}"}, step)
            td, ep_reward, ep_len = env.reset(), 0.0, 0
            continue
        step += 1
        ep_len += 1
        r = float(td["next", "reward"])
        ep_reward += r
        tr = td.select(*_KEEP).clone()
        if cfg.reward_scale != 1.0:
            tr["next", "reward"] = tr["next", "reward"] * cfg.reward_scale
        rb.add(tr)

        if step >= cfg.learning_starts and step % cfg.train_freq == 0 and len(rb) >= cfg.batch_size:
            for g in range(cfg.gradient_steps):
                batch = rb.sample()
                ltd = loss(batch)
                total = ltd["loss_qvalue"]  # the three losses have independent graphs
                if step >= cfg.actor_warmup_steps:
                    total = total + ltd["loss_actor"] + ltd["loss_alpha"]
                for o in optim.values():
                    o.zero_grad(set_to_none=True)
                total.backward()
                for o in optim.values():
                    o.step()
                if (step + g) % cfg.target_update_interval == 0:
                    updater.step()
                ep_losses.append([float(ltd[k].detach()) for k in ("loss_actor", "loss_qvalue", "loss_alpha", "alpha",
                                                          "entropy")])
        if bar is not None:
            bar.update(1)
            if step % 10 == 0:
                bar.set_postfix(ep=episode, ep_reward=f"{ep_reward:.0f}", refresh=False)

        done = bool(td["next", "done"])
        td = step_mdp(td)
        if done:
            driver = getattr(raw, "driver", None)
            info = driver.last_info if driver is not None else {}
            lm = np.mean(ep_losses, axis=0) if ep_losses else [math.nan] * 5
            row = {"step": step, "episode": episode, "episode_reward": ep_reward, "episode_length": ep_len,
                   "success": info.get("success", "") if driver is not None and driver.mode != "train" else "",
                   "max_lift_m": float(info.get("max_lift_m", math.nan)),
                   "lifted": int(float(info.get("max_lift_m", 0.0)) >= 0.03),
                   "object_id": info.get("object_id", -1),
                   "actor_loss": lm[0], "qvalue_loss": lm[1], "alpha_loss": lm[2], "alpha": lm[3],
                   "entropy": lm[4], "wall_s": wall()}
            logger.log(TRAIN_CSV, row, step)
            episode += 1
            if bar is not None:
                bar.set_postfix(ep=episode, last_ep_reward=f"{ep_reward:.0f}", lifted=row["lifted"])
            ep_reward, ep_len, ep_losses = 0.0, 0, []
            if step >= next_ckpt or step >= cfg.total_steps:
                checkpoint(ckpt_path, cfg.save_buffer)
                next_ckpt = (step // cfg.checkpoint_every + 1) * cfg.checkpoint_every
            td = env.reset()
    if bar is not None:
        bar.close()
    checkpoint(out / FINAL_NAME, with_buffer=False)
    logger.close()
    env.close()
    summary = {"algo": "sac", "seed": cfg.seed, "steps": step, "episodes": episode, "wall_s": round(wall(), 1),
               "steps_per_s": round(step / wall(), 2) if wall() > 0 else None,
               "final_checkpoint": str(out / FINAL_NAME), "config": cfg.to_dict()}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def run_finished(out_dir: str | Path, total_steps: int) -> bool:
    """Whether ``out_dir`` holds a finished run of at least ``total_steps`` steps."""
    p = Path(out_dir) / "summary.json"
    if not p.exists() or not (Path(out_dir) / FINAL_NAME).exists():
        return False
    return json.loads(p.read_text()).get("steps", 0) >= total_steps


def config_from_args(args) -> SACConfig:
    """A :class:`SACConfig` from the ``multifinger train`` arguments."""
    kw = {"seed": args.seed, "planner": args.planner}
    for name in ("total_steps", "action_duration_s", "reward_scale", "checkpoint_every", "reward_w2_per_m",
                 "kt_scale", "phi_half_range_rad", "action_mode", "observe_phase", "actor_init_log_std",
                 "target_entropy", "train_mode", "success_bonus", "actor_warmup_steps"):
        v = getattr(args, name, None)
        if v is not None:
            kw[name] = v
    if getattr(args, "task_set", None):
        from agents.cli import parse_key_values

        kw["task_overrides"] = parse_key_values(args.task_set, "--task-set")
    if getattr(args, "no_save_buffer", False):
        kw["save_buffer"] = False
    if getattr(args, "no_progress", False):
        kw["progress"] = False
    return config_from_dict(SACConfig, kw)


def main_from_args(args) -> None:
    """Entry point of ``multifinger train --algo sac``."""
    try:
        cfg = config_from_args(args)
    except ValueError as exc:  # a bad flag combination or setting: one line naming it
        raise SystemExit(f"multifinger train: {exc}") from None
    try:
        summary = train(cfg, args.out, resume=bool(args.resume))
    except CheckpointError as exc:  # a clear one-line message instead of a traceback
        raise SystemExit(f"multifinger train: {exc}") from None
    print(json.dumps({k: v for k, v in summary.items() if k != "config"}))
