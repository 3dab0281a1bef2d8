"""Cheap refusals of expensive or implausible input: the pixel budget, image depths, intrinsics, poses,
heightmap coverage, and error messages that do not echo what they were sent."""

from __future__ import annotations

import json
import re
from typing import Any

import httpx
import numpy as np
import pytest

from hardware.transforms import make_transform
from hardware.types import RGBDFrame
from server.settings import ServerSettings
from tests.inference import tiny_model
from tests.server.conftest import npy_bytes, png_bytes, post_grasps, serve, single_view_meta, view_parts


def _detail(response: httpx.Response, status: int) -> str:
    assert response.status_code == status, response.text
    detail: str = response.json()["detail"]
    return detail


def _uniform_views(count: int, width: int, height: int) -> tuple[list[Any], dict[str, Any]]:
    """``count`` views of a uniform grey PNG and a flat 16-bit depth PNG: tiny on the wire."""
    color = png_bytes(np.full((height, width, 3), 128, np.uint8))
    depth = png_bytes(np.full((height, width), 500, np.uint16))
    files: list[Any] = []
    views = []
    for i in range(count):
        files += [("color", (f"c{i}.png", color, "image/png")), ("depth", (f"d{i}.png", depth, "image/png"))]
        k = {"width": width, "height": height, "fx": float(width), "fy": float(width)}
        k |= {"cx": width / 2, "cy": height / 2}
        pose = [[1, 0, 0, 0.584], [0, -1, 0, 0], [0, 0, -1, 0.5], [0, 0, 0, 1]]
        views.append({"intrinsics": k, "T_base_cam": pose})
    return files, {"views": views, "top_k": 1}


def test_a_request_over_the_pixel_budget_is_refused_before_decoding() -> None:
    # Finding: eight 4096 x 4096 views of a uniform PNG (0.8 MB on the wire) cost 167 s of CPU and 9.6 GB.
    server = serve(max_request_pixels=100_000)
    try:
        files, meta = _uniform_views(2, 320, 240)
        with httpx.Client(base_url=server.base_url, timeout=60.0) as http:
            detail = _detail(post_grasps(http, files, meta), 422)
    finally:
        server.stop()
    assert "2 view(s) of 153,600 pixels" in detail and "budget of 100,000 pixels" in detail


def test_the_issue_request_is_refused_by_the_default_budget() -> None:
    # The request of the finding itself: eight 4096 x 4096 uniform views, refused before any decoding.
    server = serve(max_request_bytes=32 * 1024 * 1024)
    try:
        files, meta = _uniform_views(8, 4096, 4096)
        assert sum(len(part[1][1]) for part in files) < 2_000_000  # cheap on the wire
        with httpx.Client(base_url=server.base_url, timeout=60.0) as http:
            detail = _detail(post_grasps(http, files, meta), 422)
    finally:
        server.stop()
    budget = ServerSettings(model=tiny_model()).max_request_pixels
    assert f"8 view(s) of {8 * 4096 * 4096:,} pixels" in detail and f"budget of {budget:,} pixels" in detail


def test_16_bit_colour_and_float64_depth_get_422(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    # Finding: a 16-bit PNG was accepted as colour.
    frame = scene[0]
    color16 = png_bytes(frame.color[..., ::-1].astype(np.uint16) * 257)
    detail = _detail(post_grasps(http, view_parts(frame, color=color16), single_view_meta(frame)), 422)
    assert "color part 0" in detail and "8-bit RGB" in detail and "16-bit" in detail
    depth64 = npy_bytes(frame.depth.astype(np.float64))
    detail = _detail(post_grasps(http, view_parts(frame, depth=depth64), single_view_meta(frame)), 422)
    assert "depth part 0" in detail and "float32" in detail and "float64" in detail


@pytest.mark.parametrize(("fx", "fy"), [(1e308, 300.0), (300.0, 1e308), (1.0, 300.0), (300.0, 0.01)])
def test_implausible_focal_lengths_get_422(
    http: httpx.Client, scene: list[RGBDFrame], fx: float, fy: float
) -> None:
    # Finding: fx = 1e308 was accepted (0.4 % of the heightmap covered).
    meta = single_view_meta(scene[0])
    meta["intrinsics"] |= {"fx": fx, "fy": fy}
    detail = _detail(post_grasps(http, view_parts(scene[0]), meta), 422)
    assert "field of view" in detail and "check the intrinsics" in detail
    assert len(detail) < 400


def test_a_camera_that_does_not_look_at_the_workspace_gets_422(
    http: httpx.Client, scene: list[RGBDFrame]
) -> None:
    frame = scene[0]
    # Same place, turned to look up at the ceiling.
    up = make_transform(np.diag([1.0, 1.0, 1.0]), frame.T_base_cam[:3, 3])
    meta = single_view_meta(frame, T_base_cam=up.tolist())
    detail = _detail(post_grasps(http, view_parts(frame), meta), 422)
    assert (
        "view 0" in detail and "never sees a point inside the workspace" in detail and "T_base_cam" in detail
    )


def test_a_view_covering_too_little_of_the_heightmap_gets_422_with_its_coverage(
    http: httpx.Client, scene: list[RGBDFrame]
) -> None:
    frame = scene[0]
    depth = np.zeros_like(frame.depth)
    depth[55:65, 75:85] = frame.depth[55:65, 75:85]  # a 10 x 10 pixel patch of valid depth
    detail = _detail(
        post_grasps(http, view_parts(frame, depth=npy_bytes(depth)), single_view_meta(frame)), 422
    )
    found = re.search(r"cover (\d+\.\d) % of the workspace heightmap", detail)
    assert found is not None, detail
    assert 0.0 < float(found.group(1)) < 5.0
    assert "at least 5.0 %" in detail


def test_error_messages_shorten_huge_numbers(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    # Finding: error messages echoed 4,000-digit numbers back.
    frame = scene[0]
    meta = single_view_meta(frame)
    for body in (
        json.dumps(meta | {"top_k": 0}).replace('"top_k": 0', '"top_k": ' + "9" * 4000),
        json.dumps(meta).replace('"cx": 79.5', '"cx": 1' + "0" * 3000 + ".5"),
    ):
        response = http.post("/v1/grasps", files=view_parts(frame), data={"meta": body})
        assert response.status_code == 422, response.text
        answer = response.text
        assert len(answer) < 1000, answer[:300]
        assert not re.search(r"\d{13,}", answer), answer[:300]
