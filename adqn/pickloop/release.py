"""A pick counts once its object has left the jaws over the bin: the release confirmation.

After a release the jaws close :data:`CONFIRM_CLOSE` narrower than they held: an object that stayed
(wedged on a finger) stops them where it was held, while jaws that let it fall get through. At rest over
the bin that costs a stroke of the jaws per pick. In a fast cell, whose jaws move while the arm does,
the check is made during the first part of the next approach instead (the jaws close, are read, then
open to the next grasp's width, all before the descent): a pick waits for its confirmation only when the
next action cannot hide it (a shift, an approach too short, the end of the run). Jaws that meet the
object during an approach turn the arm back to the bin, where it is released again at rest.
"""

from __future__ import annotations

import logging

from adqn.pickloop.outcome import Stop, StopReason
from adqn.pickloop.station import PendingRelease, Station
from adqn.pickloop.timeline import CycleRecord, Outcome, PhaseKind, PhaseRecord
from hardware.primitives import Phase

logger = logging.getLogger(__name__)

# After a release the jaws close this much narrower than they held: they meet an object that stayed.
CONFIRM_CLOSE = 0.005  # m
# Full openings over the bin for an object that stays in the jaws before the run stops.
RELEASE_ATTEMPTS = 2
# Past the time a confirming close takes at the jaws' speed, the time they get to settle before they are
# read: jaws that still lag their target by more than the gripper's object gap then read as held.
CONFIRM_SETTLE = 0.03  # s (a simulated 2F-85 is within 0.3 mm of its target by the end of the stroke)
# Jaws still moving when first read are read again this often until they stop.
CONFIRM_POLL = 0.02  # s


def confirm_width(held: float) -> float:
    """The width the jaws close to when confirming the release of an object held ``held`` m wide."""
    return max(0.0, held - CONFIRM_CLOSE)


def confirm_release(station: Station, cycle: CycleRecord, *, held: float) -> Stop | None:
    """Check at rest that the object the jaws held has left them over the bin; open them once more if not.

    One that stays after :data:`RELEASE_ATTEMPTS` full openings stops the run: it would ride to the next
    grasp and be counted again there.

    Args:
        station: the cell as the loop drives it, the jaws open over the bin.
        cycle: the record to add the phases to (``confirm``, and ``release`` for each re-opening).
        held: how far apart the jaws held the object, m.

    Returns:
        None once the jaws are empty; the stop if the object stays.
    """
    clear = not station.guard.in_view(station.arm.joint_positions())
    for attempt in range(1, RELEASE_ATTEMPTS + 1):
        duration = station.gripper.move(confirm_width(held))
        # A verification like the jaws' reading after the lift: the time-optimal cycle has none.
        cycle.phases.append(
            PhaseRecord("confirm", PhaseKind.GRIPPER, duration, bound=0.0, clear_from=0.0 if clear else None)
        )
        state = station.gripper.state()
        if not state.object_detected:
            return None
        logger.warning(
            "cycle %d: an object stayed in the jaws (%.1f mm) after opening %d time(s) over the bin",
            cycle.index,
            state.width * 1000,
            attempt,
        )
        station.timed([Phase("release", station.gripper.open())], cycle, clear=clear)
    return Stop(
        StopReason.STUCK_IN_JAWS,
        f"an object stayed in the jaws after {RELEASE_ATTEMPTS} openings over the bin",
    )


def settle_pending(station: Station, cycle: CycleRecord) -> Stop | None:
    """Confirm at rest, with ``cycle``'s phases, the release still pending (if any); its pick is taken
    back if the object stays."""
    pending = station.releases.take()
    if pending is None:
        return None
    stop = confirm_release(station, cycle, held=pending.held)
    if stop is not None:
        take_back(pending, found_in=cycle)
    return stop


def take_back(
    pending: PendingRelease, *, found_in: CycleRecord, why: str = "its object stayed in the jaws over the bin"
) -> None:
    """The pick of ``pending`` is not known to have ended in the bin (``why``, found in ``found_in``)."""
    pending.cycle.outcome = Outcome.FAULT
    pending.cycle.detail = f"{why} (found in cycle {found_in.index})"
    logger.warning("cycle %d: the pick is not counted: %s", pending.cycle.index, pending.cycle.detail)
