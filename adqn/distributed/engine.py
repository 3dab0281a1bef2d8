"""Ray, the engine: imported on demand, started locally or joined, and shut down.

``adqn train --actors N`` and ``adqn eval --ray-address`` are the only users; without the
``distributed`` extra they say which extra to install instead of failing on an import.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

logger = logging.getLogger(__name__)

EXTRA_HINT = "pip install 'adqn[distributed]'"
# ``--ray-address local`` starts a private Ray on this machine, like leaving the address out.
LOCAL = "local"


class MissingRayError(ImportError):
    """Ray is not installed: the message names the extra that brings it."""


class ClusterLostError(RuntimeError):
    """The Ray cluster stopped answering (its head went away, or no actor can be placed any more)."""


def import_ray(what: str) -> ModuleType:
    """The ``ray`` module, or an error naming the extra to install.

    Args:
        what: the option that needs Ray, for the message (e.g. "--actors").

    Raises:
        MissingRayError: Ray cannot be imported.
    """
    try:
        import ray
    except ImportError as err:
        raise MissingRayError(
            f"{what} runs on Ray, which is not installed: install the distributed extra ({EXTRA_HINT})"
        ) from err
    return ray


def local_cpus() -> int:
    """The CPUs a local Ray is given: this machine's (or this process's share of it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def start_local(ray: ModuleType) -> None:
    """Start a private Ray on this machine: its cores, no dashboard, workers' logs kept off the terminal.

    Ray starts its workers at niceness 15 to keep its own daemons responsive; here the workers are the
    cell actors, which share the cores with the learner in this process, so they start at the learner's
    priority (Ray's job manager does the same for the drivers it starts).
    """
    os.environ.setdefault("RAY_worker_niceness", "0")
    ray.init(
        num_cpus=local_cpus(),
        include_dashboard=False,
        logging_level=logging.WARNING,
        log_to_driver=False,
    )


@contextmanager
def ray_session(what: str, address: str | None = None) -> Iterator[ModuleType]:
    """Ray, started on this machine (no address, or ``local``) or joined at ``address``; shut down after.

    A local Ray gets this machine's cores, no dashboard, and keeps its workers' logs off the terminal
    (they are in Ray's session folder); a Ray already initialised by the caller is used as it is.

    Raises:
        MissingRayError: Ray is not installed.
        ClusterLostError: no cluster answers at ``address``.
    """
    ray = import_ray(what)
    if ray.is_initialized():
        yield ray
        return
    local = address in (None, LOCAL)
    try:
        if local:
            start_local(ray)
        else:
            ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
    except ConnectionError as err:
        raise ClusterLostError(f"no Ray cluster answers at {address}: {err}") from err
    where = "a local Ray" if local else f"the Ray cluster at {address}"
    logger.info("running on %s (%.0f CPUs)", where, ray.cluster_resources().get("CPU", 0))
    try:
        yield ray
    except ClusterLostError:
        # Nothing is left to shut down, and asking a lost head blocks until Ray gives up on it.
        raise
    except BaseException:
        ray.shutdown()
        raise
    ray.shutdown()
