"""Multi-agent SAC on ``soft_grasp_v0`` (the wrist and each finger an agent), one readable file.

Read it top to bottom: configuration → observation slots → env → networks → losses/optimisers →
checkpoint helpers → the training loop → the evaluator's policy.  The env is the PettingZoo
``SoftGraspParallelEnv`` behind TorchRL's ``PettingZooWrapper`` with two groups, ``wrist`` (1 agent,
action 2-D) and ``finger`` (4 agents, action 1-D each), and ``return_state=True`` so that every
step also carries the whole S of Eq. 7 under ``"state"``.  Every agent receives the team reward.

Two algorithms, one SAC per group (TorchRL's ``SACLoss`` with the group's keys):

* **MASAC** — each group's twin critics see the *global state and the joint action*
  Q_g(S, a_wrist, a_f0..a_f3).  The critic target uses a joint next action drawn from every group's
  current policy; the actor loss of group g re-samples g's own action and keeps the other groups'
  replayed actions (MADDPG's convention).
* **ISAC** — independent learners: each agent's critics see only its own observation and action.

``share_fingers`` gives the four fingers one actor and one critic (TorchRL ``MultiAgentMLP`` with
``share_params=True``) or one each (``share_params=False``); the wrist is a group of one either way.
Shared fingers get no agent id: a finger is told apart only by its own κ, τ observations.

Entropy: one learned α per group (two in all), each from 0.1, with the target entropy −dim(A_i)
*per agent* (wrist −2, each finger −1: −6 summed over the team, SB2's "auto" for the 6-D action).
Every other setting is :class:`agents.sac.SACConfig`'s — the SB2 defaults the paper kept.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch
from torch import nn

from agents.common import (CheckpointError, GaussianHead, ObsScale, RunLogger, config_from_dict, kt_scale_vector,
                           load_checkpoint, load_state_checked, save_checkpoint)
from agents.policy import ActionPolicy
from agents.sac import (CHECKPOINT_NAME, FINAL_NAME, TRAIN_CSV, SACConfig, load_for_resume, make_buffer,
                        restore_training_state, run_finished, start_run, training_state)
from envs.soft_grasp_v0 import AGENTS, FINGERS, WRIST, SoftGraspParallelEnv
from multifinger.task import observation_bounds

__all__ = ["MASACConfig", "ALGOS", "GROUPS", "observation_slots", "train", "load_policy", "MultiAgentPolicy",
           "run_finished", "CHECKPOINT_NAME", "FINAL_NAME"]

CHECKPOINT_KIND = "masac"  # both algorithms; meta["algo"] says which
ALGOS = ("masac", "isac")
GROUPS: dict[str, list[str]] = {"wrist": [WRIST], "finger": list(FINGERS)}  # TorchRL group → PettingZoo agents


# ====================================================================== 1. configuration
@dataclass
class MASACConfig(SACConfig):
    """SACConfig (the paper's and SB2's settings) plus the multi-agent choices."""

    algo: str = "masac"  # ours: "masac" (critics on S + joint action) or "isac" (own observation + own action)
    share_fingers: bool = True  # ours: one actor/critic for the four fingers (True) or one per finger
    full_observation: bool = False  # ours: every agent observes the whole S (soft_grasp_v0 option)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.algo not in ALGOS:
            raise ValueError(f"unknown multi-agent algorithm {self.algo!r}; expected one of {list(ALGOS)}")
        if self.observe_phase:
            raise ValueError("observe_phase is supported by single-agent SAC only, not by masac/isac (yet)")
        if self.actor_warmup_steps:
            raise ValueError("actor_warmup_steps is supported by single-agent SAC only, not by masac/isac (yet)")


# ====================================================================== 2. observation slots
def observation_slots(n_segments: int = 10, full_observation: bool = False) -> dict[str, np.ndarray]:
    """Index into S of each agent's observation, computed by ``SoftGraspParallelEnv._slots`` without a scene."""
    stub = SimpleNamespace(full_observation=bool(full_observation), n_seg=int(n_segments),
                           driver=SimpleNamespace(task=SimpleNamespace(obs_dim=len(observation_bounds(n_segments)[0]),
                                                                       config=SimpleNamespace(observe_phase=False))))
    return {a: SoftGraspParallelEnv._slots(stub, a) for a in AGENTS}


