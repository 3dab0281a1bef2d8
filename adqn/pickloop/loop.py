"""The cell controller: observe, decide, check, execute, verify, log; repeat until done.

The loop drives any :class:`~hardware.cell.Cell` through :mod:`adqn.execution` and decides from what
its cameras and its gripper report, never from simulator facts. A :class:`Judge` may record such facts
beside each cycle (in simulation) for an honest comparison; the loop never reads them. The steps of a
cycle live in :mod:`adqn.pickloop.cycle`; each returns a :class:`~adqn.pickloop.outcome.Stop` value
when the run must end.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from functools import partial
from types import FrameType
from typing import Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from adqn.agents import Agent, Observation, RankedActions
from adqn.execution import ActionPlan
from adqn.perception.grid import HeightmapSpec
from adqn.pickloop.bound import PickBound
from adqn.pickloop.config import D435_FRAME_TIME, LoopConfig
from adqn.pickloop.cycle import (
    Streaks,
    act,
    capture,
    decide,
    look,
    park,
    prepare_view,
    screen,
)
from adqn.pickloop.jaws import remembering
from adqn.pickloop.outcome import LoopResult, Stop, StopReason, limit_reached
from adqn.pickloop.overlap import OnClear
from adqn.pickloop.pipeline import DecisionWorker, Prefetch, decision_stop, scene_changed
from adqn.pickloop.release import settle_pending
from adqn.pickloop.station import Station
from adqn.pickloop.timeline import CycleRecord, Outcome, PhaseKind, PhaseRecord, Timeline
from adqn.pickloop.timing import capture_record
from hardware.cell import Cell
from hardware.errors import HardwareError
from hardware.types import RGBDFrame

__all__ = [
    "D435_FRAME_TIME",
    "Judge",
    "LoopConfig",
    "LoopResult",
    "PickLoop",
    "Recorder",
    "StopReason",
    "park",
]

logger = logging.getLogger(__name__)

T = TypeVar("T")

# What a cycle acts on: the ranked actions and, from the worker, the best one already planned.
Decided = tuple[RankedActions, tuple[int, ActionPlan] | None]


class Judge(Protocol):
    """Privileged facts recorded beside each cycle (simulation); the loop never decides on them."""

    def facts(self) -> dict[str, object]:
        """Facts after a cycle."""
        ...

    def summary(self) -> dict[str, object]:
        """Facts at the end of the run."""
        ...


class Recorder(Protocol):
    """Keeps what each cycle saw and did (see :class:`adqn.pickloop.record.CycleRecorder`)."""

    def observation(self, index: int, observation: Observation) -> None:
        """Save one cycle's frames and heightmaps."""
        ...

    def cycle(self, cycle: CycleRecord, proposal: RankedActions | None) -> None:
        """Save one finished cycle."""
        ...


