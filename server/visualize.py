"""The server's pictures of a prediction: /v1/grasps/visualize and the operator page's decisions.

On a view's camera image, the picture is ``adqn check-frame``'s overlay (:func:`adqn.viz.draw_overlay`).

One mosaic, composed from the project's drawing functions (adqn.viz): the colour heightmap with the top
actions numbered by rank beside the depth heightmap, above a shift and a grasp Q panel. The two pictures
differ only in the Q maps they are given and how much of the colour heightmap shows through them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from adqn.actions import Action, Primitive
from adqn.inference.predictor import Prediction
from adqn.perception.frame_check import CameraTable, check_frame
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from adqn.viz import colorize, draw_actions, draw_overlay, heightmap_image
from hardware.types import RGBDFrame

MIN_PANEL_SIDE = 256


@dataclass(frozen=True)
class QPanel:
    """One lower panel: a primitive's Q map on the heightmap grid [H, W] and the title written on it."""

    primitive: Primitive
    q: NDArray[np.float32]
    title: str


def render_prediction(prediction: Prediction, *, top_n: int = 5) -> NDArray[np.uint8]:
    """RGB mosaic: colour and depth heightmaps with the top actions above the best shift and grasp Q maps.

    Each Q panel is the maximum over rotations in false colour on its own range, with that primitive's
    top actions drawn on it.
    """
    panels = [
        QPanel(primitive, q.max(axis=0), f"{primitive.value} Q max {float(q.max()):.3f}")
        for primitive, q in ((Primitive.SHIFT, prediction.shift_q), (Primitive.GRASP, prediction.grasp_q))
    ]
    return render_mosaic(prediction.heightmaps, prediction.actions[:top_n], panels, q_opacity=1.0)


def render_on_camera(
    frame: RGBDFrame,
    spec: HeightmapSpec,
    actions: Sequence[Action],
    *,
    top_n: int = 5,
    fitted: CameraTable | None = None,
) -> NDArray[np.uint8]:
    """The view's colour image with the workspace, the top actions where they lie in it and the frame
    check's verdict: ``adqn check-frame``'s overlay, projected as the answer's image pixels are (the check
    on ``fitted``, the view's table as leveling fitted it, where given)."""
    return draw_overlay(frame, spec, check_frame(frame, spec, fitted=fitted), actions[:top_n])


def render_mosaic(
    heightmaps: Heightmaps, top: Sequence[Action], panels: Sequence[QPanel], *, q_opacity: float
) -> NDArray[np.uint8]:
    """RGB mosaic: the heightmaps with ``top`` (numbered by rank) above two Q panels side by side.

    Args:
        heightmaps: what the model saw.
        top: the actions to draw, best first.
        panels: the two lower panels, left first; each in false colour on its own range, with its
            primitive's actions of ``top`` drawn on it.
        q_opacity: the share of a Q panel that is the Q map's colour (1: the map alone); the rest is
            the colour heightmap under it.
    """
    spec = heightmaps.spec
    scale = max(2, math.ceil(MIN_PANEL_SIDE / max(spec.shape)))
    upper = heightmap_image(heightmaps, scale=scale)
    cols = spec.width * scale
    colour_panel = upper[:, :cols].copy()
    upper[:, :cols] = draw_actions(colour_panel, top, resolution=spec.resolution, scale=scale)
    images = []
    for panel in panels:
        q_image = cv2.resize(colorize(panel.q), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        blended = cv2.addWeighted(q_image, q_opacity, colour_panel, 1.0 - q_opacity, 0.0)
        mine = [a for a in top if a.primitive is panel.primitive]
        # Unnumbered: draw_actions numbers by place in the list it is given, which here is not the rank.
        image = draw_actions(
            np.ascontiguousarray(blended, np.uint8),
            mine,
            resolution=spec.resolution,
            scale=scale,
            label=False,
        )
        cv2.putText(
            image, panel.title, (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1, cv2.LINE_AA
        )
        images.append(image)
    # The same white gap between the panels as heightmap_image puts between colour and depth.
    gap = upper.shape[1] - 2 * cols
    white = np.full((images[0].shape[0], gap, 3), 255, np.uint8)
    lower = np.concatenate([images[0], white, images[1]], axis=1)
    spacer = np.full((gap, upper.shape[1], 3), 255, np.uint8)
    return np.ascontiguousarray(np.concatenate([upper, spacer, lower], axis=0))


def encode_png(image: NDArray[np.uint8]) -> bytes:
    """PNG bytes of an RGB image."""
    ok, buffer = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError(f"could not encode a {image.shape} {image.dtype} image as PNG")
    return buffer.tobytes()
