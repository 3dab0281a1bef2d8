"""The learner's cell actors on Ray: started, fed weights and actions to take, replaced when they die.

Each actor has ``in_flight`` calls queued, so it acts while the learner is in an update; its calls are
taken back in the order they were made, so an episode arrives whole and in order. A call that fails (the
actor's process was killed, or its simulator raised) costs that actor's unfinished episode: the actor is
killed for good and a new one, with a new seed, takes its place in the fleet.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import numpy as np

from adqn.distributed.actor import ActorReport, CellActor
from adqn.distributed.config import FleetConfig
from adqn.distributed.engine import ClusterLostError
from adqn.rl.config import TrainConfig

logger = logging.getLogger(__name__)

# Seconds between checks that the cluster's head still answers, and the longest a check waits. Ray ends a
# driver whose head has not answered for 60 s; actors keep answering the learner without the head, so
# it is asked on its own, often enough to notice the loss (and write the checkpoint) well before that.
HEALTH_CHECK_S = 10.0
HEALTH_ANSWER_S = 20.0


@dataclass(frozen=True)
class Reported:
    """Actor ``index`` finished a call."""

    index: int
    report: ActorReport


@dataclass(frozen=True)
class Died:
    """Actor ``index`` died; ``lost`` actions of its unfinished episode went with it."""

    index: int
    lost: int
    why: str


Event = Reported | Died


@dataclass
class _Seat:
    """One place in the fleet (its index is the actor's exploration rank) and the actor now in it."""

    index: int
    serial: int
    handle: Any
    version: int = -1
    calls: deque[Any] = field(default_factory=deque)
    episode_actions: int = 0  # the last report's unfinished episode
    acted: int = 0  # the last report's count of the actor's own actions


class Fleet:
    """``fleet.actors`` cell actors acting for one learner.

    Args:
        ray: the ray module (already initialised).
        config: the run's training config.
        fleet: how many actors, how many calls queued on each, restarts allowed.
        first_serial: serial number of the first actor started; every actor ever started by the run has
            its own (kept in checkpoints), which seeds it, so no two actors replay the same scenes.
    """

    def __init__(
        self, ray: ModuleType, config: TrainConfig, fleet: FleetConfig, *, first_serial: int
    ) -> None:
        self.ray = ray
        self.config = config
        self.fleet = fleet
        self.next_serial = first_serial
        self.restarts = 0
        self._retired_acted = 0
        self._checked = time.monotonic()
        self._remote = ray.remote(CellActor)
        cpus = float(ray.cluster_resources().get("CPU", 0.0))
        if fleet.actors * fleet.actor_cpus > cpus:
            logger.warning(
                "the cluster has %.0f CPUs: only %d of the %d actors (%.2g CPU each) can run at once, "
                "the others wait for room",
                cpus,
                int(cpus // fleet.actor_cpus),
                fleet.actors,
                fleet.actor_cpus,
            )
        self.seats = [self._seat(i) for i in range(fleet.actors)]

    def feed(self, epsilon_of: Callable[[int], float], weights: Any, version: int) -> None:
        """Give every actor the newest weights (if it lacks them) and queue calls up to ``in_flight``."""
        for seat in self.seats:
            if seat.version != version:
                seat.handle.set_policy.remote(weights, version)
                seat.version = version
            while len(seat.calls) < self.fleet.in_flight:
                seat.calls.append(seat.handle.act.remote(epsilon_of(seat.index)))

    def events(self, *, block: bool) -> list[Event]:
        """The calls that have finished, oldest first per actor; with ``block``, wait for at least one.

        Raises:
            ClusterLostError: the cluster stopped answering, or dead
                actors were replaced more than ``max_restarts`` times.
        """
        heads = {seat.calls[0]: seat for seat in self.seats if seat.calls}
        if not heads:
            return []
        ready = self._wait(list(heads), num_returns=len(heads), timeout=0.0)
        waited = 0.0
        while block and not ready:
            ready = self._wait(list(heads), num_returns=1, timeout=HEALTH_CHECK_S)
            waited += HEALTH_CHECK_S
            self._check_cluster_when_due()
            if not ready and waited >= self.fleet.report_timeout_s:
                logger.warning("no actor has reported for %.0f s; waiting on", waited)
                waited = 0.0
        self._check_cluster_when_due()
        events: list[Event] = []
        for ref in ready:
            events.extend(self._take(heads[ref]))
        return events

    def drain(self) -> list[Event]:
        """Every queued call's result (the run is over: no new calls are made)."""
        events: list[Event] = []
        while any(seat.calls for seat in self.seats):
            events.extend(self.events(block=True))
        return events

    @property
    def actors_acted(self) -> int:
        """Actions the actors of this session say they took (as of their last reports)."""
        return self._retired_acted + sum(seat.acted for seat in self.seats)

    def stop(self) -> None:
        """Kill every actor (queued calls are dropped)."""
        for seat in self.seats:
            self.ray.kill(seat.handle, no_restart=True)
            seat.calls.clear()

    # -- helpers --------------------------------------------------------------------------------
    def _take(self, seat: _Seat) -> list[Event]:
        """The result of ``seat``'s oldest call: a report, or its actor's death and replacement."""
        ref = seat.calls.popleft()
        try:
            report: ActorReport = self.ray.get(ref)
        except (self.ray.exceptions.RayActorError, self.ray.exceptions.RayTaskError) as err:
            self._check_cluster()  # an actor is "unavailable" too when the whole cluster went away
            died = Died(seat.index, lost=seat.episode_actions, why=_first_line(err))
            logger.warning(
                "actor %d died (%s): its unfinished episode (%d actions) is lost; starting a new one",
                seat.index,
                died.why,
                died.lost,
            )
            self._replace(seat)
            return [died]
        seat.episode_actions = report.episode_actions
        seat.acted = report.acted
        return [Reported(seat.index, report)]

    def _replace(self, seat: _Seat) -> None:
        self.restarts += 1
        if self.restarts > self.fleet.max_restarts:
            raise ClusterLostError(
                f"actors died {self.restarts} times, more than max_restarts ({self.fleet.max_restarts}): "
                "the cell or the cluster keeps failing"
            )
        self.ray.kill(seat.handle, no_restart=True)
        self._retired_acted += seat.acted
        self.seats[seat.index] = self._seat(seat.index)

    def _seat(self, index: int) -> _Seat:
        serial = self.next_serial
        self.next_serial += 1
        seed = int(np.random.SeedSequence([self.config.seed, serial]).generate_state(1)[0] >> 1)
        options = {"num_cpus": self.fleet.actor_cpus, "max_restarts": 0, "max_task_retries": 0}
        try:
            handle = self._remote.options(**options).remote(
                self.config.model_dump(mode="json"), seed=seed, threads=max(1, int(self.fleet.actor_cpus))
            )
        except Exception as err:  # Ray raises several types when no cluster is left to place an actor on
            raise ClusterLostError(f"cannot start actor {index}: {_first_line(err)}") from err
        return _Seat(index=index, serial=serial, handle=handle)

    def _wait(self, refs: list[Any], *, num_returns: int, timeout: float) -> list[Any]:
        try:
            ready, _ = self.ray.wait(refs, num_returns=num_returns, timeout=timeout)
        except Exception as err:  # the connection to the cluster is gone: Ray's error types vary by cause
            raise ClusterLostError(f"the Ray cluster stopped answering: {_first_line(err)}") from err
        return list(ready)

    def _check_cluster_when_due(self) -> None:
        if time.monotonic() - self._checked >= HEALTH_CHECK_S:
            self._check_cluster()

    def _check_cluster(self) -> None:
        """Raise ClusterLostError unless the cluster lists a live node within HEALTH_ANSWER_S."""
        self._checked = time.monotonic()
        answer: list[Any] = []

        def ask() -> None:
            try:
                answer.append([node for node in self.ray.nodes() if node.get("Alive")])
            except Exception as err:  # any failure to answer means the same: no cluster
                answer.append(err)

        # ray.nodes() blocks while Ray retries a lost head, so it is asked from a thread with a deadline.
        thread = threading.Thread(target=ask, daemon=True)
        thread.start()
        thread.join(HEALTH_ANSWER_S)
        if not answer:
            raise ClusterLostError(f"the Ray cluster's head did not answer within {HEALTH_ANSWER_S:.0f} s")
        if isinstance(answer[0], Exception):
            raise ClusterLostError(f"the Ray cluster does not answer: {_first_line(answer[0])}")
        if not answer[0]:
            raise ClusterLostError("the Ray cluster has no live node left")


def _first_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}"
