"""Regions of interest: pixels outside a view's polygon or mask never reach the heightmap, so something
in view outside it (the robot's own base, a fixture) changes nothing."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import cv2
import httpx
import numpy as np
import pytest

from adqn.client import GraspClient, encode_frames
from adqn.perception.heightmap import make_heightmaps
from adqn.viz import project
from hardware.types import RGBDFrame
from server.decode import UploadedPart, build_frames
from server.roi import polygon_mask, region_masks
from server.runner import BackgroundServer
from server.schemas import GraspRequestMeta
from tests.inference import TINY_SPEC
from tests.server.cell_frames import render_scenes

# The region kept: the workspace's part with x above 0.57 m (the tiny grid spans x 0.52..0.648).
KEPT_X = 0.57
BOX = (0.61, 0.02, (0.04, 0.04, 0.05))


def _table_points(frame: RGBDFrame) -> np.ndarray:
    """The base-frame point each pixel sees (H x W x 3)."""
    k = frame.intrinsics
    v, u = np.mgrid[0 : k.height, 0 : k.width]
    z = np.nan_to_num(frame.depth).astype(np.float64)
    cam = np.stack([(u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z], axis=-1)
    return cam @ frame.T_base_cam[:3, :3].T + frame.T_base_cam[:3, 3]


@pytest.fixture(scope="module")
def overhead() -> tuple[RGBDFrame, RGBDFrame, list[list[float]]]:
    """The overhead view of one box, the same with a 6 cm obstacle at x < 0.56 m, and the ROI polygon."""
    frame = render_scenes([[BOX]])[0][0]
    points = _table_points(frame)
    region = (points[..., 0] > 0.525) & (points[..., 0] < 0.56) & (np.abs(points[..., 1]) < 0.05)
    assert region.sum() > 1000
    depth = frame.depth.copy()
    depth[region] -= 0.06  # 6 cm nearer the camera: an obstacle standing on the table
    obstacle = dataclasses.replace(frame, depth=depth)
    corners = np.array([[KEPT_X, -0.2, 0.0], [0.8, -0.2, 0.0], [0.8, 0.2, 0.0], [KEPT_X, 0.2, 0.0]])
    polygon = project(frame, corners).tolist()
    return frame, obstacle, polygon


def _parts(frames: list[RGBDFrame]) -> tuple[list[UploadedPart], list[UploadedPart], dict[str, Any]]:
    files, meta = encode_frames(frames)
    parts = [UploadedPart(name, data, kind) for name, (_, data, kind) in files]
    return [p for p in parts if p.name == "color"], [p for p in parts if p.name == "depth"], meta


def test_an_obstacle_outside_the_roi_leaves_the_heightmap_as_it_was(
    overhead: tuple[RGBDFrame, RGBDFrame, list[list[float]]],
) -> None:
    frame, obstacle, polygon = overhead
    heightmaps = []
    for shown in (frame, obstacle):
        colors, depths, meta = _parts([shown])
        meta["views"][0]["roi"] = polygon
        parsed = GraspRequestMeta.model_validate(meta)
        keep = region_masks(parsed.view_list(), [])
        built = build_frames(parsed, colors, depths, poses=[shown.T_base_cam], keep=keep)
        heightmaps.append(make_heightmaps(built, TINY_SPEC))
    np.testing.assert_array_equal(heightmaps[0].depth, heightmaps[1].depth)
    np.testing.assert_array_equal(heightmaps[0].valid, heightmaps[1].valid)
    np.testing.assert_array_equal(heightmaps[0].color, heightmaps[1].color)
    # Without the ROI the obstacle is there, 6 cm tall; with it, the dropped cells are unobserved.
    plain = make_heightmaps([obstacle], TINY_SPEC)
    assert plain.depth.max() > 0.055 and not (plain.depth == heightmaps[1].depth).all()
    dropped_cols = int(np.ceil((KEPT_X - TINY_SPEC.x_min) / TINY_SPEC.resolution)) - 1
    assert not heightmaps[1].valid[:, :dropped_cols].any()
    assert heightmaps[1].valid[:, dropped_cols + 1 :].mean() > 0.95


def test_a_served_roi_polygon_or_mask_gives_the_answer_without_the_obstacle(
    camera_server: BackgroundServer, overhead: tuple[RGBDFrame, RGBDFrame, list[list[float]]]
) -> None:
    frame, obstacle, polygon = overhead
    with GraspClient(camera_server.base_url) as client:
        clear = client.grasps([frame], top_k=6, rois=[polygon])
        masked = client.grasps([obstacle], top_k=6, rois=[polygon])
        unmasked = client.grasps([obstacle], top_k=6)
    assert [a.to_dict() for a in masked.actions] == [a.to_dict() for a in clear.actions]
    assert masked.coverage == clear.coverage < unmasked.coverage
    # The same region as a mask image in a `roi` part.
    k = frame.intrinsics
    mask = polygon_mask(polygon, size=(k.width, k.height)).astype(np.uint8) * 255
    ok, png = cv2.imencode(".png", mask)
    assert ok
    files, meta = encode_frames([obstacle])
    meta["views"][0]["roi"] = "mask"
    meta["top_k"] = 6
    files.append(("roi", ("roi.png", png.tobytes(), "image/png")))
    with httpx.Client(base_url=camera_server.base_url, timeout=60.0) as http:
        body = http.post("/v1/grasps", files=files, data={"meta": json.dumps(meta)}).json()
        meta["views"][0]["roi"] = polygon
        extra = http.post("/v1/grasps", files=files, data={"meta": json.dumps(meta)})
    assert [a["pixel"] for a in body["actions"]] == [list(a.pixel) for a in clear.actions]
    assert body["views"][0]["roi"] is True
    assert (
        extra.status_code == 422 and "1 roi part(s) but 0 view(s) with roi 'mask'" in extra.json()["detail"]
    )


def test_a_polygon_keeps_the_pixels_it_covers() -> None:
    kept = polygon_mask([[1.6, 0.6], [4.4, 0.6], [4.4, 2.4], [1.6, 2.4]], size=(6, 4))
    assert kept.sum() == 6 and kept[1:3, 2:5].all()
    # Its border pixels are kept too: at most one pixel more on each side.
    kept = polygon_mask([[1.2, 0.3], [4.7, 0.3], [4.7, 2.7], [1.2, 2.7]], size=(6, 4))
    assert kept[0:3, 2:5].all() and not kept[:, 0].any()
    with pytest.raises(ValueError, match="3 to 1000"):
        GraspRequestMeta.model_validate(
            {
                "intrinsics": {"width": 6, "height": 4, "fx": 5, "fy": 5, "cx": 3, "cy": 2},
                "camera": "c",
                "roi": [[0, 0], [1, 1]],
            }
        )
