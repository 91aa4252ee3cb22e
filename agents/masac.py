"""Multi-agent SAC on ``soft_grasp_v0`` (the wrist and each finger an agent), one readable file.

Read it top to bottom: configuration → observation slots → env → networks → losses/optimisers →
the algorithm (what a transition keeps, how the team acts, what it minimises) → entry points → the
evaluator's policy.  Collection, updates, logging, checkpoints and exact resume are
:func:`agents.trainer.train`'s, shared with single-agent SAC.  The env is the PettingZoo
``SoftGraspParallelEnv`` behind TorchRL's ``PettingZooWrapper`` with two groups, ``wrist`` (1 agent,
action 2-D) and ``finger`` (4 agents, action 1-D each), and ``return_state=True`` so that every
step also carries the whole observation vector (S of Eq. 7 by default) under ``"state"``.  Every agent
receives the team reward, or (``rewards="decomposed"``) each finger its own share of Eq. 9.  The episodes are
any of the task's (``task``: Eq. 8's per-step actions or the per-episode map, the ``paper`` or ``full``
observation), as for single-agent SAC.

Two algorithms, one SAC per group (TorchRL's ``SACLoss`` with the group's keys, or with ``loss: fused`` the same
losses on each group's critics batched into one ensemble, ``agents/ensemble.py``):

* **MASAC** — each group's twin critics see the *global state and the joint action*
  Q_g(S, a_wrist, a_f0..a_f3).  The critic target uses a joint next action drawn from every group's
  current policy; the actor loss of group g re-samples g's own action and keeps the other groups'
  replayed actions (MADDPG's convention).
* **ISAC** — independent learners: each agent's critics see only its own observation and action.

``share_fingers`` gives the four fingers one actor and one critic (TorchRL ``MultiAgentMLP`` with
``share_params=True``) or one each (``share_params=False``); the wrist is a group of one either way.
Shared fingers get no agent id: a finger is told apart only by its own κ, τ observations.

The ingredients of the single-agent recipes are the same config keys here: ``prior_data`` gives the recorded
per-episode transitions, split into each agent's observation, action and reward (:func:`team_prior`), half of
every batch (``prior_ratio``).  The critics stay twins: TorchRL's REDQ loss cannot feed MASAC's central critics
(it passes them only the actor's inputs and the group's own action) nor shape a group of one agent.

Entropy: one learned α per group (two in all), each from 0.1, with the target entropy −dim(A_i)
*per agent* (wrist −2, each finger −1: −6 summed over the team, SB2's "auto" for the 6-D action).
Every other setting is :class:`agents.common.TrainConfig`'s — the SB2 defaults the paper kept.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from agents import trainer
from agents.common import (LOSS_COLUMNS, CheckpointError, GaussianHead, ObsScale, TrainConfig,
                           config_from_args as _config_from_args, kt_scale_vector, load_checkpoint, load_loss_state,
                           load_state_checked, sac_loss, tanh_normal_actor)
from agents.policy import ActionPolicy
from agents.trainer import CHECKPOINT_NAME, FINAL_NAME, Algorithm, run_finished
from agents.prior import prior_transitions
from envs.soft_grasp_v0 import (AGENTS, FINGERS, REWARDS, WRIST, SoftGraspParallelEnv, agent_indices,
                                decomposed_finger_rewards)
from multifinger.task import ObservationLayout

__all__ = ["MASACConfig", "MultiAgentSAC", "ALGOS", "GROUPS", "observation_slots", "make_env", "train",
           "load_policy", "MultiAgentPolicy", "config_from_args", "main_from_args", "run_finished", "CHECKPOINT_NAME",
           "FINAL_NAME"]

CHECKPOINT_KIND = "masac"  # both algorithms; meta["algo"] says which
ALGOS = ("masac", "isac")
GROUPS: dict[str, list[str]] = {"wrist": [WRIST], "finger": list(FINGERS)}  # TorchRL group → PettingZoo agents


# ====================================================================== 1. configuration
@dataclass
class MASACConfig(TrainConfig):
    """TrainConfig (the paper's and SB2's settings) plus the multi-agent choices."""

    algos = ALGOS
    algo: str = "masac"  # ours: "masac" (critics on S + joint action) or "isac" (own observation + own action)
    share_fingers: bool = True  # ours: one actor/critic for the four fingers (True) or one per finger
    full_observation: bool = False  # ours: every agent observes the whole S (soft_grasp_v0 option)
    rewards: str = "team"  # ours: "team" = every agent gets Eq. 9 (the paper's reward, summed over fingers);
    #                        "decomposed" = each finger its own distance term plus the shared lift and success terms

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.rewards not in REWARDS:
            raise ValueError(f"rewards must be one of {list(REWARDS)}, got {self.rewards!r}")
        if self.num_critics != 2:  # TorchRL's REDQLoss feeds its critics the actor's inputs and the group's own
            #                          action only, and mis-shapes a group of one agent (the wrist)
            raise ValueError(f"num_critics={self.num_critics}: the multi-agent SACs use twin critics (num_critics=2); "
                             "REDQ's ensemble is available to single-agent SAC only")
        if self.compile:  # measured: the groups' nested tensordicts make torch.compile recompile the losses per call
            raise ValueError("compile=true: torch.compile recompiles the multi-agent losses at every call (their "
                             "agent groups), which is slower than eager; compile is available to single-agent SAC")
        if self.rewards == "decomposed" and self.task.reward.w1 == 0:
            raise ValueError("rewards='decomposed' splits Eq. 9's distance term among the fingers, but task.reward.w1 "
                             "is 0: there is nothing to split (use rewards='team')")


# ====================================================================== 2. observation slots
def observation_slots(layout: ObservationLayout, full_observation: bool = False) -> dict[str, np.ndarray]:
    """Index into the observation vector of each agent's observation (:func:`envs.soft_grasp_v0.agent_indices`)
    without a scene."""
    return agent_indices(layout, full_observation)


def _layout(meta: dict) -> ObservationLayout:
    """The observation layout a checkpoint's networks read (S of Eq. 7 for checkpoints that name none)."""
    return ObservationLayout(meta["n_segments"], meta.get("observation", "paper"), meta.get("observe_phase", False))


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
    """The training env: SoftGraspParallelEnv (``cfg.train_mode``) → empty infos → ``PettingZooWrapper`` →
    ``InitTracker``."""
    from torchrl.envs import InitTracker, TransformedEnv
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    task = cfg.task_config()
    raw = SoftGraspParallelEnv(split=cfg.split, object_ids=object_ids, mode=cfg.train_mode, task_config=task,
                               full_observation=cfg.full_observation, rewards=cfg.rewards)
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