# ====================================================================== 3. environment
def _strip_infos(env):
    """``env`` with empty infos: TorchRL makes every info value a tensor and wants step keys present at reset,
    while ours hold a string ("reason") and test-mode steps add keys.  The loop reads ``driver.last_info``."""
    from pettingzoo.utils.wrappers import BaseParallelWrapper

    class NoInfos(BaseParallelWrapper):
        def reset(self, seed=None, options=None):
            obs, _ = self.env.reset(seed=seed, options=options)
            return obs, {a: {} for a in obs}

        def step(self, actions):
            obs, rew, term, trunc, _ = self.env.step(actions)
            return obs, rew, term, trunc, {a: {} for a in obs}

    return NoInfos(env)


def make_env(cfg: MASACConfig, seed: int, object_ids=None):
    """The training env: SoftGraspParallelEnv (``cfg.train_mode``) → empty infos → ``PettingZooWrapper`` → ``InitTracker``."""
    from torchrl.envs import InitTracker, TransformedEnv
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    task = cfg.task_config()
    raw = SoftGraspParallelEnv(split=cfg.split, object_ids=object_ids, mode=cfg.train_mode, task_config=task,
                               full_observation=cfg.full_observation)
    with warnings.catch_warnings():  # "tested with PettingZoo 1.24.3": ours is 1.27, the API we use is unchanged
        warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested")
        wrapped = PettingZooWrapper(_strip_infos(raw), return_state=True, group_map=GROUPS, device="cpu")
    env = TransformedEnv(wrapped, InitTracker())
    env.set_seed(seed)
    return env, raw


# ====================================================================== 4. networks
def multi_agent_mlp(in_dim: int, out_dim: int, n_agents: int, share: bool, hidden=(64, 64),
                    layer_norm: bool = True) -> nn.Module:
    """``MultiAgentMLP`` with the SB2 "LnMlp" layout per agent: Linear → LayerNorm → ReLU per hidden layer."""
    from torchrl.modules import MultiAgentMLP

    return MultiAgentMLP(n_agent_inputs=in_dim, n_agent_outputs=out_dim, n_agents=n_agents, centralized=False,
                         share_params=share, num_cells=list(hidden), activation_class=nn.ReLU,
                         norm_class=nn.LayerNorm if layer_norm else None,
                         norm_kwargs=[{"normalized_shape": h} for h in hidden] if layer_norm else None)


def _obs_scale(slots: np.ndarray, n_segments: int, kt_scale: float) -> list[nn.Module]:
    """[ObsScale] multiplying the κ/τ slots among ``slots`` (indices into S) by ``kt_scale``; [] when it is 1."""
    if kt_scale == 1.0:
        return []
    full = np.asarray(kt_scale_vector(len(observation_bounds(n_segments)[0]), kt_scale))
    return [ObsScale(full[slots].tolist())]


def actor_net(obs_dim: int, act_dim: int, n_agents: int, share: bool, hidden=(64, 64), layer_norm: bool = True,
              scale: list[nn.Module] | None = None) -> nn.Sequential:
    """One group's policy: obs [..., n, d] → (loc, scale) [..., n, act_dim] with SB2's log σ clip."""
    return nn.Sequential(*(scale or []), multi_agent_mlp(obs_dim, 2 * act_dim, n_agents, share, hidden, layer_norm),
                         GaussianHead())


class LocalQ(nn.Module):
    """ISAC critic: Q_i(o_i, a_i) for every agent of a group, ``[..., n, 1]``."""

    def __init__(self, obs_dim: int, act_dim: int, n_agents: int, share: bool, hidden=(64, 64), layer_norm=True,
                 scale: list[nn.Module] | None = None) -> None:
        super().__init__()
        self.scale = nn.Sequential(*(scale or []))
        self.net = multi_agent_mlp(obs_dim + act_dim, 1, n_agents, share, hidden, layer_norm)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q of each agent's own observation and action."""
        return self.net(torch.cat([self.scale(obs), action], dim=-1))


