"""The calibration result and its file (YAML or JSON), read by perception, the server and the pick loop.

A file is written only for a result that passed its quality checks, atomically (write, then rename), and
is validated when read: known format and mode, a rigid transform, and matrix and quaternion that agree.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import Field

from calibration import CalibrationFileError, HandEyeMode, QualityCheckError, check_mode, mount_frames
from calibration.board import BoardSpec
from calibration.lens import LensDistortion
from calibration.noise import RobotPoseNoise
from calibration.reports import MethodReport, MotionSummary, RejectedView, ViewReport
from calibration.uncertainty import LeaveOneOut, MountConfidence
from hardware.config import CameraMount, StrictModel
from hardware.transforms import Matrix4, matrix_to_pose, pose_to_matrix, rigidity_error
from hardware.types import CameraIntrinsics

FORMAT = "adqn-hand-eye/1"


class QualityLimits(StrictModel):
    """What a result must satisfy before it is written."""

    max_rms_px: float = Field(default=1.0, gt=0.0)
    max_ci_translation_mm: float = Field(default=2.0, gt=0.0)
    max_ci_rotation_deg: float = Field(default=0.2, gt=0.0)
    max_loo_translation_mm: float = Field(default=3.0, gt=0.0)
    max_loo_rotation_deg: float = Field(default=0.3, gt=0.0)
    require_confidence: bool = True


def _pose_block(T: Matrix4, parent: str, child: str) -> dict[str, Any]:
    position, quat = matrix_to_pose(T)
    return {
        "parent_frame": parent,
        "child_frame": child,
        "matrix": np.asarray(T).tolist(),
        "position": position.tolist(),
        "quat_xyzw": quat.tolist(),
    }


def _read_pose_block(block: dict[str, Any], what: str) -> Matrix4:
    T = np.asarray(block["matrix"], dtype=np.float64)
    problem = rigidity_error(T)
    if problem is not None:
        raise CalibrationFileError(f"{what}: the matrix is not a rigid transform: {problem}")
    from_quat = pose_to_matrix(block["position"], block["quat_xyzw"])
    if not np.allclose(from_quat, T, atol=1e-6):
        raise CalibrationFileError(f"{what}: the matrix and position + quat_xyzw disagree; fix or remove one")
    return T


def _build(cls: Any, data: dict[str, Any]) -> Any:
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


@dataclass(frozen=True)
class HandEyeResult:
    """A hand-eye calibration: the mount ``X``, the board pose ``Y`` and the evidence for them.

    ``X`` is T_flange_cam (eye-in-hand) or T_base_cam (eye-to-hand); ``Y`` is T_base_board or
    T_flange_board. ``failures`` lists the quality checks it failed; a result with failures is not saved.
    ``source`` is ``images`` (board corners: ``rms_px``, ``corner_sigma_px``, ``intrinsics`` and ``board``
    are set) or ``pose pairs`` (the user's own target poses: those four are None). ``distortion`` is the
    lens the corners were undistorted with (None: a pinhole camera), so the file says which images it fits.
    """

    mode: HandEyeMode
    X: Matrix4
    Y: Matrix4
    method: str
    initial_method: str
    rms_px: float | None
    sigma_translation_mm: tuple[float, ...]
    sigma_rotation_deg: tuple[float, ...]
    views: tuple[ViewReport, ...]
    rejected: tuple[RejectedView, ...]
    closed_form: tuple[MethodReport, ...]
    motion: MotionSummary
    intrinsics: CameraIntrinsics | None
    board: BoardSpec | None
    robot_noise: RobotPoseNoise
    corner_sigma_px: float | None
    leave_one_out: LeaveOneOut | None = None
    confidence: MountConfidence | None = None
    target_noise_deg: float = 0.0
    target_noise_mm: float = 0.0
    source: str = "images"
    camera_frame: str = "camera"
    camera_serial: str = ""
    robot_serial: str = ""
    date: str = field(default_factory=lambda: datetime.now(timezone.utc).isoformat(timespec="seconds"))
    failures: tuple[str, ...] = ()
    limits: QualityLimits = field(default_factory=lambda: QualityLimits())
    distortion: LensDistortion | None = None

    @property
    def T(self) -> Matrix4:
        """The calibrated mount: T_flange_cam (eye-in-hand) or T_base_cam (eye-to-hand)."""
        return self.X.copy()

    @property
    def parent_frame(self) -> str:
        """Frame the camera is mounted in (``flange`` or ``base``)."""
        return mount_frames(self.mode).camera_parent

    @property
    def passed(self) -> bool:
        """Whether every quality check passed."""
        return not self.failures

    def T_base_cam(self, T_base_flange: Matrix4 | None = None) -> Matrix4:
        """Camera pose in the base frame (eye-in-hand needs the flange pose at capture time)."""
        if self.mode == "eye_to_hand":
            return self.X.copy()
        if T_base_flange is None:
            raise ValueError("an eye-in-hand camera's base pose needs T_base_flange at capture time")
        return np.asarray(T_base_flange, dtype=np.float64) @ self.X

    def apply_to(self, mount: CameraMount) -> CameraMount:
        """A copy of a configured camera with the calibrated pose and the intrinsics used.

        Raises:
            ValueError: if the camera's mount type does not match the calibration mode.
        """
        expected = "flange" if self.mode == "eye_in_hand" else "fixed"
        if mount.mount != expected:
            raise ValueError(
                f"camera {mount.name!r} is mounted {mount.mount!r} but this is a {self.mode} calibration"
            )
        position, quat = matrix_to_pose(self.X)
        k = self.intrinsics
        if k is None:
            raise ValueError(
                "a calibration from pose pairs carries no intrinsics; configure them on the camera"
            )
        return CameraMount.model_validate(
            {
                **mount.model_dump(),
                "position": tuple(float(v) for v in position),
                "quat_xyzw": tuple(float(v) for v in quat),
                "width": k.width,
                "height": k.height,
                "fx": k.fx,
                "fy": k.fy,
                "cx": k.cx,
                "cy": k.cy,
            }
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain data for YAML/JSON."""
        frames = mount_frames(self.mode)
        data = {
            "format": FORMAT,
            "mode": self.mode,
            "transform": _pose_block(self.X, frames.camera_parent, self.camera_frame),
            # The mount under its own name, for readers that look for it (a fixed camera needs only this).
            ("T_flange_cam" if self.mode == "eye_in_hand" else "T_base_cam"): np.asarray(self.X).tolist(),
            "source": self.source,
            "board_pose": _pose_block(self.Y, frames.board_parent, "board"),
            "method": self.method,
            "initial_method": self.initial_method,
            "date": self.date,
            "residuals": {
                "rms_px": self.rms_px,
                "corner_sigma_px": self.corner_sigma_px,
                "views": [dataclasses.asdict(v) for v in self.views],
                "rejected": [dataclasses.asdict(v) for v in self.rejected],
            },
            "uncertainty": {
                "sigma_translation_mm": list(self.sigma_translation_mm),
                "sigma_rotation_deg": list(self.sigma_rotation_deg),
                "leave_one_out": dataclasses.asdict(self.leave_one_out) if self.leave_one_out else None,
                "confidence": dataclasses.asdict(self.confidence) if self.confidence else None,
                "target_noise": {
                    "rotation_deg": self.target_noise_deg,
                    "translation_mm": self.target_noise_mm,
                },
            },
            "closed_form": [dataclasses.asdict(m) for m in self.closed_form],
            "motion": dataclasses.asdict(self.motion),
            "camera": {
                "serial": self.camera_serial,
                "intrinsics": dataclasses.asdict(self.intrinsics) if self.intrinsics else None,
                "distortion": self.distortion.model_dump() if self.distortion else None,
            },
            "robot": {"serial": self.robot_serial, "pose_noise": self.robot_noise.model_dump()},
            "board": self.board.model_dump() if self.board else None,
            "checks": {
                "passed": self.passed,
                "failures": list(self.failures),
                "limits": self.limits.model_dump(),
            },
        }
        # Round-trip through JSON turns tuples into lists so both writers accept the data.
        return dict(json.loads(json.dumps(data)))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> HandEyeResult:
        """Inverse of ``to_dict``.

        Raises:
            CalibrationFileError: for an unknown format or mode, or an inconsistent transform.
        """
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise CalibrationFileError(f"not a hand-eye calibration file of format {FORMAT!r}")
        try:
            mode = check_mode(data["mode"])
            residuals, uncertainty = data["residuals"], data["uncertainty"]
            loo, ci = uncertainty.get("leave_one_out"), uncertainty.get("confidence")
            noise = uncertainty.get("target_noise") or {"rotation_deg": 0.0, "translation_mm": 0.0}
            intrinsics, board = data["camera"]["intrinsics"], data["board"]
            lens = data["camera"].get("distortion")  # absent in files written before it was recorded
            rms, sigma = residuals["rms_px"], residuals["corner_sigma_px"]
            return cls(
                mode=mode,
                X=_read_pose_block(data["transform"], "transform"),
                Y=_read_pose_block(data["board_pose"], "board_pose"),
                method=data["method"],
                initial_method=data["initial_method"],
                rms_px=None if rms is None else float(rms),
                corner_sigma_px=None if sigma is None else float(sigma),
                sigma_translation_mm=tuple(uncertainty["sigma_translation_mm"]),
                sigma_rotation_deg=tuple(uncertainty["sigma_rotation_deg"]),
                views=tuple(_build(ViewReport, v) for v in residuals["views"]),
                rejected=tuple(_build(RejectedView, v) for v in residuals["rejected"]),
                closed_form=tuple(_build(MethodReport, m) for m in data["closed_form"]),
                motion=_build(MotionSummary, data["motion"]),
                intrinsics=CameraIntrinsics(**intrinsics) if intrinsics else None,
                board=BoardSpec.model_validate(board) if board else None,
                robot_noise=RobotPoseNoise.model_validate(data["robot"]["pose_noise"]),
                leave_one_out=_build(LeaveOneOut, loo) if loo else None,
                confidence=_build(MountConfidence, ci) if ci else None,
                target_noise_deg=float(noise["rotation_deg"]),
                target_noise_mm=float(noise["translation_mm"]),
                source=str(data.get("source", "images")),
                camera_frame=data["transform"]["child_frame"],
                camera_serial=data["camera"]["serial"],
                robot_serial=data["robot"]["serial"],
                date=data["date"],
                failures=tuple(data["checks"]["failures"]),
                limits=QualityLimits.model_validate(data["checks"]["limits"]),
                distortion=LensDistortion.model_validate(lens) if lens else None,
            )
        except (KeyError, TypeError, ValueError) as err:
            raise CalibrationFileError(f"malformed hand-eye calibration file: {err!r}") from err

    def save(self, path: str | Path) -> Path:
        """Write the calibration file (``.yaml``/``.yml`` or ``.json``).

        Raises:
            QualityCheckError: if the result failed its checks (nothing is written).
            ValueError: for another file suffix.
        """
        target = Path(path)
        if self.failures:
            raise QualityCheckError(
                "refusing to write a calibration that failed its checks: " + "; ".join(self.failures)
            )
        if target.suffix == ".json":
            text = json.dumps(self.to_dict(), indent=2)
        elif target.suffix in (".yaml", ".yml"):
            text = yaml.safe_dump(self.to_dict(), sort_keys=False)
        else:
            raise ValueError(f"calibration file must end in .yaml, .yml or .json, got {target.name!r}")
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_name(target.name + ".partial")
        partial.write_text(text)
        os.replace(partial, target)
        return target

    @classmethod
    def load(cls, path: str | Path) -> HandEyeResult:
        """Read a calibration file written by ``save``.

        Raises:
            FileNotFoundError: if it does not exist.
            CalibrationFileError: if it is malformed or inconsistent.
        """
        source = Path(path)
        try:
            data = yaml.safe_load(source.read_text())  # YAML also reads JSON
        except yaml.YAMLError as err:
            raise CalibrationFileError(f"{source}: neither YAML nor JSON: {err}") from err
        return cls.from_dict(data)


def quality_failures(result: HandEyeResult, limits: QualityLimits) -> tuple[str, ...]:
    """The checks ``result`` fails under ``limits``, each as a sentence that says what to do."""
    failures = []
    if result.rms_px is not None and (not np.isfinite(result.rms_px) or result.rms_px > limits.max_rms_px):
        failures.append(
            f"reprojection RMS {result.rms_px:.3f} px exceeds {limits.max_rms_px} px: check the intrinsics, "
            "the board dimensions and that each image was taken with the robot at rest"
        )
    ci = result.confidence
    if ci is None:
        if limits.require_confidence:
            failures.append("no bootstrap confidence interval was computed: run with bootstrap resamples > 0")
    else:
        if ci.translation_mm > limits.max_ci_translation_mm:
            failures.append(
                f"the {ci.level:.0%} translation interval is {ci.translation_mm:.2f} mm "
                f"(limit {limits.max_ci_translation_mm} mm): add poses with larger, more varied rotations"
            )
        if ci.rotation_deg > limits.max_ci_rotation_deg:
            failures.append(
                f"the {ci.level:.0%} rotation interval is {ci.rotation_deg:.3f} deg "
                f"(limit {limits.max_ci_rotation_deg} deg): add poses"
            )
    loo = result.leave_one_out
    if loo is not None and (
        loo.max_translation_mm > limits.max_loo_translation_mm
        or loo.max_rotation_deg > limits.max_loo_rotation_deg
    ):
        view = result.views[loo.most_influential_view]
        failures.append(
            f"leaving out sample {view.index} moves the result by {loo.max_translation_mm:.2f} mm / "
            f"{loo.max_rotation_deg:.3f} deg: retake that sample or add poses"
        )
    return tuple(failures)
