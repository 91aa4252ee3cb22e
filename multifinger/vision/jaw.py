"""A floating rigid parallel-jaw gripper built from PyBullet primitives, for evaluating grasp plans.

Body: a 12 × 2 × 2 cm palm and two 1 × 2 × 8 cm fingers on prismatic joints along the palm's x
axis (the closing axis); maximum opening 9 cm between the inner finger faces.  The palm is held
by a fixed constraint that is moved along straight lines (descend, lift); the fingers close under
velocity control with a 20 N force limit.  Friction 1.0 on the fingers (objects have 1.0 too).

:func:`execute_grasp` runs one trial: open, place above the grasp at yaw, descend until the finger
tips are 2.5 cm below the surface at the grasp centre (at least 8 mm above the table), close,
lift 15 cm, hold 0.5 s; success = the object rose more than 10 cm.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ParallelJaw", "execute_grasp"]

FINGER_HALF = (0.005, 0.01, 0.04)
PALM_HALF = (0.06, 0.01, 0.01)
MAX_OPEN_M = 0.09


class ParallelJaw:
    def __init__(self, client_id: int, xy, yaw_rad: float, z_m: float = 0.3) -> None:
        import pybullet as pb

        self.pb, self.cid = pb, client_id
        palm = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=PALM_HALF, physicsClientId=client_id)
        fing = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=FINGER_HALF, physicsClientId=client_id)
        x_open = MAX_OPEN_M / 2 + FINGER_HALF[0]
        dz = -(PALM_HALF[2] + FINGER_HALF[2])  # finger centre below the palm centre
        self.tip_offset = dz - FINGER_HALF[2]  # finger tip relative to palm centre
        self.orn = pb.getQuaternionFromEuler([0, 0, yaw_rad])
        self.body = pb.createMultiBody(
            baseMass=0.5,
            baseCollisionShapeIndex=palm,
            basePosition=[xy[0], xy[1], z_m],
            baseOrientation=self.orn,
            linkMasses=[0.05, 0.05],
            linkCollisionShapeIndices=[fing, fing],
            linkVisualShapeIndices=[-1, -1],
            linkPositions=[[-x_open, 0, dz], [x_open, 0, dz]],
            linkOrientations=[[0, 0, 0, 1]] * 2,
            linkInertialFramePositions=[[0, 0, 0]] * 2,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 2,
            linkParentIndices=[0, 0],
            linkJointTypes=[pb.JOINT_PRISMATIC] * 2,
            linkJointAxis=[[1, 0, 0], [-1, 0, 0]],  # positive joint value closes both fingers
            physicsClientId=client_id,
        )
        for j in (-1, 0, 1):
            pb.changeDynamics(self.body, j, lateralFriction=1.0, physicsClientId=client_id)
        for j in (0, 1):
            pb.changeDynamics(self.body, j, jointLowerLimit=0.0, jointUpperLimit=MAX_OPEN_M / 2, physicsClientId=client_id)
        self.pos = np.array([xy[0], xy[1], z_m], float)
        self.con = pb.createConstraint(
            self.body, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0], self.pos.tolist(), childFrameOrientation=self.orn,
            physicsClientId=client_id,
        )
        pb.changeConstraint(self.con, self.pos.tolist(), self.orn, maxForce=300, physicsClientId=client_id)
        self.open()

    def _fingers(self, velocity: float, force: float) -> None:
        for j in (0, 1):
            self.pb.setJointMotorControl2(self.body, j, self.pb.VELOCITY_CONTROL, targetVelocity=velocity, force=force, physicsClientId=self.cid)

    def open(self) -> None:
        self._fingers(-0.2, 50.0)

    def close(self) -> None:
        self._fingers(0.1, 20.0)

    def move_to(self, target, duration_s: float, hz: int = 240) -> None:
        target = np.asarray(target, float)
        start = self.pos.copy()
        n = max(1, int(duration_s * hz))
        for i in range(1, n + 1):
            p = start + (target - start) * i / n
            self.pb.changeConstraint(self.con, p.tolist(), self.orn, maxForce=300, physicsClientId=self.cid)
            self.pb.stepSimulation(physicsClientId=self.cid)
        self.pos = target

    def wait(self, duration_s: float, hz: int = 240) -> None:
        for _ in range(int(duration_s * hz)):
            self.pb.stepSimulation(physicsClientId=self.cid)


def execute_grasp(client_id: int, body_id: int, x_m: float, y_m: float, yaw_rad: float, surface_z_m: float) -> bool:
    """Run one top-down grasp trial on ``body_id``; True if the object is lifted > 10 cm."""
    import pybullet as pb

    z0 = pb.getBasePositionAndOrientation(body_id, physicsClientId=client_id)[0][2]
    tip_z = max(0.008, float(surface_z_m) - 0.025)
    jaw = ParallelJaw(client_id, (x_m, y_m), yaw_rad, z_m=max(0.25, surface_z_m + 0.15))
    jaw.wait(0.2)
    palm_z = tip_z - jaw.tip_offset
    jaw.move_to([x_m, y_m, palm_z], 1.0)
    jaw.close()
    jaw.wait(0.8)
    jaw.move_to([x_m, y_m, palm_z + 0.15], 1.0)
    jaw.wait(0.5)
    z1 = pb.getBasePositionAndOrientation(body_id, physicsClientId=client_id)[0][2]
    return bool(z1 - z0 > 0.10)
