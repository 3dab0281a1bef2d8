"""Bounded load test on loopback: 8 concurrent clients for 20 s against one grasp server.

Pass: no answer other than 200 or 503 (overload refused with Retry-After, never queued without bound)
and no transport error. Prints a markdown table with the status counts, p50/p99 latency of the
successful requests and their rate, and exits 1 on a failure.

Usage:
    python benchmarks/load_test.py [--model models/NAME.onnx] [--preset cpu] [--clients 8]
                                   [--duration 20] [--max-in-flight 4] [--views 2]

Without --model, a randomly initialised network of --preset is exported to a temporary folder.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from serve_latency import prepare_model, sim_frames

from adqn.client import measure_load
from server.app import create_app
from server.runner import BackgroundServer
from server.settings import ServerSettings


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--model", type=Path, default=None)
    parser.add_argument("--preset", default="cpu")
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--max-in-flight", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--views", type=int, default=2, choices=(1, 2))
    args = parser.parse_args()
    args.checkpoint = Path("unused") if args.model is not None else None
    frames = sim_frames(args.views)
    with tempfile.TemporaryDirectory(prefix="adqn-load-test-") as tmp:
        model, _ = prepare_model(args, Path(tmp))
        settings = ServerSettings(model=model, workers=args.workers, max_in_flight=args.max_in_flight)
        with BackgroundServer(create_app(settings)) as server:
            report = measure_load(server.base_url, frames, clients=args.clients, duration_s=args.duration)
    ok = not report.errors and set(report.statuses) <= {200, 503} and report.statuses.get(200, 0) > 0
    print(f"\nmax_in_flight {args.max_in_flight}, workers {args.workers}, {len(frames)} view(s)\n")
    print("| clients | seconds | requests | 200 | 503 | other | errors | p50 ms | p99 ms | req/s | pass |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    other = sum(n for status, n in report.statuses.items() if status not in (200, 503))
    cells = [
        report.clients,
        f"{report.duration_s:.1f}",
        report.requests,
        report.statuses.get(200, 0),
        report.statuses.get(503, 0),
        other,
        len(report.errors),
        f"{report.percentile(50) * 1e3:.1f}",
        f"{report.percentile(99) * 1e3:.1f}",
        f"{report.throughput:.2f}",
        "yes" if ok else "NO",
    ]
    print("| " + " | ".join(str(cell) for cell in cells) + " |")
    for error in report.errors[:5]:
        print(f"error: {error}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
