"""The simulated Rizon 4: the project's URDF in PyBullet, tracking trajectories at 240 Hz.

The arm body also carries the gripper's finger joints; :class:`~hardware.pybullet.gripper.SimGripper`
drives those on the same body.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p
from numpy.typing import ArrayLike, NDArray

from hardware.errors import DeviceNotConnectedError, JointLimitError, SafetyViolation
from hardware.interfaces import Arm
from hardware.kinematics import ARM_JOINTS, DEFAULT_URDF, RobotModel
from hardware.pybullet.world import TIME_STEP, SimWorld
from hardware.transforms import Matrix4, pose_to_matrix
from hardware.types import JointTrajectory

# PyBullet's joint servo sets the velocity to kp (q* - q) / dt + qd + kd (qd* - qd). With kd = 1 it
# follows the velocity feed-forward exactly and kp closes the remaining position error over a few steps;
# torques are capped at the Rizon 4's published efforts.
POSITION_GAIN = 0.6
VELOCITY_GAIN = 1.0
JOINT_EFFORT = (123.0, 123.0, 64.0, 64.0, 39.0, 39.0, 39.0)
# A trajectory must start where the arm is; a larger jump would be an uncommanded lurch.
START_TOLERANCE = 0.02  # rad
LIMIT_SLACK = 1e-9  # rad; trajectory samples exactly on a soft limit are allowed


@dataclass(frozen=True)
class TrackingReport:
    """How closely the last trajectory was followed: TCP position error against the reference (m)."""

    max_tcp_error: float
    final_tcp_error: float
    duration: float
    steps: int


class SimArm(Arm):
    """A position-controlled Rizon 4 in a :class:`SimWorld`.

    Args:
        world: the world to load the robot into.
        model: kinematic model of the same URDF (soft limits, reference TCP poses).
        home_joints: posture the arm is reset to on construction.
        urdf_path: robot description; must match ``model``.
    """

    def __init__(
        self,
        world: SimWorld,
        model: RobotModel,
        *,
        home_joints: ArrayLike,
        urdf_path: Path = DEFAULT_URDF,
    ) -> None:
        self.world = world
        self.model = model
        cid = world.client
        self.body = int(
            p.loadURDF(
                str(urdf_path),
                basePosition=[0.0, 0.0, 0.0],
                useFixedBase=True,
                flags=p.URDF_USE_INERTIA_FROM_FILE,
                physicsClientId=cid,
            )
        )
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        for j in range(p.getNumJoints(self.body, physicsClientId=cid)):
            info = p.getJointInfo(self.body, j, physicsClientId=cid)
            self.joint_index[info[1].decode()] = j
            self.link_index[info[12].decode()] = j
        missing = [
            name
            for name in (*ARM_JOINTS, "flange", "tcp")
            if name not in {**self.joint_index, **self.link_index}
        ]
        if missing:
            raise ValueError(f"{urdf_path}: the robot description lacks {missing}")
        self.arm_joints = [self.joint_index[name] for name in ARM_JOINTS]
        self.flange_link = self.link_index["flange"]
        self.tcp_link = self.link_index["tcp"]
        self.last_tracking: TrackingReport | None = None
        self._connected = False
        self.reset(home_joints)

    @property
    def dof(self) -> int:
        """Number of arm joints (7)."""
        return len(self.arm_joints)

    @property
    def is_connected(self) -> bool:
        """Whether the arm is enabled and its world is open."""
        return self._connected and self.world.is_connected

    def connect(self) -> None:
        """Enable the arm: hold the current posture."""
        self._connected = True
        self._hold(self.joint_positions())

    def disconnect(self) -> None:
        """Hold still and disable commands (idempotent)."""
        if self.is_connected:
            self._hold(self.joint_positions())
        self._connected = False

    def reset(self, q: ArrayLike) -> None:
        """Teleport the joints to ``q`` at rest and hold there (simulation only; no time passes).

        Raises:
            JointLimitError: if ``q`` is outside the soft limits.
        """
        q_arr = np.asarray(q, dtype=np.float64)
        self.model.check_joint_limits(q_arr)
        for index, value in zip(self.arm_joints, q_arr, strict=True):
            p.resetJointState(self.body, index, float(value), 0.0, physicsClientId=self.world.client)
        self._hold(q_arr)

    def joint_positions(self) -> NDArray[np.float64]:
        """Measured joint angles (rad)."""
        states = p.getJointStates(self.body, self.arm_joints, physicsClientId=self.world.client)
        return np.array([s[0] for s in states])

    def flange_pose(self) -> Matrix4:
        """Measured T_base_flange."""
        return self._link_pose(self.flange_link)

    def tcp_pose(self) -> Matrix4:
        """Measured T_base_tcp (the gripper is mounted turned about the flange axis: see the URDF)."""
        return self.flange_pose() @ self.model.T_flange_tcp

    def execute(self, trajectory: JointTrajectory) -> None:
        """Track ``trajectory`` with the joint servos, stepping physics at 240 Hz until its end.

        Every sample is checked against the soft limits before anything moves. The tracking error is
        kept in :attr:`last_tracking`.

        Raises:
            DeviceNotConnectedError: if the arm is not connected.
            JointLimitError: if a sample lies outside the soft limits (the arm does not move).
            ValueError: if the trajectory has the wrong number of joints or does not start at the
                arm's current posture.
        """
        if not self.is_connected:
            raise DeviceNotConnectedError("the simulated arm is not connected; call connect() first")
        self._check(trajectory)
        times = trajectory.times - trajectory.times[0]
        n_steps = max(1, math.ceil(trajectory.duration / TIME_STEP - 1e-6))
        ref_times = np.minimum(np.arange(n_steps + 1) * TIME_STEP, times[-1])
        q_ref = np.column_stack(
            [np.interp(ref_times, times, trajectory.positions[:, j]) for j in range(self.dof)]
        )
        qd_ref = np.column_stack(
            [np.interp(ref_times, times, trajectory.velocities[:, j]) for j in range(self.dof)]
        )
        max_error = 0.0
        error = 0.0
        for k in range(n_steps):
            # The servo's velocity feed-forward carries the joint one step along, so the sample at the
            # step's start, with its velocity, lands on the sample at the step's end.
            self._command(q_ref[k], qd_ref[k])
            self.world.step()
            error = float(np.linalg.norm(self.tcp_pose()[:3, 3] - self.model.fk_tcp(q_ref[k + 1])[:3, 3]))
            max_error = max(max_error, error)
        self._hold(q_ref[-1])
        self.last_tracking = TrackingReport(
            max_tcp_error=max_error, final_tcp_error=error, duration=n_steps * TIME_STEP, steps=n_steps
        )

    def stop(self) -> None:
        """Hold the current posture (a simulated arm stops instantly)."""
        self._hold(self.joint_positions())

    def _check(self, trajectory: JointTrajectory) -> None:
        if trajectory.dof != self.dof:
            raise ValueError(f"trajectory has {trajectory.dof} joints, the arm has {self.dof}")
        lower, upper = self.model.lower - LIMIT_SLACK, self.model.upper + LIMIT_SLACK
        outside = (trajectory.positions < lower) | (trajectory.positions > upper)
        if outside.any():
            sample, joint = (int(v) for v in np.argwhere(outside)[0])
            value = trajectory.positions[sample, joint]
            lo, hi = (math.degrees(v[joint]) for v in (self.model.lower, self.model.upper))
            raise JointLimitError(
                f"trajectory sample {sample} (t = {trajectory.times[sample]:.3f} s) puts {ARM_JOINTS[joint]} "
                f"at {math.degrees(value):.1f} deg, outside its soft range "
                f"[{lo:.1f}, {hi:.1f}] deg"
            )
        jump = float(np.max(np.abs(trajectory.start - self.joint_positions())))
        if jump > START_TOLERANCE:  # a joint controller refuses it, as the Flexiv arm and the safety layer do
            raise SafetyViolation(
                f"trajectory starts {math.degrees(jump):.2f} deg away from the arm's current posture; "
                "plan it from joint_positions()"
            )

    def _command(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> None:
        p.setJointMotorControlArray(
            self.body,
            self.arm_joints,
            p.POSITION_CONTROL,
            targetPositions=q.tolist(),
            targetVelocities=qd.tolist(),
            forces=list(JOINT_EFFORT),
            positionGains=[POSITION_GAIN] * self.dof,
            velocityGains=[VELOCITY_GAIN] * self.dof,
            physicsClientId=self.world.client,
        )

    def _hold(self, q: NDArray[np.float64]) -> None:
        self._command(np.asarray(q, dtype=np.float64), np.zeros(self.dof))

    def _link_pose(self, link: int) -> Matrix4:
        state = p.getLinkState(
            self.body, link, computeForwardKinematics=True, physicsClientId=self.world.client
        )
        return pose_to_matrix(state[4], state[5])
