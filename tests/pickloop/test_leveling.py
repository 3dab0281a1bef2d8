"""The pick loop levels its views on the table when asked (--level-table), as eval and the server do."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import make_heightmaps
from adqn.pickloop.pipeline import perceive
from adqn.sim.env import SimEnv
from hardware.config import CellConfig
from hardware.types import RGBDFrame
from tests.perception.miscalibration import miscalibrated


@pytest.fixture(scope="module")
def frames() -> list[RGBDFrame]:
    env = SimEnv(CellConfig(), HeightmapSpec(), seed=5)
    try:
        env.reset(kind="clutter", objects=6, seed=5)
        return env.capture()
    finally:
        env.close()


def _mean_error_mm(depth: np.ndarray, truth: np.ndarray) -> float:
    return 1000.0 * float(np.abs(depth - truth).mean())


def test_a_miscalibrated_view_is_fused_leveled_only_when_asked(frames: list[RGBDFrame]) -> None:
    spec = HeightmapSpec()
    truth = make_heightmaps(frames, spec).depth
    believed = [miscalibrated(f, tilt_deg=1.0, height_mm=5.0) for f in frames]
    as_given = perceive(believed, spec, level_table=False)
    leveled = perceive(believed, spec, level_table=True)
    assert _mean_error_mm(as_given.heightmaps.depth, truth) > 3.0
    assert _mean_error_mm(leveled.heightmaps.depth, truth) < 1.0
    # The observation keeps the frames it was fused from: the leveled poses, not the believed ones.
    assert not np.allclose(leveled.frames[0].T_base_cam, believed[0].T_base_cam)


def test_a_view_left_at_its_pose_is_logged_with_the_reason(
    frames: list[RGBDFrame], caplog: pytest.LogCaptureFixture
) -> None:
    far_off = [miscalibrated(f, tilt_deg=6.0, height_mm=0.0) for f in frames]
    with caplog.at_level(logging.WARNING, logger="adqn.pickloop.pipeline"):
        observation = perceive(far_off, HeightmapSpec(), level_table=True)
    assert np.allclose(observation.frames[0].T_base_cam, far_off[0].T_base_cam)
    assert "not leveled" in caplog.text and "deg" in caplog.text
