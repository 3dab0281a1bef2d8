"""Level each view on the table before fusion: correct a believed camera pose by what its own table says.

A calibration that is off by a degree tilts the table each camera sees in its own direction, and the fused
heightmap then shows clutter where the table is bare. Every frame carries the evidence: the table is the
dominant plane of its depth, and it is level at the heightmap's table height. Leveling fits that plane once
per frame (:func:`adqn.perception.frame_check.fit_camera_points`) and corrects the believed pose by the
smallest rotation about the camera centre that turns the fitted normal onto base +z, and by the height that
puts the plane at the table height. A plane says nothing about yaw or x / y: those stay as believed.

A correction is applied only where it can be trusted; otherwise the view keeps its believed pose and its
:class:`ViewLeveling` says why:

- enough of the view's points lie on the plane (``min_inliers``), so the plane is the view's surface and
  not a patch of it;
- the rotation and the height change are within what a calibration error is (``max_tilt_deg``,
  ``max_height_mm``); a larger one is a wrong pose or a plane that is not the table;
- after the correction few of the view's workspace points lie under the plane (``max_below``): the plane
  the fit found is the lowest surface, not the top of a box with the table visible around it.

What it cannot tell apart: a flat surface only about a centimetre above the table that fills most of a
view (a board, a big thin lid). The fit's 5 mm band then spans both it and the table, and a plane tilted
about a degree between them holds the most points; on the simulated cell a 60 x 45 cm box 8-12 mm high
is leveled onto by up to 1.4 deg and 11 mm, while from 16 mm up it is refused.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from adqn.perception.frame_check import (
    PLANE_INLIER,
    CameraTable,
    TablePlane,
    fit_camera_points,
    sample_camera_points,
)
from adqn.perception.grid import HeightmapSpec
from hardware.types import RGBDFrame

# Points this far under the leveled table are not table (the RANSAC band is +-PLANE_INLIER).
BELOW_TABLE = 2 * PLANE_INLIER  # m


@dataclass(frozen=True)
class LevelingLimits:
    """When a view's correction is trusted (see the module docstring).

    Attributes:
        max_tilt_deg: largest rotation applied. 3 deg: above the 1-2 deg a poor hand-eye calibration
            leaves (the frame check calls 2 deg a problem), below the tilt of a plane that is not the
            table's (a tray wall, a sloped lid, a camera pose that ignores the camera's tilt).
        max_height_mm: largest change of the camera's height. 15 mm: three times a few-mm calibration
            error, and less than the shortest object's top (a box top above the table is refused).
        min_inliers: least share of the view's valid points on the plane. 0.4: the table holds 71-96 % of
            the simulated cell's views (paper and packed cases, also with twice the D435's noise).
        max_below: most share of the view's workspace points that may lie more than 10 mm under the
            leveled plane. 0.1: none should, but depth noise and edge pixels put a few there.

    Raises:
        ValueError: for a limit that is not positive, or a share outside (0, 1].
    """

    max_tilt_deg: float = 3.0
    max_height_mm: float = 15.0
    min_inliers: float = 0.4
    max_below: float = 0.1

    def __post_init__(self) -> None:
        for name in ("max_tilt_deg", "max_height_mm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"leveling {name} must be a positive number, got {value}")
        for name in ("min_inliers", "max_below"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0 < value <= 1):
                raise ValueError(f"leveling {name} is a share of the view's points, in (0, 1]; got {value}")


@dataclass(frozen=True)
class ViewLeveling:
    """What leveling did to one view.

    Attributes:
        camera: the frame's camera name.
        applied: whether the pose was corrected (False: the believed pose was kept).
        reason: why it was kept, or what was corrected, in one line.
        tilt_deg: the rotation that levels the fitted plane (deg); None without a plane.
        height_mm: the change of the camera's height that puts the plane at the table height (mm, +
            raises the camera); None without a plane.
        inliers: share of the view's points on the plane; None without a plane.
        below: share of the view's workspace points under the leveled plane; None where not looked at.
        correction: the base-frame transform applied (the corrected T_base_cam is ``correction @
            T_base_cam``); the identity where the pose was kept.
        fitted: the view's table as fitted (camera frame, seed of the fit), for a frame check of the same
            view to use rather than fit it again (:func:`adqn.perception.frame_check.check_frame`); None
            where no fit was made.
    """

    camera: str
    applied: bool
    reason: str
    tilt_deg: float | None = None
    height_mm: float | None = None
    inliers: float | None = None
    below: float | None = None
    correction: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    fitted: CameraTable | None = None


@dataclass(frozen=True)
class LeveledFrames:
    """Frames with their leveled poses (or their believed ones, where a correction was not trusted).

    Attributes:
        frames: the frames, in the order given, to fuse.
        views: what was done to each; empty where leveling is off.
    """

    frames: list[RGBDFrame]
    views: list[ViewLeveling]

    @property
    def on(self) -> bool:
        """Whether the frames were leveled (False: leveling is off, the frames are as given)."""
        return bool(self.views)

    def fitted(self) -> list[CameraTable | None]:
        """Per frame, its table as leveling fitted it, for the frame checks to use (None where off)."""
        return [view.fitted for view in self.views] if self.on else [None] * len(self.frames)

    def kept(self) -> list[tuple[int, ViewLeveling]]:
        """The views left at their believed pose, each with its index among the frames."""
        return [(index, view) for index, view in enumerate(self.views) if not view.applied]


def level_frames(
    frames: Sequence[RGBDFrame],
    spec: HeightmapSpec,
    *,
    on: bool,
    limits: LevelingLimits | None = None,
    seed: int = 0,
) -> LeveledFrames:
    """Level every view on the table of ``spec`` before fusion (:func:`level_frame` each), where ``on``.

    The one switch the simulated cell, the server and the pick loop level their views through.

    Args:
        frames: the views with their believed poses, in the heightmap's frame.
        spec: the grid whose ``table_height`` the table is put at, and whose footprint the ``max_below``
            check looks at.
        on: level the views (False: the frames are returned as given, with no views).
        limits: when a correction is trusted (default :class:`LevelingLimits`).
        seed: seed of the plane fit's draws.

    Returns:
        The frames to fuse and what was done to each.
    """
    if not on:
        return LeveledFrames(frames=list(frames), views=[])
    leveled = [level_frame(frame, spec, limits=limits or LevelingLimits(), seed=seed) for frame in frames]
    return LeveledFrames(frames=[f for f, _ in leveled], views=[v for _, v in leveled])


def level_frame(
    frame: RGBDFrame, spec: HeightmapSpec, *, limits: LevelingLimits, seed: int = 0
) -> tuple[RGBDFrame, ViewLeveling]:
    """One view, leveled on its table if the correction can be trusted, and what was done."""
    points = sample_camera_points(frame, seed=seed)
    fitted = fit_camera_points(points, seed=seed)
    plane = fitted.in_base(frame.T_base_cam)
    if plane is None:
        reason = "kept: no plane found in the view's depth"
        return frame, ViewLeveling(frame.camera, False, reason, fitted=fitted)
    # The correction puts the camera centre plane.camera_distance above the table height.
    height_mm = 1000.0 * (spec.table_height + plane.camera_distance - float(frame.T_base_cam[2, 3]))
    kept = ViewLeveling(
        frame.camera,
        False,
        "kept",
        tilt_deg=plane.tilt_deg,
        height_mm=height_mm,
        inliers=plane.inliers,
        fitted=fitted,
    )
    refusal = _untrusted(plane, height_mm, limits)
    if refusal is not None:
        return frame, replace(kept, reason=f"kept: {refusal}")
    correction = leveling_correction(plane, frame.T_base_cam, table_height=spec.table_height)
    pose = correction @ frame.T_base_cam
    below = _share_below(points, pose, spec)
    if below > limits.max_below:
        reason = (
            f"kept: {below:.0%} of the view's workspace points would lie over {BELOW_TABLE * 1000:.0f} mm "
            f"under the leveled plane (most {limits.max_below:.0%}): the plane is above the table, an "
            "object's top?"
        )
        return frame, replace(kept, reason=reason, below=below)
    reason = f"leveled: turned {plane.tilt_deg:.2f} deg, camera height {height_mm:+.1f} mm"
    return replace(frame, T_base_cam=pose), replace(
        kept, applied=True, reason=reason, below=below, correction=correction
    )


def leveling_correction(
    plane: TablePlane, T_base_cam: NDArray[np.float64], *, table_height: float
) -> NDArray[np.float64]:
    """The base-frame transform that levels ``plane`` at ``table_height``: the smallest rotation about the
    camera centre that turns the plane's normal onto +z, then the camera raised or lowered so the plane
    lies at ``table_height`` (x, y and yaw unchanged)."""
    rotation = _rotation_onto_z(plane.normal)
    centre = T_base_cam[:3, 3]
    moved = centre.copy()
    moved[2] = table_height + plane.camera_distance
    correction = np.eye(4)
    correction[:3, :3] = rotation
    correction[:3, 3] = moved - rotation @ centre
    return correction


def _untrusted(plane: TablePlane, height_mm: float, limits: LevelingLimits) -> str | None:
    """Why the correction of ``plane`` is not to be applied, or None."""
    if plane.normal[2] <= 0:
        return "the plane faces away from base +z: the camera is not above it (check T_base_cam)"
    if plane.inliers < limits.min_inliers:
        return (
            f"only {plane.inliers:.0%} of the view's points lie on its dominant plane (need "
            f"{limits.min_inliers:.0%}): too little table in view to level on"
        )
    if plane.tilt_deg > limits.max_tilt_deg:
        return (
            f"the plane is tilted {plane.tilt_deg:.2f} deg (most {limits.max_tilt_deg:g}): more than a "
            "calibration error, check T_base_cam's rotation, or the plane is not the table"
        )
    if abs(height_mm) > limits.max_height_mm:
        return (
            f"the plane would move the camera {height_mm:+.1f} mm (most {limits.max_height_mm:g}): it is not "
            "the table at the heightmap's table height (an object's top?), or T_base_cam's z is off"
        )
    return None


def _share_below(points_cam: NDArray[np.float64], pose: NDArray[np.float64], spec: HeightmapSpec) -> float:
    """Share of the points over the workspace footprint that lie more than BELOW_TABLE under the table."""
    points = points_cam @ pose[:3, :3].T + pose[:3, 3]
    inside = (
        (points[:, 0] >= spec.x_min)
        & (points[:, 0] < spec.x_max)
        & (points[:, 1] >= spec.y_min)
        & (points[:, 1] < spec.y_max)
    )
    if not inside.any():
        return 0.0
    return float((points[inside, 2] < spec.table_height - BELOW_TABLE).mean())


def _rotation_onto_z(normal: NDArray[np.float64]) -> NDArray[np.float64]:
    """The smallest rotation taking the unit ``normal`` onto +z (Rodrigues about normal x z)."""
    n = np.asarray(normal, dtype=np.float64) / np.linalg.norm(normal)
    axis = np.cross(n, [0.0, 0.0, 1.0])
    sin, cos = float(np.linalg.norm(axis)), float(n[2])
    if sin < 1e-12:  # already +z (a normal facing down is refused before this)
        return np.eye(3)
    k = axis / sin
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.asarray(np.eye(3) + sin * K + (1.0 - cos) * K @ K, dtype=np.float64)
