"""The paper's baseline grasp synergy (Sec. V), implemented exactly as described.

* the wrist is aligned vertically with the centre of the target object;
* it is rotated by the yaw of the planner's best grasp (fingers 0 and 2 on the closing axis);
* h comes from the Z of the object's centre and the base of the palm box: the palm base is put
  ``finger_reach_m`` above the centre, the height below the palm at which the closed fingertips
  meet (8 cm for F = 0.2 on our 9.5 cm fingers), clipped to the paper's range [11, 20] cm;
* all four fingers get F = [0.2]*4 to close; the object is lifted; the shared scripted place
  carries it to the red region and releases it with F = [-0.2]*4.
"""

from __future__ import annotations

import numpy as np

from agents.policy import Policy, register_policy
from multifinger.task import PickPlaceTask, grasp_to_wrist_yaw, synergy_height_m


class BaselineSynergy(Policy):
    """All four fingers close together with F = 0.2 over the object's centre."""

    name = "baseline"

    def __init__(self, close_command_rad: float = 0.2, finger_reach_m: float = 0.08, close_time_s: float = 1.0) -> None:
        self.close_command_rad = close_command_rad  # paper Sec. V
        self.finger_reach_m = finger_reach_m  # ours: palm base to the closed tips, measured on the free finger
        self.close_time_s = close_time_s  # ours

    def grasp(self, task: PickPlaceTask, rng: np.random.Generator) -> None:
        """Descend over the centre, close, lift to the top of the height range."""
        sc, cfg = task.scene, task.config.scene
        centre = sc.object_state().centre_m
        yaw = grasp_to_wrist_yaw(task.grasps[0].yaw_rad) if task.grasps else 0.0
        h = synergy_height_m(centre[2], self.finger_reach_m, cfg)
        task.wrist_xy = (float(centre[0]), float(centre[1]))
        sc.move_wrist(centre[0], centre[1], cfg.wrist_height_max_m, yaw)
        sc.move_wrist(centre[0], centre[1], h, yaw)
        sc.command_fingers([self.close_command_rad] * 4)
        sc.advance(self.close_time_s)
        sc.move_wrist(centre[0], centre[1], cfg.wrist_height_max_m, yaw, speed_mps=task.config.carry_speed_mps)
        task.max_lift_m = max(task.max_lift_m, sc.lift_height_m())


register_policy("baseline", lambda **kw: BaselineSynergy(**kw))
