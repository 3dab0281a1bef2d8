"""Inference backends: what runs the exported graph (rotated inputs -> raw Q outputs) for the predictor.

Everything before and after the graph (heightmaps, rotation, ranking) is the one code path of
:mod:`adqn.inference.predictor`; a backend only runs an ONNX file:

- ``ort``: onnxruntime on the CPU (fp32 today).
- ``cuda``: onnxruntime with the TensorRT and CUDA execution providers, when onnxruntime reports them.
- ``openvino``: OpenVINO reading the same ONNX file (the ``fast`` extra). Its inference precision is
  bf16 only where :mod:`adqn.cpu` finds native bf16 instructions, else f32.
- ``int8``: the statically quantised QDQ variant of a model (``NAME-int8.onnx``), run by OpenVINO where it
  is installed, else by onnxruntime. Which file a backend reads is :func:`variant_path`'s business.

Choices that depend on the CPU are made from its flags at run time (:func:`adqn.cpu.read_cpu_info`).
"""

from __future__ import annotations

import importlib
import json
import threading
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, Literal

import numpy as np
import onnxruntime as ort
from numpy.typing import NDArray

from adqn.cpu import CpuInfo, native_bf16, read_cpu_info
from adqn.model.network import INPUT_NAMES, OUTPUT_NAMES

BackendName = Literal["ort", "cuda", "openvino", "int8"]
BACKENDS: tuple[BackendName, ...] = ("ort", "cuda", "openvino", "int8")
FAST_EXTRA = 'pip install "adqn[fast]" (or `make setup`)'
GPU_PROVIDERS = ("TensorrtExecutionProvider", "CUDAExecutionProvider")
Array = NDArray[np.float32]


class BackendUnavailableError(RuntimeError):
    """A backend cannot run on this machine: its extra is not installed or its hardware is absent."""


class Backend(ABC):
    """Runs one ONNX file: inputs ``color`` [R, 4, S, S] and ``depth`` [R, 1, S, S] -> (shift_q, grasp_q)."""

    name: str

    @abstractmethod
    def run(self, color: Array, depth: Array) -> tuple[Array, Array]:
        """The raw outputs (shift_q, grasp_q), each [R, 1, S, S] float32. Thread-safe."""

    @abstractmethod
    def input_shapes(self) -> dict[str, list[int | str]]:
        """Each input's shape as the graph declares it (a string for a dynamic dimension)."""

    @abstractmethod
    def output_names(self) -> list[str]:
        """The graph's outputs, in order."""

    @abstractmethod
    def describe(self) -> str:
        """One line for the startup log: the runtime, its version, device and precision."""


class OrtBackend(Backend):
    """onnxruntime: one shared session (``InferenceSession.run`` is thread-safe)."""

    def __init__(
        self,
        path: Path,
        *,
        threads: int | None = None,
        providers: tuple[str, ...] = ("CPUExecutionProvider",),
    ) -> None:
        options = ort.SessionOptions()
        if threads is not None:
            options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        self._session = ort.InferenceSession(str(path), options, providers=list(providers))
        self._threads = threads
        self.name = "cuda" if any(p in GPU_PROVIDERS for p in providers) else "ort"

    @property
    def providers(self) -> list[str]:
        """The execution providers the session runs on, in priority order."""
        return list(self._session.get_providers())

    def run(self, color: Array, depth: Array) -> tuple[Array, Array]:
        shift, grasp = self._session.run(list(OUTPUT_NAMES), {"color": color, "depth": depth})
        return shift, grasp

    def input_shapes(self) -> dict[str, list[int | str]]:
        return {i.name: list(i.shape) for i in self._session.get_inputs()}

    def output_names(self) -> list[str]:
        return [o.name for o in self._session.get_outputs()]

    def describe(self) -> str:
        threads = "onnxruntime's default" if self._threads is None else str(self._threads)
        providers = ", ".join(self.providers)
        return f"onnxruntime {ort.__version__}, providers {providers}, intra-op threads {threads}"


def openvino_precision(flags: frozenset[str]) -> str:
    """OpenVINO's inference precision for a CPU with these flags.

    bf16 halves the memory traffic where the CPU multiplies bf16 natively (AMX, avx512_bf16); elsewhere
    OpenVINO would emulate it, so f32 is both faster and exact there.
    """
    return "bf16" if native_bf16(flags) else "f32"


