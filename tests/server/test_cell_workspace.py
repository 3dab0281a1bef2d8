"""The workspace belongs to the cell: `adqn serve --cell` serves the model over the cell's own workspace
(bounds, table height, yaw over the bin), refuses one of another size than the model was trained on,
and `/v1/model` shows it with the calibrated cameras.

The cell here is the simulated cell moved 3 cm along x and 1 cm along y, and turned 30 degrees: the
camera poses move with it, so the served heightmap is the one the card's own workspace gives for the
unmoved cell, and the actions are the unmoved cell's, moved and turned.
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import math
import socket
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
import yaml

from adqn.agents import RemoteAgent
from adqn.client import GraspClient, encode_frames
from adqn.inference.predictor import Predictor
from adqn.viz import GRASP_COLOR, SHIFT_COLOR
from hardware.transforms import Matrix4, make_transform
from hardware.types import RGBDFrame
from server.app import create_app
from server.runner import BackgroundServer
from server.settings import ServerSettings
from server.workspace import WorkspaceMismatchError
from tests.inference import TINY_SPEC
from tests.server.cell_frames import render_scenes
from tests.server.conftest import serve

BOXES = [(0.56, -0.02, (0.03, 0.05, 0.04)), (0.61, 0.03, (0.04, 0.03, 0.06))]
SHIFT = (0.03, 0.01)
YAW = math.radians(30.0)


def cell_motion() -> Matrix4:
    """From the simulated cell's base frame to the moved cell's: the shift, then the turn about the moved
    workspace's centre."""
    centre = np.array([(TINY_SPEC.x_min + TINY_SPEC.x_max) / 2 + SHIFT[0], SHIFT[1], 0.0])
    c, s = math.cos(YAW), math.sin(YAW)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return make_transform(R, centre - R @ centre) @ make_transform(translation=[*SHIFT, 0.0])


def write_cell(path: Path, *, x_max: float | None = None, z_min: float = 0.0, yaw: float = YAW) -> Path:
    """A cell YAML with the tiny model's workspace moved by SHIFT and turned by ``yaw``."""
    workspace = {
        "x_min": TINY_SPEC.x_min + SHIFT[0],
        "x_max": (TINY_SPEC.x_max if x_max is None else x_max) + SHIFT[0],
        "y_min": TINY_SPEC.y_min + SHIFT[1],
        "y_max": TINY_SPEC.y_max + SHIFT[1],
        "z_min": z_min,
        "z_max": 0.3,
        "yaw": yaw,
    }
    path.write_text(yaml.safe_dump({"workspace": workspace, "table_height": 0.0}))
    return path


@pytest.fixture(scope="module")
def frames() -> list[RGBDFrame]:
    """The overhead and oblique views of the simulated cell (its own base frame)."""
    return render_scenes([BOXES])[0]


@pytest.fixture(scope="module")
def moved(frames: list[RGBDFrame]) -> list[RGBDFrame]:
    """The same views, posed in the moved cell's base frame."""
    return [dataclasses.replace(f, T_base_cam=cell_motion() @ f.T_base_cam) for f in frames]


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory, moved: list[RGBDFrame]) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("cell")
    overhead = folder / "overhead.json"
    overhead.write_text(json.dumps({"mode": "eye_to_hand", "T": moved[0].T_base_cam.tolist()}))
    return {"cell": write_cell(folder / "cell.yaml"), "overhead": overhead}


@pytest.fixture(scope="module")
def cell_server(files: dict[str, Path]) -> Iterator[BackgroundServer]:
    running = serve(cell=files["cell"], calibration=[str(files["overhead"])], max_request_bytes=16 << 20)
    yield running
    running.stop()


def _request(moved: list[RGBDFrame], **extra: object) -> tuple[list, dict[str, str]]:
    """The two views, the overhead one by its camera name only."""
    parts, meta = encode_frames(moved)
    del meta["views"][0]["T_base_cam"]
    meta["views"][0]["camera"] = "overhead"
    meta.update(extra)
    return parts, {"meta": json.dumps(meta)}


def test_v1_model_lists_the_cells_workspace_and_its_calibrated_camera(
    cell_server: BackgroundServer, files: dict[str, Path]
) -> None:
    with httpx.Client(base_url=cell_server.base_url, timeout=30.0) as http:
        body = http.get("/v1/model").json()
    workspace = body["workspace"]
    assert workspace["x_min"] == pytest.approx(TINY_SPEC.x_min + SHIFT[0])
    assert workspace["y_max"] == pytest.approx(TINY_SPEC.y_max + SHIFT[1])
    assert (workspace["rows"], workspace["cols"], workspace["resolution"]) == (32, 32, 0.004)
    assert workspace["table_height"] == 0.0 and workspace["cell"] == str(files["cell"])
    assert workspace["placement"] == pytest.approx({"x": 0.614, "y": 0.01, "yaw": YAW})
    assert body["cameras"] == [{"name": "overhead", "kind": "eye-to-hand", "file": str(files["overhead"])}]
    # The card itself still says what the model was trained on.
    assert body["heightmap_spec"]["x_min"] == TINY_SPEC.x_min


