"""Leveling each view on its table before fusion, on PyBullet renders of the simulated cell.

A camera whose believed pose is off by a degree of tilt and a few millimetres of height fuses a tilted
table; leveled, its heightmaps come back to those of the true pose. A view whose dominant plane is not the
table (a big box top), or that shows no table, keeps its believed pose and says why.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import OBJECT_HEIGHT, make_heightmaps
from adqn.perception.leveling import LevelingLimits, level_frame, level_frames
from adqn.sim.env import SimEnv
from adqn.sim.objects import ObjectSpec
from adqn.sim.scene import Scene, SceneObject
from hardware.config import CellConfig
from hardware.types import RGBDFrame
from tests.perception.miscalibration import miscalibrated

# (x, y, sides) of boxes resting flat on the table.
BOXES = [
    (0.45, -0.12, (0.05, 0.05, 0.05)),
    (0.60, 0.05, (0.04, 0.08, 0.03)),
    (0.72, -0.05, (0.06, 0.04, 0.08)),
    (0.52, 0.15, (0.03, 0.03, 0.10)),
]


def _boxes(boxes: list[tuple[float, float, tuple[float, float, float]]]) -> Scene:
    objects = tuple(
        SceneObject(
            spec=ObjectSpec(kind="box", dimensions=sides, mass=0.5),
            position=(x, y, sides[2] / 2),
            quat_xyzw=(0.0, 0.0, 0.0, 1.0),
        )
        for x, y, sides in boxes
    )
    return Scene(name="boxes", objects=objects)


@pytest.fixture(scope="module")
def env() -> SimEnv:
    env = SimEnv(CellConfig(), HeightmapSpec(), seed=3)
    yield env
    env.close()


@pytest.fixture(scope="module")
def true_frames(env: SimEnv) -> list[RGBDFrame]:
    env.reset(scene=_boxes(BOXES))
    return env.capture()


def _differences(frames: list[RGBDFrame], truth: list[RGBDFrame], spec: HeightmapSpec) -> tuple[float, float]:
    """Mean absolute height change (mm) and the IoU of the object cells against the true-pose heightmaps."""
    seen, true = make_heightmaps(frames, spec).depth, make_heightmaps(truth, spec).depth
    tall, tall_true = seen > OBJECT_HEIGHT, true > OBJECT_HEIGHT
    iou = float((tall & tall_true).sum() / (tall | tall_true).sum())
    return 1000.0 * float(np.abs(seen - true).mean()), iou


def test_clean_frames_get_a_tiny_correction(env: SimEnv, true_frames: list[RGBDFrame]) -> None:
    leveled = level_frames(true_frames, env.spec, on=True)
    for view in leveled.views:
        assert view.applied, view.reason
        assert view.tilt_deg is not None and view.tilt_deg < 0.05, view.reason
        assert view.height_mm is not None and abs(view.height_mm) < 0.5, view.reason
    change, iou = _differences(leveled.frames, true_frames, env.spec)
    assert change < 0.3 and iou > 0.97, (change, iou)


def test_a_tilted_and_raised_calibration_is_leveled_back(env: SimEnv, true_frames: list[RGBDFrame]) -> None:
    overhead, oblique = true_frames
    believed = [miscalibrated(overhead, tilt_deg=1.0, height_mm=5.0), oblique]
    change_before, iou_before = _differences(believed, true_frames, env.spec)
    leveled = level_frames(believed, env.spec, on=True)
    change_after, iou_after = _differences(leveled.frames, true_frames, env.spec)
    # Unleveled, the tilted table rises over the object threshold on one side of the workspace.
    assert change_before > 3.0 and iou_before < 0.6, (change_before, iou_before)
    assert change_after < 0.3 and iou_after > 0.97, (change_after, iou_after)
    view = leveled.views[0]
    assert view.applied and view.tilt_deg == pytest.approx(1.0, abs=0.05), view.reason
    assert view.height_mm == pytest.approx(-5.0, abs=0.5), view.reason
    np.testing.assert_allclose(leveled.frames[0].T_base_cam[:3, 3], overhead.T_base_cam[:3, 3], atol=6e-4)


def test_a_correction_past_the_limits_keeps_the_believed_pose(
    env: SimEnv, true_frames: list[RGBDFrame]
) -> None:
    tilted = miscalibrated(true_frames[0], tilt_deg=8.0, height_mm=0.0)
    frame, view = level_frame(tilted, env.spec, limits=LevelingLimits())
    assert not view.applied and frame is tilted
    assert "tilted 8.0" in view.reason and "most 3" in view.reason
    raised = miscalibrated(true_frames[0], tilt_deg=0.0, height_mm=30.0)
    frame, view = level_frame(raised, env.spec, limits=LevelingLimits())
    assert not view.applied and frame is raised and "-30." in view.reason


def test_a_view_dominated_by_a_box_top_is_not_leveled_onto_it(env: SimEnv) -> None:
    # A 60 x 45 cm box, 4 cm high, under the overhead camera: its top is most of what that camera sees.
    env.reset(scene=_boxes([(0.584, 0.0, (0.6, 0.45, 0.04))]))
    frames = env.capture()
    leveled = level_frames(frames, env.spec, on=True)
    overhead = leveled.views[0]
    assert overhead.inliers is not None and overhead.inliers > 0.5  # the box top is the dominant plane
    assert not overhead.applied and leveled.frames[0] is frames[0]
    assert "object's top" in overhead.reason
    assert leveled.on and leveled.kept()[0] == (0, overhead)


def test_off_the_frames_are_fused_as_given(env: SimEnv, true_frames: list[RGBDFrame]) -> None:
    believed = [miscalibrated(true_frames[0], tilt_deg=1.0, height_mm=5.0), true_frames[1]]
    leveled = level_frames(believed, env.spec, on=False)
    assert not leveled.on and leveled.views == [] and leveled.kept() == []
    assert all(given is kept for given, kept in zip(believed, leveled.frames, strict=True))


def test_a_box_top_with_the_table_around_it_is_not_leveled_onto_it(env: SimEnv) -> None:
    # 16 mm high, within the height limit: the table seen under the plane gives it away.
    env.reset(scene=_boxes([(0.5, 0.1, (0.8, 0.5, 0.016))]))
    frames = env.capture()
    frame, view = level_frame(frames[0], env.spec, limits=LevelingLimits())
    assert not view.applied and frame is frames[0]
    assert "under the leveled plane" in view.reason and view.below is not None and view.below > 0.1


def test_a_view_without_a_table_keeps_its_pose(env: SimEnv, true_frames: list[RGBDFrame]) -> None:
    empty = dataclasses.replace(true_frames[0], depth=np.zeros_like(true_frames[0].depth))
    frame, view = level_frame(empty, env.spec, limits=LevelingLimits())
    assert not view.applied and frame is empty and "no plane" in view.reason
    assert view.tilt_deg is None and np.array_equal(view.correction, np.eye(4))


def test_the_sim_env_levels_its_observation(env: SimEnv) -> None:
    leveling = SimEnv(CellConfig(), HeightmapSpec(), seed=3, level_table=True)
    try:
        leveling.reset(scene=_boxes(BOXES))
        frames = leveling.capture()
        assert [v.camera for v in leveling.last_leveling] == ["overhead", "oblique"]
        assert all(v.applied for v in leveling.last_leveling)
        assert leveling.observe().coverage > 0.9
        assert len(frames) == 2
    finally:
        leveling.close()
    assert env.last_leveling == []  # off by default


@pytest.mark.parametrize(
    ("limits", "message"),
    [
        ({"max_tilt_deg": 0.0}, "positive"),
        ({"max_height_mm": float("nan")}, "positive"),
        ({"min_inliers": 1.5}, "share"),
        ({"max_below": 0.0}, "share"),
    ],
)
def test_bad_limits_are_refused(limits: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        LevelingLimits(**limits)
