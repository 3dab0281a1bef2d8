"""Is this RGB-D frame, with its intrinsics, depth scale and camera pose, one the model can act on?

A frame from a new camera fails silently in ways that still give an answer: a depth scale off by 4x, a
camera pose that ignores the camera's tilt, a table that is not at the model's table height, a camera
that sees only a corner of the workspace. Each leaves a mark on the one surface every cell has - the
table - so the check fits the table plane (RANSAC over the back-projected depth) and compares it with the
table the model was trained on, then looks at what the frame gives the heightmap.

For bring-up without a calibration, :func:`proposed_pose` turns the fitted table into a camera pose
that puts the table at the model's height with the camera above the workspace centre: a starting point,
not a calibration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import OBJECT_HEIGHT, cloud_heightmaps
from adqn.perception.pointcloud import PointCloud, frame_to_points
from hardware.planes import PlaneFit, fit_plane
from hardware.types import RGBDFrame

# The table must lie within these of the model's table: the heightmap's height resolution is a few mm and
# a 2-degree tilt moves the far edge of a 0.45 m workspace by 16 mm.
TABLE_HEIGHT_TOLERANCE = 0.01  # m
TABLE_TILT_TOLERANCE = 2.0  # deg
MIN_COVERAGE = 0.5  # share of the workspace the frame must see
# Depth-scale errors come in the factors cameras and drivers use (0.001 m units read as 0.00025, 1e-4...).
SCALE_FACTORS = (0.1, 0.25, 0.5, 2.0, 4.0, 10.0, 1000.0, 0.001)
PLANE_INLIER = 0.005  # m: RANSAC inlier distance
RANSAC_TRIALS = 300
RANSAC_POINTS = 20_000


@dataclass(frozen=True)
class TablePlane:
    """The dominant plane of a frame: its unit normal (pointing at the camera) and offset, in the base frame.

    Attributes:
        normal: unit normal, base frame, oriented towards the camera.
        height: the plane's z under the camera (m, base frame).
        tilt_deg: angle between the normal and base +z.
        camera_distance: distance from the camera centre to the plane (m).
        inliers: share of the frame's valid points on the plane.
    """

    normal: NDArray[np.float64]
    height: float
    tilt_deg: float
    camera_distance: float
    inliers: float


@dataclass(frozen=True)
class FrameCheck:
    """What :func:`check_frame` found, and what to fix first."""

    valid_depth: float
    median_depth: float
    table: TablePlane | None
    coverage: float
    object_cells: int
    tall_cells: int
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether nothing needs fixing."""
        return not self.problems

    def verdict(self) -> str:
        """One line: OK, or the first thing to fix."""
        return "OK: the frame fits the model's table and workspace" if self.ok else f"FIX: {self.problems[0]}"


@dataclass(frozen=True)
class CameraTable:
    """The dominant plane of a frame's depth as fitted, in the camera frame: it holds for whatever pose
    the frame is given (leveling corrects the pose, not the depth) and for the frame cut to a region of
    interest whose outside has no depth (the crop moves the principal point with the pixels, so the same
    points are drawn). Fitted once, it serves every check of the frame (:func:`camera_table`).

    Attributes:
        fit: the plane of the camera-frame points (normal towards the camera), None where there is none.
    """

    fit: PlaneFit | None

    def in_base(self, T_base_cam: NDArray[np.float64]) -> TablePlane | None:
        """The plane in the base frame of ``T_base_cam``, or None where no plane was found."""
        if self.fit is None:
            return None
        normal, centre = self.fit.normal, self.fit.centroid
        distance = float(centre @ normal)
        R, t = T_base_cam[:3, :3], T_base_cam[:3, 3]
        normal_base = R @ normal
        centre_base = R @ centre + t
        height = _height_below(t, centre_base, normal_base)
        tilt = math.degrees(math.acos(min(1.0, abs(float(normal_base[2])))))
        return TablePlane(
            normal=normal_base,
            height=height,
            tilt_deg=tilt,
            camera_distance=-distance,
            inliers=float(self.fit.inliers.mean()),
        )


