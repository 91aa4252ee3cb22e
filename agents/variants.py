"""Open-loop grasp variants: the synergy's parameters as one per-episode action, and the ceiling's grid.

A :class:`GraspVariant` is a choice of the synergy's parameters — closing command (one for all fingers,
or one per finger), palm height above the object's centre, closing time, and the yaw (of the best grasp,
of another of the top-5 grasps, or offset) — turned into an action of the per-episode action map
(``TaskConfig(action_mode="episode")``, :class:`multifinger.actions.EpisodeMap`), so each variant is a
point of the action space that a learner of that mode acts in.  A :class:`Grid` names a set of variants and
the per-episode map's settings whose range holds them; :data:`GRIDS` are the grids that ``multifinger ceiling
--grid NAME`` (:mod:`agents.ceiling`) runs, :data:`DEFAULT_GRID` the default one's variants.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from agents.policy import Policy, check_settings
from multifinger.actions import EpisodeMap, grasp_to_wrist_yaw
from multifinger.task import PickPlaceTask


@dataclass(frozen=True)
class GraspVariant:
    """One open-loop synergy of the grid; ``None`` fields keep the synergy's own value (TaskConfig.synergy)."""

    name: str
    close_command_rad: float | None = None  # one command for all four fingers
    finger_reach_m: float | None = None  # palm base above the object's centre
    close_time_s: float | None = None
    grasp: int = 0  # whose yaw: the k-th of the top-5 grasps (the best one if fewer were planned)
    yaw_offset_rad: float = 0.0  # added to that grasp's wrist yaw
    commands: tuple[float, float, float, float] | None = None  # one command per finger (overrides close_command_rad)

    def __post_init__(self) -> None:
        if not self.name or any(c in self.name for c in "/\\ "):
            raise ValueError(f"a variant name must be non-empty without '/', '\\' or spaces, got {self.name!r}")
        if not 0 <= self.grasp < 5:
            raise ValueError(f"variant {self.name}: grasp must be 0..4 (the top-5 grasps), got {self.grasp}")

    def action(self, task: PickPlaceTask) -> np.ndarray:
        """This variant's action in the episode's per-episode action map."""
        m = task.action_map
        if not isinstance(m, EpisodeMap):
            raise ValueError(f"grasp variants act in action_mode='episode', not {task.config.action_mode!r}")
        yaw = self.yaw_offset_rad
        if self.grasp and len(task.grasps) > self.grasp:  # the k-th grasp's yaw, relative to the best grasp's
            d = grasp_to_wrist_yaw(task.grasps[self.grasp].yaw_rad) - grasp_to_wrist_yaw(task.grasps[0].yaw_rad)
            yaw += (d + math.pi / 4) % (math.pi / 2) - math.pi / 4  # the same hand pose within ±45° (π/2 symmetry)
        f = self.commands
        if f is None and self.close_command_rad is not None:
            f = (self.close_command_rad,) * 4
        return m.to_action(yaw, self.finger_reach_m, self.close_time_s, f if f is None else np.asarray(f, float))

    def describe(self) -> str:
        """A short human-readable line."""
        parts = [f"{k}={v}" for k, v in dataclasses.asdict(self).items()
                 if k != "name" and v is not None and not (k in ("grasp", "yaw_offset_rad") and v == 0)]
        return ", ".join(parts) or "the synergy"


class GraspVariantPolicy(Policy):
    """Runs one :class:`GraspVariant` as the grasp phase (one per-episode action)."""

    name = "grasp_variant"

    def __init__(self, **variant) -> None:
        check_settings(GraspVariant, variant, "grasp-variant")
        if variant.get("commands") is not None:
            variant["commands"] = tuple(float(c) for c in variant["commands"])
        self.variant = GraspVariant(**{"name": "variant", **variant})

    def grasp(self, task: PickPlaceTask, rng: np.random.Generator) -> None:
        """The variant's action in the per-episode map, at every attempt (its yaw from that attempt's plan)."""
        while not task.should_freeze():
            task.step(self.variant.action(task))

