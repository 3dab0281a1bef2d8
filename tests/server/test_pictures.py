"""The server's two pictures come from one mosaic: /v1/grasps/visualize shows the Q maps alone, the
operator page lays the chosen rotation's maps over the colour heightmap; both number only the upper row."""

from __future__ import annotations

import cv2
import numpy as np

from adqn.actions import Action, Primitive
from adqn.inference.predictor import Prediction
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from adqn.viz import colorize, draw_actions, heightmap_image
from server.decision_picture import Q_OPACITY, render_decision
from server.decisions import Decision
from server.visualize import render_prediction

SPEC = HeightmapSpec(resolution=0.007)  # 64 x 64 pixels, drawn at scale 4
SCALE = 4
TITLE_ROWS = 16  # the panel's title is written in its top rows


def _heightmaps() -> Heightmaps:
    rng = np.random.default_rng(0)
    h, w = SPEC.shape
    return Heightmaps(
        color=rng.integers(0, 255, (h, w, 3), dtype=np.uint8),
        valid=np.ones((h, w), bool),
        depth=rng.uniform(0.0, 0.05, (h, w)).astype(np.float32),
        spec=SPEC,
    )


def _grasp(row: int, col: int) -> Action:
    return Action(
        primitive=Primitive.GRASP,
        score=0.9,
        row=row,
        col=col,
        rotation=0,
        yaw=0.0,
        position=np.zeros(3),
        quat_xyzw=np.array([0.0, 0.0, 0.0, 1.0]),
        width=0.06,
    )


def _q_maps() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    h, w = SPEC.shape
    return rng.uniform(0, 1, (16, h, w)).astype(np.float32), rng.uniform(0, 2, (16, h, w)).astype(np.float32)


def _lower_left(image: np.ndarray) -> np.ndarray:
    """The shift Q panel, below the upper row and its white spacer, without its title."""
    side = SPEC.shape[0] * SCALE
    gap = image.shape[1] - 2 * side
    return image[side + gap + TITLE_ROWS : side + gap + side, :side]


def _enlarged(image: np.ndarray) -> np.ndarray:
    return cv2.resize(image, None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_NEAREST)


def test_both_pictures_share_the_upper_row_and_differ_in_the_q_panels() -> None:
    heightmaps, (shift_q, grasp_q) = _heightmaps(), _q_maps()
    actions = [_grasp(10, 10)]  # a grasp leaves the shift panel undrawn
    visualized = render_prediction(
        Prediction(actions=actions, shift_q=shift_q, grasp_q=grasp_q, heightmaps=heightmaps), top_n=5
    )
    decision = Decision(
        id=1,
        stamp=0.0,
        model_id="m",
        actions=actions,
        heightmaps=heightmaps,
        rotation=3,
        shift_q=shift_q[3],
        grasp_q=grasp_q[3],
        timings={},
    )
    page = render_decision(decision, top_n=5)

    side = SPEC.shape[0] * SCALE
    upper = heightmap_image(heightmaps, scale=SCALE)
    upper[:, :side] = draw_actions(upper[:, :side], actions, resolution=SPEC.resolution, scale=SCALE)
    assert visualized.shape == page.shape
    assert np.array_equal(visualized[: upper.shape[0]], upper)
    assert np.array_equal(page[: upper.shape[0]], upper)

    # /v1/grasps/visualize: the shift Q map's maximum over rotations, alone.
    alone = _enlarged(colorize(shift_q.max(axis=0)))[TITLE_ROWS:]
    assert np.array_equal(_lower_left(visualized), alone)
    # The page: the chosen rotation's map over the colour heightmap.
    colour = _enlarged(heightmaps.color)
    blended = cv2.addWeighted(_enlarged(colorize(shift_q[3])), Q_OPACITY, colour, 1 - Q_OPACITY, 0.0)
    assert np.array_equal(_lower_left(page), blended[TITLE_ROWS:])


def test_q_panels_draw_their_actions_unnumbered() -> None:
    heightmaps, (shift_q, grasp_q) = _heightmaps(), _q_maps()
    actions = [_grasp(40, 30), _grasp(20, 40)]
    image = render_prediction(
        Prediction(actions=actions, shift_q=shift_q, grasp_q=grasp_q, heightmaps=heightmaps), top_n=5
    )
    side = SPEC.shape[0] * SCALE
    gap = image.shape[1] - 2 * side
    grasp_panel = image[side + gap :, side + gap :]
    drawn = draw_actions(
        _enlarged(colorize(grasp_q.max(axis=0))),
        actions,
        resolution=SPEC.resolution,
        scale=SCALE,
        label=False,
    )
    assert np.array_equal(grasp_panel[TITLE_ROWS:], drawn[TITLE_ROWS:])
