"""The policy interface of the test protocol (the registry that builds policies by name: :mod:`agents.registry`).

A policy runs the *grasp phase* of an episode on a :class:`~multifinger.task.PickPlaceTask`; the
evaluator then runs the shared scripted place and judges success.  Two kinds exist:

* scripted policies override :meth:`Policy.grasp` directly (the baseline synergy);
* learned policies subclass :class:`ActionPolicy` and only implement :meth:`ActionPolicy.act`;
  its ``grasp`` applies the paper's freeze rule (Sec. V): actions are taken until the object is
  5 cm up or 50 steps have passed, and the last action then stays in force.
"""

from __future__ import annotations

import dataclasses
import numpy as np

from multifinger.task import PickPlaceTask


class Policy:
    """Base class: ``grasp(task)`` runs the grasp phase of the current episode."""

    name = "policy"

    def grasp(self, task: PickPlaceTask, rng: np.random.Generator) -> None:
        """Run the grasp phase; return once the action is frozen."""
        raise NotImplementedError

    def check(self, action_map) -> None:
        """Raise ``ValueError`` if this policy cannot act through ``action_map`` (called before an evaluation starts)."""


def check_settings(cls: type, settings: dict, what: str) -> dict:
    """``settings`` if every key is a field of dataclass ``cls``, else ``ValueError`` naming the unknown ones."""
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(settings) - set(names))
    if unknown:
        raise ValueError(f"unknown {what} setting(s) {unknown}; expected some of {names}")
    return settings


class ActionPolicy(Policy):
    """A policy that maps observations to normalised actions in [-1, 1]^6."""

    def act(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One action for observation ``obs``."""
        raise NotImplementedError

    def grasp(self, task: PickPlaceTask, rng: np.random.Generator) -> None:
        """Act until the freeze rule fires (object 5 cm up or the step budget spent)."""
        obs = task.observation()
        while not task.should_freeze():
            obs, *_ = task.step(self.act(obs, rng))


class RandomPolicy(ActionPolicy):
    """Uniform random actions (a floor for every comparison)."""

    name = "random"

    def grasp(self, task: PickPlaceTask, rng: np.random.Generator) -> None:
        """Act until the freeze rule fires, with actions of the task's action-map size."""
        self._dim = task.action_map.dim
        super().grasp(task, rng)

    def act(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """A uniform sample of the action box."""
        return rng.uniform(-1.0, 1.0, self._dim).astype(np.float32)


class ConstantPolicy(ActionPolicy):
    """The same normalised action every step (with the residual or episode action map, zeros replay the synergy)."""

    name = "constant"

    def __init__(self, action=(0.0,) * 6) -> None:
        a = np.asarray(action, dtype=np.float32)
        if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
            raise ValueError(f"constant policy needs a list of finite action values, got {action!r}")
        self.action = a

    def check(self, action_map) -> None:
        """The action must have the map's length."""
        if self.action.shape != (action_map.dim,):
            raise ValueError(f"constant policy action has {self.action.size} values; action_mode="
                             f"{action_map.mode!r} expects {action_map.dim} ({', '.join(action_map.names)})")

    def act(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The fixed action."""
        return self.action.copy()
