"""The operator page's picture of one decision, drawn from the arrays the ring kept (server.visualize's
mosaic).

Upper row: the colour heightmap with the top actions drawn as gripper footprints (grasps) and arrows
(shifts), numbered by rank from 1 as the page's table lists them, beside the depth heightmap. Lower row:
the shift and the grasp Q map of the chosen rotation in false colour, laid over the colour heightmap, each
with its own primitive's actions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from adqn.actions import Primitive
from server.decisions import Decision
from server.visualize import QPanel, encode_png, render_mosaic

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
    panels = [
        QPanel(primitive, q, f"{primitive.value} Q, rotation {decision.rotation}: max {float(np.max(q)):.3f}")
        for primitive, q in ((Primitive.SHIFT, decision.shift_q), (Primitive.GRASP, decision.grasp_q))
    ]
    return render_mosaic(decision.heightmaps, decision.actions[:top_n], panels, q_opacity=Q_OPACITY)
