"""Every inference backend runs the same exported graph: same ranked actions as onnxruntime fp32."""

from __future__ import annotations

import builtins
import logging
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from adqn.cpu import CpuInfo, read_cpu_info
from adqn.inference import backends
from adqn.inference.backends import BackendUnavailableError, available_backends, make_backend, variant_path
from adqn.inference.export import synthetic_states
from adqn.inference.predictor import Predictor
from adqn.inference.selection import check_backend, select_predictor
from tests.inference import TINY_SPEC, box_scene, tiny_model

# The fp32 runtimes must agree with onnxruntime to float rounding; int8 is judged by the parity gate.
FP32_BACKENDS = [name for name in available_backends() if name in ("ort", "openvino", "cuda")]
AVX2_ONLY = CpuInfo(model="AMD EPYC", flags=frozenset({"avx2", "fma"}))
AMX = CpuInfo(model="Intel Xeon", flags=frozenset({"avx2", "avx512f", "amx_bf16", "amx_int8"}))


def _keys(predictor: Predictor, top_k: int = 10) -> list[list[tuple[str, int, int, int]]]:
    keys = []
    for state in synthetic_states(TINY_SPEC, 6, seed=3):
        actions = predictor.predict_heightmaps(state, top_k=top_k).actions
        keys.append([(a.primitive.value, a.rotation, a.row, a.col) for a in actions])
    return keys


@pytest.mark.parametrize("backend", FP32_BACKENDS)
def test_each_backend_ranks_like_onnxruntime_fp32(backend: str) -> None:
    reference = Predictor(tiny_model(), threads=1)
    candidate = Predictor(tiny_model(), threads=1, backend=backend, cpu=AVX2_ONLY)
    assert candidate.backend_name == backend
    assert _keys(candidate) == _keys(reference)
    state = synthetic_states(TINY_SPEC, 1, seed=4)[0]
    ours, theirs = candidate.q_maps(state), reference.q_maps(state)
    assert np.abs(ours.grasp_q - theirs.grasp_q).max() < 1e-4
    assert np.abs(ours.shift_q - theirs.shift_q).max() < 1e-4
    # Frames go through the same pipeline whichever backend runs the graph.
    frames = box_scene(1)
    ours_actions = candidate.predict(frames, top_k=3).actions
    theirs_actions = reference.predict(frames, top_k=3).actions
    assert [(a.pixel, a.rotation, a.primitive) for a in ours_actions] == [
        (a.pixel, a.rotation, a.primitive) for a in theirs_actions
    ]
    assert np.allclose([a.score for a in ours_actions], [a.score for a in theirs_actions], atol=1e-4)


@pytest.mark.skipif("openvino" not in available_backends(), reason="OpenVINO (the fast extra) not installed")
def test_openvino_precision_follows_the_cpu_flags() -> None:
    assert backends.openvino_precision(AVX2_ONLY.flags) == "f32"
    assert backends.openvino_precision(AMX.flags) == "bf16"
    # The backend itself is built with this machine's own flags only: compiling with a bf16 hint on a CPU
    # without native bf16 is never done by the project, and on an AVX2-only EPYC (OpenVINO 2026.5) it left
    # the process crashing on a later SIGINT.
    backend = make_backend("openvino", tiny_model(), threads=1)
    assert isinstance(backend, backends.OpenVinoBackend)
    assert backend.precision == backends.openvino_precision(read_cpu_info().flags)
    reason = "native bf16" if backend.precision == "bf16" else "no native bf16"
    assert reason in backend.describe()


def _without_openvino(monkeypatch: pytest.MonkeyPatch) -> None:
    real_import = builtins.__import__

    def refuse(name: str, *args: Any, **kwargs: Any) -> Any:
        if name == "openvino" or name.startswith("openvino."):
            raise ImportError("No module named 'openvino'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", refuse)
    monkeypatch.setattr(backends.importlib, "import_module", lambda name: refuse(name))


def test_openvino_missing_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    _without_openvino(monkeypatch)
    assert "openvino" not in available_backends()
    with pytest.raises(BackendUnavailableError, match=r"adqn\[fast\]"):
        Predictor(tiny_model(), backend="openvino")
    with pytest.raises(BackendUnavailableError, match=r"adqn\[fast\]"):
        check_backend(tiny_model(), "openvino")


def test_auto_without_openvino_falls_back_with_one_line(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    _without_openvino(monkeypatch)
    with caplog.at_level(logging.INFO, logger="adqn.inference"):
        selection = select_predictor(tiny_model(), "auto", threads=1, runs=1)
    lines = [r.getMessage() for r in caplog.records if r.name.startswith("adqn.inference")]
    assert len(lines) == 1 and "OpenVINO is not installed" in lines[0] and "adqn[fast]" in lines[0]
    assert selection.predictor.backend_name == "ort"  # the tiny model has no int8 variant beside it
    assert set(selection.timings) == {"ort"} and "auto chose ort" in selection.reason


@pytest.mark.skipif("openvino" not in available_backends(), reason="OpenVINO (the fast extra) not installed")
def test_auto_times_every_available_backend_and_keeps_the_fastest() -> None:
    selection = select_predictor(tiny_model(), "auto", threads=1, runs=1)
    assert {"ort", "openvino"} <= set(selection.timings)
    fastest = min(selection.timings, key=selection.timings.__getitem__)
    assert selection.predictor.backend_name == fastest
    assert f"auto chose {fastest}" in selection.reason


def test_cuda_without_a_gpu_provider_says_what_is_missing(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(backends.ort, "get_available_providers", lambda: ["CPUExecutionProvider"])
    with pytest.raises(BackendUnavailableError, match="onnxruntime-gpu"):
        make_backend("cuda", tiny_model())
    with pytest.raises(BackendUnavailableError, match="onnxruntime-gpu"):
        check_backend(tiny_model(), "cuda")


def test_unknown_backend_and_missing_int8_variant(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown backend 'tpu'"):
        make_backend("tpu", tiny_model())
    with pytest.raises(ValueError, match="unknown backend 'tpu'"):
        select_predictor(tiny_model(), "tpu")
    assert variant_path(Path("models/adqn.onnx"), "int8") == Path("models/adqn-int8.onnx")
    assert variant_path(Path("models/adqn.onnx"), "openvino") == Path("models/adqn.onnx")
    with pytest.raises(FileNotFoundError, match="--precision int8"):
        Predictor(tiny_model(), backend="int8")
    with pytest.raises(FileNotFoundError, match="--precision int8"):
        check_backend(tiny_model(), "int8")
