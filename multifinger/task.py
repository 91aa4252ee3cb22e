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
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from multifinger.actions import (ACTION_MODES, EpisodeActionConfig, EpisodeMap, ResidualConfig, SynergyConfig,
                                 grasp_to_wrist_yaw, make_action_map, synergy_close_and_lift)
from multifinger.config import SceneConfig
from multifinger.gripper import NUM_FINGERS
from multifinger.reward import RewardConfig, RewardTerms, reward_terms
from multifinger.scene import GraspScene, PhysicsDivergenceError

NUM_GRASPS = 5  # paper Sec. IV-A: the top five GG-CNN grasps
KT_CLIP = 200.0  # ours: |κ|, |τ| clipped to 200 1/m in observations (τ spikes where |v×a| is tiny)


PHYSICS_ERROR = "physics_error"  # the failure reason of an episode ended by a physics divergence
RELEASE_S = 0.7  # ours: fingers open at the release command this long to let go (the place's release, too)
REST_MAX_S = 1.5  # ours: at most this long for a let-go object to come to rest before a re-grasp looks again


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
    action_mode: str = "absolute"  # paper Eq. 8: absolute (h, φ, F) per step; "residual", "episode" (ours): actions.py
    phi_residual_rad: float | None = None  # ours, absolute map only: None = Eq. 8's φ ∈ [0, π/2]; R = φ is the best
    #                                        grasp's wrist yaw + a1·R, clipped to [0, π/2] (a residual on the plan)
    observe_phase: bool = False  # ours: append t / max_steps to S (the residual map's base depends on t)
    observation: str = "paper"  # "paper" = S of Eq. 7; "full" (ours) adds heights and the phase; "feedback" (ours,
    #                             privileged) adds how the previous grasp attempt ended: ObservationLayout
    residual: ResidualConfig = field(default_factory=ResidualConfig)
    synergy: SynergyConfig = field(default_factory=SynergyConfig)
    episode_action: EpisodeActionConfig = field(default_factory=EpisodeActionConfig)
    success_bonus: float = 0.0  # ours (0 = the paper's Eq. 9 only): reward added on the last step of a test- or
    #                             place-mode episode whose scripted place succeeds (training on the test protocol, docs/learning.md)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.success_bonus) and self.success_bonus >= 0):
            raise ValueError(f"success_bonus must be finite and >= 0, got {self.success_bonus}")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {list(ACTION_MODES)}, got {self.action_mode!r}")
        if self.phi_residual_rad is not None:
            if not (math.isfinite(self.phi_residual_rad) and self.phi_residual_rad > 0):
                raise ValueError(f"phi_residual_rad must be None or a positive angle, got {self.phi_residual_rad}")
            if self.action_mode != "absolute":
                raise ValueError(f"phi_residual_rad re-maps Eq. 8's φ and needs action_mode 'absolute', not "
                                 f"{self.action_mode!r}")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if not (math.isfinite(self.action_duration_s) and self.action_duration_s > 0):
            raise ValueError(f"action_duration_s must be positive, got {self.action_duration_s}")
        if self.observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {list(OBSERVATIONS)}, got {self.observation!r}")
        if self.planner not in ("ggcnn", "geometric"):
            raise ValueError(f"planner must be 'ggcnn' or 'geometric', got {self.planner!r}")
        if self.episode_action.attempts != 1 and self.action_mode != "episode":
            raise ValueError(f"episode_action.attempts = {self.episode_action.attempts} counts the decisions of the "
                             f"per-episode action map and needs action_mode 'episode', not {self.action_mode!r}")
        if self.observation == "feedback" and (self.action_mode != "episode" or self.episode_action.attempts < 2):
            raise ValueError(f"observation 'feedback' tells a grasp decision how the previous attempt ended and needs "
                             f"action_mode 'episode' with episode_action.attempts >= 2, not {self.action_mode!r} with "
                             f"{self.episode_action.attempts}")


OBSERVATIONS = ("paper", "full", "feedback")
# the "feedback" layout's last slots (ours, privileged: the object's pose): how the previous grasp attempt of the
# episode ended — its action (the per-episode map's 7 values), the object's height above its rest height and the
# fingertips' mean distance from the object's centre after its lift; zeros at an episode's first decision
FEEDBACK_SLOTS = tuple(f"last_{n}" for n in EpisodeMap.names) + ("last_lift_m", "last_tip_distance_m")


