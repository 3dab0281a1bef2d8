"""The cell controller loop and its timing: observe, decide, check, execute, verify, log.

``PickLoop`` runs on any :class:`~hardware.cell.Cell` (simulated or real) with any
:class:`~adqn.agents.Agent` (a scripted agent, a model in process, or the grasp server over REST) and
measures picks per hour from a timeline of every phase of every cycle.
"""

# The simulated cell's modules import PyBullet; importing it here first keeps its C banner off stderr.
import hardware.pybullet  # noqa: F401
from adqn.pickloop.loop import D435_FRAME_TIME, Judge, LoopConfig, LoopResult, PickLoop, StopReason
from adqn.pickloop.timeline import CycleRecord, Outcome, PhaseKind, PhaseRecord, Timeline

__all__ = [
    "D435_FRAME_TIME",
    "CycleRecord",
    "Judge",
    "LoopConfig",
    "LoopResult",
    "Outcome",
    "PhaseKind",
    "PhaseRecord",
    "PickLoop",
    "StopReason",
    "Timeline",
]
