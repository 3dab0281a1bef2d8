"""Start-up: the checks made before the model loads, and what the server logs as it comes up."""

from __future__ import annotations

import json
import logging
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from server.app import create_app
from server.preflight import (
    ModelFileError,
    PortUnavailableError,
    bind_listening_socket,
    check_model_card,
    check_model_file,
)
from server.runner import BackgroundServer
from server.settings import ServerSettings
from tests.inference import tiny_model


def test_a_served_model_passes_the_preflight(model_path: Path) -> None:
    check_model_file(model_path)
    assert check_model_card(model_path).onnx_file == model_path.name
    for shipped in sorted(Path("models").glob("*.onnx")):
        check_model_file(shipped)


def test_the_cheap_checks_import_neither_torch_nor_onnxruntime() -> None:
    # `adqn serve` answers a wrong path or port before the heavy libraries load.
    code = (
        "import sys; from pathlib import Path; import server.preflight as p, server.settings; "
        "p.check_model_file(Path(sys.argv[1])); p.bind_listening_socket('127.0.0.1', 0).close(); "
        "print(sorted(m for m in ('torch', 'onnxruntime', 'onnx', 'cv2') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(tiny_model())], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"


def _copy(model_path: Path, folder: Path, *, card: bool = True) -> Path:
    model = folder / "copy.onnx"
    shutil.copy(model_path, model)
    if card:
        shutil.copy(model_path.with_suffix(".json"), model.with_suffix(".json"))
    return model


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (b'{"name": "adqn", "preset": "cpu"}\n', "is not an ONNX model"),
        (b"not a model at all\n", "is not an ONNX model"),
        (b"", r"is not an ONNX model \(it holds no graph\)"),
    ],
)
def test_a_file_that_is_not_onnx_is_refused(tmp_path: Path, content: bytes, problem: str) -> None:
    path = tmp_path / "x.onnx"
    path.write_bytes(content)
    with pytest.raises(ModelFileError, match=problem) as err:
        check_model_file(path)
    assert "adqn export" in str(err.value)


def test_a_missing_model_or_a_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match=r"does not exist: give the path of an \.onnx file"):
        check_model_file(tmp_path / "missing.onnx")
    with pytest.raises(ModelFileError, match="is a folder, not a file"):
        check_model_file(tmp_path)


def test_a_model_without_its_card_or_with_a_wrong_card_is_refused(model_path: Path, tmp_path: Path) -> None:
    bare = _copy(model_path, tmp_path, card=False)
    with pytest.raises(ModelFileError, match=r"has no model card copy\.json beside it: export one with"):
        check_model_file(bare)
    bare.with_suffix(".json").write_text('{"name": "x"}')
    check_model_file(bare)  # a card is there; whether it is valid is check_model_card's question
    with pytest.raises(ModelFileError, match=r"the model card .*copy\.json is not valid"):
        check_model_card(bare)
    card = json.loads(model_path.with_suffix(".json").read_text())
    bare.with_suffix(".json").write_text(json.dumps({**card, "onnx_sha256": "0" * 64}))
    with pytest.raises(ModelFileError, match=r"does not match its card .*export it again"):
        check_model_card(bare)


def test_a_busy_port_is_refused_and_a_free_one_is_held() -> None:
    sock = bind_listening_socket("127.0.0.1", 0)
    try:
        sock.listen()
        port = sock.getsockname()[1]
        with pytest.raises(PortUnavailableError, match="address already in use; pick another port") as err:
            bind_listening_socket("127.0.0.1", port)
        assert err.value.setting == "port"
    finally:
        sock.close()
    with pytest.raises(PortUnavailableError, match="cannot listen there") as err:
        bind_listening_socket("203.0.113.7", 0)  # TEST-NET-3: never an address of this machine
    assert err.value.setting == "host"


def test_startup_logs_model_card_backend_workspace_address_then_ready(
    model_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    settings = ServerSettings(model=model_path, threads=1, warmup_runs=1)
    with caplog.at_level(logging.INFO, logger="server.app"), BackgroundServer(create_app(settings)) as server:
        base_url = server.base_url
    lines = [r.getMessage() for r in caplog.records if r.name == "server.app"]
    prefixes = ["model: ", "model card: ", "backend: ", "workspace: ", "address: ", "ready in "]
    assert [next(p for p in prefixes if line.startswith(p)) for line in lines[:6]] == prefixes, lines
    model_line, card_line, backend_line, workspace_line, address_line, ready_line = lines[:6]
    assert str(model_path) in model_line
    card = check_model_card(model_path)
    assert f"preset {card.preset}, method {card.method}, sha256 {card.onnx_sha256[:12]}" in card_line
    assert f"trained {card.actions} actions" in card_line
    assert "onnxruntime" in backend_line and "CPUExecutionProvider" in backend_line
    assert "intra-op threads 1" in backend_line
    spec = card.heightmap_spec
    assert f"x {spec.x_min:.3f}..{spec.x_max:.3f} m" in workspace_line
    assert address_line == f"address: {base_url}"
    assert ready_line.endswith("s (model loaded, 1 warm-up inference)")


def test_the_server_package_does_not_import_the_cli() -> None:
    # The CLI builds on the server, never the reverse: importing the app must not pull in adqn.cli.
    code = (
        "import sys, server.app, server.runner, server.preflight, server.docs; "
        "print(sorted(m for m in sys.modules if m.startswith('adqn.cli')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_bound_socket_refuses_a_second_listener() -> None:
    # What the CLI relies on: the socket it binds before loading the model keeps others off the port.
    held = bind_listening_socket("127.0.0.1", 0)
    held.listen()
    other = socket.socket()
    try:
        with pytest.raises(OSError):
            other.bind(held.getsockname())
    finally:
        other.close()
        held.close()


def test_a_truncated_model_is_refused(model_path: Path, tmp_path: Path) -> None:
    model = _copy(model_path, tmp_path)
    data = model.read_bytes()
    model.write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError, match=r"is not an ONNX model .*truncated"):
        check_model_file(model)
