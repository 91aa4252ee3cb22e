"""What both env facades share: object choice, seeding, train/test modes, rendering.

The physics lives in :class:`multifinger.scene.GraspScene` and the episode logic in
:class:`multifinger.task.PickPlaceTask`; this module only decides *which* episode runs and how it
ends, so the Gymnasium and PettingZoo envs cannot drift apart.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

import warnings

from multifinger.objects import get_entry, load_split
from multifinger.scene import PhysicsDivergenceError
from multifinger.task import PHYSICS_ERROR, PickPlaceTask, TaskConfig

MODES = ("train", "test", "place")  # "place" (ours): train-mode episodes that end with the scripted place


class EpisodeDriver:
    """Chooses objects, seeds the scene, steps the task and ends episodes by mode."""

    def __init__(self, split: str = "train", object_ids: Sequence[int] | None = None, mode: str = "train",
                 task_config: TaskConfig | None = None, planner=None) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {list(MODES)}")
        if object_ids is not None:
            ids = [int(i) for i in object_ids]
            if not ids:
                raise ValueError("object_ids must not be empty")
            for i in ids:
                get_entry(i)  # raises with the valid ids if unknown
        else:
            ids = [e.object_id for e in load_split(split)]  # raises on an unknown split
        self.object_ids = ids
        self.mode = mode
        self.task = PickPlaceTask(task_config, planner=planner)
        self.done = True
        self.last_info: dict = {}

    def reset(self, rng: np.random.Generator, object_id: int | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode: the object (given or drawn from ``rng``) and the drop pose come from ``rng``."""
        if object_id is None:
            object_id = self.object_ids[int(rng.integers(len(self.object_ids)))]
        elif int(object_id) not in self.object_ids:
            raise ValueError(f"object_id {object_id} is not among this env's objects {self.object_ids[:10]}...")
        scene_seed = int(rng.integers(2**31 - 1))
        obs, info = self.task.reset(int(object_id), seed=scene_seed)
        self.done = False
        info = self._info(info)
        self.last_info = info
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One joint action; a test-mode episode that freezes (a place-mode one after its last step) runs the
        scripted place and terminates; that step's reward is Eq. 9 plus ``TaskConfig.success_bonus`` on success.
        A physics divergence, in the step or in the place, terminates the episode with reward 0 and
        ``info["reason"] == "physics_error"`` (the message in ``info["error"]``).
        """
        if self.done:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        try:
            obs, reward, terminated, truncated, info = self.task.step(action)
        except PhysicsDivergenceError as exc:
            return self._end_by_divergence(str(exc))
        info = self._info(info)
        if (self.mode == "test" and self.task.should_freeze()) or (self.mode == "place" and truncated):
            success, reason, error = self.task.finish()
            if reason == PHYSICS_ERROR:
                return self._end_by_divergence(error)
            obs = self.task.observation()
            info.update(success=success, reason=reason, lift_height_m=self.task.scene.lift_height_m())
            reward += self.task.success_reward(success)
            terminated, truncated = True, False
        self.done = terminated or truncated
        self.last_info = info
        return obs, float(reward), bool(terminated), bool(truncated), info

    def _end_by_divergence(self, message: str) -> tuple[np.ndarray, float, bool, bool, dict]:
        """End the episode after a physics divergence: reported in ``info`` and a warning, never silent."""
        warnings.warn(f"episode ended by a physics divergence: {message}", RuntimeWarning, stacklevel=3)
        self.done = True
        info = self._info(self.task.info())
        info.update(reason=PHYSICS_ERROR, error=message)
        self.last_info = info
        return self.task.observation_safe(), 0.0, True, False, info

    def _info(self, info: dict) -> dict:
        info = dict(info)
        info.setdefault("success", False)
        info.setdefault("reason", "")
        info.setdefault("error", "")
        return info

    def render(self, width_px: int = 320, height_px: int = 240) -> np.ndarray:
        """An RGB picture of the scene from a fixed camera beside the table (:meth:`GraspScene.render_side_view`)."""
        return self.task.scene.render_side_view(width_px, height_px)

    def close(self) -> None:
        """Release the scene."""
        self.task.scene.close()
