"""Soft Actor-Critic on ``multifinger/SoftGrasp-v0`` (paper Sec. IV-B), one readable file.

Read it top to bottom: configuration → env → networks → the algorithm (its loss and optimisers, what a
transition keeps, how it acts, what it minimises) → entry points.  The pieces are TorchRL's
(``GymWrapper`` with an ``InitTracker``, ``ProbabilisticActor`` + ``TanhNormal``, ``ValueOperator``
twin Q-nets, ``SACLoss`` with a TD(0) estimator, ``SoftUpdate``); collection, updates, logging,
checkpoints and exact resume are :func:`agents.trainer.train`'s, shared with the multi-agent SACs — a
plain ``env.step`` loop, one env, one gradient step per env step.

The paper used Stable Baselines (SB2) SAC with ``LnMlpPolicy`` (2 × 64, ReLU, layer norm), the
entropy coefficient learned from 0.1 and every other setting at the SB2 default; the defaults of
:class:`~agents.common.TrainConfig` are those, each with its source.  Where TorchRL's SAC differs from
SB2's, the difference is stated in ``docs/learning.md`` (SB2 learns a state-value net V and its target;
TorchRL's v2 loss used here bootstraps from twin target Q-nets instead).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from agents import trainer
from agents.common import (LOSS_COLUMNS, QNet, TrainConfig, actor_body, config_from_args as _config_from_args,
                           load_checkpoint, load_loss_state, load_state_checked, sac_loss, tanh_normal_actor)
from agents.trainer import CHECKPOINT_NAME, FINAL_NAME, Algorithm, run_finished

__all__ = ["SACConfig", "SAC", "make_env", "train", "load_actor", "load_critics", "critics_of", "config_from_args",
           "main_from_args", "init_actor_output", "run_finished", "CHECKPOINT_NAME", "FINAL_NAME"]

CHECKPOINT_KIND = "sac"


# ====================================================================== 1. configuration
@dataclass
class SACConfig(TrainConfig):
    """TrainConfig (the paper's and SB2's settings) plus the single-agent options."""

    algos = ("sac",)
    algo: str = "sac"
    actor_init_log_std: float | None = None  # ours: None = PyTorch's default init; a value zero-initialises the
    #                                          actor's output layer: μ = 0 (the synergy in residual mode), σ = e^value
    actor_warmup_steps: int = 0  # ours: env steps before the actor and α are updated (the critics learn from the
    #                              first update on); 0 = SB2's behaviour. With residual actions the actor then starts
    #                              following a critic that has seen the synergy's neighbourhood, not a random one
    noise_correlation: float = 0.0  # ours: 0 = SAC's independent sample each step; ρ in (0, 1) = the policy's
    #                                 Gaussian noise follows an AR(1) process within an episode, ε_t = ρ ε_{t-1} +
    #                                 √(1-ρ²) ξ_t (unit variance, like Ornstein-Uhlenbeck noise), so that exploring
    #                                 does not shake a held object loose with a new random command every 0.1 s

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.loss == "fused" and self.compile:
            raise ValueError("compile=true compiles TorchRL's losses; loss 'fused' is not compiled: set compile=false "
                             "or loss=torchrl")
        if not 0.0 <= self.noise_correlation < 1.0:
            raise ValueError(f"noise_correlation must lie in [0, 1), got {self.noise_correlation}")
        if self.noise_correlation and self.env_workers > 1:
            raise ValueError(f"noise_correlation={self.noise_correlation} follows one episode at a time; it needs "
                             f"env_workers 0 or 1, got {self.env_workers}")


# ====================================================================== 2. environment
def make_env(cfg: SACConfig, seed: int, object_ids=None):
    """The training env: SoftGraspEnv (``cfg.train_mode``) → TorchRL ``GymWrapper`` → ``InitTracker``."""
    from torchrl.envs import GymWrapper, InitTracker, TransformedEnv

    from envs.soft_grasp import SoftGraspEnv

    task = cfg.task_config()
    raw = SoftGraspEnv(split=cfg.split, object_ids=object_ids, mode=cfg.train_mode, task_config=task)
    env = TransformedEnv(GymWrapper(raw, device="cpu"), InitTracker())
    env.set_seed(seed)
    return env, raw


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
    """A TanhNormal ``ProbabilisticActor``, its body (obs → (loc, scale)) and one Q ``ValueOperator`` (SACLoss
    makes the twin; None with ``loss: fused``, whose critics are built with the loss)."""
    from torchrl.modules import ValueOperator

    obs_dim = env.observation_spec["observation"].shape[-1]
    act_dim = env.action_spec.shape[-1]
    body = actor_body(obs_dim, act_dim, cfg.hidden, cfg.layer_norm, cfg.kt_scale)
    if cfg.actor_init_log_std is not None:
        init_actor_output(body, act_dim, cfg.actor_init_log_std)
    actor = tanh_normal_actor(body, "observation", "action", env.action_spec)
    qvalue = None if cfg.loss == "fused" else ValueOperator(QNet(obs_dim, act_dim, cfg.hidden, cfg.layer_norm,
                                                                 cfg.kt_scale), in_keys=["observation", "action"])
    return actor, body, qvalue


def load_prior_for(cfg: SACConfig, env):
    """The prior transitions of ``cfg.prior_data`` (:func:`agents.prior.prior_transitions`), checked against the
    env's observation and action sizes."""
    from agents.prior import prior_transitions

    td = prior_transitions(cfg.prior_data, cfg.task_config())
    for key, spec in (("observation", env.observation_spec["observation"]), ("action", env.action_spec)):
        if td[key].shape[-1] != spec.shape[-1]:
            raise ValueError(f"prior data {cfg.prior_data} has {key}s of size {td[key].shape[-1]}, this run's env "
                             f"{spec.shape[-1]} (build them for the same task settings)")
    return td


