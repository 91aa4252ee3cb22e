"""Action maps: how a normalised action a ∈ [-1, 1]^d becomes the scene's commands, one class per mode.

``TaskConfig.action_mode`` picks one (:func:`make_action_map`); the task validates every action through it
(shape, finiteness; values outside [-1, 1] are clipped) and lets it drive the scene:

* ``absolute`` — the paper's Eq. 8, every 0.1 s step: A = [h, φ, f_1..f_4] mapped linearly onto
  h ∈ [11, 20] cm, φ ∈ [0, π/2], f_i ∈ the finger command range;
* ``residual`` (ours) — every step, a perturbation of the synergy replayed on a fixed clock
  (:class:`ResidualConfig`; a = 0 is the synergy);
* ``episode`` (ours) — one decision per episode: the grasp parameters (yaw offset from the best grasp,
  palm height, closing time, a closing command per finger) that the scripted descend–close–lift then
  executes (:class:`EpisodeActionConfig`; a = 0 is the synergy).  An episode is a single agent step, so
  exploring cannot shake a held object loose — a contextual bandit over the synergy's parameters, the
  way PyBullet's diverse-object grasping env scripts its lift after the agent's choice.

The synergy itself (paper Sec. V) is :class:`SynergyConfig` with :func:`synergy_close_and_lift`, the one
implementation used by the baseline policy, the residual base, the per-episode mode and the lift test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from multifinger.config import SceneConfig
from multifinger.gripper import NUM_FINGERS

if TYPE_CHECKING:  # the task owns an action map; the map only drives the task it is given
    from multifinger.scene import GraspScene
    from multifinger.task import PickPlaceTask, TaskConfig

ACTION_MODES = ("absolute", "residual", "episode")


def _finite(owner: str, name: str, v) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{owner}.{name} must be a finite number, got {v!r}")


# ------------------------------------------------------------------ the synergy (paper Sec. V)
@dataclass(frozen=True)
class SynergyConfig:
    """The baseline grasp synergy of Sec. V: over the object's centre, the best grasp's yaw, all fingers close.

    The palm base goes ``finger_reach_m`` above the object's centre (clipped to Eq. 8's height range),
    the four fingers get ``close_command_rad`` for ``close_time_s``, and the wrist lifts.
    """

    close_command_rad: float = 0.2  # paper Sec. V: the baseline closes with F = [0.2]*4
    finger_reach_m: float = 0.08  # ours: palm base to the closed tips of a free finger at F = 0.2 (docs/physics.md)
    close_time_s: float = 1.0  # ours: the paper does not give the closing time

    def __post_init__(self) -> None:
        for name in ("close_command_rad", "finger_reach_m", "close_time_s"):
            _finite("SynergyConfig", name, getattr(self, name))
        if self.finger_reach_m < 0 or self.close_time_s < 0:
            raise ValueError(f"SynergyConfig.finger_reach_m and close_time_s must be >= 0, got "
                             f"{self.finger_reach_m}, {self.close_time_s}")


def grasp_to_wrist_yaw(closing_axis_yaw_rad: float) -> float:
    """Gripper yaw in [0, π/2) putting fingers 0 and 2 on the grasp's closing axis (square symmetry)."""
    return float(np.mod(closing_axis_yaw_rad - math.pi / 4, math.pi / 2))


def synergy_height_m(centre_z_m: float, synergy: SynergyConfig, scene: SceneConfig) -> float:
    """The synergy's palm height: ``finger_reach_m`` above the object's centre, clipped to Eq. 8's range."""
    return float(np.clip(centre_z_m + synergy.finger_reach_m, scene.wrist_height_min_m, scene.wrist_height_max_m))


def synergy_close_and_lift(scene: "GraspScene", x_m: float, y_m: float, yaw_rad: float, synergy: SynergyConfig,
                           commands=None, *, approach_h_m: float, lift_to_m: float | None = None,
                           lift_by_m: float | None = None, lift_speed_mps: float | None = None) -> float:
    """The synergy's motions over (x, y): arrive at ``approach_h_m``, descend to the synergy height, close, lift —
    to the height ``lift_to_m`` or by ``lift_by_m`` above the closing height (exactly one).  Returns the closing height.

    ``commands`` (4 values) replaces the synergy's common closing command with one per finger.
    """
    if (lift_to_m is None) == (lift_by_m is None):
        raise ValueError(f"give exactly one of lift_to_m and lift_by_m, got {lift_to_m} and {lift_by_m}")
    h = synergy_height_m(float(scene.object_state().centre_m[2]), synergy, scene.config)
    scene.move_wrist(x_m, y_m, approach_h_m, yaw_rad)
    scene.move_wrist(x_m, y_m, h, yaw_rad)
    scene.command_fingers([synergy.close_command_rad] * NUM_FINGERS if commands is None else commands)
    scene.advance(synergy.close_time_s)
    scene.move_wrist(x_m, y_m, h + lift_by_m if lift_to_m is None else lift_to_m, yaw_rad, speed_mps=lift_speed_mps)
    return h


