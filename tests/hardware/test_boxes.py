"""Compound box shapes: PyBullet holds exactly the boxes asked for, collision and visual alike."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest

from hardware.pybullet.boxes import box_compound_shapes
from hardware.pybullet.furniture import connect_direct

HALVES = [[0.01, 0.02, 0.03], [0.04, 0.005, 0.01]]
CENTRES = [[0.0, 0.0, 0.03], [0.05, -0.02, 0.01]]
RGBA = (0.1, 0.2, 0.3, 1.0)


@pytest.fixture
def client() -> Iterator[int]:
    client_id = connect_direct()
    yield client_id
    p.disconnect(physicsClientId=client_id)


def test_every_box_is_in_both_shapes_at_its_centre(client: int) -> None:
    collision, visual = box_compound_shapes(client, HALVES, CENTRES, RGBA)
    body = p.createMultiBody(0.0, collision, visual, [0.0, 0.0, 0.0], physicsClientId=client)

    collision_boxes = p.getCollisionShapeData(body, -1, physicsClientId=client)
    assert len(collision_boxes) == len(HALVES)
    for box, half, centre in zip(collision_boxes, HALVES, CENTRES, strict=True):
        assert box[2] == p.GEOM_BOX
        np.testing.assert_allclose(box[3], 2 * np.asarray(half), atol=1e-6)  # full sides
        np.testing.assert_allclose(box[5], centre, atol=1e-6)

    visual_boxes = p.getVisualShapeData(body, physicsClientId=client)
    assert len(visual_boxes) == len(HALVES)
    for box, half, centre in zip(visual_boxes, HALVES, CENTRES, strict=True):
        np.testing.assert_allclose(box[3], 2 * np.asarray(half), atol=1e-6)
        np.testing.assert_allclose(box[5], centre, atol=1e-6)
        np.testing.assert_allclose(box[7], RGBA, atol=1e-6)


def test_boxes_without_matching_centres_are_refused(client: int) -> None:
    with pytest.raises(ValueError, match="centres"):
        box_compound_shapes(client, HALVES, CENTRES[:1], RGBA)
    with pytest.raises(ValueError, match="centres"):
        box_compound_shapes(client, [], [], RGBA)
