"""The paper's pick-and-place task on top of :class:`GraspScene`, shared by both envs and the evaluator.

One episode (paper Sec. IV-V):

1. ``reset``: the scene drops and settles the object; the wrist camera takes **one** image from the
   capture pose; the planner turns it into the top-5 grasps G; the wrist moves over the best
   grasp's XY at the top of the height range (h = 20 cm), where it stays in XY for the episode.
2. ``step(action)``: an action A = [h, φ, f_1..f_4] (Eq. 8) is held for ``action_duration_s``; the
   reward is Eq. 9; the observation is S of Eq. 7.
3. In test mode the action is frozen once the object is 5 cm up or after 50 steps (Sec. V), and
   :meth:`place` runs the scripted carry to the red region and the release F = −0.2.

The observation layout is fixed and named by :func:`observation_names`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from multifinger.config import SceneConfig
from multifinger.gripper import NUM_FINGERS
from multifinger.reward import RewardConfig, reward_terms
from multifinger.scene import GraspScene

NUM_GRASPS = 5  # paper Sec. IV-A: the top five GG-CNN grasps
KT_CLIP = 200.0  # ours: |κ|, |τ| clipped to 200 1/m in observations (τ spikes where |v×a| is tiny)


ACTION_MODES = ("absolute", "residual")


@dataclass(frozen=True)
class ResidualConfig:
    """The residual action map (ours, not the paper's): the action perturbs the baseline synergy.

    With ``TaskConfig(action_mode="residual")`` step ``t`` of an episode has a *base* command that
    replays the baseline synergy of Sec. V on a fixed clock — descend to the baseline's height with
    the fingers open, close with F = 0.2, lift to the top of the height range — and the normalised
    action a ∈ [−1, 1]^6 moves it: h = base + a0·``h_range_m`` (descend/close; ignored while lifting),
    φ = base yaw + a1·``phi_range_rad``, f_i = 0.2 + a_{2+i}·``finger_range_rad`` (close/lift; the
    fingers stay open during the descent).  a = 0 is the synergy.  Results: docs/sac.md.
    """

    descend_steps: int = 8  # ours: 0.8 s at 0.1 s/step covers the ≤ 9 cm descent at 0.5 m/s²
    close_steps: int = 10  # ours: the baseline's 1 s closing time
    open_command_rad: float = 0.0  # ours: the fingers' rest command during the descent
    close_command_rad: float = 0.2  # paper Sec. V: the baseline closes with F = [0.2]*4
    finger_reach_m: float = 0.08  # the baseline's: palm base this far above the object's centre
    lift_speed_mps: float = 0.10  # the baseline's lift speed (TaskConfig.carry_speed_mps)
    h_range_m: float = 0.03  # ours: ±3 cm on the baseline height
    phi_range_rad: float = 0.3  # ours: ±0.3 rad (±17°) on the best grasp's wrist yaw
    finger_range_rad: float = 0.2  # ours: F = 0.2 ± 0.2, i.e. [0, 0.4] (the command range's upper half)
    base_xy: str = "object_centre"  # "object_centre" (the baseline's) or "grasp" (the best grasp's, as Eq. 8)
    latch_pose: bool = True  # ours: h and φ keep the last descent step's values once the fingers close

    def __post_init__(self) -> None:
        if self.descend_steps < 0 or self.close_steps < 0:
            raise ValueError(f"descend_steps and close_steps must be >= 0, got {self.descend_steps}, {self.close_steps}")
        for name in ("h_range_m", "phi_range_rad", "finger_range_rad", "lift_speed_mps", "finger_reach_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"ResidualConfig.{name} must be finite and >= 0, got {v}")
        if self.lift_speed_mps <= 0:
            raise ValueError(f"ResidualConfig.lift_speed_mps must be positive, got {self.lift_speed_mps}")
        if self.base_xy not in ("object_centre", "grasp"):
            raise ValueError(f"ResidualConfig.base_xy must be 'object_centre' or 'grasp', got {self.base_xy!r}")

    def phase(self, step: int) -> str:
        """'descend', 'close' or 'lift' for the 0-based step index of an episode."""
        if step < self.descend_steps:
            return "descend"
        return "close" if step < self.descend_steps + self.close_steps else "lift"


@dataclass(frozen=True)
class TaskConfig:
    """Episode settings; defaults are the paper's where it gives them."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    max_steps: int = 50  # paper Sec. IV-B: 50 steps per episode
    action_duration_s: float = 0.1  # ours: the paper does not state the time per step
    freeze_lift_m: float = 0.05  # paper Sec. V: freeze once the object is 5 cm up
    planner: str = "ggcnn"  # "ggcnn" (paper) or "geometric" (naive principal-axis planner)
    release_command_rad: float = -0.2  # paper Sec. V: F = [-0.2]*4 releases
    carry_height_m: float = 0.25  # ours: palm height while carrying to the red region
    carry_speed_mps: float = 0.10  # ours: wrist speed while carrying (faster shakes objects loose)
    release_clearance_m: float = 0.02  # ours: object lowered to ~2 cm above the table before release
    settle_after_release_s: float = 1.5  # ours
    lifted_min_m: float = 0.03  # ours: "picked from its starting position" = at least 3 cm up at some point
    action_mode: str = "absolute"  # paper Eq. 8: absolute (h, φ, F); "residual" (ours): see ResidualConfig
    observe_phase: bool = False  # ours: append t / max_steps to S (the residual map's base depends on t)
    residual: ResidualConfig = field(default_factory=ResidualConfig)
    success_bonus: float = 0.0  # ours (0 = the paper's Eq. 9 only): reward added on the last step of a test- or
    #                             place-mode episode whose scripted place succeeds (training on the test protocol, docs/sac.md)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.success_bonus) and self.success_bonus >= 0):
            raise ValueError(f"success_bonus must be finite and >= 0, got {self.success_bonus}")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {list(ACTION_MODES)}, got {self.action_mode!r}")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if not (math.isfinite(self.action_duration_s) and self.action_duration_s > 0):
            raise ValueError(f"action_duration_s must be positive, got {self.action_duration_s}")
        if self.planner not in ("ggcnn", "geometric"):
            raise ValueError(f"planner must be 'ggcnn' or 'geometric', got {self.planner!r}")


def observation_names(n_segments: int = 10, observe_phase: bool = False) -> list[str]:
    """The name of every slot of the flat observation S (Eq. 7), plus ``episode_phase`` if observed."""
    names = ["wrist_x", "wrist_y", "wrist_yaw"]
    for k in range(NUM_GRASPS):
        names += [f"grasp{k}_x", f"grasp{k}_y", f"grasp{k}_yaw", f"grasp{k}_q"]
    names += [f"kappa_f{i}_s{j}" for i in range(NUM_FINGERS) for j in range(n_segments)]
    names += [f"tau_f{i}_s{j}" for i in range(NUM_FINGERS) for j in range(n_segments)]
    return names + (["episode_phase"] if observe_phase else [])


def observation_bounds(n_segments: int = 10, observe_phase: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Per-slot (low, high) of S: positions within ±1 m, wrist yaw ±π, grasp yaw [0, π], Q [0, 1], κ/τ ±200, phase [0, 1]."""
    low = [-1.0, -1.0, -math.pi] + [-1.0, -1.0, 0.0, 0.0] * NUM_GRASPS
    high = [1.0, 1.0, math.pi] + [1.0, 1.0, math.pi, 1.0] * NUM_GRASPS
    n = 2 * NUM_FINGERS * n_segments
    extra_lo, extra_hi = ([0.0], [1.0]) if observe_phase else ([], [])
    return (np.array(low + [-KT_CLIP] * n + extra_lo, np.float32), np.array(high + [KT_CLIP] * n + extra_hi, np.float32))


def synergy_height_m(centre_z_m: float, finger_reach_m: float, scene: SceneConfig) -> float:
    """The baseline synergy's palm height: ``finger_reach_m`` above the object's centre, clipped to Eq. 8's range."""
    return float(np.clip(centre_z_m + finger_reach_m, scene.wrist_height_min_m, scene.wrist_height_max_m))


def grasp_to_wrist_yaw(closing_axis_yaw_rad: float) -> float:
    """Gripper yaw in [0, π/2) putting fingers 0 and 2 on the grasp's closing axis (square symmetry)."""
    return float(np.mod(closing_axis_yaw_rad - math.pi / 4, math.pi / 2))


def make_planner(name: str):
    """Construct a planner by name ('ggcnn' or 'geometric')."""
    if name == "ggcnn":
        from multifinger.vision.planner import GGCNNPlanner

        return GGCNNPlanner()
    if name == "geometric":
        from multifinger.vision.base import GeometricPlanner

        return GeometricPlanner()
    raise ValueError(f"unknown planner {name!r}; expected 'ggcnn' or 'geometric'")


class PickPlaceTask:
    """Episode logic over one scene: reset, act, observe, reward, freeze, scripted place, success."""

    def __init__(self, config: TaskConfig | None = None, scene: GraspScene | None = None, planner=None) -> None:
        self.config = config or TaskConfig()
        self.scene = scene or GraspScene(self.config.scene)
        self.planner = planner if planner is not None else make_planner(self.config.planner)
        self.n_segments = self.config.scene.gripper.segments_per_finger
        self.obs_dim = 3 + 4 * NUM_GRASPS + 2 * NUM_FINGERS * self.n_segments + int(self.config.observe_phase)
        self.t = 0
        self.grasps: list = []
        self.grasp_array = np.zeros((NUM_GRASPS, 4), np.float32)
        self.max_lift_m = 0.0
        self.frozen = False
        self.base_h_m = self.config.scene.wrist_height_max_m  # residual mode's base height (set at reset)
        self.base_yaw_rad = 0.0
        self._latched = (self.base_h_m, 0.0)  # residual mode's (h, φ) kept from the descent

    # ------------------------------------------------------------------ action map (Eq. 8)
    def action_to_command(self, action) -> tuple[float, float, np.ndarray]:
        """Map a normalised action in [-1, 1]^6 to (h m, φ rad, F rad); out-of-range values are clipped."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2 + NUM_FINGERS,):
            raise ValueError(f"action must have shape (6,) = [h, phi, f1..f4], got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a.tolist()}")
        a = np.clip(a, -1.0, 1.0)
        if self.config.action_mode == "residual":
            return self._residual_command(a)
        sc = self.config.scene
        h = sc.wrist_height_min_m + 0.5 * (a[0] + 1.0) * (sc.wrist_height_max_m - sc.wrist_height_min_m)
        phi = 0.5 * (a[1] + 1.0) * (math.pi / 2)  # paper Eq. 8: φ in [0, π/2]
        g = sc.gripper
        f = g.command_min_rad + 0.5 * (a[2:] + 1.0) * (g.command_max_rad - g.command_min_rad)
        return float(h), float(phi), f

    def _residual_command(self, a: np.ndarray) -> tuple[float, float, np.ndarray]:
        """The residual map of :class:`ResidualConfig` at the current step ``self.t``."""
        r, sc = self.config.residual, self.config.scene
        g = sc.gripper
        phase = r.phase(self.t)
        if phase == "descend" or not r.latch_pose:
            self._latched = (float(np.clip(self.base_h_m + a[0] * r.h_range_m, sc.wrist_height_min_m,
                                           sc.wrist_height_max_m)), self.base_yaw_rad + float(a[1]) * r.phi_range_rad)
        h, phi = self._latched
        if phase == "lift":
            h = sc.wrist_height_max_m
        if phase == "descend":
            f = np.full(NUM_FINGERS, r.open_command_rad)
        else:
            f = np.clip(r.close_command_rad + a[2:] * r.finger_range_rad, g.command_min_rad, g.command_max_rad)
        return float(h), float(phi), f

    def command_to_action(self, h_m: float, phi_rad: float, fingers) -> np.ndarray:
        """Inverse of :meth:`action_to_command` (for scripted policies and tests; absolute mode only)."""
        if self.config.action_mode != "absolute":
            raise ValueError(f"command_to_action inverts the absolute map only, not action_mode={self.config.action_mode!r}")
        sc = self.config.scene
        g = sc.gripper
        a0 = 2.0 * (h_m - sc.wrist_height_min_m) / (sc.wrist_height_max_m - sc.wrist_height_min_m) - 1.0
        a1 = 2.0 * phi_rad / (math.pi / 2) - 1.0
        af = 2.0 * (np.asarray(fingers, float) - g.command_min_rad) / (g.command_max_rad - g.command_min_rad) - 1.0
        return np.concatenate([[a0, a1], af]).astype(np.float32)

    # ------------------------------------------------------------------ episode
    def reset(self, object_id: int, seed: int | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode on ``object_id``: settle, one image, plan, wrist over the best grasp."""
        sc = self.scene
        st = sc.reset(object_id, seed=seed)
        self.frame = sc.capture()
        self.grasps = list(self.planner.plan(self.frame, NUM_GRASPS))[:NUM_GRASPS]
        self.grasp_array[:] = 0.0
        for i, g in enumerate(self.grasps):
            self.grasp_array[i] = (g.x_m, g.y_m, g.yaw_rad, min(max(g.quality, 0.0), 1.0))  # Q clipped to [0, 1]
        if self.grasps:
            gx, gy, yaw = self.grasps[0].x_m, self.grasps[0].y_m, grasp_to_wrist_yaw(self.grasps[0].yaw_rad)
        else:  # nothing graspable seen: stay over the capture point (documented fallback)
            gx, gy, yaw = *self.scene.config.pick_centre_m, 0.0
        if self.config.action_mode == "residual":  # the synergy's base: its XY and height rule
            r, c = self.config.residual, sc.object_state().centre_m
            if r.base_xy == "object_centre":
                gx, gy = float(c[0]), float(c[1])
            self.base_h_m = synergy_height_m(c[2], r.finger_reach_m, self.config.scene)
            self.base_yaw_rad = float(yaw)
            self._latched = (self.base_h_m, self.base_yaw_rad)
        self.wrist_xy = (float(gx), float(gy))
        sc.move_wrist(gx, gy, self.config.scene.wrist_height_max_m, yaw, timeout_s=3.0)
        self.t = 0
        self.max_lift_m = 0.0
        self.frozen = False
        self.initial_state = st
        return self.observation(), self.info()

    def apply_command(self, h_m: float, phi_rad: float, fingers, duration_s: float | None = None,
                      speed_mps: float | None = None) -> None:
        """Send (h, φ, F) at the episode's wrist XY and simulate one action period."""
        self.scene.command_wrist(self.wrist_xy[0], self.wrist_xy[1], h_m, phi_rad, speed_mps)
        self.scene.command_fingers(fingers)
        self.scene.advance(self.config.action_duration_s if duration_s is None else duration_s)
        self.max_lift_m = max(self.max_lift_m, self.scene.lift_height_m())

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Apply one normalised action; returns (obs, reward, terminated, truncated, info)."""
        h, phi, f = self.action_to_command(action)
        speed = None
        if self.config.action_mode == "residual" and self.config.residual.phase(self.t) == "lift":
            speed = self.config.residual.lift_speed_mps
        self.apply_command(h, phi, f, speed_mps=speed)
        self.t += 1
        r = self.reward()
        truncated = self.t >= self.config.max_steps
        return self.observation(), r, False, truncated, self.info()

    def should_freeze(self) -> bool:
        """The paper's test-time freeze rule: object 5 cm up, or the step budget spent."""
        return self.scene.lift_height_m() >= self.config.freeze_lift_m or self.t >= self.config.max_steps

    # ------------------------------------------------------------------ observation and reward
    def observation(self) -> np.ndarray:
        """S of Eq. 7 as a float32 vector (layout: :func:`observation_names`)."""
        pos, yaw = self.scene.wrist_pose()
        kappa, tau = self.scene.curvature_torsion()
        parts = [
            np.clip([pos[0], pos[1]], -1.0, 1.0), [yaw],
            self.grasp_array.reshape(-1),
            np.clip(kappa, -KT_CLIP, KT_CLIP).reshape(-1),
            np.clip(tau, -KT_CLIP, KT_CLIP).reshape(-1),
        ]
        if self.config.observe_phase:
            parts.append([min(self.t / self.config.max_steps, 1.0)])
        return np.concatenate(parts).astype(np.float32)

    def observation_safe(self) -> np.ndarray:
        """The observation, with non-finite slots zeroed (after a physics divergence)."""
        return np.nan_to_num(self.observation(), nan=0.0, posinf=KT_CLIP, neginf=-KT_CLIP)

    def reward(self) -> float:
        """Eq. 9 at the current state."""
        terms = reward_terms(self.scene.tip_positions(), self.scene.object_state().centre_m,
                             self.scene.lift_height_m(), self.config.reward)
        return float(terms.total)

    def info(self) -> dict:
        """Per-step diagnostics."""
        return {"object_id": int(self.scene.object_entry.object_id), "lift_height_m": self.scene.lift_height_m(),
                "max_lift_m": self.max_lift_m, "step": self.t, "num_grasps": len(self.grasps)}

    # ------------------------------------------------------------------ scripted place and success
    def place(self) -> tuple[bool, str]:
        """Scripted carry to the red region and release; returns (success, reason)."""
        sc, cfg = self.scene, self.config
        if self.max_lift_m < cfg.lifted_min_m and not sc.object_in_contact_with_gripper():
            # nothing in the hand and never lifted: moving the empty gripper cannot pick it up any more
            return False, "not_lifted"
        pos, yaw = sc.wrist_pose()
        lifted_before = self.max_lift_m
        grip_h = pos[2] - self.scene.object_state().aabb_min_m[2]  # palm height above the object's bottom
        v = cfg.carry_speed_mps
        sc.move_wrist(pos[0], pos[1], cfg.carry_height_m, yaw, timeout_s=4.0, speed_mps=v)
        self.max_lift_m = max(self.max_lift_m, sc.lift_height_m())
        tx, ty = sc.config.target_centre_m
        sc.move_wrist(tx, ty, cfg.carry_height_m, yaw, timeout_s=6.0, speed_mps=v)
        carried_lift = sc.lift_height_m()
        release_h = float(np.clip(grip_h + cfg.release_clearance_m, sc.config.wrist_height_min_m, cfg.carry_height_m))
        sc.move_wrist(tx, ty, release_h, yaw, timeout_s=4.0, speed_mps=v)
        sc.command_fingers([cfg.release_command_rad] * NUM_FINGERS)
        sc.advance(0.7)
        sc.move_wrist(tx, ty, cfg.carry_height_m, yaw, timeout_s=3.0)
        sc.advance(cfg.settle_after_release_s)
        return judge_success(
            lifted_m=max(self.max_lift_m, lifted_before),
            carried_lift_m=carried_lift,
            final_xy=sc.object_state().centre_m[:2],
            on_table=sc.object_on_table(),
            touching_gripper=sc.object_in_contact_with_gripper(),
            final_z_m=float(sc.object_state().aabb_min_m[2]),
            target_centre=sc.config.target_centre_m,
            target_half_size=sc.config.target_half_size_m,
            lifted_min_m=cfg.lifted_min_m,
        )


def judge_success(*, lifted_m: float, carried_lift_m: float, final_xy, on_table: bool, touching_gripper: bool,
                  final_z_m: float, target_centre, target_half_size: float, lifted_min_m: float = 0.03) -> tuple[bool, str]:
    """Success = lifted, carried, and resting on the table inside the red region after release."""
    if lifted_m < lifted_min_m:
        return False, "not_lifted"
    if carried_lift_m < lifted_min_m:
        return False, "dropped_before_target"
    if touching_gripper and not on_table:
        return False, "stuck_to_gripper"
    if not on_table or final_z_m > 0.02:
        return False, "not_on_table"
    dx, dy = np.abs(np.asarray(final_xy, float) - np.asarray(target_centre, float))
    if dx > target_half_size or dy > target_half_size:
        return False, "outside_target"
    return True, "success"
