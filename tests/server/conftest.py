"""Real uvicorn servers on free loopback ports, serving the tiny exported model."""

from __future__ import annotations

import io
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from adqn.client import encode_frames
from adqn.inference.predictor import Predictor
from hardware.transforms import make_transform
from hardware.types import RGBDFrame
from server.app import create_app
from server.runner import BackgroundServer
from server.settings import ServerSettings
from tests.inference import box_scene, tiny_model

API_KEY = "test-key-0123456789abcdef"
MAX_REQUEST_BYTES = 1 << 20
# A flange camera 5 cm ahead of and 3 cm below the flange, turned 90 degrees about the flange z axis.
T_FLANGE_CAM = make_transform([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [0.05, 0.0, 0.03])


@pytest.fixture(scope="session")
def model_path() -> Path:
    return tiny_model()


@pytest.fixture(scope="session")
def predictor(model_path: Path) -> Predictor:
    return Predictor(model_path, threads=1)


@pytest.fixture(scope="session")
def scene() -> list[RGBDFrame]:
    return box_scene(0)


@pytest.fixture(scope="session")
def calibration_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("calibration") / "hand_eye.json"
    path.write_text(json.dumps({"T": T_FLANGE_CAM.tolist(), "method": "park"}))
    return path


def serve(**overrides: Any) -> BackgroundServer:
    """Start a server on a free loopback port with test-sized limits."""
    values: dict[str, Any] = {
        "model": tiny_model(),
        "threads": 1,
        "workers": 2,
        "max_in_flight": 4,
        "retry_after_s": 0,
        "max_request_bytes": MAX_REQUEST_BYTES,
        "api_key": None,
        "calibration": None,
    }
    values.update(overrides)
    return BackgroundServer(create_app(ServerSettings(**values))).start()


@pytest.fixture(scope="session")
def server(calibration_file: Path) -> Iterator[BackgroundServer]:
    """The main server: no API key, with a hand-eye calibration."""
    running = serve(calibration=calibration_file)
    yield running
    running.stop()


@pytest.fixture(scope="session")
def camera_server() -> Iterator[BackgroundServer]:
    """Full 640 x 480 D435 frames with float depth need more than the other tests' 1 MiB limit."""
    running = serve(max_request_bytes=16 << 20)
    yield running
    running.stop()


@pytest.fixture(scope="session")
def keyed_server() -> Iterator[BackgroundServer]:
    """A server that requires API_KEY and has no hand-eye calibration."""
    running = serve(api_key=API_KEY)
    yield running
    running.stop()


@pytest.fixture
def http(server: BackgroundServer) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=server.base_url, timeout=30.0) as client:
        yield client


def grasp_request(
    frames: list[RGBDFrame], **meta: Any
) -> tuple[list[tuple[str, tuple[str, bytes, str]]], dict[str, str]]:
    """Multipart files and form data of a grasp request, with ``meta`` fields added or replaced."""
    files, body = encode_frames(frames)
    body.update(meta)
    return files, {"meta": json.dumps(body)}


def single_view_meta(frame: RGBDFrame, **extra: Any) -> dict[str, Any]:
    """The single-view (top-level) form of meta for one frame."""
    k = frame.intrinsics
    meta: dict[str, Any] = {
        "intrinsics": {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy},
        "T_base_cam": frame.T_base_cam.tolist(),
    }
    meta.update(extra)
    return meta


def depth_png(depth: np.ndarray, scale: float = 0.001) -> bytes:
    """16-bit PNG of a depth image in units of ``scale`` metres."""
    import cv2

    ok, png = cv2.imencode(".png", np.round(depth / scale).astype(np.uint16))
    assert ok
    return png.tobytes()


def npy_bytes(array: np.ndarray) -> bytes:
    """``array`` as a .npy file."""
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def png_bytes(image: np.ndarray) -> bytes:
    """``image`` as a PNG file (OpenCV's channel order: BGR)."""
    import cv2

    ok, data = cv2.imencode(".png", image)
    assert ok
    return data.tobytes()


def view_parts(
    frame: RGBDFrame,
    *,
    color: bytes | None = None,
    depth: bytes | None = None,
    color_type: str = "image/png",
    depth_type: str = "application/x-npy",
) -> list[Any]:
    """The color and depth parts of one view: ``frame``'s own images (PNG, .npy) unless given."""
    return [
        ("color", ("c.png", color if color is not None else png_bytes(frame.color[..., ::-1]), color_type)),
        ("depth", ("d.npy", depth if depth is not None else npy_bytes(frame.depth), depth_type)),
    ]


def post_grasps(http: httpx.Client, files: list[Any], meta: dict[str, Any] | str) -> httpx.Response:
    """POST /v1/grasps with ``files`` and ``meta`` (a dict, or JSON text as sent)."""
    return http.post(
        "/v1/grasps", files=files, data={"meta": meta if isinstance(meta, str) else json.dumps(meta)}
    )
