"""The cell as the pick loop drives it: its devices behind recorders, the view test and the motion timer."""

from __future__ import annotations

from dataclasses import dataclass, field

from adqn.pickloop.timeline import CycleRecord
from adqn.pickloop.timing import MotionTimer, RecordingArm, ViewGuard, WatchedGripper
from hardware.cell import Cell
from hardware.primitives import Phase


@dataclass(frozen=True)
class PendingRelease:
    """A pick whose release is still to be confirmed: how wide the jaws held its object and its cycle."""

    held: float  # m
    cycle: CycleRecord


class Releases:
    """The one pick (at most) whose release has not been confirmed yet, kept on the station."""

    def __init__(self) -> None:
        self.pending: PendingRelease | None = None

    def defer(self, held: float, cycle: CycleRecord) -> None:
        """Leave the confirmation of ``cycle``'s release to the next approach."""
        self.pending = PendingRelease(held, cycle)

    def take(self) -> PendingRelease | None:
        """The pending release, no longer pending."""
        pending, self.pending = self.pending, None
        return pending


@dataclass(frozen=True)
class Station:
    """The cell as the loop drives it: the same devices behind recorders, the view test, the timer, and the
    pick whose release is still to be confirmed."""

    cell: Cell
    arm: RecordingArm
    gripper: WatchedGripper
    guard: ViewGuard
    timer: MotionTimer
    blend: bool = False
    releases: Releases = field(default_factory=Releases)

    @classmethod
    def wrap(cls, cell: Cell, cameras: tuple[str, ...], *, blend: bool = False) -> Station:
        """The station of ``cell`` observed by ``cameras``; with ``blend`` its grasps are blended picks."""
        arm, gripper = RecordingArm(cell.arm), WatchedGripper(cell.gripper)
        seen = Cell(
            config=cell.config,
            arm=arm,
            gripper=gripper,
            clock=cell.clock,
            model=cell.model,
            planner=cell.planner,
            cameras=cell.cameras,
        )
        guard = ViewGuard(cell, cameras)
        timer = MotionTimer(cell, guard)
        return cls(cell=seen, arm=arm, gripper=gripper, guard=guard, timer=timer, blend=blend)

    @property
    def jaws_move_with_arm(self) -> bool:
        """Whether the jaws are moved during arm motions: a fast cell's motion on jaws that can
        (the gripper's ``start_move``)."""
        return self.blend and getattr(self.gripper.inner, "start_move", None) is not None

    @property
    def confirms_on_approach(self) -> bool:
        """Whether a pick's release is confirmed during the next approach: jaws that move with the arm,
        and fixed cameras (a camera on the arm sends it to the observation posture first)."""
        return self.jaws_move_with_arm and not self.guard.on_arm

    def timed(self, phases: list[Phase], cycle: CycleRecord, *, clear: bool) -> bool:
        """Record ``phases`` (with what the arm executed meanwhile); whether the arm ends out of view."""
        records, clear = self.timer.records(phases, self.arm.drain(), clear=clear)
        cycle.phases += records
        return clear