def fit_table(frame: RGBDFrame, *, seed: int = 0) -> TablePlane | None:
    """The dominant plane of the frame's depth (:func:`hardware.planes.fit_plane`), or None."""
    return camera_table(frame, seed=seed).in_base(frame.T_base_cam)


def camera_table(frame: RGBDFrame, *, seed: int = 0) -> CameraTable:
    """The dominant plane of the frame's depth, in its camera frame (:class:`CameraTable`)."""
    return fit_camera_points(sample_camera_points(frame, seed=seed), seed=seed)


def fit_camera_points(points_cam: NDArray[np.float64], *, seed: int = 0) -> CameraTable:
    """:func:`camera_table` of camera-frame points already drawn (:func:`sample_camera_points`), for a
    caller that looks at the same points again."""
    if len(points_cam) < 100:
        return CameraTable(None)
    # Oriented from the plane towards the camera (the origin of its frame).
    camera = np.zeros(3)
    return CameraTable(
        fit_plane(points_cam, threshold=PLANE_INLIER, trials=RANSAC_TRIALS, seed=seed, towards=camera)
    )


def check_frame(frame: RGBDFrame, spec: HeightmapSpec, *, fitted: CameraTable | None = None) -> FrameCheck:
    """Check one frame against the model's heightmap grid (table height, workspace, height range).

    Args:
        frame: the view, with its pose.
        spec: the model's grid.
        fitted: the frame's table as already fitted (:func:`camera_table` with seed 0, as leveling does),
            so it is not fitted again; None: fitted here.
    """
    depth = frame.depth
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(depth) & (depth > 0)
    median = float(np.median(depth[valid])) if valid.any() else 0.0
    table = (fitted if fitted is not None else camera_table(frame)).in_base(frame.T_base_cam)
    cloud = PointCloud(*frame_to_points(frame))  # once, for the heightmap and the tall cells
    heightmaps = cloud_heightmaps(cloud, spec)
    object_cells = int((heightmaps.valid & (heightmaps.depth > OBJECT_HEIGHT)).sum())
    tall_cells = _tall_cells(cloud.points, spec)
    problems = _problems(frame, spec, valid, table, heightmaps.coverage, tall_cells)
    return FrameCheck(
        valid_depth=float(valid.mean()),
        median_depth=median,
        table=table,
        coverage=heightmaps.coverage,
        object_cells=object_cells,
        tall_cells=tall_cells,
        problems=problems,
    )