class CentralQ(nn.Module):
    """MASAC critic: Q_i(S, a_wrist, a_f0..a_f3) for every agent of a group, ``[..., n, 1]``."""

    def __init__(self, state_dim: int, joint_act_dim: int, n_agents: int, share: bool, hidden=(64, 64),
                 layer_norm=True, scale: list[nn.Module] | None = None) -> None:
        super().__init__()
        self.n_agents = n_agents
        self.scale = nn.Sequential(*(scale or []))
        self.net = multi_agent_mlp(state_dim + joint_act_dim, 1, n_agents, share, hidden, layer_norm)

    def forward(self, state: torch.Tensor, *group_actions: torch.Tensor) -> torch.Tensor:
        """Q of the global state and every group's actions (flattened), the same input for each agent."""
        x = torch.cat([self.scale(state)] + [a.flatten(-2) for a in group_actions], dim=-1)
        return self.net(x.unsqueeze(-2).expand(*x.shape[:-1], self.n_agents, x.shape[-1]))


def _dims(env) -> dict[str, dict]:
    """Per group: agents, observation and action sizes (from the wrapped env's specs)."""
    obs, act = env.full_observation_spec, env.full_action_spec
    return {g: {"agents": list(agents), "n": len(agents), "obs_dim": obs[g, "observation"].shape[-1],
                "act_dim": act[g, "action"].shape[-1]} for g, agents in GROUPS.items()}


def make_actor_critic(cfg: MASACConfig, env, n_segments: int):
    """Per group: a TanhNormal ``ProbabilisticActor``, its body, and one Q ``TensorDictModule`` (SACLoss twins it)."""
    from tensordict.nn import TensorDictModule
    from torchrl.modules import ProbabilisticActor, TanhNormal

    dims = _dims(env)
    slots = observation_slots(n_segments, cfg.full_observation)
    state_dim = env.full_observation_spec["state"].shape[-1]
    joint_act = sum(d["n"] * d["act_dim"] for d in dims.values())
    actors, bodies, qvalues = {}, {}, {}
    for g, d in dims.items():
        share = cfg.share_fingers and g == "finger"
        body = actor_net(d["obs_dim"], d["act_dim"], d["n"], share, cfg.hidden, cfg.layer_norm,
                         _obs_scale(slots[d["agents"][0]], n_segments, cfg.kt_scale))
        actors[g] = ProbabilisticActor(
            TensorDictModule(body, in_keys=[(g, "observation")], out_keys=[(g, "loc"), (g, "scale")]),
            in_keys={"loc": (g, "loc"), "scale": (g, "scale")}, out_keys=[(g, "action")],
            spec=env.full_action_spec[g, "action"], distribution_class=TanhNormal,
            distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=False)
        bodies[g] = body
        if cfg.algo == "masac":
            q = CentralQ(state_dim, joint_act, d["n"], share, cfg.hidden, cfg.layer_norm,
                         _obs_scale(np.arange(state_dim), n_segments, cfg.kt_scale))
            in_keys = ["state"] + [(h, "action") for h in dims]
        else:
            q = LocalQ(d["obs_dim"], d["act_dim"], d["n"], share, cfg.hidden, cfg.layer_norm,
                       _obs_scale(slots[d["agents"][0]], n_segments, cfg.kt_scale))
            in_keys = [(g, "observation"), (g, "action")]
        qvalues[g] = TensorDictModule(q, in_keys=in_keys, out_keys=[(g, "state_action_value")])
    return actors, bodies, qvalues


# ====================================================================== 5. losses, target updates, optimisers
def make_losses(cfg: MASACConfig, actors: dict, qvalues: dict, env):
    """Per group: ``SACLoss`` on the group's keys (twin Q, its own learned α), TD(0), ``SoftUpdate``, 3 Adams."""
    from torchrl.objectives import SACLoss, SoftUpdate, ValueEstimators

    losses, updaters, optim = {}, {}, {}
    for g in GROUPS:
        loss = SACLoss(actors[g], qvalues[g], num_qvalue_nets=2, loss_function="l2", alpha_init=cfg.alpha_init,
                       fixed_alpha=False, action_spec=env.full_action_spec,
                       target_entropy="auto" if cfg.target_entropy is None else cfg.target_entropy)
        # per-agent keys; "auto" target entropy then is −dim(A_i) per agent (the group dim is a batch dim)
        loss.set_keys(action=(g, "action"), state_action_value=(g, "state_action_value"), reward=(g, "reward"),
                      done=(g, "done"), terminated=(g, "terminated"), priority=(g, "td_error"))
        loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.gamma)
        losses[g] = loss
        updaters[g] = SoftUpdate(loss, tau=cfg.tau)
        optim[f"{g}/actor"] = torch.optim.Adam(list(loss.actor_network_params.flatten_keys().values()), lr=cfg.lr)
        optim[f"{g}/critic"] = torch.optim.Adam(list(loss.qvalue_network_params.flatten_keys().values()), lr=cfg.lr)
        optim[f"{g}/alpha"] = torch.optim.Adam([loss.log_alpha], lr=cfg.lr)
    return losses, updaters, optim


