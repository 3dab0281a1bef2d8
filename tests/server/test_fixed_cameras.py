"""Fixed cameras first-class: an eye-to-hand calibration file, written by the calibration package from
the simulated cell's oblique camera, is served by name, and a request naming that camera gets exactly the
actions of one that sends the calibrated pose."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
import yaml

from adqn.client import GraspClient, GraspRequestError, encode_frames
from calibration.pairs import solve_pose_pairs
from calibration.synthetic import HandEyeScenario, eye_to_hand_scenario, make_pose_pairs, scenario_poses
from hardware.calibration_file import read_calibration
from hardware.config import CameraMount, CellConfig
from hardware.types import RGBDFrame
from server.cameras import load_calibrations
from server.runner import BackgroundServer
from server.settings import ServerSettings
from tests.inference import TINY_SPEC
from tests.server.cell_frames import render_scenes
from tests.server.conftest import T_FLANGE_CAM, serve

BOXES = [(0.55, -0.03, (0.03, 0.05, 0.04)), (0.61, 0.03, (0.04, 0.03, 0.06))]


@pytest.fixture(scope="module")
def oblique_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The oblique camera calibrated eye-to-hand from noisy pose pairs (a board on the flange)."""
    truth = CellConfig().camera("oblique").T_mount_cam
    scenario = HandEyeScenario(mode="eye_to_hand", X=truth, Y=eye_to_hand_scenario().Y)
    pairs = make_pose_pairs(
        scenario,
        scenario_poses(scenario, n_poses=12),
        target_sigma=(float(np.radians(0.1)), 0.0005),
        translation_sigma=1e-4,
        rotation_sigma=float(np.radians(0.01)),
        rng=np.random.default_rng(0),
    )
    path = tmp_path_factory.mktemp("cell") / "oblique.yaml"
    solve_pose_pairs(pairs, mode="eye_to_hand", output=path)
    return path


@pytest.fixture(scope="module")
def frames() -> list[RGBDFrame]:
    return render_scenes([BOXES])[0]


