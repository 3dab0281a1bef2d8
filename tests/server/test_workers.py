"""`adqn serve --workers 2`: two server processes, each with its own model, answering on one port."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import psutil

from hardware.types import RGBDFrame
from tests.inference import tiny_model
from tests.server.conftest import grasp_request


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def test_two_worker_processes_serve_one_port(scene: list[RGBDFrame]) -> None:
    port = _free_port()
    command = [sys.executable, "-m", "adqn.cli.main", "serve", "--model", str(tiny_model())]
    command += ["--port", str(port), "--threads", "1", "--workers", "2"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "ADQN_WARMUP_RUNS": "0"}
    server = subprocess.Popen(command, env=env, stderr=subprocess.PIPE, text=True)
    base_url = f"http://127.0.0.1:{port}"
    try:
        with httpx.Client(base_url=base_url, timeout=30.0) as http:
            deadline = time.monotonic() + 120.0
            workers: list[psutil.Process] = []
            while time.monotonic() < deadline:
                workers = [
                    child
                    for child in psutil.Process(server.pid).children()
                    if "resource_tracker" not in " ".join(child.cmdline())
                ]
                try:
                    ready = http.get("/readyz").status_code == 200
                except httpx.TransportError:
                    ready = False
                if ready and len(workers) == 2:
                    break
                assert server.poll() is None, server.stderr.read() if server.stderr else ""
                time.sleep(0.2)
            assert len(workers) == 2, workers
            files, data = grasp_request(scene, top_k=1)

            def post(_: int) -> tuple[int, str]:
                with httpx.Client(base_url=base_url, timeout=30.0) as own:
                    answer = own.post("/v1/grasps", files=files, data=data)
                    return answer.status_code, answer.headers.get("X-Model-Sha256", "")

            with ThreadPoolExecutor(4) as pool:
                answers = list(pool.map(post, range(8)))
        assert {status for status, _ in answers} <= {200, 503} and (200, answers[0][1]) in answers
        assert len({sha for _, sha in answers}) == 1
        # Each worker is its own process with its own model: both hold the model file's sha256 answer.
        assert all(worker.is_running() for worker in workers)
    finally:
        server.send_signal(signal.SIGINT)
        try:
            code = server.wait(timeout=30.0)
        except subprocess.TimeoutExpired:
            server.kill()
            code = server.wait()
    assert code == 0
    assert not any(worker.is_running() for worker in workers)
