"""A gripper driven through the Flexiv controller (``flexivrdk.Gripper``), sharing the arm's connection.

The RDK allows one connection per robot, so this gripper borrows the connected :class:`FlexivArm`'s
``Robot``. Whether the RDK drives a Robotiq 2F-85 depends on the controller's tool configuration; the
Modbus backend in ``hardware.robotiq`` is the default for that gripper.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from hardware.config import StrictModel
from hardware.errors import ConnectionLostError, DeviceNotConnectedError, HardwareError
from hardware.flexiv.arm import FlexivArm
from hardware.interfaces import Clock, Gripper
from hardware.types import GripperState

_POLL_PERIOD = 0.02  # s between gripper state reads


class FlexivGripperConfig(StrictModel):
    """A gripper configured on the Flexiv controller."""

    type: Literal["flexiv"] = "flexiv"
    name: str = Field(min_length=1, description="gripper name as configured on the controller")
    max_width: float = Field(default=0.085, gt=0.0)
    speed: float = Field(default=0.1, gt=0.0, le=0.15, description="default jaw speed, m/s")
    force: float = Field(default=60.0, ge=20.0, le=235.0, description="default grip force, N")
    width_tolerance: float = Field(
        default=0.002, gt=0.0, description="m from the target that counts as there"
    )
    min_held_width: float = Field(default=0.004, ge=0.0, description="below this the jaws closed on nothing")
    timeout: float = Field(default=5.0, gt=0.0, description="s a single jaw motion may take")
    init_on_connect: bool = Field(default=True, description="run Init() (a full stroke) on connect")


class FlexivGripper(Gripper):
    """Parallel gripper over ``flexivrdk.Gripper``.

    Args:
        arm: the Flexiv arm whose RDK connection the gripper uses; connect it first.
        config: gripper name on the controller, defaults and timeouts.
        clock: paces the state polling (wall time by default).
    """

    def __init__(self, arm: FlexivArm, config: FlexivGripperConfig, *, clock: Clock | None = None) -> None:
        self.arm = arm
        self.config = config
        self.clock = clock or arm.clock
        self._gripper: Any = None
        self._last_target = config.max_width

    @property
    def max_width(self) -> float:
        """Full opening, m."""
        return self.config.max_width

    @property
    def is_connected(self) -> bool:
        """Whether the gripper is enabled and the arm's connection is up."""
        return self._gripper is not None and self.arm.is_connected

    def connect(self) -> None:
        """Enable the named gripper on the controller and (optionally) initialise it.

        Raises:
            DeviceNotConnectedError: if the arm is not connected.
            ConnectionLostError: if the controller refuses the gripper.
        """
        if self.is_connected:
            return
        robot = self.arm.robot
        try:
            gripper = self.arm.sdk.Gripper(robot)
            gripper.Enable(self.config.name)
            if self.config.init_on_connect:
                gripper.Init()
        except Exception as err:
            raise ConnectionLostError(
                f"the controller could not enable the gripper {self.config.name!r}: {err}; check its name "
                "and tool configuration on the controller"
            ) from err
        self._gripper = gripper
        if self.config.init_on_connect:
            self._wait_until_still("Init()")

    def disconnect(self) -> None:
        """Stop the jaws and release the handle (idempotent)."""
        if self._gripper is not None:
            try:
                self._gripper.Stop()
            except Exception as err:  # the arm's connection may be gone already
                raise ConnectionLostError(f"gripper Stop() failed: {err}") from err
            finally:
                self._gripper = None

    def move(self, width: float, *, speed: float | None = None, force: float | None = None) -> float:
        """Move the jaws to ``width`` (m); blocks. Returns the time taken (s).

        Raises:
            ValueError: if width, speed or force is out of range.
        """
        if not 0.0 <= width <= self.max_width:
            raise ValueError(f"width must be within [0, {self.max_width}] m, got {width}")
        speed, force = self._speed_force(speed, force)
        start = self.clock.now()
        self._call("Move", width, speed, force)
        self._last_target = width
        self._wait_until_still("Move()")
        return self.clock.now() - start

    def grasp(self, *, speed: float | None = None, force: float | None = None) -> float:
        """Close under force control until the jaws stall; blocks. Returns the time taken (s).

        The RDK's force-controlled ``Grasp`` takes only a force; the closing speed is the controller's.
        """
        _, force = self._speed_force(speed, force)
        start = self.clock.now()
        self._call("Grasp", force)
        self._last_target = 0.0
        self._wait_until_still("Grasp()")
        return self.clock.now() - start

    def state(self) -> GripperState:
        """Width, stall-on-object flag and motion flag from the controller."""
        states = self._call("states")
        width = float(states.width)
        moving = bool(states.is_moving)
        short_of_target = width > self._last_target + self.config.width_tolerance
        detected = not moving and short_of_target and width > self.config.min_held_width
        return GripperState(width=width, object_detected=detected, is_moving=moving)

    def _speed_force(self, speed: float | None, force: float | None) -> tuple[float, float]:
        speed = self.config.speed if speed is None else speed
        force = self.config.force if force is None else force
        if not 0.0 < speed <= 0.15:
            raise ValueError(f"speed must be within (0, 0.15] m/s, got {speed}")
        if not 20.0 <= force <= 235.0:
            raise ValueError(f"force must be within [20, 235] N, got {force}")
        return speed, force

    def _wait_until_still(self, what: str) -> None:
        # One poll period first: right after a command the controller may not report motion yet.
        deadline = self.clock.now() + self.config.timeout
        self.clock.sleep(_POLL_PERIOD)
        while bool(self._call("states").is_moving):
            if self.clock.now() >= deadline:
                self._call("Stop")
                raise HardwareError(f"gripper {what} did not finish within {self.config.timeout} s")
            self.clock.sleep(_POLL_PERIOD)

    def _call(self, name: str, *args: Any) -> Any:
        if not self.is_connected:
            raise DeviceNotConnectedError("the Flexiv gripper is not connected; connect the arm, then it")
        try:
            return getattr(self._gripper, name)(*args)
        except Exception as err:
            raise ConnectionLostError(f"gripper {name}() failed: {err}") from err
