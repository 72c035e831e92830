"""The Clearpath Husky from ``pybullet_data``, driven by (v, ω) like its ROS diff-drive controller.

Poses are reported for the URDF's ``base_link`` (the chassis centre, as in the real Husky's tf
tree), not for pybullet's base (``base_footprint``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p
import pybullet_data

from flint.core.errors import FlintError
from flint.core.robot import RobotGeometry

#: Geometry from husky.urdf: wheel radius, joint height below base_link and track width.
WHEEL_RADIUS_M = 0.17775
WHEEL_JOINT_Z_M = 0.03282
TRACK_M = 2 * 0.2854
#: base_link height above flat ground when the Husky rests on its wheels.
BASE_HEIGHT_M = WHEEL_RADIUS_M - WHEEL_JOINT_Z_M
#: Husky's diff-drive controller multiplies the track by this to account for wheel skid.
SKID_TRACK_FACTOR = 1.875
#: Chassis footprint (collision box of base_link): length and width.
FOOTPRINT_M = (1.0074, 0.6706)
WHEEL_JOINTS = ("front_left_wheel", "front_right_wheel", "rear_left_wheel", "rear_right_wheel")
MAX_WHEEL_TORQUE_NM = 60.0
#: The same geometry as FLINT records it in every log (``/sim/world``'s ``robot_geometry``).
HUSKY_GEOMETRY = RobotGeometry(
    track_m=TRACK_M,
    wheelbase_m=2 * 0.256,
    wheel_radius_m=WHEEL_RADIUS_M,
    wheel_width_m=0.1143,
    footprint_length_m=FOOTPRINT_M[0],
    footprint_width_m=FOOTPRINT_M[1],
)


class RobotError(FlintError):
    """The Husky model could not be loaded or driven."""


def pose_matrix(position: tuple[float, ...], quaternion: tuple[float, ...]) -> np.ndarray:
    """4x4 transform of a pybullet position and (x, y, z, w) quaternion."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(p.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
    T[:3, 3] = position
    return T


@dataclass(frozen=True)
class RobotState:
    """Where a Husky's links are: the base's pose (pybullet's, ``base_footprint``) and the
    wheels' angles; enough to stand a copy of it the same way in another client."""

    position: tuple[float, ...]
    orientation: tuple[float, ...]
    wheels: tuple[float, ...]


@dataclass
class WheelCommand:
    """Wheel angular velocities (rad/s) for the left and right sides."""

    left: float
    right: float


def wheel_speeds(v: float, omega: float, speed_factor: float = 1.0) -> WheelCommand:
    """Skid-steer inverse kinematics: body (v, ω) to left/right wheel rates, scaled by terrain."""
    half = TRACK_M * SKID_TRACK_FACTOR / 2
    return WheelCommand(
        (v - omega * half) / WHEEL_RADIUS_M * speed_factor,
        (v + omega * half) / WHEEL_RADIUS_M * speed_factor,
    )


class Husky:
    """One Husky in a pybullet client: load, drive, read pose and velocity."""

    def __init__(self, client: int, xy: np.ndarray, yaw: float, ground_z: float) -> None:
        self.client = client
        path = f"{pybullet_data.getDataPath()}/husky/husky.urdf"
        quat = p.getQuaternionFromEuler([0, 0, yaw])
        try:
            self.body = p.loadURDF(
                path, [float(xy[0]), float(xy[1]), ground_z + 0.05], quat, physicsClientId=client
            )
        except p.error as exc:
            raise RobotError(f"cannot load {path}: {exc}; reinstall pybullet") from exc
        names = {
            p.getJointInfo(self.body, j, physicsClientId=client)[1].decode(): j
            for j in range(p.getNumJoints(self.body, physicsClientId=client))
        }
        self.wheels = [names[n] for n in WHEEL_JOINTS]
        self.base_link = names["chassis_joint"]
        self.links = list(names.values())

    def drive(self, v: float, omega: float, speed_factor: float = 1.0) -> None:
        """Command body velocities (m/s, rad/s); ``speed_factor`` < 1 models sticky ground."""
        cmd = wheel_speeds(v, omega, speed_factor)
        p.setJointMotorControlArray(
            self.body,
            self.wheels,
            p.VELOCITY_CONTROL,
            targetVelocities=[cmd.left, cmd.right, cmd.left, cmd.right],
            forces=[MAX_WHEEL_TORQUE_NM] * 4,
            physicsClientId=self.client,
        )

    def state(self) -> RobotState:
        """This robot's pose and wheel angles now (see :meth:`stand`)."""
        position, orientation = p.getBasePositionAndOrientation(
            self.body, physicsClientId=self.client
        )
        joints = p.getJointStates(self.body, self.wheels, physicsClientId=self.client)
        return RobotState(tuple(position), tuple(orientation), tuple(j[0] for j in joints))

    def stand(self, state: RobotState) -> None:
        """Put this robot's links where ``state`` says (at rest): for rendering a copy of a
        robot that drives in another client."""
        p.resetBasePositionAndOrientation(
            self.body, state.position, state.orientation, physicsClientId=self.client
        )
        for joint, angle in zip(self.wheels, state.wheels, strict=True):
            p.resetJointState(self.body, joint, angle, physicsClientId=self.client)

    def T_world_base(self) -> np.ndarray:
        """Pose of base_link in the world."""
        state = p.getLinkState(
            self.body, self.base_link, computeForwardKinematics=True, physicsClientId=self.client
        )
        return pose_matrix(state[4], state[5])

    def body_twist(self) -> tuple[np.ndarray, np.ndarray]:
        """Linear and angular velocity of the base expressed in base_link axes."""
        lin, ang = p.getBaseVelocity(self.body, physicsClientId=self.client)
        R = self.T_world_base()[:3, :3]
        return R.T @ np.asarray(lin), R.T @ np.asarray(ang)

    def wheel_contacts_xy(self, T_world_base: np.ndarray) -> np.ndarray:
        """(4, 2) world xy below the four wheel centres (where the tyres touch the ground)."""
        lx, ly = 0.256, 0.2854
        local = np.array([[lx, ly, 0, 1], [lx, -ly, 0, 1], [-lx, ly, 0, 1], [-lx, -ly, 0, 1]])
        return (local @ T_world_base.T)[:, :2]

    def footprint_xy(self, T_world_base: np.ndarray, n: int = 5) -> np.ndarray:
        """(n*n, 2) world xy of a grid over the chassis footprint."""
        length, width = FOOTPRINT_M
        gx, gy = np.meshgrid(
            np.linspace(-length / 2, length / 2, n), np.linspace(-width / 2, width / 2, n)
        )
        local = np.stack([gx.ravel(), gy.ravel(), np.zeros(n * n), np.ones(n * n)], axis=1)
        return (local @ T_world_base.T)[:, :2]
