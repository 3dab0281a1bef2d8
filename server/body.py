"""Reading a request body under a size limit and two clocks, and noticing when its client has gone.

Used by :class:`server.admission.AdmissionMiddleware`, after the headers have been judged: a body must
arrive whole within ``body_timeout_s`` and never pause longer than ``idle_timeout_s``, or the request ends
with 408; once it has arrived, a watcher waits for the client's disconnect so queued work for a client
that left is dropped before it starts.
"""

from __future__ import annotations

from collections.abc import Callable, Coroutine
from typing import Any

import anyio
from starlette.types import Message, Receive

# How long a refused request's remaining body is read (and dropped) before the answer goes out.
DRAIN_S = 1.0


class ClientDisconnected(Exception):
    """The client went away before its request body arrived."""


class BodyTooLarge(Exception):
    """The body grew past the size limit."""


class BodyTimeout(Exception):
    """The body did not arrive in time; the message says which clock ran out."""


async def read_body(receive: Receive, *, limit: int, total_s: float, idle_s: float) -> bytes:
    """The whole body of a request.

    Raises:
        BodyTooLarge: once more than ``limit`` bytes have come.
        BodyTimeout: if the body takes longer than ``total_s``, or pauses longer than ``idle_s``.
        ClientDisconnected: if the client goes away first.
    """
    chunks: list[bytes] = []
    size = 0
    deadline = anyio.current_time() + total_s
    while True:
        left = deadline - anyio.current_time()
        message: Message | None = None
        with anyio.move_on_after(min(idle_s, max(left, 0.0))):
            message = await receive()
        if message is None:
            if left <= idle_s:
                raise BodyTimeout(f"the request body did not arrive within {total_s:g} s")
            raise BodyTimeout(f"the request body paused for more than {idle_s:g} s")
        if message["type"] != "http.request":
            raise ClientDisconnected
        chunk = message.get("body", b"")
        size += len(chunk)
        if size > limit:
            raise BodyTooLarge
        chunks.append(chunk)
        if not message.get("more_body", False):
            return b"".join(chunks)


async def drain(receive: Receive, *, budget: int, within_s: float = DRAIN_S) -> bool:
    """Read and drop what the client is still sending, up to ``budget`` bytes and ``within_s`` seconds.

    Closing a connection with unread data makes the kernel reset it, and the client would see a reset
    instead of the answer; a client that keeps sending past the budget or the time is not waited for.

    Returns:
        True if the body ended (the connection can be kept), False if it was cut short.
    """
    size = 0
    with anyio.move_on_after(within_s):
        while size <= budget:
            message = await receive()
            if message["type"] != "http.request" or not message.get("more_body", False):
                return True
            size += len(message.get("body", b""))
    return False


def replay_then_wait(body: bytes, gone: anyio.Event) -> Receive:
    """A ``receive`` that hands the app the already-read body, then reports the disconnect when it comes.

    The real ``receive`` belongs to the disconnect watcher (:func:`watch_disconnect`) from then on.
    """
    sent = False

    async def replay() -> Message:
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        await gone.wait()
        return {"type": "http.disconnect"}

    return replay


def watch_disconnect(
    receive: Receive, gone: anyio.Event, on_gone: Callable[[], None]
) -> Callable[[], Coroutine[Any, Any, None]]:
    """A task that waits for the client's disconnect (after the whole body), sets ``gone`` and calls
    ``on_gone`` (which cancels the request's work)."""

    async def watch() -> None:
        while (await receive())["type"] == "http.request":
            continue
        gone.set()
        on_gone()

    return watch
