"""Calibrating on a cell: the robot moves, the camera looks, the solver runs (any backend).

Wires :func:`calibration.session.capture_samples` to a :class:`hardware.cell.Cell`: moving to a flange
pose is IK (pinocchio) + a ruckig joint move on the arm, the flange pose is the arm's measured one, and
the image is the calibrated camera's colour frame, its corners undistorted with the lens distortion the
camera reports (``lens.camera_distortion``: a D435's inverse Brown-Conrady). For simulation,
:func:`place_sim_board` lays a textured ChArUco board on the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TypedDict

import numpy as np
from numpy.typing import NDArray

from calibration import DegenerateMotionError, HandEyeMode
from calibration.board import BoardSpec
from calibration.design import predict_planned
from calibration.detect import BoardDetector
from calibration.lens import LensDistortion, camera_distortion
from calibration.pipeline import SolverSettings, calibrate
from calibration.poses import PoseGenerationConfig, generate_poses
from calibration.recording import record_samples
from calibration.result import HandEyeResult
from calibration.session import CaptureReport, capture_samples
from calibration.solve import Progress
from hardware.cell import Cell
from hardware.errors import UnreachablePoseError
from hardware.interfaces import RGBDCamera
from hardware.transforms import Matrix4, invert, make_transform
from hardware.types import CameraIntrinsics

BOARD_PIXELS_PER_SQUARE = 120


@dataclass(frozen=True)
class CellCalibration:
    """What a calibration run on a cell produced."""

    result: HandEyeResult
    capture: CaptureReport
    poses: list[Matrix4]


def place_sim_board(cell: Cell, board: BoardSpec, *, center_xy: tuple[float, float]) -> Matrix4:
    """Lay the board face up on the simulated table, centred at ``center_xy``; returns T_base_board.

    Raises:
        TypeError: if the cell is not simulated.
    """
    from hardware.pybullet.plate import add_textured_plate

    world = getattr(cell, "world", None)
    if world is None:
        raise TypeError("place_sim_board needs a simulated cell (hardware.pybullet)")
    image = board.generate_image(pixels_per_square=BOARD_PIXELS_PER_SQUARE)
    width, height = board.size
    # Face up: board x along base x, board y along base -y, so board z (into the board) points down.
    R = np.diag([1.0, -1.0, -1.0])
    z = cell.config.table_height + 0.0005  # a hair above the table top so the face is never occluded
    T_base_plate = make_transform(R, [center_xy[0], center_xy[1], z])
    add_textured_plate(world.client, image.image, width=width, height=height, T_world_plate=T_base_plate)
    # The board frame's origin is the top-left corner of the squares area, i.e. plate (-w/2, -h/2, 0).
    return T_base_plate @ make_transform(translation=[-width / 2, -height / 2, 0.0])


def run_on_cell(
    cell: Cell,
    *,
    camera: str,
    mode: HandEyeMode,
    board: BoardSpec,
    X_guess: Matrix4,
    Y_guess: Matrix4,
    poses: list[Matrix4] | None = None,
    pose_config: PoseGenerationConfig | None = None,
    settings: SolverSettings | None = None,
    distortion: LensDistortion | None = None,
    record_dir: Path | None = None,
    output: Path | None = None,
    camera_serial: str = "",
    robot_serial: str = "",
    progress: Progress | None = None,
) -> CellCalibration:
    """Move through calibration poses, capture, solve; write ``output`` only if the result passes.

    Args:
        cell: a connected cell.
        camera: name of the camera to calibrate.
        mode: eye_in_hand (camera on the flange) or eye_to_hand (fixed camera, board on the flange).
        board: the target.
        X_guess, Y_guess: nominal mount (T_flange_cam or T_base_cam, from CAD) and rough board pose
            (T_base_board, or T_flange_board for eye-to-hand).
        poses, pose_config: flange poses to visit (generated with ``pose_config`` when None).
        settings: solver settings.
        distortion: the colour images' lens distortion (None: ``lens.camera_distortion`` of the camera).
        record_dir: also save the samples there (with the distortion) for offline solving.
        output: calibration file to write.
        camera_serial, robot_serial: recorded in the file.
        progress: receives a line per step of the solve.
    """
    rig = _CellRig(cell=cell, camera=cell.cameras[camera], T_flange_tcp=cell.model.T_flange_tcp)
    cfg = settings or SolverSettings()
    lens = camera_distortion(rig.camera) if distortion is None else distortion
    poses = _plan(
        rig, poses, mode=mode, board=board, X_guess=X_guess, Y_guess=Y_guess, config=pose_config, cfg=cfg
    )
    capture = rig.capture(poses, board=board, min_corners=cfg.min_corners)
    intrinsics, serials = rig.camera.intrinsics, _serials(camera_serial, robot_serial)
    if record_dir is not None:
        record_samples(record_dir, capture.samples, intrinsics=intrinsics, distortion=lens, **serials)
    if progress is not None and lens is not None and not lens.is_zero:
        progress(f"lens distortion {lens.model} {list(lens.coefficients)} (camera {camera!r})")
    result = calibrate(
        capture.samples,
        mode=mode,
        board=board,
        intrinsics=intrinsics,
        distortion=lens,
        settings=settings,
        camera_frame=camera,
        output=output,
        progress=progress,
        **serials,
    )
    return CellCalibration(result=result, capture=capture, poses=poses)


class _Serials(TypedDict):
    camera_serial: str
    robot_serial: str


def _serials(camera_serial: str, robot_serial: str) -> _Serials:
    return {"camera_serial": camera_serial, "robot_serial": robot_serial}


def _plan(
    rig: _CellRig,
    poses: list[Matrix4] | None,
    *,
    mode: HandEyeMode,
    board: BoardSpec,
    X_guess: Matrix4,
    Y_guess: Matrix4,
    config: PoseGenerationConfig | None,
    cfg: SolverSettings,
) -> list[Matrix4]:
    """The poses to visit (generated when None), screened before the robot moves."""
    if poses is None:
        poses = rig.generate_poses(mode=mode, board=board, X_guess=X_guess, Y_guess=Y_guess, config=config)
    if cfg.screen_design:
        _screen_planned(
            mode, poses, board=board, intrinsics=rig.camera.intrinsics, X=X_guess, Y=Y_guess, cfg=cfg
        )
    return poses


def _screen_planned(
    mode: HandEyeMode,
    poses: list[Matrix4],
    *,
    board: BoardSpec,
    intrinsics: CameraIntrinsics,
    X: Matrix4,
    Y: Matrix4,
    cfg: SolverSettings,
) -> None:
    """Refuse planned poses predicted to miss the limits before the robot moves (see ``design``).

    Raises:
        DegenerateMotionError: naming the rotations to add.
    """
    design = predict_planned(
        mode=mode,
        poses=poses,
        board=board,
        intrinsics=intrinsics,
        X_guess=X,
        Y_guess=Y,
        target_noise=cfg.target_noise.sigma(),
        robot=cfg.robot_noise.sigma(),
        level=cfg.confidence_level,
    )
    problem = design.problem(
        max_translation_mm=cfg.limits.max_ci_translation_mm, max_rotation_deg=cfg.limits.max_ci_rotation_deg
    )
    if problem is not None:
        raise DegenerateMotionError(f"the planned poses were not visited: {problem}")


@dataclass(frozen=True)
class _CellRig:
    """A cell as the capture loop sees it: reachability, moves to flange poses, the flange pose, images."""

    cell: Cell
    camera: RGBDCamera
    T_flange_tcp: Matrix4

    def reachable(self, T_base_flange: Matrix4) -> bool:
        """Whether IK reaches the TCP pose of ``T_base_flange`` from the arm's joints."""
        model = self.cell.model
        return bool(model.is_reachable(T_base_flange @ self.T_flange_tcp, self.cell.arm.joint_positions()))

    def move_to(self, T_base_flange: Matrix4) -> None:
        """IK and a ruckig joint move to ``T_base_flange``, then a pause for the arm to settle."""
        q_now = self.cell.arm.joint_positions()
        q_goal = self.cell.model.ik(T_base_flange @ self.T_flange_tcp, q_now)
        self.cell.arm.execute(self.cell.planner.move_joints(q_now, q_goal))
        self.cell.clock.sleep(0.2)  # let the arm settle before the picture

    def capture_image(self) -> NDArray[np.uint8]:
        """The camera's colour image."""
        return self.camera.capture().color

    def generate_poses(
        self,
        *,
        mode: HandEyeMode,
        board: BoardSpec,
        X_guess: Matrix4,
        Y_guess: Matrix4,
        config: PoseGenerationConfig | None,
    ) -> list[Matrix4]:
        """Calibration poses this cell reaches with the TCP kept clear (see ``poses.generate_poses``)."""
        return generate_poses(
            mode=mode,
            board=board,
            intrinsics=self.camera.intrinsics,
            X_guess=X_guess,
            Y_guess=Y_guess,
            config=config,
            is_reachable=self.reachable,
            extra_points_flange=[self.T_flange_tcp[:3, 3]],
        )

    def capture(self, poses: list[Matrix4], *, board: BoardSpec, min_corners: int) -> CaptureReport:
        """Visit ``poses`` and capture a sample at each (see ``session.capture_samples``)."""
        return capture_samples(
            poses,
            move_to=self.move_to,
            read_flange_pose=self.cell.arm.flange_pose,
            capture_image=self.capture_image,
            now=self.cell.clock.now,
            is_reachable=self.reachable,
            table_height=self.cell.config.table_height,
            points_flange=np.array([[0.0, 0.0, 0.0], self.T_flange_tcp[:3, 3]]),
            detector=BoardDetector(board),
            min_corners=min_corners,
        )


def transform_error(T_estimate: Matrix4, T_true: Matrix4) -> tuple[float, float]:
    """(translation error in mm, rotation error in deg) between two transforms."""
    delta = invert(T_true) @ T_estimate
    angle = np.degrees(np.arccos(np.clip((np.trace(delta[:3, :3]) - 1) / 2, -1.0, 1.0)))
    return float(np.linalg.norm(delta[:3, 3]) * 1000), float(angle)


__all__ = ["CellCalibration", "UnreachablePoseError", "place_sim_board", "run_on_cell", "transform_error"]