# ------------------------------------------------------------------ configs of the maps
@dataclass(frozen=True)
class ResidualConfig:
    """The residual action map (ours, not the paper's): the action perturbs the synergy.

    Step ``t`` of an episode has a *base* command that replays the synergy (``TaskConfig.synergy``) on a
    fixed clock — descend to its height with the fingers open, close with its command, lift to the top
    of the height range — and a ∈ [−1, 1]^6 moves it: h = base + a0·``h_range_m`` (descend/close; ignored
    while lifting), φ = base yaw + a1·``phi_range_rad``, f_i = F + a_{2+i}·``finger_range_rad`` (close/lift;
    the fingers stay open during the descent).  a = 0 is the synergy.  Results: docs/results/sac-variants.md.
    """

    descend_steps: int = 8  # ours: 0.8 s at 0.1 s/step covers the ≤ 9 cm descent at 0.5 m/s²
    close_steps: int = 10  # ours: the synergy's 1 s closing time
    open_command_rad: float = 0.0  # ours: the fingers' rest command during the descent
    lift_speed_mps: float = 0.10  # the synergy's lift speed (TaskConfig.carry_speed_mps)
    h_range_m: float = 0.03  # ours: ±3 cm on the synergy's height
    phi_range_rad: float = 0.3  # ours: ±0.3 rad (±17°) on the best grasp's wrist yaw
    finger_range_rad: float = 0.2  # ours: F = 0.2 ± 0.2, i.e. [0, 0.4] (the command range's upper half)
    base_xy: str = "object_centre"  # "object_centre" (the synergy's) or "grasp" (the best grasp's, as Eq. 8)
    latch_pose: bool = True  # ours: h and φ keep the last descent step's values once the fingers close

    def __post_init__(self) -> None:
        if self.descend_steps < 0 or self.close_steps < 0:
            raise ValueError(f"descend_steps and close_steps must be >= 0, got {self.descend_steps}, {self.close_steps}")
        for name in ("h_range_m", "phi_range_rad", "finger_range_rad", "lift_speed_mps"):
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
class EpisodeActionConfig:
    """The per-episode action map (ours): a ∈ [−1, 1]^7 = [yaw, reach, close time, f_1..f_4], a = 0 the centre.

    yaw = best grasp's wrist yaw + a0·``yaw_range_rad``; palm reach above the object's centre =
    synergy reach + a1·``reach_range_m``; closing time = centre time · 2^(a2·``close_time_log2_range``);
    f_i = centre F_i + a_{3+i}·``finger_range_rad`` (clipped to the command range).  The centre is the
    synergy (``centre_close_time_s`` and ``centre_commands_rad`` unset), or another grasp of the same family
    (e.g. the best fixed variant of the grasp ceiling on the train objects).  The defaults span what the
    grasp-ceiling grid measures: reach 5–11 cm, 0.5–2 s, F ∈ [0, 0.4].
    """

    yaw_range_rad: float = math.pi / 4  # ours: ±45°, every yaw of the square hand (π/2 symmetry)
    reach_range_m: float = 0.03  # ours: ±3 cm on the synergy's 8 cm
    close_time_log2_range: float = 1.0  # ours: ×/÷ 2 on the centre's closing time
    finger_range_rad: float = 0.2  # ours: F = 0.2 ± 0.2
    centre_close_time_s: float | None = None  # ours: closing time at a2 = 0; None = the synergy's
    centre_commands_rad: tuple[float, float, float, float] | None = None  # ours: F_i at a = 0; None = the synergy's F
    attempts: int = 1  # ours (the paper's synergy makes one): decisions per episode; after an attempt that leaves
    #                    the object below the freeze height, let go, look again, plan again, decide again

    def __post_init__(self) -> None:
        if isinstance(self.attempts, bool) or not isinstance(self.attempts, int) or self.attempts < 1:
            raise ValueError(f"EpisodeActionConfig.attempts must be an integer >= 1, got {self.attempts!r}")
        for name in ("yaw_range_rad", "reach_range_m", "close_time_log2_range", "finger_range_rad"):
            v = getattr(self, name)
            _finite("EpisodeActionConfig", name, v)
            if v < 0:
                raise ValueError(f"EpisodeActionConfig.{name} must be >= 0, got {v}")
        if self.centre_close_time_s is not None:
            _finite("EpisodeActionConfig", "centre_close_time_s", self.centre_close_time_s)
            if self.centre_close_time_s <= 0:
                raise ValueError(f"EpisodeActionConfig.centre_close_time_s must be > 0, got {self.centre_close_time_s}")
        if self.centre_commands_rad is not None:
            c = tuple(self.centre_commands_rad)
            if len(c) != NUM_FINGERS:
                raise ValueError(f"EpisodeActionConfig.centre_commands_rad needs {NUM_FINGERS} commands, got {list(c)}")
            for v in c:
                _finite("EpisodeActionConfig", "centre_commands_rad", v)


