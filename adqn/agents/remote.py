"""The grasp server as an agent: the observation's raw frames out over REST, ranked actions back.

This is the path a cell controller takes (:class:`adqn.client.GraspClient`), so the pick loop can measure
exactly what a deployed cell would see, network and server included.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from adqn.agents.base import Observation, RankedActions
from adqn.client import GraspClient, ModelChangedError, ServerUnavailableError
from adqn.perception.grid import HeightmapSpec


@dataclass(frozen=True)
class ServerOptions:
    """How a remote agent talks to the server: API key, seconds per request, retries and first backoff."""

    api_key: str | None = None
    timeout: float = 10.0
    retries: int = 3
    backoff: float = 0.5


class RemoteAgent:
    """A grasp server over REST.

    Errors of the client (``ServerUnavailableError`` after its bounded retries, ``GraspRequestError``
    when the server refuses the input, ``ModelChangedError`` when an answer comes from another model than
    the one the agent connected to) propagate to the caller; the pick loop stops safely on them.

    Args:
        client: the connection to the server (closed by :meth:`close`).
        primitives: primitives the server may choose (None: those the served model was trained for).
        spec: the served model's grid, when known (for the caller's own clear-workspace check).
        name: the agent's name in reports.
    """

    def __init__(
        self,
        client: GraspClient,
        *,
        primitives: Sequence[str] | None = None,
        spec: HeightmapSpec | None = None,
        name: str = "server",
    ) -> None:
        self.client = client
        self.primitives = None if primitives is None else tuple(primitives)
        self._spec = spec
        self.name = name

    @classmethod
    def connect(
        cls, url: str, *, options: ServerOptions | None = None, primitives: Sequence[str] | None = None
    ) -> RemoteAgent:
        """The server at ``url``, its grid and name read from its model card.

        Raises:
            ServerUnavailableError: if the server cannot be reached through the client's retries.
        """
        options = options or ServerOptions()
        client = GraspClient(
            url,
            api_key=options.api_key,
            timeout=options.timeout,
            retries=options.retries,
            backoff=options.backoff,
        )
        try:
            card = client.model_card()
        except ServerUnavailableError:
            client.close()
            raise
        if client.model_sha256 != card.get("onnx_sha256"):
            client.close()
            raise ModelChangedError(
                f"the grasp server at {url} named model {client.model_sha256} in its headers but its card is "
                f"of {card.get('onnx_sha256')}: connect again"
            )
        try:
            spec = served_grid(card, url)
        except ValueError:
            client.close()
            raise
        name = f"server:{card.get('name', 'model')}@{str(card.get('onnx_sha256', ''))[:12]}"
        return cls(client, primitives=primitives, spec=spec, name=name)

    @property
    def spec(self) -> HeightmapSpec | None:
        """The served model's grid, when known."""
        return self._spec

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        """The server's ranked actions for the observation's frames (its own timings under ``server_*``)."""
        t0 = time.perf_counter()
        response = self.client.grasps(observation.frames, top_k=top_k, primitives=self.primitives)
        elapsed = time.perf_counter() - t0
        timings = {f"server_{key}": float(value) for key, value in response.timings.items()}
        return RankedActions(list(response.actions), elapsed, timings)

    def close(self) -> None:
        """Close the connection to the server."""
        self.client.close()


def served_grid(card: dict[str, Any], url: str) -> HeightmapSpec:
    """The grid the server builds its heightmaps on: ``/v1/model``'s ``workspace`` (the cell's own with
    ``adqn serve --cell``), else the card's trained grid (a server from before the workspace was served).

    Raises:
        ValueError: if the workspace is turned about base z: a caller's own heightmaps (the pick loop's
            clear-workspace and scene-change checks) are axis-aligned in the base frame.
    """
    served = card.get("workspace")
    if served is None:
        return HeightmapSpec.model_validate(card["heightmap_spec"])
    yaw = float(served.get("placement", {}).get("yaw", 0.0))
    if abs(yaw) > 1e-9:
        raise ValueError(
            f"the grasp server at {url} serves a workspace turned by {math.degrees(yaw):.1f} deg about "
            f"base z (cell {served.get('cell')}); the pick loop and evaluation build their own heightmaps "
            "on an axis-aligned grid: serve a cell with workspace.yaw: 0 for them"
        )
    fields = set(HeightmapSpec.model_fields)
    return HeightmapSpec.model_validate({k: v for k, v in served.items() if k in fields})
