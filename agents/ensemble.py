"""The SAC and REDQ losses on a batched critic ensemble: ``loss: fused`` of a single-agent SAC run.

TorchRL's ``SACLoss`` and ``REDQLoss`` (``loss: torchrl``, the default) evaluate the critic ensemble through
``vmap`` over a TensorDict of stacked parameters, and build a distribution and several TensorDicts in every
step.  On the paper's small networks that bookkeeping costs more than the arithmetic
(docs/results/scene-speed.md).  Here the ensemble's weights are stacked tensors — one ``[n, out, in]`` matrix per
layer — and every critic is evaluated by one batched matrix product per layer; the squashed Gaussian is sampled
and scored directly.

The losses are those of TorchRL's modules, term for term, so that ``loss: fused`` changes a run's speed and not
its algorithm (``tests/test_ensemble.py`` feeds both the same parameters, batch and random stream and compares
the losses and gradients):

* **twin Q (``num_critics`` = 2), TorchRL's SACLoss v2**: ``y = r + γ (1 − terminated) min_i [Q̄_i(s', a') −
  α log π(a'|s')]``, ``a' ~ π(·|s')``; critics' loss ``Σ_i (Q_i(s, a) − y)²`` averaged over the batch; actor's
  ``α log π(ã|s) − min_i Q_i(s, ã)`` with the critics held fixed; α's ``−log α (log π(ã|s) + H̄)``.  The noise of
  a' is drawn before that of ã.
* **an ensemble (``num_critics`` > 2), TorchRL's REDQLoss**: a random pair of target critics (``randperm``,
  drawn first) gives the minimum in y; the critics' loss and the actor's are averaged over every critic and the
  batch; ã and a' are drawn together (``[2, batch]``); α's loss is ``−α (log π + H̄)`` averaged over both
  samples, with α clamped to [1e-8, 1e8].

α = exp(log α) enters the critics' and the actor's losses as a constant, as in TorchRL.

The multi-agent SACs (``agents/masac.py``) take the same twin-Q losses once per agent group, the agents a batch
dimension (:class:`FusedGroupSACLoss`): a group's twin critics — MASAC's central ones Q_i(S, joint a), ISAC's
local ones Q_i(o_i, a_i), one shared by the group's agents or one per agent — are the ``2k`` members of one
ensemble (:class:`GroupCritics`).  In MASAC, a joint next action is drawn from every group's policy first
(:func:`joint_next_action`), and group g's target replaces only g's own part of it by a fresh draw, as
``agents.masac`` does with TorchRL's ``SACLoss`` per group.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from agents.common import ObsScale, kt_scale_vector

_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
_LOG2 = math.log(2.0)


class EnsembleLinear(nn.Module):
    """The parameters of ``n`` independent ``nn.Linear(in, out)`` layers as one ``[n, out, in]`` weight
    (:meth:`CriticEnsemble.with_params` applies them)."""

    def __init__(self, n: int, in_features: int, out_features: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(n, out_features, in_features))
        self.bias = nn.Parameter(torch.empty(n, out_features))
        for i in range(n):  # each member initialised as nn.Linear initialises itself
            layer = nn.Linear(in_features, out_features)
            with torch.no_grad():
                self.weight[i].copy_(layer.weight)
                self.bias[i].copy_(layer.bias)


class EnsembleLayerNorm(nn.Module):
    """The gains and biases of ``n`` independent ``nn.LayerNorm(h)`` (:meth:`CriticEnsemble.with_params`
    applies them)."""

    def __init__(self, n: int, h: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.ones(n, h))
        self.bias = nn.Parameter(torch.zeros(n, h))
        self.h = h


class CriticEnsemble(nn.Module):
    """``n`` critics Q_i(s, a), each the :class:`agents.common.QNet` of the same sizes, evaluated together.

    The layers' indices in ``net`` are those of ``QNet.net``, and each parameter is the members' ones stacked on
    a first dimension, so ``state_dict()`` holds the same names and shapes as TorchRL's stacked critics
    (:func:`agents.sac.critics_of` reads either).
    """

    def __init__(self, n: int, obs_dim: int, act_dim: int, hidden: Sequence[int] = (64, 64), layer_norm: bool = True,
                 kt_scale: float = 1.0) -> None:
        super().__init__()
        self.n = n
        self.obs_scale = ObsScale(kt_scale_vector(obs_dim, kt_scale)) if kt_scale != 1.0 else None
        layers: list[nn.Module] = []
        d = obs_dim + act_dim
        for h in hidden:
            layers.append(EnsembleLinear(n, d, h))
            if layer_norm:
                layers.append(EnsembleLayerNorm(n, h))
            layers.append(nn.ReLU())
            d = h
        layers.append(EnsembleLinear(n, d, 1))
        self.net = nn.Sequential(*layers)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Every member's Q on the same batch: ``[B, ·] → [n, B]``."""
        return self.with_params(dict(self.named_parameters()), obs, action)

    def with_params(self, params: dict[str, torch.Tensor], obs: torch.Tensor, action: torch.Tensor,
                    idx: torch.Tensor | None = None) -> torch.Tensor:
        """The members ``idx`` (all if None) evaluated with the stacked tensors ``params`` (by this module's
        parameter names: the targets', or detached copies): ``[len(idx), B]``."""
        if idx is not None:
            params = {k: v[idx] for k, v in params.items()}
        if self.obs_scale is not None:
            obs = self.obs_scale(obs)
        return self.evaluate(params, torch.cat([obs, action], dim=-1))

    def evaluate(self, params: dict[str, torch.Tensor], x: torch.Tensor) -> torch.Tensor:
        """The members whose stacked tensors are ``params`` on the critic inputs ``x``: ``[B, D]``, the same for
        every member, or ``[M, B, D]``, one batch per member: ``[M, B]``."""
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(params["net.0.weight"].shape[0], *x.shape)
        for i, layer in enumerate(self.net):
            if isinstance(layer, EnsembleLinear):
                x = torch.baddbmm(params[f"net.{i}.bias"].unsqueeze(1), x, params[f"net.{i}.weight"].transpose(1, 2))
            elif isinstance(layer, EnsembleLayerNorm):
                x = torch.addcmul(params[f"net.{i}.bias"].unsqueeze(1), F.layer_norm(x, (layer.h,)),
                                  params[f"net.{i}.weight"].unsqueeze(1))
            else:
                x = layer(x)
        return x.squeeze(-1)