# ------------------------------------------------------------------ the maps
class ActionMap:
    """Validates normalised actions and turns them into the scene's commands; one instance per task."""

    mode = ""
    names: tuple[str, ...] = ()

    def __init__(self, config: "TaskConfig") -> None:
        self.config = config

    @property
    def dim(self) -> int:
        """Length of the action vector."""
        return len(self.names)

    def steps_per_episode(self) -> int:
        """Agent steps in one episode (at most)."""
        return self.config.max_steps

    def episode_over(self, task: "PickPlaceTask") -> bool:
        """Whether the episode's agent steps are over after the step just taken: the step budget is spent."""
        return task.t >= self.steps_per_episode()

    def between_steps(self, task: "PickPlaceTask") -> None:
        """What the scene does after a step when the episode goes on (nothing: the next step continues from here)."""

    def validate(self, action) -> np.ndarray:
        """The action as float64, clipped to [-1, 1]; a wrong shape or a non-finite value raises."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self.dim,):
            raise ValueError(f"action must have shape ({self.dim},) = [{', '.join(self.names)}], got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a.tolist()}")
        return np.clip(a, -1.0, 1.0)

    def start_pose(self, task: "PickPlaceTask") -> tuple[float, float, float]:
        """Where the wrist waits after the capture: over the best grasp (x, y) with its yaw (Sec. IV)."""
        if task.grasps:
            g = task.grasps[0]
            return float(g.x_m), float(g.y_m), grasp_to_wrist_yaw(g.yaw_rad)
        x, y = task.config.scene.pick_centre_m  # nothing graspable seen: stay over the capture point
        return float(x), float(y), 0.0

    def apply(self, task: "PickPlaceTask", a: np.ndarray) -> None:
        """Drive the scene for one agent step with the validated action ``a``."""
        raise NotImplementedError


class AbsoluteMap(ActionMap):
    """Eq. 8: h ∈ [11, 20] cm, φ ∈ [0, π/2], f_i ∈ the command range, each linear in a.

    With ``TaskConfig.phi_residual_rad`` = R (ours), φ = the best grasp's wrist yaw + a1·R instead, clipped to
    [0, π/2] (the yaw is 0 when nothing was planned).
    """

    mode = "absolute"
    names = ("h", "phi") + tuple(f"f{i}" for i in range(NUM_FINGERS))

    def __init__(self, config: "TaskConfig") -> None:
        super().__init__(config)
        self.base_yaw_rad = 0.0  # the best grasp's wrist yaw, φ's centre with phi_residual_rad (set each episode)

    def start_pose(self, task: "PickPlaceTask") -> tuple[float, float, float]:
        """Over the best grasp with its yaw, which is also φ's centre with ``phi_residual_rad``."""
        pose = super().start_pose(task)
        self.base_yaw_rad = pose[2]
        return pose

    def to_command(self, a: np.ndarray, step: int = 0) -> tuple[float, float, np.ndarray]:
        """(h m, φ rad, F rad) of a validated action (the same at every step)."""
        sc = self.config.scene
        h = sc.wrist_height_min_m + 0.5 * (a[0] + 1.0) * (sc.wrist_height_max_m - sc.wrist_height_min_m)
        r = self.config.phi_residual_rad
        if r is None:
            phi = 0.5 * (a[1] + 1.0) * (math.pi / 2)  # paper Eq. 8: φ in [0, π/2]
        else:
            phi = float(np.clip(self.base_yaw_rad + a[1] * r, 0.0, math.pi / 2))
        g = sc.gripper
        f = g.command_min_rad + 0.5 * (a[2:] + 1.0) * (g.command_max_rad - g.command_min_rad)
        return float(h), float(phi), f

    def to_action(self, h_m: float, phi_rad: float, fingers) -> np.ndarray:
        """The inverse of :meth:`to_command` (for scripted policies and tests)."""
        sc = self.config.scene
        g = sc.gripper
        a0 = 2.0 * (h_m - sc.wrist_height_min_m) / (sc.wrist_height_max_m - sc.wrist_height_min_m) - 1.0
        r = self.config.phi_residual_rad
        a1 = 2.0 * phi_rad / (math.pi / 2) - 1.0 if r is None else (phi_rad - self.base_yaw_rad) / r
        af = 2.0 * (np.asarray(fingers, float) - g.command_min_rad) / (g.command_max_rad - g.command_min_rad) - 1.0
        return np.concatenate([[a0, a1], af]).astype(np.float32)

    def apply(self, task: "PickPlaceTask", a: np.ndarray) -> None:
        """Hold (h, φ, F) for one action period."""
        task.apply_command(*self.to_command(a))


