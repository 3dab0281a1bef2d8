"""How a pick-loop run ends: the stop value a cycle returns, and the run's result."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

from adqn.pickloop.config import LoopConfig
from adqn.pickloop.timeline import Outcome, Timeline


class StopReason(str, Enum):
    """Why a run ended."""

    CLEAR = "clear"
    PICKS = "picks"
    DURATION = "duration"
    MAX_ACTIONS = "max_actions"
    INTERRUPTED = "interrupted"
    SERVER_UNAVAILABLE = "server_unavailable"
    SERVER_REFUSED = "server_refused"
    MODEL_CHANGED = "model_changed"
    HARDWARE_FAULT = "hardware_fault"
    MOTION_REFUSED = "motion_refused"
    NO_OBSERVATION = "no_observation"
    NO_VALID_ACTION = "no_valid_action"
    STUCK_IN_JAWS = "stuck_in_jaws"


# Stops that are faults: the cycle that returned one ends as a fault. A run also ends, with its last
# cycle's outcome kept, on what the cameras saw or the decider proposed (clear, no observation, no
# valid action) and on its limits (picks, duration, actions, a requested stop).
FAULTS = frozenset(
    {
        StopReason.SERVER_UNAVAILABLE,
        StopReason.SERVER_REFUSED,
        StopReason.MODEL_CHANGED,
        StopReason.HARDWARE_FAULT,
        StopReason.MOTION_REFUSED,
        StopReason.INTERRUPTED,
        StopReason.STUCK_IN_JAWS,
    }
)


@dataclass(frozen=True)
class Stop:
    """The run must end: why, in a word and in a line."""

    reason: StopReason
    detail: str

    @property
    def is_fault(self) -> bool:
        """Whether it is a fault (a cycle that returns it ends as one)."""
        return self.reason in FAULTS


@dataclass
class LoopResult:
    """What a run did and why it ended.

    ``wall_time`` is the run's wall-clock duration on this machine; ``cell_clock_time`` is how far the
    cell's clock advanced (simulated seconds in simulation: the physical phases; wall time on a real cell).
    """

    timeline: Timeline
    stop_reason: StopReason
    stop_detail: str
    decider: str
    cameras: tuple[str, ...]
    capture_time_per_frame: float | None
    pipelining: bool
    wall_time: float
    cell_clock_time: float = 0.0
    judge: dict[str, object] | None = None
    extras: dict[str, object] = field(default_factory=dict)
    repeated_failures: int = 0  # failed grasps at a spot where two had failed in a row (adqn.agents.memory)


def limit_reached(config: LoopConfig, timeline: Timeline, stop_requested: bool) -> Stop | None:
    """The stop of a run that has reached one of ``config``'s limits (or was asked to stop), if any."""
    picks = timeline.count(Outcome.PICKED)
    if config.max_picks is not None and picks >= config.max_picks:
        return Stop(StopReason.PICKS, f"{picks} picks reached")
    if config.max_duration is not None and timeline.serial_time >= config.max_duration:
        return Stop(StopReason.DURATION, f"{timeline.serial_time:.1f} s reached")
    if config.max_actions is not None and timeline.actions >= config.max_actions:
        return Stop(StopReason.MAX_ACTIONS, f"{timeline.actions} actions reached")
    if stop_requested:
        return Stop(StopReason.INTERRUPTED, "stop requested (Ctrl-C): the last motion finished")
    return None
