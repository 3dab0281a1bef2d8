"""Executed pipelining: the next observation captured during the carry, its decision made in a worker.

The simulator is not thread-safe, so every call on the cell (motion, capture, gripper) stays on the
loop's thread; the worker only fuses the captured frames into heightmaps, asks the decider and plans the
best action on a kinematic model of its own. A decision made on frames taken before the release ended
is checked against a fresh frame: only when the heightmaps differ in the action's footprint is it made
again.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import maximum_filter, minimum_filter

from adqn.actions import Action
from adqn.agents import Agent, Observation, RankedActions
from adqn.client import GraspRequestError, ModelChangedError, ServerUnavailableError
from adqn.execution import ActionPlan, Refusal, plan_action
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import make_heightmaps
from adqn.perception.leveling import level_frames
from adqn.pickloop.outcome import Stop, StopReason
from adqn.pickloop.timeline import PhaseKind, PhaseRecord, Rejection
from hardware.cell import Cell
from hardware.motion import MotionPlanner
from hardware.types import CameraIntrinsics, JointTrajectory, RGBDFrame

logger = logging.getLogger(__name__)

# Half side of the square around a grasp that the jaws sweep (open 85 mm plus the pads, any yaw).
FOOTPRINT_HALF = 0.06  # m
# A footprint pixel whose height moved by more than this changed (the simulated D435's depth noise at
# the overhead camera's range is about 2 mm)...
SCENE_CHANGE_HEIGHT = 0.01  # m
# ...and the scene changed where the action acts when this many of them did (16 mm^2 of surface).
SCENE_CHANGE_PIXELS = 25
DECIDER_ERRORS = (ServerUnavailableError, GraspRequestError, ModelChangedError)


@dataclass
class Decision:
    """What the worker made of one captured observation.

    Attributes:
        observation: the frames and their heightmaps.
        phases: perception, inference and check, with their measured wall times (no starts yet).
        proposal: the decider's ranking, or the error it raised (re-raised on the loop's thread).
        planned: the best ranked action the planner accepted from the joints given, with its rank.
        rejections: ranked actions refused before it.
    """

    observation: Observation
    phases: list[PhaseRecord] = field(default_factory=list)
    proposal: RankedActions | BaseException | None = None
    planned: tuple[int, ActionPlan] | None = None
    rejections: list[Rejection] = field(default_factory=list)


@dataclass
class Prefetch:
    """A capture taken during the motion and the decision the worker is making on it.

    Attributes:
        capture: the capture phase, started at ``capture.start`` on the run's timeline.
        future: the worker's :class:`Decision`.
        q_start: the joints the decision's plan starts from (where the motion under way ends).
    """

    capture: PhaseRecord
    future: Future[Decision]
    q_start: NDArray[np.float64]

    def placed(self, decision: Decision) -> list[PhaseRecord]:
        """The capture and the worker's phases on the run's timeline, one after the other from the capture."""
        at = float(self.capture.start or 0.0)
        placed = [self.capture]
        at += self.capture.duration
        for phase in decision.phases:
            placed.append(replace(phase, start=at))
            at += phase.duration
        return placed


def perceive(frames: list[RGBDFrame], spec: HeightmapSpec, *, level_table: bool) -> Observation:
    """What the decider sees of ``frames``: with ``level_table`` each view leveled on the table first
    (:mod:`adqn.perception.leveling`; a view left at its believed pose is logged with the reason), then
    fused into heightmaps. The observation keeps the frames it was fused from."""
    leveled = level_frames(frames, spec, on=level_table)
    for _, view in leveled.kept():
        logger.warning("camera %s not leveled: %s", view.camera, view.reason)
    return Observation(frames=leveled.frames, heightmaps=make_heightmaps(leveled.frames, spec))


class DecisionWorker:
    """One worker thread that turns captured frames into a planned decision.

    Args:
        cell: the cell (its configuration, gripper stroke and kinematic model are read, never its devices).
        agent: the decider.
        spec: the heightmap grid.
        top_k: ranked actions asked for.
        blend: plan grasps as blended picks.
        level_table: level each view on the table before fusion (:func:`perceive`).
    """

    def __init__(
        self,
        cell: Cell,
        agent: Agent,
        spec: HeightmapSpec,
        *,
        top_k: int,
        blend: bool = False,
        level_table: bool = False,
    ) -> None:
        # IK and FK write into the model's data: the worker gets a model (and planner) of its own.
        model = copy.copy(cell.model)
        model.data = model.model.createData()
        self._cell = replace(cell, model=model, planner=MotionPlanner(model, cell.config.motion))
        self._agent, self._spec, self._top_k, self._blend = agent, spec, top_k, blend
        self._level_table = level_table
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="decide")

    def submit(self, frames: list[RGBDFrame], q_start: NDArray[np.float64]) -> Future[Decision]:
        """Start deciding on ``frames`` for a motion that starts at ``q_start``."""
        return self._pool.submit(self._decide, frames, q_start)

    def close(self) -> None:
        """Wait for a decision in progress and stop the thread."""
        self._pool.shutdown(wait=True)

    def _decide(self, frames: list[RGBDFrame], q_start: NDArray[np.float64]) -> Decision:
        start = time.perf_counter()
        observation = perceive(frames, self._spec, level_table=self._level_table)
        decision = Decision(observation)
        decision.phases.append(PhaseRecord("perception", PhaseKind.COMPUTE, time.perf_counter() - start))
        start = time.perf_counter()
        try:
            proposal: RankedActions | BaseException = self._agent.act(observation, top_k=self._top_k)
        except DECIDER_ERRORS as err:
            proposal = err
        decision.proposal = proposal
        decision.phases.append(PhaseRecord("inference", PhaseKind.COMPUTE, time.perf_counter() - start))
        if isinstance(proposal, RankedActions):
            start = time.perf_counter()
            for rank, action in enumerate(proposal.actions):
                plan = plan_action(self._cell, action, q_start=q_start, blend=self._blend)
                if isinstance(plan, Refusal):
                    decision.rejections.append(Rejection(rank, plan.describe()))
                    continue
                decision.planned = (rank, plan)
                break
            decision.phases.append(PhaseRecord("check", PhaseKind.COMPUTE, time.perf_counter() - start))
        return decision


def split_at(trajectory: JointTrajectory, t: float) -> tuple[JointTrajectory, JointTrajectory]:
    """``trajectory`` cut at the sample nearest ``t`` s after its start: the part before and the rest.

    Raises:
        ValueError: if the cut leaves either part without motion.
    """
    times = trajectory.times - trajectory.times[0]
    i = int(np.argmin(np.abs(times - t)))
    if not 0 < i < len(times) - 1:
        raise ValueError(f"cannot cut a {trajectory.duration:.3f} s trajectory at {t:.3f} s")

    def part(lo: int, hi: int) -> JointTrajectory:
        acc = trajectory.accelerations[lo:hi] if trajectory.accelerations.size else trajectory.accelerations
        return JointTrajectory(
            times=times[lo:hi] - times[lo],
            positions=trajectory.positions[lo:hi],
            velocities=trajectory.velocities[lo:hi],
            accelerations=acc,
        )

    return part(0, i + 1), part(i, len(times))


def footprint(spec: HeightmapSpec, action: Action) -> HeightmapSpec:
    """The heightmap grid of the square the action acts in: around a grasp, along a shift's push.

    Its edges lie on the grid of ``spec`` and inside it, so both grids sample the same pixels.
    """
    x, y = float(action.position[0]), float(action.position[1])
    xs, ys = [x], [y]
    if action.push is not None:
        xs.append(x + float(action.push[0]))
        ys.append(y + float(action.push[1]))
    res = spec.resolution

    def snapped(lo: float, hi: float, low: float, high: float) -> tuple[float, float]:
        a = low + math.floor((max(lo, low) - low) / res) * res
        b = low + math.ceil((min(hi, high) - low) / res) * res
        return a, max(b, a + res)

    x_min, x_max = snapped(min(xs) - FOOTPRINT_HALF, max(xs) + FOOTPRINT_HALF, spec.x_min, spec.x_max)
    y_min, y_max = snapped(min(ys) - FOOTPRINT_HALF, max(ys) + FOOTPRINT_HALF, spec.y_min, spec.y_max)
    return spec.model_copy(update={"x_min": x_min, "x_max": x_max, "y_min": y_min, "y_max": y_max})


def footprint_heights(frames: list[RGBDFrame], area: HeightmapSpec) -> NDArray[np.float32]:
    """Heights in ``area`` from ``frames``, each cropped first to where the area lies in its image."""
    return make_heightmaps([_crop(frame, area) for frame in frames], area).depth


def scene_changed(
    stale: list[RGBDFrame], fresh: list[RGBDFrame], spec: HeightmapSpec, action: Action
) -> bool:
    """Whether the heights where ``action`` acts differ between the ``stale`` and the ``fresh`` frames."""
    area = footprint(spec, action)
    before, after = (np.nan_to_num(footprint_heights(frames, area)) for frames in (stale, fresh))
    # Depth noise moves object edges by a pixel between two frames of a still scene: a pixel changed
    # only if its height lies outside the range of its 3 x 3 neighbourhood in the other frame.
    tol = SCENE_CHANGE_HEIGHT
    moved = (after > maximum_filter(before, size=3) + tol) | (after < minimum_filter(before, size=3) - tol)
    moved |= (before > maximum_filter(after, size=3) + tol) | (before < minimum_filter(after, size=3) - tol)
    return int(moved.sum()) >= SCENE_CHANGE_PIXELS


def _crop(frame: RGBDFrame, area: HeightmapSpec) -> RGBDFrame:
    """``frame`` cut to the image box of ``area``'s volume (a few pixels of margin), intrinsics shifted."""
    corners = np.array(
        [
            [x, y, z, 1.0]
            for x in (area.x_min, area.x_max)
            for y in (area.y_min, area.y_max)
            for z in (area.table_height, area.table_height + area.max_height)
        ]
    )
    in_cam = (np.linalg.inv(frame.T_base_cam) @ corners.T)[:3]
    k = frame.intrinsics
    if not (in_cam[2] > 1e-3).all():
        return frame  # the volume reaches behind the camera: keep the whole image
    u = k.fx * in_cam[0] / in_cam[2] + k.cx
    v = k.fy * in_cam[1] / in_cam[2] + k.cy
    margin = 4
    u0, u1 = _pixel_range(u, k.width, margin)
    v0, v1 = _pixel_range(v, k.height, margin)
    if u1 <= u0 or v1 <= v0:
        return frame
    cropped = CameraIntrinsics(width=u1 - u0, height=v1 - v0, fx=k.fx, fy=k.fy, cx=k.cx - u0, cy=k.cy - v0)
    return replace(
        frame,
        color=np.ascontiguousarray(frame.color[v0:v1, u0:u1]),
        depth=np.ascontiguousarray(frame.depth[v0:v1, u0:u1]),
        intrinsics=cropped,
    )


def _pixel_range(coords: NDArray[np.float64], size: int, margin: int) -> tuple[int, int]:
    """The pixel range [lo, hi) covering ``coords`` plus ``margin``, inside [0, size]."""
    lo = int(np.clip(math.floor(float(coords.min())) - margin, 0, size))
    hi = int(np.clip(math.ceil(float(coords.max())) + margin + 1, 0, size))
    return lo, hi


def decision_stop(error: BaseException) -> Stop:
    """The stop for an error the decider raised: a server gone, a request refused, a model changed.

    Raises:
        BaseException: ``error`` itself if it is none of those.
    """
    if isinstance(error, ServerUnavailableError):
        return Stop(StopReason.SERVER_UNAVAILABLE, str(error))
    if isinstance(error, GraspRequestError):
        return Stop(StopReason.SERVER_REFUSED, str(error))
    if isinstance(error, ModelChangedError):
        return Stop(StopReason.MODEL_CHANGED, str(error))
    raise error