def attempt_feedback(action, lift_height_m: float, tip_positions_m, object_centre_m) -> np.ndarray:
    """The ``feedback`` layout's slots after an attempt (:data:`FEEDBACK_SLOTS`): its action, the object's lift (m,
    clipped to ±1) and the tips' mean distance from the object's centre (m, clipped to [0, 1])."""
    d = np.linalg.norm(np.asarray(tip_positions_m, float) - np.asarray(object_centre_m, float), axis=1).mean()
    return np.concatenate([np.asarray(action, float), [np.clip(lift_height_m, -1.0, 1.0), min(float(d), 1.0)]])


@dataclass(frozen=True)
class ObservationLayout:
    """The flat observation vector: named slots and the blocks every consumer indexes by name.

    ``paper`` is S of Eq. 7: wrist (x, y, φ); the top-5 grasps, each (x, y, φ, Q), best first, zero rows
    where fewer were planned; κ (finger-major, segment-minor, 1/m); τ (the same).  ``full`` (ours) appends
    what the paper's text says is observed but Eq. 7 leaves out (Sec. IV-A: the wrist's Z "is an
    independently observed as well as controlled quantity"; Eq. 6 gives every grasp a z): the wrist
    height and each grasp's z (the surface height at the grasp pixel, from the depth image through
    the camera model), then the episode phase t / T.  ``phase`` appends only the phase to ``paper``.
    ``feedback`` (ours, privileged: it reads the object's pose) is ``full`` followed by :data:`FEEDBACK_SLOTS`,
    how the episode's previous grasp attempt ended (the per-episode action map with re-grasps only).
    """

    n_segments: int = 10
    kind: str = "paper"  # one of OBSERVATIONS
    phase: bool = False  # append the episode phase (always on with "full")

    def __post_init__(self) -> None:
        if self.kind not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {list(OBSERVATIONS)}, got {self.kind!r}")
        if self.n_segments < 3:
            raise ValueError(f"n_segments must be >= 3 (curvature and torsion need three points), got {self.n_segments}")

    @classmethod
    def of(cls, config: "TaskConfig") -> "ObservationLayout":
        """The layout a task config produces."""
        return cls(config.scene.gripper.segments_per_finger, config.observation, config.observe_phase)

    # the blocks, in order
    @property
    def extras(self) -> list[str]:
        """Names of the slots after τ."""
        full = self.kind in ("full", "feedback")
        out = ["wrist_height"] + [f"grasp{k}_z" for k in range(NUM_GRASPS)] if full else []
        out += ["episode_phase"] if self.phase or full else []
        return out + (list(FEEDBACK_SLOTS) if self.kind == "feedback" else [])

    def names(self) -> list[str]:
        """The name of every slot."""
        names = ["wrist_x", "wrist_y", "wrist_yaw"]
        for k in range(NUM_GRASPS):
            names += [f"grasp{k}_{f}" for f in GRASP_FIELDS]
        names += [f"kappa_f{i}_s{j}" for i in range(NUM_FINGERS) for j in range(self.n_segments)]
        names += [f"tau_f{i}_s{j}" for i in range(NUM_FINGERS) for j in range(self.n_segments)]
        return names + self.extras

    @property
    def dim(self) -> int:
        """Number of slots."""
        return 3 + len(GRASP_FIELDS) * NUM_GRASPS + 2 * NUM_FINGERS * self.n_segments + len(self.extras)

    @property
    def blocks(self) -> dict[str, slice]:
        """``wrist``, ``grasps``, ``kappa``, ``tau`` and ``extras`` as slices of the vector."""
        g0 = 3 + len(GRASP_FIELDS) * NUM_GRASPS
        n = NUM_FINGERS * self.n_segments
        return {"wrist": slice(0, 3), "grasps": slice(3, g0), "kappa": slice(g0, g0 + n), "tau": slice(g0 + n, g0 + 2 * n),
                "extras": slice(g0 + 2 * n, self.dim)}

    def index(self, name: str) -> int:
        """The slot of ``name`` (e.g. ``grasp0_yaw``)."""
        try:
            return self.names().index(name)
        except ValueError:
            raise ValueError(f"no observation slot {name!r} in the {self.kind!r} layout") from None

    def finger_indices(self, finger: int) -> np.ndarray:
        """The κ and τ slots of one finger."""
        if not 0 <= finger < NUM_FINGERS:
            raise ValueError(f"finger must be in 0..{NUM_FINGERS - 1}, got {finger}")
        b, n = self.blocks, self.n_segments
        k0, t0 = b["kappa"].start + finger * n, b["tau"].start + finger * n
        return np.concatenate([np.arange(k0, k0 + n), np.arange(t0, t0 + n)])

    def shared_indices(self) -> np.ndarray:
        """Everything that is not one finger's κ/τ: wrist, grasps and extras (the multi-agent env's shared part)."""
        b = self.blocks
        return np.concatenate([np.arange(0, b["kappa"].start), np.arange(b["extras"].start, self.dim)])

    def kt_indices(self) -> np.ndarray:
        """All κ and τ slots."""
        b = self.blocks
        return np.arange(b["kappa"].start, b["tau"].stop)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-slot (low, high): positions within ±1 m, wrist yaw ±π, grasp yaw [0, π], Q [0, 1], κ/τ ±200 1/m,
        heights [0, 1] m, phase [0, 1]; feedback: the action's [−1, 1], lift ±1 m, tip distance [0, 1] m."""
        low = [-1.0, -1.0, -math.pi] + [-1.0, -1.0, 0.0, 0.0] * NUM_GRASPS
        high = [1.0, 1.0, math.pi] + [1.0, 1.0, math.pi, 1.0] * NUM_GRASPS
        n = 2 * NUM_FINGERS * self.n_segments
        fb = len(FEEDBACK_SLOTS) if self.kind == "feedback" else 0
        k = len(self.extras) - fb
        low += [-KT_CLIP] * n + [0.0] * k + [-1.0] * (fb - 1) + [0.0] * min(fb, 1)
        high += [KT_CLIP] * n + [1.0] * k + [1.0] * fb
        return np.array(low, np.float32), np.array(high, np.float32)


