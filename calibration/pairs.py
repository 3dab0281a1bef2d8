"""Pose pairs from the user's own detector: the file format, and their solve.

A pose-pair file (JSON or YAML) holds, per view, the flange pose the robot reported and the target pose
the camera measured, optionally with the measurement's covariance::

    format: adqn-pose-pairs/1
    mode: eye_in_hand            # or eye_to_hand (the CLI's --mode overrides it)
    pairs:
      - T_base_flange: [[r11, r12, r13, x], [r21, r22, r23, y], [r31, r32, r33, z], [0, 0, 0, 1]]
        T_cam_target: [[...], [...], [...], [0, 0, 0, 1]]      # metres
        covariance: [[...6 x 6...]]   # optional: rad^2 (rotation vector) first, then m^2; target frame
        stamp: 12.5                   # optional
      - T_base_flange: {position: [x, y, z], quat_xyzw: [qx, qy, qz, qw]}   # either form, either pose
        T_cam_target: {position: [...], quat_xyzw: [...]}
        sigma: {rotation_deg: 0.1, translation_mm: 0.5}    # optional: a diagonal covariance instead

The covariance describes ``T_cam_target_measured = T_cam_target_true @ exp(e)``, ``e`` = (rotation
vector, translation) in the target frame. Without one, the solve estimates a per-view target-pose noise
from how well the pairs agree (it does so in any case, on top of the covariances given).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml
from numpy.typing import NDArray

from calibration import HandEyeMode, check_mode
from calibration.errors import InvalidSampleError, TooFewViewsError
from calibration.joint import MIN_VIEWS, JointProblem
from calibration.pose_model import PoseViews
from calibration.result import HandEyeResult
from calibration.solve import SolveOptions, ViewSource, solve_and_save, solver_settings
from hardware.transforms import Matrix4, matrix_to_pose, pose_to_matrix, rigidity_error

if TYPE_CHECKING:
    from typing_extensions import Unpack  # typing.Unpack from Python 3.11; read by the type checker only

FORMAT = "adqn-pose-pairs/1"


@dataclass(frozen=True)
class PosePair:
    """One view: the recorded flange pose, the measured target pose and, optionally, its covariance."""

    T_base_flange: Matrix4
    T_cam_target: Matrix4
    covariance: NDArray[np.float64] | None = None
    stamp: float = 0.0


def _pose(value: Any, what: str) -> Matrix4:
    try:
        if isinstance(value, dict):
            T = pose_to_matrix(value["position"], value["quat_xyzw"])
        else:
            T = np.asarray(value, dtype=np.float64)
    except (KeyError, TypeError, ValueError) as err:
        raise InvalidSampleError(
            f"{what}: expected a 4 x 4 matrix or {{position: [x, y, z], quat_xyzw: [qx, qy, qz, qw]}} "
            f"({err!r})"
        ) from err
    problem = rigidity_error(T)
    if problem is not None:
        raise InvalidSampleError(f"{what} is not a rigid transform: {problem}")
    return T


def _covariance(entry: dict[str, Any], what: str) -> NDArray[np.float64] | None:
    if "covariance" in entry and "sigma" in entry:
        raise InvalidSampleError(f"{what}: give 'covariance' or 'sigma', not both")
    if "sigma" in entry:
        try:
            rot, tra = float(entry["sigma"]["rotation_deg"]), float(entry["sigma"]["translation_mm"])
        except (KeyError, TypeError, ValueError) as err:
            raise InvalidSampleError(
                f"{what}: sigma needs rotation_deg and translation_mm ({err!r})"
            ) from err
        if not (rot > 0 and tra > 0 and np.isfinite([rot, tra]).all()):
            raise InvalidSampleError(f"{what}: sigma values must be positive, got {rot} deg / {tra} mm")
        return np.diag([np.radians(rot) ** 2] * 3 + [(tra / 1000.0) ** 2] * 3)
    if "covariance" not in entry:
        return None
    try:
        C = np.asarray(entry["covariance"], dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InvalidSampleError(f"{what}: covariance must be a numeric 6 x 6 matrix ({err!r})") from err
    if C.shape != (6, 6) or not np.isfinite(C).all():
        raise InvalidSampleError(f"{what}: covariance must be a finite 6 x 6 matrix, got shape {C.shape}")
    if not np.allclose(C, C.T, rtol=1e-6, atol=1e-18) or np.linalg.eigvalsh((C + C.T) / 2).min() <= 0:
        raise InvalidSampleError(
            f"{what}: covariance must be symmetric positive definite (rotation rad^2 first, then m^2)"
        )
    return (C + C.T) / 2


def load_pose_pairs(path: str | Path) -> tuple[list[PosePair], HandEyeMode | None]:
    """Read a pose-pair file: the pairs and the mode it names (None if it names none).

    Raises:
        FileNotFoundError: if it does not exist.
        InvalidSampleError: if it is malformed (the message names the entry and what to fix).
    """
    source = Path(path)
    try:
        data = yaml.safe_load(source.read_text())  # YAML also reads JSON
    except yaml.YAMLError as err:
        raise InvalidSampleError(f"{source}: neither YAML nor JSON: {err}") from err
    if not isinstance(data, dict) or data.get("format") != FORMAT or not isinstance(data.get("pairs"), list):
        raise InvalidSampleError(
            f"{source}: not a pose-pair file: expected a mapping with format: {FORMAT} and a 'pairs' list"
        )
    mode = data.get("mode")
    try:
        checked = check_mode(mode) if mode is not None else None
    except ValueError as err:
        raise InvalidSampleError(f"{source}: {err}") from err
    pairs = []
    for index, entry in enumerate(data["pairs"]):
        what = f"{source} pair {index}"
        if not isinstance(entry, dict) or "T_base_flange" not in entry or "T_cam_target" not in entry:
            raise InvalidSampleError(f"{what}: needs T_base_flange and T_cam_target")
        pairs.append(
            PosePair(
                T_base_flange=_pose(entry["T_base_flange"], f"{what}: T_base_flange"),
                T_cam_target=_pose(entry["T_cam_target"], f"{what}: T_cam_target"),
                covariance=_covariance(entry, what),
                stamp=float(entry.get("stamp", index)),
            )
        )
    return pairs, checked


def save_pose_pairs(path: str | Path, pairs: Sequence[PosePair], *, mode: HandEyeMode) -> Path:
    """Write a pose-pair file (``.json``, or YAML for ``.yaml`` / ``.yml``) that ``load_pose_pairs`` reads."""
    entries = []
    for pair in pairs:
        entry: dict[str, Any] = {}
        for name, T in (("T_base_flange", pair.T_base_flange), ("T_cam_target", pair.T_cam_target)):
            position, quat = matrix_to_pose(T)
            entry[name] = {"position": position.tolist(), "quat_xyzw": quat.tolist()}
        if pair.covariance is not None:
            entry["covariance"] = np.asarray(pair.covariance).tolist()
        entry["stamp"] = pair.stamp
        entries.append(entry)
    data = {"format": FORMAT, "mode": check_mode(mode), "pairs": entries}
    target = Path(path)
    text = json.dumps(data, indent=2) if target.suffix == ".json" else yaml.safe_dump(data, sort_keys=False)
    target.write_text(text)
    return target


def solve_pose_pairs(
    pairs: Sequence[PosePair], *, mode: HandEyeMode, **options: Unpack[SolveOptions]
) -> HandEyeResult:
    """Calibrate from pose pairs through the same solve as images (see ``calibration.solve``).

    Args:
        pairs: the views.
        mode: ``eye_in_hand`` (solves T_flange_cam) or ``eye_to_hand`` (solves T_base_cam).
        **options: settings, camera_serial, robot_serial, camera_frame, output, progress
            (see :class:`calibration.solve.SolveOptions`).

    Raises:
        TooFewViewsError: for fewer than 3 pairs.
        DegenerateMotionError, SolverError: see ``calibration.solve.solve_problem``.
        QualityCheckError: if ``output`` is given and the result fails its checks (nothing is written).
    """
    check_mode(mode)
    if len(pairs) < MIN_VIEWS:
        raise TooFewViewsError(f"only {len(pairs)} pose pairs (need {MIN_VIEWS}); record more poses")
    views = PoseViews(
        mode=mode,
        flange=np.stack([p.T_base_flange for p in pairs]),
        measured=np.stack([p.T_cam_target for p in pairs]),
        covariance=np.stack([np.zeros((6, 6)) if p.covariance is None else p.covariance for p in pairs]),
        robot_sigma=solver_settings(options).robot_noise.sigma(),
    )
    source = ViewSource(
        source="pose pairs",
        indices=list(range(len(pairs))),
        stamps=[p.stamp for p in pairs],
        corners=[0] * len(pairs),
        rejected=[],
    )
    return solve_and_save(JointProblem(views=views, corners=None, target_offset=np.eye(4)), source, options)
