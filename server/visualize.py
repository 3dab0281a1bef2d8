"""The picture behind /v1/grasps/visualize, composed from the project's drawing functions (adqn.viz)."""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from adqn.actions import Primitive
from adqn.inference.predictor import Prediction
from adqn.viz import colorize, draw_actions, heightmap_image

MIN_PANEL_SIDE = 256


def render_prediction(prediction: Prediction, *, top_n: int = 5) -> NDArray[np.uint8]:
    """RGB mosaic: colour and depth heightmaps with the top actions above the best shift and grasp Q maps.

    Each Q panel is the maximum over rotations in false colour on its own range, with that primitive's
    top actions drawn on it.
    """
    heightmaps = prediction.heightmaps
    spec = heightmaps.spec
    scale = max(2, math.ceil(MIN_PANEL_SIDE / max(spec.shape)))
    top = prediction.actions[:top_n]
    upper = heightmap_image(heightmaps, scale=scale)
    cols = spec.width * scale
    upper[:, :cols] = draw_actions(upper[:, :cols], top, resolution=spec.resolution, scale=scale)
    panels = []
    for primitive, q in ((Primitive.SHIFT, prediction.shift_q), (Primitive.GRASP, prediction.grasp_q)):
        image = np.ascontiguousarray(
            cv2.resize(colorize(q.max(axis=0)), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST),
            dtype=np.uint8,
        )
        mine = [a for a in top if a.primitive is primitive]
        image = draw_actions(image, mine, resolution=spec.resolution, scale=scale)
        _label(image, f"{primitive.value} Q max {float(q.max()):.3f}")
        panels.append(image)
    # The same white gap between the panels as heightmap_image puts between colour and depth.
    gap = upper.shape[1] - 2 * cols
    white = np.full((panels[0].shape[0], gap, 3), 255, np.uint8)
    lower = np.concatenate([panels[0], white, panels[1]], axis=1)
    spacer = np.full((gap, upper.shape[1], 3), 255, np.uint8)
    return np.ascontiguousarray(np.concatenate([upper, spacer, lower], axis=0))


def encode_png(image: NDArray[np.uint8]) -> bytes:
    """PNG bytes of an RGB image."""
    ok, buffer = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError(f"could not encode a {image.shape} {image.dtype} image as PNG")
    return buffer.tobytes()


def _label(image: NDArray[np.uint8], text: str) -> None:
    cv2.putText(image, text, (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1, cv2.LINE_AA)
