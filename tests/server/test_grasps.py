"""POST /v1/grasps over a real socket returns exactly what the in-process predictor returns."""

from __future__ import annotations

import json

import cv2
import httpx
import numpy as np

from adqn.client import GraspClient
from adqn.inference.predictor import Predictor
from hardware.transforms import invert
from hardware.types import RGBDFrame
from server.runner import BackgroundServer
from tests.inference import box_scene
from tests.server.conftest import T_FLANGE_CAM, depth_png, grasp_request, single_view_meta


def test_served_actions_equal_in_process_actions(
    server: BackgroundServer, predictor: Predictor, scene: list[RGBDFrame]
) -> None:
    expected = predictor.predict(scene, top_k=8)
    with GraspClient(server.base_url) as client:
        response = client.grasps(scene, top_k=8)
    assert len(expected.actions) == 8
    assert [a.to_dict() for a in response.actions] == [a.to_dict() for a in expected.actions]
    assert response.model_sha256 == predictor.card.onnx_sha256
    assert response.model_id == predictor.model_id
    assert response.heightmap_spec == predictor.spec
    assert set(response.timings) == {"decode", "heightmap", "inference", "ranking", "checks", "total"}
    assert all(v >= 0 for v in response.timings.values())


def test_two_views_and_options(server: BackgroundServer, predictor: Predictor) -> None:
    frames = box_scene(3, views=2)
    expected = predictor.predict(frames, top_k=4, primitives=("grasp",), min_score=-1e9)
    with GraspClient(server.base_url) as client:
        response = client.grasps(frames, top_k=4, primitives=("grasp",), min_score=-1e9)
    assert [a.to_dict() for a in response.actions] == [a.to_dict() for a in expected.actions]
    assert {a.primitive.value for a in response.actions} == {"grasp"}


def test_response_fields(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    files, data = grasp_request(scene, top_k=20)
    body = http.post("/v1/grasps", files=files, data=data).json()
    actions = body["actions"]
    assert [a["rank"] for a in actions] == list(range(len(actions)))
    assert [a["score"] for a in actions] == sorted((a["score"] for a in actions), reverse=True)
    for action in actions:
        assert np.isclose(np.linalg.norm(action["pose"]["quat_xyzw"]), 1.0)
        if action["primitive"] == "grasp":
            assert action["width"] > 0 and action["push"] is None
            assert np.isclose(action["approach_height"], action["pose"]["position"][2])
            assert action["end_position"] == action["pose"]["position"]
        else:
            assert action["width"] is None and action["approach_height"] is None
            end = np.add(action["pose"]["position"], action["push"])
            assert np.allclose(action["end_position"], end)
            assert np.isclose(np.linalg.norm(action["push"]), 0.10)
    assert body["heightmap_spec"]["rows"] == 32 and body["heightmap_spec"]["cols"] == 32


def test_depth_png_and_single_view_meta(
    http: httpx.Client, predictor: Predictor, scene: list[RGBDFrame]
) -> None:
    frame = scene[0]
    # The server scales a 16-bit PNG by depth_scale; the in-process reference sees the same quantised depth.
    quantised = (np.round(frame.depth / 0.001).astype(np.uint16).astype(np.float32)) * np.float32(0.001)
    reference = RGBDFrame(frame.color, quantised, frame.intrinsics, frame.T_base_cam)
    _, color_png = cv2.imencode(".png", cv2.cvtColor(frame.color, cv2.COLOR_RGB2BGR))
    files = [
        ("color", ("c.png", color_png.tobytes(), "image/png")),
        ("depth", ("d.png", depth_png(frame.depth), "image/png")),
    ]
    meta = single_view_meta(frame, depth_scale=0.001, top_k=5)
    response = http.post("/v1/grasps", files=files, data={"meta": json.dumps(meta)})
    assert response.status_code == 200, response.text
    expected = predictor.predict([reference], top_k=5)
    got = [(a["primitive"], a["rotation"], tuple(a["pixel"]), a["score"]) for a in response.json()["actions"]]
    want = [(a.primitive.value, a.rotation, a.pixel, float(a.score)) for a in expected.actions]
    assert got == want


def test_flange_pose_uses_the_hand_eye_calibration(
    http: httpx.Client, predictor: Predictor, scene: list[RGBDFrame]
) -> None:
    frame = scene[0]
    T_base_flange = frame.T_base_cam @ invert(T_FLANGE_CAM)
    files, data = grasp_request(
        scene, views=[{**_view(frame), "T_base_cam": None, "T_base_flange": T_base_flange.tolist()}], top_k=5
    )
    response = http.post("/v1/grasps", files=files, data=data)
    assert response.status_code == 200, response.text
    expected = predictor.predict(scene, top_k=5)
    got = [(a["primitive"], a["rotation"], tuple(a["pixel"])) for a in response.json()["actions"]]
    assert got == [(a.primitive.value, a.rotation, a.pixel) for a in expected.actions]


def test_visualize_returns_a_png(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    files, data = grasp_request(scene, top_k=3)
    response = http.post("/v1/grasps/visualize", files=files, data=data)
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "image/png"
    image = cv2.imdecode(np.frombuffer(response.content, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None and image.shape[0] > 64 and image.shape[1] > 64
    assert image.std() > 0


def test_model_card_health_and_readiness(http: httpx.Client, predictor: Predictor) -> None:
    card = http.get("/v1/model")
    assert card.status_code == 200
    served = card.json()
    # The card as exported, and beside it the workspace served over (here the card's own grid).
    assert {key: served[key] for key in type(predictor.card).model_fields} == predictor.card.model_dump(
        mode="json"
    )
    assert served["workspace"]["cell"] is None
    assert {
        key: served["workspace"][key] for key in ("x_min", "x_max", "y_min", "y_max", "table_height")
    } == {
        key: getattr(predictor.card.heightmap_spec, key)
        for key in ("x_min", "x_max", "y_min", "y_max", "table_height")
    }
    assert http.get("/healthz").json() == {"status": "ok"}
    ready = http.get("/readyz")
    assert ready.status_code == 200 and ready.json() == {"status": "ready"}


def _view(frame: RGBDFrame) -> dict[str, object]:
    k = frame.intrinsics
    return {
        "intrinsics": {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy},
        "T_base_cam": frame.T_base_cam.tolist(),
    }
