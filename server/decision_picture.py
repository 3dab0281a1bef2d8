"""The operator page's picture of one decision, drawn from the arrays the ring kept (adqn.viz's drawing).

Upper row: the colour heightmap with the top actions drawn as gripper footprints (grasps) and arrows
(shifts), numbered by rank from 1 as the page's table lists them, beside the depth heightmap. Lower row:
the shift and the grasp Q map of the chosen rotation in false colour, laid over the colour heightmap, each
with its own primitive's actions.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from adqn.actions import Primitive
from adqn.viz import colorize, draw_actions, heightmap_image
from server.decisions import Decision
from server.visualize import MIN_PANEL_SIDE, encode_png

# How much of a Q panel is the Q map's colour; the rest is the colour heightmap under it.
Q_OPACITY = 0.6


def decision_png(decision: Decision, *, top_n: int) -> bytes:
    """The decision's picture as PNG bytes, drawn once and kept with the decision.

    Two threads asking at once may both draw it; the result is the same, so no lock is needed.
    """
    if decision.png is None:
        decision.png = encode_png(render_decision(decision, top_n=top_n))
    return decision.png


def render_decision(decision: Decision, *, top_n: int) -> NDArray[np.uint8]:
    """RGB picture of a decision: heightmaps with the top ``top_n`` actions over the chosen Q maps."""
    heightmaps = decision.heightmaps
    spec = heightmaps.spec
    scale = max(2, math.ceil(MIN_PANEL_SIDE / max(spec.shape)))
    top = decision.actions[:top_n]
    upper = heightmap_image(heightmaps, scale=scale)
    cols = spec.width * scale
    colour_panel = upper[:, :cols].copy()
    upper[:, :cols] = draw_actions(colour_panel, top, resolution=spec.resolution, scale=scale)
    panels = []
    for primitive, q in ((Primitive.SHIFT, decision.shift_q), (Primitive.GRASP, decision.grasp_q)):
        q_image = cv2.resize(colorize(q), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        blended = cv2.addWeighted(q_image, Q_OPACITY, colour_panel, 1.0 - Q_OPACITY, 0.0)
        mine = [a for a in top if a.primitive is primitive]
        # Unnumbered: draw_actions numbers by place in the list it is given, which here is not the rank.
        image = draw_actions(
            np.ascontiguousarray(blended, np.uint8),
            mine,
            resolution=spec.resolution,
            scale=scale,
            label=False,
        )
        text = f"{primitive.value} Q, rotation {decision.rotation}: max {float(np.max(q)):.3f}"
        cv2.putText(image, text, (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1, cv2.LINE_AA)
        panels.append(image)
    gap = upper.shape[1] - 2 * cols
    white = np.full((panels[0].shape[0], gap, 3), 255, np.uint8)
    lower = np.concatenate([panels[0], white, panels[1]], axis=1)
    spacer = np.full((gap, upper.shape[1], 3), 255, np.uint8)
    return np.ascontiguousarray(np.concatenate([upper, spacer, lower], axis=0))