class ResidualMap(AbsoluteMap):
    """The synergy on a fixed clock, perturbed by a (:class:`ResidualConfig`)."""

    mode = "residual"

    def __init__(self, config: "TaskConfig") -> None:
        super().__init__(config)
        self.base_h_m = config.scene.wrist_height_max_m  # set at every episode's start
        self.base_yaw_rad = 0.0
        self._latched = (self.base_h_m, 0.0)  # (h, φ) kept from the descent

    def start_pose(self, task: "PickPlaceTask") -> tuple[float, float, float]:
        """The synergy's base for this episode: its XY (or the best grasp's), height and the best grasp's yaw."""
        gx, gy, yaw = super().start_pose(task)
        r, c = self.config.residual, task.scene.object_state().centre_m
        if r.base_xy == "object_centre":
            gx, gy = float(c[0]), float(c[1])
        self.base_h_m = synergy_height_m(c[2], self.config.synergy, self.config.scene)
        self.base_yaw_rad = float(yaw)
        self._latched = (self.base_h_m, self.base_yaw_rad)
        return gx, gy, yaw

    def to_command(self, a: np.ndarray, step: int = 0) -> tuple[float, float, np.ndarray]:
        """(h, φ, F) of a validated action at the episode's 0-based step ``step``."""
        r, sc = self.config.residual, self.config.scene
        g = sc.gripper
        phase = r.phase(step)
        if phase == "descend" or not r.latch_pose:
            self._latched = (float(np.clip(self.base_h_m + a[0] * r.h_range_m, sc.wrist_height_min_m,
                                           sc.wrist_height_max_m)), self.base_yaw_rad + float(a[1]) * r.phi_range_rad)
        h, phi = self._latched
        if phase == "lift":
            h = sc.wrist_height_max_m
        if phase == "descend":
            f = np.full(NUM_FINGERS, r.open_command_rad)
        else:
            f = np.clip(self.config.synergy.close_command_rad + a[2:] * r.finger_range_rad, g.command_min_rad,
                        g.command_max_rad)
        return float(h), float(phi), f

    def to_action(self, h_m: float, phi_rad: float, fingers) -> np.ndarray:
        raise ValueError("the residual map has no inverse: its commands depend on the episode's clock")

    def apply(self, task: "PickPlaceTask", a: np.ndarray) -> None:
        """One step of the clocked synergy, perturbed by ``a``; the lift runs at the synergy's speed."""
        lifting = self.config.residual.phase(task.t) == "lift"
        task.apply_command(*self.to_command(a, task.t), speed_mps=self.config.residual.lift_speed_mps if lifting else None)


