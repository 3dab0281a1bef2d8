"""The Robotiq 2F-85 Modbus RTU register map: command and status bytes, and their unit scaling.

Command (output) registers start at 0x03E8 and status (input) registers at 0x07D0; each 16-bit register
holds two bytes, high byte first. Command bytes: action request, reserved, reserved, position request,
speed, force. Status bytes: gripper status, reserved, fault status, position request echo, position,
motor current. Position counts run from open (0) to closed (255); speed and force counts span the
gripper's 20-150 mm/s and 20-235 N.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

COMMAND_ADDRESS = 0x03E8
STATUS_ADDRESS = 0x07D0
COMMAND_REGISTERS = 3
STATUS_REGISTERS = 3
DEFAULT_SLAVE_ID = 9

# Action request bits.
ACT = 0x01  # activate
GTO = 0x08  # go to the requested position
ATR = 0x10  # automatic release (emergency)

# gSTA: activation status; gOBJ: object detection.
ACTIVATION_COMPLETE = 3
OBJECT_MOVING = 0
OBJECT_CONTACT_OPENING = 1
OBJECT_CONTACT_CLOSING = 2
OBJECT_AT_POSITION = 3

MIN_SPEED, MAX_SPEED = 0.020, 0.150  # m/s
MIN_FORCE, MAX_FORCE = 20.0, 235.0  # N

FAULTS = {
    0x05: "action delayed: activation (or reactivation) must complete first",
    0x07: "the activation bit must be set before an action",
    0x08: "maximum operating temperature exceeded; let the gripper cool down",
    0x09: "no communication for at least one second",
    0x0A: "under the minimum operating voltage",
    0x0B: "automatic release in progress",
    0x0C: "internal fault; contact Robotiq support",
    0x0D: "activation fault: check that nothing blocks the fingers",
    0x0E: "overcurrent triggered",
    0x0F: "automatic release completed",
}


def _byte(value: int, what: str) -> int:
    if not 0 <= value <= 255:
        raise ValueError(f"{what} must be a byte (0-255), got {value}")
    return value


@dataclass(frozen=True)
class Command:
    """One write of the three command registers."""

    activate: bool
    go_to: bool = False
    position: int = 0
    speed: int = 0
    force: int = 0
    auto_release: bool = False

    def registers(self) -> list[int]:
        """The three 16-bit register values, high byte first."""
        action = (
            (ACT if self.activate else 0) | (GTO if self.go_to else 0) | (ATR if self.auto_release else 0)
        )
        position = _byte(self.position, "position")
        return [action << 8, position, (_byte(self.speed, "speed") << 8) | _byte(self.force, "force")]


@dataclass(frozen=True)
class Status:
    """The decoded status registers."""

    activated: bool
    going: bool
    activation: int
    object_status: int
    fault: int
    position_request: int
    position: int
    current: int

    @classmethod
    def from_registers(cls, registers: Sequence[int]) -> Status:
        """Decode the three status registers read from 0x07D0.

        Raises:
            ValueError: if fewer than three registers are given.
        """
        if len(registers) < STATUS_REGISTERS:
            raise ValueError(f"expected {STATUS_REGISTERS} status registers, got {len(registers)}")
        status, fault_echo, position_current = (int(r) & 0xFFFF for r in registers[:STATUS_REGISTERS])
        gripper = status >> 8
        return cls(
            activated=bool(gripper & 0x01),
            going=bool(gripper & 0x08),
            activation=(gripper >> 4) & 0x03,
            object_status=(gripper >> 6) & 0x03,
            fault=(fault_echo >> 8) & 0x0F,
            position_request=fault_echo & 0xFF,
            position=position_current >> 8,
            current=position_current & 0xFF,
        )

    @property
    def ready(self) -> bool:
        """Activation has completed."""
        return self.activated and self.activation == ACTIVATION_COMPLETE

    @property
    def object_detected(self) -> bool:
        """The fingers stopped on contact (while opening or closing)."""
        return self.object_status in (OBJECT_CONTACT_OPENING, OBJECT_CONTACT_CLOSING)

    @property
    def fault_message(self) -> str | None:
        """What the fault code means, or None without a fault."""
        if self.fault == 0:
            return None
        return FAULTS.get(self.fault, f"fault code 0x{self.fault:02X} (see the 2F-85 manual)")


@dataclass(frozen=True)
class Scaling:
    """Maps metres, m/s and newtons to register counts.

    After activation the fingers span about counts ``open_count`` (fully open, ``max_width``) to
    ``closed_count`` (touching); widths map linearly between them.
    """

    max_width: float = 0.085
    open_count: int = 3
    closed_count: int = 230

    def __post_init__(self) -> None:
        if not 0 <= self.open_count < self.closed_count <= 255:
            raise ValueError(
                f"need 0 <= open_count < closed_count <= 255, got {self.open_count}, {self.closed_count}"
            )

    def position_count(self, width: float) -> int:
        """Position request for an opening of ``width`` m."""
        if not 0.0 <= width <= self.max_width:
            raise ValueError(f"width must be within [0, {self.max_width}] m, got {width}")
        span = self.closed_count - self.open_count
        return round(self.closed_count - width / self.max_width * span)

    def width(self, count: int) -> float:
        """Opening in metres at position count ``count`` (clipped to [0, max_width])."""
        span = self.closed_count - self.open_count
        return min(max((self.closed_count - count) / span * self.max_width, 0.0), self.max_width)

    @staticmethod
    def speed_count(speed: float) -> int:
        """Speed request for ``speed`` m/s."""
        if not MIN_SPEED <= speed <= MAX_SPEED:
            raise ValueError(f"speed must be within [{MIN_SPEED}, {MAX_SPEED}] m/s, got {speed}")
        return round((speed - MIN_SPEED) / (MAX_SPEED - MIN_SPEED) * 255)

    @staticmethod
    def force_count(force: float) -> int:
        """Force request for ``force`` N."""
        if not MIN_FORCE <= force <= MAX_FORCE:
            raise ValueError(f"force must be within [{MIN_FORCE}, {MAX_FORCE}] N, got {force}")
        return round((force - MIN_FORCE) / (MAX_FORCE - MIN_FORCE) * 255)