def _obs_scale(slots: np.ndarray, layout: ObservationLayout, kt_scale: float) -> list[nn.Module]:
    """[ObsScale] multiplying the κ/τ slots among ``slots`` (indices into the observation vector) by ``kt_scale``;
    [] when it is 1."""
    if kt_scale == 1.0:
        return []
    full = np.asarray(kt_scale_vector(layout.dim, kt_scale, layout.n_segments))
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
        self.share = share
        self.scale = nn.Sequential(*(scale or []))
        # every agent's input is the same (S, joint a): a shared net is evaluated once and its value given to all
        # (the same parameters as a shared n-agent MultiAgentMLP, a quarter of the work for four fingers)
        self.net = multi_agent_mlp(state_dim + joint_act_dim, 1, 1 if share else n_agents, share, hidden, layer_norm)

    def forward(self, state: torch.Tensor, *group_actions: torch.Tensor) -> torch.Tensor:
        """Q of the global state and every group's actions (flattened), the same input for each agent."""
        x = torch.cat([self.scale(state)] + [a.flatten(-2) for a in group_actions], dim=-1).unsqueeze(-2)
        if self.share:
            return self.net(x).expand(*x.shape[:-2], self.n_agents, 1)
        return self.net(x.expand(*x.shape[:-2], self.n_agents, x.shape[-1]))


def _dims(env) -> dict[str, dict]:
    """Per group: agents, observation and action sizes (from the wrapped env's specs)."""
    obs, act = env.full_observation_spec, env.full_action_spec
    return {g: {"agents": list(agents), "n": len(agents), "obs_dim": obs[g, "observation"].shape[-1],
                "act_dim": act[g, "action"].shape[-1]} for g, agents in GROUPS.items()}


