"""Loading a model on a backend for serving: the parity gate at start, and ``auto``'s measured choice.

``auto`` considers every backend this machine can run (onnxruntime fp32 always; CUDA when onnxruntime
reports a GPU provider; OpenVINO when the ``fast`` extra is installed; the int8 variant when its file
lies beside the model), drops those whose variant fails its gate, times a few forward passes of each on
this CPU and keeps the fastest. The choice and its reason go to the log.
"""

from __future__ import annotations

import logging
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

from adqn.cpu import CpuInfo, read_cpu_info
from adqn.inference.backends import (
    BACKENDS,
    FAST_EXTRA,
    BackendUnavailableError,
    OpenVinoBackend,
    gpu_providers,
    openvino_installed,
    variant_path,
)
from adqn.inference.export import synthetic_states
from adqn.inference.parity import ParityError, best_actions, check_at_start, compare, enforce
from adqn.inference.predictor import Predictor

logger = logging.getLogger(__name__)

SERVE_BACKENDS = ("auto", *BACKENDS)
TIMED_RUNS = 2
# States a bf16 OpenVINO run is compared on against onnxruntime fp32 when the fp32 model has no live check.
BF16_CHECK_STATES = 2


@dataclass
class Selection:
    """The predictor chosen for serving and why.

    Attributes:
        predictor: loaded, gated and warmed up once.
        reason: one line for the startup log.
        timings: seconds per forward pass of each backend measured (auto only).
    """

    predictor: Predictor
    reason: str
    timings: dict[str, float] = field(default_factory=dict)


def load_gated(
    model: Path, backend: str, *, threads: int | None = None, cpu: CpuInfo | None = None
) -> tuple[Predictor, str]:
    """The model on ``backend``, refused unless it passes the parity gate here.

    A variant (int8, fp16) must carry a passed gate in its card and pass its live check on this
    machine's runtime; OpenVINO computing an fp32 model in bf16 is compared with onnxruntime fp32 on a few
    synthetic states.

    Returns:
        The predictor and the gate's verdict in words.

    Raises:
        ParityError: with the figures, if the variant fails.
        BackendUnavailableError: if the backend cannot run here.
        FileNotFoundError: if the int8 variant is missing.
    """
    predictor = Predictor(model, threads=threads, backend=backend, cpu=cpu)
    report = check_at_start(predictor, predictor.card, predictor.path)
    if report is not None:
        gate = predictor.card.parity
        assert gate is not None
        return predictor, (
            f"parity gate passed: {gate.top1_agreement:.1%} top-1 agreement, top-1 Q within "
            f"{gate.max_top1_q_diff:.4f} on {gate.observations} held-out observations (card); live check "
            f"{report.top1_agreement:.0%} on {report.observations}"
        )
    if isinstance(predictor.backend, OpenVinoBackend) and predictor.backend.precision == "bf16":
        states = synthetic_states(predictor.spec, BF16_CHECK_STATES)
        reference = Predictor(predictor.path, threads=threads, backend="ort")
        bf16 = compare(
            best_actions(predictor, states),
            best_actions(reference, states),
            origin="synthetic states",
            reference_name="onnxruntime fp32",
            candidate_name="OpenVINO bf16",
            min_agreement=1.0,
        )
        enforce(bf16, what=f"{predictor.path.name} on OpenVINO bf16")
        return predictor, f"bf16 live check passed on {bf16.observations} states"
    return predictor, "fp32 model, no gate needed"


def select_predictor(
    model: Path, backend: str, *, threads: int | None = None, runs: int = TIMED_RUNS
) -> Selection:
    """Load ``model`` for serving on ``backend``, or on the fastest gated backend for ``auto``.

    Raises:
        ValueError: for an unknown backend name.
        ParityError, BackendUnavailableError, FileNotFoundError: as :func:`load_gated`, for a named backend.
    """
    if backend not in SERVE_BACKENDS:
        raise ValueError(f"unknown backend {backend!r}: use one of {', '.join(SERVE_BACKENDS)}")
    if backend != "auto":
        predictor, verdict = load_gated(model, backend, threads=threads)
        return Selection(predictor, f"as configured; {verdict}")
    cpu = read_cpu_info()
    candidates = ["ort"]
    if gpu_providers():
        candidates.append("cuda")
    if openvino_installed():
        candidates.append("openvino")
    else:
        logger.info("auto: OpenVINO is not installed, so it is not considered (%s)", FAST_EXTRA)
    if variant_path(model, "int8").is_file():
        candidates.append("int8")
    loaded: dict[str, Predictor] = {}
    timings: dict[str, float] = {}
    for name in candidates:
        try:
            predictor, _ = load_gated(model, name, threads=threads, cpu=cpu)
        except (ParityError, BackendUnavailableError, FileNotFoundError, ValueError) as err:
            logger.warning("auto: skipping %s: %s", name, err)
            continue
        loaded[name] = predictor
        timings[name] = _seconds_per_pass(predictor, runs)
    best = min(timings, key=timings.__getitem__)
    measured = ", ".join(f"{name} {seconds:.3f} s" for name, seconds in timings.items())
    reason = (
        f"auto chose {best}: fastest of the gated backends on {cpu.model} "
        f"(median of {runs} passes each: {measured})"
    )
    return Selection(loaded[best], reason, timings)


def _seconds_per_pass(predictor: Predictor, runs: int) -> float:
    """Median seconds of ``runs`` full predictions on a synthetic scene, after one untimed warm-up."""
    state = synthetic_states(predictor.spec, 1, seed=7)[0]
    predictor.predict_heightmaps(state, top_k=1)
    times = []
    for _ in range(max(1, runs)):
        start = time.perf_counter()
        predictor.predict_heightmaps(state, top_k=1)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def check_backend(model: Path, backend: str) -> None:
    """The cheap part of :func:`load_gated`, run before the model loads: is the backend usable here?

    Checks the extra or GPU provider the backend needs and, for the int8 variant, that its file exists,
    matches its card and that the card records a passed parity gate. The live check runs at load.

    Raises:
        BackendUnavailableError: if the backend's extra or hardware is missing (names what to install).
        FileNotFoundError: if the int8 variant is missing.
        ParityError: if the variant's card records no gate or a failed one.
        ValueError: for an unknown backend.
    """
    from adqn.inference.model_card import load_model_card, sha256_of

    if backend not in SERVE_BACKENDS:
        raise ValueError(f"unknown backend {backend!r}: use one of {', '.join(SERVE_BACKENDS)}")
    if backend == "openvino" and not openvino_installed():
        raise BackendUnavailableError(f"the openvino backend needs OpenVINO: {FAST_EXTRA}")
    if backend == "cuda" and not gpu_providers():
        raise BackendUnavailableError(
            "the cuda backend needs onnxruntime-gpu and a CUDA GPU; this onnxruntime has no GPU provider"
        )
    if backend != "int8":
        return
    path = variant_path(model, "int8")
    if not path.is_file():
        raise FileNotFoundError(
            f"no int8 variant {path.name} beside {model}: make one with `adqn export "
            f"{model} --precision int8 --out {path}`"
        )
    card = load_model_card(path)
    if sha256_of(path) != card.onnx_sha256:
        raise ParityError(f"{path.name} does not match its card's sha256: export it again")
    if card.parity is None:
        raise ParityError(
            f"{path.name} has no parity gate in its card: export it with `adqn export --precision`"
        )
    enforce(card.parity, what=f"{path.name} ({card.precision})")
