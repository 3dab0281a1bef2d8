"""Measuring a pick loop on the cell: the motions the arm executed, the jaws before each opening, whether
the arm is in the fixed cameras' view, and the phase records (with bound times) that
:mod:`adqn.pickloop.timeline` adds up.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.spatial import Delaunay

from adqn.pickloop.timeline import PhaseKind, PhaseRecord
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
# The arm is tested as a polyline through its joints; its links, the gripper's body and a held object
# reach this far from it, so the view is widened by as much (a capture saw the jaws without it).
ARM_RADIUS = 0.08  # m
GRIPPER_MAX_SPEED = 0.15  # m/s: the 2F-85's fastest stroke
# Cell-clock time of a refused primitive beyond its motions that counts as gripper time (less is the
# rounding of trajectories to physics steps).
ABORT_GRIPPER_MIN = 0.02  # s


class RecordingArm(ArmWrapper):
    """An Arm decorator that keeps every trajectory it executed, so the loop can analyse its motions."""

    def __init__(self, arm: Arm) -> None:
        super().__init__(arm)
        self.executed: list[JointTrajectory] = []

    def execute(self, trajectory: JointTrajectory) -> None:
        """Run the trajectory on the wrapped arm; keep it once it has run."""
        self.inner.execute(trajectory)
        self.executed.append(trajectory)

    def merge(self, pieces: int, whole: JointTrajectory) -> None:
        """Keep the last ``pieces`` executed trajectories as the one planned motion they were cut from
        (``whole``), so that its motion is analysed as planned."""
        if pieces > 0:
            del self.executed[-pieces:]
        self.executed.append(whole)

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
        self._opening = False

    def open(self, *, speed: float | None = None) -> float:
        """Read the state (unless an opening is under way), then open fully; returns the time the
        opening took (s)."""
        if not self._opening:
            self.before_open = self.inner.state()
        self._opening = False
        return self.inner.open(speed=speed)

    def release(self, width: float) -> float:
        """Like :meth:`open`, to ``width`` (m) only: enough for what the jaws held to fall."""
        if not self._opening:
            self.before_open = self.inner.state()
        self._opening = False
        return self.inner.move(width)

    def start_move(self, width: float) -> float | None:
        """Start moving the jaws to ``width`` (m) without waiting, where the gripper can (its
        ``start_move``); the time the move takes (s), or None where it cannot."""
        start_move = getattr(self.inner, "start_move", None)
        return None if start_move is None else float(start_move(width))

    def start_open(self, width: float | None = None) -> float | None:
        """Read the state and start opening to ``width`` (None: fully) without waiting, where the
        gripper can; the time the opening takes (s), or None where it cannot."""
        if getattr(self.inner, "start_move", None) is None:
            return None
        self.before_open = self.inner.state()
        self._opening = True
        return self.start_move(self.inner.max_width if width is None else width)


class ViewGuard:
    """Whether the arm is inside any fixed camera's view of the workspace.

    A camera's view is the convex hull of its optical centre and the workspace box (footprint times
    the heightmap's height range), widened by :data:`ARM_RADIUS`: the part of the camera's frustum
    through which it sees the workspace. The arm is the polyline through its joint origins, the flange, the
    TCP and a held object's lowest point below the TCP. With a camera on the arm there is nothing to
    overlap, so the arm always counts as in view.
    """

    def __init__(self, cell: Cell, cameras: Sequence[str]) -> None:
        ws = cell.config.workspace
        r = ARM_RADIUS
        corners = np.array(
            [
                [x, y, z]
                for x in (ws.x_min - r, ws.x_max + r)
                for y in (ws.y_min - r, ws.y_max + r)
                for z in (ws.z_min, ws.z_max + r)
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
        # Where each named motion of the current cycle started and ended (the pick's bound needs them).
        self.waypoints: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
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

    def aborted(self, moved: Sequence[JointTrajectory], elapsed: float) -> list[PhaseRecord]:
        """Records of what a refused primitive ran before its refusal (primitives plan first: often nothing).

        A segment refused mid-way (the safety layer checks each one against the measured joints) leaves
        the segments before it executed: their trajectories are motion; the rest of the ``elapsed``
        cell-clock time since the primitive started is the gripper's.
        """
        records = [self.motion("aborted_motion", trajectory) for trajectory in moved]
        rest = elapsed - sum(t.duration for t in moved)
        if rest > ABORT_GRIPPER_MIN:
            records.append(PhaseRecord("aborted_gripper", PhaseKind.GRIPPER, rest, bound=rest))
        return records

    def motion(self, name: str, trajectory: JointTrajectory) -> PhaseRecord:
        """The record of one executed motion."""
        self.waypoints[name] = (trajectory.start, trajectory.end)
        return PhaseRecord(
            name,
            PhaseKind.MOTION,
            trajectory.duration,
            bound=self._bound(name, trajectory),
            clear_from=self.clear_from(trajectory),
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

    def clear_from(self, trajectory: JointTrajectory) -> float | None:
        """Seconds into ``trajectory`` from which the arm stays out of every fixed camera's view to its
        end (0: all of it); None if it ends in view or the camera rides on the arm."""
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


def capture_record(frames: int, wall: float, per_frame: float | None) -> PhaseRecord:
    """The capture phase of ``frames`` frames that took ``wall`` s: a modelled camera's frame time each
    (``per_frame``, s), or the measured wall time when ``per_frame`` is None (a real cell)."""
    if per_frame is None:
        return PhaseRecord("capture", PhaseKind.CAPTURE, wall)
    return PhaseRecord("capture", PhaseKind.CAPTURE, per_frame * frames, wall=wall)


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
