"""Beyond max_in_flight the server answers 503 with Retry-After at once; the client retries, then gives up."""

from __future__ import annotations

import socket
import threading
import time

import httpx
import pytest

from adqn.client import GraspClient, ServerUnavailableError
from hardware.types import RGBDFrame
from server.app import create_app
from server.runner import BackgroundServer
from server.settings import ServerSettings
from tests.inference import tiny_model
from tests.server.conftest import grasp_request, serve


def _in_flight(http: httpx.Client) -> float:
    for line in http.get("/metrics").text.splitlines():
        if line.startswith("adqn_http_requests_in_flight "):
            return float(line.split()[1])
    raise AssertionError("no in-flight gauge in /metrics")


def _wait_for_in_flight(http: httpx.Client, value: float) -> None:
    deadline = time.monotonic() + 20.0
    while _in_flight(http) != value:
        assert time.monotonic() < deadline, f"in-flight gauge never reached {value}"
        time.sleep(0.02)


def test_excess_request_gets_503_then_service_resumes(scene: list[RGBDFrame]) -> None:
    server = serve(max_in_flight=1, workers=1, retry_after_s=2)
    files, data = grasp_request(scene, top_k=2)
    try:
        with httpx.Client(base_url=server.base_url, timeout=30.0) as http:
            # A client that sends its headers and then stalls holds the one slot: deterministic overload.
            stalled = socket.create_connection((server.host, server.port))
            stalled.sendall(
                b"POST /v1/grasps HTTP/1.1\r\nHost: test\r\n"
                b"Content-Type: multipart/form-data; boundary=x\r\nContent-Length: 100000\r\n\r\n--x"
            )
            _wait_for_in_flight(http, 1)
            refused = http.post("/v1/grasps", files=files, data=data)
            assert refused.status_code == 503
            assert refused.headers["Retry-After"] == "2"
            assert "busy" in refused.json()["detail"]
            with (
                GraspClient(server.base_url, retries=2, backoff=0.01, max_backoff=0.05) as client,
                pytest.raises(ServerUnavailableError, match="3 attempt"),
            ):
                client.grasps(scene)
            stalled.close()
            _wait_for_in_flight(http, 0)
            assert http.post("/v1/grasps", files=files, data=data).status_code == 200
            rejected = [
                line
                for line in http.get("/metrics").text.splitlines()
                if line.startswith("adqn_http_requests_rejected")
            ]
            assert (
                rejected and float(rejected[0].split()[1]) == 4
            )  # one plain request + three client attempts
    finally:
        server.stop()


def test_client_gives_up_with_a_clear_error_when_nothing_listens() -> None:
    closed = socket.socket()
    closed.bind(("127.0.0.1", 0))  # bound but not listening: connections are refused
    port = closed.getsockname()[1]
    try:
        with (
            GraspClient(f"http://127.0.0.1:{port}", retries=2, backoff=0.01) as client,
            pytest.raises(
                ServerUnavailableError, match=r"unavailable after 3 attempt\(s\); last: ConnectError"
            ),
        ):
            client.model_card()
    finally:
        closed.close()


def test_client_retries_until_a_starting_server_answers(scene: list[RGBDFrame]) -> None:
    # The socket is bound at construction but listens only once start() runs.
    server = BackgroundServer(create_app(ServerSettings(model=tiny_model(), threads=1)))
    starter = threading.Timer(0.3, server.start)
    starter.start()
    try:
        with GraspClient(server.base_url, retries=12, backoff=0.1, max_backoff=2.0) as client:
            assert len(client.grasps(scene, top_k=1).actions) == 1
    finally:
        starter.join()
        server.stop()
