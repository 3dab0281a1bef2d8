"""`adqn check-frame` on frames of the simulated cell: OK when right, and each mistake an integrator makes
named for what it is."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np
import pybullet as p
import pytest

from adqn.cli.main import main
from adqn.perception.frame_check import check_frame, proposed_pose
from adqn.perception.grid import HeightmapSpec
from adqn.sim.env import SimEnv
from adqn.viz import write_depth_png, write_png
from hardware.config import CellConfig
from hardware.types import RGBDFrame

SPEC = HeightmapSpec()
# The README's example pose: a camera straight down at 0.75 m over x = 0.5.
README_POSE = np.array([[1, 0, 0, 0.5], [0, -1, 0, 0], [0, 0, -1, 0.75], [0, 0, 0, 1.0]])


@pytest.fixture(scope="module")
def frames() -> dict[str, RGBDFrame]:
    """Both fixed cameras' frames of a 6-object clutter scene, and the overhead one with a tall post."""
    env = SimEnv(CellConfig(), SPEC, split="test", seed=0)
    try:
        env.reset(kind="clutter", objects=6, seed=5)
        views = {frame.camera: frame for frame in env.capture()}
        # A 0.45 m post at the workspace's edge, standing where a robot's own base or arm would.
        half = [0.03, 0.03, 0.225]
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=env.client)
        look = p.createVisualShape(p.GEOM_BOX, halfExtents=half, physicsClientId=env.client)
        p.createMultiBody(0, shape, look, [SPEC.x_max - 0.05, 0.15, 0.225], physicsClientId=env.client)
        views["post"] = env.capture()[0]
        return views
    finally:
        env.close()


@pytest.mark.parametrize("camera", ["overhead", "oblique"])
def test_a_correct_sim_frame_is_ok(frames: dict[str, RGBDFrame], camera: str) -> None:
    check = check_frame(frames[camera], SPEC)
    assert check.ok, check.problems
    assert check.table is not None and abs(check.table.height) < 0.003 and check.table.tilt_deg < 0.5
    assert check.object_cells > 100


def test_a_depth_scale_four_times_too_small_is_named(frames: dict[str, RGBDFrame]) -> None:
    frame = frames["overhead"]
    check = check_frame(dataclasses.replace(frame, depth=frame.depth * np.float32(0.25)), SPEC)
    assert "depth_scale looks 4x too small" in check.verdict()


def test_the_readme_pose_on_a_tilted_camera_is_named(frames: dict[str, RGBDFrame]) -> None:
    check = check_frame(dataclasses.replace(frames["oblique"], T_base_cam=README_POSE), SPEC)
    assert "tilted 45.0 deg" in check.verdict() and "rotation is off" in check.verdict()


def test_a_table_off_the_models_height_is_named(frames: dict[str, RGBDFrame]) -> None:
    frame = frames["overhead"]
    raised = frame.T_base_cam.copy()
    raised[2, 3] += 0.1
    check = check_frame(dataclasses.replace(frame, T_base_cam=raised), SPEC)
    assert "table appears at z = 0.100 m" in check.verdict() and "-0.100 m" in check.verdict()


def test_something_tall_in_view_asks_for_a_region_of_interest(frames: dict[str, RGBDFrame]) -> None:
    check = check_frame(frames["post"], SPEC)
    assert check.tall_cells > 20
    assert any("region of interest" in problem for problem in check.problems)


def test_a_proposed_pose_puts_the_table_where_the_model_expects_it(frames: dict[str, RGBDFrame]) -> None:
    frame = frames["oblique"]
    wrong = dataclasses.replace(frame, T_base_cam=README_POSE)
    table = check_frame(wrong, SPEC).table
    assert table is not None
    proposal = proposed_pose(wrong, SPEC, table)
    np.testing.assert_allclose(proposal[:3, :3] @ proposal[:3, :3].T, np.eye(3), atol=1e-9)
    assert check_frame(dataclasses.replace(frame, T_base_cam=proposal), SPEC).ok


def _write_view(folder: Path, frame: RGBDFrame, **meta_changes: object) -> list[str]:
    folder.mkdir(parents=True, exist_ok=True)
    k = frame.intrinsics
    meta = {
        "intrinsics": {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy},
        "T_base_cam": frame.T_base_cam.tolist(),
        "depth_scale": 0.001,
        **meta_changes,
    }
    write_png(folder / "color.png", frame.color)
    write_depth_png(folder / "depth.png", frame.depth, depth_scale=0.001)
    (folder / "meta.json").write_text(json.dumps({k: v for k, v in meta.items() if v is not None}))
    return [
        "--color",
        str(folder / "color.png"),
        "--depth",
        str(folder / "depth.png"),
        "--meta",
        str(folder / "meta.json"),
    ]


def test_the_command_checks_files_and_draws_the_overlay(
    frames: dict[str, RGBDFrame], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    view = _write_view(tmp_path / "good", frames["oblique"])
    overlay, pose = tmp_path / "overlay.png", tmp_path / "pose.json"
    assert main(["check-frame", *view, "--overlay", str(overlay), "--propose-pose", str(pose)]) == 0
    assert "OK: the frame fits" in capsys.readouterr().out
    image = cv2.imread(str(overlay))
    assert image is not None and image.shape == (480, 640, 3)
    assert "NOT a calibration" in json.loads(pose.read_text())["note"]
    bad = _write_view(tmp_path / "bad", frames["overhead"], depth_scale=0.00025)
    assert main(["check-frame", *bad]) == 1
    assert "depth_scale looks 4x too small" in capsys.readouterr().out


def test_a_depth_png_without_its_scale_is_refused_with_the_fix(
    frames: dict[str, RGBDFrame], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    view = _write_view(tmp_path / "noscale", frames["overhead"], depth_scale=None)
    assert main(["check-frame", *view]) == 2
    assert "needs meta.depth_scale" in capsys.readouterr().err