def standard_normal(loc: torch.Tensor) -> torch.Tensor:
    """Noise of ``loc``'s shape drawn in row-major order, as TorchRL's distributions draw it (``randn_like`` would
    follow the strides of a ``loc`` that a per-agent network returns transposed, and so pair other draws with the
    agents)."""
    return torch.randn(loc.shape, dtype=loc.dtype, device=loc.device)


def squashed_gaussian(loc: torch.Tensor, scale: torch.Tensor, eps: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The action ``tanh(loc + scale·eps)`` on [-1, 1] and its log density (summed over the action's dimensions):
    the Gaussian's log density of the pre-image minus log |d tanh/du| = 2 (log 2 − u − softplus(−2u))."""
    u = loc + scale * eps
    log_prob = (-(eps * eps) / 2 - scale.log() - _LOG_SQRT_2PI).sum(-1)
    log_prob = log_prob - (2.0 * (_LOG2 - u - F.softplus(-2.0 * u))).sum(-1)
    return torch.tanh(u), log_prob


class _FusedLoss(nn.Module):
    """What both fused losses hold: the actor, the online critics, their targets (buffers, saved with the loss's
    state) and log α."""

    def __init__(self, actor: nn.Module, critics: nn.Module, gamma: float, alpha_init: float,
                 target_entropy: float) -> None:
        super().__init__()
        self.actor = actor
        self.critics = critics
        for k, v in critics.named_parameters():  # the target critics: buffers, saved with the loss's state
            self.register_buffer(self._target_name(k), v.detach().clone())
        # name -> tensor, looked up once: loading a state copies into these same tensors
        self._online = dict(critics.named_parameters())
        self._target = {k: getattr(self, self._target_name(k)) for k in self._online}
        self.log_alpha = nn.Parameter(torch.tensor(math.log(alpha_init)))
        self.gamma = float(gamma)
        self.target_entropy = float(target_entropy)

    @staticmethod
    def _target_name(param: str) -> str:
        return "target_" + param.replace(".", "_")

    def target_params(self) -> dict[str, torch.Tensor]:
        """The target critics' stacked tensors by their online parameters' names."""
        return self._target

    def fixed_params(self) -> dict[str, torch.Tensor]:
        """The online critics' tensors, detached: the critics as the actor's loss sees them."""
        return {k: v.detach() for k, v in self._online.items()}

    @torch.no_grad()
    def soft_update(self, tau: float) -> None:
        """Target ← target + τ (online − target), every tensor in one call."""
        torch._foreach_lerp_(list(self._target.values()), [v.detach() for v in self._online.values()], tau)


class FusedSACLoss(_FusedLoss):
    """SAC's losses (twin Q) or REDQ's (more critics) on a :class:`CriticEnsemble`; see the module's docstring.

    ``actor`` maps observations to ``(loc, scale)`` (:func:`agents.common.actor_body`).  ``forward(batch)`` takes
    the trainer's TensorDict of transitions and returns a dict with TorchRL's keys (``loss_actor``,
    ``loss_qvalue``, ``loss_alpha``, ``alpha``, ``entropy``).
    """

    def __init__(self, actor: nn.Module, critics: CriticEnsemble, gamma: float, alpha_init: float,
                 target_entropy: float, alpha_range: tuple[float, float] = (1e-8, 1e8)) -> None:
        """``alpha_range``: REDQLoss's bounds of α (``min_alpha``, ``max_alpha``); SACLoss has none."""
        super().__init__(actor, critics, gamma, alpha_init, target_entropy)
        self.log_alpha_range = (math.log(alpha_range[0]), math.log(alpha_range[1]))

    def forward(self, batch) -> dict[str, torch.Tensor]:
        """The three losses and the statistics on one batch."""
        obs, action = batch["observation"], batch["action"]
        next_obs = batch["next", "observation"]
        reward = batch["next", "reward"].squeeze(-1)
        not_terminated = (~batch["next", "terminated"].squeeze(-1)).to(reward.dtype)
        redq = self.critics.n > 2  # REDQLoss's terms; SACLoss's (twin Q) otherwise
        log_alpha = self.log_alpha
        if redq:  # α clamped to its range in value, the gradient passing straight through
            with torch.no_grad():
                shift = log_alpha.clamp(*self.log_alpha_range) - log_alpha
            log_alpha = log_alpha + shift
        alpha = log_alpha.detach().exp()
        if redq:  # the random pair of target critics first, then both samples in one draw
            pair = torch.randperm(self.critics.n)[:2].sort()[0]
            stacked_loc, stacked_scale = self.actor(torch.stack([obs, next_obs]))
            draw = standard_normal(stacked_loc)
            loc, loc_next = stacked_loc.unbind(0)
            scale, scale_next = stacked_scale.unbind(0)
            eps, eps_next = draw.unbind(0)
        else:  # the target's sample first, then the actor's; both target critics
            pair = None
            loc_next, scale_next = self.actor(next_obs)
            eps_next = standard_normal(loc_next)
            loc, scale = self.actor(obs)
            eps = standard_normal(loc)
        with torch.no_grad():
            next_action, next_log_prob = squashed_gaussian(loc_next.detach(), scale_next.detach(), eps_next)
            next_q = self.critics.with_params(self.target_params(), next_obs, next_action, pair)
            target = reward + self.gamma * not_terminated * (next_q - alpha * next_log_prob).min(0)[0]
        q = self.critics(obs, action)
        new_action, log_prob = squashed_gaussian(loc, scale, eps)
        q_new = self.critics.with_params(self.fixed_params(), obs, new_action)
        if redq:
            loss_q = (q - target).pow(2).mean()
            loss_actor = (alpha * log_prob - q_new).mean()
            lp_alpha = torch.stack([log_prob.detach(), next_log_prob])
            coefficient = log_alpha.exp()  # REDQLoss's α loss: −α (log π + H̄)
        else:
            loss_q = (q - target).pow(2).sum(0).mean()
            loss_actor = (alpha * log_prob - q_new.min(0)[0]).mean()
            lp_alpha = log_prob.detach()
            coefficient = log_alpha  # SACLoss's: −log α (log π + H̄)
        loss_alpha = (-coefficient * (lp_alpha + self.target_entropy)).mean()
        return {"loss_actor": loss_actor, "loss_qvalue": loss_q, "loss_alpha": loss_alpha, "alpha": alpha,
                "entropy": -lp_alpha.mean()}


class GroupCritics(nn.Module):
    """The twin critics of one agent group of ``n`` agents, evaluated together as the ``2k`` members of a
    :class:`CriticEnsemble` (twin-major: member ``t·k + i``): k = 1 when the group's agents share one critic,
    else k = n, one per agent.  ``central``: MASAC's Q_i(S, joint a), the same input for every agent; otherwise
    ISAC's Q_i(o_i, a_i).  ``scale``: the modules applied to the observation part first (κ/τ unit factors)."""

    def __init__(self, n_agents: int, share: bool, central: bool, obs_dim: int, act_dim: int,
                 hidden: Sequence[int] = (64, 64), layer_norm: bool = True, scale: Sequence[nn.Module] = ()) -> None:
        super().__init__()
        self.n, self.k, self.central = n_agents, 1 if share else n_agents, central
        self.scale = nn.Sequential(*scale)
        self.ensemble = CriticEnsemble(2 * self.k, obs_dim, act_dim, hidden, layer_norm)

    def forward(self, params: dict[str, torch.Tensor], obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Both twins' Q of every agent, ``[2, B, n]``, with the ensemble's tensors ``params`` (online, detached
        or target).  Central: ``obs`` is S ``[B, ·]`` and ``action`` the joint action ``[B, ·]``; local: each
        agent's own, ``[B, n, ·]``."""
        params = {k.removeprefix("ensemble."): v for k, v in params.items()}  # by the ensemble's own names
        x = torch.cat([self.scale(obs), action], dim=-1)
        b = x.shape[0]
        if self.central:  # one input for every member: [2k, B] → [2, B, k], a shared critic's value given to all
            return self.ensemble.evaluate(params, x).view(2, self.k, b).transpose(1, 2).expand(2, b, self.n)
        if self.k == 1:  # one critic for every agent's own input
            return self.ensemble.evaluate(params, x.reshape(b * self.n, -1)).view(2, b, self.n)
        per_agent = x.transpose(0, 1).repeat(2, 1, 1)  # member t·n + i gets agent i's batch
        return self.ensemble.evaluate(params, per_agent).view(2, self.n, b).transpose(1, 2)


class GroupActor(nn.Module):
    """A group's policy body (``agents.masac.actor_net``: κ/τ factors, TorchRL's ``MultiAgentMLP``, the Gaussian
    head) evaluated on the same parameters by one matrix product per layer for all agents, without the ``vmap``
    over per-agent networks that ``MultiAgentMLP`` runs: the fused losses' actor.  Input ``[B, n, d]``."""

    def __init__(self, body: nn.Sequential) -> None:
        super().__init__()
        self.body = body
        *self.scale, mlp, self.head = list(body)
        self.shared = mlp.share_params
        leaves = mlp.params  # the per-layer tensors, [out, in] shared or [n, out, in] per agent
        self.layers = [(layer, leaves.get((str(i), "weight"), None), leaves.get((str(i), "bias"), None))
                       for i, layer in enumerate(mlp._empty_net)]

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(loc, scale)``, each ``[B, n, act_dim]``."""
        x = obs
        for module in self.scale:
            x = module(x)
        for layer, w, b in self.layers:
            if isinstance(layer, nn.Linear):
                x = F.linear(x, w, b) if self.shared else \
                    torch.baddbmm(b.unsqueeze(1), x.transpose(0, 1), w.transpose(1, 2)).transpose(0, 1)
            elif isinstance(layer, nn.LayerNorm):
                x = F.layer_norm(x, layer.normalized_shape, w, b) if self.shared else \
                    torch.addcmul(b, F.layer_norm(x, layer.normalized_shape), w)
            else:
                x = layer(x)
        return self.head(x)


def joint_next_action(actors: dict[str, nn.Module], batch) -> dict[str, torch.Tensor]:
    """A joint action a' ~ π(·|o') of every group at the batch's next observations (drawn group by group, in
    ``actors``' order), without gradients: what MASAC's central critics need besides each group's own draw."""
    out = {}
    with torch.no_grad():
        for g, actor in actors.items():
            loc, scale = actor(batch["next", g, "observation"])
            out[g] = squashed_gaussian(loc, scale, standard_normal(loc))[0]
    return out


class FusedGroupSACLoss(_FusedLoss):
    """TorchRL's ``SACLoss`` (twin Q, TD(0)) of one agent group of MASAC or ISAC, on :class:`GroupCritics`.

    ``groups``: every group's name, in the order of the joint action that central critics read.  ``forward(batch,
    next_actions)`` takes the trainer's TensorDict of the team's transitions and, for central critics, the joint
    next action of :func:`joint_next_action`; it returns TorchRL's keys, each term averaged over the batch and the
    group's agents.
    """

    def __init__(self, group: str, groups: Sequence[str], actor: nn.Module, critics: GroupCritics, gamma: float,
                 alpha_init: float, target_entropy: float) -> None:
        super().__init__(actor, critics, gamma, alpha_init, target_entropy)
        self.group, self.groups = group, list(groups)

    def _inputs(self, td, actions: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """The critics' (observation, action) in ``td`` (a batch or its ``next``) with the groups' ``actions``."""
        if self.critics.central:
            return td["state"], torch.cat([actions[h].flatten(-2) for h in self.groups], dim=-1)
        return td[self.group, "observation"], actions[self.group]

    def forward(self, batch, next_actions: dict[str, torch.Tensor] | None = None) -> dict[str, torch.Tensor]:
        """The group's three losses and statistics on one batch (``next_actions``: central critics only)."""
        g = self.group
        reward = batch["next", g, "reward"].squeeze(-1)  # [B, n]
        not_terminated = (~batch["next", g, "terminated"].squeeze(-1)).to(reward.dtype)
        alpha = self.log_alpha.detach().exp()
        loc_next, scale_next = self.actor(batch["next", g, "observation"])  # the target's sample first
        eps_next = standard_normal(loc_next)
        loc, scale = self.actor(batch[g, "observation"])
        eps = standard_normal(loc)
        replayed = {h: batch[h, "action"] for h in (self.groups if self.critics.central else [g])}
        with torch.no_grad():
            next_action, next_log_prob = squashed_gaussian(loc_next.detach(), scale_next.detach(), eps_next)
            joint = {**(next_actions or {}), g: next_action}
            next_q = self.critics(self.target_params(), *self._inputs(batch["next"], joint))
            target = reward + self.gamma * not_terminated * (next_q - alpha * next_log_prob).min(0)[0]
        q = self.critics(dict(self._online), *self._inputs(batch, replayed))
        new_action, log_prob = squashed_gaussian(loc, scale, eps)
        q_new = self.critics(self.fixed_params(), *self._inputs(batch, {**replayed, g: new_action}))
        lp = log_prob.detach()
        return {"loss_actor": (alpha * log_prob - q_new.min(0)[0]).mean(),
                "loss_qvalue": (q - target).pow(2).sum(0).mean(),
                "loss_alpha": (-self.log_alpha * (lp + self.target_entropy)).mean(), "alpha": alpha,
                "entropy": -lp.mean()}


class SoftUpdater:
    """The ``step()`` the trainer calls after a gradient step (TorchRL's ``SoftUpdate`` for the fused loss)."""

    def __init__(self, loss: _FusedLoss, tau: float) -> None:
        self.loss, self.tau = loss, float(tau)

    def step(self) -> None:
        """One soft update of the target critics."""
        self.loss.soft_update(self.tau)


def fused_sac_loss(cfg, actor: nn.Module, obs_dim: int, act_dim: int):
    """The fused counterpart of :func:`agents.common.sac_loss`: ``cfg.num_critics`` critics of ``cfg.hidden``,
    the actor ``actor`` (obs → (loc, scale)), α from ``cfg.alpha_init``, the target entropy ``cfg.target_entropy``
    (None: −dim A), and three Adams with TorchRL's layout.  Returns ``(loss, updater, optimisers)``."""
    critics = CriticEnsemble(cfg.num_critics, obs_dim, act_dim, cfg.hidden, cfg.layer_norm, cfg.kt_scale)
    target_entropy = -float(act_dim) if cfg.target_entropy is None else cfg.target_entropy
    loss = FusedSACLoss(actor, critics, cfg.gamma, cfg.alpha_init, target_entropy)
    return loss, SoftUpdater(loss, cfg.tau), _adams(loss, cfg.lr)


def _adams(loss: _FusedLoss, lr: float) -> dict[str, torch.optim.Optimizer]:
    """TorchRL's layout of a SAC loss's optimisers: one Adam each for the actor, the critics and log α."""
    return {"actor": torch.optim.Adam(list(loss.actor.parameters()), lr=lr),
            "critic": torch.optim.Adam(list(loss.critics.parameters()), lr=lr),
            "alpha": torch.optim.Adam([loss.log_alpha], lr=lr)}


def fused_group_loss(cfg, group: str, groups: Sequence[str], actor: nn.Module, critics: GroupCritics, act_dim: int):
    """The fused counterpart of :func:`agents.common.sac_loss` for one agent group, ``actor`` its policy body:
    ``(loss, updater, optimisers)``, the target entropy −dim(A_i) per agent unless ``cfg.target_entropy`` says
    otherwise."""
    target_entropy = -float(act_dim) if cfg.target_entropy is None else cfg.target_entropy
    loss = FusedGroupSACLoss(group, groups, GroupActor(actor), critics, cfg.gamma, cfg.alpha_init, target_entropy)
    return loss, SoftUpdater(loss, cfg.tau), _adams(loss, cfg.lr)
