"""Learned policies for the evaluator: ``sac`` loads a checkpoint of :mod:`agents.sac`.

``make_policy("sac", checkpoint=PATH)`` (what ``multifinger evaluate --policy sac --checkpoint PATH``
does) builds an :class:`~agents.policy.ActionPolicy` whose action is the *deterministic* output of
the actor, ``tanh(mean)`` of the squashed Gaussian (SB2's ``deterministic=True``).  It reads the
``actor`` and ``meta`` entries that :func:`agents.trainer.train` writes into ``final.pt`` and
``checkpoint.pt``.  Importing this module imports torch but not TorchRL.

The multi-agent SACs: :func:`masac_policy` and :func:`isac_policy` call ``agents.masac.load_policy``.
The names are registered in :mod:`agents.registry`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from agents.policy import ActionPolicy, Policy


class SACPolicy(ActionPolicy):
    """The deterministic actor of a SAC checkpoint (action = tanh of the Gaussian mean)."""

    name = "sac"

    def __init__(self, checkpoint: str | Path, deterministic: bool = True) -> None:
        from agents.sac import load_actor

        torch.set_num_threads(1)
        self.checkpoint = str(checkpoint)
        self.net, data = load_actor(checkpoint)
        self.meta = data["meta"]
        self.config = data.get("config", {})
        self.deterministic = deterministic

    @torch.no_grad()
    def act(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """tanh(μ(obs)), or a tanh-squashed sample when ``deterministic=False`` (drawn from ``rng``)."""
        loc, scale = self.net(torch.as_tensor(np.asarray(obs, np.float32)))
        if self.deterministic:
            a = torch.tanh(loc).numpy().astype(np.float32)
        else:
            noise = torch.as_tensor(rng.standard_normal(loc.shape[-1]), dtype=loc.dtype)
            a = torch.tanh(loc + scale * noise).numpy().astype(np.float32)
        return a


def checkpoint_task_overrides(checkpoint: str | Path) -> dict:
    """``EvalSpec.task_overrides`` that give evaluation episodes the run's own settings (action mode, time per step)."""
    from agents.common import load_checkpoint, task_overrides_from_config

    data = load_checkpoint(checkpoint)
    return task_overrides_from_config(data.get("config", {}))


def sac_policy(checkpoint: str | Path | None = None, deterministic: bool = True) -> Policy:
    """``sac``: the actor of a SAC checkpoint (its mean action when ``deterministic``)."""
    if checkpoint is None:
        raise ValueError("policy 'sac' needs checkpoint=PATH (multifinger evaluate --checkpoint PATH)")
    return SACPolicy(checkpoint, deterministic=deterministic)


def masac_policy(checkpoint: str | Path | None = None, deterministic: bool = True) -> Policy:
    """``masac``: the team of a MASAC checkpoint (:func:`agents.masac.load_policy`)."""
    from agents.masac import load_policy

    return load_policy("masac", checkpoint, deterministic=deterministic)


def isac_policy(checkpoint: str | Path | None = None, deterministic: bool = True) -> Policy:
    """``isac``: the team of an ISAC checkpoint (:func:`agents.masac.load_policy`)."""
    from agents.masac import load_policy

    return load_policy("isac", checkpoint, deterministic=deterministic)