def make_actor_critic(cfg: MASACConfig, env, layout: ObservationLayout):
    """Per group: a TanhNormal ``ProbabilisticActor``, its body, and its critics: one Q ``TensorDictModule`` that
    SACLoss twins (``loss: torchrl``), or both twins as one :class:`agents.ensemble.GroupCritics` (``loss: fused``)."""
    from tensordict.nn import TensorDictModule

    from agents.ensemble import GroupCritics

    dims = _dims(env)
    slots = observation_slots(layout, cfg.full_observation)
    state_dim = env.full_observation_spec["state"].shape[-1]
    joint_act = sum(d["n"] * d["act_dim"] for d in dims.values())
    actors, bodies, qvalues = {}, {}, {}
    for g, d in dims.items():
        share = cfg.share_fingers and g == "finger"
        body = actor_net(d["obs_dim"], d["act_dim"], d["n"], share, cfg.hidden, cfg.layer_norm,
                         _obs_scale(slots[d["agents"][0]], layout, cfg.kt_scale))
        actors[g] = tanh_normal_actor(body, (g, "observation"), (g, "action"), env.full_action_spec[g, "action"],
                                      loc_key=(g, "loc"), scale_key=(g, "scale"))
        bodies[g] = body
        central = cfg.algo == "masac"
        obs_dim, act_dim = (state_dim, joint_act) if central else (d["obs_dim"], d["act_dim"])
        scale = _obs_scale(np.arange(state_dim) if central else slots[d["agents"][0]], layout, cfg.kt_scale)
        if cfg.loss == "fused":
            qvalues[g] = GroupCritics(d["n"], share, central, obs_dim, act_dim, cfg.hidden, cfg.layer_norm, scale)
            continue
        if central:
            q = CentralQ(state_dim, joint_act, d["n"], share, cfg.hidden, cfg.layer_norm, scale)
            in_keys = ["state"] + [(h, "action") for h in dims]
        else:
            q = LocalQ(d["obs_dim"], d["act_dim"], d["n"], share, cfg.hidden, cfg.layer_norm, scale)
            in_keys = [(g, "observation"), (g, "action")]
        qvalues[g] = TensorDictModule(q, in_keys=in_keys, out_keys=[(g, "state_action_value")])
    return actors, bodies, qvalues


# ====================================================================== 5. losses, target updates, optimisers
def make_losses(cfg: MASACConfig, actors: dict, bodies: dict, qvalues: dict, env):
    """Per group: ``SACLoss`` on the group's keys (twin Q, its own learned α), TD(0), ``SoftUpdate``, 3 Adams — or,
    with ``loss: fused``, the same on the group's :class:`agents.ensemble.GroupCritics`."""
    losses, updaters, optim = {}, {}, {}
    if cfg.loss == "fused":
        from agents.ensemble import fused_group_loss

        for g in GROUPS:
            act_dim = env.full_action_spec[g, "action"].shape[-1]
            losses[g], updaters[g], group_optim = fused_group_loss(cfg, g, list(GROUPS), bodies[g], qvalues[g],
                                                                   act_dim)
            optim.update({f"{g}/{k}": o for k, o in group_optim.items()})
        return losses, updaters, optim
    for g in GROUPS:
        # per-agent keys; "auto" target entropy then is −dim(A_i) per agent (the group dim is a batch dim)
        losses[g], updaters[g], group_optim = sac_loss(
            cfg, actors[g], qvalues[g], env.full_action_spec, action=(g, "action"),
            state_action_value=(g, "state_action_value"), reward=(g, "reward"), done=(g, "done"),
            terminated=(g, "terminated"), priority=(g, "td_error"))
        optim.update({f"{g}/{k}": o for k, o in group_optim.items()})
    return losses, updaters, optim


def _keep_keys(algo: str) -> list:
    """What a transition stores: per group observation, action, next observation/reward/done (MASAC: S, next S)."""
    keys: list = ["state", ("next", "state")] if algo == "masac" else []
    for g in GROUPS:
        keys += [(g, "observation"), (g, "action"), ("next", g, "observation"), ("next", g, "reward"),
                 ("next", g, "done"), ("next", g, "terminated"), ("next", g, "truncated")]
    return keys


