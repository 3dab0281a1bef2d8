"""A recording stand-in for flexivrdk 1.9 (``Robot``, ``Mode``, ``JPos``, ``Coord``, ``Gripper``).

The fake robot tracks streamed joint positions exactly and reports its flange pose as the given FK at
its joints, w-first like the real RDK. Faults, the E-stop and a dropped link can be injected after a
number of motion commands; like the real controller, commands are refused in the wrong mode.
"""

from __future__ import annotations

import enum
import sys
import types
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hardware.transforms import matrix_to_quat
from tests.doubles import CallLog, FakeClock

MOTION_COMMANDS = ("SendJointPosition", "ExecutePrimitive", "SendCartesianMotionForce")


class Mode(enum.Enum):
    IDLE = 0
    NRT_JOINT_POSITION = 1
    NRT_PRIMITIVE_EXECUTION = 2
    NRT_CARTESIAN_MOTION_FORCE = 3


class JPos:
    def __init__(self, q: list[float], q_e: list[float] | None = None) -> None:
        self.q = list(q)
        self.q_e = list(q_e or [])


class Coord:
    def __init__(self, position: list[float], orientation: list[float], ref_frame: list[str]) -> None:
        self.position, self.orientation, self.ref_frame = list(position), list(orientation), list(ref_frame)


@dataclass
class RobotStates:
    q: list[float]
    dq: list[float]
    tau: list[float]
    flange_pose: list[float]
    tcp_pose: list[float]


@dataclass
class RobotInfo:
    DoF: int
    q_min: list[float]
    q_max: list[float]
    dq_max: list[float]


@dataclass
class GripperStates:
    width: float
    force: float
    is_moving: bool


