"""Serving an app with uvicorn: ``adqn serve``'s foreground server and a background one for tests.

Both serve on a socket bound before uvicorn starts, so the port is checked and held while the model loads.
With ``settings.processes`` above 1 the foreground server is that many processes sharing the socket
(the kernel hands each new connection to one of them), each with its own model, threads and queue.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import multiprocessing.connection
import multiprocessing.process
import os
import signal
import socket
import threading
import time
from collections.abc import Sequence
from types import TracebackType

import uvicorn
from fastapi import FastAPI
from starlette.types import ASGIApp

from server.app import create_app, url_host
from server.preflight import bind_listening_socket
from server.settings import ServerSettings


def run_server(settings: ServerSettings, *, sock: socket.socket | None = None) -> bool:
    """Serve until interrupted (``adqn serve``), logging through the caller's logging configuration.

    Args:
        settings: the server's settings.
        sock: a socket already bound to ``settings.host:settings.port`` (see
            :func:`server.preflight.bind_listening_socket`); bound here when None.

    Returns:
        False if the server did not start (its log says why), True after a clean shutdown.

    Raises:
        PortUnavailableError: if ``sock`` is None and the address cannot be bound.
    """
    sock = sock or bind_listening_socket(settings.host, settings.port)
    if settings.processes > 1:
        return _run_processes(settings, sock)
    app = create_app(settings)
    host, port = sock.getsockname()[:2]
    app.state.base_url = f"http://{url_host(host)}:{port}"
    # log_config=None: uvicorn's records go to the handlers the CLI configured, in the same format.
    config = uvicorn.Config(app, log_config=None, log_level=logging.getLogger().getEffectiveLevel())
    server = uvicorn.Server(config)
    try:
        server.run(sockets=[sock])
    except SystemExit:
        # uvicorn exits when the lifespan fails (the model did not load); its log has said why.
        return False
    finally:
        sock.close()
    return True


def _run_processes(settings: ServerSettings, sock: socket.socket) -> bool:
    """Serve ``settings.processes`` worker processes on ``sock`` until interrupted; see :func:`run_server`."""
    if settings.threads is None:
        # Each process's runtime would otherwise take every core, and they would fight over them.
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        settings = settings.model_copy(update={"threads": max(1, cores // settings.processes)})
    logger = logging.getLogger(__name__)
    level = logging.getLogger().getEffectiveLevel()
    # spawn, not fork: every worker starts clean and loads its own model and runtime threads.
    context = multiprocessing.get_context("spawn")
    workers = [
        context.Process(target=_serve_worker, args=(settings, sock, level), name=f"adqn-serve-{i}")
        for i in range(settings.processes)
    ]
    for worker in workers:
        worker.start()
    # A service manager stops the server with SIGTERM: shut the workers down as on Ctrl-C.
    previous = signal.signal(signal.SIGTERM, _interrupt)
    logger.info("%d worker processes: %s", len(workers), ", ".join(str(w.pid) for w in workers))
    interrupted = False
    try:
        # Until one ends: a worker that exits by itself (its model did not load, it crashed) ends the server.
        multiprocessing.connection.wait([worker.sentinel for worker in workers])
    except KeyboardInterrupt:
        interrupted = True
    finally:
        _stop_workers(workers)
        sock.close()
        signal.signal(signal.SIGTERM, previous)
    if interrupted:
        # Asked to stop: a worker interrupted while it was still starting is no failure.
        return True
    ended = ", ".join(f"{worker.pid} (exit code {worker.exitcode})" for worker in workers)
    logger.error("a worker process ended by itself, so the server stopped: %s", ended)
    return False


def _stop_workers(workers: Sequence[multiprocessing.process.BaseProcess]) -> None:
    """Ask every live worker to shut down as uvicorn does on Ctrl-C; terminate any still there after 15 s."""
    for worker in workers:
        if worker.is_alive() and worker.pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(worker.pid, signal.SIGINT)
    for worker in workers:
        worker.join(timeout=15.0)
        if worker.is_alive():
            worker.terminate()
            worker.join()


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _serve_worker(settings: ServerSettings, sock: socket.socket, level: int) -> None:
    """One worker process: its own logging, app and model, serving the shared socket."""
    logging.basicConfig(
        level=level,
        format="%(asctime)s %(levelname)-7s %(name)s[%(process)d]: %(message)s",
        datefmt="%H:%M:%S",
    )
    app = create_app(settings)
    host, port = sock.getsockname()[:2]
    app.state.base_url = f"http://{url_host(host)}:{port}"
    server = uvicorn.Server(uvicorn.Config(app, log_config=None, log_level=level))
    try:
        server.run(sockets=[sock])
    except SystemExit as exit_:
        raise SystemExit(exit_.code or 3) from None
    except KeyboardInterrupt:
        pass


class BackgroundServer:
    """An app served by uvicorn on a loopback socket in a daemon thread (tests, benchmarks, embedding).

    The socket is bound before the thread starts, so the port is known and free of races.
    """

    def __init__(
        self, app: ASGIApp, *, host: str = "127.0.0.1", port: int = 0, startup_timeout: float = 60.0
    ) -> None:
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._socket.bind((host, port))
        self.host, self.port = self._socket.getsockname()[:2]
        self._server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))
        if isinstance(app, FastAPI):
            app.state.base_url = self.base_url
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._exit_code: int | str | None = None
        self._startup_timeout = startup_timeout

    def _run(self) -> None:
        try:
            self._server.run(sockets=[self._socket])
        except SystemExit as exit_:
            # uvicorn exits when startup fails; in a thread that only ends the thread, so remember why.
            self._exit_code = exit_.code

    @property
    def base_url(self) -> str:
        """http://host:port of the running server."""
        return f"http://{self.host}:{self.port}"

    def start(self) -> BackgroundServer:
        """Start serving and wait until the lifespan has finished (the model is loaded).

        Raises:
            RuntimeError: if the server does not come up (its log says why).
        """
        self._thread.start()
        deadline = time.monotonic() + self._startup_timeout
        while not self._server.started and self._thread.is_alive() and time.monotonic() < deadline:
            time.sleep(0.02)
        if not self._server.started:
            self.stop()
            raise RuntimeError(
                f"the server on {self.base_url} did not start (exit code {self._exit_code}); see its log"
            )
        return self

    def stop(self) -> None:
        """Ask uvicorn to shut down and wait for the thread."""
        self._server.should_exit = True
        if self._thread.is_alive():
            self._thread.join(timeout=10.0)
        self._socket.close()

    def __enter__(self) -> BackgroundServer:
        return self.start()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
