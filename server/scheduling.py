"""The queue in front of the inference threads: first come, first served, with a deadline.

A request waits here for one of ``workers`` threads. It leaves without any work done when its client
disconnects (the admission middleware cancels it) or when its deadline passes first (503 with
Retry-After: by then its answer would come too late to be worth the CPU).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TypeVar

import anyio

T = TypeVar("T")


class DeadlineExceededError(RuntimeError):
    """A request was still waiting for an inference thread when its deadline passed."""


async def run_in_turn(
    job: Callable[[], T], *, limiter: anyio.CapacityLimiter, deadline: float | None, deadline_s: float
) -> T:
    """Run ``job`` on a worker thread once one of ``limiter``'s slots is free, unless ``deadline`` passes.

    Args:
        job: the CPU-bound work (decoding, inference, drawing).
        limiter: the inference threads' slots; waiting for one is the queue.
        deadline: the request's deadline on anyio's clock, or None for no deadline.
        deadline_s: the deadline's length, for the message.

    Raises:
        DeadlineExceededError: if no slot was free before the deadline.
    """
    wait_s = math.inf if deadline is None else deadline - anyio.current_time()
    acquired = False
    with anyio.move_on_after(max(wait_s, 0.0)):
        await limiter.acquire()
        acquired = True
    if not acquired:
        raise DeadlineExceededError(
            f"the request waited past its deadline of {deadline_s:g} s for an inference thread: the server "
            "is busy, retry after Retry-After seconds"
        )
    try:
        # The slot is held here, so the thread pool's own limiter need not bound these jobs.
        return await anyio.to_thread.run_sync(job)
    finally:
        limiter.release()
