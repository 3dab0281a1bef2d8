"""A simulated 2F-85-class parallel gripper on the arm body's two prismatic finger joints.

Each finger joint value is that jaw's inner-face distance from the centre line, so the opening width is
their sum. Both jaws get the same command (mirrored); each pushes with at most the configured grip
force, and a jaw that meets an object stalls there while the motor keeps squeezing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pybullet as p

from hardware.config import GripperConfig
from hardware.errors import DeviceNotConnectedError
from hardware.interfaces import Gripper
from hardware.pybullet.arm import SimArm
from hardware.pybullet.world import TIME_STEP
from hardware.types import GripperState

FINGER_JOINTS = ("left_finger_joint", "right_finger_joint")
FINGER_LINKS = ("left_finger", "right_finger")
PAD_LATERAL_FRICTION = 1.0
PAD_SPINNING_FRICTION = 0.05
SERVO_GAIN = 0.5
# A jaw has stalled when it lags its ramped command by this much and has stopped moving for a while;
# jaws that both lag have stalled when their width has stopped changing (an object held between them
# that slides sideways drags both along at a few mm/s, as a real gripper's coupled jaws cannot).
STALL_LAG = 0.001  # m per jaw
STALL_SPEED = 0.002  # m/s
STALL_STEPS = 6
SETTLED = 0.0002  # m per jaw: close enough to the target to call a move finished
# Jaws held apart from their target by more than this (total width) are on an object.
OBJECT_GAP = 0.002  # m
MAX_SETTLE_TIME = 0.5  # s beyond distance / speed before a move gives up waiting
UNCAPPED = 1e3  # m/s: a velocity cap no jaw reaches


@dataclass(frozen=True)
class JawCommand:
    """What the jaw motors drive toward: the target width (m) under a force limit (N)."""

    width: float
    force: float


class SimGripper(Gripper):
    """Force-limited, speed-limited jaws that stop when they stall on an object.

    Args:
        arm: the simulated arm whose body carries the finger joints.
        config: stroke, speed, grip force and the width below which nothing is held.
    """

    def __init__(self, arm: SimArm, config: GripperConfig) -> None:
        self.arm = arm
        self.world = arm.world
        self.config = config
        missing = [
            n for n in (*FINGER_JOINTS, *FINGER_LINKS) if n not in {**arm.joint_index, **arm.link_index}
        ]
        if missing:
            raise ValueError(f"the arm body has no gripper parts named {missing}")
        self.finger_joints = [arm.joint_index[name] for name in FINGER_JOINTS]
        self.finger_links = [arm.link_index[name] for name in FINGER_LINKS]
        for link in self.finger_links:
            p.changeDynamics(
                arm.body,
                link,
                lateralFriction=PAD_LATERAL_FRICTION,
                spinningFriction=PAD_SPINNING_FRICTION,
                frictionAnchor=True,
                physicsClientId=self.world.client,
            )
        self._target_width = self._measured_width()
        self._force = config.force
        self._connected = False
        self._capped = False

    @property
    def max_width(self) -> float:
        """Full opening, m."""
        return self.config.max_width

    @property
    def is_connected(self) -> bool:
        """Whether the gripper is activated and its world is open."""
        return self._connected and self.world.is_connected

    def connect(self) -> None:
        """Activate the gripper: hold the jaws where they are."""
        self._connected = True
        self._target_width = self._measured_width()
        self._command(self._target_width / 2, self._force)

    def disconnect(self) -> None:
        """Deactivate (the jaws keep their last command in simulation; idempotent)."""
        self._connected = False

    def reset(self, width: float) -> None:
        """Teleport both jaws to ``width`` and hold there (simulation only; no time passes)."""
        self._check_width(width)
        for joint in self.finger_joints:
            p.resetJointState(self.arm.body, joint, width / 2, 0.0, physicsClientId=self.world.client)
        self._target_width = width
        self._command(width / 2, self._force)

    @property
    def command(self) -> JawCommand:
        """The standing jaw command (physics snapshots do not hold it)."""
        return JawCommand(width=self._target_width, force=self._force)

    def restore_command(self, command: JawCommand) -> None:
        """Re-issue a standing jaw command, e.g. after restoring a physics snapshot."""
        self._check_width(command.width)
        self._target_width = command.width
        self._force = command.force
        self._command(command.width / 2, command.force)

    def move(self, width: float, *, speed: float | None = None, force: float | None = None) -> float:
        """Drive the jaws to ``width`` at ``speed``, stopping early if they stall on an object.

        Returns:
            The simulated time the motion took (s): about distance / speed, plus settling.

        Raises:
            DeviceNotConnectedError: if the gripper is not connected.
            ValueError: if width, speed or force is outside the gripper's range.
        """
        if not self.is_connected:
            raise DeviceNotConnectedError("the simulated gripper is not connected; call connect() first")
        self._check_width(width)
        speed = self.config.speed if speed is None else speed
        force = self.config.force if force is None else force
        if not 0.0 < speed <= self.config.speed:
            raise ValueError(f"gripper speed must be in (0, {self.config.speed}] m/s, got {speed}")
        if not 0.0 < force <= 235.0:
            raise ValueError(f"grip force must be in (0, 235] N, got {force}")
        self._uncap()
        self._target_width = width
        self._force = force
        target = width / 2
        # Each jaw ramps from where it is. Jaws stalled on an off-centre object sit at different
        # positions; one shared ramp from their mean would first drive the more open jaw inward with the
        # full force while the other opens, and fling the object sideways as it is released.
        commands = self._jaw_positions()
        distance = max(abs(target - c) for c in commands)
        # ``speed`` is the rate of change of the width, so each jaw moves at half of it.
        step_size = 0.5 * speed * TIME_STEP
        max_steps = math.ceil((2 * distance / speed + MAX_SETTLE_TIME) / TIME_STEP)
        still = 0
        steps = 0
        while steps < max_steps:
            commands = [c + max(-step_size, min(step_size, target - c)) for c in commands]
            self._command_jaws(commands, force)
            self.world.step()
            steps += 1
            jaws, velocities = self._jaw_states()
            if all(abs(q - target) < SETTLED for q in jaws):
                break
            lags = [abs(c - q) > STALL_LAG for c, q in zip(commands, jaws, strict=True)]
            lagging = any(lags)
            stopped = all(abs(v) < STALL_SPEED for v in velocities) or (
                all(lags) and abs(sum(velocities)) < STALL_SPEED
            )
            still = still + 1 if lagging and stopped else 0
            if still >= STALL_STEPS:
                break
        # The motor keeps pushing toward the target with the grip force: that is what holds an object.
        self._command(target, force)
        return steps * TIME_STEP

    def start_move(self, width: float, *, speed: float | None = None) -> float:
        """Start driving the jaws to ``width`` and return at once: they move at ``speed`` while physics
        steps (while the arm runs a trajectory), as a real gripper's command does.

        Returns:
            The time the move takes at that speed, s.

        Raises:
            DeviceNotConnectedError: if the gripper is not connected.
            ValueError: if width or speed is outside the gripper's range.
        """
        if not self.is_connected:
            raise DeviceNotConnectedError("the simulated gripper is not connected; call connect() first")
        self._check_width(width)
        speed = self.config.speed if speed is None else speed
        if not 0.0 < speed <= self.config.speed:
            raise ValueError(f"gripper speed must be in (0, {self.config.speed}] m/s, got {speed}")
        duration = self.move_time(width, speed=speed)
        self._target_width = width
        for joint in self.finger_joints:
            # The servo's velocity cap holds each jaw to half the width's rate, as move() ramps it.
            p.setJointMotorControl2(
                self.arm.body,
                joint,
                p.POSITION_CONTROL,
                targetPosition=width / 2,
                force=self._force,
                positionGain=SERVO_GAIN,
                velocityGain=1.0,
                maxVelocity=0.5 * speed,
                physicsClientId=self.world.client,
            )
        self._capped = True
        return duration

    def move_time(self, width: float, *, speed: float | None = None) -> float:
        """The time a move to ``width`` takes from where the jaws are, s: what :meth:`start_move` would
        return. Jaws left apart by an off-centre object travel unequally, and the farther one sets it."""
        speed = self.config.speed if speed is None else speed
        return 2 * max(abs(width / 2 - q) for q in self._jaw_positions()) / speed

    def _uncap(self) -> None:
        """Lift the servo's velocity cap a started move left (PyBullet keeps it across commands): a
        capped jaw lags the ramp less than a stall needs, so a grasp would never see its stall."""
        if not self._capped:
            return
        for joint in self.finger_joints:
            p.setJointMotorControl2(
                self.arm.body,
                joint,
                p.POSITION_CONTROL,
                targetPosition=self._target_width / 2,
                force=self._force,
                maxVelocity=UNCAPPED,
                physicsClientId=self.world.client,
            )
        self._capped = False

    def grasp(self, *, speed: float | None = None, force: float | None = None) -> float:
        """Close until the jaws stall on an object or close fully.

        Returns:
            The simulated time taken (s).
        """
        return self.move(0.0, speed=speed, force=force)

    def state(self) -> GripperState:
        """Current width and whether the jaws are held apart from their target by an object."""
        width = self._measured_width()
        held_open = width - self._target_width > OBJECT_GAP
        detected = held_open and width > self.config.min_held_width
        moving = any(abs(v) > STALL_SPEED for v in self._jaw_states()[1])
        return GripperState(width=width, object_detected=detected, is_moving=moving)

    def touching(self, body: int) -> tuple[bool, bool]:
        """Whether the (left, right) finger is in contact with ``body``."""
        cid = self.world.client
        left, right = (
            len(p.getContactPoints(self.arm.body, body, link, -1, physicsClientId=cid)) > 0
            for link in self.finger_links
        )
        return left, right

    def _check_width(self, width: float) -> None:
        if not (math.isfinite(width) and 0.0 <= width <= self.config.max_width):
            raise ValueError(f"gripper width must be in [0, {self.config.max_width}] m, got {width}")

    def _command(self, jaw: float, force: float) -> None:
        self._command_jaws([jaw, jaw], force)

    def _command_jaws(self, jaws: list[float], force: float) -> None:
        p.setJointMotorControlArray(
            self.arm.body,
            self.finger_joints,
            p.POSITION_CONTROL,
            targetPositions=jaws,
            targetVelocities=[0.0, 0.0],
            forces=[force, force],
            positionGains=[SERVO_GAIN, SERVO_GAIN],
            velocityGains=[1.0, 1.0],
            physicsClientId=self.world.client,
        )

    def _jaw_states(self) -> tuple[list[float], list[float]]:
        """(positions, velocities) of the two jaws."""
        states = p.getJointStates(self.arm.body, self.finger_joints, physicsClientId=self.world.client)
        return [float(s[0]) for s in states], [float(s[1]) for s in states]

    def _jaw_positions(self) -> list[float]:
        return self._jaw_states()[0]

    def _measured_width(self) -> float:
        return sum(self._jaw_positions())
