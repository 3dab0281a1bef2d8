"""`adqn serve` refuses bad settings in one line, exit code 2, before it loads the model or binds."""

from __future__ import annotations

import json
import logging
import shutil
import socket
from pathlib import Path

import pytest

from adqn.cli.main import main
from tests.inference import tiny_model


def serve(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(["serve", *argv])
    err = capsys.readouterr().err.strip()
    return code, err


def test_a_port_out_of_range_names_the_flag_and_the_range(capsys: pytest.CaptureFixture[str]) -> None:
    code, err = serve(["--model", str(tiny_model()), "--port", "99999"], capsys)
    assert code == 2
    assert err.count("\n") == 0 and "--port" in err and "1-65535" in err and "99999" in err


def test_a_port_from_the_environment_is_named_as_such(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("ADQN_PORT", "0")
    code, err = serve(["--model", str(tiny_model())], capsys)
    assert code == 2 and "ADQN_PORT" in err and "1-65535" in err


def test_a_busy_port_is_refused_before_the_model_loads(
    capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    with socket.socket() as other:
        other.bind(("127.0.0.1", 0))
        other.listen()
        port = other.getsockname()[1]
        with caplog.at_level(logging.INFO, logger="server.app"):
            code, err = serve(["--model", str(tiny_model()), "--port", str(port), "--threads", "1"], capsys)
    assert code == 2
    assert f"--port {port}: address already in use; pick another port or stop the other server" in err
    # The lifespan (which loads the model and logs "model: ...") never ran.
    assert not [r for r in caplog.records if r.name == "server.app"]


@pytest.mark.parametrize(
    ("name", "content", "problem"),
    [
        ("missing.onnx", None, "does not exist"),
        ("card.onnx", b'{"name": "adqn"}', "is not an ONNX model"),
        ("notes.onnx", b"this is text\n", "is not an ONNX model"),
    ],
)
def test_a_model_that_cannot_be_served_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, content: bytes | None, problem: str
) -> None:
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    code, err = serve(["--model", str(path)], capsys)
    assert code == 2 and err.count("\n") == 0
    assert "--model" in err and problem in err and "adqn export" in err


def test_a_model_without_its_card_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "bare.onnx"
    shutil.copy(tiny_model(), model)
    code, err = serve(["--model", str(model)], capsys)
    assert code == 2
    assert "--model" in err and "no model card bare.json" in err
    assert "`adqn export RUN --out MODEL.onnx`, which writes the card" in err


def test_a_model_changed_after_export_is_refused_before_serving(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = tmp_path / "changed.onnx"
    shutil.copy(tiny_model(), model)
    card = json.loads(tiny_model().with_suffix(".json").read_text())
    model.with_suffix(".json").write_text(json.dumps({**card, "onnx_sha256": "0" * 64}))
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    code, err = serve(["--model", str(model), "--port", str(port)], capsys)
    # The card is checked (after the cheap checks and the port) before anything is served.
    assert code == 2 and "--model" in err and "export it again" in err
    # ... and the port was let go again.
    with socket.socket() as again:
        again.bind(("127.0.0.1", port))
