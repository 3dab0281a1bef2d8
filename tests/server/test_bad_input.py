"""Every kind of bad input gets a 4xx whose message says what to fix; none gets a 5xx."""

from __future__ import annotations

import json
from typing import Any

import httpx
import numpy as np
import pytest

from hardware.transforms import make_transform
from hardware.types import RGBDFrame
from server.runner import BackgroundServer
from tests.server.conftest import (
    API_KEY,
    MAX_REQUEST_BYTES,
    grasp_request,
    npy_bytes,
    png_bytes,
    post_grasps,
    single_view_meta,
    view_parts,
)


def _parts(frame: RGBDFrame, **given: Any) -> list[Any]:
    return view_parts(frame, depth_type="application/octet-stream", **given)


def _assert_error(response: httpx.Response, status: int, *fragments: str) -> None:
    assert response.status_code == status, response.text
    detail = response.json()["detail"]
    for fragment in fragments:
        assert fragment in detail, detail


def test_oversized_request_gets_413(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    noise = np.random.default_rng(0).integers(0, 256, MAX_REQUEST_BYTES + 1000, dtype=np.uint8).tobytes()
    response = post_grasps(http, _parts(scene[0], color=noise), single_view_meta(scene[0]))
    _assert_error(response, 413, f"larger than {MAX_REQUEST_BYTES} bytes")


def test_wrong_request_content_type_gets_415(http: httpx.Client) -> None:
    response = http.post("/v1/grasps", json={"meta": {}})
    _assert_error(response, 415, "multipart/form-data", "application/json")


def test_wrong_part_content_type_gets_415(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    response = post_grasps(http, _parts(scene[0], color_type="image/gif"), single_view_meta(scene[0]))
    _assert_error(response, 415, "color part 0", "image/gif", "image/png")


@pytest.mark.parametrize(
    ("color", "color_type", "fragment"),
    [
        (b"\x89PNG\r\n\x1a\n" + b"\x00" * 40, "image/png", "could not be decoded as image/png"),
        (b"GIF89a" + b"\x00" * 40, "application/octet-stream", "is not a image/png or image/jpeg file"),
        (b"\xff\xd8\xff\xe0" + b"\x00" * 10, "image/jpeg", "could not be decoded as image/jpeg"),
        (b"\xff\xd8\xff\xe0" + b"\x00" * 10, "image/png", "declared image/png but its bytes are image/jpeg"),
    ],
)
def test_undecodable_colour_gets_422(
    http: httpx.Client, scene: list[RGBDFrame], color: bytes, color_type: str, fragment: str
) -> None:
    response = post_grasps(
        http, _parts(scene[0], color=color, color_type=color_type), single_view_meta(scene[0])
    )
    _assert_error(response, 422, fragment)


def test_truncated_png_gets_422(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    whole = png_bytes(scene[0].color[..., ::-1])
    response = post_grasps(http, _parts(scene[0], color=whole[: len(whole) // 2]), single_view_meta(scene[0]))
    _assert_error(response, 422, "color part 0", "damaged or truncated")


def test_depth_colour_size_mismatch_gets_422(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    small = np.zeros((60, 80), np.float32)
    response = post_grasps(http, _parts(scene[0], depth=npy_bytes(small)), single_view_meta(scene[0]))
    _assert_error(response, 422, "depth part 0 is 80 x 60", "160 x 120", "align depth to colour")


@pytest.mark.parametrize(
    ("depth", "fragment"),
    [
        (np.full((120, 160), np.inf, np.float32), "infinite or negative"),
        (np.full((120, 160), -1.0, np.float32), "infinite or negative"),
        (np.zeros((120, 160), np.int32), "2-D float32 array"),
        (np.zeros((120, 160, 3), np.float32), "2-D float32 array"),
    ],
)
def test_bad_depth_arrays_get_422(
    http: httpx.Client, scene: list[RGBDFrame], depth: np.ndarray, fragment: str
) -> None:
    response = post_grasps(http, _parts(scene[0], depth=npy_bytes(depth)), single_view_meta(scene[0]))
    _assert_error(response, 422, "depth part 0", fragment)


def test_npy_header_claiming_a_huge_array_gets_422(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    header = npy_bytes(np.zeros((120, 160), np.float32))[:128]  # header only, no data
    response = post_grasps(http, _parts(scene[0], depth=header), single_view_meta(scene[0]))
    _assert_error(response, 422, "depth part 0 is truncated")


def test_8_bit_depth_png_gets_422(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    parts = _parts(scene[0])
    parts[1] = ("depth", ("d.png", png_bytes(np.zeros((120, 160), np.uint8)), "image/png"))
    response = post_grasps(http, parts, single_view_meta(scene[0]))
    _assert_error(response, 422, "16-bit single-channel PNG")


def test_intrinsics_that_do_not_match_the_image_get_422(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    meta = single_view_meta(scene[0])
    meta["intrinsics"] = {**meta["intrinsics"], "width": 320, "height": 240, "cx": 160.0, "cy": 120.0}
    response = post_grasps(http, _parts(scene[0]), meta)
    _assert_error(response, 422, "color part 0 is 160 x 120 but the intrinsics say 320 x 240")


def test_principal_point_outside_the_image_gets_422(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    meta = single_view_meta(scene[0])
    meta["intrinsics"] = {**meta["intrinsics"], "cx": 900.0}
    _assert_error(post_grasps(http, _parts(scene[0]), meta), 422, "principal point", "outside")


@pytest.mark.parametrize("bad", ["NaN", "Infinity"])
def test_non_finite_pose_gets_422(http: httpx.Client, scene: list[RGBDFrame], bad: str) -> None:
    meta = json.dumps(single_view_meta(scene[0])).replace("0.5]", f"{bad}]", 1)
    assert bad in meta
    _assert_error(post_grasps(http, _parts(scene[0]), meta), 422, "T_base_cam", "NaN or infinite")


def test_non_rigid_pose_gets_422(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    meta = single_view_meta(scene[0], T_base_cam=(scene[0].T_base_cam @ np.diag([2.0, 1, 1, 1])).tolist())
    _assert_error(
        post_grasps(http, _parts(scene[0]), meta), 422, "T_base_cam", "not a rigid transform", "orthonormal"
    )


def test_pose_of_wrong_shape_gets_422(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    meta = single_view_meta(scene[0], T_base_cam=[[1, 0, 0], [0, 1, 0], [0, 0, 1]])
    _assert_error(post_grasps(http, _parts(scene[0]), meta), 422, "T_base_cam", "4x4")


def test_empty_workspace_crop_gets_422(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    far_away = make_transform(scene[0].T_base_cam[:3, :3], [5.0, 5.0, 0.5])
    meta = single_view_meta(scene[0], T_base_cam=far_away.tolist())
    _assert_error(
        post_grasps(http, _parts(scene[0]), meta), 422, "sees a point inside the workspace", "T_base_cam"
    )


def test_flange_pose_without_calibration_gets_422(
    keyed_server: BackgroundServer, scene: list[RGBDFrame]
) -> None:
    meta = single_view_meta(scene[0], T_base_cam=None, T_base_flange=np.eye(4).tolist())
    with httpx.Client(base_url=keyed_server.base_url, headers={"X-API-Key": API_KEY}) as http:
        response = post_grasps(http, _parts(scene[0]), meta)
    _assert_error(response, 422, "no hand-eye calibration", "ADQN_CALIBRATION", "send T_base_cam")


@pytest.mark.parametrize(
    ("meta", "fragment"),
    [
        ("{not json", "meta: Invalid JSON"),
        ({"top_k": 5}, "give 'intrinsics' and a pose"),
        ({"views": []}, "views: List should have at least 1 item"),
        ({"views": [{"intrinsics": {"width": 160}}]}, "views.0.intrinsics.height: Field required"),
    ],
)
def test_malformed_meta_gets_422(
    http: httpx.Client, scene: list[RGBDFrame], meta: Any, fragment: str
) -> None:
    _assert_error(post_grasps(http, _parts(scene[0]), meta), 422, fragment)


@pytest.mark.parametrize(
    ("update", "fragment"),
    [
        ({"primitives": ["poke"]}, "primitives.0"),
        ({"primitives": []}, "primitives"),
        ({"top_k": 0}, "top_k"),
        ({"top_k": 1000}, "at most 100 actions"),
        ({"min_score": "high"}, "min_score"),
        ({"T_base_flange": np.eye(4).tolist()}, "exactly one of"),
        ({"unexpected": 1}, "unexpected: Extra inputs are not permitted"),
    ],
)
def test_bad_meta_fields_get_422(
    http: httpx.Client, scene: list[RGBDFrame], update: dict[str, Any], fragment: str
) -> None:
    meta = {**single_view_meta(scene[0]), **update}
    _assert_error(post_grasps(http, _parts(scene[0]), meta), 422, fragment)


def test_views_and_single_view_fields_together_get_422(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    view = single_view_meta(scene[0])
    meta = {**view, "views": [view]}
    _assert_error(post_grasps(http, _parts(scene[0]), meta), 422, "either 'views' or the single-view fields")


def test_part_counts_that_disagree_get_422(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    files, data = grasp_request(scene)
    files.append(files[0])
    response = http.post("/v1/grasps", files=files, data=data)
    _assert_error(response, 422, "2 color part(s), 1 depth part(s) and 1 view(s)")


def test_missing_parts_get_422(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    response = http.post("/v1/grasps", files=[_parts(scene[0])[0]], data={"meta": "{}"})
    _assert_error(response, 422, "depth: Field required")


def test_malformed_multipart_gets_4xx(http: httpx.Client) -> None:
    response = http.post(
        "/v1/grasps", content=b"--x\r\ngarbage", headers={"content-type": "multipart/form-data; boundary=x"}
    )
    assert 400 <= response.status_code < 500, response.text
    assert response.json()["detail"]
