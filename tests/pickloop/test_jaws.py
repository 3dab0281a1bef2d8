"""Jaws opened to the object the heightmap shows between them: as wide as its side across the jaws plus
the clearance, past a neighbour the pad cannot come down beside, the whole stroke where nothing fits, and
in the simulated cell the same picks as with the whole stroke, closing sooner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adqn.actions import Action, Primitive, make_action
from adqn.agents import Observation, RankedActions
from adqn.agents.scripted import HeuristicAgent
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from adqn.pickloop import LoopConfig, Outcome, PickLoop
from adqn.pickloop.jaws import JawFitting, jaw_opening
from hardware.config import GripperConfig, Workspace
from tests.pickloop import sim_env
from tests.pickloop.test_loop_sim import SimJudge

SPEC = HeightmapSpec.from_workspace(Workspace())
GRIPPER = GripperConfig()
CENTRE = (SPEC.height // 2, SPEC.width // 2)


def _box(depth: np.ndarray, size: tuple[int, int], height: float, *, right: int = 0) -> None:
    """Raise ``size`` (along x, along y) cells, odd counts, centred on the grasp point (shifted ``right``
    cells along +x)."""
    (nx, ny), (row, col) = size, CENTRE
    col += right
    depth[row - ny // 2 : row + ny // 2 + 1, col - nx // 2 : col + nx // 2 + 1] = height


def _grasp(depth: np.ndarray, rotation: int) -> Action:
    row, col = CENTRE
    return make_action(
        Primitive.GRASP, row=row, col=col, rotation=rotation, surface_height=float(depth[row, col]), spec=SPEC
    )


def test_the_jaws_open_to_the_side_across_them_plus_the_clearance() -> None:
    depth = np.zeros(SPEC.shape, np.float32)
    _box(depth, (15, 29), 0.040)  # 30 mm along x, 58 mm along y (2 mm cells)
    along_x = jaw_opening(depth, SPEC, _grasp(depth, rotation=0), GRIPPER, clearance=0.010)
    along_y = jaw_opening(depth, SPEC, _grasp(depth, rotation=4), GRIPPER, clearance=0.010)  # yaw 90 deg
    # A pad comes down on the first cell past the object: its face within one cell of the object's side.
    assert 0.030 + 0.020 <= along_x <= 0.030 + 0.020 + 2 * SPEC.resolution
    assert 0.058 + 0.020 <= along_y <= 0.058 + 0.020 + 2 * SPEC.resolution
    assert jaw_opening(depth, SPEC, _grasp(depth, rotation=0), GRIPPER, clearance=0.0) < along_x


def test_a_neighbour_where_a_pad_would_land_pushes_it_past_and_nothing_that_fits_opens_fully() -> None:
    depth = np.zeros(SPEC.shape, np.float32)
    _box(depth, (15, 15), 0.040)  # 30 mm square
    _box(depth, (5, 15), 0.030, right=12)  # a 10 mm neighbour from 20 to 30 mm along +x: a 4 mm gap
    opening = jaw_opening(depth, SPEC, _grasp(depth, rotation=0), GRIPPER, clearance=0.010)
    assert opening >= 2 * (0.030 + 0.010)  # the +x pad comes down beyond the neighbour, with its clearance
    wide = np.zeros(SPEC.shape, np.float32)
    _box(wide, (45, 15), 0.040)  # 90 mm, wider than the stroke
    assert jaw_opening(wide, SPEC, _grasp(wide, rotation=0), GRIPPER, clearance=0.010) == GRIPPER.max_width
    with pytest.raises(ValueError, match="at least 0 m"):
        jaw_opening(depth, SPEC, _grasp(depth, rotation=0), GRIPPER, clearance=-0.001)


class _Fixed:
    """An agent answering the same actions, whatever it sees."""

    name, spec = "fixed", SPEC

    def __init__(self, actions: list[Action]) -> None:
        self.actions = actions

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        return RankedActions(list(self.actions))


def test_fitting_sets_only_the_grasps_openings() -> None:
    depth = np.zeros(SPEC.shape, np.float32)
    _box(depth, (15, 29), 0.040)
    grasp = _grasp(depth, rotation=0)
    row, col = CENTRE
    shift = make_action(Primitive.SHIFT, row=row, col=col, rotation=0, surface_height=0.04, spec=SPEC)
    heightmaps = Heightmaps(np.zeros((*SPEC.shape, 3), np.uint8), np.ones(SPEC.shape, bool), depth, SPEC)
    fitted = JawFitting(_Fixed([grasp, shift]), GRIPPER, 0.010).act(Observation([], heightmaps))
    assert fitted.actions[0].width == jaw_opening(depth, SPEC, grasp, GRIPPER, 0.010) < GRIPPER.max_width
    assert grasp.width == GRIPPER.max_width  # the agent's own action untouched
    assert fitted.actions[1] is shift
    assert math.isclose(fitted.actions[0].yaw, grasp.yaw)


def test_the_cell_makes_the_same_picks_closing_sooner() -> None:
    closes = {}
    for clearance in (None, 0.010):
        with sim_env(objects=3, seed=1) as env:
            config = LoopConfig(blend=True, max_actions=8, jaw_clearance=clearance)
            result = PickLoop(env.cell, HeuristicAgent(), config, judge=SimJudge(env)).run()
        picked = [c for c in result.timeline.cycles if c.outcome is Outcome.PICKED]
        assert len(picked) == 3 and result.judge is not None and result.judge["in_bin"] == 3
        closes[clearance] = [p.duration for c in picked for p in c.phases if p.name == "close"]
    assert sum(closes[0.010]) < 0.8 * sum(closes[None]), closes
