"""The time-optimal cycle of an executed pick: what the arm and the jaws could not beat.

For each pick the arm went from where its approach started to the grasp (where it must stop for the
jaws to close) and from there to the drop pose above the bin (where it stops for them to open). The bound
is ruckig's time-optimal, jerk-limited joint move between those postures at the Rizon 4's full limits
(velocity scale 1: 2.094 rad/s for J1-2, 2.444 for J3-4, 4.887 for J5-7, the configured acceleration and
jerk), plus the jaw moves at the 2F-85's full stroke speed, with zero capture, compute and verification.
It ignores what a real pick needs besides (a straight descent and lift, clearance over the clutter), so
no cycle reaches it.
"""

from __future__ import annotations

import copy

import numpy as np
from numpy.typing import NDArray

from adqn.pickloop.timeline import CycleRecord, PhaseKind
from hardware.cell import Cell
from hardware.motion import MotionPlanner


class PickBound:
    """Computes the time-optimal cycle of each executed pick on a cell.

    Args:
        cell: the cell (its model and limits; the bound always runs at velocity scale 1).
    """

    def __init__(self, cell: Cell) -> None:
        model = copy.copy(cell.model)
        model.data = model.model.createData()
        full = cell.config.motion.model_copy(update={"velocity_scale": 1.0})
        self._planner = MotionPlanner(model, full)

    def cycle(
        self,
        cycle: CycleRecord,
        *,
        start: NDArray[np.float64],
        grasp: NDArray[np.float64],
        drop: NDArray[np.float64],
    ) -> float:
        """The bound of a pick cycle that went from ``start`` to ``grasp`` to ``drop`` (joints, rad), s.

        The jaw moves count at full stroke speed (the ``bound`` of the cycle's gripper phases).
        """
        arm = (
            self._planner.move_joints(start, grasp).duration + self._planner.move_joints(grasp, drop).duration
        )
        jaws = sum(phase.bound for phase in cycle.phases if phase.kind is PhaseKind.GRIPPER)
        return float(arm + jaws)
