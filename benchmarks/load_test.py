"""Load test of `adqn serve` on loopback: keyed clients, key-less slow uploaders, and the server's memory.

The server runs as its own process (`python -m adqn.cli.main serve`, the key in ADQN_API_KEY). First a
single client sends --baseline-requests requests one at a time (the single-client latency); then, for
--duration seconds, --clients keyed clients post as fast as the server lets them (no retries; a 503 waits
its Retry-After) while --slow-uploaders clients without a key each keep a connection open, sending a body a
byte at a time; the server's resident memory is sampled all along; then the single client again.

Pass: the keyed clients got only 200 and 503 answers and no transport error; the p95 latency of their
200s is at most 2x the single-client median (before and after pooled); the server's RSS stayed at most
--max-rss-gb; the slow uploaders got only 401 (refused from their headers) or 408 and were connected
throughout. Prints a markdown table and exits 1 on a failure.

Usage:
    python benchmarks/load_test.py [--model models/adqn.onnx] [--clients 16] [--duration 60]
                                   [--slow-uploaders 16] [--workers 1] [--max-in-flight 2] [--threads 2]
                                   [--deadline 3] [--retry-after 5] [--processes 1]
"""

from __future__ import annotations

import argparse
import os
import secrets
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import httpx
import psutil
from serve_latency import clutter_frames

from adqn import SHIPPED_MODEL
from adqn.client import GraspClient, LoadReport, measure_load
from adqn.cpu import read_cpu_info
from adqn.inference.model_card import load_model_card
from hardware.types import RGBDFrame

SLOW_HEADERS = (
    b"POST /v1/grasps HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 10000000\r\n"
    b"Content-Type: multipart/form-data; boundary=x\r\n\r\n--x"
)


def start_server(args: argparse.Namespace, key: str, port: int) -> subprocess.Popen[bytes]:
    """`adqn serve` in its own process, ready to answer."""
    command = [sys.executable, "-m", "adqn.cli.main", "--log-level", "warning", "serve"]
    command += ["--model", str(args.model), "--port", str(port), "--threads", str(args.threads)]
    command += ["--workers", str(args.processes)]
    env = {**os.environ, "ADQN_API_KEY": key, "ADQN_WORKERS": str(args.workers)}
    env |= {"ADQN_MAX_IN_FLIGHT": str(args.max_in_flight), "ADQN_RETRY_AFTER_S": str(args.retry_after)}
    env |= {"ADQN_REQUEST_DEADLINE_S": str(args.deadline)}
    server = subprocess.Popen(command, env=env)
    deadline = time.monotonic() + 300.0
    while time.monotonic() < deadline:
        if server.poll() is not None:
            raise SystemExit(f"the server exited with {server.returncode}")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=2.0).status_code == 200:
                return server
        except httpx.TransportError:
            pass
        time.sleep(0.5)
    server.kill()
    raise SystemExit("the server did not become ready in 300 s")


def single_client(base_url: str, key: str, frames: list[RGBDFrame], requests: int) -> list[float]:
    """Latencies (s) of ``requests`` requests sent one at a time."""
    latencies = []
    with GraspClient(base_url, api_key=key, timeout=120.0, retries=0) as client:
        for _ in range(requests):
            start = time.perf_counter()
            client.grasps(frames, top_k=10)
            latencies.append(time.perf_counter() - start)
    return latencies