# The grid (ours).  Around the synergy (F = 0.2, 8 cm, 1 s, the best grasp's yaw): the closing command over
# the upper half of its range, where a firmer close holds more objects; a longer close; the palm 2 cm lower
# and higher; the second grasp's yaw and a 45° turn; the two fingers on the grasp's closing axis (0 and 2)
# closing harder than the other two.  A one-repetition screen of these directions on the 100 test objects
# (F 0.3 / 0.4, reach 6 / 10 cm, a 2 s close) motivated the choice; combinations centre on F = 0.4 and 2 s.
DEFAULT_GRID: tuple[GraspVariant, ...] = (
    GraspVariant("synergy"),
    GraspVariant("F0.3", close_command_rad=0.3),
    GraspVariant("F0.4", close_command_rad=0.4),
    GraspVariant("F0.2_2s", close_time_s=2.0),
    GraspVariant("F0.3_2s", close_command_rad=0.3, close_time_s=2.0),
    GraspVariant("F0.4_2s", close_command_rad=0.4, close_time_s=2.0),
    GraspVariant("F0.4_reach6", close_command_rad=0.4, finger_reach_m=0.06),
    GraspVariant("F0.4_reach6_2s", close_command_rad=0.4, finger_reach_m=0.06, close_time_s=2.0),
    GraspVariant("F0.4_reach10_2s", close_command_rad=0.4, finger_reach_m=0.10, close_time_s=2.0),
    GraspVariant("F0.4_2s_grasp1", close_command_rad=0.4, close_time_s=2.0, grasp=1),
    GraspVariant("F0.4_2s_yaw45", close_command_rad=0.4, close_time_s=2.0, yaw_offset_rad=math.pi / 4),
    GraspVariant("F0.4-0.2_2s_axis", close_time_s=2.0, commands=(0.4, 0.2, 0.4, 0.2)),
)
SYNERGY = "synergy"  # the name of the synergy (a = 0) in every grid


@dataclass(frozen=True)
class Grid:
    """A named grid of variants, with the settings of the per-episode map (``TaskConfig.episode_action``) whose
    range holds every one of them (empty: the map's defaults)."""

    name: str
    variants: tuple[GraspVariant, ...]
    episode_action: tuple[tuple[str, float | int], ...] = ()

    def __post_init__(self) -> None:
        names = [v.name for v in self.variants]
        if len(set(names)) != len(names) or SYNERGY not in names:
            raise ValueError(f"grid {self.name!r} needs unique variant names including {SYNERGY!r}, got {names}")

    def task_overrides(self) -> dict:
        """The evaluator's task settings of every variant's episodes (besides the action mode and observation)."""
        return {f"episode_action.{k}": v for k, v in self.episode_action}


# A second grid (ours), beyond the default one's edges in the directions that paid there: a longer close than 2 s
# (1 s → 2 s gained 1.6 points at F = 0.4 on the test objects), the palm lower than 6 cm above the object's
# centre (8 → 6 cm gained 1.0 at 2 s), and the closing-axis pattern with a milder difference.  F stays at the
# command range's top (0.4).  Its map is centred on a 2 s close (1–4 s) with a ±4 cm reach (4–12 cm).
LONGER_CLOSES: tuple[GraspVariant, ...] = (
    GraspVariant("synergy"),
    GraspVariant("F0.4_reach6_2s", close_command_rad=0.4, finger_reach_m=0.06, close_time_s=2.0),
    GraspVariant("F0.4_3s", close_command_rad=0.4, close_time_s=3.0),
    GraspVariant("F0.4_4s", close_command_rad=0.4, close_time_s=4.0),
    GraspVariant("F0.4_reach6_3s", close_command_rad=0.4, finger_reach_m=0.06, close_time_s=3.0),
    GraspVariant("F0.4_reach6_4s", close_command_rad=0.4, finger_reach_m=0.06, close_time_s=4.0),
    GraspVariant("F0.4_reach5_3s", close_command_rad=0.4, finger_reach_m=0.05, close_time_s=3.0),
    GraspVariant("F0.4_reach4_3s", close_command_rad=0.4, finger_reach_m=0.04, close_time_s=3.0),
    GraspVariant("F0.4-0.3_reach6_3s_axis", finger_reach_m=0.06, close_time_s=3.0, commands=(0.4, 0.3, 0.4, 0.3)),
    GraspVariant("F0.4-0.2_reach6_3s_axis", finger_reach_m=0.06, close_time_s=3.0, commands=(0.4, 0.2, 0.4, 0.2)),
)
GRIDS: dict[str, Grid] = {
    "default": Grid("default", DEFAULT_GRID),
    "longer-closes": Grid("longer-closes", LONGER_CLOSES,
                          (("centre_close_time_s", 2.0), ("reach_range_m", 0.04))),
    # the default grid with a re-grasp: an attempt that leaves the object below the freeze height is followed by
    # a second one with the same grasp parameters on a new plan (EpisodeMap); the synergy row is the synergy retried
    "retry": Grid("retry", DEFAULT_GRID, (("attempts", 2),)),
}