GRASP_FIELDS = ("x", "y", "yaw", "q")  # per grasp in S (paper Eq. 6-7: G = [(x, y), φ, Q])


def observation_names(n_segments: int = 10, observe_phase: bool = False) -> list[str]:
    """The slot names of the ``paper`` layout (with the phase if asked): :meth:`ObservationLayout.names`."""
    return ObservationLayout(n_segments, "paper", observe_phase).names()


def observation_bounds(n_segments: int = 10, observe_phase: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the ``paper`` layout (with the phase if asked): :meth:`ObservationLayout.bounds`."""
    return ObservationLayout(n_segments, "paper", observe_phase).bounds()


def make_planner(name: str):
    """Construct a planner by name ('ggcnn' or 'geometric')."""
    if name == "ggcnn":
        from multifinger.vision.planner import GGCNNPlanner

        # one thread: a convolution's float result may depend on the thread count, and an episode must not
        # depend on the process it runs in (plan() is timed at one thread: docs/vision.md)
        return GGCNNPlanner(num_threads=1)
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
        self.layout = ObservationLayout.of(self.config)
        self.obs_dim = self.layout.dim
        self._observe_heights = self.layout.kind in ("full", "feedback")  # read once: observation() runs every step
        self._observe_phase = "episode_phase" in self.layout.extras
        self._feedback = np.zeros(len(FEEDBACK_SLOTS) if self.layout.kind == "feedback" else 0)  # of the last attempt
        self._records_decisions = self.config.action_mode == "episode"  # each step is a grasp decision to record
        self.t = 0
        self.grasps: list = []
        self.grasp_array = np.zeros((NUM_GRASPS, 4), np.float32)
        self.max_lift_m = 0.0
        self.decisions: list[dict] = []  # each decision of a per-episode action map (one per attempt), for the record
        self.action_map = make_action_map(self.config)
        self.steps_per_episode = self.action_map.steps_per_episode()

    # ------------------------------------------------------------------ action map (actions.py)
    def action_to_command(self, action) -> tuple[float, float, np.ndarray]:
        """(h m, φ rad, F rad) of a normalised action at the current step (per-step action modes only)."""
        if not hasattr(self.action_map, "to_command"):
            raise ValueError(f"action_mode={self.config.action_mode!r} chooses grasp parameters, not (h, φ, F) commands")
        return self.action_map.to_command(self.action_map.validate(action), self.t)

    def command_to_action(self, h_m: float, phi_rad: float, fingers) -> np.ndarray:
        """Inverse of :meth:`action_to_command` (for scripted policies and tests; absolute mode only)."""
        if self.config.action_mode != "absolute":
            raise ValueError(f"command_to_action inverts the absolute map only, not action_mode={self.config.action_mode!r}")
        return self.action_map.to_action(h_m, phi_rad, fingers)

    # ------------------------------------------------------------------ episode
    def reset(self, object_id: int, seed: int | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode on ``object_id``: settle, one image, plan, wrist over the best grasp."""
        sc, clock = self.scene, time.perf_counter
        self.t, self.max_lift_m, self.grasps, self.decisions = 0, 0.0, [], []
        self._feedback[:] = 0.0
        t0 = clock()
        sc.reset(object_id, seed=seed)
        t1 = clock()
        look = self._look_and_plan()
        # wall-clock of the reset's phases (for `multifinger bench episode`; nothing in an episode reads them)
        self.reset_phase_s = {"build": sc.build_s, "settle": t1 - t0 - sc.build_s, **look}
        return self.observation(), self.info()

    def _look_and_plan(self) -> dict:
        """From the capture pose: one image, the plan, the wrist to the action map's start pose; returns the
        wall-clock of each part."""
        sc, clock = self.scene, time.perf_counter
        t1 = clock()
        self.frame = sc.capture()
        t2 = clock()
        self.grasps = list(self.planner.plan(self.frame, NUM_GRASPS))[:NUM_GRASPS]
        t3 = clock()
        self.grasp_array[:] = 0.0
        for i, g in enumerate(self.grasps):
            self.grasp_array[i] = (g.x_m, g.y_m, g.yaw_rad, min(max(g.quality, 0.0), 1.0))  # Q clipped to [0, 1]
        gx, gy, yaw = self.action_map.start_pose(self)
        self.wrist_xy = (float(gx), float(gy))
        sc.move_wrist(gx, gy, self.config.scene.wrist_height_max_m, yaw, timeout_s=3.0)
        return {"capture": t2 - t1, "plan": t3 - t2, "approach": clock() - t3}

    def look_again(self) -> None:
        """A re-grasp after a failed attempt (ours): open the fingers wide to let go, back to the capture pose with
        the fingers at rest, wait for the object to come to rest (its height there becomes the rest height that the
        lift is measured from), then a new image, plan and start pose, as at the reset."""
        sc = self.scene
        sc.command_fingers([self.config.release_command_rad] * NUM_FINGERS)
        sc.advance(RELEASE_S)
        x, y = sc.config.pick_centre_m
        sc.command_fingers([0.0] * NUM_FINGERS)
        sc.move_wrist(x, y, sc.config.capture_height_m, 0.0, timeout_s=3.0)
        sc.settle_object(max_time_s=REST_MAX_S)
        self._look_and_plan()

    def apply_command(self, h_m: float, phi_rad: float, fingers, duration_s: float | None = None,
                      speed_mps: float | None = None) -> None:
        """Send (h, φ, F) at the episode's wrist XY and simulate one action period."""
        self.scene.command_wrist(self.wrist_xy[0], self.wrist_xy[1], h_m, phi_rad, speed_mps)
        self.scene.command_fingers(fingers)
        self.scene.advance(self.config.action_duration_s if duration_s is None else duration_s)
        self.max_lift_m = max(self.max_lift_m, self.scene.lift_height_m())

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Apply one normalised action through the action map; returns (obs, reward, terminated, truncated, info)."""
        a = self.action_map.validate(action)
        if self._records_decisions:  # a grasp decision: kept for the episode's record
            self.decisions.append({"observation": [float(v) for v in self.observation()], "action": [float(v) for v in a]})
        self.action_map.apply(self, a)
        self.t += 1
        if self._records_decisions:  # what Eq. 9 needs, so any reward setting can be recomputed from the record
            self.decisions[-1].update(tip_positions_m=self.scene.tip_positions().tolist(),
                                      object_centre_m=self.scene.object_state().centre_m.tolist(),
                                      lift_height_m=self.scene.lift_height_m())
            if len(self._feedback):  # what the next decision is told of this attempt
                d = self.decisions[-1]
                self._feedback[:] = attempt_feedback(a, d["lift_height_m"], d["tip_positions_m"], d["object_centre_m"])
        truncated = self.action_map.episode_over(self)
        terms = self.reward_terms()
        if self._records_decisions:
            terms = decision_reward(terms, ends_episode=truncated)
        info = self.info()
        info["tip_proximity"] = list(terms.tip_proximity)  # each finger's distance term of Eq. 9 (decomposed rewards)
        if not truncated:
            self.action_map.between_steps(self)
        return self.observation(), float(terms.total), False, truncated, info

    def lifted_to_freeze(self) -> bool:
        """Whether the object is at least ``freeze_lift_m`` (5 cm) above its rest height."""
        return self.scene.lift_height_m() >= self.config.freeze_lift_m

    def should_freeze(self) -> bool:
        """The paper's test-time freeze rule: object 5 cm up, or the step budget spent."""
        return self.lifted_to_freeze() or self.t >= self.steps_per_episode

    # ------------------------------------------------------------------ observation and reward
    def observation(self) -> np.ndarray:
        """The observation vector (layout: :class:`ObservationLayout`, S of Eq. 7 by default)."""
        pos, yaw = self.scene.wrist_pose()
        kappa, tau = self.scene.curvature_torsion()
        parts = [
            np.clip([pos[0], pos[1]], -1.0, 1.0), [yaw],
            self.grasp_array.reshape(-1),
            np.clip(kappa, -KT_CLIP, KT_CLIP).reshape(-1),
            np.clip(tau, -KT_CLIP, KT_CLIP).reshape(-1),
        ]
        if self._observe_heights:
            z = np.zeros(NUM_GRASPS)
            z[: len(self.grasps)] = [g.z_m for g in self.grasps]
            parts += [[pos[2]], np.clip(z, 0.0, 1.0)]
        if self._observe_phase:
            parts.append([min(self.t / self.steps_per_episode, 1.0)])
        parts.append(self._feedback)
        return np.concatenate(parts).astype(np.float32)

    def observation_safe(self) -> np.ndarray:
        """The observation, with non-finite slots zeroed (after a physics divergence)."""
        return np.nan_to_num(self.observation(), nan=0.0, posinf=KT_CLIP, neginf=-KT_CLIP)

    def success_reward(self, success: bool) -> float:
        """The reward added when an episode's scripted place succeeds: :func:`success_reward`."""
        return success_reward(self.config, success)

    def reward(self) -> float:
        """Eq. 9 at the current state."""
        return float(self.reward_terms().total)

    def reward_terms(self):
        """Eq. 9's terms at the current state (:class:`multifinger.reward.RewardTerms`, each tip's share included)."""
        return reward_terms(self.scene.tip_positions(), self.scene.object_state().centre_m,
                            self.scene.lift_height_m(), self.config.reward)

    def info(self) -> dict:
        """Per-step diagnostics."""
        return {"object_id": int(self.scene.object_entry.object_id), "lift_height_m": self.scene.lift_height_m(),
                "max_lift_m": self.max_lift_m, "step": self.t, "num_grasps": len(self.grasps)}

    def run_synergy(self, synergy: SynergyConfig | None = None, yaw_rad: float | None = None, commands=None) -> None:
        """The scripted grasp phase of the synergy (the baseline of Sec. V): over the object's centre, the best
        grasp's yaw (0 without grasps), descend, close, lift to the top of the height range at the carry speed.

        ``yaw_rad`` and ``commands`` (one per finger) replace the best grasp's yaw and the common command.
        """
        syn = synergy or self.config.synergy
        sc, cfg = self.scene, self.config.scene
        centre = sc.object_state().centre_m
        if yaw_rad is None:
            yaw_rad = grasp_to_wrist_yaw(self.grasps[0].yaw_rad) if self.grasps else 0.0
        self.wrist_xy = (float(centre[0]), float(centre[1]))
        synergy_close_and_lift(sc, self.wrist_xy[0], self.wrist_xy[1], yaw_rad, syn, commands,
                               approach_h_m=cfg.wrist_height_max_m, lift_to_m=cfg.wrist_height_max_m,
                               lift_speed_mps=self.config.carry_speed_mps)
        self.max_lift_m = max(self.max_lift_m, sc.lift_height_m())

    # ------------------------------------------------------------------ the protocol episode
    def run_protocol(self, object_id: int, seed: int, grasp_phase: Callable[["PickPlaceTask"], None]) -> dict:
        """One episode of the paper's test protocol (Sec. V): reset, ``grasp_phase(self)``, scripted place, judge.

        ``grasp_phase`` runs until the action is frozen (a scripted synergy, or a policy stepping
        :meth:`step` until :meth:`should_freeze`).  A physics divergence anywhere — reset, grasp phase or
        place — ends the episode with reason :data:`PHYSICS_ERROR` (message in ``"error"``).  The record's
        fields depend only on (config, object, seed, policy): the scene is rebuilt at every reset.  With the
        per-episode action map (``episode``) the record also holds each decision as a transition (the
        observation, the action, and the tips, object centre and lift that Eq. 9 is computed from), so recorded
        episodes serve as prior data for any reward setting: ``"transition"`` with one attempt per episode,
        ``"transitions"`` (one per attempt made, in order) with more.
        """
        error = ""
        try:
            self.reset(object_id, seed=seed)
            grasp_phase(self)
        except PhysicsDivergenceError as exc:
            success, reason, error = False, PHYSICS_ERROR, str(exc)
        else:
            success, reason, error = self.finish()
        final = None
        if self.scene.object_body is not None:
            pos = self.scene.object_state().position_m
            final = [float(v) for v in pos] if np.all(np.isfinite(pos)) else None
        # full float precision (JSON keeps every bit): equal records mean bit-equal physics, not just equal rounding
        rec = {"object_id": int(object_id), "seed": int(seed), "success": bool(success), "reason": reason,
               "error": error, "max_lift_m": float(self.max_lift_m), "final_object_position_m": final,
               "agent_steps": int(self.t), "num_grasps": len(self.grasps), "sim_time_s": round(self.scene.sim_time_s, 3)}
        if self.decisions:  # per-episode action maps: each decision as a transition (prior data)
            tr = [{"layout": self.layout.kind, **d} for d in self.decisions]
            if self.steps_per_episode == 1:
                rec["transition"] = tr[0]
            else:
                rec["transitions"] = tr
        return rec

    def finish(self) -> tuple[bool, str, str]:
        """The end of a protocol episode: scripted place and judgement → (success, reason, error message).

        A divergence during the place gives ``(False, PHYSICS_ERROR, message)``: the episode is over
        either way, and the next :meth:`reset` rebuilds a clean world.
        """
        try:
            success, reason = self.place()
        except PhysicsDivergenceError as exc:
            return False, PHYSICS_ERROR, str(exc)
        return success, reason, ""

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
        sc.advance(RELEASE_S)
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


def record_decisions(record: dict) -> list[dict]:
    """The decisions (transitions) that an episode's record holds, in order: none for a per-step policy, one for a
    one-attempt episode of the per-episode map, one per attempt made with more (:meth:`PickPlaceTask.run_protocol`)."""
    if record.get("transition") is not None:
        return [record["transition"]]
    return list(record.get("transitions") or [])


def decision_reward(terms: RewardTerms, ends_episode: bool) -> RewardTerms:
    """What a decision of the per-episode action map is paid of Eq. 9's terms (ours): all of them on the decision
    that ends the episode, none on an attempt that another attempt follows, so that Eq. 9 is paid once per
    episode whatever the number of attempts (its nearly constant distance term, paid after every attempt, would
    reward failing; docs/learning.md, "Action maps")."""
    if ends_episode:
        return terms
    return RewardTerms(proximity=0.0, lift=0.0, tip_proximity=tuple(0.0 for _ in terms.tip_proximity))


def success_reward(config: TaskConfig, success: bool) -> float:
    """The reward added to the last step of an episode whose scripted place succeeds (``success_bonus``; 0 = Eq. 9 only)."""
    return config.success_bonus * float(success)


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
