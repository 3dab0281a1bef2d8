"""The timeline of a pick loop: every cycle's phases, and the serial, pipelined and bound totals.

Each phase has a kind. Capture and compute (perception, inference, checks) can run while the arm moves
out of the cameras' view; motion and gripper phases are physical; verification reads the gripper
between physical phases. One run yields three figures:

- serial: the sum of every phase, as the loop ran them;
- pipelined: the same phases, but each observation's capture and compute start as soon as the arm
  has left the fixed cameras' view (``clear_from`` of the motions before it) and overlap the rest of
  that motion, so only what sticks out beyond the motion counts;
- bound: every motion re-timed at the arm's full limits (velocity scale 1), gripper moves as
  measured, capture, compute and verification at zero.

The records are measured on the cell by :mod:`adqn.pickloop.timing`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

from adqn.actions import Action


class PhaseKind(str, Enum):
    """What a phase is, for the pipelining and the bound."""

    CAPTURE = "capture"
    COMPUTE = "compute"
    MOTION = "motion"
    GRIPPER = "gripper"
    VERIFY = "verify"


PHYSICAL = (PhaseKind.MOTION, PhaseKind.GRIPPER)
OVERLAPPABLE = (PhaseKind.CAPTURE, PhaseKind.COMPUTE)


class Outcome(str, Enum):
    """How a cycle ended."""

    PICKED = "picked"  # the jaws reported the object after the lift and still over the bin
    DROPPED = "dropped"  # the jaws held an object after the lift but no longer over the bin
    MISSED = "missed"  # the jaws closed on nothing
    SHIFTED = "shifted"
    NO_ACTION = "no_action"  # no proposed action passed the checks or could be executed
    CLEAR = "clear"  # the heightmap showed no object
    BAD_OBSERVATION = "bad_observation"  # the cameras saw too little of the workspace
    FAULT = "fault"  # the cycle ended in an error that stopped the loop


@dataclass(frozen=True)
class PhaseRecord:
    """One timed phase of a cycle.

    Attributes:
        name: e.g. ``capture``, ``inference``, ``approach``, ``close``, ``carry``.
        kind: capture, compute, motion, gripper or verify.
        duration: seconds on the cell's timeline (trajectory or gripper time for physical phases,
            measured wall time for compute, the modelled camera time for capture).
        bound: seconds at the physical bound (0 for capture, compute and verification).
        clear_from: seconds into a physical phase from which the arm stays out of the fixed cameras'
            view to the phase's end; None if it ends in view (or the cameras are on the arm).
        wall: measured wall-clock seconds where they differ from ``duration`` (a simulated capture's
            rendering time), else None.
    """

    name: str
    kind: PhaseKind
    duration: float
    bound: float = 0.0
    clear_from: float | None = None
    wall: float | None = None

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form."""
        return {
            "name": self.name,
            "kind": self.kind.value,
            "duration_s": self.duration,
            "bound_s": self.bound,
            "clear_from_s": self.clear_from,
            "wall_s": self.wall,
        }


@dataclass(frozen=True)
class Rejection:
    """A proposed action that was not executed, and why."""

    rank: int
    reason: str


@dataclass
class CycleRecord:
    """One observation and what followed it.

    Attributes:
        index: 0-based cycle number.
        phases: in the order they happened.
        outcome: how the cycle ended.
        action: the executed action (None when nothing was executed).
        rank: its rank among the proposed actions.
        proposed: how many actions the decider proposed.
        rejections: proposed actions skipped before the executed one.
        gripper_width: jaw width after the lift (grasps), m.
        object_pixels: heightmap pixels above the object threshold in this observation.
        judge: simulator facts after the cycle (simulation only; never used by the loop).
        detail: free text, e.g. the error that ended the run.
        timings: what the decider reported of its own stages (s), e.g. the server's inference.
    """

    index: int
    phases: list[PhaseRecord] = field(default_factory=list)
    outcome: Outcome = Outcome.NO_ACTION
    action: Action | None = None
    rank: int | None = None
    proposed: int = 0
    rejections: list[Rejection] = field(default_factory=list)
    gripper_width: float | None = None
    object_pixels: int | None = None
    judge: dict[str, object] | None = None
    detail: str | None = None
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Serial duration of the cycle, s."""
        return float(sum(phase.duration for phase in self.phases))

    @property
    def bound(self) -> float:
        """Duration at the physical bound, s."""
        return float(sum(phase.bound for phase in self.phases))

    @property
    def acted(self) -> bool:
        """Whether a primitive was executed."""
        return self.outcome in (Outcome.PICKED, Outcome.DROPPED, Outcome.MISSED, Outcome.SHIFTED)

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form."""
        return {
            "index": self.index,
            "outcome": self.outcome.value,
            "duration_s": self.duration,
            "bound_s": self.bound,
            "action": None if self.action is None else self.action.to_dict(),
            "rank": self.rank,
            "proposed": self.proposed,
            "rejections": [{"rank": r.rank, "reason": r.reason} for r in self.rejections],
            "gripper_width": self.gripper_width,
            "object_pixels": self.object_pixels,
            "judge": self.judge,
            "detail": self.detail,
            "decider_timings": self.timings,
            "phases": [phase.to_dict() for phase in self.phases],
        }


