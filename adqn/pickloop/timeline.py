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
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.spatial import Delaunay

from adqn.actions import Action
from hardware.cell import Cell
from hardware.errors import UnreachablePoseError
from hardware.interfaces import Arm, ArmWrapper, Gripper, GripperWrapper
from hardware.kinematics import RobotModel
from hardware.motion import MotionPlanner
from hardware.primitives import Phase
from hardware.types import GripperState, JointTrajectory

# Phase names the primitives give their gripper moves and their straight-line moves.
GRIPPER_PHASES = frozenset({"open", "close", "release"})
LINEAR_PHASES = frozenset({"descend", "lift", "push", "retract"})
VIEW_SAMPLE_PERIOD = 1.0 / 60.0  # s between the trajectory samples tested against the cameras' view
HELD_OBJECT_DROP = 0.06  # m below the TCP that a held object may reach
GRIPPER_MAX_SPEED = 0.15  # m/s: the 2F-85's fastest stroke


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


class RecordingArm(ArmWrapper):
    """An Arm decorator that keeps every trajectory it executed, so the loop can analyse its motions."""

    def __init__(self, arm: Arm) -> None:
        super().__init__(arm)
        self.executed: list[JointTrajectory] = []

    def execute(self, trajectory: JointTrajectory) -> None:
        """Run the trajectory on the wrapped arm; keep it once it has run."""
        self.inner.execute(trajectory)
        self.executed.append(trajectory)

    def drain(self) -> list[JointTrajectory]:
        """The trajectories executed since the last drain."""
        executed, self.executed = self.executed, []
        return executed


class WatchedGripper(GripperWrapper):
    """A Gripper decorator that reads the jaws' state just before every full opening.

    Opening over the bin is the last moment a pick can be verified; :attr:`before_open` tells the
    loop whether the object was still held then, or was dropped on the way.
    """

    def __init__(self, gripper: Gripper) -> None:
        super().__init__(gripper)
        self.before_open: GripperState | None = None

    def open(self, *, speed: float | None = None) -> float:
        """Read the state, then open fully; returns the time the opening took (s)."""
        self.before_open = self.inner.state()
        return self.inner.open(speed=speed)


class ViewGuard:
    """Whether the arm is inside any fixed camera's view of the workspace.

    A camera's view is the convex hull of its optical centre and the workspace box (footprint times
    the heightmap's height range). The arm is the polyline through its joint origins, the flange, the
    TCP and a held object's lowest point below the TCP. With a camera on the arm there is nothing to
    overlap, so the arm always counts as in view.
    """

    def __init__(self, cell: Cell, cameras: Sequence[str]) -> None:
        ws = cell.config.workspace
        corners = np.array(
            [
                [x, y, z]
                for x in (ws.x_min, ws.x_max)
                for y in (ws.y_min, ws.y_max)
                for z in (ws.z_min, ws.z_max)
            ]
        )
        mounts = [cell.config.camera(name) for name in cameras]
        self.on_arm = any(mount.mount == "flange" for mount in mounts)
        self._hulls = [Delaunay(np.vstack([corners, mount.position])) for mount in mounts]
        self._model = cell.model

    def in_view(self, q: NDArray[np.float64]) -> bool:
        """Whether any part of the arm at joints ``q`` may occlude the workspace."""
        if self.on_arm:
            return True
        points = _arm_polyline(self._model, q)
        return any(bool((hull.find_simplex(points) >= 0).any()) for hull in self._hulls)


