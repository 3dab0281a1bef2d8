"""What a motion primitive is made of: its planned steps (arm motions and gripper moves, planned before
anything moves) and the timed phases of its result. :mod:`hardware.primitives` plans and runs them.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from hardware.transforms import Matrix4
from hardware.types import JointTrajectory


@dataclass(frozen=True)
class Phase:
    """One timed step of a primitive (cell-clock seconds)."""

    name: str
    duration: float


class GripperCommand(str, Enum):
    """What a gripper step asks of the jaws."""

    MOVE = "move"  # to a width
    GRASP = "grasp"  # close until they stall on an object or are shut
    OPEN = "open"  # fully open


@dataclass(frozen=True)
class GripperStep:
    """One planned gripper move (``width``: the target of :attr:`GripperCommand.MOVE`, m)."""

    name: str
    command: GripperCommand
    width: float = 0.0


@dataclass(frozen=True)
class ArmStep:
    """One planned arm motion.

    A straight-line segment keeps its goal pose (``line_goal``) so that it can be re-planned from the
    measured joints when contact has moved the arm off the planned start; a joint move has none. A step
    of a blended pick (``resume``) is instead started from the measured joints with the offset faded out
    over it, since re-planning it would break the blend with the motion before or after it.
    """

    name: str
    trajectory: JointTrajectory
    line_goal: Matrix4 | None = None
    resume: bool = False


Step = GripperStep | ArmStep


@dataclass(frozen=True)
class PrimitivePlan:
    """A primitive planned before anything moves: its steps in order and the wrist yaw they use."""

    steps: tuple[Step, ...]
    yaw: float

    @property
    def joint_waypoints(self) -> tuple[NDArray[np.float64], ...]:
        """Joint angles at the start of the first arm motion and at the end of each one, rad."""
        motions = [step.trajectory for step in self.steps if isinstance(step, ArmStep)]
        if not motions:
            return ()
        return (motions[0].start, *(trajectory.end for trajectory in motions))


@dataclass(frozen=True)
class PrimitiveResult:
    """Phases of a finished primitive and the joint angles it ended at."""

    phases: tuple[Phase, ...]
    end_joints: NDArray[np.float64]

    @property
    def duration(self) -> float:
        """Total time of all phases, s."""
        return float(sum(phase.duration for phase in self.phases))

    def phase(self, name: str) -> Phase:
        """The phase called ``name``."""
        for phase in self.phases:
            if phase.name == name:
                return phase
        raise KeyError(f"no phase {name!r}; phases: {[p.name for p in self.phases]}")


@dataclass(frozen=True)
class GraspResult(PrimitiveResult):
    """A grasp attempt: whether the jaws report an object after the lift, and their width (m)."""

    holding: bool = False
    width: float = 0.0


@dataclass(frozen=True)
class PlaceResult(PrimitiveResult):
    """Carrying to the bin and opening there."""


@dataclass(frozen=True)
class ShiftResult(PrimitiveResult):
    """A straight push with the jaws closed."""


@dataclass(frozen=True)
class MoveResult(PrimitiveResult):
    """A plain joint move (home, observation posture)."""
