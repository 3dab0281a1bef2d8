"""Grasp latency of every model and inference backend side by side: in process and through the HTTP server.

Every model given, on every backend the predictor accepts (``adqn.inference.backends.BACKENDS``), answers
the same RGB-D frames (two 640 x 480 views of a 10-object clutter scene rendered by the PyBullet cell) in
this process, one request at a time and taking turns, so a change in the machine's load affects them
alike; backends this machine cannot run are skipped with the reason. Ratios are against the first
model's onnxruntime fp32 in the same run, in process and through the server. The server path adds
PNG/.npy encoding in the client, HTTP over loopback, decoding and JSON.

Also printed: the CPU (model, cores, ISA flags), each network's FLOPs per frame (counted with
torch.utils.flop_counter over all rotations of one state) and the fraction of the CPU's peak each
backend reaches in its precision, with the peak's assumptions.

Usage:
    python benchmarks/serve_latency.py [--model models/adqn.onnx ...] [--preset cpu --preset fast]
        [--requests 10]

Each --preset adds a randomly initialised network of that preset, exported to a temporary folder (timings
do not depend on the weights). Without --model or --preset: the cpu and fast presets.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from served_frames import clutter_frames, shown_flags

from adqn.client import GraspClient
from adqn.cpu import CpuInfo, read_cpu_info
from adqn.inference.backends import BACKENDS, BackendUnavailableError, OpenVinoBackend
from adqn.inference.export import export_checkpoint
from adqn.inference.predictor import Predictor
from adqn.model.config import ModelConfig, model_preset
from adqn.model.network import build_network, frame_flops
from adqn.perception.grid import HeightmapSpec
from hardware.types import RGBDFrame
from server.app import create_app
from server.runner import BackgroundServer
from server.settings import ServerSettings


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


def load_backends(label: str, model: Path, threads: int | None) -> dict[str, Predictor]:
    """A predictor per backend that runs here, keyed "label backend"; the others are reported and skipped."""
    predictors: dict[str, Predictor] = {}
    for name in BACKENDS:
        try:
            predictors[f"{label} {name}"] = Predictor(model, backend=name, threads=threads)
        except (BackendUnavailableError, FileNotFoundError) as why:
            print(f"skipped {label} on {name}: {why}")
    if f"{label} ort" not in predictors:
        raise SystemExit(f"onnxruntime fp32 (ort), the baseline, did not load {model}")
    return predictors


def precision(predictor: Predictor) -> str:
    """fp32, bf16 or int8: what the backend computes in."""
    if predictor.backend_name == "int8":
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
    parser.add_argument(
        "--model", type=Path, action="append", default=[], help="exported .onnx (its card beside it)"
    )
    parser.add_argument("--preset", action="append", default=[], help="add a random network of a preset")
    parser.add_argument("--requests", type=int, default=10)
    parser.add_argument("--threads", type=int, default=None, help="intra-op threads (default: the runtime's)")
    args = parser.parse_args()
    presets = args.preset or ([] if args.model else ["cpu", "fast"])
    cpu, cores, ghz = read_cpu_info(), len(os.sched_getaffinity(0)), cpu_ghz()
    with tempfile.TemporaryDirectory(prefix="adqn-serve-latency-") as tmp:
        models = {path.stem: path for path in args.model}
        for preset in presets:
            models[f"{preset} (random)"] = random_model(preset, Path(tmp) / preset)
        predictors: dict[str, Predictor] = {}
        for label, model in models.items():
            predictors.update(load_backends(label, model, args.threads))
        first = next(iter(predictors.values()))
        frames = clutter_frames(first.spec)
        with contextlib.ExitStack() as stack:
            calls: dict[str, Callable[[], object]] = {}
            for key, predictor in predictors.items():
                settings = ServerSettings(
                    model=predictor.path, threads=args.threads, backend=predictor.backend_name
                )
                server = stack.enter_context(BackgroundServer(create_app(settings)))
                client = stack.enter_context(GraspClient(server.base_url))
                calls[f"{key}|in-process"] = functools.partial(predictor.predict, frames)
                calls[f"{key}|HTTP server"] = functools.partial(client.grasps, frames)
            times = timed(calls, args.requests)
        forward = {key: inference_s(p, frames, 3) for key, p in predictors.items()}
    report(args, cpu, cores, ghz, predictors, times, forward)


def report(
    args: argparse.Namespace,
    cpu: CpuInfo,
    cores: int,
    ghz: float,
    predictors: dict[str, Predictor],
    times: dict[str, list[float]],
    forward: dict[str, float],
) -> None:
    """Print the run's header and the side-by-side table (markdown)."""
    peak = peaks(cpu, cores, ghz)
    flags = shown_flags(cpu)
    print(f"\nCPU: {cpu.model}, {cores} cores available at {ghz:.2f} GHz; flags: {flags}")
    stated = [f"{k} {'-' if v[0] is None else f'{v[0] / 1e9:.0f} G/s'}: {v[1]}" for k, v in peak.items()]
    print("peak = cores x GHz x op/cycle/core; " + "; ".join(stated))
    flops: dict[str, int] = {}
    for key, predictor in predictors.items():
        card = predictor.card
        flops[key] = frame_flops(ModelConfig.model_validate(card.architecture))
        rows, cols = card.heightmap_spec.shape
        print(
            f"{key}: {card.name} ({card.preset}, rotations on the {card.rotate}), {rows} x {cols} heightmap "
            f"padded to {card.padded_size}, {card.num_rotations} rotations: {flops[key] / 1e9:.1f} GFLOP "
            "per frame (multiply-add = 2)"
        )
    print(f"{args.requests} requests per path, two 640 x 480 views, one request at a time\n")
    first = next(iter(predictors))
    baselines = {path: statistics.median(times[f"{first}|{path}"]) for path in ("in-process", "HTTP server")}
    header = ["model", "backend", "precision", "path", "p50 s", "p90 s", f"vs {first}, same path"]
    print("| " + " | ".join([*header, "inference s", "% of peak"]) + " |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label, samples in times.items():
        key, path = label.split("|")
        model, backend = key.rsplit(" ", 1)
        predictor = predictors[key]
        kind = precision(predictor)
        p50, p90 = statistics.median(samples), float(np.percentile(samples, 90))
        reach = "-"
        peak_ops = peak[kind][0]
        if path == "in-process" and peak_ops is not None:
            reach = f"{100 * flops[key] / forward[key] / peak_ops:.0f} %"
        inference = f"{forward[key]:.3f}" if path == "in-process" else "-"
        speed = f"{baselines[path] / p50:.2f}x"
        cells = [model, backend, kind, path, f"{p50:.3f}", f"{p90:.3f}", speed, inference, reach]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