def team_prior(td, slots: dict[str, np.ndarray], algo: str, rewards: str):
    """Single-agent prior transitions (:func:`agents.prior.prior_transitions`) as the team's: each agent's slice of
    the observation, the joint action split into the wrist's values and one command per finger, each agent's
    reward (``rewards``: the team's, or :func:`envs.soft_grasp_v0.decomposed_finger_rewards`) and done flags —
    the entries of :func:`_keep_keys`."""
    from tensordict import TensorDict

    n = td.batch_size[0]
    s, s_next, a, r = td["observation"], td["next", "observation"], td["action"], td["next", "reward"]
    wrist_dim = a.shape[-1] - len(FINGERS)
    actions = {"wrist": a[:, None, :wrist_dim], "finger": a[:, wrist_dim:, None]}
    if rewards == "decomposed":
        finger_r = torch.tensor([decomposed_finger_rewards(float(ri), ti.tolist())
                                 for ri, ti in zip(r[:, 0], td["next", "tip_proximity"])], dtype=torch.float32)
    else:
        finger_r = r.expand(n, len(FINGERS))
    group_rewards = {"wrist": r, "finger": finger_r}
    now, nxt = {}, {}
    for g, agents in GROUPS.items():
        k = len(agents)
        now[g] = {"observation": torch.stack([s[:, slots[x]] for x in agents], 1), "action": actions[g].clone()}
        nxt[g] = {"observation": torch.stack([s_next[:, slots[x]] for x in agents], 1),
                  "reward": group_rewards[g].reshape(n, k, 1).clone(),
                  **{f: td["next", f][:, None, :].expand(n, k, 1).clone() for f in ("done", "terminated", "truncated")}}
    if algo == "masac":
        now["state"], nxt["state"] = s.clone(), s_next.clone()
    return TensorDict({**now, "next": nxt}, batch_size=[n])


def group_losses(cfg: MASACConfig, losses: dict, actors: dict, batch) -> dict[str, dict]:
    """Every group's loss outputs on ``batch``.  MASAC first draws the joint next action a' ~ π(S') that every
    central critic's target needs (each group's target then re-draws its own part)."""
    central = cfg.algo == "masac"
    if cfg.loss == "fused":
        from agents.ensemble import joint_next_action

        joint = joint_next_action({g: loss.actor for g, loss in losses.items()}, batch) if central else None
        return {g: loss(batch, joint) for g, loss in losses.items()}
    if central:
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            for actor in actors.values():
                actor(batch["next"])
    return {g: loss(batch) for g, loss in losses.items()}


