"""Routes take what they need through the deps aliases: dependency_overrides swaps it, no lifespan needed."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import anyio
import httpx
from fastapi import FastAPI

from adqn.inference.predictor import Predictor
from hardware.types import RGBDFrame
from server.app import create_app
from server.cameras import CameraCalibrations
from server.deps import get_cameras, get_inference_limiter, get_predictor, get_settings, get_workspace
from server.settings import ServerSettings
from server.workspace import ServedWorkspace
from tests.server.conftest import API_KEY, grasp_request


def _call(app: FastAPI, method: str, path: str, **kwargs: Any) -> httpx.Response:
    # httpx's ASGI transport does not run the lifespan: only the overrides provide a model.
    async def call() -> httpx.Response:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            return await client.request(method, path, **kwargs)

    return asyncio.run(call())


def test_an_overridden_predictor_is_served_without_the_lifespan(
    model_path: Path, predictor: Predictor, scene: list[RGBDFrame]
) -> None:
    app = create_app(ServerSettings(model=model_path))
    app.dependency_overrides[get_predictor] = lambda: predictor
    app.dependency_overrides[get_cameras] = lambda: CameraCalibrations()
    app.dependency_overrides[get_workspace] = lambda: ServedWorkspace(spec=predictor.spec)
    model = _call(app, "GET", "/v1/model")
    assert model.status_code == 200 and model.json()["onnx_sha256"] == predictor.card.onnx_sha256
    # The grasp route also needs the worker limiter, which comes from the lifespan too.
    files, data = grasp_request(scene, top_k=3)
    assert _call(app, "POST", "/v1/grasps", files=files, data=data).status_code == 503
    app.dependency_overrides[get_inference_limiter] = lambda: anyio.CapacityLimiter(1)
    response = _call(app, "POST", "/v1/grasps", files=files, data=data)
    assert response.status_code == 200, response.text
    expected = predictor.predict(scene, top_k=3)
    assert [a["score"] for a in response.json()["actions"]] == [float(a.score) for a in expected.actions]


def test_overridden_settings_decide_the_api_key(model_path: Path, predictor: Predictor) -> None:
    app = create_app(ServerSettings(model=model_path))
    app.dependency_overrides[get_predictor] = lambda: predictor
    app.dependency_overrides[get_cameras] = lambda: CameraCalibrations()
    app.dependency_overrides[get_workspace] = lambda: ServedWorkspace(spec=predictor.spec)
    app.dependency_overrides[get_settings] = lambda: ServerSettings(model=model_path, api_key=API_KEY)
    refused = _call(app, "GET", "/v1/model")
    assert refused.status_code == 401 and "missing API key" in refused.json()["detail"]
    assert _call(app, "GET", "/v1/model", headers={"X-API-Key": API_KEY}).status_code == 200