def proposed_pose(frame: RGBDFrame, spec: HeightmapSpec, table: TablePlane) -> NDArray[np.float64]:
    """A T_base_cam that puts the fitted table level at the model's table height, the camera's optical
    axis through the workspace centre. For bring-up only, not a calibration: the yaw is a guess that keeps
    the image's rows along base -x, as the cell's overhead camera has them."""
    up = frame.T_base_cam[:3, :3].T @ table.normal  # base +z (the table's normal) in the camera frame
    reference = np.array([0.0, -1.0, 0.0]) if abs(up[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x_axis = reference - (reference @ up) * up
    x_axis /= np.linalg.norm(x_axis)
    # Rows: the base axes in the camera frame, so this maps camera vectors to base vectors.
    R_base_cam = np.stack([x_axis, np.cross(up, x_axis), up])
    optical_axis = R_base_cam[:, 2]
    along = table.camera_distance / max(1e-6, -float(optical_axis[2]))
    centre = np.array([(spec.x_min + spec.x_max) / 2, (spec.y_min + spec.y_max) / 2, spec.table_height])
    T = np.eye(4)
    T[:3, :3] = R_base_cam
    T[:3, 3] = centre - along * optical_axis
    return T


def _height_below(
    camera: NDArray[np.float64], point: NDArray[np.float64], normal: NDArray[np.float64]
) -> float:
    """z of the plane through ``point`` with ``normal`` (base frame) straight below ``camera``."""
    if abs(normal[2]) < 1e-6:
        return float("nan")
    return float(
        point[2] - (normal[0] * (camera[0] - point[0]) + normal[1] * (camera[1] - point[1])) / normal[2]
    )


def sample_camera_points(
    frame: RGBDFrame, *, seed: int = 0, most: int = RANSAC_POINTS
) -> NDArray[np.float64]:
    """At most ``most`` valid depth pixels, drawn at random from ``seed``, back-projected into the camera
    frame (N x 3, m)."""
    rng = np.random.default_rng(seed)
    K = frame.intrinsics
    depth = frame.depth
    with np.errstate(invalid="ignore"):
        rows, cols = np.nonzero(np.isfinite(depth) & (depth > 0))
    if len(rows) > most:  # draw pixels before back-projecting: the fit needs no more
        keep = rng.choice(len(rows), size=most, replace=False)
        rows, cols = rows[keep], cols[keep]
    z = depth[rows, cols].astype(np.float64)
    return np.stack([(cols - K.cx) * z / K.fx, (rows - K.cy) * z / K.fy, z], axis=1)


def _tall_cells(points: NDArray[np.float64], spec: HeightmapSpec) -> int:
    """Workspace cells whose observed surface stands above the heightmap's height range (an arm, a wall)."""
    inside = (
        (points[:, 0] >= spec.x_min)
        & (points[:, 0] < spec.x_max)
        & (points[:, 1] >= spec.y_min)
        & (points[:, 1] < spec.y_max)
        & (points[:, 2] > spec.table_height + spec.max_height)
    )
    cells = np.floor((points[inside, :2] - [spec.x_min, spec.y_min]) / spec.resolution).astype(np.int64)
    return len(np.unique(cells, axis=0))


def _problems(
    frame: RGBDFrame,
    spec: HeightmapSpec,
    valid: NDArray[np.bool_],
    table: TablePlane | None,
    coverage: float,
    tall_cells: int,
) -> list[str]:
    problems = []
    if valid.mean() < 0.05:
        problems.append(f"only {valid.mean():.0%} of the depth pixels are valid: is the depth image empty?")
        return problems
    if table is None or table.inliers < 0.2:
        problems.append("no table plane found in the depth: the camera must see the table around the objects")
        return problems
    if table.tilt_deg > TABLE_TILT_TOLERANCE:
        problems.append(
            f"the table is tilted {table.tilt_deg:.1f} deg in the base frame: T_base_cam's rotation is off "
            "(a camera that is tilted needs its tilt in the pose)"
        )
    offset = table.height - spec.table_height
    if abs(offset) > TABLE_HEIGHT_TOLERANCE and table.tilt_deg <= TABLE_TILT_TOLERANCE:
        camera_height = float(frame.T_base_cam[2, 3]) - spec.table_height
        factor = camera_height / table.camera_distance if table.camera_distance > 0 else float("nan")
        scale = _round_factor(factor)
        if scale is not None:
            problems.append(
                f"the table appears at z = {table.height:.3f} m, not {spec.table_height:.3f} m: depth_scale "
                f"looks {scale:g}x too {'small' if scale > 1 else 'large'} (multiply it by {scale:g})"
            )
        else:
            problems.append(
                f"the table appears at z = {table.height:.3f} m but the model's table is at "
                f"{spec.table_height:.3f} m: set the cell's table height, or move T_base_cam's z by "
                f"{-offset:+.3f} m"
            )
    if tall_cells > 20:
        problems.append(
            f"{tall_cells} workspace cells see something over {spec.max_height:.2f} m above the table (the "
            "robot's own arm or base?): keep it out of view or mask it with a region of interest"
        )
    if coverage < MIN_COVERAGE:
        problems.append(
            f"the frame covers {coverage:.0%} of the workspace (need {MIN_COVERAGE:.0%}): point the camera "
            "at the workspace or check T_base_cam's position"
        )
    return problems


def _round_factor(factor: float) -> float | None:
    """The depth-scale factor ``factor`` is near, if it is near one a driver would produce."""
    if not math.isfinite(factor) or factor <= 0:
        return None
    for candidate in SCALE_FACTORS:
        if abs(math.log(factor / candidate)) < 0.05:
            return candidate
    return None