class MotionTimer:
    """Turns executed primitives into phase records: durations, view clearance and bound times.

    Args:
        cell: the cell (its model, configured limits and camera mounts).
        guard: the cameras' view test.
    """

    def __init__(self, cell: Cell, guard: ViewGuard) -> None:
        limits = cell.config.motion
        self._model = cell.model
        self._guard = guard
        self._speed_factor = cell.config.gripper.speed / GRIPPER_MAX_SPEED
        # The planner is deterministic: at velocity scale 1 the executed motions already are the bound.
        self._full: MotionPlanner | None = (
            None
            if limits.velocity_scale >= 1.0
            else MotionPlanner(cell.model, limits.model_copy(update={"velocity_scale": 1.0}))
        )

    def records(
        self, phases: Sequence[Phase], trajectories: Sequence[JointTrajectory], *, clear: bool
    ) -> tuple[list[PhaseRecord], bool]:
        """Phase records of one primitive's phases and the trajectories its motions executed.

        Args:
            phases: the primitive's phases in order.
            trajectories: what the arm executed meanwhile, one per motion phase, in order.
            clear: whether the arm was out of view before the first phase.

        Returns:
            The records and whether the arm is out of view after the last phase.
        """
        motions = iter(trajectories)
        out: list[PhaseRecord] = []
        for phase in phases:
            if phase.name in GRIPPER_PHASES:
                out.append(
                    PhaseRecord(
                        phase.name,
                        PhaseKind.GRIPPER,
                        phase.duration,
                        bound=phase.duration * self._speed_factor,
                        clear_from=0.0 if clear else None,
                    )
                )
                continue
            trajectory = next(motions, None)
            if trajectory is None:  # an arm that did not report its motion: time it, nothing more
                out.append(PhaseRecord(phase.name, PhaseKind.MOTION, phase.duration, bound=phase.duration))
                clear = False
                continue
            record = self.motion(phase.name, trajectory)
            clear = record.clear_from is not None
            out.append(record)
        return out, clear

    def motion(self, name: str, trajectory: JointTrajectory) -> PhaseRecord:
        """The record of one executed motion."""
        return PhaseRecord(
            name,
            PhaseKind.MOTION,
            trajectory.duration,
            bound=self._bound(name, trajectory),
            clear_from=self._clear_from(trajectory),
        )

    def _bound(self, name: str, trajectory: JointTrajectory) -> float:
        if self._full is None or trajectory.duration == 0.0:
            return trajectory.duration
        try:
            if name in LINEAR_PHASES:
                fast = self._full.move_linear(trajectory.start, self._model.fk_tcp(trajectory.end))
            else:
                fast = self._full.move_joints(trajectory.start, trajectory.end)
        except (UnreachablePoseError, ValueError):
            return trajectory.duration  # cannot re-plan it faster: count it as it ran
        return min(fast.duration, trajectory.duration)

    def _clear_from(self, trajectory: JointTrajectory) -> float | None:
        if self._guard.on_arm:
            return None
        times = trajectory.times - trajectory.times[0]
        period = float(np.median(np.diff(times))) if len(times) > 1 else VIEW_SAMPLE_PERIOD
        indices = list(range(0, len(times), max(1, round(VIEW_SAMPLE_PERIOD / period))))
        if indices[-1] != len(times) - 1:
            indices.append(len(times) - 1)
        last_in_view: int | None = None
        for k, i in enumerate(indices):
            if self._guard.in_view(trajectory.positions[i]):
                last_in_view = k
        if last_in_view is None:
            return 0.0
        if last_in_view == len(indices) - 1:
            return None
        return float(times[indices[last_in_view + 1]])


def _arm_polyline(model: RobotModel, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Points along the arm: joint origins, flange, TCP, a held object's reach, 4 samples per segment."""
    qv = model.joint_vector(q)
    pin.forwardKinematics(model.model, model.data, qv)
    joints = [
        np.asarray(model.data.oMi[j].translation, dtype=np.float64) for j in range(1, model.model.njoints)
    ]
    tcp = model.fk_tcp(qv)[:3, 3]
    nodes = np.array([*joints, model.fk(qv)[:3, 3], tcp, tcp - np.array([0.0, 0.0, HELD_OBJECT_DROP])])
    fractions = np.linspace(0.0, 1.0, 4, endpoint=False)[:, None]
    segments = [a + fractions * (b - a) for a, b in itertools.pairwise(nodes)]
    return np.vstack([*segments, nodes[-1:]])
