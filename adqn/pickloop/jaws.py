"""Jaws opened as wide as the grasp needs, not the whole stroke.

A policy's grasp says where and at what yaw to close, not how far to open: every grasp opens the 2F-85 to
its 85 mm stroke, and closing from there on a 30 mm block takes the jaws 0.18 s more at 150 mm/s than
closing from 50 mm. A fast cell opens to the object instead. The opening is read from the heightmap the
decision was made on: along the jaws' closing axis, each finger moves out from the grasp point until its
pad (and a clearance beside it) would come down on nothing above the fingertips' height; the jaws open
to the wider side, since both move together. Where no such place is within the stroke, they open fully,
as before. A real cell's heightmap serves as well as the simulator's: nothing here reads sim state.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from adqn.actions import Action, Primitive
from adqn.agents.base import Agent, Observation, RankedActions
from adqn.agents.memory import RememberingAgent
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from hardware.config import GripperConfig


def fit_jaws(
    proposal: RankedActions, heightmaps: Heightmaps, gripper: GripperConfig, clearance: float
) -> RankedActions:
    """``proposal`` with every grasp's opening set by :func:`jaw_opening` (shifts as they were)."""
    actions = [
        replace(a, width=jaw_opening(heightmaps.depth, heightmaps.spec, a, gripper, clearance))
        if a.primitive is Primitive.GRASP
        else a
        for a in proposal.actions
    ]
    return replace(proposal, actions=actions)


def jaw_opening(
    depth: NDArray[np.float32],
    spec: HeightmapSpec,
    grasp: Action,
    gripper: GripperConfig,
    clearance: float,
) -> float:
    """The opening, m, at which both fingers of ``grasp`` come down beside what lies between them.

    Args:
        depth: the heightmap the grasp was chosen on (m above the table).
        spec: its grid.
        grasp: the grasp (its position's z is the fingertips' height at the close).
        gripper: the jaws' stroke and finger pads.
        clearance: free space kept between each pad and what it closes on, m.
    """
    if clearance < 0:
        raise ValueError(f"the jaws' clearance must be at least 0 m, got {clearance}")
    step = spec.resolution
    axis = np.array([np.cos(grasp.yaw), np.sin(grasp.yaw)])
    across = np.array([-axis[1], axis[0]])
    faces = np.arange(0.0, gripper.max_width / 2 + step / 2, step)  # a pad's inner face from the centre
    footprint = np.arange(0.0, clearance + gripper.finger_thickness + step / 2, step)
    lateral = np.arange(-gripper.finger_width / 2, gripper.finger_width / 2 + step / 2, step)
    tips = grasp.position[2] - spec.table_height
    half = 0.0
    for side in (1.0, -1.0):
        along = side * (faces[:, None, None] + footprint[None, :, None])  # faces x footprint x 1
        points = grasp.position[:2] + along[..., None] * axis + lateral[None, None, :, None] * across
        free = (_heights(depth, spec, points) <= tips).all(axis=(1, 2))
        if not free.any():
            return gripper.max_width
        half = max(half, float(faces[int(np.argmax(free))]) + clearance)
    return min(2.0 * half, gripper.max_width)


def _heights(
    depth: NDArray[np.float32], spec: HeightmapSpec, points: NDArray[np.float64]
) -> NDArray[np.float32]:
    """The heights under base-frame (x, y) ``points`` (last axis); off the map, the nearest edge cell's."""
    rows, cols = spec.base_to_pixels(points)
    rows = np.clip(rows, 0, depth.shape[0] - 1)
    cols = np.clip(cols, 0, depth.shape[1] - 1)
    return depth[rows, cols]


class JawFitting:
    """Any agent whose grasps open only as wide as :func:`jaw_opening` finds, on the heightmaps the agent
    decided on; the serial loop and the decision worker both ask it.

    Args:
        agent: the decider.
        gripper: the jaws' stroke and finger pads.
        clearance: free space kept between each pad and what it closes on, m.
    """

    def __init__(self, agent: Agent, gripper: GripperConfig, clearance: float) -> None:
        if clearance < 0:
            raise ValueError(f"the jaws' clearance must be at least 0 m, got {clearance}")
        self.agent, self.gripper, self.clearance = agent, gripper, clearance
        self.name = agent.name

    @property
    def spec(self) -> HeightmapSpec | None:
        """The wrapped agent's heightmap grid."""
        return self.agent.spec

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        """The wrapped agent's ranking, each grasp's opening fitted to the heightmaps."""
        ranked = self.agent.act(observation, top_k=top_k)
        return fit_jaws(ranked, observation.heightmaps, self.gripper, self.clearance)


def remembering(agent: Agent, gripper: GripperConfig, clearance: float | None) -> RememberingAgent:
    """The loop's decider: ``agent`` behind a failure memory (its own, if it has one), its grasps' openings
    fitted where ``clearance`` is given (None: the whole stroke, the agent's answers untouched)."""
    memory = agent.memory if isinstance(agent, RememberingAgent) else None
    inner = agent.agent if isinstance(agent, RememberingAgent) else agent
    if clearance is None:
        return agent if isinstance(agent, RememberingAgent) else RememberingAgent(agent)
    return RememberingAgent(JawFitting(inner, gripper, clearance), memory)
