"""One executed primitive as a recorded cycle: the one mapping that training and evaluation recordings share.

The pick loop records its own cycles (:mod:`adqn.pickloop.record`); a training or evaluation step has no
pick-loop cycle, so it is described here in the same ``cycle.json`` form the Rerun log reads.
"""

from __future__ import annotations

from collections.abc import Sequence

from adqn.actions import Action, Primitive
from adqn.model.qmaps import QMaps
from adqn.perception.heightmap import Heightmaps
from adqn.pickloop.timing import GRIPPER_PHASES
from adqn.recording.cycle_data import CycleData, RotationQ
from hardware.plans import Phase
from hardware.types import RGBDFrame


def action_cycle(
    index: int,
    action: Action,
    *,
    success: bool,
    phases: Sequence[Phase],
    duration: float,
    frames: Sequence[RGBDFrame],
    heightmaps: Heightmaps,
    q_maps: QMaps | None,
    proposals: Sequence[Action] = (),
    detail: str = "",
) -> CycleData:
    """The cycle of one executed ``action``: what was seen, the chosen rotation's Q maps and the outcome.

    Args:
        index: the cycle's number on the recording's ``cycle`` timeline.
        action: the executed action.
        success: whether it succeeded (a grasp lifted an object; a shift changed the scene).
        phases: its timed phases.
        duration: its simulated seconds.
        frames: the camera frames it was chosen from.
        heightmaps: the heightmaps fused from them.
        q_maps: the network's Q maps of the observation (None: a scripted agent).
        proposals: the ranked actions it was chosen among (default: itself alone).
        detail: a line appended to the outcome (reward, how it was chosen, objects left).
    """
    outcome = "shifted" if action.primitive is Primitive.SHIFT else "picked" if success else "missed"
    record = {
        "index": index,
        "action": action.to_dict(),
        "proposed_actions": [a.to_dict() for a in (proposals or [action])],
        "phases": [
            {
                "name": phase.name,
                "kind": "gripper" if phase.name in GRIPPER_PHASES else "motion",
                "duration_s": phase.duration,
            }
            for phase in phases
        ],
        "outcome": outcome,
        "detail": detail,
        "duration_s": float(duration),
    }
    rotation = action.rotation
    chosen = (
        None if q_maps is None else RotationQ(rotation, q_maps.shift_q[rotation], q_maps.grasp_q[rotation])
    )
    return CycleData(record, list(frames), heightmaps, chosen)
