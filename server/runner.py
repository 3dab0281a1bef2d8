"""Serving an app with uvicorn: ``adqn serve``'s foreground server and a background one for tests.

Both serve on a socket bound before uvicorn starts, so the port is checked and held while the model loads.
"""

from __future__ import annotations

import logging
import socket
import threading
import time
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
