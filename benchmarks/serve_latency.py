"""Grasp latency of every inference backend side by side: in process and through the HTTP server.

Every backend the predictor accepts (``adqn.inference.backends.BACKENDS``) answers the same RGB-D frames
(two 640 x 480 views of a 10-object clutter scene rendered by the PyBullet cell) in this process, one
request at a time and taking turns, so a change in the machine's load affects them alike; backends this
machine cannot run are skipped with the reason. Ratios are against onnxruntime fp32 in the same run.
The server path adds PNG/.npy encoding in the client, HTTP over loopback, decoding and JSON.

Also printed: the CPU (model, cores, ISA flags), the network's FLOPs per frame (counted with
torch.utils.flop_counter on one batch of all rotations) and the fraction of the CPU's peak each
backend reaches in its precision, with the peak's assumptions.

Usage:
    python benchmarks/serve_latency.py [--model models/adqn.onnx] [--preset cpu] [--requests 10]

Without --model, a randomly initialised network of --preset is exported to a temporary folder: timings
do not depend on the weights.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from adqn.client import GraspClient
from adqn.cpu import CpuInfo, read_cpu_info
from adqn.inference.backends import BACKENDS, BackendUnavailableError, OpenVinoBackend
from adqn.inference.export import export_checkpoint
from adqn.inference.predictor import Predictor
from adqn.model.config import ModelConfig, model_preset
from adqn.model.network import build_network
from adqn.perception.grid import HeightmapSpec
from adqn.sim.env import SimEnv
from hardware.config import CellConfig
from hardware.types import RGBDFrame
from server.app import create_app
from server.runner import BackgroundServer
from server.settings import ServerSettings

FLAGS_SHOWN = ("avx2", "fma", "avx512f", "avx512_vnni", "avx512_bf16", "amx_bf16", "amx_int8")


def clutter_frames(spec: HeightmapSpec) -> list[RGBDFrame]:
    """Both fixed cameras' frames of a seeded 10-object clutter scene."""
    env = SimEnv(CellConfig(), spec)
    try:
        env.reset(kind="clutter", objects=10, seed=0)
        return env.capture()
    finally:
        env.close()


def random_model(preset: str, workdir: Path) -> Path:
    """A randomly initialised network of ``preset``, checkpointed and exported (verified on 2 states)."""
    config = model_preset(preset)
    checkpoint = workdir / "checkpoints" / "latest.pt"
    checkpoint.parent.mkdir(parents=True)
    torch.manual_seed(0)
    state = {"model_state": build_network(config).state_dict(), "model_config": config.model_dump()}
    meta = {"method": "adqn", "preset": preset, "actions": 0, "run": "random-init", "train_command": ""}
    torch.save({**state, "heightmap_spec": HeightmapSpec().model_dump(), **meta, "commit": None}, checkpoint)
    model = workdir / f"random-{preset}.onnx"
    print(f"exporting a randomly initialised '{preset}' network to {model.name} ...")
    export_checkpoint(checkpoint, model, verify_states=2)
    return model


def flops_per_frame(config: ModelConfig) -> int:
    """Multiply-adds x 2 of one forward pass over all rotations (the weights do not matter)."""
    network = build_network(config).eval()
    size, rotations = config.input_size, config.num_rotations
    color, depth = torch.zeros(rotations, 4, size, size), torch.zeros(rotations, 1, size, size)
    counter = FlopCounterMode(display=False)
    with torch.inference_mode(), counter:
        network(color, depth)
    return int(counter.get_total_flops())


def peaks(cpu: CpuInfo, cores: int, ghz: float) -> dict[str, tuple[float | None, str]]:
    """Peak op/s per precision (None where the CPU has no native path) and the op/cycle/core assumed."""
    flags = cpu.flags
    fp32 = 64 if "avx512f" in flags else 32 if {"avx2", "fma"} <= flags else 8
    if "amx_int8" in flags:
        int8, int8_why = 2048, "AMX int8"
    elif "avx512_vnni" in flags:
        int8, int8_why = 256, "AVX-512 VNNI"
    else:
        # vpmaddubsw + vpmaddwd + vpaddd: about twice the fp32 FMA rate in practice.
        int8, int8_why = 2 * fp32, "no VNNI: pmaddubsw chains, 2x fp32"
    bf16: int | None = None
    bf16_why = "no native bf16 (emulated)"
    if "amx_bf16" in flags:
        bf16, bf16_why = 1024, "AMX bf16"
    elif "avx512_bf16" in flags:
        bf16, bf16_why = 128, "AVX-512 BF16"
    fp32_why = {64: "AVX-512 FMA", 32: "AVX2 FMA"}.get(fp32, "SSE")
    scale = cores * ghz * 1e9
    return {
        "fp32": (fp32 * scale, f"{fp32} FLOP/cycle/core ({fp32_why})"),
        "int8": (int8 * scale, f"{int8} op/cycle/core ({int8_why})"),
        "bf16": (None if bf16 is None else bf16 * scale, f"{bf16 or 0} FLOP/cycle/core ({bf16_why})"),
    }


def cpu_ghz() -> float:
    """The clock /proc/cpuinfo reports (the nominal one in a VM); 2.0 GHz where it says nothing."""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("cpu mhz"):
                return float(line.split(":")[1]) / 1000.0
    return 2.0