@dataclass(frozen=True)
class Totals:
    """Serial, pipelined and bound time of a run (s) and what the pipelining hid."""

    serial: float
    pipelined: float
    bound: float
    hidden: float


@dataclass
class Timeline:
    """All cycles of a run, in order."""

    cycles: list[CycleRecord] = field(default_factory=list)

    def add(self, cycle: CycleRecord) -> None:
        """Append a finished cycle."""
        self.cycles.append(cycle)

    def count(self, outcome: Outcome) -> int:
        """Cycles that ended with ``outcome``."""
        return sum(cycle.outcome is outcome for cycle in self.cycles)

    @property
    def actions(self) -> int:
        """Executed primitives."""
        return sum(cycle.acted for cycle in self.cycles)

    @property
    def serial_time(self) -> float:
        """Sum of every phase of every cycle, s."""
        return float(sum(cycle.duration for cycle in self.cycles))

    def hidden_per_cycle(self) -> list[float]:
        """Seconds of each cycle's capture and compute that pipelining hides behind earlier motion."""
        flat = [phase for cycle in self.cycles for phase in cycle.phases]
        starts = [0]
        for cycle in self.cycles:
            starts.append(starts[-1] + len(cycle.phases))
        hidden = []
        for i, cycle in enumerate(self.cycles):
            first = next((j for j, ph in enumerate(cycle.phases) if ph.kind is PhaseKind.CAPTURE), None)
            if first is None:
                hidden.append(0.0)
                continue
            at = starts[i] + first
            hidden.append(min(_window_before(flat, at), _compute_from(flat, at, starts[i + 1])))
        return hidden

    def totals(self) -> Totals:
        """Serial, pipelined and bound time of the whole run."""
        hidden = float(sum(self.hidden_per_cycle()))
        serial = self.serial_time
        bound = float(sum(cycle.bound for cycle in self.cycles))
        return Totals(serial=serial, pipelined=serial - hidden, bound=bound, hidden=hidden)

    def phase_totals(self) -> dict[str, tuple[PhaseKind, float, int]]:
        """Per phase name: its kind, total seconds and how many times it ran (first-seen order)."""
        totals: dict[str, tuple[PhaseKind, float, int]] = {}
        for cycle in self.cycles:
            for phase in cycle.phases:
                kind, total, count = totals.get(phase.name, (phase.kind, 0.0, 0))
                totals[phase.name] = (kind, total + phase.duration, count + 1)
        return totals


def _window_before(flat: list[PhaseRecord], at: int) -> float:
    """Physical time just before phase ``at`` during which the arm was already out of view."""
    window = 0.0
    j = at - 1
    while j >= 0 and flat[j].kind in PHYSICAL:
        phase = flat[j]
        if phase.clear_from is None:
            break
        window += phase.duration - phase.clear_from
        if phase.clear_from > 0.0:
            break  # the arm entered the clear region during this phase
        j -= 1
    return window


def _compute_from(flat: list[PhaseRecord], at: int, end: int) -> float:
    """Capture and compute time from phase ``at`` up to the cycle's first physical or verify phase."""
    total = 0.0
    for phase in flat[at:end]:
        if phase.kind not in OVERLAPPABLE:
            break
        total += phase.duration
    return total
