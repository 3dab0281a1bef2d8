"""Deciding: who proposes the ranked actions for an observation.

A decider turns an observation (the frames and the heightmaps fused from them) into ranked actions:
a scripted agent or the in-process predictor on the heightmaps, or the grasp server over REST on the
raw frames, exactly as a cell controller would call it. Whether the cell may and can execute one is
:func:`adqn.execution.plan_action`'s to say.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from adqn.actions import Action
from adqn.agents import Agent
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from hardware.types import RGBDFrame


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
