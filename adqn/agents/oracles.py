"""Privileged oracles: sim-only agents that read object poses instead of looking at heightmaps.

They bound what learning can reach on a suite. ``oracle-grasp`` takes the grasp that fits best (from
:mod:`adqn.sim.graspable`: the object and yaw whose open jaws clear everything by the most) and never
shifts; when nothing fits it still tries the least obstructed grasp. ``oracle-shift`` grasps the same way
while anything fits, and otherwise shifts the object whose move frees the most grasps: each candidate push
(every object, 16 directions, the closed fingers touching down in free space beside it) is tried
geometrically by moving the object 90 mm along the push, counting the grasps that fit, and putting it back.
Nothing is stepped, so the world the protocol runs is left as it was.

An oracle is ``privileged``: the protocol calls :meth:`OracleAgent.bind` with the simulated environment
after loading a case; ``act`` refuses to run unbound.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from adqn.actions import NUM_ROTATIONS, Action, Primitive, make_action, rotation_yaw
from adqn.agents.base import Observation, RankedActions
from adqn.perception.grid import HeightmapSpec
from adqn.sim.graspable import GraspFit, best_fits
from hardware.pybullet.quiet import quiet_native_output

if TYPE_CHECKING:
    from adqn.sim.env import SimEnv

ORACLES = ("oracle-grasp", "oracle-shift")
PUSH_LENGTH = 0.10  # make_action's shift
PUSHER_HALF = (0.01, 0.011, 0.03)  # the closed fingers: two 10 mm fingers along the push, 22 mm across
PUSHER_HEIGHT = 0.01  # fingertips above the table at the start of a shift (make_action's clearance)
TOUCH_GAP = 0.004  # m between the closed fingers and the object where a push starts
PUSH_MARGIN = 0.002  # m of air the touching-down fingers need
MOVED = PUSH_LENGTH - TOUCH_GAP - 0.006  # how far a push carries the object (it lags the fingers a little)


@runtime_checkable
class PrivilegedAgent(Protocol):
    """An agent that reads the simulator: the protocol binds it to the environment before a run."""

    privileged: bool

    def bind(self, env: SimEnv) -> None:
        """Give the agent the simulated environment of the coming run."""
        ...


@dataclass(frozen=True)
class ShiftPlan:
    """A candidate push and what it frees."""

    body: int
    rotation: int
    start: NDArray[np.float64]
    freed: int


class OracleAgent:
    """A privileged agent: grasps that fit, and for ``oracle-shift`` pushes that free the most grasps.

    Args:
        shifts: whether the oracle may shift (``oracle-shift``) or only grasps (``oracle-grasp``).
    """

    privileged = True
    spec: HeightmapSpec | None = None  # any grid

    def __init__(self, *, shifts: bool) -> None:
        self.shifts = shifts
        self.name = ORACLES[1] if shifts else ORACLES[0]
        self._env: SimEnv | None = None

    def bind(self, env: SimEnv) -> None:
        """Give the oracle the simulated environment whose object poses it reads."""
        self._env = env

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        """Up to ``top_k`` actions for the bound environment's current scene, best first.

        Raises:
            RuntimeError: if the oracle was never bound to an environment.
        """
        if self._env is None:
            raise RuntimeError(f"{self.name} is privileged: bind(env) it to the simulated cell first")
        t0 = time.perf_counter()
        env, spec = self._env, observation.heightmaps.spec
        fits = best_fits(env.client, env.objects, obstacles=self._obstacles(), table_height=spec.table_height)
        fits.sort(key=lambda fit: (fit.feasible, fit.clearance), reverse=True)
        actions = [_grasp(fit, spec) for fit in fits]
        if self.shifts and fits and not fits[0].feasible:
            plan = self._best_shift(spec)
            if plan is not None:
                actions.insert(0, _shift(plan, spec))
        elapsed = time.perf_counter() - t0
        return RankedActions(actions[:top_k], elapsed, {"inference": elapsed})

    def _obstacles(self) -> list[int]:
        assert self._env is not None
        return [] if self._env.tray is None else [self._env.tray]

    def _best_shift(self, spec: HeightmapSpec) -> ShiftPlan | None:
        """The push that frees the most grasps (None if none frees any)."""
        assert self._env is not None
        env = self._env
        best: ShiftPlan | None = None
        for body in env.objects:
            for rotation in range(NUM_ROTATIONS):
                start = self._push_start(body, rotation, spec.table_height)
                if start is None:
                    continue
                freed = self._freed_by(body, rotation, spec.table_height)
                if freed > 0 and (best is None or freed > best.freed):
                    best = ShiftPlan(body, rotation, start, freed)
        return best

    def _push_start(self, body: int, rotation: int, table_height: float) -> NDArray[np.float64] | None:
        """Where the closed fingers touch down to push ``body`` along ``rotation``, if there is room."""
        assert self._env is not None
        cid = self._env.client
        direction = _direction(rotation)
        centre = np.asarray(p.getBasePositionAndOrientation(body, physicsClientId=cid)[0])
        low, high = (np.asarray(v) for v in p.getAABB(body, physicsClientId=cid))
        corners = np.array([[x, y] for x in (low[0], high[0]) for y in (low[1], high[1])])
        reach = float(np.max((corners - centre[:2]) @ direction[:2]))
        start = centre[:2] - (reach + PUSHER_HALF[0] + TOUCH_GAP) * direction[:2]
        position = [float(start[0]), float(start[1]), table_height + PUSHER_HEIGHT + PUSHER_HALF[2]]
        quat = p.getQuaternionFromEuler([0.0, 0.0, rotation_yaw(rotation)])
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=PUSHER_HALF, physicsClientId=cid)
        try:
            for other in [*self._env.objects, *self._obstacles()]:
                points = p.getClosestPoints(
                    bodyA=other,
                    bodyB=-1,
                    distance=PUSH_MARGIN,
                    collisionShapeB=shape,
                    collisionShapePositionB=position,
                    collisionShapeOrientationB=quat,
                    physicsClientId=cid,
                )
                if points:
                    return None
        finally:
            with quiet_native_output():  # Bullet notes every removed shape on stderr
                p.removeCollisionShape(shape, physicsClientId=cid)
        return np.array([start[0], start[1], table_height])

    def _freed_by(self, body: int, rotation: int, table_height: float) -> int:
        """Grasps that fit once ``body`` moved along the push; 0 if it would run into something."""
        assert self._env is not None
        env, cid = self._env, self._env.client
        position, quat = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        moved = np.asarray(position) + MOVED * _direction(rotation)
        try:
            p.resetBasePositionAndOrientation(body, moved.tolist(), quat, physicsClientId=cid)
            others = [b for b in [*env.objects, *self._obstacles()] if b != body]
            for other in others:  # touching a former neighbour it slid along is fine; overlapping is not
                if any(pt[8] < -0.001 for pt in p.getClosestPoints(body, other, 0.0, physicsClientId=cid)):
                    return 0
            fits = best_fits(cid, env.objects, obstacles=self._obstacles(), table_height=table_height)
            return sum(fit.feasible for fit in fits)
        finally:
            p.resetBasePositionAndOrientation(body, position, quat, physicsClientId=cid)


def _direction(rotation: int) -> NDArray[np.float64]:
    yaw = rotation_yaw(rotation)
    return np.array([math.cos(yaw), math.sin(yaw), 0.0])


def _grasp(fit: GraspFit, spec: HeightmapSpec) -> Action:
    row, col = spec.base_to_pixel(float(fit.position[0]), float(fit.position[1]))
    return make_action(
        Primitive.GRASP,
        row=row,
        col=col,
        rotation=fit.rotation,
        surface_height=fit.surface_height,
        spec=spec,
        score=fit.clearance,
    )


def _shift(plan: ShiftPlan, spec: HeightmapSpec) -> Action:
    row, col = spec.base_to_pixel(float(plan.start[0]), float(plan.start[1]))
    return make_action(
        Primitive.SHIFT,
        row=row,
        col=col,
        rotation=plan.rotation,
        surface_height=0.0,
        spec=spec,
        score=float(plan.freed),
    )
