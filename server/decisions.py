"""The operator page's memory: the last decisions the server made, kept as the arrays it computed them on.

Recording a decision is one append of references (and a copy of the chosen rotation's two Q maps) under a
lock, so a grasp request pays nothing measurable for it; the pictures are drawn and PNG-encoded only when
the page asks for one, on a thread of its own, and then kept with the decision.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Annotated

import numpy as np
from fastapi import Depends, Request
from numpy.typing import NDArray

from adqn.actions import Action
from adqn.inference.predictor import Prediction
from adqn.perception.heightmap import Heightmaps

# Answered grasp requests whose latency the page's p50/p95 are taken over.
LATENCY_WINDOW = 1000


@dataclass
class Decision:
    """One answered grasp request, as the operator page shows it.

    Attributes:
        id: increasing number of the decision in this server's life.
        stamp: wall-clock time it was answered (Unix seconds).
        model_id: the served model's id.
        actions: the ranked actions that were sent back.
        heightmaps: the colour and depth heightmaps the model saw.
        rotation: the chosen rotation index (the best action's; the best grasp Q's when none was sent).
        shift_q: the shift Q map of that rotation [H, W].
        grasp_q: the grasp Q map of that rotation [H, W].
        timings: seconds per stage (decode, heightmap, inference, ranking, encode) and in total.
    """

    id: int
    stamp: float
    model_id: str
    actions: list[Action]
    heightmaps: Heightmaps
    rotation: int
    shift_q: NDArray[np.float32]
    grasp_q: NDArray[np.float32]
    timings: dict[str, float]
    png: bytes | None = field(default=None, repr=False)


class DecisionRing:
    """The last ``size`` decisions (size 0: none are kept) and the latency of recent grasp requests.

    Safe to use from the event loop and worker threads at once.

    Args:
        size: how many decisions to keep; 0 turns the recording off (latencies are still counted).

    Raises:
        ValueError: if ``size`` is negative.
    """

    def __init__(self, size: int) -> None:
        if size < 0:
            raise ValueError(f"the decision ring's size must be 0 (off) or more, got {size}")
        self.size = size
        self._decisions: deque[Decision] = deque(maxlen=max(size, 1))
        self._latencies: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    def record(self, prediction: Prediction, *, model_id: str, timings: dict[str, float]) -> None:
        """Keep one answered request's prediction (when recording is on) and count its total latency."""
        with self._lock:
            self._latencies.append(timings.get("total", 0.0))
        if self.size == 0:
            return
        rotation = _chosen_rotation(prediction)
        decision = Decision(
            id=0,
            stamp=time.time(),
            model_id=model_id,
            actions=list(prediction.actions),
            heightmaps=prediction.heightmaps,
            rotation=rotation,
            # Copies, so the ring does not keep every rotation's maps alive through a view.
            shift_q=prediction.shift_q[rotation].copy(),
            grasp_q=prediction.grasp_q[rotation].copy(),
            timings=dict(timings),
        )
        with self._lock:
            decision.id = next(self._ids)
            self._decisions.append(decision)

    def latest(self) -> list[Decision]:
        """The kept decisions, newest first."""
        with self._lock:
            return list(reversed(self._decisions)) if self.size else []

    def get(self, decision_id: int) -> Decision | None:
        """The kept decision with this id, or None once it has left the ring (or never was)."""
        with self._lock:
            return next((d for d in self._decisions if d.id == decision_id), None)

    def latency_percentiles(self) -> tuple[float | None, float | None]:
        """p50 and p95 of the recent grasp requests' total latency in seconds (None before the first)."""
        with self._lock:
            window = np.fromiter(self._latencies, dtype=np.float64)
        if window.size == 0:
            return None, None
        p50, p95 = np.percentile(window, [50, 95])
        return float(p50), float(p95)


def _chosen_rotation(prediction: Prediction) -> int:
    if prediction.actions:
        return int(prediction.actions[0].rotation)
    best = np.unravel_index(int(np.argmax(prediction.grasp_q)), prediction.grasp_q.shape)
    return int(best[0])


def get_decisions(request: Request) -> DecisionRing:
    """The app's decision ring."""
    ring: DecisionRing = request.app.state.decisions
    return ring


# For routes: ``decisions: DecisionsDep`` (tests may swap get_decisions with dependency_overrides).
DecisionsDep = Annotated[DecisionRing, Depends(get_decisions)]
