"""The timeline of a pick loop: every cycle's phases as they happened, and the serial, executed and
bound totals.

Each phase has a kind. Capture and compute (perception, inference, checks) can run while the arm moves
out of the cameras' view; motion and gripper phases are physical; verification reads the gripper
between physical phases. Every phase has its start on the run's cell timeline: a phase the loop ran in
turn starts where the one before it ended; a phase that ran beside the motion (a pipelined loop's
capture during the carry, the inference in its worker) keeps the start it was given and moves nothing.
One run yields three figures:

- serial: the sum of every phase, what the same phases take one after another;
- executed (``pipelined`` in the totals and reports): the end of the last phase on the timeline, what
  the loop took; equal to serial when nothing overlapped;
- bound: the time-optimal cycle of each executed pick at the arm's and the gripper's limits with zero
  capture, compute and verification (:mod:`adqn.pickloop.bound`).

The records are measured on the cell by :mod:`adqn.pickloop.timing`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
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
        start: seconds on the run's cell timeline at which it started; None until the timeline places
            it after the phase before it (set beforehand only for a phase that ran beside others).
        overlap: seconds at its start that ran beside the phase before it (jaws that began to open
            during the carry, an approach that started with the jaws' pre-shaping): the timeline
            places it that much earlier.
    """

    name: str
    kind: PhaseKind
    duration: float
    bound: float = 0.0
    clear_from: float | None = None
    wall: float | None = None
    start: float | None = None
    overlap: float = 0.0

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form."""
        return {
            "name": self.name,
            "kind": self.kind.value,
            "duration_s": self.duration,
            "bound_s": self.bound,
            "clear_from_s": self.clear_from,
            "wall_s": self.wall,
            "start_s": self.start,
            "overlap_s": self.overlap,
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
        rechecked: the decision made during the previous carry was made again on a fresh frame, since
            the scene had changed where it acts.
        optimal: a pick's time-optimal cycle (:mod:`adqn.pickloop.bound`), s; None: the cycle's bound
            is the sum of its phases' bounds.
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
    rechecked: bool = False
    optimal: float | None = None

    @property
    def duration(self) -> float:
        """Serial duration of the cycle, s."""
        return float(sum(phase.duration for phase in self.phases))

    @property
    def bound(self) -> float:
        """Duration at the physical bound, s: a pick's time-optimal cycle, else its phases' bounds."""
        if self.optimal is not None:
            return self.optimal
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
            "rechecked": self.rechecked,
            "phases": [phase.to_dict() for phase in self.phases],
        }


@dataclass(frozen=True)
class Totals:
    """Serial, executed (``pipelined``) and bound time of a run (s) and what overlapping hid."""

    serial: float
    pipelined: float
    bound: float
    hidden: float


@dataclass
class Timeline:
    """All cycles of a run, in order, each phase placed on the run's cell timeline.

    Attributes:
        cycles: the finished cycles.
        cursor: where the loop's own sequence of phases has reached, s (the next phase starts here).
        ends: per cycle, the end of its last phase on the timeline, s.
    """

    cycles: list[CycleRecord] = field(default_factory=list)
    cursor: float = 0.0
    ends: list[float] = field(default_factory=list)

    def add(self, cycle: CycleRecord) -> None:
        """Append a finished cycle, placing each phase without a start where the one before it ended."""
        cycle.phases, end = self._place(cycle.phases)
        self.cycles.append(cycle)
        self.ends.append(end)

    def add_to_last(self, phases: list[PhaseRecord]) -> None:
        """Place ``phases``, which ran after the last cycle had ended (the last pick's release check at
        the end of a run), and append them to it."""
        if not self.cycles:
            raise ValueError("no cycle to add phases to")
        placed, end = self._place(phases)
        self.cycles[-1].phases += placed
        self.ends[-1] = max(self.ends[-1], end)

    def _place(self, phases: list[PhaseRecord]) -> tuple[list[PhaseRecord], float]:
        """``phases`` placed, each without a start where the one before it ended, and where they end."""
        placed = []
        end = self.cursor
        for phase in phases:
            if phase.start is None:
                start = self.cursor - phase.overlap
                phase = replace(phase, start=start)
                self.cursor = max(self.cursor, start + phase.duration)
            end = max(end, float(phase.start or 0.0) + phase.duration)
            placed.append(phase)
        return placed, end

    def cursor_after(self, phases: list[PhaseRecord]) -> float:
        """Where the loop's own sequence will have reached once ``phases`` (a cycle's so far) are placed
        as :meth:`add` places them, s: a phase that overlaps the one before it (an approach that started
        with the jaws' pre-shaping) advances it by less than its duration. Nothing is placed."""
        cursor = self.cursor
        for phase in phases:
            if phase.start is None:
                cursor = max(cursor, cursor - phase.overlap + phase.duration)
        return cursor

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

    @property
    def executed_time(self) -> float:
        """The end of the last phase on the timeline, s: what the run took."""
        return max([self.cursor, *self.ends])

    def totals(self) -> Totals:
        """Serial, executed and bound time of the whole run."""
        serial, executed = self.serial_time, self.executed_time
        bound = float(sum(cycle.bound for cycle in self.cycles))
        return Totals(serial=serial, pipelined=executed, bound=bound, hidden=serial - executed)

    def phase_totals(self) -> dict[str, tuple[PhaseKind, float, int]]:
        """Per phase name: its kind, total seconds and how many times it ran (first-seen order)."""
        totals: dict[str, tuple[PhaseKind, float, int]] = {}
        for cycle in self.cycles:
            for phase in cycle.phases:
                kind, total, count = totals.get(phase.name, (phase.kind, 0.0, 0))
                totals[phase.name] = (kind, total + phase.duration, count + 1)
        return totals
