"""Samples on disk for an offline solve: ``record_samples`` writes a directory, ``load_samples`` reads it.

Layout: ``sample_NNN.png`` images, ``poses.json`` (flange pose and stamp of each, the serials) and, where
known, ``intrinsics.json`` and ``distortion.json`` (the lens distortion the camera reported: an offline
solve of the recording then undistorts the corners as the live one did).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from calibration import HandEyeMode
from calibration.board import BoardSpec
from calibration.errors import InvalidSampleError
from calibration.lens import LensDistortion
from calibration.pipeline import SolverSettings, calibrate
from calibration.result import HandEyeResult
from calibration.samples import CalibrationSample, pose_problem
from calibration.solve import Progress
from hardware.transforms import matrix_to_pose
from hardware.types import CameraIntrinsics


@dataclass(frozen=True)
class RecordedSamples:
    """Samples read back from a recording directory, with what was recorded alongside them."""

    samples: list[CalibrationSample]
    intrinsics: CameraIntrinsics | None
    camera_serial: str = ""
    robot_serial: str = ""
    distortion: LensDistortion | None = None


POSES_FILE = "poses.json"
INTRINSICS_FILE = "intrinsics.json"
DISTORTION_FILE = "distortion.json"


def record_samples(
    directory: str | Path,
    samples: Sequence[CalibrationSample],
    *,
    intrinsics: CameraIntrinsics | None = None,
    distortion: LensDistortion | None = None,
    camera_serial: str = "",
    robot_serial: str = "",
    overwrite: bool = False,
) -> Path:
    """Write samples for an offline solve: ``sample_NNN.png`` images, ``poses.json``, ``intrinsics.json``
    and, for a distorted lens, ``distortion.json``.

    Raises:
        FileExistsError: if the directory already holds a recording and ``overwrite`` is False.
    """
    root = Path(directory)
    root.mkdir(parents=True, exist_ok=True)
    if (root / POSES_FILE).exists() and not overwrite:
        raise FileExistsError(
            f"{root} already holds a recording; pass overwrite=True or choose a new directory"
        )
    entries = []
    for index, sample in enumerate(samples):
        name = f"sample_{index:03d}.png"
        image = sample.image if sample.image.ndim == 2 else cv2.cvtColor(sample.image, cv2.COLOR_RGB2BGR)
        if not cv2.imwrite(str(root / name), image):
            raise OSError(f"could not write {root / name}")
        position, quat = matrix_to_pose(sample.T_base_flange)
        entries.append(
            {
                "image": name,
                "stamp": sample.stamp,
                "T_base_flange": np.asarray(sample.T_base_flange).tolist(),
                "position": position.tolist(),
                "quat_xyzw": quat.tolist(),
            }
        )
    meta = {"camera_serial": camera_serial, "robot_serial": robot_serial, "samples": entries}
    (root / POSES_FILE).write_text(json.dumps(meta, indent=2))
    if intrinsics is not None:
        (root / INTRINSICS_FILE).write_text(json.dumps(dataclasses.asdict(intrinsics), indent=2))
    if distortion is not None and not distortion.is_zero:
        (root / DISTORTION_FILE).write_text(distortion.model_dump_json(indent=2))
    return root


def load_samples(directory: str | Path) -> RecordedSamples:
    """Read a directory written by ``record_samples``.

    Raises:
        InvalidSampleError: if ``poses.json`` or an image is missing or malformed, or a pose is not rigid
            (the message names the entry).
    """
    root = Path(directory)
    poses_path = root / POSES_FILE
    if not poses_path.is_file():
        raise InvalidSampleError(f"{root} holds no {POSES_FILE}; record samples with record_samples first")
    try:
        meta = json.loads(poses_path.read_text())
        entries = meta["samples"]
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise InvalidSampleError(
            f"{poses_path}: expected a JSON object with a 'samples' list ({err})"
        ) from err
    samples = []
    for index, entry in enumerate(entries):
        what = f"{poses_path} entry {index}"
        try:
            image_path, T = root / entry["image"], np.asarray(entry["T_base_flange"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as err:
            raise InvalidSampleError(f"{what}: needs 'image' and a 4x4 'T_base_flange' ({err})") from err
        raw = cv2.imread(str(image_path), cv2.IMREAD_UNCHANGED)
        if raw is None or raw.dtype != np.uint8:
            raise InvalidSampleError(f"{what}: cannot read {image_path} as an 8-bit image")
        image = np.asarray(cv2.cvtColor(raw, cv2.COLOR_BGR2RGB) if raw.ndim == 3 else raw, dtype=np.uint8)
        pose_problem(T, f"{what}: T_base_flange")
        samples.append(
            CalibrationSample(image=image, T_base_flange=T, stamp=float(entry.get("stamp", index)))
        )
    intrinsics = None
    if (root / INTRINSICS_FILE).is_file():
        try:
            intrinsics = CameraIntrinsics(**json.loads((root / INTRINSICS_FILE).read_text()))
        except (json.JSONDecodeError, TypeError, ValueError) as err:
            raise InvalidSampleError(f"{root / INTRINSICS_FILE}: malformed intrinsics ({err})") from err
    return RecordedSamples(
        samples=samples,
        intrinsics=intrinsics,
        camera_serial=str(meta.get("camera_serial", "")),
        robot_serial=str(meta.get("robot_serial", "")),
        distortion=_load_distortion(root / DISTORTION_FILE),
    )


def _load_distortion(path: Path) -> LensDistortion | None:
    if not path.is_file():
        return None
    try:
        return LensDistortion.model_validate_json(path.read_text())
    except ValueError as err:  # pydantic's ValidationError is a ValueError
        raise InvalidSampleError(
            f"{path}: expected {{'model': 'opencv' or 'inverse_brown_conrady', 'coefficients': "
            f"5 numbers}} ({err})"
        ) from err


def calibrate_recording(
    directory: str | Path,
    *,
    mode: HandEyeMode,
    board: BoardSpec,
    intrinsics: CameraIntrinsics | None = None,
    settings: SolverSettings | None = None,
    distortion: LensDistortion | None = None,
    camera_frame: str = "camera",
    output: str | Path | None = None,
    progress: Progress | None = None,
) -> HandEyeResult:
    """Solve a directory written by ``record_samples`` (offline calibration).

    Args:
        directory: the recording.
        mode: calibration mode.
        board: the target.
        intrinsics: overrides the recorded ``intrinsics.json``.
        settings: thresholds and options.
        distortion: lens distortion of the images (None: the recorded ``distortion.json``, else pinhole).
        camera_frame: name of the camera optical frame in the file.
        output: calibration file to write if the result passes its checks.
        progress: receives a line per step.

    Raises:
        InvalidSampleError: if the recording is malformed or has no intrinsics and none are given.
        CalibrationError: any refusal of ``calibrate``.
    """
    recorded = load_samples(directory)
    chosen = intrinsics or recorded.intrinsics
    if chosen is None:
        raise InvalidSampleError(f"{directory} has no {INTRINSICS_FILE}; pass the camera intrinsics")
    return calibrate(
        recorded.samples,
        mode=mode,
        board=board,
        intrinsics=chosen,
        settings=settings,
        camera_serial=recorded.camera_serial,
        robot_serial=recorded.robot_serial,
        distortion=recorded.distortion if distortion is None else distortion,
        camera_frame=camera_frame,
        output=output,
        progress=progress,
    )
