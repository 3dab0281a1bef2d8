"""Closed-form hand-eye solutions (every OpenCV method) and screening of the robot motions.

With ``Y = P_i X B_i`` (see ``calibration``), OpenCV's ``calibrateHandEye`` takes ``P_i`` as
"gripper2base" and ``B_i`` (T_cam_board) as "target2cam" and returns ``X`` as "cam2gripper". Its
``calibrateRobotWorldHandEye`` solves ``A_i X' = Z' B'_i`` with A = world2cam = ``B_i``,
B' = base2gripper = ``P_i^-1``, and returns X' = base2world = ``Y^-1`` and Z' = gripper2cam = ``X^-1``.
For eye-to-hand the same calls receive ``P_i = T_flange_base``, so one code path serves both modes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from calibration import DegenerateMotionError, SolverError, robot_side
from calibration.pose_fit import distances
from calibration.pose_model import PoseViews
from hardware.transforms import Matrix4, invert, make_transform, rigidity_error, rotation_angle

HAND_EYE_METHODS: dict[str, int] = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
ROBOT_WORLD_METHODS: dict[str, int] = {
    "shah": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH,
    "li": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI,
}


@dataclass(frozen=True)
class MotionScreen:
    """What the relative robot motions offer the solver.

    Attributes:
        pairs: number of view pairs.
        informative: pairs whose relative rotation lies between the small and the half-turn limits.
        small: pairs rotating less than the small limit (they carry little rotation information).
        half_turn: pairs rotating close to 180 deg (their rotation axis is ill-defined).
        axis_spread_deg: largest angle between an informative pair's rotation axis and the main axis.
        main_axis: the dominant rotation axis of the informative pairs (unit vector in ``frame``).
        frame: frame the axes are expressed in.
        half_turn_views: views left out of the closed-form solvers so that no half-turn pair remains.
    """

    pairs: int
    informative: int
    small: int
    half_turn: int
    axis_spread_deg: float
    main_axis: NDArray[np.float64]
    frame: str
    half_turn_views: tuple[int, ...]


def check_motion_diversity(
    P: Sequence[Matrix4],
    *,
    frame: str,
    min_rotation_deg: float = 5.0,
    max_rotation_deg: float = 175.0,
    min_axis_spread_deg: float = 10.0,
) -> MotionScreen:
    """Screen the relative motions ``P_i^-1 P_j`` and refuse sets that cannot determine the mount.

    Raises:
        DegenerateMotionError: if no pair rotates enough, or all informative pairs rotate about nearly
            parallel axes; the message says which motion to add.
    """
    n = len(P)
    R = np.stack([np.asarray(T)[:3, :3] for T in P])
    i_idx, j_idx = np.triu_indices(n, k=1)
    rotvec = Rotation.from_matrix(np.einsum("kji,kjl->kil", R[i_idx], R[j_idx])).as_rotvec()
    angle = np.degrees(np.linalg.norm(rotvec, axis=1))
    small, half = angle < min_rotation_deg, angle > max_rotation_deg
    good = ~small & ~half
    largest = float(angle.max()) if angle.size else 0.0
    if not good.any():
        raise DegenerateMotionError(
            f"no pair of the {n} robot poses rotates between {min_rotation_deg:.0f} and "
            f"{max_rotation_deg:.0f} deg relative to another (largest: {largest:.1f} deg); pure "
            "translations cannot determine the camera mount. Add poses tilted by 15-30 deg about two "
            f"different axes of the {frame} frame"
        )
    axes = rotvec[good] / np.radians(angle[good])[:, None]
    _, _, vt = np.linalg.svd(axes, full_matrices=True)
    main = vt[0]
    spread = float(np.degrees(np.arccos(np.clip(np.abs(axes @ main), 0.0, 1.0))).max())
    if spread < min_axis_spread_deg:
        a, b = vt[1], vt[2]
        raise DegenerateMotionError(
            f"all {int(good.sum())} informative motions rotate about nearly the same axis "
            f"({_fmt(main)} in the {frame} frame, within {spread:.1f} deg); rotations about one axis "
            f"leave the mount's translation along it undetermined. Add poses rotated by 15-30 deg about "
            f"an axis perpendicular to it, e.g. {_fmt(a)} or {_fmt(b)}"
        )
    return MotionScreen(
        pairs=int(angle.size),
        informative=int(good.sum()),
        small=int(small.sum()),
        half_turn=int(half.sum()),
        axis_spread_deg=spread,
        main_axis=main,
        frame=frame,
        half_turn_views=_drop_half_turns(n, i_idx[half], j_idx[half]),
    )


def _fmt(v: NDArray[np.float64]) -> str:
    return "(" + ", ".join(f"{x:+.2f}" for x in v) + ")"


def _drop_half_turns(n: int, i_bad: NDArray[np.intp], j_bad: NDArray[np.intp]) -> tuple[int, ...]:
    """Greedily drop the views in most half-turn pairs until none remains."""
    pairs = set(zip(i_bad.tolist(), j_bad.tolist(), strict=True))
    dropped: list[int] = []
    while pairs:
        counts = np.bincount([v for pair in pairs for v in pair], minlength=n)
        worst = int(np.argmax(counts))
        dropped.append(worst)
        pairs = {p for p in pairs if worst not in p}
    return tuple(sorted(dropped))


@dataclass(frozen=True)
class ClosedFormEstimate:
    """One closed-form method's answer.

    Attributes:
        method: OpenCV method name.
        X: the mount, None when the output was not a rigid transform.
        Y: the board pose, None likewise.
        problem: why the answer is unusable, None when it is valid.
        spread_mm: 75th percentile of the translation distance of the views' ``P_i X B_i`` from ``Y``.
        spread_deg: the same of the rotation angle (a wrong X scatters the views' board poses).
    """

    method: str
    X: Matrix4 | None
    Y: Matrix4 | None
    problem: str | None = None
    spread_mm: float = float("nan")
    spread_deg: float = float("nan")

    @property
    def valid(self) -> bool:
        """Whether the method produced a usable transform."""
        return self.problem is None and self.X is not None and self.Y is not None


def mean_transform(transforms: Sequence[Matrix4]) -> Matrix4:
    """Chordal mean of rigid transforms (rotation projected back onto SO(3), translation averaged)."""
    stack = np.stack([np.asarray(T) for T in transforms])
    u, _, vt = np.linalg.svd(stack[:, :3, :3].mean(axis=0))
    R = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    return make_transform(R, stack[:, :3, 3].mean(axis=0))


def validate_transform(T: NDArray[np.float64]) -> str | None:
    """Why a solver output is unusable, or None.

    OpenCV 4.11+ returns the identity instead of raising when Tsai's method breaks down, so an exact
    identity is treated as a failure (a real mount is never exactly at the flange origin).
    """
    problem = rigidity_error(T)
    if problem is not None:
        return problem
    if np.abs(T - np.eye(4)).max() < 1e-9:
        return "the solver returned the identity (OpenCV's silent failure)"
    return None


def _split(Ts: Sequence[Matrix4]) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    return [np.ascontiguousarray(T[:3, :3]) for T in Ts], [np.ascontiguousarray(T[:3, 3:4]) for T in Ts]


def _checked(
    method: str,
    X: Matrix4,
    Y: Matrix4 | None,
    P: Sequence[Matrix4],
    B: Sequence[Matrix4],
    *,
    max_spread_mm: float,
    max_spread_deg: float,
) -> ClosedFormEstimate:
    problem = validate_transform(X) or (validate_transform(Y) if Y is not None else None)
    if problem is not None:
        return ClosedFormEstimate(method, None, None, problem)
    board_poses = [Pi @ X @ Bi for Pi, Bi in zip(P, B, strict=True)]
    Y = mean_transform(board_poses) if Y is None else Y
    # Judged on the 75th percentile, not the largest: a wrong X scatters every view's board pose, while
    # one or two outlier views (which the refinement will drop) must not condemn every method.
    spread_mm = float(np.percentile([np.linalg.norm(T[:3, 3] - Y[:3, 3]) * 1000.0 for T in board_poses], 75))
    spread_deg = float(np.percentile([np.degrees(rotation_angle(T, Y)) for T in board_poses], 75))
    if spread_mm > max_spread_mm or spread_deg > max_spread_deg:
        # Tsai's parametrisation, for one, breaks down for mounts rotated by nearly 180 deg and then
        # returns a rigid but wrong transform; the views' board poses then disagree wildly.
        problem = (
            f"inconsistent with the views: a quarter of their board poses lie more than {spread_mm:.1f} mm "
            f"/ {spread_deg:.2f} deg from the mean (limits {max_spread_mm} mm / {max_spread_deg} deg)"
        )
    return ClosedFormEstimate(method, X, Y, problem, spread_mm, spread_deg)


def closed_form_estimates(
    P: Sequence[Matrix4],
    B: Sequence[Matrix4],
    *,
    max_spread_mm: float = 50.0,
    max_spread_deg: float = 5.0,
) -> list[ClosedFormEstimate]:
    """Every OpenCV closed-form method on the same views, each validated.

    Args:
        P: robot-side poses ``P_i`` (T_base_flange, or T_flange_base for eye-to-hand).
        B: board poses ``B_i`` = T_cam_board of the same views.
        max_spread_mm: an answer whose views put the board further apart than this is rejected.
        max_spread_deg: likewise for rotation.
    """
    R_P, t_P = _split(P)
    R_B, t_B = _split(B)
    R_Pinv, t_Pinv = _split([invert(T) for T in P])
    limits = {"max_spread_mm": max_spread_mm, "max_spread_deg": max_spread_deg}
    estimates = []
    for name, flag in HAND_EYE_METHODS.items():
        try:
            R, t = cv2.calibrateHandEye(R_P, t_P, R_B, t_B, method=flag)
        except cv2.error as err:
            estimates.append(ClosedFormEstimate(name, None, None, f"OpenCV error: {err.msg.strip()}"))
            continue
        estimates.append(_checked(name, make_transform(R, t.reshape(3)), None, P, B, **limits))
    for name, flag in ROBOT_WORLD_METHODS.items():
        try:
            R_w, t_w, R_c, t_c = cv2.calibrateRobotWorldHandEye(R_B, t_B, R_Pinv, t_Pinv, method=flag)
        except cv2.error as err:
            estimates.append(ClosedFormEstimate(name, None, None, f"OpenCV error: {err.msg.strip()}"))
            continue
        Y_inv, X_inv = make_transform(R_w, t_w.reshape(3)), make_transform(R_c, t_c.reshape(3))
        if validate_transform(X_inv) or validate_transform(Y_inv):
            problem = validate_transform(X_inv) or validate_transform(Y_inv)
            estimates.append(ClosedFormEstimate(name, None, None, problem))
            continue
        estimates.append(_checked(name, invert(X_inv), invert(Y_inv), P, B, **limits))
    return estimates


@dataclass(frozen=True)
class ClosedFormChoice:
    """Every closed-form estimate, each one's median Mahalanobis distance over the views, and the best."""

    estimates: list[ClosedFormEstimate]
    median_distance: dict[str, float]
    best: str
    X: Matrix4
    Y: Matrix4


def best_closed_form(views: PoseViews, *, screen: MotionScreen, tau: NDArray[np.float64]) -> ClosedFormChoice:
    """Run every closed form and pick the one whose (X, Y) fits the measured target poses best.

    Views in half-turn pairs (``screen.half_turn_views``) are left out of the closed forms, whose axis
    estimates break down there, but every view counts in the score (its distance under the error model
    at target-pose noise ``tau``).

    Raises:
        SolverError: if no method produced a valid transform.
    """
    keep = [k for k in range(views.n) if k not in screen.half_turn_views]
    keep = keep if len(keep) >= 3 else list(range(views.n))
    P = [robot_side(views.mode, views.flange[k]) for k in keep]
    B = [views.measured[k] for k in keep]
    estimates = closed_form_estimates(P, B)
    median_distance = {}
    for e in estimates:
        if e.X is not None and e.Y is not None:
            median_distance[e.method] = float(np.median(distances(views, e.X, e.Y, tau=tau)))
    valid = [e for e in estimates if e.valid and np.isfinite(median_distance.get(e.method, np.inf))]
    if not valid:
        problems = "; ".join(f"{e.method}: {e.problem}" for e in estimates)
        raise SolverError(f"no closed-form method produced a valid transform ({problems})")
    best = min(valid, key=lambda e: median_distance[e.method])
    if best.X is None or best.Y is None:  # a valid estimate carries both; this keeps the types exact
        raise SolverError(f"{best.method} returned no transform")
    return ClosedFormChoice(
        estimates=estimates, median_distance=median_distance, best=best.method, X=best.X, Y=best.Y
    )
