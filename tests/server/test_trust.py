"""Answers that say how far to trust them: coverage, how each view was used, warnings from the frame
checks, and each action's pixel in each view's colour image, on frames of the simulated cell."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import cv2
import httpx
import numpy as np
import pytest

from adqn import SHIPPED_MODEL
from adqn.client import GraspClient, encode_frames
from adqn.perception.heightmap import OBJECT_HEIGHT, make_heightmaps
from adqn.viz import project
from hardware.transforms import make_transform
from hardware.types import RGBDFrame
from server.runner import BackgroundServer
from tests.inference import TINY_SPEC
from tests.server.cell_frames import render_scenes
from tests.server.conftest import depth_png, serve

# One box well inside the tiny model's grid (x 0.52..0.648, y -0.064..0.064): 15 x 15 cells of 4 mm.
BOX = (0.585, 0.0, (0.06, 0.06, 0.05))


@pytest.fixture(scope="module")
def scenes() -> tuple[list[RGBDFrame], list[RGBDFrame]]:
    empty, boxed = render_scenes([[], [BOX]])
    return empty, boxed


def _post(server: BackgroundServer, frames: list[RGBDFrame], **meta: Any) -> httpx.Response:
    files, body = encode_frames(frames)
    body.update(meta)
    with httpx.Client(base_url=server.base_url, timeout=60.0) as http:
        return http.post("/v1/grasps", files=files, data={"meta": json.dumps(body)})


def _png_request(server: BackgroundServer, frame: RGBDFrame, **view: Any) -> httpx.Response:
    """One view with its depth as a 16-bit PNG in millimetres (``view`` adds or replaces meta fields)."""
    ok, color = cv2.imencode(".png", cv2.cvtColor(frame.color, cv2.COLOR_RGB2BGR))
    assert ok
    k = frame.intrinsics
    meta: dict[str, Any] = {
        "intrinsics": {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy},
        "T_base_cam": frame.T_base_cam.tolist(),
        "top_k": 3,
    }
    meta.update(view)
    files = [
        ("color", ("c.png", color.tobytes(), "image/png")),
        ("depth", ("d.png", depth_png(np.nan_to_num(frame.depth), 0.001), "image/png")),
    ]
    with httpx.Client(base_url=server.base_url, timeout=60.0) as http:
        return http.post("/v1/grasps", files=files, data={"meta": json.dumps(meta)})


def test_a_correct_sim_frame_is_answered_with_its_coverage_and_no_warnings(
    camera_server: BackgroundServer, scenes: tuple[list[RGBDFrame], list[RGBDFrame]]
) -> None:
    frames = scenes[1]
    response = _post(camera_server, frames, top_k=3)
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["warnings"] == []
    assert body["coverage"] == pytest.approx(make_heightmaps(frames, TINY_SPEC).coverage)
    assert body["coverage"] > 0.9
    assert body["views"] == [
        {"view": 0, "camera": None, "pose_from": "request", "depth_scale": None, "roi": False},
        {"view": 1, "camera": None, "pose_from": "request", "depth_scale": None, "roi": False},
    ]
    assert body["timings"]["checks"] > 0


def test_action_pixels_project_onto_the_object_in_each_colour_image() -> None:
    # The shipped model over the cell's whole workspace, one box away from the image centres (a mirrored
    # or rotated projection would miss it).
    empty, boxed = render_scenes([[], [(0.70, 0.12, (0.05, 0.05, 0.05))]])
    # The box's silhouette in each colour image: where the picture changed when the box was added.
    silhouettes = [
        np.abs(b.color.astype(int) - e.color.astype(int)).max(axis=2) > 8
        for e, b in zip(empty, boxed, strict=True)
    ]
    assert all(300 < s.sum() < 20_000 for s in silhouettes), [int(s.sum()) for s in silhouettes]
    server = serve(model=SHIPPED_MODEL, max_request_bytes=16 << 20)
    try:
        with GraspClient(server.base_url) as client:
            response = client.grasps(boxed, top_k=10, primitives=["grasp"])
    finally:
        server.stop()
    heights = make_heightmaps(boxed, response.heightmap_spec).depth
    box = (heights > OBJECT_HEIGHT).astype(np.uint8)
    # Grasps 2 cells (4 mm) inside the box's top have their TCP target inside the box; 4 cells outside,
    # on bare table.
    inside = cv2.erode(box, np.ones((5, 5), np.uint8)).astype(bool)
    outside = ~cv2.dilate(box, np.ones((9, 9), np.uint8)).astype(bool)
    assert inside[response.actions[0].row, response.actions[0].col], "the best grasp is not on the box"
    checked = 0
    for action, pixels in zip(response.actions, response.image_pixels, strict=True):
        if not (inside[action.row, action.col] or outside[action.row, action.col]):
            continue
        checked += 1
        for view, uv in enumerate(pixels):
            assert uv is not None
            on_box = bool(silhouettes[view][round(uv[1]), round(uv[0])])
            assert on_box == inside[action.row, action.col], (action, view, uv)
    assert checked >= 1


def test_png_depth_without_a_depth_scale_is_answered_with_the_scale_assumed(
    camera_server: BackgroundServer, scenes: tuple[list[RGBDFrame], list[RGBDFrame]]
) -> None:
    body = _png_request(camera_server, scenes[1][0]).json()
    assert body["views"][0]["depth_scale"] == 0.001
    assert any("depth_scale not given" in line and "0.001 m per unit" in line for line in body["warnings"])
    given = _png_request(camera_server, scenes[1][0], depth_scale=0.001).json()
    assert given["warnings"] == [] and given["actions"] == body["actions"]


def test_a_depth_scale_four_times_too_small_is_refused_with_the_cause(
    camera_server: BackgroundServer, scenes: tuple[list[RGBDFrame], list[RGBDFrame]]
) -> None:
    response = _png_request(camera_server, scenes[1][0], depth_scale=0.00025)
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert "cover 0.0 % of the workspace" in detail
    assert "depth_scale looks 4x too small (multiply it by 4)" in detail


def test_a_table_off_the_model_height_is_warned(
    camera_server: BackgroundServer, scenes: tuple[list[RGBDFrame], list[RGBDFrame]]
) -> None:
    frame = scenes[1][0]
    raised = dataclasses.replace(
        frame, T_base_cam=make_transform(frame.T_base_cam[:3, :3], frame.T_base_cam[:3, 3] + [0, 0, 0.02])
    )
    body = _post(camera_server, [raised], top_k=3).json()
    assert len(body["warnings"]) == 1, body["warnings"]
    assert body["warnings"][0].startswith("view 0 (view0): the table appears at z = 0.02")


def test_views_that_see_little_of_the_workspace_are_warned(
    camera_server: BackgroundServer, scenes: tuple[list[RGBDFrame], list[RGBDFrame]]
) -> None:
    frames = scenes[1]
    # Both views kept to the workspace's first 30 mm in x: about a quarter of the heightmap.
    strip = np.array([[0.50, -0.1, 0.0], [0.55, -0.1, 0.0], [0.55, 0.1, 0.0], [0.50, 0.1, 0.0]])
    rois = [project(frame, strip).tolist() for frame in frames]
    with GraspClient(camera_server.base_url) as client:
        response = client.grasps(frames, top_k=3, rois=rois)
    assert 0.05 < response.coverage < 0.5
    assert any(line.startswith("the 2 view(s) cover") for line in response.warnings), response.warnings
    assert any("view 1 (view1): the frame covers" in line for line in response.warnings), response.warnings
