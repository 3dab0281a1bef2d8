"""The cell controller: observe, decide, check, execute, verify, log; repeat until done.

The loop drives any :class:`~hardware.cell.Cell` through :mod:`hardware.primitives` and decides from
what its cameras and its gripper report, never from simulator facts. A :class:`Judge` may record such
facts beside each cycle (in simulation) for an honest comparison; the loop never reads them.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from enum import Enum
from types import FrameType
from typing import Protocol

import numpy as np

from adqn.actions import Action, Primitive
from adqn.agents import OBJECT_HEIGHT
from adqn.client import GraspRequestError, ServerUnavailableError
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import make_heightmaps
from adqn.pickloop.decide import Decider, Observation, Proposal, check_action
from adqn.pickloop.timeline import CycleRecord, Outcome, PhaseKind, PhaseRecord, Rejection, Timeline
from adqn.pickloop.timing import MotionTimer, RecordingArm, ViewGuard, WatchedGripper
from hardware.cell import Cell
from hardware.errors import NOT_EXECUTABLE, HardwareError
from hardware.primitives import Phase, execute_grasp, execute_shift, move_to_observation, place_in_bin

D435_FRAME_TIME = 1.0 / 30.0  # s: one frame of a RealSense D435 at 30 fps
# Cell-clock time of a refused primitive beyond its motions that counts as gripper time (less is the
# rounding of trajectories to physics steps).
ABORT_GRIPPER_MIN = 0.02  # s
# Parking above the bin reuses the carry to the bin; its phases are named for what they are here.
RETREAT_PHASES = {"carry": "retreat", "release": "open"}


def park(cell: Cell) -> list[Phase]:
    """Move the arm above the bin, opening the jaws there: the loop's place out of the cameras' view.

    It is out of the fixed cameras' view, inside the safety envelope, and where every pick ends, so the
    next approach is the same as after a pick.

    Returns:
        The phases: ``retreat`` (the joint move) and ``open``.

    Raises:
        UnreachablePoseError: if the pose above the bin cannot be reached (nothing moved).
    """
    parked = place_in_bin(cell)
    return [Phase(RETREAT_PHASES.get(phase.name, phase.name), phase.duration) for phase in parked.phases]


class StopReason(str, Enum):
    """Why a run ended."""

    CLEAR = "clear"
    PICKS = "picks"
    DURATION = "duration"
    MAX_ACTIONS = "max_actions"
    INTERRUPTED = "interrupted"
    SERVER_UNAVAILABLE = "server_unavailable"
    SERVER_REFUSED = "server_refused"
    HARDWARE_FAULT = "hardware_fault"
    MOTION_REFUSED = "motion_refused"
    NO_OBSERVATION = "no_observation"
    NO_VALID_ACTION = "no_valid_action"


@dataclass(frozen=True)
class LoopConfig:
    """How the loop observes and when it stops.

    Attributes:
        cameras: the cell's cameras to observe with (fixed ones, or one on the flange).
        top_k: ranked actions asked of the decider.
        max_picks: stop after this many gripper-verified picks (None: no limit).
        max_duration: stop once the run's serial time reaches this many seconds (None: no limit).
        max_actions: stop after this many executed primitives (None: no limit).
        capture_time_per_frame: seconds counted per captured frame (a real D435: 1/30 s); None counts
            the measured wall time of ``capture()`` (a real cell). A simulator's rendering time is not a
            camera's time, so simulated runs should count a real camera's.
        clear_pixels: fewer heightmap pixels than this above ``object_height`` means no object.
        clear_observations: consecutive clear observations that end the run.
        min_coverage: an observation must see at least this fraction of the workspace.
        max_bad_observations: re-observe this many times in a row after a bad observation, then stop.
        max_idle_observations: consecutive observations without an executable action before stopping.
        object_height: m above the table that counts as an object.
    """

    cameras: tuple[str, ...] = ("overhead", "oblique")
    top_k: int = 10
    max_picks: int | None = None
    max_duration: float | None = None
    max_actions: int | None = 30
    capture_time_per_frame: float | None = D435_FRAME_TIME
    clear_pixels: int = 20
    clear_observations: int = 2
    min_coverage: float = 0.5
    max_bad_observations: int = 2
    max_idle_observations: int = 3
    object_height: float = OBJECT_HEIGHT

    def __post_init__(self) -> None:
        if not self.cameras:
            raise ValueError("the loop needs at least one camera name")
        if self.top_k < 1:
            raise ValueError(f"top_k must be at least 1, got {self.top_k}")
        for name in ("max_picks", "max_actions"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"{name} must be at least 1 (or None for no limit), got {value}")
        if self.max_duration is not None and not self.max_duration > 0:
            raise ValueError(f"max_duration must be positive seconds, got {self.max_duration}")
        per_frame = self.capture_time_per_frame
        if per_frame is not None and not (math.isfinite(per_frame) and per_frame >= 0):
            raise ValueError(f"capture_time_per_frame must be >= 0 s (or None: measured), got {per_frame}")
        if not 0.0 <= self.min_coverage <= 1.0:
            raise ValueError(f"min_coverage is a fraction in [0, 1], got {self.min_coverage}")
        if self.clear_observations < 1 or self.max_bad_observations < 0 or self.max_idle_observations < 1:
            raise ValueError(
                "clear_observations and max_idle_observations must be >= 1, max_bad_observations >= 0"
            )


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

    def cycle(self, cycle: CycleRecord, proposal: Proposal | None) -> None:
        """Save one finished cycle."""
        ...


@dataclass
class LoopResult:
    """What a run did and why it ended.

    ``wall_time`` is the run's wall-clock duration on this machine; ``cell_clock_time`` is how far the
    cell's clock advanced (simulated seconds in simulation: the physical phases; wall time on a real cell).
    """

    timeline: Timeline
    stop_reason: StopReason
    stop_detail: str
    decider: str
    cameras: tuple[str, ...]
    capture_time_per_frame: float | None
    pipelining: bool
    wall_time: float
    cell_clock_time: float = 0.0
    judge: dict[str, object] | None = None
    extras: dict[str, object] = field(default_factory=dict)


class _StopRun(Exception):
    """Ends the run from inside a cycle (not an error of the caller)."""

    def __init__(self, reason: StopReason, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason
        self.detail = detail


class PickLoop:
    """Runs the pick loop on a cell.

    Args:
        cell: any connected cell (simulated or real).
        decider: who proposes the ranked actions.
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
        decider: Decider,
        config: LoopConfig,
        *,
        judge: Judge | None = None,
        recorder: Recorder | None = None,
        on_cycle: Callable[[CycleRecord, Timeline], None] | None = None,
    ) -> None:
        missing = [name for name in config.cameras if name not in cell.cameras]
        if missing:
            raise ValueError(f"the cell has no camera {missing}; it has {sorted(cell.cameras)}")
        self.arm = RecordingArm(cell.arm)
        self.gripper = WatchedGripper(cell.gripper)
        # The same devices, seen through recorders: every motion is analysed, every release verified.
        self.cell = Cell(
            config=cell.config,
            arm=self.arm,
            gripper=self.gripper,
            clock=cell.clock,
            model=cell.model,
            planner=cell.planner,
            cameras=cell.cameras,
        )
        self.decider = decider
        self.config = config
        self.judge = judge
        self.recorder = recorder
        self.on_cycle = on_cycle
        self.spec = decider.spec or HeightmapSpec.from_workspace(cell.config.workspace)
        self.guard = ViewGuard(cell, config.cameras)
        self.timer = MotionTimer(cell, self.guard)
        self.timeline = Timeline()
        self._stop_requested = False
        self._streaks = {"clear": 0, "bad": 0, "idle": 0}

    def request_stop(self) -> None:
        """Ask the loop to stop after the current motion (what Ctrl-C does)."""
        self._stop_requested = True

    def run(self) -> LoopResult:
        """Run cycles until a stop condition; faults end the run with a result, not with an exception."""
        wall, clock = time.perf_counter(), self.cell.clock.now()
        reason, detail = StopReason.INTERRUPTED, ""
        with self._interrupts():
            while True:
                limit = self._limit()
                if limit is not None:
                    reason, detail = limit
                    break
                cycle = CycleRecord(index=len(self.timeline.cycles))
                proposal: Proposal | None = None
                try:
                    proposal = self._cycle(cycle)
                except _StopRun as stop:
                    reason, detail = stop.reason, stop.detail
                except HardwareError as err:
                    self._safe_stop()
                    reason, detail = StopReason.HARDWARE_FAULT, f"{type(err).__name__}: {err}"
                except KeyboardInterrupt:
                    self._safe_stop()
                    reason, detail = StopReason.INTERRUPTED, "interrupted twice: stopped at once"
                else:
                    self._finish(cycle, proposal)
                    continue
                if reason not in (StopReason.CLEAR, StopReason.NO_OBSERVATION, StopReason.NO_VALID_ACTION):
                    cycle.outcome = Outcome.FAULT
                cycle.detail = cycle.detail or detail
                self._finish(cycle, proposal)
                break
        return LoopResult(
            timeline=self.timeline,
            stop_reason=reason,
            stop_detail=detail,
            decider=self.decider.name,
            cameras=self.config.cameras,
            capture_time_per_frame=self.config.capture_time_per_frame,
            pipelining=not self.guard.on_arm,
            wall_time=time.perf_counter() - wall,
            cell_clock_time=self.cell.clock.now() - clock,
            judge=None if self.judge is None else self.judge.summary(),
        )

    # -- one cycle -----------------------------------------------------------------------------
    def _cycle(self, cycle: CycleRecord) -> Proposal | None:
        self._prepare_view(cycle)
        observation = self._observe(cycle)
        if observation is None:
            return None
        if self._stop_requested:
            cycle.detail = "stop requested before acting"
            return None
        proposal = self._decide(cycle, observation)
        if self._stop_requested:
            cycle.detail = "stop requested before acting"
            return proposal
        self._act(cycle, proposal)
        if cycle.acted:
            self._streaks["idle"] = 0
            return proposal
        self._streaks["idle"] += 1
        if self._streaks["idle"] >= self.config.max_idle_observations:
            raise _StopRun(
                StopReason.NO_VALID_ACTION,
                f"{self._streaks['idle']} observations in a row without an executable action",
            )
        return proposal

    def _prepare_view(self, cycle: CycleRecord) -> None:
        """Put the arm where the cameras can see: the observation pose (flange camera) or out of view."""
        q = self.arm.joint_positions()
        try:
            if self.guard.on_arm:
                target = np.asarray(self.cell.config.observation_joints)
                if float(np.abs(q - target).max()) > 1e-3:
                    result = move_to_observation(self.cell)
                    records, _ = self.timer.records(result.phases, self.arm.drain(), clear=False)
                    cycle.phases += records
            elif self.guard.in_view(q):
                cycle.phases += self.timer.records(park(self.cell), self.arm.drain(), clear=False)[0]
        except NOT_EXECUTABLE as err:
            raise _StopRun(StopReason.MOTION_REFUSED, f"cannot move to the viewing posture: {err}") from err

    def _observe(self, cycle: CycleRecord) -> Observation | None:
        config = self.config
        start = time.perf_counter()
        frames = [self.cell.camera(name).capture() for name in config.cameras]
        wall = time.perf_counter() - start
        per_frame = config.capture_time_per_frame
        if per_frame is None:
            cycle.phases.append(PhaseRecord("capture", PhaseKind.CAPTURE, wall))
        else:
            cycle.phases.append(PhaseRecord("capture", PhaseKind.CAPTURE, per_frame * len(frames), wall=wall))
        start = time.perf_counter()
        heightmaps = make_heightmaps(frames, self.spec)
        cycle.phases.append(PhaseRecord("perception", PhaseKind.COMPUTE, time.perf_counter() - start))
        observation = Observation(frames=frames, heightmaps=heightmaps)
        if self.recorder is not None:
            self.recorder.observation(cycle.index, observation)
        if heightmaps.coverage < config.min_coverage:
            cycle.outcome = Outcome.BAD_OBSERVATION
            valid = sum(bool(np.any(frame.depth > 0)) for frame in frames)
            cycle.detail = (
                f"the cameras saw {heightmaps.coverage:.0%} of the workspace "
                f"(need {config.min_coverage:.0%}); "
                f"{valid} of {len(frames)} frames had valid depth"
            )
            self._streaks["bad"] += 1
            if self._streaks["bad"] > config.max_bad_observations:
                raise _StopRun(
                    StopReason.NO_OBSERVATION,
                    f"{self._streaks['bad']} bad observations in a row: {cycle.detail}",
                )
            return None
        self._streaks["bad"] = 0
        cycle.object_pixels = int((heightmaps.depth > config.object_height).sum())
        if cycle.object_pixels < config.clear_pixels:
            cycle.outcome = Outcome.CLEAR
            self._streaks["clear"] += 1
            if self._streaks["clear"] >= config.clear_observations:
                raise _StopRun(
                    StopReason.CLEAR, f"no object in {self._streaks['clear']} observations in a row"
                )
            return None
        self._streaks["clear"] = 0
        return observation

    def _decide(self, cycle: CycleRecord, observation: Observation) -> Proposal:
        start = time.perf_counter()
        try:
            proposal = self.decider.decide(observation, top_k=self.config.top_k)
        except ServerUnavailableError as err:
            cycle.phases.append(PhaseRecord("inference", PhaseKind.COMPUTE, time.perf_counter() - start))
            raise _StopRun(StopReason.SERVER_UNAVAILABLE, str(err)) from err
        except GraspRequestError as err:
            cycle.phases.append(PhaseRecord("inference", PhaseKind.COMPUTE, time.perf_counter() - start))
            raise _StopRun(StopReason.SERVER_REFUSED, str(err)) from err
        cycle.phases.append(PhaseRecord("inference", PhaseKind.COMPUTE, time.perf_counter() - start))
        cycle.proposed = len(proposal.actions)
        return proposal

    def _act(self, cycle: CycleRecord, proposal: Proposal) -> None:
        """Execute the best proposed action that passes the check; the next ranked one if it does not."""
        for rank, action in enumerate(proposal.actions):
            start = time.perf_counter()
            reason = check_action(self.cell, action, q_seed=self.arm.joint_positions())
            cycle.phases.append(PhaseRecord("check", PhaseKind.COMPUTE, time.perf_counter() - start))
            if reason is not None:
                cycle.rejections.append(Rejection(rank, reason))
                continue
            started = self.cell.clock.now()
            try:
                self._execute(cycle, action)
            except NOT_EXECUTABLE as err:
                self._time_aborted(cycle, started)
                cycle.rejections.append(Rejection(rank, f"not executable: {err}"))
                continue
            cycle.action, cycle.rank = action, rank
            return
        cycle.outcome = Outcome.NO_ACTION
        cycle.detail = f"none of the {len(proposal.actions)} proposed actions could be executed"

    def _time_aborted(self, cycle: CycleRecord, started: float) -> None:
        """Time what a refused primitive ran before the refusal (primitives plan first, so often nothing).

        A segment refused mid-way (the safety layer checks each one against the measured joints) leaves
        the segments before it executed: their trajectories are motion; the rest of the cell-clock time
        since the primitive started is the gripper's.
        """
        moved = self.arm.drain()
        for trajectory in moved:
            cycle.phases.append(self.timer.motion("aborted_motion", trajectory))
        rest = self.cell.clock.now() - started - sum(t.duration for t in moved)
        if rest > ABORT_GRIPPER_MIN:
            cycle.phases.append(PhaseRecord("aborted_gripper", PhaseKind.GRIPPER, rest, bound=rest))

    def _execute(self, cycle: CycleRecord, action: Action) -> None:
        clear = not self.guard.in_view(self.arm.joint_positions())
        if action.primitive is Primitive.SHIFT:
            length = None if action.push is None else float(math.hypot(action.push[0], action.push[1]))
            shift = execute_shift(self.cell, position=action.position, yaw=action.yaw, push_length=length)
            cycle.phases += self.timer.records(shift.phases, self.arm.drain(), clear=clear)[0]
            cycle.outcome = Outcome.SHIFTED
            return
        width = self.cell.gripper.max_width if action.width is None else action.width
        self.gripper.before_open = None
        grasp = execute_grasp(self.cell, position=action.position, yaw=action.yaw, width=width)
        records, clear = self.timer.records(grasp.phases, self.arm.drain(), clear=clear)
        cycle.phases += records
        start = time.perf_counter()
        state = self.cell.gripper.state()
        cycle.phases.append(PhaseRecord("verify", PhaseKind.VERIFY, time.perf_counter() - start))
        cycle.gripper_width = state.width
        if not state.object_detected:
            opened = self.cell.gripper.open()
            cycle.phases += self.timer.records([Phase("release", opened)], [], clear=clear)[0]
            cycle.outcome = Outcome.MISSED
            return
        try:
            place = place_in_bin(self.cell)
        except NOT_EXECUTABLE as err:
            raise _StopRun(
                StopReason.MOTION_REFUSED, f"holding an object but cannot reach the bin: {err}"
            ) from err
        cycle.phases += self.timer.records(place.phases, self.arm.drain(), clear=clear)[0]
        # The jaws were read over the bin just before they opened: still holding means it went in.
        at_bin = self.gripper.before_open
        if at_bin is not None and not at_bin.object_detected:
            cycle.outcome = Outcome.DROPPED
            cycle.detail = f"the jaws closed to {at_bin.width * 1000:.1f} mm on the way to the bin"
            return
        cycle.outcome = Outcome.PICKED

    # -- bookkeeping ---------------------------------------------------------------------------
    def _finish(self, cycle: CycleRecord, proposal: Proposal | None) -> None:
        if proposal is not None:
            cycle.timings = dict(proposal.timings)
        if self.judge is not None:
            cycle.judge = self.judge.facts()
        self.timeline.add(cycle)
        if self.recorder is not None:
            self.recorder.cycle(cycle, proposal)
        if self.on_cycle is not None:
            self.on_cycle(cycle, self.timeline)

    def _limit(self) -> tuple[StopReason, str] | None:
        config, timeline = self.config, self.timeline
        picks = timeline.count(Outcome.PICKED)
        if config.max_picks is not None and picks >= config.max_picks:
            return StopReason.PICKS, f"{picks} picks reached"
        if config.max_duration is not None and timeline.serial_time >= config.max_duration:
            return StopReason.DURATION, f"{timeline.serial_time:.1f} s reached"
        if config.max_actions is not None and timeline.actions >= config.max_actions:
            return StopReason.MAX_ACTIONS, f"{timeline.actions} actions reached"
        if self._stop_requested:
            return StopReason.INTERRUPTED, "stop requested (Ctrl-C): the last motion finished"
        return None

    def _safe_stop(self) -> None:
        # An arm that is already faulted or gone is held by its controller.
        with contextlib.suppress(HardwareError):
            self.arm.stop()

    @contextmanager
    def _interrupts(self) -> Iterator[None]:
        """The first Ctrl-C asks for a stop after the current motion; a second one stops at once."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return

        def handler(signum: int, frame: FrameType | None) -> None:
            if self._stop_requested:
                raise KeyboardInterrupt
            self._stop_requested = True

        previous = signal.signal(signal.SIGINT, handler)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)
