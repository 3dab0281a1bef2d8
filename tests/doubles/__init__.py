"""Test doubles of the vendor SDKs (flexivrdk, pyrealsense2, the Modbus client) that record every call.

They stand in for the vendor packages only, injected with ``monkeypatch.setitem(sys.modules, ...)`` where
the backends import them; the project's own logic always runs for real. The package never imports these.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hardware.interfaces import Clock


class FakeClock(Clock):
    """A clock that only moves when slept: tests run instantly and can read command times exactly."""

    def __init__(self, start: float = 100.0) -> None:
        self.time = start
        self.sleeps: list[float] = []

    def now(self) -> float:
        return self.time

    def sleep(self, seconds: float) -> None:
        if seconds < 0:
            raise ValueError(f"negative sleep {seconds}")
        self.sleeps.append(seconds)
        self.time += seconds


@dataclass(frozen=True)
class Call:
    """One recorded vendor call: its name, arguments and the clock time it was made."""

    name: str
    args: tuple[Any, ...] = ()
    kwargs: dict[str, Any] = field(default_factory=dict)
    time: float = 0.0


class CallLog:
    """An ordered record of vendor calls."""

    def __init__(self, clock: Clock | None = None) -> None:
        self.clock = clock
        self.calls: list[Call] = []

    def record(self, name: str, *args: Any, **kwargs: Any) -> None:
        stamp = self.clock.now() if self.clock is not None else 0.0
        self.calls.append(Call(name, args, kwargs, stamp))

    def named(self, *names: str) -> list[Call]:
        """The calls with one of ``names``, in order."""
        return [c for c in self.calls if c.name in names]

    def names(self) -> list[str]:
        """Every call's name, in order."""
        return [c.name for c in self.calls]
