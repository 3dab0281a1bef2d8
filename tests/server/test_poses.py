"""Poses in requests: a rounded rotation is re-orthonormalised with a warning in the answer, a worse one
is refused with the error found and the limit."""

from __future__ import annotations

import json

import httpx
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hardware.transforms import ORTHONORMAL_TOLERANCE, orthonormality_error, rigidity_error
from hardware.types import RGBDFrame
from server.poses import MAX_REPAIRED_ERROR, check_pose
from tests.server.conftest import grasp_request, single_view_meta


def _post(http: httpx.Client, frame: RGBDFrame, T_base_cam: np.ndarray) -> httpx.Response:
    files, _ = grasp_request([frame])
    meta = single_view_meta(frame, T_base_cam=T_base_cam.tolist(), top_k=4)
    return http.post("/v1/grasps", files=files[:2], data={"meta": json.dumps(meta)})


def test_every_pose_rounded_to_3_decimals_is_repaired_to_a_rotation_next_to_it() -> None:
    rotations = Rotation.random(300, random_state=1).as_matrix()
    for R in rotations:
        T = np.eye(4)
        T[:3, :3] = np.round(R, 3)
        T[:3, 3] = [0.5, -0.1, 0.6]
        assert rigidity_error(T) is not None  # the project's rigidity check refuses it as it is
        checked = check_pose(T.tolist(), name="T_base_cam")
        repaired = np.asarray(checked.matrix)
        assert rigidity_error(repaired) is None
        assert np.abs(repaired - T).max() < MAX_REPAIRED_ERROR
        np.testing.assert_allclose(repaired[:3, 3], T[:3, 3])
        assert checked.warning is not None and "T_base_cam's rotation block was" in checked.warning


def test_a_rigid_pose_passes_untouched_and_unremarked() -> None:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [170, 10, -35], degrees=True).as_matrix()
    checked = check_pose(T.tolist(), name="T_base_cam")
    assert checked.matrix == T.tolist() and checked.warning is None
    assert orthonormality_error(T) < ORTHONORMAL_TOLERANCE


@pytest.mark.parametrize("scale", [np.diag([1.002, 1, 1]), np.diag([1.0, 1.0, -1.0])])
def test_a_pose_beyond_repair_is_refused_with_the_error_and_the_limit(scale: np.ndarray) -> None:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", 30, degrees=True).as_matrix() @ scale
    with pytest.raises(ValueError, match="not a rigid transform") as refused:
        check_pose(T.tolist(), name="T_base_cam")
    if np.linalg.det(scale) < 0:
        assert "reflection" in str(refused.value)
    else:
        assert f"an entry is {orthonormality_error(T):.2g} from the nearest rotation" in str(refused.value)
        assert f"more than the {MAX_REPAIRED_ERROR:g}" in str(refused.value)


def test_a_rounded_pose_is_served_with_a_warning(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    frame = scene[0]
    rounded = frame.T_base_cam.copy()
    rounded[:3, :3] = np.round(rounded[:3, :3] @ Rotation.from_euler("x", 0.3).as_matrix(), 3)
    tilted = rounded.copy()
    tilted[:3, :3] = frame.T_base_cam[:3, :3] @ Rotation.from_euler("x", 0.3).as_matrix()
    answered = _post(http, frame, rounded)
    assert answered.status_code == 200, answered.text
    warnings = answered.json()["warnings"]
    assert any("T_base_cam's rotation block was" in line and "nearest rotation" in line for line in warnings)
    exact = _post(http, frame, tilted).json()
    assert not any("rotation block" in line for line in exact["warnings"])
    assert [a["pixel"] for a in answered.json()["actions"]] == [a["pixel"] for a in exact["actions"]]


def test_a_pose_too_far_off_is_refused_saying_by_how_much(http: httpx.Client, scene: list[RGBDFrame]) -> None:
    frame = scene[0]
    sheared = frame.T_base_cam.copy()
    sheared[0, 1] += 0.004
    response = _post(http, frame, sheared)
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert "T_base_cam" in detail and "not orthonormal" in detail
    assert f"more than the {MAX_REPAIRED_ERROR:g}" in detail
    found = float(detail.split("an entry is ")[1].split(" ")[0])
    assert found == pytest.approx(orthonormality_error(sheared), rel=0.05)
