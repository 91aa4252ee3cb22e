"""Learned policies for the evaluator: ``sac`` loads a checkpoint of :mod:`agents.sac`.

``make_policy("sac", checkpoint=PATH)`` (what ``multifinger evaluate --policy sac --checkpoint PATH``
does) builds an :class:`~agents.policy.ActionPolicy` whose action is the *deterministic* output of
the actor, ``tanh(mean)`` of the squashed Gaussian (SB2's ``deterministic=True``).  It reads the
``actor`` and ``meta`` entries that :func:`agents.trainer.train` writes into ``final.pt`` and
``checkpoint.pt``.  Importing this module imports torch but not TorchRL.

``pretrained`` is the same policy on the actor that ships inside the package (:data:`PRETRAINED_ACTOR`).

The multi-agent SACs: :func:`masac_policy` and :func:`isac_policy` call ``agents.masac.load_policy``.
The names are registered in :mod:`agents.registry`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from agents.policy import ActionPolicy, Policy


class SACPolicy(ActionPolicy):
    """The actor of a SAC checkpoint: tanh of the Gaussian mean, a sample, or the critics' choice among candidates.

    ``candidates = N > 0``: each action is the one with the highest critic-ensemble mean Q(s, a) among the
    actor's mean action, ``N`` samples of the policy (drawn from the episode's ``rng``) and, in the per-episode
    action mode, the grasp grid's variants (:data:`agents.variants.DEFAULT_GRID`, the actions the prior data
    holds) — a policy-improvement step over actions the critics were trained on, as in QT-Opt's or EMaQ's
    argmax over sampled actions.  It needs the critics: a training checkpoint, not an actor-only file.
    """

    name = "sac"

    def __init__(self, checkpoint: str | Path, deterministic: bool = True, candidates: int = 0) -> None:
        from agents.sac import critics_of, load_actor

        torch.set_num_threads(1)
        if isinstance(candidates, bool) or not isinstance(candidates, int) or candidates < 0:
            raise ValueError(f"candidates must be an integer >= 0 (0 = the actor's action), got {candidates!r}")
        if candidates and not deterministic:
            raise ValueError("candidates > 0 chooses among the actor's mean and samples; it takes deterministic=True")
        self.checkpoint = str(checkpoint)
        self.net, data = load_actor(checkpoint)
        self.critics = critics_of(data, checkpoint) if candidates else None
        self.meta = data["meta"]
        self.config = data.get("config", {})
        self.deterministic = deterministic
        self.candidates = candidates
        self._grid: list[np.ndarray] = []

    def grasp(self, task, rng: np.random.Generator) -> None:
        """As :meth:`ActionPolicy.grasp`; with candidates in the per-episode mode, the grid's actions join them."""
        from agents.variants import DEFAULT_GRID
        from multifinger.actions import EpisodeMap

        episode = self.candidates and isinstance(task.action_map, EpisodeMap)
        self._grid = [v.action(task) for v in DEFAULT_GRID] if episode else []
        super().grasp(task, rng)

    @torch.no_grad()
    def act(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """tanh(μ(obs)); a tanh-squashed sample when not ``deterministic``; the critics' best candidate when
        ``candidates > 0`` (all random draws from ``rng``)."""
        loc, scale = self.net(torch.as_tensor(np.asarray(obs, np.float32)))
        if not self.deterministic:
            noise = torch.as_tensor(rng.standard_normal(loc.shape[-1]), dtype=loc.dtype)
            return torch.tanh(loc + scale * noise).numpy().astype(np.float32)
        mean = torch.tanh(loc)
        if not self.candidates:
            return mean.numpy().astype(np.float32)
        noise = torch.as_tensor(rng.standard_normal((self.candidates, loc.shape[-1])), dtype=loc.dtype)
        cands = torch.cat([mean[None], torch.tanh(loc + scale * noise),
                           torch.as_tensor(np.asarray(self._grid, np.float32)).reshape(-1, loc.shape[-1])])
        o = torch.as_tensor(np.asarray(obs, np.float32)).expand(len(cands), -1)
        q = torch.stack([c(o, cands)[:, 0] for c in self.critics]).mean(0)
        return cands[int(torch.argmax(q))].numpy().astype(np.float32)


def checkpoint_task_overrides(checkpoint: str | Path) -> dict:
    """``EvalSpec.task_overrides`` that give evaluation episodes the run's own settings (action mode, time per step)."""
    from agents.common import load_checkpoint, task_overrides_from_config

    data = load_checkpoint(checkpoint)
    return task_overrides_from_config(data.get("config", {}))


def sac_policy(checkpoint: str | Path | None = None, deterministic: bool = True, candidates: int = 0) -> Policy:
    """``sac``: the actor of a SAC checkpoint (its mean action when ``deterministic``; the critics' choice among
    candidates when ``candidates > 0``, :class:`SACPolicy`)."""
    if checkpoint is None:
        raise ValueError("policy 'sac' needs checkpoint=PATH (multifinger evaluate --checkpoint PATH)")
    return SACPolicy(checkpoint, deterministic=deterministic, candidates=candidates)


PRETRAINED_ACTOR = Path(__file__).resolve().parent / "pretrained" / "episode-rlpd-centred-eq9-retry-js3-seed0.pt"  # model card beside it


def pretrained_policy(deterministic: bool = True) -> Policy:
    """``pretrained``: the actor shipped in the package (``agents/pretrained/``; recipe
    configs/episode-rlpd-centred-eq9-retry-js3.yaml, seed 0; its model card says what it was trained on, in which
    scene, and what it scored)."""
    return SACPolicy(PRETRAINED_ACTOR, deterministic=deterministic)


def policy_checkpoint(name: str, kwargs: dict) -> str | None:
    """The checkpoint whose training run sets the episode settings of policy ``name`` with ``kwargs``, if any."""
    if name == "pretrained":
        return str(PRETRAINED_ACTOR)
    return kwargs.get("checkpoint")


def masac_policy(checkpoint: str | Path | None = None, deterministic: bool = True) -> Policy:
    """``masac``: the team of a MASAC checkpoint (:func:`agents.masac.load_policy`)."""
    from agents.masac import load_policy

    return load_policy("masac", checkpoint, deterministic=deterministic)


def isac_policy(checkpoint: str | Path | None = None, deterministic: bool = True) -> Policy:
    """``isac``: the team of an ISAC checkpoint (:func:`agents.masac.load_policy`)."""
    from agents.masac import load_policy

    return load_policy("isac", checkpoint, deterministic=deterministic)
