"""End-to-end grasp latency: the HTTP server against the in-process ONNX Predictor and torch eager.

All three answer the same RGB-D frames (rendered by the PyBullet cell's fixed cameras) in this process,
one request at a time, so the ratios are what to read; absolute times vary with the machine. The server
path includes PNG/.npy encoding in the client, HTTP over loopback, decoding, the thread hop and JSON.

Usage:
    python benchmarks/serve_latency.py [--model models/NAME.onnx --checkpoint runs/NAME]
                                       [--preset cpu] [--requests 20] [--views 2] [--threads N]

Without --model, a randomly initialised network of --preset is checkpointed and exported (verified on
2 states) to a temporary folder: timings do not depend on the weights.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from adqn.client import GraspClient
from adqn.inference.export import export_checkpoint
from adqn.inference.predictor import Predictor, TorchPredictor
from adqn.model.config import model_preset
from adqn.model.network import build_network
from adqn.perception.grid import HeightmapSpec
from hardware.config import CellConfig
from hardware.pybullet.cell import build_sim_cell
from hardware.types import RGBDFrame
from server.app import create_app
from server.runner import BackgroundServer
from server.settings import ServerSettings


def sim_frames(views: int) -> list[RGBDFrame]:
    """Frames of the simulated cell's fixed cameras (overhead first)."""
    config = CellConfig()
    names = [mount.name for mount in config.cameras if mount.mount == "fixed"][:views]
    cell = build_sim_cell(config)
    cell.connect()
    try:
        return [cell.camera(name).capture() for name in names]
    finally:
        cell.disconnect()


def prepare_model(args: argparse.Namespace, workdir: Path) -> tuple[Path, Path]:
    """(ONNX model, checkpoint): the given pair, or a random network of the preset exported to ``workdir``."""
    if args.model is not None:
        if args.checkpoint is None:
            raise SystemExit("--model needs --checkpoint too: the torch baseline runs the checkpoint")
        return args.model, args.checkpoint
    config = model_preset(args.preset)
    checkpoint = workdir / "checkpoints" / "latest.pt"
    checkpoint.parent.mkdir(parents=True)
    torch.manual_seed(0)
    torch.save(
        {
            "model_state": build_network(config).state_dict(),
            "model_config": config.model_dump(),
            "heightmap_spec": HeightmapSpec().model_dump(),
            "method": "adqn",
            "preset": args.preset,
            "actions": 0,
            "run": "random-init",
            "train_command": "",
            "commit": None,
        },
        checkpoint,
    )
    model = workdir / f"random-{args.preset}.onnx"
    print(f"exporting a randomly initialised '{args.preset}' network to {model} ...")
    export_checkpoint(checkpoint, model, verify_states=2)
    return model, checkpoint


def timed(calls: dict[str, Callable[[], object]], repeats: int) -> dict[str, list[float]]:
    """Wall times (s) of ``repeats`` calls of each, after one warm-up call each.

    The calls take turns, so a change in the machine's load affects every path alike.
    """
    for call in calls.values():
        call()
    times: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(repeats):
        for name, call in calls.items():
            start = time.perf_counter()
            call()
            times[name].append(time.perf_counter() - start)
    return times


def row(name: str, times: list[float], *, onnx_p50: float, torch_p50: float) -> str:
    p50, p99 = statistics.median(times), float(np.percentile(times, 99))
    ratios = f"{p50 / onnx_p50:.2f}x | {torch_p50 / p50:.2f}x faster"
    return f"| {name} | {p50 * 1e3:.1f} | {p99 * 1e3:.1f} | {ratios} |"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--model", type=Path, default=None, help="exported .onnx (its card beside it)")
    parser.add_argument("--checkpoint", type=Path, default=None, help="the checkpoint or run it came from")
    parser.add_argument("--preset", default="cpu", help="preset of the random network without --model")
    parser.add_argument("--requests", type=int, default=20)
    parser.add_argument("--views", type=int, default=2, choices=(1, 2))
    parser.add_argument("--threads", type=int, default=None, help="intra-op threads (torch and onnxruntime)")
    args = parser.parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    frames = sim_frames(args.views)
    with tempfile.TemporaryDirectory(prefix="adqn-serve-latency-") as tmp:
        model, checkpoint = prepare_model(args, Path(tmp))
        onnx_predictor = Predictor(model, threads=args.threads)
        torch_predictor = TorchPredictor.from_checkpoint(checkpoint)
        settings = ServerSettings(model=model, threads=args.threads, workers=1, max_in_flight=2)
        with BackgroundServer(create_app(settings)) as server, GraspClient(server.base_url) as client:
            times = timed(
                {
                    "served": lambda: client.grasps(frames),
                    "in_process": lambda: onnx_predictor.predict(frames),
                    "eager": lambda: torch_predictor.predict(frames),
                },
                args.requests,
            )
    served, in_process, eager = times["served"], times["in_process"], times["eager"]
    onnx_p50, torch_p50 = statistics.median(in_process), statistics.median(eager)
    card = onnx_predictor.card
    rows, cols = card.heightmap_spec.shape
    print(
        f"\n{card.name} ({card.preset}, {rows} x {cols} heightmap, {card.num_rotations} rotations), "
        f"{len(frames)} view(s), {args.requests} requests each, torch threads {torch.get_num_threads()}\n"
    )
    print("| path | p50 ms | p99 ms | vs in-process ONNX | vs torch eager |")
    print("|---|---|---|---|---|")
    print(row("HTTP server (ONNX)", served, onnx_p50=onnx_p50, torch_p50=torch_p50))
    print(row("in-process Predictor (ONNX)", in_process, onnx_p50=onnx_p50, torch_p50=torch_p50))
    print(row("in-process TorchPredictor (eager)", eager, onnx_p50=onnx_p50, torch_p50=torch_p50))


if __name__ == "__main__":
    main()
