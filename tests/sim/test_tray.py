"""The walled tray: a static body the cameras see, so its walls show in the depth heightmap."""

from __future__ import annotations

import numpy as np
import pytest

from adqn.sim.env import SimEnv
from adqn.sim.scene import Scene
from adqn.sim.tray import Tray, tray_inside, wall_boxes
from hardware.config import Workspace


def test_tray_walls_appear_in_the_heightmap_and_go_with_the_scene(env: SimEnv) -> None:
    tray = Tray(wall_height=0.05, clearance=0.06)
    env.reset(scene=Scene(split="test", tray=tray))
    depth = env.observe().depth
    spec = env.spec
    inside = tray_inside(tray, env.cell_config.workspace)
    # The middle of each wall reads its height; the tray's inside and the strip outside read the table.
    for _, centre in wall_boxes(tray, env.cell_config.workspace, 0.0):
        row, col = spec.base_to_pixel(centre[0], centre[1])
        assert depth[row, col] == pytest.approx(tray.wall_height, abs=0.01)
    row, col = spec.base_to_pixel((inside.x_min + inside.x_max) / 2, 0.0)
    assert abs(depth[row, col]) < 0.012  # the cameras' noise
    row, col = spec.base_to_pixel(env.cell_config.workspace.x_min + 0.02, 0.0)
    assert abs(depth[row, col]) < 0.012  # the cameras' noise
    env.reset(scene=Scene(split="test"))  # a scene without a tray removes it
    assert env.tray is None
    assert float(np.nanmax(env.observe().depth)) < 0.02


def test_tray_must_leave_room_inside() -> None:
    with pytest.raises(ValueError, match="clearance"):
        tray_inside(Tray(clearance=0.15), Workspace())
    with pytest.raises(ValueError):
        Tray(wall_height=-0.01)