def test_a_remote_agent_builds_its_heightmaps_on_the_served_workspace(
    cell_server: BackgroundServer, tmp_path: Path
) -> None:
    with pytest.raises(ValueError, match=r"turned by 30.0 deg about base z .* workspace.yaw: 0"):
        RemoteAgent.connect(cell_server.base_url)
    running = serve(cell=write_cell(tmp_path / "moved.yaml", yaw=0.0))
    try:
        agent = RemoteAgent.connect(running.base_url)
        try:
            spec = agent.spec
        finally:
            agent.close()
    finally:
        running.stop()
    assert spec is not None  # the moved cell's bounds, not the card's
    assert (spec.x_min, spec.y_max) == pytest.approx((TINY_SPEC.x_min + SHIFT[0], TINY_SPEC.y_max + SHIFT[1]))
    assert (spec.resolution, spec.max_height) == (TINY_SPEC.resolution, TINY_SPEC.max_height)


def test_the_moved_cell_gets_the_unmoved_cells_actions_moved_and_turned(
    cell_server: BackgroundServer, frames: list[RGBDFrame], moved: list[RGBDFrame], predictor: Predictor
) -> None:
    expected = predictor.predict(frames, top_k=5).actions
    parts, data = _request(moved, top_k=5)
    with httpx.Client(base_url=cell_server.base_url, timeout=60.0) as http:
        response = http.post("/v1/grasps", files=parts, data=data)
    assert response.status_code == 200, response.text
    got = response.json()["actions"]
    assert [(a["rotation"], tuple(a["pixel"])) for a in got] == [(a.rotation, a.pixel) for a in expected]
    T = cell_motion()
    for served, unmoved in zip(got, expected, strict=True):
        assert served["score"] == pytest.approx(unmoved.score, abs=1e-5)
        assert served["pose"]["position"] == pytest.approx(T[:3, :3] @ unmoved.position + T[:3, 3], abs=1e-9)
        assert math.remainder(served["yaw"] - unmoved.yaw - YAW, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_visualize_on_the_camera_draws_the_top_action_where_it_lies(
    cell_server: BackgroundServer, moved: list[RGBDFrame]
) -> None:
    import cv2

    parts, data = _request(moved, top_k=1)
    with httpx.Client(base_url=cell_server.base_url, timeout=60.0) as http:
        answer = http.post("/v1/grasps", files=parts, data=data).json()
        picture = http.post(
            "/v1/grasps/visualize", params={"on": "camera", "view": 1}, files=parts, data=data
        )
        beyond = http.post("/v1/grasps/visualize", params={"on": "camera", "view": 2}, files=parts, data=data)
    with GraspClient(cell_server.base_url) as client:  # the client asks for the same picture
        assert client.visualize(moved, top_k=1, on="camera", view=1) == picture.content
    assert picture.status_code == 200 and picture.headers["content-type"] == "image/png"
    image = cv2.cvtColor(
        cv2.imdecode(np.frombuffer(picture.content, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB
    )
    plain = moved[1].color
    assert image.shape == plain.shape
    top = answer["actions"][0]["image_pixels"][1]
    assert top["in_image"]
    u, v = round(top["u"]), round(top["v"])
    assert not np.array_equal(image[v, u], plain[v, u])
    drawn = GRASP_COLOR if answer["actions"][0]["primitive"] == "grasp" else SHIFT_COLOR
    assert tuple(image[v, u]) == drawn
    # Away from the drawing (a corner below the verdict line) the picture is the camera's image.
    assert np.array_equal(image[-5:, :5], plain[-5:, :5])
    assert beyond.status_code == 422 and "view 2" in beyond.json()["detail"]


def test_a_cell_of_another_size_than_the_model_is_refused_at_start(tmp_path: Path, model_path: Path) -> None:
    wrong = write_cell(tmp_path / "wide.yaml", x_max=TINY_SPEC.x_max + 0.032)
    app = create_app(ServerSettings(model=model_path, threads=1, cell=wrong))

    async def start() -> None:
        async with app.router.lifespan_context(app):
            pass

    sizes = r"is 32 x 40 cells of 4 mm, but the model was trained on 32 x 32 cells of 4 mm"
    with pytest.raises(WorkspaceMismatchError, match=sizes) as refused:
        asyncio.run(start())
    assert "x_max = x_min + 0.128" in str(refused.value)
    with pytest.raises(RuntimeError):
        BackgroundServer(create_app(ServerSettings(model=model_path, threads=1, cell=wrong))).start()


def test_adqn_serve_refuses_the_cell_before_loading_the_model(
    tmp_path: Path, model_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from adqn.cli.main import main

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    argv = ["serve", "--model", str(model_path), "--port", str(port)]
    wrong = write_cell(tmp_path / "wide.yaml", x_max=TINY_SPEC.x_max + 0.032)
    assert main([*argv, "--cell", str(wrong)]) == 2
    err = capsys.readouterr().err
    assert "--cell" in err and "32 x 40 cells" in err and "trained on 32 x 32 cells" in err
    floating = write_cell(tmp_path / "floating.yaml", z_min=0.02)
    assert main([*argv, "--cell", str(floating)]) == 2
    assert "workspace.z_min (0.02 m) is not table_height (0 m)" in capsys.readouterr().err


def test_a_turned_workspace_contains_its_turned_footprint_only() -> None:
    from hardware.config import Workspace

    turned = Workspace(x_min=0.4, x_max=0.6, y_min=-0.1, y_max=0.1, yaw=math.radians(45.0))
    reach = 0.1 * math.sqrt(2.0) - 1e-6  # a corner of the turned square, on a base axis from the centre
    assert turned.contains(np.array([0.5 + reach, 0.0])) and turned.contains(np.array([0.5, -reach]))
    assert not turned.contains(np.array([0.59, 0.09]))  # a corner of the unturned box
    assert Workspace(x_min=0.4, x_max=0.6, y_min=-0.1, y_max=0.1).contains(np.array([0.59, 0.09]))
