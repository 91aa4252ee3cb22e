"""The table-top pick-and-place scene: one class owns one PyBullet client and all the physics.

``GraspScene`` builds a table, the red target region, the TM5-700 arm with the soft gripper (one
multibody, written by :mod:`multifinger.urdf`), and loads one object per episode.  Both envs and
every scripted policy drive the scene through the same small API:

* :meth:`reset` — rebuild the world, drop an object at a seeded random pose, let it settle;
* :meth:`command_wrist` / :meth:`command_fingers` — the paper's commands (wrist x, y, h, phi; F);
* :meth:`step` / :meth:`advance` / :meth:`move_wrist` — simulate;
* read-outs — wrist pose, segment points, tip positions, object pose and centre, kappa/tau;
* :meth:`capture` — the wrist camera's RGB-D frame; :meth:`render_side_view` — a picture from beside the table;
* :attr:`step_callback` — an optional function called after every physics step (frame capture; off by default).

Every PyBullet call names this scene's client, so any number of scenes live in one process.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import pybullet as pb

from multifinger import objects as objects_mod
from multifinger.arm import HOME_JOINTS_RAD, TM5Arm, arm_description
from multifinger.camera import CameraFrame, CameraPose, render
from multifinger.config import SceneConfig
from multifinger.geometry import curvature_torsion
from multifinger.gripper import NUM_FINGERS, SoftGripper, gripper_description
from multifinger.urdf import robot_xml, write_cached

TABLE_HALF_EXTENTS_M = (0.6, 0.6, 0.025)  # ours: 1.2 m square table top, surface at z = 0
TABLE_CENTRE_XY_M = (0.35, 0.0)
OBJECT_ROLLING_FRICTION_M = 1e-4  # ours
OBJECT_SPINNING_FRICTION_M = 1e-3  # ours
TORSION_MIN_KAPPA = 1.5  # 1/m; ours: below it a finger piece is straight for torsion purposes


@contextlib.contextmanager
def _quiet_native_stdout():
    """Discard what native code writes to file descriptor 1 inside the block (Python's own output is flushed first)."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no usable descriptor 1: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class PhysicsDivergenceError(RuntimeError):
    """The simulation produced non-finite or runaway state, or the object left the workspace."""


@dataclass(frozen=True)
class ObjectState:
    """Pose and bookkeeping of the episode's object."""

    object_id: int
    position_m: np.ndarray
    orientation_xyzw: np.ndarray
    centre_m: np.ndarray  # centre of the mesh vertices' world bounding box: the "geometric centre" of Eq. 9
    aabb_min_m: np.ndarray
    aabb_max_m: np.ndarray


class GraspScene:
    """One PyBullet world: table, target region, TM5-700 + soft gripper, one object."""

    def __init__(self, config: SceneConfig | None = None, gui: bool = False) -> None:
        self.config = config or SceneConfig()
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        if self.client < 0:
            raise RuntimeError("could not connect to PyBullet (only one GUI client per process is allowed)")
        self._closed = False
        self.build_s = 0.0
        self.dt = self.config.physics.time_step_s
        self.object_body: int | None = None
        self.object_entry: objects_mod.ObjectEntry | None = None
        self.rest_height_m = 0.0
        # called with the scene after every physics step when set (e.g. to render frames of an episode); off by
        # default, and reading or rendering the scene in it leaves the physics as it would be without it
        self.step_callback: Callable[["GraspScene"], None] | None = None
        self._build_world()

    # ------------------------------------------------------------------ construction
    def _build_world(self) -> None:
        """Empty the client and build the table, target region and robot from scratch, arm at home.

        Every episode starts from this: ``resetSimulation`` drops every body, constraint, contact
        manifold and solver warm-start of the previous episode, and the bodies are created again in the
        same order, so an episode cannot depend on what the client simulated before (restoring a saved
        state does not clear Bullet's persistent contact caches, and a removed-and-reloaded object gets
        other ids and another place in the broadphase).
        """
        c = self.client
        pb.resetSimulation(physicsClientId=c)
        phys = self.config.physics
        pb.setGravity(0, 0, phys.gravity_mps2, physicsClientId=c)
        params = dict(fixedTimeStep=phys.time_step_s, numSolverIterations=int(phys.solver_iterations),
                      deterministicOverlappingPairs=int(phys.deterministic_overlapping_pairs), numSubSteps=0)
        if phys.dantzig_solver:
            params["constraintSolverType"] = pb.CONSTRAINT_SOLVER_LCP_DANTZIG
        with _quiet_native_stdout():  # Bullet prints two lines each time it (re)creates the Dantzig solver
            pb.setPhysicsEngineParameter(**params, physicsClientId=c)
        self._build_table()
        self._build_robot()
        self.sim_time_s = 0.0
        self.object_body = None
        self._go_home()

    def _build_table(self) -> None:
        c = self.client
        hx, hy, hz = TABLE_HALF_EXTENTS_M
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[hx, hy, hz], physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[hx, hy, hz], rgbaColor=[0.75, 0.65, 0.5, 1],
                                   physicsClientId=c)
        self.table = pb.createMultiBody(0, col, vis, [TABLE_CENTRE_XY_M[0], TABLE_CENTRE_XY_M[1], -hz],
                                        physicsClientId=c)
        # Bullet multiplies the two bodies' rolling/spinning coefficients: 1 here, the object's own value there
        pb.changeDynamics(self.table, -1, lateralFriction=0.8, restitution=0.0, rollingFriction=1.0,
                          spinningFriction=1.0, physicsClientId=c)
        t = self.config.target_half_size_m
        red = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[t, t, 0.0005], rgbaColor=[0.9, 0.05, 0.05, 1],
                                   physicsClientId=c)
        tx, ty = self.config.target_centre_m
        self.target_marker = pb.createMultiBody(0, -1, red, [tx, ty, 0.0005], physicsClientId=c)

    def _build_robot(self) -> None:
        cfg = self.config
        arm_links, arm_joints, flange = arm_description()
        grip_links, grip_joints = gripper_description(cfg.gripper, flange)
        path = write_cached(robot_xml("tm5_700_soft_gripper", arm_links + grip_links, arm_joints + grip_joints),
                            "tm5_soft_gripper")
        self.robot = pb.loadURDF(str(path), cfg.arm.base_position_m, useFixedBase=True,
                                 flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=self.client)
        names = {}
        for j in range(pb.getNumJoints(self.robot, physicsClientId=self.client)):
            info = pb.getJointInfo(self.robot, j, physicsClientId=self.client)
            names[info[12].decode()] = j  # child link name -> link index
            pb.setJointMotorControl2(self.robot, j, pb.VELOCITY_CONTROL, force=0.0, physicsClientId=self.client)
        arm_idx = [names[f"tm5_link{i}"] for i in range(1, 7)]
        n = cfg.gripper.segments_per_finger
        seg = np.array([[names[f"finger{f}_seg{k}"] for k in range(n)] for f in range(NUM_FINGERS)])
        tips = np.array([names[f"finger{f}_tip"] for f in range(NUM_FINGERS)])
        self.arm = TM5Arm(self.client, self.robot, arm_idx, names["palm"], cfg.arm)
        self.gripper = SoftGripper(self.client, self.robot, cfg.gripper, names["palm"], seg, tips)
        self.gripper.configure_contacts()
        # Bullet clamps multibody joint speeds to 100 rad/s by default, which would hide a divergence
        # from the speed check; lift the clamp well above the bound we check against.
        pb.changeDynamics(self.robot, -1, maxJointVelocity=10.0 * cfg.max_joint_speed_radps, physicsClientId=self.client)
        self._all_joint_ids = list(range(pb.getNumJoints(self.robot, physicsClientId=self.client)))

    def _go_home(self) -> None:
        cfg = self.config
        x, y = cfg.pick_centre_m
        q = self.arm.solve_ik(np.array([x, y, cfg.capture_height_m]), 0.0, seed=np.array(HOME_JOINTS_RAD))
        for _ in range(5):  # IK from a teleported seed converges in a few passes
            self.arm.reset_joints(q)
            q = self.arm.solve_ik(np.array([x, y, cfg.capture_height_m]), 0.0, seed=q)
        self.arm.reset_joints(q)
        self._q_cmd = q
        self.gripper.reset()
        self._wrist_target = np.array([x, y, cfg.capture_height_m, 0.0])
        self._wrist_setpoint = self._wrist_target.copy()
        self._wrist_dirty = False
        self._wrist_speed = self.config.arm.wrist_speed_mps
        self._wrist_vel = 0.0
        self._step_count = 0

    # ------------------------------------------------------------------ episode
    def reset(self, entry: "objects_mod.ObjectEntry | int", seed: int | None = None) -> ObjectState:
        """Rebuild the world, drop ``entry`` at a seeded random pose in the pick region, settle."""
        self._check_open()
        if isinstance(entry, (int, np.integer)):
            entry = objects_mod.get_entry(int(entry))
        t = time.perf_counter()
        self._build_world()
        self.build_s = time.perf_counter() - t  # wall-clock of the rebuild (read by the episode benchmark)
        rng = np.random.default_rng(seed)
        cfg = self.config
        xy = np.asarray(cfg.pick_centre_m) + rng.uniform(-cfg.pick_half_size_m, cfg.pick_half_size_m, 2)
        yaw = rng.uniform(-math.pi, math.pi)
        quat = pb.getQuaternionFromEuler([0.0, 0.0, yaw])
        body = objects_mod.load_object(self.client, entry, [xy[0], xy[1], 0.5], quat)
        self._object_vertices = objects_mod.mesh_vertices(entry)
        # a little rolling and spinning resistance (Bullet has none by default) stops objects rocking or
        # spinning in place on a single contact patch after they land
        pb.changeDynamics(body, -1, rollingFriction=OBJECT_ROLLING_FRICTION_M, spinningFriction=OBJECT_SPINNING_FRICTION_M,
                          physicsClientId=self.client)
        rot = np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
        z = -float((self._object_vertices @ rot.T)[:, 2].min()) + cfg.drop_height_m
        pb.resetBasePositionAndOrientation(body, [xy[0], xy[1], z], quat, physicsClientId=self.client)
        self.object_body, self.object_entry = body, entry
        self.advance(cfg.settle_time_s, check=False)
        self._wait_for_rest(cfg.settle_max_time_s, check=False)
        self._check_divergence()
        self.rest_height_m = float(self.object_state().position_m[2])
        self.initial_object_state = self.object_state()
        return self.initial_object_state

    def settle_object(self, max_time_s: float) -> None:
        """Simulate until the object is at rest (at most ``max_time_s``); its height there becomes the rest height
        that :meth:`lift_height_m` measures from (a re-grasp after the object was let go)."""
        self._wait_for_rest(self.sim_time_s + max_time_s)
        self.rest_height_m = float(self.object_state().position_m[2])

    def _wait_for_rest(self, until_s: float, check: bool = True) -> None:
        """Advance in 0.1 s samples until the object was at rest in 5 consecutive ones or the simulated time
        reaches ``until_s``."""
        calm = 0  # consecutive 0.1 s samples at rest: a rocking object passes through rest momentarily
        while self.sim_time_s < until_s - 1e-9 and calm < 5:
            calm = calm + 1 if self._object_at_rest() else 0
            self.advance(0.1, check=check)

    # ------------------------------------------------------------------ commands
    def command_wrist(self, x_m: float, y_m: float, h_m: float, yaw_rad: float, speed_mps: float | None = None) -> None:
        """Set the wrist target: palm-bottom position (x, y, height above the table) and yaw (rad).

        ``speed_mps`` overrides the Cartesian speed of the interpolated set-point for this motion.
        """
        if speed_mps is not None and not (math.isfinite(speed_mps) and speed_mps > 0):
            raise ValueError(f"speed_mps must be positive and finite, got {speed_mps}")
        self._wrist_speed = self.config.arm.wrist_speed_mps if speed_mps is None else float(speed_mps)
        vals = np.array([x_m, y_m, h_m, yaw_rad], dtype=float)
        if np.array_equal(vals, self._wrist_target):
            return
        if not np.all(np.isfinite(vals)):
            raise ValueError(f"wrist command must be finite, got (x, y, h, yaw) = {vals.tolist()}")
        r = float(np.hypot(vals[0] - self.config.arm.base_position_m[0], vals[1] - self.config.arm.base_position_m[1]))
        if not 0.15 <= r <= 0.70:
            raise ValueError(f"wrist XY {vals[:2].tolist()} is {r:.3f} m from the arm base; expected 0.15-0.70 m")
        if not 0.0 < vals[2] <= 0.6:
            raise ValueError(f"wrist height must be in (0, 0.6] m above the table, got {vals[2]}")
        self._wrist_target = vals
        self._wrist_dirty = True

    @property
    def wrist_target(self) -> tuple[float, float, float, float]:
        """The last wrist command (x m, y m, h m, yaw rad)."""
        return tuple(float(v) for v in self._wrist_target)

    def command_fingers(self, commands) -> None:
        """Set the four finger commands (bending-joint reference, rad)."""
        self.gripper.command(commands)

    # ------------------------------------------------------------------ stepping
    def _update_wrist(self) -> None:
        """Move the Cartesian set-point toward the target with a trapezoidal speed profile, then IK."""
        cfg = self.config.arm
        dt = self.dt * cfg.ik_every_steps
        sp, tg = self._wrist_setpoint, self._wrist_target
        d = tg[:3] - sp[:3]
        dist = float(np.linalg.norm(d))
        # speed: accelerate at most by a*dt, never faster than v_max or than allows stopping at the target
        v = min(self._wrist_speed, self._wrist_vel + cfg.wrist_accel_mps2 * dt,
                math.sqrt(2.0 * cfg.wrist_accel_mps2 * dist))
        step = v * dt
        if dist <= max(step, 1e-5):
            sp[:3] = tg[:3]
            self._wrist_vel = 0.0
        else:
            sp[:3] = sp[:3] + d * (step / dist)
            self._wrist_vel = v
        dyaw = tg[3] - sp[3]
        max_y = cfg.wrist_yaw_speed_radps * dt
        sp[3] = tg[3] if abs(dyaw) <= max_y else sp[3] + math.copysign(max_y, dyaw)
        q = self.arm.solve_ik(sp[:3], sp[3], seed=self._q_cmd)
        done = bool(np.array_equal(sp, tg))
        # feed-forward joint velocity of the set-point motion, so the servos track it without a 30 Hz ripple
        qd = np.zeros(6) if done else (q - self._q_cmd) / dt
        self.arm.command_joints(q, qd)
        self._q_cmd = q
        if done:
            self._wrist_dirty = False

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` fixed steps, updating the wrist servo targets at the IK rate."""
        self._check_open()
        every = self.config.arm.ik_every_steps
        for _ in range(int(n)):
            if self._wrist_dirty and self._step_count % every == 0:
                self._update_wrist()
            pb.stepSimulation(physicsClientId=self.client)
            self._step_count += 1
            if self.step_callback is not None:
                self.step_callback(self)
        self.sim_time_s += n * self.dt

    @property
    def steps_since_reset(self) -> int:
        """Physics steps since the world was last built (every :meth:`reset` starts again at 0)."""
        return self._step_count

    def advance(self, duration_s: float, check: bool = True) -> None:
        """Simulate ``duration_s`` seconds, then check the state for divergence."""
        if not math.isfinite(duration_s) or duration_s < 0:
            raise ValueError(f"duration_s must be a finite non-negative number, got {duration_s}")
        self.step(int(round(duration_s / self.dt)))
        if check:
            self._check_divergence()

    def wrist_settled(self, tol_m: float = 0.004) -> bool:
        """Whether the interpolated wrist set-point reached its target and the palm is within ``tol_m``."""
        if self._wrist_dirty:
            return False
        pos, _ = self.arm.tool_pose()
        return bool(np.linalg.norm(pos - self._wrist_target[:3]) < tol_m)

    def move_wrist(self, x_m: float, y_m: float, h_m: float, yaw_rad: float, timeout_s: float = 3.0,
                   speed_mps: float | None = None) -> bool:
        """Command the wrist and simulate until it arrives (True) or ``timeout_s`` passes (False)."""
        self.command_wrist(x_m, y_m, h_m, yaw_rad, speed_mps)
        t = 0.0
        while t < timeout_s:
            self.advance(0.05)
            t += 0.05
            if self.wrist_settled():
                return True
        return False

    # ------------------------------------------------------------------ read-outs
    def wrist_pose(self) -> tuple[np.ndarray, float]:
        """Palm-bottom position (m) and yaw (rad) of the wrist."""
        pos, rot = self.arm.tool_pose()
        return pos, float(math.atan2(rot[1, 0], rot[0, 0]))

    def segment_points(self) -> np.ndarray:
        """Joint-frame positions of every finger segment, shape (4, N, 3)."""
        return self.gripper.segment_points()

    def tip_positions(self) -> np.ndarray:
        """Tip sphere centres, shape (4, 3)."""
        return self.gripper.tip_positions()

    def curvature_torsion(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-finger curvature and torsion (paper Eq. 1-4) of the segment points, each (4, N).

        κ and τ are invariant under rigid motions, so they are computed on the segment points in
        the palm frame, built in double precision from the joint angles (PyBullet's link states
        carry single-precision noise, ~3e-8 m, which Eq. 2 turns into huge torsion on a near-flat
        finger).  Points whose |v × a| is below 1e-6 of the chain scale count as straight (κ = τ = 0),
        and torsion is set to 0 where κ < ``TORSION_MIN_KAPPA`` (a bending radius over 0.67 m: the
        osculating plane, hence τ, is not defined by so straight a piece and Eq. 2 returns noise).
        """
        kappa, tau = curvature_torsion(self.gripper.segment_points_palm(), rtol=1e-6)
        tau = np.where(kappa < TORSION_MIN_KAPPA, 0.0, tau)
        return kappa, tau

    def object_state(self) -> ObjectState:
        """Pose and AABB of the episode's object."""
        if self.object_body is None:
            raise RuntimeError("no object loaded: call reset() first")
        pos, orn = pb.getBasePositionAndOrientation(self.object_body, physicsClientId=self.client)
        rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        world = self._object_vertices @ rot.T + np.array(pos)
        lo, hi = world.min(axis=0), world.max(axis=0)
        return ObjectState(self.object_entry.object_id, np.array(pos), np.array(orn), (lo + hi) / 2, lo, hi)

    def _object_at_rest(self) -> bool:
        lin, ang = pb.getBaseVelocity(self.object_body, physicsClientId=self.client)
        return bool(np.linalg.norm(lin) < self.config.settle_speed_mps and np.linalg.norm(ang) < 0.05)

    def lift_height_m(self) -> float:
        """Height of the object above its rest height at the start of the episode (Δh of Eq. 9)."""
        if self.object_body is None:
            raise RuntimeError("no object loaded: call reset() first")
        pos, _ = pb.getBasePositionAndOrientation(self.object_body, physicsClientId=self.client)
        return float(pos[2] - self.rest_height_m)

    def object_in_contact_with_gripper(self) -> bool:
        """Whether any gripper link touches the object."""
        pts = pb.getContactPoints(self.robot, self.object_body, physicsClientId=self.client)
        return len(pts) > 0

    def object_on_table(self) -> bool:
        """Whether the object touches the table."""
        return len(pb.getContactPoints(self.table, self.object_body, physicsClientId=self.client)) > 0

    def capture(self) -> CameraFrame:
        """Render the wrist camera (palm centre, looking along the tool axis)."""
        pos, yaw = self.wrist_pose()
        return render(self.client, self.config.camera, CameraPose.looking_down(pos, yaw))

    def render_side_view(self, width_px: int = 320, height_px: int = 240, eye_m=(1.05, -0.45, 0.55),
                         look_at_m=(0.45, 0.0, 0.08)) -> np.ndarray:
        """An RGB picture (height × width × 3, uint8) of the scene from a camera beside the table (at ``eye_m``,
        looking at ``look_at_m``; the default sees the whole table)."""
        from multifinger.camera import CameraIntrinsics

        k = CameraIntrinsics(width_px=width_px, height_px=height_px, fx_px=0.9 * width_px, fy_px=0.9 * width_px,
                             cx_px=width_px / 2, cy_px=height_px / 2)
        view = pb.computeViewMatrix(list(eye_m), list(look_at_m), [0, 0, 1])
        _, _, rgba, _, _ = pb.getCameraImage(width_px, height_px, viewMatrix=view, projectionMatrix=k.projection_matrix(),
                                             renderer=pb.ER_TINY_RENDERER, physicsClientId=self.client)
        return np.asarray(rgba, dtype=np.uint8).reshape(height_px, width_px, 4)[..., :3].copy()

    # ------------------------------------------------------------------ checks
    def _check_divergence(self) -> None:
        cfg = self.config
        states = pb.getJointStates(self.robot, self._all_joint_ids, physicsClientId=self.client)
        vel = np.array([s[1] for s in states])
        pos = np.array([s[0] for s in states])
        if not (np.all(np.isfinite(vel)) and np.all(np.isfinite(pos))):
            raise PhysicsDivergenceError(f"non-finite robot joint state at t = {self.sim_time_s:.3f} s")
        vmax = float(np.max(np.abs(vel)))
        if vmax > cfg.max_joint_speed_radps:
            raise PhysicsDivergenceError(
                f"robot joint speed {vmax:.1f} rad/s exceeds the bound {cfg.max_joint_speed_radps} rad/s "
                f"at t = {self.sim_time_s:.3f} s")
        if self.object_body is not None:
            p, o = pb.getBasePositionAndOrientation(self.object_body, physicsClientId=self.client)
            if not (np.all(np.isfinite(p)) and np.all(np.isfinite(o))):
                raise PhysicsDivergenceError(f"non-finite object pose at t = {self.sim_time_s:.3f} s")
            r = math.hypot(p[0] - cfg.arm.base_position_m[0], p[1] - cfg.arm.base_position_m[1])
            if r > cfg.workspace_radius_m or p[2] < -0.1:
                raise PhysicsDivergenceError(
                    f"object {self.object_entry.object_id} left the workspace: position {np.round(p, 3).tolist()}")

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this GraspScene is closed")

    def close(self) -> None:
        """Disconnect this scene's client."""
        if not self._closed:
            pb.disconnect(physicsClientId=self.client)
            self._closed = True

    def __enter__(self) -> "GraspScene":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