def _keep_keys(algo: str) -> list:
    """What a transition stores: per group observation, action, next observation/reward/done (MASAC: S, next S)."""
    keys: list = ["state", ("next", "state")] if algo == "masac" else []
    for g in GROUPS:
        keys += [(g, "observation"), (g, "action"), ("next", g, "observation"), ("next", g, "reward"),
                 ("next", g, "done"), ("next", g, "terminated"), ("next", g, "truncated")]
    return keys


# ====================================================================== 6. checkpoints
def _meta(cfg: MASACConfig, dims: dict, n_segments: int) -> dict:
    return {"algo": cfg.algo, "share_fingers": cfg.share_fingers, "full_observation": cfg.full_observation,
            "n_segments": n_segments, "hidden": list(cfg.hidden), "layer_norm": cfg.layer_norm,
            "kt_scale": cfg.kt_scale, "groups": {g: d["agents"] for g, d in dims.items()},
            "obs_dim": {g: d["obs_dim"] for g, d in dims.items()},
            "act_dim": {g: d["act_dim"] for g, d in dims.items()}}


def load_actors(path: str | Path) -> tuple[dict[str, nn.Module], dict]:
    """Every group's actor body (obs [n, d] → (loc, scale)) of a MASAC/ISAC checkpoint, and the checkpoint."""
    data = load_checkpoint(path, kind=CHECKPOINT_KIND)
    m = data["meta"]
    slots = observation_slots(m["n_segments"], m["full_observation"])
    bodies = {}
    for g, agents in m["groups"].items():
        share = m["share_fingers"] and g == "finger"
        body = actor_net(m["obs_dim"][g], m["act_dim"][g], len(agents), share, tuple(m["hidden"]), m["layer_norm"],
                         _obs_scale(slots[agents[0]], m["n_segments"], m["kt_scale"]))
        load_state_checked(body, data["actors"][g], f"{g} actor", path)
        bodies[g] = body.eval()
    return bodies, data


