"""Policies by name: what ``multifinger evaluate --policy NAME`` and the evaluator build.

Built-in names map to ``"module:callable"`` targets that are imported on first use, so that
``multifinger --help`` and the scripted policies never import torch; no policy module imports this one.
:func:`register_policy` adds a policy of your own (``make_policy(name, **kwargs)`` then calls your factory).
"""

from __future__ import annotations

import importlib
import inspect
from typing import Callable

from agents.policy import Policy

# name -> "module:callable" (called with the policy's keyword arguments)
BUILTIN: dict[str, str] = {
    "baseline": "agents.baseline:BaselineSynergy",
    "random": "agents.policy:RandomPolicy",
    "constant": "agents.policy:ConstantPolicy",
    "grasp_variant": "agents.variants:GraspVariantPolicy",
    "sac": "agents.learned:sac_policy",
    "pretrained": "agents.learned:pretrained_policy",
    "masac": "agents.learned:masac_policy",
    "isac": "agents.learned:isac_policy",
}
_REGISTERED: dict[str, Callable[..., Policy]] = {}


def register_policy(name: str, factory: Callable[..., Policy]) -> None:
    """Make ``factory(**kwargs)`` available to the evaluator as ``name``."""
    if name in BUILTIN:
        raise ValueError(f"policy name {name!r} is built in; choose another name")
    _REGISTERED[name] = factory


def policy_names() -> list[str]:
    """Names the evaluator accepts."""
    return sorted({*BUILTIN, *_REGISTERED})


def policy_factory(name: str) -> Callable[..., Policy]:
    """The callable behind ``name``; unknown names raise with the list of valid ones."""
    if name in _REGISTERED:
        return _REGISTERED[name]
    if name not in BUILTIN:
        raise ValueError(f"unknown policy {name!r}; expected one of {policy_names()}")
    module, attr = BUILTIN[name].split(":")
    return getattr(importlib.import_module(module), attr)


def check_policy_args(name: str, kwargs: dict) -> None:
    """Raise ``ValueError`` for an unknown policy or a keyword its factory does not take, naming the keywords it
    accepts (a factory taking ``**kwargs`` checks its own); builds nothing, reads no checkpoint."""
    params = inspect.signature(policy_factory(name)).parameters.values()
    if not any(p.kind is p.VAR_KEYWORD for p in params):
        accepted = [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        unknown = sorted(set(kwargs) - set(accepted))
        if unknown:
            raise ValueError(f"policy {name!r} takes no keyword {unknown[0]!r} (from --policy-arg or --checkpoint)"
                             + (f"; it accepts {', '.join(accepted)}" if accepted else "; it accepts none"))


def make_policy(name: str, **kwargs) -> Policy:
    """Build the policy ``name`` with ``kwargs`` (checked by :func:`check_policy_args`)."""
    check_policy_args(name, kwargs)
    return policy_factory(name)(**kwargs)