@pytest.fixture(scope="module")
def cell_server(oblique_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[BackgroundServer]:
    wrist = tmp_path_factory.mktemp("wrist") / "hand_eye.json"
    wrist.write_text(json.dumps({"mode": "eye_in_hand", "T": T_FLANGE_CAM.tolist()}))
    running = serve(calibration=[str(oblique_file), f"wrist={wrist}"], max_request_bytes=16 << 20)
    yield running
    running.stop()


def test_a_named_fixed_camera_gets_the_actions_of_its_calibrated_pose(
    cell_server: BackgroundServer, frames: list[RGBDFrame], oblique_file: Path
) -> None:
    assert [f.camera for f in frames] == ["overhead", "oblique"]
    calibrated = read_calibration(oblique_file).camera_pose()
    # The calibration is a real one: close to the camera's true pose, not equal to it.
    offset_mm = 1000 * np.linalg.norm(calibrated[:3, 3] - frames[1].T_base_cam[:3, 3])
    assert 0.0 < offset_mm < 2.0
    posed = [frames[0], dataclasses.replace(frames[1], T_base_cam=calibrated)]
    with GraspClient(cell_server.base_url) as client:
        named = client.grasps(frames, top_k=8, cameras=[None, "oblique"])
        sent = client.grasps(posed, top_k=8)
    assert len(named.actions) == 8
    assert [a.to_dict() for a in named.actions] == [a.to_dict() for a in sent.actions]


def test_the_answer_says_where_each_pose_came_from(
    cell_server: BackgroundServer, frames: list[RGBDFrame]
) -> None:
    files, meta = encode_frames(frames)
    del meta["views"][1]["T_base_cam"]
    meta["views"][1]["camera"] = "oblique"
    with httpx.Client(base_url=cell_server.base_url, timeout=60.0) as http:
        body = http.post("/v1/grasps", files=files, data={"meta": json.dumps(meta)}).json()
    assert [(v["camera"], v["pose_from"]) for v in body["views"]] == [
        (None, "request"),
        ("oblique", "calibration"),
    ]


def test_an_unknown_or_misused_camera_is_refused_with_the_known_ones(
    cell_server: BackgroundServer, frames: list[RGBDFrame]
) -> None:
    known = r"names camera 'side', but this server knows: oblique \(fixed\), wrist \(flange\)"
    with GraspClient(cell_server.base_url) as client, pytest.raises(GraspRequestError, match=known):
        client.grasps(frames, cameras=[None, "side"])
    files, meta = encode_frames(frames)
    meta["views"][1]["camera"] = "oblique"  # and its T_base_cam still there
    with httpx.Client(base_url=cell_server.base_url, timeout=60.0) as http:
        both = http.post("/v1/grasps", files=files, data={"meta": json.dumps(meta)})
        del meta["views"][1]["T_base_cam"]
        meta["views"][1]["camera"] = "wrist"
        no_flange = http.post("/v1/grasps", files=files, data={"meta": json.dumps(meta)})
    assert both.status_code == 422 and "takes its pose from the server's calibration" in both.json()["detail"]
    assert (
        no_flange.status_code == 422 and "is on the flange: send T_base_flange" in no_flange.json()["detail"]
    )


def test_calibrations_come_by_name_from_flags_or_the_environment(
    oblique_file: Path, model_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cameras = load_calibrations([f"side={oblique_file}", oblique_file])
    assert sorted(cameras.fixed) == ["oblique", "side"] and not cameras.flange
    monkeypatch.setenv("ADQN_CALIBRATION", f"side={oblique_file},{oblique_file}")
    assert ServerSettings(model=model_path).calibration == [f"side={oblique_file}", str(oblique_file)]
    monkeypatch.setenv("ADQN_CALIBRATION", str(oblique_file))
    assert ServerSettings(model=model_path).calibration == [str(oblique_file)]


def test_adqn_serve_takes_repeated_calibration_flags(oblique_file: Path, model_path: Path) -> None:
    from adqn.cli.main import build_parser
    from adqn.cli.serve import build_settings

    argv = ["serve", "--model", str(model_path), "--calibration", str(oblique_file)]
    args = build_parser().parse_args([*argv, "--calibration", f"side={oblique_file}"])
    assert build_settings(args).calibration == [str(oblique_file), f"side={oblique_file}"]


def _cell_with_cameras(path: Path, cameras: list[CameraMount] | None) -> Path:
    """A cell YAML over the tiny model's workspace, listing ``cameras`` (None: no cameras key)."""
    workspace = {
        "x_min": TINY_SPEC.x_min,
        "x_max": TINY_SPEC.x_max,
        "y_min": TINY_SPEC.y_min,
        "y_max": TINY_SPEC.y_max,
        "z_min": 0.0,
        "z_max": 0.3,
    }
    data: dict[str, object] = {"workspace": workspace, "table_height": 0.0}
    if cameras is not None:
        data["cameras"] = [camera.model_dump(mode="json") for camera in cameras]
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_camera_the_cell_file_lists_is_served_by_name_at_its_nominal_pose_with_a_warning(
    frames: list[RGBDFrame], tmp_path: Path
) -> None:
    cell = _cell_with_cameras(tmp_path / "cell.yaml", [CellConfig().camera("oblique")])
    running = serve(cell=cell, max_request_bytes=16 << 20)
    try:
        with GraspClient(running.base_url) as client:
            named = client.grasps(frames, top_k=5, cameras=[None, "oblique"])
            sent = client.grasps(frames, top_k=5)
            listed = client.model_card()["cameras"]
    finally:
        running.stop()
    assert [a.to_dict() for a in named.actions] == [a.to_dict() for a in sent.actions]
    assert [(v["camera"], v["pose_from"]) for v in named.views] == [
        (None, "request"),
        ("oblique", "cell file"),
    ]
    assert any("'oblique' is placed at its nominal pose from the cell file" in w for w in named.warnings)
    assert not any("nominal" in w for w in sent.warnings)
    assert [(c["name"], c["kind"]) for c in listed] == [("oblique", "eye-to-hand")]


def test_a_calibration_file_replaces_the_cell_file_s_nominal_camera(
    oblique_file: Path, tmp_path: Path
) -> None:
    nominal = CellConfig().camera("oblique")
    cell = _cell_with_cameras(tmp_path / "cell.yaml", [nominal])
    cameras = load_calibrations([oblique_file], cell=cell)
    assert not cameras.nominal and cameras.files["oblique"] == oblique_file
    assert np.array_equal(cameras.fixed["oblique"], read_calibration(oblique_file).camera_pose())
    assert not np.array_equal(cameras.fixed["oblique"], nominal.T_mount_cam)
    assert load_calibrations([], cell=cell).nominal == {"oblique"}
    # A cell file that lists no cameras adds none (not the defaults it falls back on).
    bare = load_calibrations([], cell=_cell_with_cameras(tmp_path / "bare.yaml", None))
    assert not bare.fixed and not bare.flange