# ====================================================================== 4. the algorithm
class SAC(Algorithm):
    """One agent: a TanhNormal actor, twin Q critics and a learned α on the whole S and A (Eq. 7, 8)."""

    kind = CHECKPOINT_KIND
    name = "sac"
    transition_keys = ("observation", "action", ("next", "observation"), ("next", "reward"), ("next", "done"),
                       ("next", "terminated"), ("next", "truncated"))
    reward_keys = (("next", "reward"),)
    log_fields = tuple(LOSS_COLUMNS.values())

    def __init__(self, cfg: SACConfig, object_ids=None, env_factory=None) -> None:
        """``env_factory(cfg, seed, object_ids) -> (torchrl_env, gym_env)`` replaces :func:`make_env`."""
        self.cfg = cfg
        self.build_env = functools.partial(env_factory or make_env, cfg, object_ids=object_ids)
        self.env, self.raw_env = self.build_env(cfg.seed)
        self.actor, self.body, qvalue = make_actor_critic(cfg, self.env)
        obs_dim, act_dim = self.env.observation_spec["observation"].shape[-1], self.env.action_spec.shape[-1]
        if cfg.loss == "fused":
            from agents.ensemble import fused_sac_loss

            self.loss_module, updater, self.optimisers = fused_sac_loss(cfg, self.body, obs_dim, act_dim)
        else:
            self.loss_module, updater, self.optimisers = sac_loss(cfg, self.actor, qvalue, self.env.action_spec,
                                                                   num_critics=cfg.num_critics)
        self.target_updaters = [updater]
        self.prior = None if cfg.prior_data is None else load_prior_for(cfg, self.env)
        self.prior_ratio = cfg.prior_ratio
        self._noise = None  # the AR(1) exploration noise of the episode in progress (noise_correlation > 0)
        self.meta = {"algo": "sac", "obs_dim": obs_dim, "act_dim": act_dim, "hidden": list(cfg.hidden),
                     "layer_norm": cfg.layer_norm, "kt_scale": cfg.kt_scale}

    @staticmethod
    def rng_of(raw_env) -> np.random.Generator:
        """The Gymnasium env's ``np_random``."""
        return raw_env.np_random

    def act(self, td):
        """A sample of the squashed Gaussian policy: tanh(μ + σ ε), ε independent each step or AR(1) within an
        episode (``noise_correlation``)."""
        rho = self.cfg.noise_correlation
        if rho == 0.0:
            return self.actor(td)
        loc, scale = self.body(td["observation"])
        xi = torch.randn_like(loc)
        if self._noise is None or bool(td["is_init"].any()):  # a new episode: a fresh unit-variance draw
            self._noise = xi
        else:
            self._noise = rho * self._noise + math.sqrt(1.0 - rho * rho) * xi
        td["action"] = torch.tanh(loc + scale * self._noise)
        return td

    def loss(self, batch, step: int):
        """The critics' loss, plus the actor's and α's once ``actor_warmup_steps`` have passed."""
        out = self.loss_module(batch)
        total = out["loss_qvalue"]  # the three losses have independent graphs
        if step >= self.cfg.actor_warmup_steps:
            total = total + out["loss_actor"] + out["loss_alpha"]
        return total, {col: float(out[k].detach()) for k, col in LOSS_COLUMNS.items()}

    def state_dict(self) -> dict:
        """``actor``: the policy body (the evaluator's); ``loss``: actor, critics, target critics, log α."""
        return {"actor": self.body.state_dict(), "loss": self.loss_module.state_dict()}

    def load_state_dict(self, data: dict, path: Path) -> None:
        """Load the loss module (the acting actor shares its parameters)."""
        load_loss_state(self.loss_module, data["loss"], "loss module (actor, critics, targets, log α)", path)


