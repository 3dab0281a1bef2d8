"""Synthetic hand-eye data with known ground truth: rendered board images and projected corners.

Images go through the same detection path as real captures (the board picture is warped by the exact
homography of the camera pose, rendered supersampled and box-filtered so edges are anti-aliased, then
blurred and given sensor noise). Projected corners skip detection for fast solver tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from calibration import HandEyeMode, check_mode, robot_side
from calibration.board import BoardImage, BoardSpec
from calibration.detect import BoardDetection, project_points
from calibration.lens import LensDistortion, distort
from calibration.lie import adjoints
from calibration.pairs import PosePair
from calibration.poses import PoseGenerationConfig, generate_poses
from calibration.samples import BoardObservation, CalibrationSample
from hardware.transforms import Matrix4, invert, make_transform
from hardware.types import CameraIntrinsics


def d435_intrinsics() -> CameraIntrinsics:
    """Typical factory intrinsics of a D435 colour stream at 640 x 480 (no distortion)."""
    return CameraIntrinsics(width=640, height=480, fx=610.0, fy=609.0, cx=318.0, cy=243.0)


def exp_se3(twist: NDArray[np.float64]) -> Matrix4:
    """Rigid transform of a small motion (rotation vector rx, ry, rz in rad, translation x, y, z in m)."""
    return make_transform(cv2.Rodrigues(np.asarray(twist[:3], dtype=np.float64))[0], twist[3:6])


def perturb_pose(
    T: Matrix4, *, translation_sigma: float, rotation_sigma: float, rng: np.random.Generator
) -> Matrix4:
    """``T`` moved by Gaussian noise in its own frame (sigmas in m and rad per axis)."""
    twist = np.concatenate([rng.normal(0.0, rotation_sigma, 3), rng.normal(0.0, translation_sigma, 3)])
    return T @ exp_se3(twist)


@dataclass(frozen=True)
class HandEyeScenario:
    """A simulated cell with known mount ``X`` and board pose ``Y`` (see ``calibration`` for the relation).

    Attributes:
        mode: calibration mode.
        X: true T_flange_cam (eye-in-hand) or T_base_cam (eye-to-hand).
        Y: true T_base_board (eye-in-hand) or T_flange_board (eye-to-hand).
        board: the target.
        intrinsics: camera intrinsics.
    """

    mode: HandEyeMode
    X: Matrix4
    Y: Matrix4
    board: BoardSpec = field(default_factory=lambda: BoardSpec())
    intrinsics: CameraIntrinsics = field(default_factory=d435_intrinsics)

    def T_cam_board(self, T_base_flange: Matrix4) -> Matrix4:
        """Board pose in the camera at a true flange pose: B = X^-1 P^-1 Y."""
        return invert(self.X) @ invert(robot_side(self.mode, T_base_flange)) @ self.Y


def eye_in_hand_scenario(board: BoardSpec | None = None) -> HandEyeScenario:
    """The wrist D435 of the default cell (a few mm and a degree off its CAD mount) over a table board."""
    X = make_transform(cv2.Rodrigues(np.array([0.012, -0.008, 1.5708]))[0], [0.0612, -0.0031, 0.0418])
    # Board flat on the table, printed face up (its z axis points into the table).
    Y = make_transform(cv2.Rodrigues(np.array([np.pi, 0.0, 0.0]))[0] @ _rot_z(0.3), [0.45, -0.12, 0.0])
    return HandEyeScenario(mode="eye_in_hand", X=X, Y=Y, board=board or BoardSpec())


def eye_to_hand_scenario(board: BoardSpec | None = None) -> HandEyeScenario:
    """A fixed camera at 45 deg elevation looking at the workspace; the board on the flange face."""
    eye = np.array([0.584, -0.55, 0.55])
    z = np.array([0.584, 0.0, 0.0]) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, -1.0])
    x /= np.linalg.norm(x)
    X = make_transform(np.column_stack([x, np.cross(z, x), z]), eye)
    # Board face looks along the flange z axis, 1 cm in front of the flange, offset from its axis.
    Y = make_transform(cv2.Rodrigues(np.array([np.pi, 0.0, 0.0]))[0], [-0.13, 0.09, 0.012])
    return HandEyeScenario(mode=check_mode("eye_to_hand"), X=X, Y=Y, board=board or BoardSpec())


def rizon4_workspace_sphere(T_base_flange: Matrix4) -> bool:
    """Reachability stand-in: the flange inside the Rizon 4's published workspace sphere (radius 0.89 m
    about z = 0.365 m), shrunk by 4 cm so that orientations near the boundary are not assumed reachable."""
    return bool(np.linalg.norm(np.asarray(T_base_flange)[:3, 3] - [0.0, 0.0, 0.365]) < 0.85)


def scenario_poses(
    scenario: HandEyeScenario, *, n_poses: int = 20, seed: int = 0, max_angle_deg: float | None = None
) -> list[Matrix4]:
    """Generated flange poses for ``scenario``, planned from a nominal mount and board pose that are
    off the truth by about 1 cm and 2 deg (as CAD values and a hand-placed board would be).

    ``max_angle_deg`` limits tilts and rolls (a narrow motion design); None keeps the generator's.
    """
    offset = exp_se3(np.array([0.02, -0.015, 0.025, 0.008, -0.006, 0.005]))
    config = PoseGenerationConfig(n_poses=n_poses, seed=seed)
    if max_angle_deg is not None:
        config = config.model_copy(update={"max_tilt_deg": max_angle_deg, "max_roll_deg": max_angle_deg})
    return generate_poses(
        mode=scenario.mode,
        board=scenario.board,
        intrinsics=scenario.intrinsics,
        X_guess=scenario.X @ offset,
        Y_guess=scenario.Y @ offset,
        config=config,
        is_reachable=rizon4_workspace_sphere,
    )


def target_pose_noise(
    T_cam_board: Matrix4, board: BoardSpec, sigma: tuple[float, float], rng: np.random.Generator
) -> Matrix4:
    """``T_cam_board`` moved by Gaussian noise (rad, m per axis) about the board centre."""
    if sigma == (0.0, 0.0):
        return T_cam_board
    centre = make_transform(translation=board.center)
    twist = np.concatenate([rng.normal(0.0, sigma[0], 3), rng.normal(0.0, sigma[1], 3)])
    return T_cam_board @ centre @ exp_se3(twist) @ invert(centre)


def _rot_z(angle: float) -> NDArray[np.float64]:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def project_board(
    board: BoardSpec,
    T_cam_board: Matrix4,
    intrinsics: CameraIntrinsics,
    *,
    noise_px: float,
    rng: np.random.Generator,
    distortion: LensDistortion | None = None,
) -> BoardDetection:
    """The corners the camera sees (in front of it and inside the image) with Gaussian pixel noise,
    through the lens ``distortion`` if given."""
    obj = board.object_points()
    depth = obj @ T_cam_board[2, :3] + T_cam_board[2, 3]
    uv = project_points(obj, T_cam_board, intrinsics)
    if distortion is not None:
        uv = distort(uv, intrinsics, distortion)
    uv = uv + rng.normal(0.0, noise_px, (obj.shape[0], 2))
    inside = (
        (depth > 0.05)
        & (uv[:, 0] >= 0)
        & (uv[:, 0] <= intrinsics.width - 1)
        & (uv[:, 1] >= 0)
        & (uv[:, 1] <= intrinsics.height - 1)
    )
    ids = np.flatnonzero(inside).astype(np.int64)
    return BoardDetection(ids=ids, image_points=uv[ids], object_points=obj[ids])


@lru_cache(maxsize=8)
def _board_picture(board: BoardSpec, pixels_per_square: int) -> BoardImage:
    return board.generate_image(pixels_per_square=pixels_per_square, margin_px=pixels_per_square)


def render_board(
    board: BoardSpec,
    T_cam_board: Matrix4,
    intrinsics: CameraIntrinsics,
    *,
    rng: np.random.Generator,
    supersample: int = 3,
    blur_sigma_px: float = 0.6,
    noise_std: float = 2.0,
    background: int = 110,
) -> NDArray[np.uint8]:
    """An RGB image of the board (with a one-square white paper margin) seen from ``T_cam_board``.

    Args:
        board: the target.
        T_cam_board: board pose in the camera optical frame.
        intrinsics: pinhole intrinsics of the output image.
        rng: noise source.
        supersample: render at this multiple of the resolution, then box-filter down (anti-aliasing).
        blur_sigma_px: Gaussian optical blur in output pixels.
        noise_std: sensor noise standard deviation in grey levels.
        background: grey level of the scene around the board.
    """
    picture = _board_picture(board, 160)
    s = supersample
    # Pixel centres of the fine image: u_fine = s * u + (s - 1) / 2, so box filtering lands on u.
    K_fine = np.array(
        [
            [intrinsics.fx * s, 0.0, intrinsics.cx * s + (s - 1) / 2],
            [0.0, intrinsics.fy * s, intrinsics.cy * s + (s - 1) / 2],
            [0.0, 0.0, 1.0],
        ]
    )
    plane = np.column_stack([T_cam_board[:3, 0], T_cam_board[:3, 1], T_cam_board[:3, 3]])
    H = K_fine @ plane @ picture.pixel_to_board()
    size = (intrinsics.width * s, intrinsics.height * s)
    fine = cv2.warpPerspective(
        picture.image, H, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=background
    )
    image = cv2.resize(fine, (intrinsics.width, intrinsics.height), interpolation=cv2.INTER_AREA)
    signal = np.asarray(image, dtype=np.float64)
    if blur_sigma_px > 0:
        signal = np.asarray(cv2.GaussianBlur(signal, (0, 0), blur_sigma_px), dtype=np.float64)
    signal = signal + rng.normal(0.0, noise_std, signal.shape)
    gray = np.clip(np.rint(signal), 0, 255).astype(np.uint8)
    return np.repeat(gray[:, :, None], 3, axis=2)


def make_observations(
    scenario: HandEyeScenario,
    poses: list[Matrix4],
    *,
    corner_noise_px: float,
    translation_sigma: float,
    rotation_sigma: float,
    rng: np.random.Generator,
    target_sigma: tuple[float, float] = (0.0, 0.0),
    distortion: LensDistortion | None = None,
) -> list[BoardObservation]:
    """Projected-corner observations at true flange ``poses``; the recorded flange poses carry noise.

    ``target_sigma`` (rad, m per axis) moves the board each view sees as a whole, about its centre (a
    detection at distance, blur, a slightly bent board: errors the corners of one view share).
    """
    observations = []
    for index, T_true in enumerate(poses):
        detection = project_board(
            scenario.board,
            target_pose_noise(scenario.T_cam_board(T_true), scenario.board, target_sigma, rng),
            scenario.intrinsics,
            noise_px=corner_noise_px,
            rng=rng,
            distortion=distortion,
        )
        measured = perturb_pose(
            T_true, translation_sigma=translation_sigma, rotation_sigma=rotation_sigma, rng=rng
        )
        observations.append(BoardObservation(T_base_flange=measured, detection=detection, stamp=float(index)))
    return observations


def make_samples(
    scenario: HandEyeScenario,
    poses: list[Matrix4],
    *,
    translation_sigma: float,
    rotation_sigma: float,
    rng: np.random.Generator,
) -> list[CalibrationSample]:
    """Rendered-image samples at true flange ``poses``; the recorded flange poses carry noise."""
    samples = []
    for index, T_true in enumerate(poses):
        image = render_board(scenario.board, scenario.T_cam_board(T_true), scenario.intrinsics, rng=rng)
        measured = perturb_pose(
            T_true, translation_sigma=translation_sigma, rotation_sigma=rotation_sigma, rng=rng
        )
        samples.append(CalibrationSample(image=image, T_base_flange=measured, stamp=float(index)))
    return samples


def make_pose_pairs(
    scenario: HandEyeScenario,
    poses: list[Matrix4],
    *,
    target_sigma: tuple[float, float],
    translation_sigma: float,
    rotation_sigma: float,
    rng: np.random.Generator,
    with_covariance: bool = True,
) -> list[PosePair]:
    """Pose pairs as a user's own detector would give them: T_cam_board with per-view noise about the
    board centre (``target_sigma``, rad and m per axis) and, if asked, that noise's covariance."""
    centre = make_transform(translation=scenario.board.center)
    Ad = adjoints(centre[None])[0]  # B Tc exp(e) Tc^-1 = B exp(Ad(Tc) e)
    sigma = np.repeat(np.asarray(target_sigma, dtype=np.float64), 3)
    covariance = Ad @ np.diag(sigma**2) @ Ad.T if with_covariance else None
    pairs = []
    for index, T_true in enumerate(poses):
        B = target_pose_noise(scenario.T_cam_board(T_true), scenario.board, target_sigma, rng)
        measured = perturb_pose(
            T_true, translation_sigma=translation_sigma, rotation_sigma=rotation_sigma, rng=rng
        )
        pairs.append(
            PosePair(T_base_flange=measured, T_cam_target=B, covariance=covariance, stamp=float(index))
        )
    return pairs