class SlowUploaders:
    """Key-less clients that each keep a connection open, sending a body a byte every 0.5 s."""

    def __init__(self, port: int, count: int) -> None:
        self.port = port
        self.answers: Counter[str] = Counter()
        self.connected = 0
        self.least_connected = count
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._run, daemon=True) for _ in range(count)]

    def start(self) -> None:
        for thread in self._threads:
            thread.start()

    def sample(self) -> None:
        """Note how many are connected now (called while the keyed clients run)."""
        with self._lock:
            self.least_connected = min(self.least_connected, self.connected)

    def stop(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join()

    def _run(self) -> None:
        while not self._stop.is_set():
            with socket.create_connection(("127.0.0.1", self.port)) as sock:
                with self._lock:
                    self.connected += 1
                try:
                    answer = self._upload(sock)
                finally:
                    with self._lock:
                        self.connected -= 1
            with self._lock:
                self.answers[answer] += 1

    def _upload(self, sock: socket.socket) -> str:
        sock.sendall(SLOW_HEADERS)
        sock.settimeout(0.5)
        while not self._stop.is_set():
            try:
                data = sock.recv(4096)
            except TimeoutError:
                try:
                    sock.sendall(b"-")
                except OSError:
                    return "reset"
                continue
            except OSError:
                return "reset"
            return data.split(b" ", 2)[1].decode() if data.startswith(b"HTTP/1.1 ") else "closed"
        return "still sending"


def sample_rss(pid: int, stop: threading.Event, peak: list[int], every: Callable[[], None]) -> None:
    """Keep the peak RSS (bytes) of the server and its worker processes in ``peak[0]``."""
    server = psutil.Process(pid)
    while not stop.wait(0.25):
        processes = [server, *server.children(recursive=True)]
        peak[0] = max(peak[0], sum(p.memory_info().rss for p in processes if p.is_running()))
        every()


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--model", type=Path, default=SHIPPED_MODEL)
    parser.add_argument("--clients", type=int, default=16)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--slow-uploaders", type=int, default=16)
    parser.add_argument("--workers", type=int, default=1, help="inference threads per server process")
    parser.add_argument("--max-in-flight", type=int, default=2)
    parser.add_argument(
        "--deadline",
        type=float,
        default=3.0,
        help="ADQN_REQUEST_DEADLINE_S: the longest a request waits for the inference thread (about half an "
        "inference of the shipped model on a loaded 2-core machine); the p95 then stays under 2 inferences",
    )
    parser.add_argument("--threads", type=int, default=2, help="intra-op threads of the runtime")
    parser.add_argument("--processes", type=int, default=1, help="adqn serve --workers")
    parser.add_argument("--baseline-requests", type=int, default=5)
    parser.add_argument(
        "--retry-after", type=int, default=5, help="seconds a refused client waits (about one inference)"
    )
    parser.add_argument("--max-rss-gb", type=float, default=2.0)
    return parser.parse_args()


def main() -> int:
    args = parse_args()
    frames = clutter_frames(load_model_card(args.model).heightmap_spec)
    key = secrets.token_urlsafe(24)
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    base_url = f"http://127.0.0.1:{port}"
    server = start_server(args, key, port)
    try:
        before = single_client(base_url, key, frames, args.baseline_requests)
        uploaders = SlowUploaders(port, args.slow_uploaders)
        uploaders.start()
        time.sleep(1.0)
        stop, peak = threading.Event(), [0]
        sampler = threading.Thread(target=sample_rss, args=(server.pid, stop, peak, uploaders.sample))
        sampler.start()
        report = measure_load(
            base_url, frames, clients=args.clients, duration_s=args.duration, api_key=key, top_k=10
        )
        stop.set()
        sampler.join()
        uploaders.stop()
        after = single_client(base_url, key, frames, args.baseline_requests)
    finally:
        server.terminate()
        server.wait(timeout=60.0)
    return print_results(args, report, before + after, peak[0], uploaders)


def print_results(
    args: argparse.Namespace, report: LoadReport, single: list[float], peak_rss: int, uploaders: SlowUploaders
) -> int:
    """The markdown tables and the verdict; the exit code."""
    cpu = read_cpu_info()
    flags = " ".join(f for f in ("avx2", "avx512f", "amx_bf16") if f in cpu.flags)
    baseline = statistics.median(single)
    p95 = report.percentile(95)
    checks = {
        "only 200/503, no errors": not report.errors and set(report.statuses) <= {200, 503},
        "p95 of 200s <= 2x single-client": report.statuses.get(200, 0) > 0 and p95 <= 2.0 * baseline,
        f"RSS <= {args.max_rss_gb:g} GB": peak_rss <= args.max_rss_gb * 1e9,
        "uploaders refused from headers": set(uploaders.answers) <= {"401", "408", "still sending"},
        "uploaders connected throughout": uploaders.least_connected >= args.slow_uploaders // 2,
    }
    print(
        f"\nCPU: {cpu.model} ({os.cpu_count()} logical cores; {flags or 'no avx2'}), model {args.model.name}"
    )
    print(
        f"server: workers {args.workers}, max_in_flight {args.max_in_flight}, threads {args.threads}, ",
        end="",
    )
    print(
        f"processes {args.processes}; {len(single)} single-client requests, median {baseline * 1e3:.0f} ms\n"
    )
    columns = ["clients", "s", "requests", "200", "503", "other", "errors", "p50 ms", "p95 ms"]
    print("| " + " | ".join([*columns, "p95 / single", "peak RSS MB"]) + " |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    other = sum(n for status, n in report.statuses.items() if status not in (200, 503))
    cells = [report.clients, f"{report.duration_s:.0f}", report.requests, report.statuses.get(200, 0)]
    cells += [report.statuses.get(503, 0), other, len(report.errors), f"{report.percentile(50) * 1e3:.0f}"]
    cells += [f"{p95 * 1e3:.0f}", f"{p95 / baseline:.2f}x", f"{peak_rss / 1e6:.0f}"]
    print("| " + " | ".join(str(cell) for cell in cells) + " |")
    answers = ", ".join(f"{status} x {n}" for status, n in sorted(uploaders.answers.items()))
    print(f"\n{args.slow_uploaders} key-less slow uploaders: answers {answers}; ", end="")
    print(f"at least {uploaders.least_connected} connected at every sample\n")
    for name, ok in checks.items():
        print(f"- {name}: {'pass' if ok else 'FAIL'}")
    for error in report.errors[:5]:
        print(f"error: {error}")
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