def load_backends(model: Path, threads: int | None) -> dict[str, Predictor]:
    """A predictor per backend that runs here; the others are reported and skipped."""
    predictors: dict[str, Predictor] = {}
    for name in BACKENDS:
        try:
            predictors[name] = Predictor(model, backend=name, threads=threads)
        except (BackendUnavailableError, FileNotFoundError) as why:
            print(f"skipped {name}: {why}")
    if "ort" not in predictors:
        raise SystemExit("onnxruntime fp32 (ort), the baseline, did not load")
    return predictors


def precision(name: str, predictor: Predictor) -> str:
    """fp32, bf16 or int8: what the backend computes in."""
    if name == "int8":
        return "int8"
    backend = predictor.backend
    return "bf16" if isinstance(backend, OpenVinoBackend) and backend.precision == "bf16" else "fp32"


def timed(calls: dict[str, Callable[[], object]], repeats: int) -> dict[str, list[float]]:
    """Wall times (s) of ``repeats`` calls of each, after one warm-up call each, the calls taking turns."""
    for call in calls.values():
        call()
    times: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(repeats):
        for name, call in calls.items():
            start = time.perf_counter()
            call()
            times[name].append(time.perf_counter() - start)
    return times


def inference_s(predictor: Predictor, frames: list[RGBDFrame], repeats: int) -> float:
    """Median seconds of the inference stage (rotation, forward pass, un-rotation) of ``predictor``."""
    return statistics.median(predictor.predict(frames).timings["inference"] for _ in range(repeats))


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--model", type=Path, default=None, help="exported .onnx (its card beside it)")
    parser.add_argument("--preset", default="cpu", help="preset of the random network without --model")
    parser.add_argument("--requests", type=int, default=10)
    parser.add_argument("--threads", type=int, default=None, help="intra-op threads (default: the runtime's)")
    args = parser.parse_args()
    cpu, cores, ghz = read_cpu_info(), len(os.sched_getaffinity(0)), cpu_ghz()
    with tempfile.TemporaryDirectory(prefix="adqn-serve-latency-") as tmp:
        model = args.model or random_model(args.preset, Path(tmp))
        predictors = load_backends(model, args.threads)
        base = predictors["ort"]
        frames = clutter_frames(base.spec)
        serves_backends = "backend" in ServerSettings.model_fields
        served = list(predictors) if serves_backends else ["ort"]
        if not serves_backends:
            print("served through ort only: this server takes no backend setting")
        with contextlib.ExitStack() as stack:
            clients: dict[str, GraspClient] = {}
            for name in served:
                options = {"backend": name} if serves_backends else {}
                settings = ServerSettings(model=model, threads=args.threads, **options)
                server = stack.enter_context(BackgroundServer(create_app(settings)))
                clients[name] = stack.enter_context(GraspClient(server.base_url))
            calls: dict[str, Callable[[], object]] = {}
            for name, predictor in predictors.items():
                calls[f"{name} in-process"] = lambda p=predictor: p.predict(frames)
                if name in clients:
                    calls[f"{name} HTTP server"] = lambda c=clients[name]: c.grasps(frames)
            times = timed(calls, args.requests)
        forward = {name: inference_s(p, frames, 3) for name, p in predictors.items()}
    report(args, cpu, cores, ghz, base, predictors, times, forward)


def report(
    args: argparse.Namespace,
    cpu: CpuInfo,
    cores: int,
    ghz: float,
    base: Predictor,
    predictors: dict[str, Predictor],
    times: dict[str, list[float]],
    forward: dict[str, float],
) -> None:
    """Print the run's header and the side-by-side table (markdown)."""
    card = base.card
    flops = flops_per_frame(ModelConfig.model_validate(card.architecture))
    peak = peaks(cpu, cores, ghz)
    flags = " ".join(f for f in FLAGS_SHOWN if f in cpu.flags) or "none of " + ", ".join(FLAGS_SHOWN)
    rows, cols = card.heightmap_spec.shape
    print(f"\nCPU: {cpu.model}, {cores} cores available at {ghz:.2f} GHz; flags: {flags}")
    stated = [f"{k} {'-' if v[0] is None else f'{v[0] / 1e9:.0f} G/s'}: {v[1]}" for k, v in peak.items()]
    print("peak = cores x GHz x op/cycle/core; " + "; ".join(stated))
    print(
        f"model: {card.name} ({card.preset}), {rows} x {cols} heightmap padded to {card.padded_size}, "
        f"{card.num_rotations} rotations: {flops / 1e9:.1f} GFLOP per frame (multiply-add = 2)"
    )
    print(f"{args.requests} requests per path, two 640 x 480 views, one request at a time\n")
    baseline = statistics.median(times["ort in-process"])
    print("| backend | precision | path | p50 s | p90 s | vs ORT fp32 in-process | inference s | % of peak |")
    print("|---|---|---|---|---|---|---|---|")
    for label, samples in times.items():
        name, path = label.split(" ", 1)
        kind = precision(name, predictors[name])
        p50, p90 = statistics.median(samples), float(np.percentile(samples, 90))
        reach = "-"
        peak_ops = peak[kind][0]
        if path == "in-process" and peak_ops is not None:
            reach = f"{100 * flops / forward[name] / peak_ops:.0f} %"
        inference = f"{forward[name]:.3f}" if path == "in-process" else "-"
        cells = [name, kind, path, f"{p50:.3f}", f"{p90:.3f}", f"{baseline / p50:.2f}x", inference, reach]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
