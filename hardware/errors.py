"""Project exceptions of the hardware layer.

Each subclasses the built-in that best describes it, so callers may catch either.
"""

from __future__ import annotations


class UnreachablePoseError(ValueError):
    """A Cartesian target cannot be reached within the soft joint limits."""


class JointLimitError(ValueError):
    """A joint target or trajectory sample lies outside the soft joint limits."""


class SafetyViolation(ValueError):
    """A command would leave the safe envelope (workspace box, table margin, speed scale)."""


# Errors that refuse one planned or commanded motion: the action fails, the cell carries on. The pick loop
# and the simulated training/evaluation environment both catch exactly these.
NOT_EXECUTABLE: tuple[type[ValueError], ...] = (UnreachablePoseError, JointLimitError, SafetyViolation)


class HardwareError(RuntimeError):
    """A device reported a fault, lost connection or refused a command."""


class DeviceNotConnectedError(HardwareError):
    """A device was used before ``connect()`` or after ``disconnect()``."""


class MissingExtraError(ImportError):
    """A real backend was imported without its vendor SDK."""

    def __init__(self, package: str, extra: str = "real") -> None:
        super().__init__(
            f"The Python package '{package}' is not installed. Install the optional extra with "
            f"`pip install -e '.[{extra}]'` (or `pip install {package}`) to use this backend."
        )
        self.package = package
        self.extra = extra


class EmergencyStopError(HardwareError):
    """The emergency stop is engaged: release it, then reconnect the device."""


class RobotFaultError(HardwareError):
    """The robot controller reported a fault (clear it on the controller, then reconnect)."""


class ConnectionLostError(HardwareError):
    """The connection to a device dropped or a vendor call failed without a reported fault."""


class KinematicsMismatchError(HardwareError):
    """The robot's reported flange pose disagrees with the model's forward kinematics."""
