"""The paper's baseline grasp synergy (Sec. V) as a policy of the test protocol.

The synergy itself — over the object's centre, the best grasp's yaw, the palm ``finger_reach_m``
above the centre (clipped to [11, 20] cm), all four fingers closing with F = 0.2, lift — lives in
:class:`multifinger.task.SynergyConfig` and :meth:`multifinger.task.PickPlaceTask.run_synergy`; this
policy runs it with the episode's settings or with the keyword arguments it is given
(``close_command_rad``, ``finger_reach_m``, ``close_time_s``).
"""

from __future__ import annotations

import numpy as np

from agents.policy import Policy, check_settings
from multifinger.task import PickPlaceTask, SynergyConfig


class BaselineSynergy(Policy):
    """All four fingers close together over the object's centre (paper Sec. V)."""

    name = "baseline"

    def __init__(self, **synergy) -> None:
        check_settings(SynergyConfig, synergy, "baseline")
        self.synergy = SynergyConfig(**synergy) if synergy else None  # None: the episode's own TaskConfig.synergy

    def check(self, action_map) -> None:
        """The synergy makes one attempt: episodes of several are refused, never run as one."""
        attempts = action_map.config.episode_action.attempts
        if attempts != 1:
            raise ValueError(f"the baseline synergy makes one grasp attempt, not episode_action.attempts = {attempts}; "
                             f"the synergy with re-grasps is the grasp_variant policy with its default settings")

    def grasp(self, task: PickPlaceTask, rng: np.random.Generator) -> None:
        """Descend over the centre, close, lift to the top of the height range."""
        task.run_synergy(self.synergy)
