"""What the operator page's recording costs a grasp request: p50 latency with it on and off, same run.

Two servers in this process serve the same model, one keeping the last ``--ring`` decisions for the page
(``ui_decisions``), one with the recording off (``ui_decisions=0``). Both answer the same request bytes
(the two fixed cameras' 640 x 480 views of a seeded 10-object PyBullet clutter scene) one at a time,
taking turns, and the order flips every round, so a change in the machine's load falls on both alike.
No page is open during the timing: what is measured is the request path itself. Also timed: one call of
``DecisionRing.record`` on a real prediction of this model, which is all the recording adds to it, and
the drawing and PNG encoding of one decision's picture, which an open page asks for once per new decision
(on a thread of its own, not the request's).

Usage:
    python benchmarks/ui_overhead.py [--model models/adqn.onnx] [--rounds 30] [--ring 12]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import httpx
from served_frames import clutter_frames, shown_flags

from adqn.client import encode_frames
from adqn.cpu import read_cpu_info
from adqn.inference.predictor import Predictor
from hardware.types import RGBDFrame
from server.app import create_app
from server.decision_picture import decision_png
from server.decisions import DecisionRing
from server.routes.ui import SHOWN_ACTIONS
from server.runner import BackgroundServer
from server.settings import ServerSettings


def post_seconds(http: httpx.Client, files: list, data: dict[str, str]) -> float:
    """Wall-clock seconds of one grasp request as its client sees it."""
    start = time.perf_counter()
    response = http.post("/v1/grasps", files=files, data=data)
    elapsed = time.perf_counter() - start
    if response.status_code != 200:
        raise RuntimeError(f"the server answered {response.status_code}: {response.text[:300]}")
    return elapsed


def alternate(
    servers: dict[str, BackgroundServer], frames: list[RGBDFrame], rounds: int
) -> dict[str, list[float]]:
    """Each server's latencies over ``rounds`` rounds of one request each, the order flipped per round."""
    parts, body = encode_frames(frames)
    data = {"meta": json.dumps({**body, "top_k": 5})}
    clients = {name: httpx.Client(base_url=s.base_url, timeout=600.0) for name, s in servers.items()}
    try:
        for client in clients.values():  # warm-up: first requests pay for allocations and caches
            post_seconds(client, parts, data)
        times: dict[str, list[float]] = {name: [] for name in servers}
        names = list(servers)
        for round_ in range(rounds):
            for name in names if round_ % 2 == 0 else names[::-1]:
                times[name].append(post_seconds(clients[name], parts, data))
        return times
    finally:
        for client in clients.values():
            client.close()


def ring_seconds(
    model: Path, frames: list[RGBDFrame], ring_size: int, calls: int = 2000
) -> tuple[float, float]:
    """Mean seconds of one ``DecisionRing.record`` of a real prediction of ``model``, and of drawing and
    encoding that decision's picture once (what an open page costs per new decision, on its own thread)."""
    prediction = Predictor(model, threads=1).predict(frames, top_k=5)
    ring = DecisionRing(ring_size)
    timings = dict(prediction.timings, total=1.0)
    start = time.perf_counter()
    for _ in range(calls):
        ring.record(prediction, model_id="benchmark", timings=timings)
    record_s = (time.perf_counter() - start) / calls
    pictures = []
    for decision in ring.latest()[:5]:
        start = time.perf_counter()
        decision_png(decision, top_n=SHOWN_ACTIONS)
        pictures.append(time.perf_counter() - start)
    return record_s, statistics.median(pictures)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--model", type=Path, default=Path("models/adqn.onnx"))
    parser.add_argument("--rounds", type=int, default=30)
    parser.add_argument("--ring", type=int, default=12, help="decisions kept when the recording is on")
    parser.add_argument("--threads", type=int, default=1, help="intra-op threads of each server")
    args = parser.parse_args()
    cpu = read_cpu_info()
    spec = Predictor(args.model, threads=1).spec
    frames = clutter_frames(spec)
    servers = {
        name: BackgroundServer(
            create_app(ServerSettings(model=args.model, threads=args.threads, workers=1, ui_decisions=size))
        ).start()
        for name, size in (("recording on", args.ring), ("recording off", 0))
    }
    try:
        times = alternate(servers, frames, args.rounds)
    finally:
        for server in servers.values():
            server.stop()
    record_s, picture_s = ring_seconds(args.model, frames, args.ring)
    flags = shown_flags(cpu)
    print(f"CPU: {cpu.model} ({len(os.sched_getaffinity(0))} cores usable; flags: {flags})")
    print(f"load average at the end: {' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    print(
        f"model: {args.model.name}; {args.rounds} rounds of one request per server; --threads {args.threads}"
    )
    print("| recording | p50 (ms) | mean (ms) | p50 ratio to off |")
    print("|---|---|---|---|")
    off = statistics.median(times["recording off"])
    for name, seconds in times.items():
        p50 = statistics.median(seconds)
        print(f"| {name} | {p50 * 1000:.1f} | {statistics.fmean(seconds) * 1000:.1f} | {p50 / off:.3f} |")
    pairs = [a - b for a, b in zip(times["recording on"], times["recording off"], strict=True)]
    print(f"median paired difference (on - off): {statistics.median(pairs) * 1000:+.2f} ms")
    print(
        f"DecisionRing.record, mean of 2000 calls: {record_s * 1e6:.1f} us "
        f"({record_s / off * 100:.3f} % of the p50 with the recording off)"
    )
    print(f"one decision's picture drawn and PNG-encoded (median of 5): {picture_s * 1000:.1f} ms")


if __name__ == "__main__":
    main()
