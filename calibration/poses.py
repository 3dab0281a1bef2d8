"""Robot poses to visit: generated around the board, or read from a poses file.

Generated viewpoints orbit the board centre: the camera looks at it from a distance in a configured range,
tilted about axes that sweep the whole board plane and rolled about its optical axis, so that relative
rotations have well-spread axes. Each candidate is kept only if every board corner lands inside the image
(by the nominal mount), the robot can reach it, and the flange and whatever it carries stay above the table.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, model_validator

from calibration import HandEyeMode, PoseGenerationError, robot_side
from calibration.board import BoardSpec
from calibration.detect import project_points
from calibration.solvers import check_motion_diversity
from hardware.config import StrictModel
from hardware.transforms import (
    Matrix4,
    invert,
    make_transform,
    matrix_to_pose,
    pose_to_matrix,
    rigidity_error,
)
from hardware.types import CameraIntrinsics

IsReachable = Callable[[Matrix4], bool]
"""Whether the arm can reach a flange pose T_base_flange (IK within soft limits, no self-collision)."""


class PoseGenerationConfig(StrictModel):
    """How generated viewpoints are spread (lengths in m, angles in degrees).

    Tilts (about axes in the board plane) reach ``max_tilt_deg``; rolls (about the optical axis) reach
    ``max_roll_deg``. Simulated with D435 intrinsics and the default board, 35 deg tilts, 45 deg rolls and
    0.30-0.50 m gave about 25 % lower rotation uncertainty than 30 deg and 0.35-0.55 m.
    """

    n_poses: int = Field(default=20, ge=3)
    min_distance: float = Field(default=0.30, gt=0.0)
    max_distance: float = Field(default=0.50, gt=0.0)
    max_tilt_deg: float = Field(default=35.0, gt=0.0, le=60.0)
    max_roll_deg: float = Field(default=45.0, ge=0.0, le=90.0)
    image_margin_px: float = Field(default=25.0, ge=0.0)
    table_height: float = 0.0
    min_clearance: float = Field(default=0.05, ge=0.0, description="lowest allowed height above the table, m")
    candidates_per_pose: int = Field(default=30, ge=1)
    seed: int = 0

    @model_validator(mode="after")
    def _ordered(self) -> PoseGenerationConfig:
        if self.min_distance > self.max_distance:
            raise ValueError(f"min_distance ({self.min_distance}) exceeds max_distance ({self.max_distance})")
        return self


def check_pose(
    T_base_flange: Matrix4,
    *,
    is_reachable: IsReachable | None,
    table_height: float,
    min_clearance: float,
    points_flange: NDArray[np.float64],
) -> str | None:
    """Why the arm must not move to ``T_base_flange``, or None if it may.

    Args:
        T_base_flange: target flange pose.
        is_reachable: reachability test (None skips it).
        table_height: table top height in the base frame.
        min_clearance: every point must stay this far above the table.
        points_flange: points fixed to the flange (flange origin, camera, board corners, TCP), K x 3.
    """
    problem = rigidity_error(T_base_flange)
    if problem is not None:
        return f"not a rigid transform: {problem}"
    heights = points_flange @ T_base_flange[2, :3] + T_base_flange[2, 3]
    lowest = float(heights.min())
    if lowest < table_height + min_clearance:
        height = lowest - table_height
        return f"a flange-mounted point would be {height:.3f} m above the table (< {min_clearance})"
    if is_reachable is not None and not is_reachable(T_base_flange):
        return "not reachable"
    return None


def _halton(index: int, base: int) -> float:
    value, fraction = 0.0, 1.0 / base
    while index > 0:
        value += fraction * (index % base)
        index //= base
        fraction /= base
    return value


def _axis_angle(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    x, y, z = axis / np.linalg.norm(axis)
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def viewpoint(board: BoardSpec, *, tilt_x: float, tilt_y: float, roll: float, distance: float) -> Matrix4:
    """T_cam_board of a camera looking at the board centre, tilted (rad) about board x / y and rolled."""
    tilt = np.array([tilt_x, tilt_y, 0.0])
    angle = float(np.linalg.norm(tilt))
    R_tilt = _axis_angle(tilt, angle) if angle > 1e-12 else np.eye(3)
    R_board_cam = R_tilt @ _axis_angle(np.array([0.0, 0.0, 1.0]), roll)
    position = board.center - distance * R_board_cam[:, 2]
    return invert(make_transform(R_board_cam, position))


def generate_poses(
    *,
    mode: HandEyeMode,
    board: BoardSpec,
    intrinsics: CameraIntrinsics,
    X_guess: Matrix4,
    Y_guess: Matrix4,
    config: PoseGenerationConfig | None = None,
    is_reachable: IsReachable | None = None,
    extra_points_flange: ArrayLike | None = None,
) -> list[Matrix4]:
    """Diverse, checked flange poses T_base_flange that keep the board in view.

    Args:
        mode: calibration mode.
        board: the target.
        intrinsics: camera intrinsics (for the in-view test).
        X_guess: nominal mount, T_flange_cam (eye-in-hand) or T_base_cam (eye-to-hand), from CAD.
        Y_guess: rough board pose, T_base_board (eye-in-hand, board on the table) or T_flange_board.
        config: spread and safety settings.
        is_reachable: reachability test of a flange pose (e.g. an IK solve); None skips it.
        extra_points_flange: further flange-fixed points to keep above the table (e.g. the TCP), K x 3.

    Raises:
        PoseGenerationError: if fewer than ``config.n_poses`` candidates pass the checks.
        DegenerateMotionError: if the kept poses do not rotate about non-parallel axes.
    """
    cfg = config or PoseGenerationConfig()
    corners = board.object_points()
    points_flange = _flange_points(mode, corners, X_guess=X_guess, Y_guess=Y_guess, extra=extra_points_flange)
    features, poses, rejections = [], [], {"board out of view": 0}
    for B, feature in _candidates(board, cfg):
        if not _in_view(corners, B, intrinsics, cfg.image_margin_px):
            rejections["board out of view"] += 1
            continue
        T_base_flange = robot_side(mode, Y_guess @ invert(B) @ invert(X_guess))
        problem = check_pose(
            T_base_flange,
            is_reachable=is_reachable,
            table_height=cfg.table_height,
            min_clearance=cfg.min_clearance,
            points_flange=points_flange,
        )
        if problem is not None:
            key = (
                "too close to the table (a flange-mounted point below the clearance)"
                if "table" in problem
                else problem
            )
            rejections[key] = rejections.get(key, 0) + 1
            continue
        features.append(feature)
        poses.append(T_base_flange)
    if len(poses) < cfg.n_poses:
        raise PoseGenerationError(
            f"only {len(poses)} of the {cfg.n_poses} requested poses keep the board in view and pass the "
            f"safety checks (rejected: {rejections}); move the board closer to the robot, widen the distance "
            "range, check the clearance settings or lower n_poses"
        )
    return _select(mode, poses, np.asarray(features), cfg.n_poses)


def _flange_points(
    mode: HandEyeMode,
    corners: NDArray[np.float64],
    *,
    X_guess: Matrix4,
    Y_guess: Matrix4,
    extra: ArrayLike | None,
) -> NDArray[np.float64]:
    """Flange-fixed points to keep above the table, K x 3.

    The flange origin, ``extra``, and the camera (eye-in-hand) or the board corners (eye-to-hand, where the
    board rides on the flange).
    """
    points = [np.zeros(3)] + ([] if extra is None else list(np.asarray(extra, float)))
    if mode == "eye_in_hand":
        points.append(X_guess[:3, 3])
    else:
        points.extend(corners @ Y_guess[:3, :3].T + Y_guess[:3, 3])
    return np.asarray(points, dtype=np.float64).reshape(-1, 3)


def _candidates(board: BoardSpec, cfg: PoseGenerationConfig) -> Iterator[tuple[Matrix4, list[float]]]:
    """Candidate viewpoints T_cam_board, each with its spread features (tilt x, tilt y, roll in deg; cm)."""
    tilt_max, roll_max = np.radians(cfg.max_tilt_deg), np.radians(cfg.max_roll_deg)
    start = 1 + cfg.seed * 9973
    for k in range(start, start + cfg.n_poses * cfg.candidates_per_pose):
        # Tilt vectors fill a disk uniformly (Halton bases 2, 3); roll and distance use bases 5, 7.
        phi, radius = 2 * np.pi * _halton(k, 2), tilt_max * np.sqrt(_halton(k, 3))
        roll = roll_max * (2 * _halton(k, 5) - 1)
        distance = cfg.min_distance + (cfg.max_distance - cfg.min_distance) * _halton(k, 7)
        B = viewpoint(
            board, tilt_x=radius * np.cos(phi), tilt_y=radius * np.sin(phi), roll=roll, distance=distance
        )
        yield (
            B,
            [
                np.degrees(radius * np.cos(phi)),
                np.degrees(radius * np.sin(phi)),
                np.degrees(roll),
                distance * 100,
            ],
        )


def _select(
    mode: HandEyeMode, poses: list[Matrix4], features: NDArray[np.float64], count: int
) -> list[Matrix4]:
    """``count`` well-spread poses in a short visiting order.

    Raises:
        DegenerateMotionError: if they do not rotate about non-parallel axes.
    """
    chosen = _spread_out(features, count)
    # Spread-out selection jumps across the view sphere; visit the poses in a short tour instead.
    selected = [poses[chosen[i]] for i in _short_tour(features[chosen])]
    check_motion_diversity([robot_side(mode, T) for T in selected], frame=_frame(mode))
    return selected


def _frame(mode: HandEyeMode) -> str:
    return "flange" if mode == "eye_in_hand" else "base"


def _in_view(corners: NDArray[np.float64], B: Matrix4, intrinsics: CameraIntrinsics, margin: float) -> bool:
    depth = corners @ B[2, :3] + B[2, 3]
    if depth.min() <= 0.05:
        return False
    uv = project_points(corners, B, intrinsics)
    return bool(
        (uv[:, 0] >= margin).all()
        and (uv[:, 0] <= intrinsics.width - 1 - margin).all()
        and (uv[:, 1] >= margin).all()
        and (uv[:, 1] <= intrinsics.height - 1 - margin).all()
    )


def _spread_out(features: NDArray[np.float64], count: int) -> list[int]:
    """Farthest-point selection, starting from the most frontal view."""
    chosen = [int(np.argmin(np.linalg.norm(features[:, :3], axis=1)))]
    distance = np.linalg.norm(features - features[chosen[0]], axis=1)
    while len(chosen) < count:
        nxt = int(np.argmax(distance))
        chosen.append(nxt)
        distance = np.minimum(distance, np.linalg.norm(features - features[nxt], axis=1))
    return chosen


def _short_tour(features: NDArray[np.float64]) -> list[int]:
    """Nearest-neighbour visiting order, starting from the first (most frontal) view."""
    order, left = [0], set(range(1, features.shape[0]))
    while left:
        here = features[order[-1]]
        nxt = min(left, key=lambda i: float(np.linalg.norm(features[i] - here)))
        order.append(nxt)
        left.remove(nxt)
    return order


def save_poses(path: str | Path, poses: Sequence[Matrix4]) -> None:
    """Write flange poses to a JSON or YAML poses file (position + quaternion xyzw, and the matrix)."""
    entries = []
    for T in poses:
        position, quat = matrix_to_pose(T)
        entries.append({"position": position.tolist(), "quat_xyzw": quat.tolist()})
    data = {"frame": "base", "child_frame": "flange", "poses": entries}
    target = Path(path)
    text = json.dumps(data, indent=2) if target.suffix == ".json" else yaml.safe_dump(data, sort_keys=False)
    target.write_text(text)


def load_poses(path: str | Path) -> list[Matrix4]:
    """Read flange poses T_base_flange from a poses file written by ``save_poses`` (or by hand).

    Each entry has ``position`` and ``quat_xyzw``, or a 4x4 ``T_base_flange``.

    Raises:
        ValueError: if the file is malformed; the message names the entry.
    """
    source = Path(path)
    data = yaml.safe_load(source.read_text())  # YAML is a superset of JSON
    entries = data.get("poses") if isinstance(data, dict) else None
    if not isinstance(entries, list) or not entries:
        raise ValueError(f"{source}: expected a mapping with a non-empty 'poses' list")
    poses = []
    for index, entry in enumerate(entries):
        try:
            if "T_base_flange" in entry:
                T = np.asarray(entry["T_base_flange"], dtype=np.float64)
            else:
                T = pose_to_matrix(entry["position"], entry["quat_xyzw"])
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(
                f"{source}: pose {index} needs 'position' + 'quat_xyzw' or 'T_base_flange' ({err})"
            ) from err
        problem = rigidity_error(T)
        if problem is not None:
            raise ValueError(f"{source}: pose {index} is not a rigid transform: {problem}")
        poses.append(T)
    return poses
