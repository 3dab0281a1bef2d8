"""Frames rendered by the simulated cell's D435-like cameras: the server answers exactly what the
in-process Predictor answers for the same frames."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from adqn.client import GraspClient
from adqn.inference.predictor import Predictor
from adqn.sim.env import SimEnv
from adqn.sim.objects import ObjectSpec
from adqn.sim.scene import Scene, SceneObject
from hardware.config import CellConfig
from hardware.types import RGBDFrame
from server.runner import BackgroundServer
from tests.inference import TINY_SPEC
from tests.server.conftest import serve

# Boxes inside the tiny model's grid (x 0.52..0.648, y -0.064..0.064).
BOXES = [(0.55, -0.03, (0.03, 0.05, 0.04)), (0.61, 0.03, (0.04, 0.03, 0.06))]


@pytest.fixture(scope="module")
def rendered() -> Iterator[list[RGBDFrame]]:
    objects = tuple(
        SceneObject(
            spec=ObjectSpec(kind="box", dimensions=sides),
            position=(x, y, sides[2] / 2),
            quat_xyzw=(0, 0, 0, 1),
        )
        for x, y, sides in BOXES
    )
    env = SimEnv(CellConfig(), TINY_SPEC)
    try:
        env.reset(scene=Scene(name="two boxes", objects=objects))
        yield env.capture()
    finally:
        env.close()


@pytest.fixture(scope="module")
def camera_sized_server() -> Iterator[BackgroundServer]:
    """Full 640 x 480 D435 frames with float depth need more than the other tests' 1 MiB limit."""
    running = serve(max_request_bytes=16 << 20)
    yield running
    running.stop()


def test_rendered_frames_get_the_in_process_actions(
    camera_sized_server: BackgroundServer, predictor: Predictor, rendered: list[RGBDFrame]
) -> None:
    assert [f.camera for f in rendered] == ["overhead", "oblique"]
    expected = predictor.predict(rendered, top_k=5)
    with GraspClient(camera_sized_server.base_url) as client:
        response = client.grasps(rendered, top_k=5)
    assert len(expected.actions) == 5
    assert [a.to_dict() for a in response.actions] == [a.to_dict() for a in expected.actions]
    # The object masks keep every ranked action on or beside the boxes.
    heights = expected.heightmaps.depth
    assert heights.max() > 0.03
