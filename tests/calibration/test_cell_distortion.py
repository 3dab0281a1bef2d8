"""A cell whose camera reports lens distortion (a D435's inverse Brown-Conrady): ``run_on_cell`` undistorts
the corners with it, records it beside the samples, and calibrates as well as a pinhole camera would; the
same images solved as if pinhole do not."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from calibration.board import BoardSpec
from calibration.cell_run import place_sim_board, run_on_cell
from calibration.errors import InvalidSampleError
from calibration.lens import LensDistortion, camera_distortion
from calibration.pipeline import SolverSettings, calibrate
from calibration.poses import PoseGenerationConfig
from calibration.recording import DISTORTION_FILE, calibrate_recording, load_samples, record_samples
from calibration.samples import CalibrationSample
from calibration.uncertainty import deviation
from calibration.verify import reproject_board
from hardware.config import CellConfig
from hardware.factory import build_cell
from hardware.interfaces import RGBDCamera
from hardware.types import CameraIntrinsics, RGBDFrame

pytestmark = pytest.mark.slow

# Coefficients of librealsense's rs2_intrinsics.coeffs for a distorted colour lens: the image edge moves
# by about 10 px.
COEFFS = [0.12, -0.25, 0.001, -0.0015, 0.1]
FAST = SolverSettings(bootstrap_resamples=0, leave_one_out=False)


def inverse_brown_conrady_image(image: NDArray[np.uint8], k: CameraIntrinsics) -> NDArray[np.uint8]:
    """What a lens with librealsense's inverse Brown-Conrady model makes of a pinhole image: the pixel
    at distorted point d shows the ideal point P(d), P the Brown-Conrady polynomial (OpenCV's own)."""
    u, v = np.meshgrid(np.arange(k.width, dtype=np.float64), np.arange(k.height, dtype=np.float64))
    rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1).reshape(-1, 3)
    ideal, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), k.matrix, np.asarray(COEFFS))
    maps = ideal.reshape(k.height, k.width, 2).astype(np.float32)
    warped = cv2.remap(image, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return np.asarray(warped, dtype=np.uint8)


def behind_a_lens(camera: RGBDCamera, monkeypatch: pytest.MonkeyPatch) -> None:
    """The simulated camera behind a distorting lens, reporting its coefficients as a RealSense camera
    does (``distortion``: five floats, no model name)."""
    plain = camera.capture

    def capture() -> RGBDFrame:
        frame = plain()
        frame.color = inverse_brown_conrady_image(frame.color, camera.intrinsics)
        return frame

    monkeypatch.setattr(camera, "capture", capture)
    monkeypatch.setattr(camera, "distortion", list(COEFFS), raising=False)


def test_a_camera_reporting_distortion_is_calibrated_through_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = CellConfig()
    mount = config.camera("wrist")
    x, y, z = mount.position
    moved = mount.model_copy(update={"position": (x + 0.003, y - 0.002, z + 0.001), "noise": True})
    config = config.model_copy(
        update={"cameras": [moved if c.name == "wrist" else c for c in config.cameras]}
    )
    cell = build_cell("sim", config, require_calibration=False, seed=0)
    behind_a_lens(cell.cameras["wrist"], monkeypatch)
    board = BoardSpec()
    lines: list[str] = []
    try:
        cell.connect()
        centre = (float(config.workspace.center[0]), float(config.workspace.center[1]))
        Y_guess = place_sim_board(cell, board, center_xy=centre)
        run = run_on_cell(
            cell,
            camera="wrist",
            mode="eye_in_hand",
            board=board,
            X_guess=mount.T_mount_cam,
            Y_guess=Y_guess,
            pose_config=PoseGenerationConfig(n_poses=12, seed=0),
            settings=FAST,
            record_dir=tmp_path / "samples",
            progress=lines.append,
        )
    finally:
        cell.disconnect()
    result = run.result
    error = deviation(result.T, moved.T_mount_cam)
    assert error.translation_mm < 1.0 and error.rotation_deg < 0.1, error
    assert result.rms_px is not None and result.rms_px < 0.5
    assert any("inverse_brown_conrady" in line for line in lines)
    assert result.distortion == camera_distortion(cell.cameras["wrist"])  # and the file records it
    # The recording carries the lens: offline it solves to the same mount without being told.
    recorded = load_samples(tmp_path / "samples")
    assert recorded.distortion == camera_distortion(cell.cameras["wrist"])
    offline = calibrate_recording(tmp_path / "samples", mode="eye_in_hand", board=board, settings=FAST)
    np.testing.assert_allclose(offline.T, result.T, atol=1e-9)
    # Reprojecting the board into the recording with the calibration: sub-pixel through the lens only.
    through_lens = reproject_board(result, recorded.samples, distortion=recorded.distortion).rms_px
    assert through_lens < 0.5 and reproject_board(result, recorded.samples).rms_px > 2 * through_lens
    # The same images solved as if pinhole (the board fills the middle of the image, where the lens moves
    # corners least): the reprojection is worse and the mount is off by millimetres (2.6 mm when written).
    loose = FAST.model_copy(update={"max_view_rms_px": 50.0})
    pinhole = calibrate(
        run.capture.samples,
        mode="eye_in_hand",
        board=board,
        intrinsics=cell.cameras["wrist"].intrinsics,
        settings=loose,
    )
    assert pinhole.rms_px is not None and pinhole.rms_px > 1.2 * result.rms_px
    assert deviation(pinhole.T, moved.T_mount_cam).translation_mm > max(1.0, 5 * error.translation_mm)


def test_reported_distortion_is_read_or_refused_with_the_camera_named() -> None:
    class Reporting:
        name = "wrist"

        def __init__(self, distortion: object, model: str | None = None) -> None:
            self.distortion, self.distortion_model = distortion, model

    lens = camera_distortion(Reporting(COEFFS))
    assert lens == LensDistortion(model="inverse_brown_conrady", coefficients=tuple(COEFFS))  # type: ignore[arg-type]
    assert camera_distortion(Reporting(COEFFS, "opencv")).model == "opencv"  # type: ignore[union-attr]
    assert camera_distortion(Reporting([0.0] * 5)) is None  # a D435 colour stream often reports zeros
    assert camera_distortion(object()) is None
    with pytest.raises(ValueError, match=r"camera 'wrist' reports distortion .* 5 finite coefficients"):
        camera_distortion(Reporting([0.1, 0.2, 0.0, 0.0]))
    with pytest.raises(ValueError, match="'kannala_brandt4' lens model"):
        camera_distortion(Reporting(COEFFS, "kannala_brandt4"))


def test_a_recording_keeps_its_lens_and_a_malformed_one_is_refused(tmp_path: Path) -> None:
    sample = CalibrationSample(image=np.zeros((8, 8, 3), dtype=np.uint8), T_base_flange=np.eye(4), stamp=0.0)
    lens = LensDistortion(model="opencv", coefficients=tuple(COEFFS))  # type: ignore[arg-type]
    assert load_samples(record_samples(tmp_path / "lens", [sample], distortion=lens)).distortion == lens
    pinhole = record_samples(tmp_path / "pinhole", [sample], distortion=LensDistortion())
    assert not (pinhole / DISTORTION_FILE).exists() and load_samples(pinhole).distortion is None
    (pinhole / DISTORTION_FILE).write_text('{"model": "fisheye", "coefficients": [0, 0, 0, 0, 0]}')
    with pytest.raises(InvalidSampleError, match=r"distortion.json: expected .*'inverse_brown_conrady'"):
        load_samples(pinhole)
