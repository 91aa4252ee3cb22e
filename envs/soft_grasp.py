"""``multifinger/SoftGrasp-v0``: the paper's single-agent env (Gymnasium), a facade over the task.

Observation: S of Eq. 7 by default, a flat float32 vector of 103 slots named by
:class:`multifinger.task.ObservationLayout` (``env.unwrapped.observation_names``) — wrist (x, y, φ); the
top-5 grasps, each (x, y, φ, Q), best first, rows of zeros (Q = 0) where the planner found fewer;
κ (4 fingers × 10 segments, 1/m); τ (4 × 10, 1/m); κ and τ clipped to ±200.  ``TaskConfig(observation="full")``
appends the wrist height, each grasp's z and the episode phase (110 slots); ``"feedback"`` (per-episode actions
with re-grasps; privileged) adds how the previous attempt ended (119 slots).

Action: A of Eq. 8 by default, a Box in [-1, 1]^6 mapped linearly: h = 11 cm + (a0 + 1)/2 · 9 cm,
φ = (a1 + 1)/2 · π/2, f_i = −0.4 + (a_i + 1)/2 · 0.8 rad (bending reference per joint).  Values
outside [-1, 1] are clipped; NaN/inf or a wrong shape raise ``ValueError``.  ``TaskConfig.action_mode``
selects another map of :mod:`multifinger.actions` (``residual``: 6 values per step; ``episode``: 7 values,
one step per episode).

Episodes: 50 steps of 0.1 s (``truncated``) in ``mode="train"``; in ``mode="test"`` the paper's
freeze rule ends the agent's part (object 5 cm up or 50 steps), the scripted place runs and the
episode ``terminated`` with ``info["success"]``; ``mode="place"`` (ours, for training) runs the 50 plain
steps of train mode and then the scripted place, ``terminated`` with ``info["success"]``.  ``reset(seed=s)`` reproduces an episode bit for
bit; ``options={"object_id": i}`` picks the object.
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from envs.core import EpisodeDriver
from multifinger.task import TaskConfig


class SoftGraspEnv(gym.Env):
    """Single-agent soft-gripper pick-and-place (paper Sec. IV)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, split: str = "train", object_ids: Sequence[int] | None = None, mode: str = "train",
                 task_config: TaskConfig | None = None, render_mode: str | None = None, planner=None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; expected one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.driver = EpisodeDriver(split, object_ids, mode, task_config, planner)
        layout = self.driver.task.layout
        low, high = layout.bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.driver.task.action_map.dim,), dtype=np.float32)
        self.observation_names = layout.names()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode; ``options={"object_id": i}`` chooses the object."""
        super().reset(seed=seed)
        object_id = (options or {}).get("object_id")
        return self.driver.reset(self.np_random, object_id)

    def step(self, action):
        """Apply one action (the task's action map validates it: see the module doc for the map and the clipping rule)."""
        return self.driver.step(action)

    def render(self):
        """An RGB array of the scene (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        return self.driver.render()

    def close(self) -> None:
        """Release the PyBullet client."""
        self.driver.close()