class FakeFlexivRDK:
    """The controller side of the fake: state, injected failures and the call log.

    ``module`` is what goes into ``sys.modules["flexivrdk"]``.
    """

    def __init__(
        self,
        *,
        fk: Callable[[np.ndarray], np.ndarray],
        q0: np.ndarray,
        clock: FakeClock,
        serial: str = "Rizon4-TEST01",
        version: str = "1.9.2",
    ) -> None:
        self.fk, self.clock, self.serial = fk, clock, serial
        self.log = CallLog(clock)
        self.q = np.asarray(q0, dtype=float).copy()
        self.mode = Mode.IDLE
        self.fault = False
        self.estop_released = True
        self.link_up = True
        self.enabled = False
        self.clear_fault_succeeds = True
        self.operational_delay = 0.2  # s of clock time after Enable()
        self.flange_offset = np.zeros(3)  # added to the reported flange position (a kinematic mismatch)
        self.reported_flange_pose: list[float] | None = None  # overrides the FK-based report
        self.reached_target = False
        self.commands_sent = 0
        self.fault_after: int | None = None  # raise a fault once this many motion commands were accepted
        self.estop_after: int | None = None
        self.drop_after: int | None = None
        self.gripper_names = ("Flexiv-GN01",)
        self.gripper_width = 0.085
        self.object_width: float | None = None  # an object between the jaws stalls them at this width
        self._gripper_motion: tuple[float, float, float, float] | None = None  # t0, w0, w1, speed
        self._enabled_at = float("inf")
        self.version = version
        self.module = self._build_module()

    # ----- what tests inspect ----------------------------------------------------------------------
    def motion_commands(self) -> list[Any]:
        """Recorded calls that would move the arm."""
        return self.log.named(*MOTION_COMMANDS)

    def operational(self) -> bool:
        return (
            self.enabled and not self.fault and self.estop_released and self.clock.now() >= self._enabled_at
        )

    # ----- behaviour -------------------------------------------------------------------------------
    def _guard(self, name: str, *args: Any) -> None:
        self.log.record(name, *args)
        if not self.link_up:
            raise RuntimeError(f"[flexivrdk] {name}: connection to the robot lost")

    def _accept_motion(self) -> None:
        if not self.operational():
            raise RuntimeError("[flexivrdk] robot is not operational")
        self.commands_sent += 1
        n = self.commands_sent
        if self.fault_after is not None and n >= self.fault_after:
            self.fault = True
        if self.estop_after is not None and n >= self.estop_after:
            self.estop_released, self.fault = False, True
        if self.drop_after is not None and n >= self.drop_after:
            self.link_up = False

    def _flange_pose(self) -> list[float]:
        if self.reported_flange_pose is not None:
            return list(self.reported_flange_pose)
        T = np.asarray(self.fk(self.q))
        x, y, z, w = matrix_to_quat(T[:3, :3])
        p = T[:3, 3] + self.flange_offset
        return [*map(float, p), float(w), float(x), float(y), float(z)]

    def _width_now(self) -> tuple[float, bool]:
        if self._gripper_motion is None:
            return self.gripper_width, False
        t0, w0, w1, speed = self._gripper_motion
        if self.object_width is not None and w1 < self.object_width < w0:
            w1 = self.object_width
        travelled = speed * (self.clock.now() - t0)
        if travelled >= abs(w1 - w0):
            self.gripper_width, self._gripper_motion = w1, None
            return w1, False
        return w0 + np.sign(w1 - w0) * travelled, True

    def _build_module(self) -> types.ModuleType:
        rdk = self

        class Robot:
            def __init__(self, serial: str) -> None:
                rdk.log.record("Robot", serial)
                if serial != rdk.serial or not rdk.link_up:
                    raise RuntimeError(f"[flexivrdk] no robot with serial {serial} found on the network")

            def connected(self) -> bool:
                rdk.log.record("connected")
                return rdk.link_up

            def fault(self) -> bool:
                rdk._guard("fault")
                return rdk.fault

            def ClearFault(self) -> bool:
                rdk._guard("ClearFault")
                if rdk.clear_fault_succeeds:
                    rdk.fault = False
                return not rdk.fault

            def estop_released(self) -> bool:
                rdk._guard("estop_released")
                return rdk.estop_released

            def Enable(self) -> None:
                rdk._guard("Enable")
                if not rdk.estop_released:
                    raise RuntimeError("[flexivrdk] E-stop is not released")
                rdk.enabled = True
                rdk._enabled_at = rdk.clock.now() + rdk.operational_delay

            def operational(self) -> bool:
                rdk._guard("operational")
                return rdk.operational()

            def states(self) -> RobotStates:
                rdk._guard("states")
                zeros = [0.0] * len(rdk.q)
                pose = rdk._flange_pose()
                return RobotStates(list(map(float, rdk.q)), zeros, zeros, pose, pose)

            def info(self) -> RobotInfo:
                rdk._guard("info")
                return RobotInfo(len(rdk.q), [-2.79] * 7, [2.79] * 7, [2.09] * 7)

            def mode(self) -> Mode:
                rdk._guard("mode")
                return rdk.mode

            def SwitchMode(self, mode: Mode) -> None:
                rdk._guard("SwitchMode", mode)
                if not rdk.operational():
                    raise RuntimeError("[flexivrdk] cannot switch mode: robot is not operational")
                rdk.mode = mode

            def SendJointPosition(
                self, positions: list, velocities: list, max_vel: list, max_acc: list
            ) -> None:
                rdk._guard("SendJointPosition", positions, velocities, max_vel, max_acc)
                if rdk.mode is not Mode.NRT_JOINT_POSITION:
                    raise RuntimeError("[flexivrdk] SendJointPosition needs mode NRT_JOINT_POSITION")
                if not all(len(v) == len(rdk.q) for v in (positions, velocities, max_vel, max_acc)):
                    raise ValueError("[flexivrdk] SendJointPosition: every list needs DoF entries")
                rdk._accept_motion()
                rdk.q = np.asarray(positions, dtype=float)

            def ExecutePrimitive(self, name: str, params: dict) -> None:
                rdk._guard("ExecutePrimitive", name, params)
                if rdk.mode is not Mode.NRT_PRIMITIVE_EXECUTION:
                    raise RuntimeError("[flexivrdk] ExecutePrimitive needs mode NRT_PRIMITIVE_EXECUTION")
                rdk._accept_motion()
                if name == "MoveJ":
                    rdk.q = np.deg2rad(params["target"].q)
                rdk.reached_target = True

            def primitive_states(self) -> dict:
                rdk._guard("primitive_states")
                return {"reachedTarget": rdk.reached_target}

            def Stop(self) -> None:
                rdk._guard("Stop")
                rdk.mode = Mode.IDLE

        class Gripper:
            def __init__(self, robot: Robot) -> None:
                rdk._guard("Gripper")

            def Enable(self, name: str) -> None:
                rdk._guard("Gripper.Enable", name)
                if name not in rdk.gripper_names:
                    raise RuntimeError(f"[flexivrdk] no gripper named {name}")

            def Init(self) -> None:
                rdk._guard("Gripper.Init")
                rdk._gripper_motion = (rdk.clock.now(), 0.0, 0.085, 0.1)

            def Move(self, width: float, velocity: float, force: float) -> None:
                rdk._guard("Gripper.Move", width, velocity, force)
                rdk._gripper_motion = (rdk.clock.now(), rdk._width_now()[0], width, velocity)

            def Grasp(self, force: float) -> None:
                rdk._guard("Gripper.Grasp", force)
                rdk._gripper_motion = (rdk.clock.now(), rdk._width_now()[0], 0.0, 0.05)

            def Stop(self) -> None:
                rdk._guard("Gripper.Stop")
                rdk.gripper_width, rdk._gripper_motion = rdk._width_now()[0], None

            def states(self) -> GripperStates:
                rdk._guard("Gripper.states")
                width, moving = rdk._width_now()
                holding = rdk.object_width is not None and abs(width - rdk.object_width) < 1e-9
                return GripperStates(width=float(width), force=20.0 if holding else 0.0, is_moving=moving)

        module = types.ModuleType("flexivrdk")
        module.__version__ = self.version  # type: ignore[attr-defined]
        module.Robot, module.Gripper = Robot, Gripper  # type: ignore[attr-defined]
        module.Mode, module.JPos, module.Coord = Mode, JPos, Coord  # type: ignore[attr-defined]
        return module


def install(monkeypatch: Any, **kwargs: Any) -> FakeFlexivRDK:
    """Put a new fake into ``sys.modules["flexivrdk"]`` (undone after the test) and return it."""
    fake = FakeFlexivRDK(**kwargs)
    monkeypatch.setitem(sys.modules, "flexivrdk", fake.module)
    return fake
