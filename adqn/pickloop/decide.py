"""Deciding and checking: who proposes the ranked actions, and whether the cell can execute one.

A decider turns an observation (the frames and the heightmaps fused from them) into ranked actions:
a scripted agent or the in-process predictor on the heightmaps, or the grasp server over REST on the
raw frames, exactly as a cell controller would call it. The check then refuses what the arm must not
try: targets outside the workspace, fingertips at or below the table, poses the IK cannot reach.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from adqn.actions import Action, Primitive
from adqn.agents import Agent
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from hardware.cell import Cell
from hardware.transforms import make_transform, top_down_rotation
from hardware.types import RGBDFrame

# The fingertips must stay this far above the table top (the safety layer's default margin).
TABLE_CLEARANCE = 0.005  # m


@dataclass(frozen=True)
class Observation:
    """What the cameras saw: the frames and the heightmaps fused from them."""

    frames: list[RGBDFrame]
    heightmaps: Heightmaps


@dataclass
class Proposal:
    """Ranked actions (best first) from a decider, with the timings it reported (s)."""

    actions: list[Action]
    timings: dict[str, float] = field(default_factory=dict)


class Decider(Protocol):
    """Proposes ranked actions for an observation."""

    name: str

    @property
    def spec(self) -> HeightmapSpec | None:
        """The heightmap grid the decider works on (None: any; the loop uses the workspace's)."""
        ...

    def decide(self, observation: Observation, *, top_k: int) -> Proposal:
        """Ranked actions for ``observation``."""
        ...


class AgentDecider:
    """A scripted (or any) :class:`~adqn.agents.Agent` acting on the loop's heightmaps."""

    def __init__(self, agent: Agent) -> None:
        self.agent = agent
        self.name = f"agent:{agent.name}"

    @property
    def spec(self) -> HeightmapSpec | None:
        """Agents take any grid."""
        return None

    def decide(self, observation: Observation, *, top_k: int) -> Proposal:
        """The agent's ranked actions."""
        decision = self.agent.act(observation.heightmaps, top_k=top_k)
        return Proposal(decision.actions, {"inference": decision.inference_time})


class PredictorLike(Protocol):
    """What the loop needs of :class:`adqn.inference.predictor.Predictor`."""

    @property
    def spec(self) -> HeightmapSpec: ...

    def predict_heightmaps(
        self, heightmaps: Heightmaps, *, top_k: int = 10, primitives: Sequence[str] = ("shift", "grasp")
    ) -> PredictionLike: ...


class PredictionLike(Protocol):
    """What the loop reads of a prediction."""

    @property
    def actions(self) -> list[Action]: ...

    @property
    def timings(self) -> dict[str, float]: ...


class PredictorDecider:
    """The in-process predictor (ONNX in onnxruntime) on the loop's heightmaps, fused on its grid."""

    def __init__(
        self, predictor: PredictorLike, *, primitives: Sequence[str] = ("shift", "grasp"), name: str = "model"
    ) -> None:
        self.predictor = predictor
        self.primitives = tuple(primitives)
        self.name = f"predictor:{name}"

    @property
    def spec(self) -> HeightmapSpec:
        """The model's grid: the loop fuses its heightmaps on it."""
        return self.predictor.spec

    def decide(self, observation: Observation, *, top_k: int) -> Proposal:
        """The model's ranked actions."""
        prediction = self.predictor.predict_heightmaps(
            observation.heightmaps, top_k=top_k, primitives=self.primitives
        )
        return Proposal(list(prediction.actions), dict(prediction.timings))


class GraspResponseLike(Protocol):
    """What the loop reads of the server's answer."""

    @property
    def actions(self) -> list[Action]: ...

    @property
    def timings(self) -> dict[str, float]: ...


class GraspClientLike(Protocol):
    """What the loop needs of :class:`adqn.client.GraspClient`."""

    def grasps(
        self, frames: Sequence[RGBDFrame], *, top_k: int = 10, primitives: Sequence[str] = ("shift", "grasp")
    ) -> GraspResponseLike: ...


class ServerDecider:
    """The grasp server over REST: raw frames out, ranked actions back.

    Errors of the client (``ServerUnavailableError`` after its bounded retries, ``GraspRequestError``
    when the server refuses the input) propagate to the loop, which stops safely.
    """

    def __init__(
        self,
        client: GraspClientLike,
        *,
        primitives: Sequence[str] = ("shift", "grasp"),
        spec: HeightmapSpec | None = None,
        name: str = "server",
    ) -> None:
        self.client = client
        self.primitives = tuple(primitives)
        self._spec = spec
        self.name = name

    @property
    def spec(self) -> HeightmapSpec | None:
        """The served model's grid, when known (for the loop's own clear-workspace check)."""
        return self._spec

    def decide(self, observation: Observation, *, top_k: int) -> Proposal:
        """The server's ranked actions (its own timings under ``server_*``)."""
        response = self.client.grasps(observation.frames, top_k=top_k, primitives=self.primitives)
        timings = {f"server_{key}": float(value) for key, value in response.timings.items()}
        return Proposal(list(response.actions), timings)


def check_action(cell: Cell, action: Action, *, q_seed: NDArray[np.float64]) -> str | None:
    """Why the cell must not try ``action`` from joints ``q_seed``, or None if it may.

    Checks that the target (and a shift's end) lies inside the workspace footprint, that the fingertips
    stay above the table, that a grasp's opening fits the jaws, and that the pre-grasp/above poses and
    the target are reachable top-down (at yaw or yaw + pi, as the primitives choose).
    """
    config = cell.config
    position = np.asarray(action.position, dtype=np.float64)
    if position.shape != (3,) or not np.isfinite(position).all() or not math.isfinite(action.yaw):
        return f"the action's pose is not finite: position {position.tolist()}, yaw {action.yaw}"
    if not config.workspace.contains(position):
        return f"target {np.round(position, 3).tolist()} m lies outside the workspace footprint"
    floor = config.table_height + TABLE_CLEARANCE
    if position[2] < floor:
        return f"target z {position[2]:.4f} m is below the table clearance at {floor:.4f} m"
    up = np.array([0.0, 0.0, config.approach_height])
    if action.primitive is Primitive.GRASP:
        width = cell.gripper.max_width if action.width is None else action.width
        if not 0.0 < width <= cell.gripper.max_width:
            return f"grasp width {width:.4f} m is outside the jaws' stroke (0, {cell.gripper.max_width}] m"
        poses = [position + up, position]
    else:
        end = np.asarray(action.end_position, dtype=np.float64)
        if not config.workspace.contains(end):
            return f"the push would end at {np.round(end, 3).tolist()} m, outside the workspace footprint"
        poses = [position + up, position, end, end + up]
    for yaw in (action.yaw, action.yaw + math.pi):
        rotation = top_down_rotation(math.atan2(math.sin(yaw), math.cos(yaw)))
        if all(cell.model.is_reachable(make_transform(rotation, pose), q_seed) for pose in poses):
            return None
    return (
        f"no top-down pose at yaw {math.degrees(action.yaw):.1f} deg (or its opposite) reaches every waypoint"
    )
