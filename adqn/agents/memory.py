"""Failure memory: a grasp that failed at a spot is not tried there more than twice in a row.

A policy that sees the same heightmap after a failed grasp tends to propose the same grasp again; on thin
objects that is how a run spends its whole action budget on one object. :class:`FailureMemory` follows
the executed actions: after ``max_repeats`` failed grasps in a row within ``radius`` of each other, grasps
there are dropped from the next ranking, so the next action is the best remaining one (a shift of that
object, or a grasp elsewhere); if none remains, a shift across the spot is proposed. It also counts
*repeated failures*: failed grasps at a spot where ``max_repeats`` had already failed in a row, the figure
evaluation and the pick loop report per run (with the memory avoiding, it stays 0).
:class:`RememberingAgent` puts the memory in front of any agent, learned or scripted.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from adqn.actions import Action, Primitive, make_action
from adqn.agents.base import Agent, Observation, RankedActions
from adqn.perception.grid import HeightmapSpec

# m: about the width of a 2F-85 finger pad (22 mm); grasps closer than this land on the same spot.
FAILED_SPOT_RADIUS = 0.022
MAX_REPEATS = 2
# Extra candidates asked for once a spot is blocked, so something is left after dropping its grasps;
# never past the grasp server's default limit on top_k.
EXTRA_CANDIDATES = 20
MAX_CANDIDATES = 100
SHIFT_LEAD = 0.04  # m: a fallback shift touches down this far before the spot and pushes through it


class FailureMemory:
    """Failed grasps in a row at one spot, the grasps that must not follow them, and the count of repeats.

    Args:
        radius: grasps closer than this (m, in x-y) count as the same spot.
        max_repeats: failed grasps in a row allowed at one spot.
        avoid: drop grasps at a blocked spot from rankings (False: only count).

    Raises:
        ValueError: for a radius that is not positive or fewer than one repeat.
    """

    def __init__(
        self, *, radius: float = FAILED_SPOT_RADIUS, max_repeats: int = MAX_REPEATS, avoid: bool = True
    ) -> None:
        if not (math.isfinite(radius) and radius > 0):
            raise ValueError(f"the failed-spot radius must be a positive number of metres, got {radius}")
        if max_repeats < 1:
            raise ValueError(f"max_repeats must be at least 1, got {max_repeats}")
        self.radius = radius
        self.max_repeats = max_repeats
        self.avoid = avoid
        self.repeated_failures = 0
        self._spot: NDArray[np.float64] | None = None
        self._last: Action | None = None
        self._streak = 0

    @property
    def blocked_spot(self) -> NDArray[np.float64] | None:
        """The x-y spot where grasps may not go next, or None."""
        return self._spot if self._streak >= self.max_repeats else None

    def record(self, action: Action, success: bool) -> None:
        """Note an executed action and whether it succeeded."""
        if action.primitive is not Primitive.GRASP or success:
            self._spot, self._last, self._streak = None, None, 0
            return
        if self._near(action, self._spot):
            if self._streak >= self.max_repeats:
                self.repeated_failures += 1
            self._streak += 1
        else:
            self._streak = 1
        self._spot, self._last = np.asarray(action.position[:2], dtype=np.float64), action

    def allows(self, action: Action) -> bool:
        """Whether ``action`` may be executed next (False: a grasp at the blocked spot)."""
        spot = self.blocked_spot
        return not (self.avoid and action.primitive is Primitive.GRASP and self._near(action, spot))

    def filter(self, ranked: RankedActions, spec: HeightmapSpec, depth: NDArray[np.float32]) -> RankedActions:
        """The ranking without grasps at the blocked spot; a shift across it if nothing else is left.

        Args:
            ranked: an agent's ranking.
            spec: the heightmap grid of the observation (to place a fallback shift).
            depth: the observation's depth heightmap.
        """
        kept = [action for action in ranked.actions if self.allows(action)]
        if len(kept) == len(ranked.actions):
            return ranked
        if not kept and self._last is not None:
            kept = [across(self._last, spec, depth)]
        return RankedActions(kept, ranked.inference_time, dict(ranked.timings), ranked.q_maps)

    def _near(self, action: Action, spot: NDArray[np.float64] | None) -> bool:
        if spot is None:
            return False
        return float(np.linalg.norm(np.asarray(action.position[:2]) - spot)) < self.radius


def across(grasp: Action, spec: HeightmapSpec, depth: NDArray[np.float32]) -> Action:
    """A shift along a failed grasp's closing axis that starts just before its spot and pushes through it."""
    direction = np.array([math.cos(grasp.yaw), math.sin(grasp.yaw)])
    start = np.asarray(grasp.position[:2]) - SHIFT_LEAD * direction
    row, col = spec.base_to_pixel(float(start[0]), float(start[1]))
    row, col = min(max(row, 0), spec.height - 1), min(max(col, 0), spec.width - 1)
    return make_action(
        Primitive.SHIFT,
        row=row,
        col=col,
        rotation=grasp.rotation,
        surface_height=float(depth[row, col]),
        spec=spec,
        score=grasp.score,
    )


class RememberingAgent:
    """Any agent with a failure memory in front of it; the loop reports each executed action.

    Args:
        agent: the agent whose rankings are filtered.
        memory: the memory (a fresh one with the defaults if None).
    """

    def __init__(self, agent: Agent, memory: FailureMemory | None = None) -> None:
        self.agent = agent
        self.memory = memory or FailureMemory()
        self.name = agent.name

    @property
    def spec(self) -> HeightmapSpec | None:
        """The wrapped agent's heightmap grid."""
        return self.agent.spec

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        """The wrapped agent's ranking without grasps at a blocked spot (more candidates asked for then)."""
        if self.memory.blocked_spot is None or not self.memory.avoid:
            return self.agent.act(observation, top_k=top_k)  # untouched: the same call as without memory
        wider = max(top_k, min(top_k + EXTRA_CANDIDATES, MAX_CANDIDATES))
        ranked = self.agent.act(observation, top_k=wider)
        hm = observation.heightmaps
        filtered = self.memory.filter(ranked, hm.spec, hm.depth)
        filtered.actions = filtered.actions[:top_k]
        return filtered

    def record(self, action: Action, success: bool) -> None:
        """Tell the memory what was executed and whether it succeeded."""
        self.memory.record(action, success)
