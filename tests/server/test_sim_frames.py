"""Frames rendered by the simulated cell's D435-like cameras: the server answers exactly what the
in-process Predictor answers for the same frames."""

from __future__ import annotations

import pytest

from adqn.client import GraspClient
from adqn.inference.predictor import Predictor
from hardware.types import RGBDFrame
from server.runner import BackgroundServer
from tests.server.cell_frames import render_scenes

# Boxes inside the tiny model's grid (x 0.52..0.648, y -0.064..0.064).
BOXES = [(0.55, -0.03, (0.03, 0.05, 0.04)), (0.61, 0.03, (0.04, 0.03, 0.06))]


@pytest.fixture(scope="module")
def rendered() -> list[RGBDFrame]:
    return render_scenes([BOXES])[0]


def test_rendered_frames_get_the_in_process_actions(
    camera_server: BackgroundServer, predictor: Predictor, rendered: list[RGBDFrame]
) -> None:
    assert [f.camera for f in rendered] == ["overhead", "oblique"]
    expected = predictor.predict(rendered, top_k=5)
    with GraspClient(camera_server.base_url) as client:
        response = client.grasps(rendered, top_k=5)
    assert len(expected.actions) == 5
    assert [a.to_dict() for a in response.actions] == [a.to_dict() for a in expected.actions]
    # The object masks keep every ranked action on or beside the boxes.
    heights = expected.heightmaps.depth
    assert heights.max() > 0.03