class OpenVinoBackend(Backend):
    """OpenVINO on the CPU, one infer request per calling thread (a request is not thread-safe)."""

    def __init__(self, path: Path, *, threads: int | None = None, cpu: CpuInfo | None = None) -> None:
        ov = import_openvino()
        cpu = cpu or read_cpu_info()
        self.precision = openvino_precision(cpu.flags)
        config: dict[str, Any] = {"INFERENCE_PRECISION_HINT": self.precision, "PERFORMANCE_HINT": "LATENCY"}
        if threads is not None:
            config["INFERENCE_NUM_THREADS"] = threads
        core = ov.Core()
        self._model = core.read_model(str(path))
        self._compiled = core.compile_model(self._model, "CPU", config)
        self._outputs = [self._compiled.output(name) for name in OUTPUT_NAMES]
        self._local = threading.local()
        self._version = ov.get_version()
        self._cpu = cpu
        self._threads = threads
        self.name = "openvino"

    def run(self, color: Array, depth: Array) -> tuple[Array, Array]:
        request = getattr(self._local, "request", None)
        if request is None:
            request = self._local.request = self._compiled.create_infer_request()
        results = request.infer({"color": color, "depth": depth})
        # Copies: the request reuses its output buffers on the next call.
        shift, grasp = (np.array(results[port], dtype=np.float32) for port in self._outputs)
        return shift, grasp

    def input_shapes(self) -> dict[str, list[int | str]]:
        shapes: dict[str, list[int | str]] = {}
        for port in self._model.inputs:
            shape = port.get_partial_shape()
            shapes[port.get_any_name()] = [
                d.get_length() if d.is_static else "dynamic" for d in (shape[i] for i in range(len(shape)))
            ]
        return shapes

    def output_names(self) -> list[str]:
        return [port.get_any_name() for port in self._model.outputs]

    def describe(self) -> str:
        threads = "OpenVINO's default" if self._threads is None else str(self._threads)
        reason = "native bf16" if self.precision == "bf16" else "no native bf16 on this CPU"
        return (
            f"OpenVINO {self._version}, CPU {self._cpu.model}, inference precision {self.precision} "
            f"({reason}), threads {threads}"
        )


def import_openvino() -> Any:
    """The openvino module.

    Raises:
        BackendUnavailableError: naming the extra to install when it is missing.
    """
    try:
        return importlib.import_module("openvino")
    except ImportError as err:
        raise BackendUnavailableError(f"the openvino backend needs OpenVINO: {FAST_EXTRA}") from err


def openvino_installed() -> bool:
    """Whether OpenVINO can be imported here."""
    try:
        import_openvino()
    except BackendUnavailableError:
        return False
    return True


def gpu_providers() -> tuple[str, ...]:
    """The GPU execution providers onnxruntime reports available here (TensorRT first), possibly none."""
    available = set(ort.get_available_providers())
    return tuple(p for p in GPU_PROVIDERS if p in available)


def available_backends() -> list[BackendName]:
    """The backends this machine can run (``int8`` also needs a variant file, see :func:`variant_path`)."""
    names: list[BackendName] = ["ort", "int8"]
    if gpu_providers():
        names.append("cuda")
    if openvino_installed():
        names.append("openvino")
    return names


def variant_path(model: Path, backend: str) -> Path:
    """The file a backend reads for ``model``: for ``int8``, its int8 variant ``NAME-int8.onnx``.

    A model whose card says it is int8 is its own int8 variant.
    """
    if backend != "int8":
        return model
    card = model.with_suffix(".json")
    if card.is_file() and json.loads(card.read_text()).get("precision") == "int8":
        return model
    return model.with_name(f"{model.stem}-int8{model.suffix}")


def make_backend(name: str, path: Path, *, threads: int | None = None, cpu: CpuInfo | None = None) -> Backend:
    """Build the named backend over the ONNX file ``path`` (already resolved by :func:`variant_path`).

    Raises:
        ValueError: for an unknown backend name.
        BackendUnavailableError: if the backend's extra or hardware is missing here.
    """
    if name == "ort":
        return OrtBackend(path, threads=threads)
    if name == "cuda":
        providers = gpu_providers()
        if not providers:
            raise BackendUnavailableError(
                "the cuda backend needs onnxruntime-gpu and a CUDA GPU; onnxruntime here offers only "
                f"{', '.join(ort.get_available_providers())}"
            )
        return OrtBackend(path, threads=threads, providers=(*providers, "CPUExecutionProvider"))
    if name == "openvino":
        return OpenVinoBackend(path, threads=threads, cpu=cpu)
    if name == "int8":
        # Without OpenVINO the int8 model still runs, in onnxruntime (describe() says which runtime).
        backend: Backend = (
            OpenVinoBackend(path, threads=threads, cpu=cpu)
            if openvino_installed()
            else OrtBackend(path, threads=threads)
        )
        backend.name = "int8"
        return backend
    raise ValueError(f"unknown backend {name!r}: use one of {', '.join(BACKENDS)} (or auto when serving)")


def check_interface(backend: Backend, padded_size: int) -> str | None:
    """Why the backend's graph does not have the exported interface for ``padded_size``, or None."""
    inputs = backend.input_shapes()
    outputs = backend.output_names()
    if set(inputs) != set(INPUT_NAMES) or outputs != list(OUTPUT_NAMES):
        return (
            f"the model has inputs {sorted(inputs)} and outputs {outputs}; expected inputs "
            f"{list(INPUT_NAMES)} and outputs {list(OUTPUT_NAMES)}"
        )
    for name, channels in zip(INPUT_NAMES, (4, 1), strict=True):
        if list(inputs[name][1:]) != [channels, padded_size, padded_size]:
            return (
                f"input {name!r} has shape {inputs[name]} but the card says "
                f"[R, {channels}, {padded_size}, {padded_size}]"
            )
    return None
