"""A Robotiq 2F-85 over Modbus RTU (RS-485, 115200 8N1, slave 9) as a Gripper.

The gripper talks to a minimal :class:`ModbusClient` (read/write registers). The default client wraps
pymodbus, imported when the gripper is constructed (optional extra ``real``); tests hand in their own.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Sequence
from typing import Any, Literal, Protocol

from pydantic import Field

from hardware.config import StrictModel
from hardware.errors import ConnectionLostError, DeviceNotConnectedError, HardwareError, MissingExtraError
from hardware.interfaces import Clock, Gripper, WallClock
from hardware.robotiq.registers import (
    COMMAND_ADDRESS,
    DEFAULT_SLAVE_ID,
    OBJECT_MOVING,
    STATUS_ADDRESS,
    STATUS_REGISTERS,
    Command,
    Scaling,
    Status,
)
from hardware.types import GripperState

_POLL_PERIOD = 0.02  # s between status reads


class ModbusClient(Protocol):
    """The few Modbus operations the gripper needs (addresses are register numbers, values 16-bit)."""

    def connect(self) -> None:
        """Open the bus."""

    def close(self) -> None:
        """Close the bus."""

    def read_holding_registers(self, address: int, count: int) -> list[int]:
        """Function code 03."""

    def read_input_registers(self, address: int, count: int) -> list[int]:
        """Function code 04."""

    def write_registers(self, address: int, values: Sequence[int]) -> None:
        """Function code 16."""


class PymodbusClient:
    """:class:`ModbusClient` over pymodbus's ``ModbusSerialClient`` (RTU framing).

    Raises:
        MissingExtraError: if pymodbus is not installed.
    """

    def __init__(
        self, port: str, *, slave_id: int = DEFAULT_SLAVE_ID, baudrate: int = 115200, timeout: float = 0.2
    ):
        try:
            client_module = importlib.import_module("pymodbus.client")
        except ImportError as err:
            raise MissingExtraError("pymodbus") from err
        self.port = port
        self.slave_id = slave_id
        self._client = client_module.ModbusSerialClient(
            port=port, baudrate=baudrate, bytesize=8, parity="N", stopbits=1, timeout=timeout
        )
        # pymodbus renamed the unit keyword over its 3.x releases (slave -> device_id).
        params = inspect.signature(self._client.read_input_registers).parameters
        self._unit_kw = next((k for k in ("device_id", "slave", "unit") if k in params), "slave")

    def connect(self) -> None:
        """Open the serial port."""
        if not self._client.connect():
            raise ConnectionLostError(f"cannot open the Modbus port {self.port!r}; check the RS-485 adapter")

    def close(self) -> None:
        """Close the serial port."""
        self._client.close()

    def read_holding_registers(self, address: int, count: int) -> list[int]:
        """Read ``count`` holding registers from ``address``."""
        return self._registers(self._client.read_holding_registers(address, count=count, **self._unit()))

    def read_input_registers(self, address: int, count: int) -> list[int]:
        """Read ``count`` input registers from ``address``."""
        return self._registers(self._client.read_input_registers(address, count=count, **self._unit()))

    def write_registers(self, address: int, values: Sequence[int]) -> None:
        """Write ``values`` to consecutive registers from ``address``."""
        self._check(self._client.write_registers(address, list(values), **self._unit()))

    def _unit(self) -> dict[str, int]:
        return {self._unit_kw: self.slave_id}

    def _check(self, result: Any) -> Any:
        if result is None or result.isError():
            raise ConnectionLostError(
                f"Modbus request to slave {self.slave_id} on {self.port!r} failed: {result}"
            )
        return result

    def _registers(self, result: Any) -> list[int]:
        return [int(r) for r in self._check(result).registers]


class RobotiqConfig(StrictModel):
    """A 2F-85 on an RS-485 port."""

    type: Literal["robotiq"] = "robotiq"
    port: str = Field(min_length=1, description="serial port of the RS-485 adapter")
    slave_id: int = Field(default=DEFAULT_SLAVE_ID, ge=1, le=247)
    baudrate: int = Field(default=115200, gt=0)
    max_width: float = Field(default=0.085, gt=0.0)
    open_count: int = Field(default=3, ge=0, le=255, description="position count when fully open")
    closed_count: int = Field(
        default=230, ge=0, le=255, description="position count with the fingers touching"
    )
    speed: float = Field(default=0.1, ge=0.02, le=0.15, description="default jaw speed, m/s")
    force: float = Field(default=60.0, ge=20.0, le=235.0, description="default grip force, N")
    timeout: float = Field(default=5.0, gt=0.0, description="s a single jaw motion may take")
    activation_timeout: float = Field(default=10.0, gt=0.0)
    modbus_timeout: float = Field(default=0.2, gt=0.0, description="s per Modbus request")


class RobotiqGripper(Gripper):
    """Robotiq 2F-85 over Modbus RTU.

    Args:
        config: port, slave id, scaling and defaults.
        client: the Modbus client (default: :class:`PymodbusClient` on ``config.port``).
        clock: paces status polling (wall time by default).
    """

    def __init__(
        self, config: RobotiqConfig, *, client: ModbusClient | None = None, clock: Clock | None = None
    ):
        self.config = config
        self.scaling = Scaling(config.max_width, config.open_count, config.closed_count)
        self.client: ModbusClient = client or PymodbusClient(
            config.port, slave_id=config.slave_id, baudrate=config.baudrate, timeout=config.modbus_timeout
        )
        self.clock = clock or WallClock()
        self._connected = False
        self._bus_open = False

    @property
    def max_width(self) -> float:
        """Full opening, m."""
        return self.config.max_width

    @property
    def is_connected(self) -> bool:
        """Whether the bus is open and the gripper activated."""
        return self._connected

    def connect(self) -> None:
        """Open the bus and activate the gripper if needed (activation runs a full stroke).

        Raises:
            ConnectionLostError: if the bus cannot be opened or the gripper does not answer.
            HardwareError: if activation reports a fault or does not complete in time.
        """
        if self._connected:
            return
        status = self.probe()
        if not status.ready:
            self.client.write_registers(COMMAND_ADDRESS, Command(activate=False).registers())  # reset first
            self.client.write_registers(COMMAND_ADDRESS, Command(activate=True).registers())
            deadline = self.clock.now() + self.config.activation_timeout
            while not (status := self._status()).ready:
                if self.clock.now() >= deadline:
                    raise HardwareError(
                        f"the 2F-85 did not finish activating within {self.config.activation_timeout} s"
                    )
                self.clock.sleep(_POLL_PERIOD)
        self._connected = True

    def probe(self) -> Status:
        """Open the bus if needed and read the status without moving anything (for diagnostics)."""
        if not self._bus_open:
            self.client.connect()
            self._bus_open = True
        return self._status()

    def disconnect(self) -> None:
        """Close the bus; the fingers hold their last command (idempotent)."""
        if self._bus_open:
            self.client.close()
        self._bus_open = False
        self._connected = False

    def move(self, width: float, *, speed: float | None = None, force: float | None = None) -> float:
        """Move the fingers to ``width`` m; blocks until they arrive or stall. Returns the time taken (s)."""
        return self._go(self.scaling.position_count(width), speed, force)

    def grasp(self, *, speed: float | None = None, force: float | None = None) -> float:
        """Close fully until the fingers stall on an object or touch; blocks. Returns the time taken (s)."""
        return self._go(255, speed, force)  # past closed_count, so the fingers squeeze what they touch

    def state(self) -> GripperState:
        """Width from the measured position count and the object-detected status."""
        self._require()
        status = self._status()
        moving = status.going and status.object_status == OBJECT_MOVING
        return GripperState(
            width=self.scaling.width(status.position),
            object_detected=status.object_detected,
            is_moving=moving,
        )

    def _go(self, position: int, speed: float | None, force: float | None) -> float:
        self._require()
        command = Command(
            activate=True,
            go_to=True,
            position=position,
            speed=self.scaling.speed_count(self.config.speed if speed is None else speed),
            force=self.scaling.force_count(self.config.force if force is None else force),
        )
        start = self.clock.now()
        self.client.write_registers(COMMAND_ADDRESS, command.registers())
        deadline = start + self.config.timeout
        while True:
            status = self._status()
            # The echo confirms the gripper took this command, so a stale "arrived" is not read as done.
            if status.position_request == position and status.object_status != OBJECT_MOVING:
                return self.clock.now() - start
            if self.clock.now() >= deadline:
                raise HardwareError(
                    f"the 2F-85 did not reach position {position} within {self.config.timeout} s"
                )
            self.clock.sleep(_POLL_PERIOD)

    def _status(self) -> Status:
        status = Status.from_registers(self.client.read_input_registers(STATUS_ADDRESS, STATUS_REGISTERS))
        if status.fault_message is not None and status.fault not in (0x05, 0x07):
            raise HardwareError(f"the 2F-85 reports a fault: {status.fault_message}")
        return status

    def _require(self) -> None:
        if not self._connected:
            raise DeviceNotConnectedError("the 2F-85 is not connected; call connect() first")
