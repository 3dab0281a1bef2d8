"""Admission before work: key and limits from the headers, timed body reads, a bounded queue with a deadline.

The requests here need no inference, or hold it with a gate: admission is what they test.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import httpx
import pytest

from adqn.client import GraspClient
from adqn.inference.predictor import Prediction, Predictor
from adqn.perception.heightmap import Heightmaps
from hardware.types import RGBDFrame
from server.app import create_app
from server.deps import get_predictor
from server.runner import BackgroundServer
from server.settings import ServerSettings
from tests.inference import tiny_model
from tests.server.conftest import API_KEY, grasp_request, serve

STALLED_HEADERS = (
    b"POST /v1/grasps HTTP/1.1\r\nHost: 127.0.0.1\r\n"
    b"Content-Type: multipart/form-data; boundary=x\r\nContent-Length: 100000\r\n"
)


def _stalled_upload(server: BackgroundServer, *, key: str | None = None) -> socket.socket:
    """A client that sends its headers and the first bytes of a body, then nothing."""
    sock = socket.create_connection((server.host, server.port))
    key_header = b"" if key is None else f"X-API-Key: {key}\r\n".encode()
    sock.sendall(STALLED_HEADERS + key_header + b"\r\n--x")
    return sock


def _status_line(sock: socket.socket, *, within_s: float) -> str:
    """The first line the server answers on ``sock`` (empty if it closed without answering)."""
    sock.settimeout(within_s)
    try:
        data = sock.recv(4096)
    except TimeoutError:
        return "no answer"
    return data.split(b"\r\n", 1)[0].decode()


def _metric(http: httpx.Client, name: str, headers: dict[str, str] | None = None) -> float:
    for line in http.get("/metrics", headers=headers).text.splitlines():
        if line.startswith(name + " ") or line.startswith(name + "{"):
            return float(line.rsplit(" ", 1)[1])
    return 0.0


def _wait_until(condition: Any, what: str, *, within_s: float = 15.0) -> None:
    deadline = time.monotonic() + within_s
    while not condition():
        assert time.monotonic() < deadline, f"never happened: {what}"
        time.sleep(0.02)


def test_a_missing_key_is_refused_before_the_body_is_read(keyed_server: BackgroundServer) -> None:
    # Finding: the key was checked only after the whole body had arrived, so this client waited forever.
    sock = _stalled_upload(keyed_server)
    try:
        assert _status_line(sock, within_s=8.0) == "HTTP/1.1 401 Unauthorized"
    finally:
        sock.close()


def test_keyless_slow_uploads_take_no_slot_from_keyed_clients(scene: list[RGBDFrame]) -> None:
    # Finding: four key-less slow uploads held every slot, so keyed requests got 503 for 40 s.
    server = serve(api_key=API_KEY, max_in_flight=2, workers=1)
    stalled = [_stalled_upload(server) for _ in range(8)]
    try:
        with GraspClient(server.base_url, api_key=API_KEY, retries=0) as client:
            for _ in range(3):
                assert len(client.grasps(scene, top_k=1).actions) == 1
    finally:
        for sock in stalled:
            sock.close()
        server.stop()


@pytest.mark.parametrize(
    ("overrides", "trickle_s"),
    [
        ({"idle_timeout_s": 0.5, "body_timeout_s": 30.0}, None),  # nothing after the first bytes
        ({"idle_timeout_s": 5.0, "body_timeout_s": 1.0}, 0.2),  # a byte every 0.2 s, never finishing
    ],
    ids=["idle", "total"],
)
def test_a_body_that_does_not_arrive_in_time_gets_408(
    scene: list[RGBDFrame], overrides: dict[str, float], trickle_s: float | None
) -> None:
    server = serve(max_in_flight=1, workers=1, **overrides)
    sock = _stalled_upload(server)
    stop = threading.Event()

    def trickle() -> None:
        while trickle_s is not None and not stop.wait(trickle_s):
            try:
                sock.sendall(b"-")
            except OSError:
                return

    trickler = threading.Thread(target=trickle, daemon=True)
    trickler.start()
    try:
        assert _status_line(sock, within_s=8.0) == "HTTP/1.1 408 Request Timeout"
        # The slot is free again.
        files, data = grasp_request(scene, top_k=1)
        with httpx.Client(base_url=server.base_url, timeout=30.0) as http:
            assert http.post("/v1/grasps", files=files, data=data).status_code == 200
    finally:
        stop.set()
        sock.close()
        trickler.join()
        server.stop()


class GatedPredictor(Predictor):
    """The real tiny-model predictor, whose inference waits until the test opens the gate."""

    def __init__(self) -> None:
        super().__init__(tiny_model(), threads=1)
        self.gate = threading.Event()
        self.started = threading.Semaphore(0)

    def predict_heightmaps(self, heightmaps: Heightmaps, **options: Any) -> Prediction:
        self.started.release()
        assert self.gate.wait(30.0), "the test never opened the gate"
        return super().predict_heightmaps(heightmaps, **options)


@contextmanager
def gated_server(**overrides: Any) -> Iterator[tuple[BackgroundServer, GatedPredictor]]:
    values: dict[str, Any] = {"model": tiny_model(), "threads": 1, "warmup_runs": 0, "retry_after_s": 0}
    app = create_app(ServerSettings(**{**values, **overrides}))
    predictor = GatedPredictor()
    app.dependency_overrides[get_predictor] = lambda: predictor
    server = BackgroundServer(app).start()
    try:
        yield server, predictor
    finally:
        predictor.gate.set()
        server.stop()


def _full_request(server: BackgroundServer, scene: list[RGBDFrame]) -> socket.socket:
    """A complete grasp request sent on a raw socket, whose answer is never read."""
    request = httpx.Request(
        "POST",
        f"{server.base_url}/v1/grasps",
        files=grasp_request(scene, top_k=1)[0],
        data=grasp_request(scene, top_k=1)[1],
    )
    body = request.read()
    head = f"POST /v1/grasps HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: {len(body)}\r\n"
    head += f"Content-Type: {request.headers['content-type']}\r\n\r\n"
    sock = socket.create_connection((server.host, server.port))
    sock.sendall(head.encode() + body)
    return sock


def test_queued_requests_of_clients_that_left_are_skipped(scene: list[RGBDFrame]) -> None:
    # Finding: work for clients that had disconnected kept running, and kept the queue full.
    with (
        gated_server(workers=1, max_in_flight=4) as (server, predictor),
        httpx.Client(base_url=server.base_url, timeout=30.0) as http,
    ):
        files, data = grasp_request(scene, top_k=1)
        answers: list[int] = []
        first = threading.Thread(
            target=lambda: answers.append(http.post("/v1/grasps", files=files, data=data).status_code)
        )
        first.start()
        assert predictor.started.acquire(timeout=15.0)  # the one worker is busy
        leavers = [_full_request(server, scene) for _ in range(2)]
        _wait_until(lambda: _metric(http, "adqn_http_requests_in_flight") == 3, "two requests queued")
        for sock in leavers:
            sock.close()
        # Their clients are gone: the queue drops them before any work is done for them.
        _wait_until(lambda: _metric(http, "adqn_http_requests_in_flight") == 1, "the queue skipped them")
        predictor.gate.set()
        first.join(timeout=30.0)
        assert answers == [200]
        assert _metric(http, 'adqn_stage_duration_seconds_count{stage="inference"}') == 1


def test_a_request_that_waits_past_its_deadline_gets_503(scene: list[RGBDFrame]) -> None:
    with (
        gated_server(workers=1, max_in_flight=2, request_deadline_s=1.0, retry_after_s=3) as (
            server,
            predictor,
        ),
        httpx.Client(base_url=server.base_url, timeout=20.0) as http,
    ):
        files, data = grasp_request(scene, top_k=1)
        first = threading.Thread(target=lambda: http.post("/v1/grasps", files=files, data=data))
        first.start()
        assert predictor.started.acquire(timeout=15.0)
        late = http.post("/v1/grasps", files=files, data=data)
        predictor.gate.set()
        first.join(timeout=30.0)
        assert late.status_code == 503, late.text
        assert late.headers["Retry-After"] == "3"
        assert "deadline" in late.json()["detail"]
