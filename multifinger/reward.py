"""The paper's grasp reward (Eq. 9, Sec. IV-B).

    R = sum_i w1 * exp(-w2 * d_ci) + delta_h * w3 * ((dh - h_t) / (h_f - h_t))^2
    delta_h = 1 if dh >= h_t else 0

``d_ci`` is the distance from the centre of finger ``i``'s spherical tip to the geometric centre of
the target object; ``dh`` is the object's current height above its initial Z at the start of the
episode.  The paper uses four fingers; any number ``F >= 1`` of tips is accepted.

Units: all lengths are **metres** (PyBullet's unit).  The paper gives ``h_t`` = 2 cm and
``h_f`` = 20 cm but does not state the unit of ``d_ci`` in which ``w2`` = 1 applies; metres
(``w2`` = 1 per metre) is our choice.

Lift above ``h_f``: the paper does not clip ``dh``, so by default the lift term keeps growing
quadratically past ``h_f`` (it equals ``w3`` exactly at ``dh = h_f``).  Set
``RewardConfig(clip_lift=True)`` to use ``min(dh, h_f)`` instead, capping the term at ``w3``.
A negative ``dh`` (object pushed below its start height) is simply below the threshold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["RewardConfig", "RewardTerms", "DEFAULT_REWARD_CONFIG", "paper_reward", "reward_terms"]


@dataclass(frozen=True)
class RewardConfig:
    """Weights and heights of paper Eq. 9 (lengths in metres)."""

    w1: float = 5.0  # paper Sec. IV-B: [w1, w2, w3] = [5, 1, 20]
    w2: float = 1.0  # paper Sec. IV-B; per metre (unit not stated in the paper, our choice)
    w3: float = 20.0  # paper Sec. IV-B
    threshold_height_m: float = 0.02  # h_t, paper Sec. IV-B: "here 2 cm"
    final_height_m: float = 0.20  # h_f, paper Sec. IV-B: "taken here to be 20 cm"
    clip_lift: bool = False  # not in the paper (which does not clip); True caps dh at h_f

    def __post_init__(self) -> None:
        for name in ("w1", "w2", "w3", "threshold_height_m", "final_height_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ValueError(f"RewardConfig.{name} must be a real number, got {value!r}")
            if not math.isfinite(float(value)):
                raise ValueError(f"RewardConfig.{name} must be finite, got {value!r}")
        if self.w2 < 0:
            raise ValueError(f"RewardConfig.w2 must be >= 0 (a decay rate per metre), got {self.w2!r}")
        if self.threshold_height_m < 0:
            raise ValueError(
                f"RewardConfig.threshold_height_m (h_t) must be >= 0, got {self.threshold_height_m!r}"
            )
        if not self.final_height_m > self.threshold_height_m:
            raise ValueError(
                "RewardConfig needs final_height_m (h_f) > threshold_height_m (h_t), got "
                f"h_f={self.final_height_m!r}, h_t={self.threshold_height_m!r}"
            )
        if not isinstance(self.clip_lift, (bool, np.bool_)):
            raise ValueError(f"RewardConfig.clip_lift must be a bool, got {self.clip_lift!r}")


DEFAULT_REWARD_CONFIG = RewardConfig()


@dataclass(frozen=True)
class RewardTerms:
    """The two terms of Eq. 9, for logging; ``total`` is their sum."""

    proximity: float  # sum_i w1 * exp(-w2 * d_ci)
    lift: float  # delta_h * w3 * ((dh - h_t) / (h_f - h_t))^2
    tip_proximity: tuple[float, ...] = ()  # w1 * exp(-w2 * d_ci) of each tip i (they sum to ``proximity``)

    @property
    def total(self) -> float:
        """Return the full reward R of Eq. 9."""
        return self.proximity + self.lift


def _check_inputs(
    tip_positions_m: np.ndarray, object_centre_m: np.ndarray, lift_height_m: float
) -> tuple[np.ndarray, np.ndarray, float]:
    tips = np.asarray(tip_positions_m, dtype=float)
    if tips.ndim != 2 or tips.shape[1] != 3 or tips.shape[0] < 1:
        raise ValueError(
            f"tip_positions_m must be shaped (F, 3) with F >= 1 (4 for the paper's gripper), "
            f"got shape {tips.shape}"
        )
    centre = np.asarray(object_centre_m, dtype=float)
    if centre.shape != (3,):
        raise ValueError(f"object_centre_m must be shaped (3,), got shape {centre.shape}")
    if not np.all(np.isfinite(tips)):
        raise ValueError(f"tip_positions_m must be finite, got {tips.tolist()}")
    if not np.all(np.isfinite(centre)):
        raise ValueError(f"object_centre_m must be finite, got {centre.tolist()}")
    dh_arr = np.asarray(lift_height_m)
    if dh_arr.ndim != 0 or dh_arr.dtype.kind not in "iuf":
        raise ValueError(f"lift_height_m must be a real scalar (metres), got {lift_height_m!r}")
    dh = float(dh_arr)
    if not math.isfinite(dh):
        raise ValueError(f"lift_height_m must be finite, got {lift_height_m!r}")
    return tips, centre, dh


def reward_terms(
    tip_positions_m: np.ndarray,
    object_centre_m: np.ndarray,
    lift_height_m: float,
    config: RewardConfig = DEFAULT_REWARD_CONFIG,
) -> RewardTerms:
    """Return the proximity and lift terms of Eq. 9 separately."""
    if not isinstance(config, RewardConfig):
        raise ValueError(f"config must be a RewardConfig, got {type(config).__name__}")
    tips, centre, dh = _check_inputs(tip_positions_m, object_centre_m, lift_height_m)
    distances = np.linalg.norm(tips - centre, axis=1)
    per_tip = config.w1 * np.exp(-config.w2 * distances)
    proximity = float(np.sum(per_tip))

    h_t, h_f = float(config.threshold_height_m), float(config.final_height_m)
    if config.clip_lift:
        dh = min(dh, h_f)
    lift = config.w3 * ((dh - h_t) / (h_f - h_t)) ** 2 if dh >= h_t else 0.0
    return RewardTerms(proximity=proximity, lift=float(lift), tip_proximity=tuple(float(v) for v in per_tip))


def paper_reward(
    tip_positions_m: np.ndarray,
    object_centre_m: np.ndarray,
    lift_height_m: float,
    config: RewardConfig = DEFAULT_REWARD_CONFIG,
) -> float:
    """Return the reward R of paper Eq. 9 for tip positions (F, 3), object centre (3,) and lift dh."""
    return reward_terms(tip_positions_m, object_centre_m, lift_height_m, config).total
