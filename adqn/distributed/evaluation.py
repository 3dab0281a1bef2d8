"""Evaluation runs as Ray tasks: the protocol's runs, spread over a cluster instead of local processes.

Each run is the protocol's own task (:class:`adqn.eval.protocol.RunTask`), seeds and all, executed by the
same function in a Ray worker; so the outcomes, and every table made of them, are the serial run's.
Model files are read by the workers from the paths given: on a multi-node cluster they must be at the
same path on every node (a shared folder), like the cases.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from types import ModuleType
from typing import Any

from adqn.eval.protocol import RunTask, execute
from adqn.eval.runs import RunOutcome


class RayRuns:
    """Runs protocol tasks on the Ray in ``ray``, at most ``workers`` at a time (one CPU each)."""

    def __init__(self, ray: ModuleType) -> None:
        self.ray = ray
        self._execute = ray.remote(num_cpus=1, max_retries=0)(execute)

    def __call__(self, tasks: Sequence[RunTask], workers: int) -> Iterator[RunOutcome]:
        """Outcomes in the order the runs finish (the protocol sorts them)."""
        queue = list(reversed(tasks))
        running: list[Any] = []
        while queue or running:
            while queue and len(running) < workers:
                running.append(self._execute.remote(queue.pop()))
            done, running = self.ray.wait(running, num_returns=1)
            yield self.ray.get(done[0])
