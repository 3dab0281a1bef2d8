"""API keys, safe bind defaults and settings that refuse unsafe or broken configurations."""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import numpy as np
import pytest
from pydantic import ValidationError

from adqn.client import GraspClient, GraspRequestError
from hardware.types import RGBDFrame
from server.runner import BackgroundServer
from server.settings import ServerSettings, is_loopback
from tests.server.conftest import API_KEY, grasp_request


@pytest.mark.parametrize(
    ("headers", "message"),
    [
        ({}, "missing API key"),
        ({"X-API-Key": "wrong-key-0123456789"}, "wrong API key"),
        ({"X-API-Key": ""}, "missing API key"),
    ],
)
def test_keyed_server_rejects_missing_or_wrong_key(
    keyed_server: BackgroundServer, scene: list[RGBDFrame], headers: dict[str, str], message: str
) -> None:
    files, data = grasp_request(scene)
    with httpx.Client(base_url=keyed_server.base_url, headers=headers) as http:
        for response in (
            http.post("/v1/grasps", files=files, data=data),
            http.post("/v1/grasps/visualize", files=files, data=data),
            http.get("/v1/model"),
            http.get("/metrics"),
        ):
            assert response.status_code == 401, response.text
            assert message in response.json()["detail"]
        # Probes stay open so orchestrators need no secret.
        assert http.get("/healthz").status_code == 200
        assert http.get("/readyz").status_code == 200


def test_keyed_server_accepts_the_right_key(keyed_server: BackgroundServer, scene: list[RGBDFrame]) -> None:
    with GraspClient(keyed_server.base_url, api_key=API_KEY) as client:
        assert len(client.grasps(scene, top_k=3).actions) == 3
        assert client.model_card()["name"] == "tiny"
    with GraspClient(keyed_server.base_url) as client, pytest.raises(GraspRequestError, match="401"):
        client.grasps(scene)


def test_public_bind_without_api_key_is_refused(model_path: Path) -> None:
    with pytest.raises(ValidationError, match=r"refusing to serve on '0\.0\.0\.0' without an API key"):
        ServerSettings(model=model_path, host="0.0.0.0", api_key=None)
    with pytest.raises(ValidationError, match="without an API key"):
        ServerSettings(model=model_path, host="192.168.1.20", api_key="")
    with pytest.raises(ValidationError, match="at least 16 characters"):
        ServerSettings(model=model_path, host="0.0.0.0", api_key="short")
    assert ServerSettings(model=model_path, host="0.0.0.0", api_key=API_KEY).api_key_value == API_KEY


def test_defaults_bind_to_loopback_and_read_the_environment(
    model_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("ADQN_MODEL", str(model_path))
    monkeypatch.setenv("ADQN_MAX_IN_FLIGHT", "3")
    monkeypatch.delenv("ADQN_HOST", raising=False)
    monkeypatch.delenv("ADQN_API_KEY", raising=False)
    settings = ServerSettings()  # type: ignore[call-arg]
    assert settings.host == "127.0.0.1" and settings.port == 8000
    assert settings.model == model_path and settings.max_in_flight == 3
    monkeypatch.setenv("ADQN_HOST", "0.0.0.0")
    with pytest.raises(ValidationError, match="ADQN_API_KEY"):
        ServerSettings()  # type: ignore[call-arg]


@pytest.mark.parametrize(
    ("host", "loopback"),
    [
        ("127.0.0.1", True),
        ("127.0.0.2", True),
        ("::1", True),
        ("localhost", True),
        ("0.0.0.0", False),
        ("::", False),
        ("10.0.0.5", False),
        ("robot-cell.local", False),
    ],
)
def test_is_loopback(host: str, loopback: bool) -> None:
    assert is_loopback(host) is loopback


def test_broken_configurations_fail_at_construction(model_path: Path, tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="does not exist: give the path of an"):
        ServerSettings(model=tmp_path / "missing.onnx")
    for port in (0, 99999):
        with pytest.raises(ValidationError, match="not a TCP port: pick one in the range 1-65535"):
            ServerSettings(model=model_path, port=port)
    with pytest.raises(ValidationError, match=r"calibration file .* does not exist"):
        ServerSettings(model=model_path, calibration=tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"T": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}))
    with pytest.raises(ValidationError, match="transform is not rigid"):
        ServerSettings(model=model_path, calibration=bad)
    bad.write_text(json.dumps({"method": "park"}))
    with pytest.raises(ValidationError, match="no 4x4 transform"):
        ServerSettings(model=model_path, calibration=bad)
    bad.write_text(json.dumps({"mode": "sideways", "transform": {"matrix": np.eye(4).tolist()}}))
    with pytest.raises(ValidationError, match="mode 'sideways': eye_in_hand or eye_to_hand"):
        ServerSettings(model=model_path, calibration=bad)
    bad.write_text(json.dumps({"mode": "eye_to_hand", "transform": {"matrix": np.eye(4).tolist()}}))
    with pytest.raises(ValidationError, match="camera 'a' is calibrated twice"):
        ServerSettings(model=model_path, calibration=[f"a={bad}", f"a={bad}"])
    with pytest.raises(ValidationError, match="must not exceed max_in_flight"):
        ServerSettings(model=model_path, workers=4, max_in_flight=2)