# ====================================================================== 6. the algorithm
class MultiAgentSAC(Algorithm):
    """MASAC or ISAC (``cfg.algo``): one SAC per group, the team reward (or ``cfg.rewards``' decomposition) for every
    agent."""

    kind = CHECKPOINT_KIND
    # team totals (comparable with the SAC columns): losses summed over groups, the joint policy's entropy
    # −log π(a|s) = the per-agent entropies summed over the five agents; then each group's own statistics
    log_fields = ("actor_loss", "qvalue_loss", "alpha_loss", "entropy") + tuple(
        f"{col}_{g}" for g in GROUPS for col in LOSS_COLUMNS.values())

    def __init__(self, cfg: MASACConfig, object_ids=None) -> None:
        self.cfg = cfg
        self.name = cfg.algo
        self.build_env = functools.partial(make_env, cfg, object_ids=object_ids)
        self.env, self.raw_env = self.build_env(cfg.seed)
        layout = self.raw_env.driver.task.layout
        self.dims = _dims(self.env)
        self.actors, self.bodies, qvalues = make_actor_critic(cfg, self.env, layout)
        self.losses, updaters, self.optimisers = make_losses(cfg, self.actors, self.bodies, qvalues, self.env)
        self.target_updaters = list(updaters.values())
        self.transition_keys = _keep_keys(cfg.algo)
        self.reward_keys = [("next", g, "reward") for g in GROUPS]
        self.prior_ratio = cfg.prior_ratio
        self.prior = None if cfg.prior_data is None else team_prior(
            prior_transitions(cfg.prior_data, cfg.task_config()), observation_slots(layout, cfg.full_observation),
            cfg.algo, cfg.rewards)
        self.meta = {"algo": cfg.algo, "share_fingers": cfg.share_fingers, "full_observation": cfg.full_observation,
                     "n_segments": layout.n_segments, "observation": layout.kind, "observe_phase": layout.phase,
                     "hidden": list(cfg.hidden), "layer_norm": cfg.layer_norm,
                     "kt_scale": cfg.kt_scale, "groups": {g: d["agents"] for g, d in self.dims.items()},
                     "obs_dim": {g: d["obs_dim"] for g, d in self.dims.items()},
                     "act_dim": {g: d["act_dim"] for g, d in self.dims.items()}}

    @staticmethod
    def rng_of(raw_env) -> np.random.Generator:
        """The PettingZoo env's generator (seeded by ``reset(seed=...)``)."""
        return raw_env._rng

    def act(self, td):
        """Every group's policy sample."""
        for actor in self.actors.values():
            td = actor(td)
        return td

    def loss(self, batch, step: int):
        """Both groups' three losses, summed (their graphs are independent)."""
        out = group_losses(self.cfg, self.losses, self.actors, batch)
        total = sum(o["loss_actor"] + o["loss_qvalue"] + o["loss_alpha"] for o in out.values())
        per = {f"{col}_{g}": float(out[g][k].detach()) for g in GROUPS for k, col in LOSS_COLUMNS.items()}
        team = {col: sum(per[f"{col}_{g}"] for g in GROUPS) for col in ("actor_loss", "qvalue_loss", "alpha_loss")}
        team["entropy"] = sum(self.dims[g]["n"] * per[f"entropy_{g}"] for g in GROUPS)
        return total, {**team, **per}

    def state_dict(self) -> dict:
        """``actors``: each group's policy body (the evaluator's); ``losses``: actors, critics, targets, log α."""
        return {"actors": {g: b.state_dict() for g, b in self.bodies.items()},
                "losses": {g: l.state_dict() for g, l in self.losses.items()}}

    def load_state_dict(self, data: dict, path: Path) -> None:
        """Load every group's loss module (the acting actors share their parameters)."""
        for g, loss in self.losses.items():
            load_loss_state(loss, data["losses"][g], f"{g} loss module (actor, critics, targets, log α)", path)


# ====================================================================== 7. entry points
ALGORITHM = MultiAgentSAC  # what this module trains (MASAC and ISAC), by the names agents.train_cli.ALGOS maps here


def train(cfg: MASACConfig, out_dir: str | Path, resume: bool | str = False, object_ids=None) -> dict:
    """Train (or resume) MASAC/ISAC into ``out_dir`` with :func:`agents.trainer.train`; returns its summary."""
    return trainer.train(cfg, ALGORITHM, out_dir, resume, object_ids=object_ids)


def load_actors(path: str | Path) -> tuple[dict[str, nn.Module], dict]:
    """Every group's actor body (obs [n, d] → (loc, scale)) of a MASAC/ISAC checkpoint, and the checkpoint."""
    data = load_checkpoint(path, kind=CHECKPOINT_KIND)
    m = data["meta"]
    layout = _layout(m)
    slots = observation_slots(layout, m["full_observation"])
    bodies = {}
    for g, agents in m["groups"].items():
        share = m["share_fingers"] and g == "finger"
        body = actor_net(m["obs_dim"][g], m["act_dim"][g], len(agents), share, tuple(m["hidden"]), m["layer_norm"],
                         _obs_scale(slots[agents[0]], layout, m["kt_scale"]))
        load_state_checked(body, data["actors"][g], f"{g} actor", path)
        bodies[g] = body.eval()
    return bodies, data


def config_from_args(args) -> MASACConfig:
    """A :class:`MASACConfig` from the ``multifinger train --algo masac|isac`` arguments (a setting of single-agent
    SAC only is refused)."""
    return _config_from_args(MASACConfig, args, args.algo)


def main_from_args(args) -> None:
    """Entry point of ``multifinger train --algo masac|isac``."""
    trainer.main(args, config_from_args, train)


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
        self.slots = observation_slots(_layout(self.meta), self.meta["full_observation"])
        self.deterministic = deterministic

    @torch.no_grad()
    def act(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """[wrist (2, or 3 with the per-episode map), finger_0..3] = tanh(μ_i(o_i)) per agent, or tanh-squashed samples drawn from ``rng``."""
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
