"""A simulated 2F-85 register file behind a pymodbus-shaped serial client, recording every request.

The device follows the real command/status protocol: activation completes some time after the
activate bit rises, fingers travel at the commanded speed on the clock, and an object at
``object_count`` stops a closing motion with the "contact while closing" status.
``pymodbus_modules(device)`` returns the ``pymodbus`` and ``pymodbus.client`` modules for ``sys.modules``.
"""

from __future__ import annotations

import sys
import types
from dataclasses import dataclass
from typing import Any

from tests.doubles import CallLog, FakeClock

COMMAND_ADDRESS = 0x03E8
STATUS_ADDRESS = 0x07D0


class FakeRobotiq2F85:
    """The gripper's side of the bus."""

    def __init__(self, *, clock: FakeClock, slave_id: int = 9) -> None:
        self.clock = clock
        self.slave_id = slave_id
        self.log = CallLog(clock)
        self.command = [0, 0, 0]
        self.position = 0.0  # counts
        self.object_count: int | None = None
        self.stroke_end = 230  # counts where the fingers touch
        self.activation_time = 0.5  # s
        self.fault = 0
        self.online = True
        self._activated_at: float | None = None
        self._motion_from: tuple[float, float] | None = None  # (time, position) when the last go-to began

    @property
    def action(self) -> int:
        return self.command[0] >> 8

    def write(self, address: int, values: list[int]) -> None:
        if address != COMMAND_ADDRESS or len(values) > 3:
            raise ValueError(f"the 2F-85 accepts writes of up to 3 registers at 0x03E8, got {address:#x}")
        was_active = bool(self.action & 0x01)
        self.position = self._position_now()
        self.command[: len(values)] = [v & 0xFFFF for v in values]
        if not self.action & 0x01:
            self._activated_at = None
        elif not was_active:
            self._activated_at = self.clock.now()
        self._motion_from = (self.clock.now(), self.position) if self.action & 0x08 else None

    def status_registers(self) -> list[int]:
        activated = bool(self.action & 0x01)
        ready = activated and self._activated_at is not None
        ready = ready and self.clock.now() - self._activated_at >= self.activation_time  # type: ignore[operator]
        gsta = 3 if ready else (1 if activated else 0)
        going = bool(self.action & 0x08) and ready
        position = self._position_now()
        request = self.command[1] & 0xFF
        gobj = 0
        if going:
            target, contact = self._stop(request)
            if abs(position - target) < 1e-6:
                gobj = 2 if contact else 3
        gripper = (1 if activated else 0) | (0x08 if going else 0) | (gsta << 4) | (gobj << 6)
        return [gripper << 8, (self.fault << 8) | request, (round(position) << 8) | 0]

    def _stop(self, request: int) -> tuple[float, bool]:
        """Where a go-to toward ``request`` ends and whether it ends on an object."""
        start = self._motion_from[1] if self._motion_from else self.position
        if self.object_count is not None and start < self.object_count <= request:
            return float(self.object_count), True
        return float(min(request, self.stroke_end)), False

    def _position_now(self) -> float:
        if self._motion_from is None:
            return self.position
        t0, p0 = self._motion_from
        target, _ = self._stop(self.command[1] & 0xFF)
        speed_mm_s = 20.0 + (self.command[2] >> 8) / 255 * 130.0
        travelled = speed_mm_s * 227 / 85 * (self.clock.now() - t0)  # counts
        if travelled >= abs(target - p0):
            return target
        return p0 + travelled * (1 if target > p0 else -1)


@dataclass
class Result:
    registers: list[int]
    error: bool = False

    def isError(self) -> bool:
        return self.error


def pymodbus_modules(
    device: FakeRobotiq2F85, *, unit_keyword: str = "device_id"
) -> dict[str, types.ModuleType]:
    """``pymodbus`` and ``pymodbus.client`` modules whose ``ModbusSerialClient`` reaches ``device``.

    ``unit_keyword`` is the slave-id keyword of the pymodbus release being imitated (3.10+: device_id).
    """

    class ModbusSerialClient:
        def __init__(self, port: str, **settings: object) -> None:
            device.log.record("ModbusSerialClient", port, **settings)
            self.port = port

        def connect(self) -> bool:
            device.log.record("connect")
            return device.online

        def close(self) -> None:
            device.log.record("close")

        def _unit(self, unit: int) -> bool:
            return device.online and unit == device.slave_id

        def read_input_registers(self, address: int, *, count: int = 1, **unit: int) -> Result:
            device.log.record("read_input_registers", address, count=count, **unit)
            if not self._unit(unit[unit_keyword]) or address != STATUS_ADDRESS:
                return Result([], error=True)
            return Result(device.status_registers()[:count])

        def read_holding_registers(self, address: int, *, count: int = 1, **unit: int) -> Result:
            device.log.record("read_holding_registers", address, count=count, **unit)
            if not self._unit(unit[unit_keyword]) or address != COMMAND_ADDRESS:
                return Result([], error=True)
            return Result(device.command[:count])

        def write_registers(self, address: int, values: list[int], **unit: int) -> Result:
            device.log.record("write_registers", address, list(values), **unit)
            if not self._unit(unit[unit_keyword]):
                return Result([], error=True)
            device.write(address, list(values))
            return Result([])

    _with_unit_keyword(ModbusSerialClient, unit_keyword)
    package = types.ModuleType("pymodbus")
    client = types.ModuleType("pymodbus.client")
    client.ModbusSerialClient = ModbusSerialClient  # type: ignore[attr-defined]
    package.client = client  # type: ignore[attr-defined]
    return {"pymodbus": package, "pymodbus.client": client}


def _with_unit_keyword(cls: type, keyword: str) -> None:
    """Give the read methods an explicit ``keyword`` parameter, as pymodbus's signatures have."""
    import inspect

    for name in ("read_input_registers", "read_holding_registers", "write_registers"):
        method = getattr(cls, name)
        sig = inspect.signature(method)
        params = [p for p in sig.parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
        params.append(inspect.Parameter(keyword, inspect.Parameter.KEYWORD_ONLY, default=1))
        params.append(inspect.Parameter("kwargs", inspect.Parameter.VAR_KEYWORD))
        method.__signature__ = sig.replace(parameters=params)


def install(monkeypatch: Any, *, unit_keyword: str = "device_id", **kwargs: Any) -> FakeRobotiq2F85:
    """Put fake ``pymodbus`` modules reaching a new simulated 2F-85 into ``sys.modules``; return it."""
    device = FakeRobotiq2F85(**kwargs)
    for name, module in pymodbus_modules(device, unit_keyword=unit_keyword).items():
        monkeypatch.setitem(sys.modules, name, module)
    return device