# ====================================================================== 5. entry points
ALGORITHM = SAC  # what this module trains (agents.trainer.Algorithm), by the name agents.train_cli.ALGOS maps here


def train(cfg: SACConfig, out_dir: str | Path, resume: bool | str = False, object_ids=None, env_factory=None) -> dict:
    """Train (or resume) SAC into ``out_dir`` with :func:`agents.trainer.train`; returns its summary.

    ``env_factory(cfg, seed, object_ids) -> (torchrl_env, gym_env)`` replaces :func:`make_env` (tests
    use it to check that the learner solves a task with a known optimum).
    """
    return trainer.train(cfg, ALGORITHM, out_dir, resume, object_ids=object_ids, env_factory=env_factory)


def load_actor(path: str | Path) -> tuple[torch.nn.Module, dict]:
    """The actor body (obs → (loc, scale)) of a SAC checkpoint, in eval mode, and the checkpoint."""
    data = load_checkpoint(path, kind=CHECKPOINT_KIND)
    m = data["meta"]
    body = actor_body(m["obs_dim"], m["act_dim"], tuple(m["hidden"]), m["layer_norm"], m.get("kt_scale", 1.0))
    load_state_checked(body, data["actor"], "actor", path)
    body.eval()
    return body, data


def load_critics(path: str | Path) -> tuple[list[torch.nn.Module], dict]:
    """The Q networks of a SAC checkpoint's critic ensemble (twin Q or ``num_critics``), in eval mode, and the
    checkpoint; a checkpoint stripped to its actor raises :class:`~agents.common.CheckpointError`."""
    data = load_checkpoint(path, kind=CHECKPOINT_KIND)
    return critics_of(data, path), data


def critics_of(data: dict, path: str | Path) -> list[torch.nn.Module]:
    """The critic ensemble of an already loaded SAC checkpoint ``data`` (read from ``path``), in eval mode."""
    from agents.common import CheckpointError

    stacked = {}
    for prefix in ("qvalue_network_params.module.", "critics."):  # TorchRL's loss, the fused one (loss: fused)
        stacked = stacked or {k[len(prefix):]: v for k, v in data.get("loss", {}).items() if k.startswith(prefix)}
    if not stacked:
        raise CheckpointError(f"checkpoint {path} holds no critics (an actor-only file); the critics' choice "
                              "needs a training checkpoint (final.pt or checkpoint.pt)")
    m = data["meta"]
    shared = {k: stacked.pop(k) for k in list(stacked) if k.startswith("obs_scale.") and stacked[k].ndim == 1}
    n = next(iter(stacked.values())).shape[0]  # the fused ensemble keeps one unit scaling for all its members
    nets = []
    for i in range(n):
        q = QNet(m["obs_dim"], m["act_dim"], tuple(m["hidden"]), m["layer_norm"], m.get("kt_scale", 1.0))
        load_state_checked(q, {**{k: v[i] for k, v in stacked.items()}, **shared}, f"critic {i}", path)
        nets.append(q.eval())
    return nets


def config_from_args(args) -> SACConfig:
    """A :class:`SACConfig` from the ``multifinger train`` arguments (a setting of the multi-agent SACs is refused)."""
    return _config_from_args(SACConfig, args, "sac")


def main_from_args(args) -> None:
    """Entry point of ``multifinger train --algo sac``."""
    trainer.main(args, config_from_args, train)
