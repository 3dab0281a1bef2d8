"""What every agent shares: the observation it acts on, the ranked actions it returns, the protocol."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

from adqn.actions import Action
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from hardware.types import RGBDFrame

if TYPE_CHECKING:
    from adqn.model.qmaps import QMaps


@dataclass(frozen=True)
class Observation:
    """What the cameras saw: the frames and the heightmaps fused from them.

    Agents that work on heightmaps read ``heightmaps``; a remote agent sends ``frames`` to the grasp server,
    exactly as a cell controller would.
    """

    frames: list[RGBDFrame]
    heightmaps: Heightmaps


@dataclass
class RankedActions:
    """An agent's answer: actions best first, how long ``act()`` took and the timings the agent reports.

    Attributes:
        actions: ranked best first (possibly empty: nothing worth trying).
        inference_time: wall time of the call that produced them, s.
        timings: the agent's own breakdown, s (a predictor's decode/heightmap/inference/ranking, a
            server's under ``server_*``, a scripted agent's ``inference``).
        q_maps: the Q maps the actions were ranked from, when the agent computed them in process (kept
            for recordings of what the model saw; None for scripted and remote agents).
    """

    actions: list[Action]
    inference_time: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)
    q_maps: QMaps | None = None


class Agent(Protocol):
    """Proposes ranked actions for an observation: scripted, learned in process, or a grasp server."""

    name: str

    @property
    def spec(self) -> HeightmapSpec | None:
        """The heightmap grid the agent needs (None: any; the caller uses its workspace's)."""
        ...

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        """Up to ``top_k`` actions for ``observation``, best first."""
        ...
