"""Compound shapes made of boxes: one collision and one visual shape holding several boxes.

The bin, the tray's walls and the arch objects are each one PyBullet body of a few boxes; building their
shapes here keeps the collision and the visual boxes in step (same extents, same offsets).
"""

from __future__ import annotations

from collections.abc import Sequence

import pybullet as p

RGBA = tuple[float, float, float, float]


def box_compound_shapes(
    client_id: int,
    halves: Sequence[Sequence[float]],
    centres: Sequence[Sequence[float]],
    rgba: RGBA,
) -> tuple[int, int]:
    """Collision and visual shape ids of boxes placed in one body's frame, all of one colour.

    Args:
        client_id: PyBullet client.
        halves: each box's half extents (m).
        centres: each box's centre in the body's frame (m).
        rgba: the boxes' colour.

    Returns:
        (collision shape id, visual shape id).

    Raises:
        ValueError: if there are no boxes or not one centre per box.
    """
    if not halves or len(halves) != len(centres):
        raise ValueError(f"{len(halves)} boxes need as many centres, got {len(centres)}")
    half_lists = [list(half) for half in halves]
    centre_lists = [list(centre) for centre in centres]
    kinds = [p.GEOM_BOX] * len(half_lists)
    collision = p.createCollisionShapeArray(
        kinds, halfExtents=half_lists, collisionFramePositions=centre_lists, physicsClientId=client_id
    )
    visual = p.createVisualShapeArray(
        kinds,
        halfExtents=half_lists,
        visualFramePositions=centre_lists,
        rgbaColors=[list(rgba)] * len(half_lists),
        physicsClientId=client_id,
    )
    return int(collision), int(visual)
