"""The model loads in the lifespan: not ready before it, and a broken model stops the server starting."""

from __future__ import annotations

import asyncio
import json
import shutil
from pathlib import Path

import httpx
import pytest

from server.app import create_app
from server.runner import BackgroundServer
from server.settings import ServerSettings


def test_not_ready_until_the_lifespan_has_run(model_path: Path) -> None:
    # httpx's ASGI transport does not run the lifespan: this is the app before its model is loaded.
    app = create_app(ServerSettings(model=model_path))

    async def probe() -> list[httpx.Response]:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            return [await client.get(path) for path in ("/healthz", "/readyz", "/v1/model")]

    healthz, readyz, model = asyncio.run(probe())
    assert healthz.status_code == 200
    assert readyz.status_code == 503 and readyz.json() == {"status": "loading"}
    assert model.status_code == 503 and "retry when /readyz answers 200" in model.json()["detail"]
    assert model.headers["Retry-After"] == "1"


def test_a_model_that_fails_its_card_check_stops_startup(model_path: Path, tmp_path: Path) -> None:
    broken = tmp_path / "broken.onnx"
    shutil.copy(model_path, broken)
    card = json.loads(model_path.with_suffix(".json").read_text())
    broken.with_suffix(".json").write_text(json.dumps({**card, "onnx_sha256": "f" * 64}))
    server = BackgroundServer(create_app(ServerSettings(model=broken)), startup_timeout=30.0)
    with pytest.raises(RuntimeError, match="did not start"):
        server.start()