class EpisodeMap(ActionMap):
    """One decision per grasp attempt: the synergy's parameters, executed by the scripted descend–close–lift.

    With ``EpisodeActionConfig.attempts`` = 1 (the default) an episode is one decision.  With more, an attempt
    after which the object is below the freeze height (``TaskConfig.freeze_lift_m``) is followed by a re-grasp
    (:meth:`multifinger.task.PickPlaceTask.look_again`: let go, back to the capture pose, a new image and plan)
    and another decision, until an attempt holds the object up or the attempts are spent.
    """

    mode = "episode"
    names = ("yaw", "reach", "close_time") + tuple(f"f{i}" for i in range(NUM_FINGERS))

    def steps_per_episode(self) -> int:
        """One agent step per attempt: each is a whole grasp phase."""
        return self.config.episode_action.attempts

    def episode_over(self, task: "PickPlaceTask") -> bool:
        """Over once an attempt holds the object at the freeze height, or the attempts are spent."""
        return task.lifted_to_freeze() or task.t >= self.steps_per_episode()

    def between_steps(self, task: "PickPlaceTask") -> None:
        """After a failed attempt: let go, look and plan again (the next decision sees the new plan)."""
        task.look_again()

    def grasp_parameters(self, task: "PickPlaceTask", a: np.ndarray) -> tuple[float, SynergyConfig, np.ndarray]:
        """(wrist yaw rad, the synergy's height and time, per-finger commands rad) of a validated action."""
        yaw0 = grasp_to_wrist_yaw(task.grasps[0].yaw_rad) if task.grasps else 0.0
        yaw, reach, close_time, f = self.parameters(a)
        params = SynergyConfig(close_command_rad=self.config.synergy.close_command_rad, finger_reach_m=reach,
                               close_time_s=close_time)
        return yaw0 + yaw, params, f

    def parameters(self, a: np.ndarray) -> tuple[float, float, float, np.ndarray]:
        """(yaw offset from the best grasp's wrist yaw rad, palm reach m, closing time s, per-finger commands rad) of
        a validated action: what :meth:`apply` executes, independent of the episode (:meth:`to_action` inverts it)."""
        e, syn, g = self.config.episode_action, self.config.synergy, self.config.scene.gripper
        f = np.clip(self._centre_commands() + a[3:] * e.finger_range_rad, g.command_min_rad, g.command_max_rad)
        return (float(a[0]) * e.yaw_range_rad, syn.finger_reach_m + float(a[1]) * e.reach_range_m,
                self._centre_time() * 2.0 ** (float(a[2]) * e.close_time_log2_range), f)

    def _centre_commands(self):
        """F_i at a = 0: the synergy's one command (a float), or the configured four (an array)."""
        c = self.config.episode_action.centre_commands_rad
        return self.config.synergy.close_command_rad if c is None else np.asarray(c, float)

    def _centre_time(self) -> float:
        """The closing time at a = 0 (s)."""
        t = self.config.episode_action.centre_close_time_s
        return self.config.synergy.close_time_s if t is None else float(t)

    def to_action(self, yaw_offset_rad: float = 0.0, finger_reach_m: float | None = None,
                  close_time_s: float | None = None, commands=None) -> np.ndarray:
        """The action of given grasp parameters (the inverse of :meth:`parameters`; ``None`` = the synergy's own value,
        whatever the map's centre).

        A value outside the map's range raises ``ValueError`` naming it and the range.
        """
        e, syn = self.config.episode_action, self.config.synergy
        reach = syn.finger_reach_m if finger_reach_m is None else float(finger_reach_m)
        t = syn.close_time_s if close_time_s is None else float(close_time_s)
        f = np.full(NUM_FINGERS, syn.close_command_rad) if commands is None else np.asarray(commands, float)
        if f.shape != (NUM_FINGERS,) or t <= 0:
            raise ValueError(f"need {NUM_FINGERS} finger commands and a positive closing time, got {f.tolist()}, {t}")

        def unit(name: str, value: float, centre: float, half_range: float) -> float:
            if half_range == 0:
                if abs(value - centre) > 1e-12:
                    raise ValueError(f"{name} = {value} differs from {centre}, and the map's range for it is 0")
                return 0.0
            u = (value - centre) / half_range
            if abs(u) > 1 + 1e-6:  # float32 actions and commands carry ~1e-7 relative error
                raise ValueError(f"{name} = {value} lies outside the map's range [{centre - half_range}, "
                                 f"{centre + half_range}]")
            return float(np.clip(u, -1.0, 1.0))

        centre_f = np.broadcast_to(self._centre_commands(), (NUM_FINGERS,))
        a = [unit("yaw offset (rad)", yaw_offset_rad, 0.0, e.yaw_range_rad),
             unit("finger_reach_m", reach, syn.finger_reach_m, e.reach_range_m),
             unit("log2 of close_time_s / the centre's", math.log2(t / self._centre_time()), 0.0, e.close_time_log2_range)]
        a += [unit(f"finger {i} command (rad)", float(f[i]), float(centre_f[i]), e.finger_range_rad)
              for i in range(NUM_FINGERS)]
        return np.asarray(a, np.float32)

    def apply(self, task: "PickPlaceTask", a: np.ndarray) -> None:
        """Descend over the object's centre, close with the chosen commands, lift: the synergy with ``a``'s parameters."""
        yaw, params, f = self.grasp_parameters(task, a)
        task.run_synergy(params, yaw_rad=yaw, commands=f)


_MAPS = {m.mode: m for m in (AbsoluteMap, ResidualMap, EpisodeMap)}


def make_action_map(config: "TaskConfig") -> ActionMap:
    """The action map of ``config.action_mode``."""
    if config.action_mode not in _MAPS:
        raise ValueError(f"action_mode must be one of {list(ACTION_MODES)}, got {config.action_mode!r}")
    return _MAPS[config.action_mode](config)
