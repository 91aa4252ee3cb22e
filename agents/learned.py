"""Learned policies for the evaluator: ``sac`` loads a checkpoint of :mod:`agents.sac`.

``make_policy("sac", checkpoint=PATH)`` (what ``multifinger evaluate --policy sac --checkpoint PATH``
does) builds an :class:`~agents.policy.ActionPolicy` whose action is the *deterministic* output of
the actor, ``tanh(mean)`` of the squashed Gaussian (SB2's ``deterministic=True``).  Importing this
module imports torch but not TorchRL.

Hook for the multi-agent SACs: the names in :data:`LAZY_POLICIES` are reserved and resolved on
first use by importing the named module and calling its ``load_policy(name, **kwargs)``, which
must return an :class:`~agents.policy.ActionPolicy`.  ``agents/masac.py`` only has to define
``load_policy``; until it exists, building ``masac``/``isac`` raises a clear error.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import torch

from agents.policy import ActionPolicy, Policy, register_policy

LAZY_POLICIES = {"masac": "agents.masac", "isac": "agents.masac"}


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
        half = self.meta.get("phi_half_range_rad")
        if half is not None:  # the run's agent-side φ parameterisation (residual on the best grasp's yaw)
            from agents.common import residual_phi

            a = residual_phi(a, np.asarray(obs, np.float32), half)
        return a


def checkpoint_task_overrides(checkpoint: str | Path) -> dict:
    """``EvalSpec.task_overrides`` that give evaluation episodes the run's own settings (action mode, time per step)."""
    from agents.common import load_checkpoint, task_overrides_from_config

    data = load_checkpoint(checkpoint)
    return task_overrides_from_config(data.get("config", {}))


def _sac_factory(checkpoint: str | Path | None = None, **kwargs) -> Policy:
    if checkpoint is None:
        raise ValueError("policy 'sac' needs checkpoint=PATH (multifinger evaluate --checkpoint PATH)")
    return SACPolicy(checkpoint, **kwargs)


def _lazy_factory(name: str, module: str):
    def factory(**kwargs) -> Policy:
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise
            raise NotImplementedError(f"policy {name!r} is reserved for {module} (multi-agent SAC), "
                                      f"which does not exist yet") from exc
        if not hasattr(mod, "load_policy"):
            raise NotImplementedError(f"{module} must define load_policy(name, **kwargs) to provide {name!r}")
        return mod.load_policy(name, **kwargs)

    return factory


register_policy("sac", _sac_factory)
for _name, _module in LAZY_POLICIES.items():
    register_policy(_name, _lazy_factory(_name, _module))