class PickLoop:
    """Runs the pick loop on a cell.

    Args:
        cell: any connected cell (simulated or real).
        agent: who proposes the ranked actions (scripted, a model in process, or the grasp server); a
            failure memory in front of it keeps a third failed grasp in a row off one spot.
        config: observation and stop settings.
        judge: simulator facts to record beside each cycle.
        recorder: where to save every cycle's frames, heightmaps and outcome.
        on_cycle: called after every cycle with it and the timeline so far (progress output).

    Raises:
        ValueError: if a configured camera is not in the cell.
    """

    def __init__(
        self,
        cell: Cell,
        agent: Agent,
        config: LoopConfig,
        *,
        judge: Judge | None = None,
        recorder: Recorder | None = None,
        on_cycle: Callable[[CycleRecord, Timeline], None] | None = None,
    ) -> None:
        missing = [name for name in config.cameras if name not in cell.cameras]
        if missing:
            raise ValueError(f"the cell has no camera {missing}; it has {sorted(cell.cameras)}")
        self.station = Station.wrap(cell, config.cameras, blend=config.blend)
        self.agent = remembering(agent, cell.config.gripper, config.jaw_clearance)
        self.config = config
        self.judge = judge
        self.recorder = recorder
        self.on_cycle = on_cycle
        self.spec = agent.spec or HeightmapSpec.from_workspace(cell.config.workspace)
        self.timeline = Timeline()
        self.stop_requested = False
        self._streaks = Streaks()
        # Pipelining needs fixed cameras: a camera on the arm sees only from the observation posture.
        self._worker = (
            DecisionWorker(
                self.station.cell,
                self.agent,
                self.spec,
                top_k=config.top_k,
                blend=config.blend,
                level_table=config.level_table,
            )
            if config.pipeline and not self.station.guard.on_arm
            else None
        )
        self._prefetch: Prefetch | None = None
        self._bound = PickBound(cell)
        self._recorded = False

    def request_stop(self) -> None:
        """Ask the loop to stop after the current motion (what Ctrl-C does)."""
        self.stop_requested = True

    def run(self) -> LoopResult:
        """Run cycles until a stop condition; faults end the run with a result, not with an exception."""
        station = self.station
        wall, clock = time.perf_counter(), station.cell.clock.now()
        try:
            with _sigint_requests_stop(self):
                stop = self._run_cycles()
        finally:
            if self._worker is not None:
                self._worker.close()
        level = logging.WARNING if stop.is_fault else logging.DEBUG
        logger.log(level, "pick loop stopped: %s (%s)", stop.reason.value, stop.detail)
        return LoopResult(
            timeline=self.timeline,
            stop_reason=stop.reason,
            stop_detail=stop.detail,
            decider=self.agent.name,
            cameras=self.config.cameras,
            capture_time_per_frame=self.config.capture_time_per_frame,
            pipelining=self._worker is not None,
            wall_time=time.perf_counter() - wall,
            cell_clock_time=station.cell.clock.now() - clock,
            judge=None if self.judge is None else self.judge.summary(),
            repeated_failures=self.agent.memory.repeated_failures,
        )

    def _run_cycles(self) -> Stop:
        """Cycle until a limit is reached or a cycle returns a stop; that stop."""
        while True:
            stop = limit_reached(self.config, self.timeline, self.stop_requested)
            if stop is not None:
                # The last pick's release, left to a next approach there will not be, is checked now.
                check = CycleRecord(index=len(self.timeline.cycles))
                stuck = self._guarded(partial(settle_pending, self.station, check))
                if check.phases:
                    self.timeline.add_to_last(check.phases)
                return stop if stuck is None else stuck
            cycle = CycleRecord(index=len(self.timeline.cycles))
            proposal, stop = self._guarded_cycle(cycle)
            if stop is not None and not stop.is_fault:
                stop = self._guarded(partial(settle_pending, self.station, cycle)) or stop
            if stop is not None:
                if stop.is_fault:
                    cycle.outcome = Outcome.FAULT
                cycle.detail = cycle.detail or stop.detail
            self._finish(cycle, proposal)
            if stop is not None:
                return stop

    def _guarded_cycle(self, cycle: CycleRecord) -> tuple[RankedActions | None, Stop | None]:
        """One cycle; a device fault or a second Ctrl-C stops the arm at once and ends the run."""
        done = self._guarded(lambda: self._cycle(cycle))
        return done if isinstance(done, tuple) else (None, done)

    def _guarded(self, step: Callable[[], T]) -> T | Stop:
        """What ``step`` returns; on a device fault or a second Ctrl-C the arm is stopped at once and the
        stop that ends the run is returned instead."""
        try:
            return step()
        except HardwareError as err:
            detail = f"{type(err).__name__}: {err}"
            reason = StopReason.HARDWARE_FAULT
        except KeyboardInterrupt:
            detail = "interrupted twice: stopped at once"
            reason = StopReason.INTERRUPTED
        # An arm that is already faulted or gone is held by its controller.
        with contextlib.suppress(HardwareError):
            self.station.arm.stop()
        return Stop(reason, detail)

    def _cycle(self, cycle: CycleRecord) -> tuple[RankedActions | None, Stop | None]:
        """View, look, screen, decide, act: the proposal (if any) and the stop (if the run must end)."""
        config, station = self.config, self.station
        stop = prepare_view(station, cycle)
        if stop is not None:
            return None, stop
        prefetch, self._prefetch = self._prefetch, None
        decided = self._observe(cycle) if prefetch is None else self._prefetched(cycle, prefetch)
        if not isinstance(decided, tuple):
            return None, decided
        proposal, first = decided
        if self.stop_requested:
            cycle.detail = "stop requested before acting"
            return proposal, None
        on_clear = self._on_clear(cycle) if self._worker is not None else None
        self._recorded = False
        stop = act(station, cycle, proposal, first=first, on_clear=on_clear)
        if cycle.action is not None and not self._recorded:  # a dropped object was held: not a failure
            self.agent.record(
                cycle.action, cycle.outcome in (Outcome.PICKED, Outcome.DROPPED, Outcome.SHIFTED)
            )
        if stop is not None:
            return proposal, stop
        if cycle.acted:
            self._streaks.idle = 0
            return proposal, None
        self._streaks.idle += 1
        if self._streaks.idle >= config.max_idle_observations:
            detail = f"{self._streaks.idle} observations in a row without an executable action"
            return proposal, Stop(StopReason.NO_VALID_ACTION, detail)
        return proposal, None

    def _observe(self, cycle: CycleRecord, frames: list[RGBDFrame] | None = None) -> Decided | Stop | None:
        """Look (on ``frames`` if just captured), screen and decide, one step after another: the serial
        loop, the first cycle and every cycle after a miss or a shift."""
        observation = look(self.station, cycle, self.config, self.spec, frames=frames)
        if self.recorder is not None:
            self.recorder.observation(cycle.index, observation)
        screened = screen(observation, cycle, self.config, self._streaks)
        if not isinstance(screened, Observation):
            return screened
        if self.stop_requested:
            cycle.detail = "stop requested before acting"
            return None
        proposal = decide(self.agent, observation, cycle, top_k=self.config.top_k)
        return proposal if isinstance(proposal, Stop) else (proposal, None)

    def _prefetched(self, cycle: CycleRecord, prefetch: Prefetch) -> Decided | Stop | None:
        """The decision the worker made during the carry, checked against a fresh frame where it acts."""
        decision = prefetch.future.result()
        cycle.phases += prefetch.placed(decision)
        ready = max(float(p.start or 0.0) + p.duration for p in cycle.phases)
        if ready > self.timeline.cursor:  # the arm stood at the bin until the decision was ready
            cycle.phases.append(PhaseRecord("wait", PhaseKind.COMPUTE, ready - self.timeline.cursor))
        observation = decision.observation
        if self.recorder is not None:
            self.recorder.observation(cycle.index, observation)
        screened = screen(observation, cycle, self.config, self._streaks)
        if not isinstance(screened, Observation):
            return screened
        if isinstance(decision.proposal, BaseException):
            return decision_stop(decision.proposal)
        proposal = decision.proposal
        assert proposal is not None  # the worker decides whenever the decider did not raise
        cycle.proposed = len(proposal.actions)
        if decision.planned is None:
            return proposal, None  # nothing planned from the bin: the loop plans on its own
        # The release has ended: a fresh frame shows whether anything moved where the decision acts.
        fresh = capture(self.station, cycle, self.config, name="recapture")
        start = time.perf_counter()
        changed = scene_changed(observation.frames, fresh, self.spec, decision.planned[1].action)
        cycle.phases.append(PhaseRecord("recheck", PhaseKind.COMPUTE, time.perf_counter() - start))
        if changed:
            cycle.rechecked = True
            cycle.detail = "the scene changed where the decision acts: decided again on a fresh frame"
            return self._observe(cycle, fresh)
        cycle.rejections += decision.rejections
        return proposal, decision.planned

    def _on_clear(self, cycle: CycleRecord) -> OnClear:
        """Capture the next observation where the carry has left the cameras' view; decide in the worker."""

        def capture(into_carry: float, q_end: NDArray[np.float64], held: bool) -> None:
            assert self._worker is not None and cycle.action is not None
            # The failure memory learns how the grasp went before the next decision is made.
            self.agent.record(cycle.action, held)
            self._recorded = True
            # The carry starts where the cycle's phases so far will be placed (the jaws' pre-shaping ran
            # beside the approach: not a sum of their durations).
            at = self.timeline.cursor_after(cycle.phases) + into_carry
            start = time.perf_counter()
            frames = [self.station.cell.camera(name).capture() for name in self.config.cameras]
            record = capture_record(
                len(frames), time.perf_counter() - start, self.config.capture_time_per_frame
            )
            future = self._worker.submit(frames, q_end)
            self._prefetch = Prefetch(replace(record, start=at), future, q_end)

        return capture

    def _finish(self, cycle: CycleRecord, proposal: RankedActions | None) -> None:
        moved = self.station.timer.waypoints
        if cycle.outcome in (Outcome.PICKED, Outcome.DROPPED) and {"approach", "descend", "carry"} <= set(
            moved
        ):
            cycle.optimal = self._bound.cycle(
                cycle, start=moved["approach"][0], grasp=moved["descend"][1], drop=moved["carry"][1]
            )
        moved.clear()
        if proposal is not None:
            cycle.timings = dict(proposal.timings)
        if self.judge is not None:
            cycle.judge = self.judge.facts()
        self.timeline.add(cycle)
        if self.recorder is not None:
            self.recorder.cycle(cycle, proposal)
        if self.on_cycle is not None:
            self.on_cycle(cycle, self.timeline)
        logger.debug("cycle %d: %s %s", cycle.index, cycle.outcome.value, cycle.detail or "")


@contextmanager
def _sigint_requests_stop(loop: PickLoop) -> Iterator[None]:
    """The first Ctrl-C asks ``loop`` for a stop after the current motion; a second one stops at once."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        if loop.stop_requested:
            raise KeyboardInterrupt
        loop.stop_requested = True

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