# ====================================================================== 7. training
def train(cfg: MASACConfig, out_dir: str | Path, resume: bool | str = False, object_ids=None) -> dict:
    """Train (or resume) MASAC/ISAC into ``out_dir``; returns a summary dict (also written to ``summary.json``).

    ``resume=True`` continues from ``out_dir/checkpoint.pt`` (an error if it is missing), a path
    continues from that file; ``resume=False`` refuses a folder that already holds a checkpoint.
    """
    from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

    out, ckpt_path = start_run(cfg, out_dir, resume)

    # ---- build everything (a resume rebuilds the same objects, then overwrites their state)
    env, raw = make_env(cfg, cfg.seed, object_ids)
    n_seg = raw.n_seg
    dims = _dims(env)
    actors, bodies, qvalues = make_actor_critic(cfg, env, n_seg)
    losses, updaters, optim = make_losses(cfg, actors, qvalues, env)
    rb = make_buffer(cfg)
    meta = _meta(cfg, dims, n_seg)
    keep = _keep_keys(cfg.algo)
    step, episode, wall_before = 0, 0, 0.0

    if resume:
        src = ckpt_path if resume is True else Path(resume)
        data = load_for_resume(src, CHECKPOINT_KIND, meta, cfg)
        for g, loss in losses.items():
            load_state_checked(loss, data["losses"][g], f"{g} loss module (actor, critics, targets, log α)", src)
        step, episode, wall_before = restore_training_state(data, src, optim, rb, raw._rng, out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    logger = RunLogger(out)
    t0 = time.perf_counter()

    def wall() -> float:
        return wall_before + time.perf_counter() - t0

    def checkpoint(path: Path, with_buffer: bool) -> None:
        save_checkpoint(path, {
            **training_state(CHECKPOINT_KIND, meta, cfg, step, episode, wall(), optim, rb, with_buffer, raw._rng),
            "actors": {g: b.state_dict() for g, b in bodies.items()},
            "losses": {g: l.state_dict() for g, l in losses.items()}})

    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.total_steps, initial=step, desc=f"{cfg.algo} seed {cfg.seed}", unit="step",
                   smoothing=0.05)

    # ---- the loop: act → step → store → learn → (episode end: log, checkpoint, reset)
    stat_names = ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")
    next_ckpt = (step // cfg.checkpoint_every + 1) * cfg.checkpoint_every
    td = env.reset()
    ep_reward, ep_len, ep_stats = 0.0, 0, []
    while step < cfg.total_steps:
        if step < cfg.learning_starts:  # SB2: uniform random actions before learning starts
            for g, d in dims.items():
                td[g, "action"] = torch.rand(d["n"], d["act_dim"]) * 2.0 - 1.0
        else:
            with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
                for actor in actors.values():
                    td = actor(td)
        td = env.step(td)
        step += 1
        ep_len += 1
        ep_reward += float(td["next", "wrist", "reward"][0])  # the team reward (every agent gets the same)
        tr = td.select(*keep).clone()
        if cfg.reward_scale != 1.0:
            for g in GROUPS:
                tr["next", g, "reward"] = tr["next", g, "reward"] * cfg.reward_scale
        rb.add(tr)

        if step >= cfg.learning_starts and step % cfg.train_freq == 0 and len(rb) >= cfg.batch_size:
            for k in range(cfg.gradient_steps):
                batch = rb.sample()
                if cfg.algo == "masac":  # the joint next action a' ~ π(S') that every central critic's target needs
                    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
                        for actor in actors.values():
                            actor(batch["next"])
                out_td = {g: loss(batch) for g, loss in losses.items()}
                total = sum(o["loss_actor"] + o["loss_qvalue"] + o["loss_alpha"] for o in out_td.values())
                for o in optim.values():
                    o.zero_grad(set_to_none=True)
                total.backward()  # the groups' graphs and each loss's three terms are independent
                for o in optim.values():
                    o.step()
                if (step + k) % cfg.target_update_interval == 0:
                    for u in updaters.values():
                        u.step()
                ep_stats.append([float(out_td[g][s].detach()) for g in GROUPS for s in stat_names])
        if bar is not None:
            bar.update(1)
            if step % 10 == 0:
                bar.set_postfix(ep=episode, ep_reward=f"{ep_reward:.0f}", refresh=False)

        done = bool(td["next", "done"])
        td = step_mdp(td)
        if done:
            info = raw.driver.last_info
            m = np.mean(ep_stats, axis=0) if ep_stats else np.full(len(GROUPS) * len(stat_names), math.nan)
            per = {g: dict(zip(stat_names, m[i * len(stat_names):(i + 1) * len(stat_names)]))
                   for i, g in enumerate(GROUPS)}
            row = {"step": step, "episode": episode, "episode_reward": ep_reward, "episode_length": ep_len,
                   "success": info.get("success", "") if raw.driver.mode != "train" else "",
                   "max_lift_m": float(info.get("max_lift_m", math.nan)),
                   "lifted": int(float(info.get("max_lift_m", 0.0)) >= 0.03),
                   "object_id": info.get("object_id", -1),
                   # team totals (comparable with the SAC columns): losses summed over groups, the joint
                   # policy's entropy −log π(a|s) = the per-agent entropies summed over the five agents
                   "actor_loss": sum(p["loss_actor"] for p in per.values()),
                   "qvalue_loss": sum(p["loss_qvalue"] for p in per.values()),
                   "alpha_loss": sum(p["loss_alpha"] for p in per.values()),
                   "entropy": sum(dims[g]["n"] * p["entropy"] for g, p in per.items())}
            for g, p in per.items():
                row.update({f"actor_loss_{g}": p["loss_actor"], f"qvalue_loss_{g}": p["loss_qvalue"],
                            f"alpha_loss_{g}": p["loss_alpha"], f"alpha_{g}": p["alpha"],
                            f"entropy_{g}": p["entropy"]})
            row["wall_s"] = wall()
            logger.log(TRAIN_CSV, row, step)
            episode += 1
            if bar is not None:
                bar.set_postfix(ep=episode, last_ep_reward=f"{ep_reward:.0f}", lifted=row["lifted"])
            ep_reward, ep_len, ep_stats = 0.0, 0, []
            if step >= next_ckpt or step >= cfg.total_steps:
                checkpoint(ckpt_path, cfg.save_buffer)
                next_ckpt = (step // cfg.checkpoint_every + 1) * cfg.checkpoint_every
            td = env.reset()
    if bar is not None:
        bar.close()
    checkpoint(out / FINAL_NAME, with_buffer=False)
    logger.close()
    env.close()
    summary = {"algo": cfg.algo, "share_fingers": cfg.share_fingers, "seed": cfg.seed, "steps": step,
               "episodes": episode, "wall_s": round(wall(), 1),
               "steps_per_s": round(step / wall(), 2) if wall() > 0 else None,
               "final_checkpoint": str(out / FINAL_NAME), "config": cfg.to_dict()}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def config_from_args(args) -> MASACConfig:
    """A :class:`MASACConfig` from the ``multifinger train --algo masac|isac`` arguments."""
    from agents.sac import config_from_args as sac_config

    base = asdict(sac_config(args))
    base.update(algo=args.algo, share_fingers=bool(getattr(args, "share_fingers", True)),
                full_observation=bool(getattr(args, "full_observation", False)))
    return config_from_dict(MASACConfig, base)


def main_from_args(args) -> None:
    """Entry point of ``multifinger train --algo masac|isac``."""
    try:
        cfg = config_from_args(args)
    except ValueError as exc:  # a bad flag combination or setting: one line naming it
        raise SystemExit(f"multifinger train: {exc}") from None
    summary = train(cfg, args.out, resume=bool(args.resume))
    print(json.dumps({k: v for k, v in summary.items() if k != "config"}))


# ====================================================================== 8. the evaluator's policy
class MultiAgentPolicy(ActionPolicy):
    """The deterministic team of a MASAC/ISAC checkpoint on the flat S: each agent gets its own slice."""

    def __init__(self, checkpoint: str | Path, algo: str | None = None, deterministic: bool = True) -> None:
        torch.set_num_threads(1)
        self.checkpoint = str(checkpoint)
        self.nets, data = load_actors(checkpoint)
        self.meta = data["meta"]
        self.config = data.get("config", {})
        if algo is not None and self.meta["algo"] != algo:
            raise CheckpointError(f"checkpoint {checkpoint} holds a {self.meta['algo']!r} policy, not {algo!r}")
        self.name = self.meta["algo"]
        self.groups = self.meta["groups"]
        self.slots = observation_slots(self.meta["n_segments"], self.meta["full_observation"])
        self.deterministic = deterministic

    @torch.no_grad()
    def act(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """[wrist (2), finger_0..3] = tanh(μ_i(o_i)) per agent, or tanh-squashed samples drawn from ``rng``."""
        s = np.asarray(obs, np.float32)
        per_agent: dict[str, np.ndarray] = {}
        for g, agents in self.groups.items():
            loc, scale = self.nets[g](torch.as_tensor(np.stack([s[self.slots[a]] for a in agents])))
            if not self.deterministic:
                loc = loc + scale * torch.as_tensor(rng.standard_normal(loc.shape), dtype=loc.dtype)
            per_agent.update(zip(agents, torch.tanh(loc).numpy()))
        return np.concatenate([per_agent[a] for a in AGENTS]).astype(np.float32)


def load_policy(name: str, checkpoint: str | Path | None = None, **kwargs) -> MultiAgentPolicy:
    """What ``agents.learned`` calls for ``--policy masac|isac``: the policy of ``checkpoint``."""
    if name not in ALGOS:
        raise ValueError(f"unknown multi-agent policy {name!r}; expected one of {list(ALGOS)}")
    if checkpoint is None:
        raise ValueError(f"policy {name!r} needs checkpoint=PATH (multifinger evaluate --checkpoint PATH)")
    return MultiAgentPolicy(checkpoint, algo=name, **kwargs)
